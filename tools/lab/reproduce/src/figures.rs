//! PNG figures in the spirit of the paper's, drawn with plotters' bitmap backend and the font,
//! colours and helpers of [`delta_plot::figure`].
//!
//! Per (scenario, path, profile) combination:
//!
//! * `*_joints.png` (paper Figs. 3 and 7): q_d and q of every law per joint, then per law and
//!   joint the error e = q − q_d on its own scale;
//! * `*_torque.png` (paper Figs. 4 and 8): per law the applied torque of the three joints over the
//!   whole horizon with τ_id underneath, and a 50 ms window at full sample resolution that shows
//!   chattering as it is;
//! * `*_cartesian.png` (paper Fig. 6): the platform path in top and side view, and a zoom on a
//!   rounded corner (door) or on a stretch of the circle.
//!
//! and one `summary_rms_error.png`: the mean RMS joint error of every run on a log scale.
//!
//! Long signals are reduced to a min/max envelope per horizontal bucket before drawing, which
//! keeps every extreme (a chattering band stays a band) at a fraction of the points.

use super::table::sig;
use super::{Run, Session};
use anyhow::Result;
use delta_control::ControllerKind;
use delta_plot::figure::{
    self, Area, FONT, JOINT_COLORS, Line, PanelStyle, envelope, finite_bounds, register_font,
};
use delta_robot::{DeltaKinematics, Vector3};
use delta_sim::CycleRecord;
use delta_sim::metrics::CARTESIAN_STRIDE;
use delta_trajectory::Trajectory;
use plotters::prelude::*;
use std::ops::Range;
use std::path::PathBuf;

/// What a figure needs of one run, kept in memory while the runs go on.
#[derive(Debug, Default)]
pub struct Series {
    pub t: Vec<f64>,
    pub q_d: Vec<[f64; 3]>,
    pub q: Vec<[f64; 3]>,
    pub tau: Vec<[f64; 3]>,
    pub tau_id: Vec<[f64; 3]>,
    /// Every `CARTESIAN_STRIDE`-th sample: t [s], FK(q) [m], P_d [m].
    pub cart: Vec<(f64, [f64; 3], [f64; 3])>,
    pub b0_max: f64,
    pub b1_max: f64,
}

impl Series {
    pub fn with_capacity(n: usize) -> Series {
        Series {
            t: Vec::with_capacity(n),
            q_d: Vec::with_capacity(n),
            q: Vec::with_capacity(n),
            tau: Vec::with_capacity(n),
            tau_id: Vec::with_capacity(n),
            cart: Vec::with_capacity(n / CARTESIAN_STRIDE as usize + 1),
            b0_max: 0.0,
            b1_max: 0.0,
        }
    }

