//! What `deltactl tune` writes: the profile block, the convergence figure and the report.

use super::objective::{CI_LIMIT, PerfectTracking, RunScore};
use super::optimise::Generation;
use anyhow::{Context, Result};
use delta_control::GainProfile;
use delta_plot::figure::{self, JOINT_COLORS, PanelStyle};
use plotters::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

/// `[profiles.<name>]` with its four laws, as the cell configuration reads it, after `header`
/// (each line written as a TOML comment).
pub fn profile_toml(name: &str, profile: &GainProfile, header: &str) -> Result<String> {
    #[derive(Serialize)]
    struct Wrapper<'a> {
        profiles: BTreeMap<&'a str, &'a GainProfile>,
    }
    let body = toml::to_string(&Wrapper {
        profiles: BTreeMap::from([(name, profile)]),
    })
    .context("cannot write the profile as TOML")?;
    let mut text = String::new();
    for line in header.lines() {
        let _ = writeln!(text, "# {line}");
    }
    text.push('\n');
    text.push_str(&body);
    Ok(text)
}

const PANEL: PanelStyle = PanelStyle {
    caption: 20,
    margin: 10,
    margin_right: 24,
    x_label_area: 44,
    y_label_area: 90,
    tick_label: 14,
    axis_desc: 15,
    legend_label: 14,
    legend_margin: 12,
};

/// The convergence figure: each generation's best and the best so far against the evaluations
/// spent, the starting profile's objective as a level line (log scale).
pub fn convergence_png(
    file: &Path,
    title: &str,
    start_objective: f64,
    history: &[Generation],
) -> Result<()> {
    figure::register_font()?;
    let root = figure::blank(file, (1200, 700))?;
    let values = history
        .iter()
        .flat_map(|g| [g.best, g.best_so_far])
        .chain([start_objective])
        .filter(|v| *v > 0.0);
    let (lo, hi) = figure::finite_bounds(values).unwrap_or((1e-6, 1.0));
    let (lo, hi) = (
        10f64.powf(lo.log10().floor()),
        10f64.powf(hi.log10().ceil().max(lo.log10().floor() + 1.0)),
    );
    let x_max = history.last().map_or(1, |g| g.evaluations).max(1) as f64;
    let mut chart = PANEL
        .chart(&root, title)
        .build_cartesian_2d(0.0..x_max, (lo..hi).log_scale())?;
    PANEL
        .mesh(&mut chart.configure_mesh())
        .x_desc("objective evaluations")
        .y_desc("objective [rad]")
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .draw()?;
    let start_color = RGBColor(120, 120, 120);
    chart
        .draw_series(LineSeries::new(
            [(0.0, start_objective), (x_max, start_objective)],
            start_color.stroke_width(2),
        ))?
        .label("starting profile")
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], start_color.stroke_width(2)));
    let generation_color = JOINT_COLORS[1];
    chart
        .draw_series(history.iter().map(|g| {
            Circle::new(
                (g.evaluations as f64, g.best.clamp(lo, hi)),
                3,
                generation_color.filled(),
            )
        }))?
        .label("best of the generation")
        .legend(move |(x, y)| Circle::new((x + 10, y), 3, generation_color.filled()));
    let best_color = JOINT_COLORS[0];
    chart
        .draw_series(LineSeries::new(
            std::iter::once((0.0, start_objective)).chain(
                history
                    .iter()
                    .map(|g| (g.evaluations as f64, g.best_so_far)),
            ),
            best_color.stroke_width(3),
        ))?
        .label("best so far")
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], best_color.stroke_width(3)));
    PANEL.legend(&mut chart, SeriesLabelPosition::UpperRight)?;
    root.present()?;
    Ok(())
}

/// `2.50e-4, 2.38e-4, 1.18e-4` or the reason the run failed.
pub fn errors_cell(run: &RunScore) -> String {
    match run.metrics() {
        Some(m) => join(&m.rms_error_rad, |v| format!("{v:.2e}")),
        None => "failed".into(),
    }
}

pub fn ci_cell(run: &RunScore) -> String {
    match run.metrics() {
        Some(m) => join(&m.ci, |v| format!("{v:.2}")),
        None => "–".into(),
    }
}

