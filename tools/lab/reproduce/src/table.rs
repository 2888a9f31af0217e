//! The Table-2-style summary of one combination, as printed on stdout.

use super::reference::paper_row;
use super::{Combo, Run, Session};
use std::fmt::Write as _;

/// `x` with three significant digits: fixed for 0.01 <= |x| < 10 000, else `1.23e-4`.
pub fn sig(x: f64) -> String {
    if !x.is_finite() {
        return format!("{x}");
    }
    if x == 0.0 {
        return "0".into();
    }
    let a = x.abs();
    if (0.01..10_000.0).contains(&a) {
        let decimals = (2 - a.log10().floor() as i32).max(0) as usize;
        format!("{x:.decimals$}")
    } else {
        format!("{x:.2e}")
    }
}

fn joints(v: &[f64; 3], width: usize, f: impl Fn(f64) -> String) -> String {
    v.iter()
        .map(|x| format!("{:>width$}", f(*x)))
        .collect::<Vec<_>>()
        .join(" ")
}

/// The table of one combination's runs (in the order of `ControllerKind::ALL`).
pub fn console(ctx: &Session, combo: &Combo, runs: &[&Run]) -> String {
    let mut s = String::new();
    let cycles = (ctx.duration_s / ctx.config.cell.control_period_s).round();
    let _ = writeln!(
        s,
        "== {}: {} s, {cycles} samples; measured beside the paper's Table 2 ==",
        combo.label(),
        ctx.duration_s
    );
    let w = 9;
    let head3 = |w: usize| format!("{:>w$} {:>w$} {:>w$}", "1#", "2#", "3#");
    let _ = writeln!(
        s,
        "{:<10} {:<29} {:<20} | {:<29} {:<20}",
        "", "RMS error e_i [rad]", "paper Table 2", "RMS torque [N·m]", "paper Table 2 *"
    );
    let _ = writeln!(
        s,
        "{:<10} {} {} | {} {}",
        "controller",
        head3(w),
        head3(6),
        head3(w),
        head3(6)
    );
    for run in runs {
        let name = run.controller.display_name();
        let paper = paper_row(run.controller);
        match &run.outcome {
            Ok(m) => {
                let _ = writeln!(
                    s,
                    "{name:<10} {} {} | {} {}",
                    joints(&m.rms_error_rad, w, sig),
                    joints(&paper.rms_error_rad, 6, |x| format!("{x:.4}")),
                    joints(&m.rms_torque_nm, w, sig),
                    joints(&paper.rms_torque_nm, 6, |x| format!("{x:.4}")),
                );
            }
            Err(e) => {
                let _ = writeln!(s, "{name:<10} FAILED: {e}");
            }
        }
    }
    let _ = writeln!(
        s,
        "{:<10} {:<29} | {:<29} | {:<29} | {:<29} | Cart. RMS",
        "", "max |e_i| [rad]", "RMS τ − τ_id [N·m]", "TV(τ) [N·m]", "chattering index CI"
    );
    let _ = writeln!(
        s,
        "{:<10} {} | {} | {} | {} | {:>9}",
        "controller",
        head3(w),
        head3(w),
        head3(w),
        head3(w),
        "[mm]"
    );
    for run in runs {
        let Some(m) = run.metrics() else { continue };
        let finite = if m.all_finite {
            ""
        } else {
            "  NON-FINITE VALUES"
        };
        let _ = writeln!(
            s,
            "{:<10} {} | {} | {} | {} | {:>9}{finite}",
            run.controller.display_name(),
            joints(&m.max_error_rad, w, sig),
            joints(&m.rms_correction_nm, w, sig),
            joints(&m.tv_nm, w, sig),
            joints(&m.ci, w, sig),
            sig(m.cart_rms_mm)
        );
    }
    let _ = writeln!(
        s,
        "* the paper's RMS torques (0.002-0.012 N·m) are not physically comparable (CONTROL.md §12.19); its error \
         column says \"m\", the values are rad."
    );
    s
}

#[cfg(test)]
mod tests {
    use super::sig;

    #[test]
    fn three_significant_digits() {
        assert_eq!(sig(5.2812e-2), "0.0528");
        assert_eq!(sig(2.85e-7), "2.85e-7");
        assert_eq!(sig(23.456), "23.5");
        assert_eq!(sig(534.2), "534");
        assert_eq!(sig(0.0), "0");
        assert_eq!(sig(-1.5), "-1.50");
        assert_eq!(sig(f64::NAN), "NaN");
    }
}
