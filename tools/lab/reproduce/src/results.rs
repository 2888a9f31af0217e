//! The files of the runs: one CSV per run, streamed while it runs, and `results.json`.

use super::{Run, Session};
use delta_sim::CycleRecord;
use serde::Serialize;
use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::Path;

/// Columns of a run's CSV file: one row per control sample, SI units, e = q − q_d (the sign of
/// the sliding-mode laws), τ the saturated torque actually applied, s the law's sliding variable
/// (σ for INSTSMC, s for ABF-NTSMC, 0 for PID and FOPID), B̂0 and B̂1 the ABF-NTSMC estimates.
pub const CSV_HEADER: &str = "t,q_d1,q_d2,q_d3,q1,q2,q3,e1,e2,e3,tau1,tau2,tau3,\
qdot1,qdot2,qdot3,tau_id1,tau_id2,tau_id3,s1,s2,s3,b0,b1";

/// A buffered CSV file written row by row from inside the simulation's callback. The callback
/// cannot return an error, so the first one is kept and returned by [`CsvWriter::finish`].
pub struct CsvWriter {
    out: BufWriter<File>,
    line: Vec<u8>,
    error: Option<io::Error>,
}

impl CsvWriter {
    pub fn create(path: &Path) -> io::Result<CsvWriter> {
        let mut out = BufWriter::with_capacity(1 << 18, File::create(path)?);
        out.write_all(CSV_HEADER.as_bytes())?;
        out.write_all(b"\n")?;
        Ok(CsvWriter {
            out,
            line: Vec::with_capacity(512),
            error: None,
        })
    }

    pub fn row(&mut self, r: &CycleRecord) {
        if self.error.is_some() {
            return;
        }
        self.line.clear();
        let e = r.measured.q - r.reference.q;
        push_number(&mut self.line, r.t);
        for v in [
            &r.reference.q,
            &r.measured.q,
            &e,
            &r.tau,
            &r.measured.qdot,
            &r.tau_id,
            &r.sliding,
        ] {
            for x in v.iter() {
                self.line.push(b',');
                push_number(&mut self.line, *x);
            }
        }
        for x in [r.b0, r.b1] {
            self.line.push(b',');
            push_number(&mut self.line, x);
        }
        self.line.push(b'\n');
        if let Err(e) = self.out.write_all(&self.line) {
            self.error = Some(e);
        }
    }

    pub fn finish(mut self) -> io::Result<()> {
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        self.out.flush()
    }
}

/// Appends the shortest text that reads back as the same f64 (`1e-7`, `0.25`, `3.0`), by
/// serde_json's float formatter: the `{}` of `std::fmt` gives the same values but cost about
/// 22 000 instructions per row, as much as the plant step (callgrind). JSON has no non-finite
/// numbers, so those are written as `NaN`, `inf` and `-inf`, as `{}` writes them.
fn push_number(line: &mut Vec<u8>, x: f64) {
    use serde_json::ser::Formatter;
    if x.is_finite() {
        // Writing into a Vec cannot fail.
        let _ = serde_json::ser::CompactFormatter.write_f64(line, x);
    } else {
        let _ = write!(line, "{x}");
    }
}