/// [`ci_over_need`] per joint, or `–` without it.
pub fn ci_over_need_cell(run: &RunScore, need: Option<&PerfectTracking>) -> String {
    match ci_over_need(run, need) {
        Some(r) => join(&r, |v| format!("{v:.2}")),
        None => "–".into(),
    }
}

fn join(values: &[f64; 3], f: impl Fn(f64) -> String) -> String {
    values.iter().map(|v| f(*v)).collect::<Vec<_>>().join(", ")
}

/// The chattering index of a run over that of the plant's perfect tracking of the same path, per
/// joint: the torque activity beyond what this plant needs to follow the path. The CI of
/// CONTROL.md §9 divides by the nominal model's inverse dynamics, which is what the trajectory
/// needs only on the nominal plant; on a heavier plant with friction perfect tracking itself has
/// a CI above 1 (1.29 on `robust`). `None` without a finite floor.
pub fn ci_over_need(run: &RunScore, need: Option<&PerfectTracking>) -> Option<[f64; 3]> {
    let (m, need) = (run.metrics()?, need?);
    let ratio: [f64; 3] = std::array::from_fn(|j| m.ci[j] / need.ci[j]);
    ratio.iter().all(|r| r.is_finite()).then_some(ratio)
}

/// Whether a run meets the goal: every joint's RMS error at most `limit`, chattering at
/// most [`CI_LIMIT`] on every joint against what the plant needs ([`ci_over_need`]), no
/// saturated cycle.
pub fn meets_goal(run: &RunScore, need: Option<&PerfectTracking>, limit_rad: f64) -> bool {
    let chattering_ok = ci_over_need(run, need).is_some_and(|r| r.iter().all(|c| *c <= CI_LIMIT));
    run.metrics()
        .is_some_and(|m| m.rms_error_rad.iter().all(|e| *e <= limit_rad))
        && chattering_ok
        && run.saturated_cycles == 0
}

#[cfg(test)]
mod tests {
    use super::*;
    use delta_sim::Metrics;

    fn run(rms_error_rad: f64, ci: [f64; 3], saturated_cycles: u64) -> RunScore {
        RunScore {
            outcome: Ok(Metrics {
                cycles: 20_000,
                rms_error_rad: [rms_error_rad; 3],
                max_error_rad: [0.0; 3],
                rms_torque_nm: [0.0; 3],
                rms_correction_nm: [0.0; 3],
                tv_nm: [0.0; 3],
                tv_id_nm: [0.0; 3],
                ci,
                cart_rms_mm: 0.0,
                cart_failures: 0,
                all_finite: true,
            }),
            saturated_cycles,
            terms: None,
            score: 0.0,
        }
    }

    fn need(ci: f64) -> PerfectTracking {
        PerfectTracking {
            ci: [ci; 3],
            peak_torque_nm: 50.0,
            overloaded_cycles: 0,
        }
    }

    #[test]
    fn the_goal_judges_chattering_against_what_the_plant_needs() {
        let robust = need(1.29);
        // Above 1.2 in the CI of CONTROL.md §9, 1.04 over perfect tracking: tracking, not
        // chattering.
        assert!(meets_goal(
            &run(5e-6, [1.32, 1.34, 1.33], 0),
            Some(&robust),
            1e-4
        ));
        // 1.6 / 1.29 = 1.24: torque activity the plant does not need.
        assert!(!meets_goal(
            &run(5e-6, [1.32, 1.6, 1.33], 0),
            Some(&robust),
            1e-4
        ));
        // Each other condition alone fails it.
        assert!(!meets_goal(&run(2e-4, [1.32; 3], 0), Some(&robust), 1e-4));
        assert!(!meets_goal(&run(5e-6, [1.32; 3], 1), Some(&robust), 1e-4));
        // Without a floor, chattering cannot be judged: not met.
        assert!(!meets_goal(&run(5e-6, [1.0; 3], 0), None, 1e-4));
        let ratio = ci_over_need(&run(5e-6, [1.29, 1.29, 2.58], 0), Some(&robust)).unwrap();
        assert_eq!(ratio, [1.0, 1.0, 2.0]);
    }
}