    pub fn push(&mut self, r: &CycleRecord, kinematics: &DeltaKinematics) {
        let a = |v: &Vector3<f64>| -> [f64; 3] { [v[0], v[1], v[2]] };
        self.t.push(r.t);
        self.q_d.push(a(&r.reference.q));
        self.q.push(a(&r.measured.q));
        self.tau.push(a(&r.tau));
        self.tau_id.push(a(&r.tau_id));
        if r.cycle.is_multiple_of(CARTESIAN_STRIDE)
            && let Ok(p) = kinematics.fk(&r.measured.q)
        {
            self.cart.push((r.t, a(&p), a(&r.p_d)));
        }
        self.b0_max = self.b0_max.max(r.b0);
        self.b1_max = self.b1_max.max(r.b1);
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FigureKind {
    Joints,
    Torque,
    Cartesian,
    Summary,
}

/// One PNG to render: a figure of one combination, or the summary of all.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FigureTask {
    pub combo: Option<usize>,
    pub kind: FigureKind,
}

impl FigureTask {
    /// The file, relative to the output directory.
    pub fn relative_path(&self, ctx: &Session) -> PathBuf {
        let name = match (self.combo, self.kind) {
            (Some(c), kind) => {
                let suffix = match kind {
                    FigureKind::Joints => "joints",
                    FigureKind::Torque => "torque",
                    FigureKind::Cartesian => "cartesian",
                    FigureKind::Summary => "summary",
                };
                format!("{}_{suffix}.png", ctx.combos[c].stem())
            }
            (None, _) => "summary_rms_error.png".to_string(),
        };
        PathBuf::from("figures").join(name)
    }
}

/// Every figure of the invocation, the summary first.
pub fn tasks(ctx: &Session) -> Vec<FigureTask> {
    let mut tasks = vec![FigureTask {
        combo: None,
        kind: FigureKind::Summary,
    }];
    for c in 0..ctx.combos.len() {
        for kind in [
            FigureKind::Joints,
            FigureKind::Torque,
            FigureKind::Cartesian,
        ] {
            tasks.push(FigureTask {
                combo: Some(c),
                kind,
            });
        }
    }
    tasks
}

/// Renders one figure; returns its path relative to the output directory.
pub fn render(ctx: &Session, runs: &[Run], task: &FigureTask) -> Result<PathBuf> {
    register_font()?;
    let relative = task.relative_path(ctx);
    let file = ctx.out.join(&relative);
    let of_combo = |c: usize| -> Vec<&Run> { runs.iter().filter(|r| r.combo == c).collect() };
    match (task.combo, task.kind) {
        (None, _) | (_, FigureKind::Summary) => summary(ctx, runs, &file)?,
        (Some(c), FigureKind::Joints) => joints(ctx, c, &of_combo(c), &file)?,
        (Some(c), FigureKind::Torque) => torque(ctx, c, &of_combo(c), &file)?,
        (Some(c), FigureKind::Cartesian) => cartesian(ctx, c, &of_combo(c), &file)?,
    }
    Ok(relative)
}

// --- Styling --------------------------------------------------------------------------------------

pub fn controller_color(kind: ControllerKind) -> RGBColor {
    match kind {
        ControllerKind::Pid => RGBColor(31, 119, 180),
        ControllerKind::Fopid => RGBColor(255, 127, 14),
        ControllerKind::Instsmc => RGBColor(44, 160, 44),
        ControllerKind::AbfNtsmc => RGBColor(214, 39, 40),
    }
}

const REFERENCE: RGBColor = RGBColor(150, 150, 150);
const INVERSE_DYNAMICS: RGBColor = RGBColor(40, 40, 40);
/// The panels of the per-combination figures.
const PANEL: PanelStyle = PanelStyle {
    caption: 19,
    margin: 8,
    margin_right: 18,
    x_label_area: 44,
    y_label_area: 86,
    tick_label: 14,
    axis_desc: 16,
    legend_label: 14,
    legend_margin: 8,
};
/// The summary's one panel: no caption, and its legend beside the plot in image coordinates.
const SUMMARY_PANEL: PanelStyle = PanelStyle {
    caption: 0,
    margin: 12,
    margin_right: 220,
    x_label_area: 70,
    y_label_area: 96,
    tick_label: 15,
    axis_desc: 17,
    legend_label: 17,
    legend_margin: 0,
};

/// Axes of a panel; `y: None` fits the data.
struct Axes {
    caption: String,
    x_desc: String,
    y_desc: String,
    x: Range<f64>,
    y: Option<Range<f64>>,
    /// Extra room above the data, as a fraction of its range (for a legend), when `y` is `None`.
    headroom: f64,
    legend: Option<SeriesLabelPosition>,
}

/// A line chart on `area`.
///
/// Lines up to 2 px wide are drawn as 1 px polylines (offset copies for 2 px): plotters fills a
/// wider polyline as one polygon, which leaves holes where a dense signal turns sharply
/// (chattering). Points closer than a pixel to the previous one are dropped first.
fn panel(area: &Area, axes: &Axes, lines: &[Line]) -> Result<()> {
    let y = axes.y.clone().unwrap_or_else(|| {
        let r = data_range(lines, &axes.x);
        (r.start)..(r.end + axes.headroom * (r.end - r.start))
    });
    let mut chart = PANEL
        .chart(area, &axes.caption)
        .build_cartesian_2d(axes.x.clone(), y.clone())?;
    let x_fmt = tick_formatter(&axes.x);
    let y_fmt = tick_formatter(&y);
    PANEL
        .mesh(&mut chart.configure_mesh())
        .x_desc(axes.x_desc.as_str())
        .y_desc(axes.y_desc.as_str())
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .x_labels(8)
        .y_labels(7)
        .draw()?;
    let (xr, yr) = (axes.x.clone(), y);
    let (w_px, h_px) = chart.plotting_area().dim_in_pixel();
    // Data units per pixel.
    let ux = (xr.end - xr.start) / f64::from(w_px.max(1));
    let uy = (yr.end - yr.start) / f64::from(h_px.max(1));
    for line in lines {
        let (stroke, offsets): (u32, &[(f64, f64)]) = match line.width {
            0 | 1 => (1, &[(0.0, 0.0)]),
            2 => (1, &[(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)]),
            w => (w, &[(0.0, 0.0)]),
        };
        let style = ShapeStyle::from(line.color).stroke_width(stroke);
        let mut pieces: Vec<Vec<(f64, f64)>> = clip_polyline(&line.points, &xr, &yr)
            .into_iter()
            .map(|p| thin(p, ux, uy))
            .collect();
        if pieces.is_empty() {
            // Nothing inside the window: keep the legend entry all the same.
            pieces.push(Vec::new());
        }
        let mut labelled = false;
        for piece in &pieces {
            if stroke > 1 {
                // One polygon per segment: a path that runs back over itself (the door path does,
                // every half cycle) would cancel out in a single polygon.
                chart.draw_series(
                    piece
                        .windows(2)
                        .map(|w| PathElement::new(vec![w[0], w[1]], style)),
                )?;
            }
            for (ox, oy) in offsets {
                // Thick lines were drawn above; this draws nothing but carries the legend entry.
                let shifted = piece
                    .iter()
                    .filter(|_| stroke == 1)
                    .map(|(x, y)| (x + ox * ux, y + oy * uy));
                let annotation = chart.draw_series(LineSeries::new(shifted, style))?;
                if !labelled && let Some(label) = &line.label {
                    let legend_style = ShapeStyle::from(line.color).stroke_width(3);
                    annotation.label(label.as_str()).legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 26, y)], legend_style)
                    });
                }
                labelled = true;
            }
        }
    }
    if let Some(position) = axes.legend.clone() {
        PANEL.legend(&mut chart, position)?;
    }
    Ok(())
}

