//! The fault knobs as text commands, one per line (the `delta-ecat-sim` binary reads them from
//! its standard input):
//!
//! ```text
//! drop N            drop the next N replies (frames are processed, replies lost)
//! delay MS          hold every reply MS milliseconds (0: off)
//! fault I CODE      drive at bus position I faults with error code CODE (0x7500 or decimal)
//! unplug            pull the cable: no frame reaches the drives
//! plug              plug it back in: the drives come back power-cycled
//! status            print the counters
//! ```

use crate::segment::{Segment, SegmentError};
use std::time::Duration;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum KnobError {
    #[error("unknown command {0:?} (drop N, delay MS, fault I CODE, unplug, plug, status)")]
    Unknown(String),
    #[error("{command}: {value:?} is not a number")]
    Number {
        command: &'static str,
        value: String,
    },
    #[error(transparent)]
    Segment(#[from] SegmentError),
}

fn number(command: &'static str, v: Option<&str>) -> Result<u64, KnobError> {
    let v = v.unwrap_or("");
    let parsed = match v.strip_prefix("0x").or_else(|| v.strip_prefix("0X")) {
        Some(hex) => u64::from_str_radix(hex, 16),
        None => v.parse(),
    };
    parsed.map_err(|_| KnobError::Number {
        command,
        value: v.to_string(),
    })
}

/// Applies one command line; returns what to print.
pub fn apply(segment: &mut Segment, line: &str) -> Result<String, KnobError> {
    let mut words = line.split_whitespace();
    match words.next() {
        None => Ok(String::new()),
        Some("drop") => {
            let n = number("drop", words.next())?;
            segment.knobs.drop_replies = n;
            Ok(format!("dropping the next {n} replies"))
        }
        Some("delay") => {
            let ms = number("delay", words.next())?;
            segment.knobs.reply_delay = Duration::from_millis(ms);
            Ok(format!("replies delayed by {ms} ms"))
        }
        Some("fault") => {
            let i = number("fault", words.next())? as usize;
            let code = number("fault", words.next())?;
            let code = u16::try_from(code).map_err(|_| KnobError::Number {
                command: "fault",
                value: code.to_string(),
            })?;
            segment.fault_drive(i, code)?;
            Ok(format!("drive {i} in fault {code:#06x}"))
        }
        Some("unplug") => {
            segment.unplug();
            Ok("unplugged".into())
        }
        Some("plug") => {
            segment.plug();
            Ok("plugged".into())
        }
        Some("status") => Ok(format!(
            "{:?} plugged={} q={:?}",
            segment.stats(),
            segment.is_plugged(),
            segment.plant().state().q.as_slice()
        )),
        Some(other) => Err(KnobError::Unknown(other.to_string())),
    }
}