/// One object of `results.json`. The metric fields are `null` for a run that failed (`error`
/// then says why) and for a value that is not finite.
#[derive(Debug, Serialize)]
pub struct RunResult<'a> {
    pub scenario: &'a str,
    pub path: &'a str,
    pub profile: &'a str,
    /// `PID`, `FOPID`, `INSTSMC` or `ABF-NTSMC`.
    pub controller: &'static str,
    /// Per joint, CONTROL.md §9 [rad].
    pub rms_error_rad: Option<[f64; 3]>,
    pub max_error_rad: Option<[f64; 3]>,
    /// RMS of the applied (saturated) torque [N·m].
    pub rms_torque_nm: Option<[f64; 3]>,
    /// RMS of τ − τ_id [N·m].
    pub rms_correction_nm: Option<[f64; 3]>,
    /// Total variation Σ|τ_k − τ_{k−1}| [N·m].
    pub tv_nm: Option<[f64; 3]>,
    /// Chattering index TV(τ)/TV(τ_id).
    pub ci: Option<[f64; 3]>,
    /// RMS of |FK(q) − P_d| over every 10th sample [mm].
    pub cart_rms_mm: Option<f64>,
    /// Wall time of the run, CSV streaming included [s].
    pub wall_s: f64,
    /// Requested horizon [s].
    pub duration_s: f64,
    /// Simulated time covered [s] (less than `duration_s` only if the run failed).
    pub simulated_s: f64,
    pub sim_s_per_wall_s: f64,
    /// Control samples evaluated.
    pub cycles: Option<u64>,
    /// TV of the inverse-dynamics torque along the reference, the CI's denominator [N·m].
    pub tv_id_nm: Option<[f64; 3]>,
    /// Whether every error, torque and rate of the run was finite.
    pub all_finite: Option<bool>,
    /// Cartesian samples whose measured q could not be assembled.
    pub cart_failures: Option<u64>,
    /// Largest ABF-NTSMC estimates B̂0, B̂1 over the run (0 for the other laws).
    pub b0_max: f64,
    pub b1_max: f64,
    /// The run's CSV file, relative to the output directory.
    pub csv: String,
    pub error: Option<String>,
}

impl<'a> RunResult<'a> {
    pub fn new(ctx: &'a Session, run: &'a Run) -> RunResult<'a> {
        let combo = &ctx.combos[run.combo];
        let m = run.metrics();
        RunResult {
            scenario: &combo.scenario,
            path: &combo.path,
            profile: &combo.profile,
            controller: run.controller.display_name(),
            rms_error_rad: m.map(|m| m.rms_error_rad),
            max_error_rad: m.map(|m| m.max_error_rad),
            rms_torque_nm: m.map(|m| m.rms_torque_nm),
            rms_correction_nm: m.map(|m| m.rms_correction_nm),
            tv_nm: m.map(|m| m.tv_nm),
            ci: m.map(|m| m.ci),
            cart_rms_mm: m.map(|m| m.cart_rms_mm),
            wall_s: run.wall_s,
            duration_s: ctx.duration_s,
            simulated_s: run.simulated_s,
            sim_s_per_wall_s: run.simulated_s / run.wall_s.max(1e-9),
            cycles: m.map(|m| m.cycles),
            tv_id_nm: m.map(|m| m.tv_id_nm),
            all_finite: m.map(|m| m.all_finite),
            cart_failures: m.map(|m| m.cart_failures),
            b0_max: run.series.b0_max,
            b1_max: run.series.b1_max,
            csv: run.csv.to_string_lossy().into_owned(),
            error: run.outcome.as_ref().err().cloned(),
        }
    }
}

pub fn write_json(path: &Path, ctx: &Session, runs: &[Run]) -> anyhow::Result<()> {
    let rows: Vec<RunResult> = runs.iter().map(|r| RunResult::new(ctx, r)).collect();
    let mut out = BufWriter::new(File::create(path)?);
    serde_json::to_writer_pretty(&mut out, &rows)?;
    out.write_all(b"\n")?;
    out.flush()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::push_number;

    /// Every value reads back as the very same f64 (the CSV keeps full precision), and the
    /// non-finite ones are spelled as Rust parses them.
    #[test]
    fn numbers_read_back_bit_for_bit() {
        let mut state = 9u64;
        let mut values = vec![
            0.0,
            -0.0,
            1.0,
            0.0005,
            1e-7,
            -2.5e-300,
            f64::MIN_POSITIVE,
            f64::MAX,
            123_456_789.125,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        for _ in 0..10_000 {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            values.push(f64::from_bits(state));
        }
        for x in values {
            let mut line = Vec::new();
            push_number(&mut line, x);
            let text = String::from_utf8(line).unwrap();
            let back: f64 = text.parse().unwrap_or_else(|e| panic!("{text}: {e}"));
            if x.is_nan() {
                assert!(back.is_nan(), "{text}");
            } else {
                assert_eq!(back.to_bits(), x.to_bits(), "{x:e} written as {text}");
            }
        }
    }
}