/// Drops the points less than one pixel from the last one kept (the last point always stays).
fn thin(points: Vec<(f64, f64)>, ux: f64, uy: f64) -> Vec<(f64, f64)> {
    if points.len() <= 2 || !(ux > 0.0 && uy > 0.0) {
        return points;
    }
    let mut out: Vec<(f64, f64)> = Vec::with_capacity(points.len());
    let last = points.len() - 1;
    for (i, p) in points.iter().enumerate() {
        match out.last() {
            Some(q) if i != last => {
                let (dx, dy) = ((p.0 - q.0) / ux, (p.1 - q.1) / uy);
                if dx * dx + dy * dy >= 1.0 {
                    out.push(*p);
                }
            }
            _ => out.push(*p),
        }
    }
    out
}

/// The y range of the points whose x lies in `x`, padded by 6 %; never empty.
fn data_range(lines: &[Line], x: &Range<f64>) -> Range<f64> {
    let inside = lines
        .iter()
        .flat_map(|l| l.points.iter())
        .filter(|p| p.0 >= x.start && p.0 <= x.end)
        .map(|p| p.1);
    let Some((lo, hi)) = finite_bounds(inside) else {
        return -1.0..1.0;
    };
    let span = hi - lo;
    let pad = if span > 0.0 {
        0.06 * span
    } else {
        (lo.abs() * 1e-3).max(1e-12)
    };
    (lo - pad)..(hi + pad)
}

/// Tick labels with as many decimals as the tick spacing needs, in exponent form for very small
/// or very large values.
fn tick_formatter(range: &Range<f64>) -> impl Fn(&f64) -> String + use<> {
    let span = (range.end - range.start).abs().max(f64::MIN_POSITIVE);
    let magnitude = range.start.abs().max(range.end.abs());
    let step = span / 7.0;
    let scientific = magnitude > 0.0 && !(1e-2..1e5).contains(&magnitude);
    let fixed_decimals = (-step.log10().floor()).clamp(0.0, 8.0) as usize;
    let sci_decimals = ((magnitude / step).log10().ceil()).clamp(1.0, 4.0) as usize;
    move |v: &f64| {
        if scientific {
            if v.abs() < step * 1e-6 {
                "0".to_string()
            } else {
                format!("{v:.sci_decimals$e}")
            }
        } else {
            // `+ 0.0` avoids "-0.00".
            format!("{:.fixed_decimals$}", v + 0.0)
        }
    }
}

