//! The per-cycle trace of `--trace FILE`: preallocated, written to during the cycles, written out
//! as CSV when the controller ends.

use std::io::Write;
use std::path::Path;

/// One computed cycle: the torque, the measured position and the reference (position and rate),
/// which is what `deltactl run` needs to find station arrivals and their errors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TraceRow {
    pub cycle: u64,
    pub tau: [f64; 3],
    pub q: [f64; 3],
    pub q_ref: [f64; 3],
    pub qdot_ref: [f64; 3],
}

/// Rows up to the capacity given at creation; later cycles are not recorded, so recording never
/// allocates.
#[derive(Debug)]
pub struct Trace {
    rows: Vec<TraceRow>,
}

impl Trace {
    pub fn with_capacity(cycles: usize) -> Self {
        Self {
            rows: Vec::with_capacity(cycles),
        }
    }

    pub fn record(&mut self, row: TraceRow) {
        if self.rows.len() < self.rows.capacity() {
            self.rows.push(row);
        }
    }

    pub fn rows(&self) -> &[TraceRow] {
        &self.rows
    }

    /// Writes the rows as CSV to `path`, each value in the shortest form that reads back to the
    /// same f64.
    pub fn write(&self, path: &Path) -> std::io::Result<()> {
        let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
        writeln!(
            w,
            "cycle,tau1,tau2,tau3,q1,q2,q3,q_ref1,q_ref2,q_ref3,qdot_ref1,qdot_ref2,qdot_ref3"
        )?;
        for r in &self.rows {
            write!(w, "{}", r.cycle)?;
            for v in r.tau.iter().chain(&r.q).chain(&r.q_ref).chain(&r.qdot_ref) {
                write!(w, ",{v:?}")?;
            }
            writeln!(w)?;
        }
        w.flush()
    }
}