/// Splits a polyline into the pieces inside the rectangle, cutting segments at its border
/// (Liang–Barsky). Non-finite points break the line.
fn clip_polyline(points: &[(f64, f64)], x: &Range<f64>, y: &Range<f64>) -> Vec<Vec<(f64, f64)>> {
    let mut pieces = Vec::new();
    let mut current: Vec<(f64, f64)> = Vec::new();
    let mut flush = |current: &mut Vec<(f64, f64)>| {
        if current.len() >= 2 {
            pieces.push(std::mem::take(current));
        } else {
            current.clear();
        }
    };
    let inside = |p: (f64, f64)| p.0 >= x.start && p.0 <= x.end && p.1 >= y.start && p.1 <= y.end;
    if points.len() == 1 && inside(points[0]) {
        return vec![vec![points[0], points[0]]];
    }
    for w in points.windows(2) {
        let (a, b) = (w[0], w[1]);
        if !(a.0.is_finite() && a.1.is_finite() && b.0.is_finite() && b.1.is_finite()) {
            flush(&mut current);
            continue;
        }
        match clip_segment(a, b, x, y) {
            Some((ca, cb)) => {
                if current.last() != Some(&ca) {
                    flush(&mut current);
                    current.push(ca);
                }
                current.push(cb);
                if cb != b {
                    flush(&mut current);
                }
            }
            None => flush(&mut current),
        }
    }
    flush(&mut current);
    pieces
}

fn clip_segment(
    a: (f64, f64),
    b: (f64, f64),
    x: &Range<f64>,
    y: &Range<f64>,
) -> Option<((f64, f64), (f64, f64))> {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [
        (-dx, a.0 - x.start),
        (dx, x.end - a.0),
        (-dy, a.1 - y.start),
        (dy, y.end - a.1),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
        }
    }
    if t0 > t1 {
        return None;
    }
    let at = |t: f64| {
        if t == 0.0 {
            a
        } else if t == 1.0 {
            b
        } else {
            (a.0 + t * dx, a.1 + t * dy)
        }
    };
    Some((at(t0), at(t1)))
}

fn time_axis(ctx: &Session) -> Range<f64> {
    0.0..ctx.duration_s
}

// --- Joint tracking and error (paper Figs. 3 and 7) -----------------------------------------------

fn joints(ctx: &Session, c: usize, runs: &[&Run], file: &std::path::Path) -> Result<()> {
    let combo = &ctx.combos[c];
    let root = figure::blank(file, (1800, 1750))?;
    let root = root.margin(10, 4, 4, 4).titled(
        &format!(
            "Joint tracking and error, {} (cf. paper Figs. 3 and 7)",
            combo.label()
        ),
        (FONT, 26),
    )?;
    let rows = root.split_evenly((1 + runs.len(), 3));
    for (j, area) in rows.iter().take(3).enumerate() {
        let mut lines = Vec::new();
        if let Some(first) = runs.first() {
            let s = &first.series;
            lines.push(
                Line::new(
                    REFERENCE,
                    6,
                    envelope(0..s.t.len(), 900, |i| (s.t[i], s.q_d[i][j])),
                )
                .labelled("reference q_d"),
            );
        }
        for run in runs {
            let s = &run.series;
            lines.push(
                Line::new(
                    controller_color(run.controller),
                    2,
                    envelope(0..s.t.len(), 900, |i| (s.t[i], s.q[i][j])),
                )
                .labelled(run.controller.display_name()),
            );
        }
        panel(
            area,
            &Axes {
                caption: format!("joint {}: angle q{} and reference", j + 1, j + 1),
                x_desc: "t [s]".into(),
                y_desc: format!("q{} [rad]", j + 1),
                x: time_axis(ctx),
                y: None,
                headroom: if j == 0 { 0.45 } else { 0.0 },
                legend: (j == 0).then_some(SeriesLabelPosition::UpperRight),
            },
            &lines,
        )?;
    }
    for (r, run) in runs.iter().enumerate() {
        let s = &run.series;
        for j in 0..3 {
            let rms = run
                .metrics()
                .map_or("failed".to_string(), |m| sig(m.rms_error_rad[j]));
            let line = Line::new(
                controller_color(run.controller),
                2,
                envelope(0..s.t.len(), 900, |i| (s.t[i], s.q[i][j] - s.q_d[i][j])),
            );
            panel(
                &rows[3 * (r + 1) + j],
                &Axes {
                    caption: format!(
                        "{}: error e{} = q{} − q_d{} (RMS {rms} rad)",
                        run.controller.display_name(),
                        j + 1,
                        j + 1,
                        j + 1
                    ),
                    x_desc: "t [s]".into(),
                    y_desc: format!("e{} [rad]", j + 1),
                    x: time_axis(ctx),
                    y: None,
                    headroom: 0.0,
                    legend: None,
                },
                &[line],
            )?;
        }
    }
    root.present()?;
    Ok(())
}

// --- Torque (paper Figs. 4 and 8) -----------------------------------------------------------------

/// Length of the full-resolution torque window [s].
const ZOOM_WINDOW_S: f64 = 0.05;

/// Start of the full-resolution torque window: a quarter second into the move that starts at
/// half the horizon (the lift/transfer phase of the door path), inside the horizon.
pub fn torque_window(duration_s: f64) -> Range<f64> {
    let start = (0.5 * duration_s + 0.25)
        .min(duration_s - ZOOM_WINDOW_S)
        .max(0.0);
    start..(start + ZOOM_WINDOW_S).min(duration_s)
}

fn torque(ctx: &Session, c: usize, runs: &[&Run], file: &std::path::Path) -> Result<()> {
    let combo = &ctx.combos[c];
    let root = figure::blank(file, (1800, 1600))?;
    let root = root.margin(10, 4, 4, 4).titled(
        &format!(
            "Applied joint torque, {} (cf. paper Figs. 4 and 8)",
            combo.label()
        ),
        (FONT, 26),
    )?;
    let rows = root.split_evenly((runs.len().max(1), 1));
    let window = torque_window(ctx.duration_s);
    for (r, run) in runs.iter().enumerate() {
        let s = &run.series;
        let (full, zoom) = rows[r].split_horizontally(1180);
        let summary = run.metrics().map_or("failed".to_string(), |m| {
            format!(
                "RMS {} / {} / {} N·m, CI {} / {} / {}",
                sig(m.rms_torque_nm[0]),
                sig(m.rms_torque_nm[1]),
                sig(m.rms_torque_nm[2]),
                sig(m.ci[0]),
                sig(m.ci[1]),
                sig(m.ci[2])
            )
        });
        let torque_lines = |range: Range<usize>, buckets: usize, labels: bool| {
            let mut lines = Vec::new();
            for j in 0..3 {
                let l = Line::new(
                    INVERSE_DYNAMICS,
                    1,
                    envelope(range.clone(), buckets, |i| (s.t[i], s.tau_id[i][j])),
                );
                lines.push(if labels && j == 0 {
                    l.labelled("τ_id (inverse dynamics)")
                } else {
                    l
                });
            }
            for (j, color) in JOINT_COLORS.iter().enumerate() {
                let l = Line::new(
                    *color,
                    2,
                    envelope(range.clone(), buckets, |i| (s.t[i], s.tau[i][j])),
                );
                lines.push(if labels {
                    l.labelled(format!("τ{} joint {}", j + 1, j + 1))
                } else {
                    l
                });
            }
            lines
        };
        panel(
            &full,
            &Axes {
                caption: format!("{}: τ applied, {summary}", run.controller.display_name()),
                x_desc: "t [s]".into(),
                y_desc: "τ [N·m]".into(),
                x: time_axis(ctx),
                y: None,
                headroom: if r == 0 { 0.4 } else { 0.0 },
                legend: (r == 0).then_some(SeriesLabelPosition::UpperRight),
            },
            &torque_lines(0..s.t.len(), 1000, true),
        )?;
        let period = ctx.config.cell.control_period_s;
        let i0 = ((window.start / period).round() as usize).min(s.t.len());
        let i1 = ((window.end / period).round() as usize + 1).min(s.t.len());
        panel(
            &zoom,
            &Axes {
                caption: format!("zoom {:.3}–{:.3} s, every sample", window.start, window.end),
                x_desc: "t [s]".into(),
                y_desc: "τ [N·m]".into(),
                x: window.clone(),
                y: None,
                headroom: 0.0,
                legend: None,
            },
            &torque_lines(i0..i1, usize::MAX / 4, false),
        )?;
    }
    root.present()?;
    Ok(())
}

// --- Cartesian path (paper Fig. 6) ----------------------------------------------------------------

/// Where the figure looks at the path: two in-plane axes of the side view and a zoom centre.
struct View {
    /// Horizontal axis of the side view as (origin, unit direction) in the x-y plane [m].
    side_axis: (Vector3<f64>, Vector3<f64>),
    side_name: &'static str,
    /// The zoom looks at the side view (door) or at the top view (circle).
    zoom_in_side_view: bool,
    /// Time of the zoom centre and half-width of the time slice shown there [s].
    zoom_t: f64,
    zoom_dt: f64,
    zoom_caption: &'static str,
}

fn view(trajectory: &Trajectory, duration_s: f64) -> View {
    match trajectory {
        Trajectory::Door(d) => {
            let start = Vector3::from(d.start_m);
            let mut dir = Vector3::from(d.end_m) - start;
            dir[2] = 0.0;
            let dir = if dir.norm() > 0.0 {
                dir / dir.norm()
            } else {
                Vector3::x()
            };
            // The corner between lift and transfer, 0.3 move-times into the move that starts at
            // (or just before) half the horizon, so the loop has settled.
            let moves = ((0.5 * duration_s) / d.cycle_s()).floor();
            let mut t = moves * d.cycle_s() + 0.3 * d.move_s;
            if t > duration_s {
                t = 0.3 * d.move_s;
            }
            View {
                side_axis: (start, dir),
                side_name: "s along the transfer [mm]",
                zoom_in_side_view: true,
                zoom_t: t.min(duration_s),
                zoom_dt: 0.25 * d.move_s,
                zoom_caption: "zoom: rounded corner (lift → transfer), side view",
            }
        }
        Trajectory::Circle(c) => View {
            side_axis: (Vector3::from(c.centre_m), Vector3::x()),
            side_name: "x [mm]",
            zoom_in_side_view: false,
            zoom_t: 0.5 * duration_s,
            zoom_dt: 0.1,
            zoom_caption: "zoom: top view around the point at half the horizon",
        },
    }
}

/// Widens the smaller of two ranges so that one unit spans the same number of pixels on both
/// axes of a plot of `pixels` (width, height).
fn equal_aspect(x: Range<f64>, y: Range<f64>, pixels: (f64, f64)) -> (Range<f64>, Range<f64>) {
    let (wx, wy) = (x.end - x.start, y.end - y.start);
    let scale = (wx / pixels.0).max(wy / pixels.1);
    let (cx, cy) = (0.5 * (x.start + x.end), 0.5 * (y.start + y.end));
    let (hx, hy) = (0.5 * scale * pixels.0, 0.5 * scale * pixels.1);
    ((cx - hx)..(cx + hx), (cy - hy)..(cy + hy))
}

/// The bounding box of the finite points, each axis padded by 6 % of its own span (at least
/// 1e-3 units, so a flat line keeps a visible band).
fn padded_bounds(points: impl Iterator<Item = (f64, f64)>) -> (Range<f64>, Range<f64>) {
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for (x, y) in points.filter(|p| p.0.is_finite() && p.1.is_finite()) {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if !x0.is_finite() {
        return (-1.0..1.0, -1.0..1.0);
    }
    let pad = |span: f64| 0.06 * span.max(1e-3);
    let (px, py) = (pad(x1 - x0), pad(y1 - y0));
    ((x0 - px)..(x1 + px), (y0 - py)..(y1 + py))
}

fn cartesian(ctx: &Session, c: usize, runs: &[&Run], file: &std::path::Path) -> Result<()> {
    let combo = &ctx.combos[c];
    let v = view(&combo.trajectory, ctx.duration_s);
    let (size_w, size_h) = (1950u32, 760u32);
    let root = figure::blank(file, (size_w, size_h))?;
    let root = root.margin(10, 4, 4, 4).titled(
        &format!(
            "Platform path, {} (cf. paper Fig. 6); positions in mm",
            combo.label()
        ),
        (FONT, 26),
    )?;
    let panels = root.split_evenly((1, 3));
    // Approximate plotting area of one panel (panel less label areas, caption and margins).
    let plot_px = (
        f64::from(size_w) / 3.0 - 86.0 - 26.0,
        f64::from(size_h) - 40.0 - 44.0 - 40.0 - 16.0,
    );
    let mm = |p: &[f64; 3]| Vector3::new(p[0], p[1], p[2]) * 1000.0;
    let (origin, dir) = v.side_axis;
    let side = |p: &[f64; 3]| -> (f64, f64) {
        let p = Vector3::new(p[0], p[1], p[2]);
        (1000.0 * (p - origin).dot(&dir), 1000.0 * p[2])
    };
    let top = |p: &[f64; 3]| -> (f64, f64) {
        let m = mm(p);
        (m[0], m[1])
    };
    let reference: Vec<&(f64, [f64; 3], [f64; 3])> = runs
        .first()
        .map(|r| r.series.cart.iter().collect())
        .unwrap_or_default();
    let lines_for = |project: &dyn Fn(&[f64; 3]) -> (f64, f64), t_window: Option<(f64, f64)>| {
        let keep = |t: f64| t_window.is_none_or(|(a, b)| t >= a && t <= b);
        let mut lines = vec![
            Line::new(
                REFERENCE,
                7,
                reference
                    .iter()
                    .filter(|s| keep(s.0))
                    .map(|s| project(&s.2))
                    .collect(),
            )
            .labelled("reference P_d"),
        ];
        for run in runs {
            lines.push(
                Line::new(
                    controller_color(run.controller),
                    2,
                    run.series
                        .cart
                        .iter()
                        .filter(|s| keep(s.0))
                        .map(|s| project(&s.1))
                        .collect(),
                )
                .labelled(run.controller.display_name()),
            );
        }
        lines
    };

    // Top view.
    let top_lines = lines_for(&top, None);
    let (x, y) = padded_bounds(top_lines.iter().flat_map(|l| l.points.iter().copied()));
    let (x, y) = equal_aspect(x, y, plot_px);
    panel(
        &panels[0],
        &Axes {
            caption: "top view".into(),
            x_desc: "x [mm]".into(),
            y_desc: "y [mm]".into(),
            x,
            y: Some(y),
            headroom: 0.0,
            legend: Some(SeriesLabelPosition::UpperLeft),
        },
        &top_lines,
    )?;

    // Side view.
    let side_lines = lines_for(&side, None);
    let (x, y) = padded_bounds(side_lines.iter().flat_map(|l| l.points.iter().copied()));
    panel(
        &panels[1],
        &Axes {
            caption: "side view".into(),
            x_desc: v.side_name.into(),
            y_desc: "z [mm]".into(),
            x,
            y: Some(y),
            headroom: 0.0,
            legend: None,
        },
        &side_lines,
    )?;

    // Zoom: centred on the reference at zoom_t, wide enough to show the largest deviation of
    // any law over that time slice.
    let project: &dyn Fn(&[f64; 3]) -> (f64, f64) = if v.zoom_in_side_view { &side } else { &top };
    let slice = (v.zoom_t - v.zoom_dt, v.zoom_t + v.zoom_dt);
    let centre = reference
        .iter()
        .min_by(|a, b| (a.0 - v.zoom_t).abs().total_cmp(&(b.0 - v.zoom_t).abs()))
        .map(|s| project(&s.2));
    let mut deviation_mm: f64 = 0.0;
    for run in runs {
        for s in run
            .series
            .cart
            .iter()
            .filter(|s| s.0 >= slice.0 && s.0 <= slice.1)
        {
            let d = (mm(&s.1) - mm(&s.2)).norm();
            if d.is_finite() {
                deviation_mm = deviation_mm.max(d);
            }
        }
    }
    let half = (1.4 * deviation_mm).clamp(0.2, 40.0);
    let (cx, cy) = centre.unwrap_or((0.0, 0.0));
    let (x, y) = equal_aspect((cx - half)..(cx + half), (cy - half)..(cy + half), plot_px);
    let (x_desc, y_desc) = if v.zoom_in_side_view {
        (v.side_name, "z [mm]")
    } else {
        ("x [mm]", "y [mm]")
    };
    panel(
        &panels[2],
        &Axes {
            caption: format!(
                "{} (t = {:.2}–{:.2} s)",
                v.zoom_caption,
                slice.0.max(0.0),
                slice.1.min(ctx.duration_s)
            ),
            x_desc: x_desc.into(),
            y_desc: y_desc.into(),
            x,
            y: Some(y),
            headroom: 0.0,
            legend: None,
        },
        &lines_for(project, Some(slice)),
    )?;
    root.present()?;
    Ok(())
}

// --- Summary --------------------------------------------------------------------------------------

fn summary(ctx: &Session, runs: &[Run], file: &std::path::Path) -> Result<()> {
    let groups = ctx.combos.len().max(1);
    let width = (360 + 300 * groups as u32).min(4000);
    let root0 = figure::blank(file, (width, 720))?;
    let root = root0.margin(10, 4, 4, 4).titled(
        &format!(
            "Mean RMS joint tracking error of every run ({} s per run)",
            ctx.duration_s
        ),
        (FONT, 26),
    )?;
    let values: Vec<f64> = runs
        .iter()
        .filter_map(|r| r.metrics())
        .map(|m| super::reference::mean(&m.rms_error_rad))
        .filter(|v| v.is_finite() && *v > 0.0)
        .collect();
    let lo = values.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let (lo, hi) = if lo.is_finite() {
        (
            10f64.powf(lo.log10().floor()),
            10f64.powf(hi.log10().ceil().max(lo.log10().floor() + 1.0)),
        )
    } else {
        (1e-9, 1.0)
    };
    let mut chart = SUMMARY_PANEL
        .frame(&root)
        .build_cartesian_2d(0.0..groups as f64, (lo..hi).log_scale())?;
    SUMMARY_PANEL
        .mesh(&mut chart.configure_mesh())
        .disable_x_mesh()
        .x_labels(0)
        .y_desc("mean over joints of RMS e_i [rad] (log scale)")
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .draw()?;
    let anchor = |h, v| plotters::style::text_anchor::Pos::new(h, v);
    use plotters::style::text_anchor::{HPos, VPos};
    let value_style =
        TextStyle::from((FONT, 13).into_font()).pos(anchor(HPos::Center, VPos::Bottom));
    for (k, kind) in ControllerKind::ALL.iter().enumerate() {
        let color = controller_color(*kind);
        let bars: Vec<(f64, f64)> = runs
            .iter()
            .filter(|r| r.controller == *kind)
            .filter_map(|r| {
                let v = super::reference::mean(&r.metrics()?.rms_error_rad);
                (v.is_finite() && v > 0.0).then_some((r.combo as f64 + 0.1 + 0.2 * k as f64, v))
            })
            .collect();
        chart.draw_series(
            bars.iter()
                .map(|&(x0, v)| Rectangle::new([(x0, lo), (x0 + 0.18, v)], color.filled())),
        )?;
        chart.draw_series(
            bars.iter()
                .map(|&(x0, v)| Text::new(sig(v), (x0 + 0.09, v), value_style.clone())),
        )?;
    }
    // Legend to the right of the plot, in image coordinates.
    let (x_px, y_px) = chart.plotting_area().get_pixel_range();
    for (k, kind) in ControllerKind::ALL.iter().enumerate() {
        let (x, y) = (x_px.end + 24, y_px.start + 12 + 30 * k as i32);
        root0.draw(&Rectangle::new(
            [(x, y), (x + 20, y + 20)],
            controller_color(*kind).filled(),
        ))?;
        root0.draw(&Text::new(
            kind.display_name(),
            (x + 30, y + 10),
            TextStyle::from((FONT, 17).into_font()).pos(anchor(HPos::Left, VPos::Center)),
        ))?;
    }
    // Group labels under the axis, in image coordinates.
    for (i, combo) in ctx.combos.iter().enumerate() {
        let (px, py) = chart.backend_coord(&(i as f64 + 0.5, lo));
        for (n, text) in [
            format!("{} / {}", combo.scenario, combo.path),
            combo.profile.clone(),
        ]
        .iter()
        .enumerate()
        {
            root0.draw(&Text::new(
                text.clone(),
                (px, py + 10 + 22 * n as i32),
                TextStyle::from((FONT, 17).into_font()).pos(anchor(HPos::Center, VPos::Top)),
            ))?;
        }
    }
    root0.present()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clipping_cuts_at_the_border() {
        let pieces = clip_polyline(
            &[(-1.0, 0.5), (0.5, 0.5), (0.5, 2.0), (0.8, 0.2)],
            &(0.0..1.0),
            &(0.0..1.0),
        );
        assert_eq!(pieces.len(), 2);
        assert_eq!(pieces[0], vec![(0.0, 0.5), (0.5, 0.5), (0.5, 1.0)]);
        assert_eq!(pieces[1].last(), Some(&(0.8, 0.2)));
        assert!(clip_polyline(&[(2.0, 2.0), (3.0, 3.0)], &(0.0..1.0), &(0.0..1.0)).is_empty());
    }

    #[test]
    fn equal_aspect_widens_the_short_side() {
        let (x, y) = equal_aspect(0.0..100.0, 0.0..10.0, (500.0, 500.0));
        assert_eq!(x, 0.0..100.0);
        assert_eq!(y, -45.0..55.0);
    }

    #[test]
    fn torque_window_stays_inside_the_horizon() {
        let w = torque_window(10.0);
        assert!((w.start - 5.25).abs() < 1e-12 && (w.end - 5.3).abs() < 1e-12);
        let w = torque_window(0.02);
        assert!(w.start == 0.0 && w.end == 0.02);
    }
}
