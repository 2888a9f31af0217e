//! The fault knobs as text commands, one per line (the `delta-ecat-sim` binary reads them from
//! its standard input):
//!
//! ```text
//! drop N            drop the next N replies (frames are processed, replies lost)
//! delay MS          hold every reply MS milliseconds (0: off)
//! fault I CODE      drive at bus position I faults with error code CODE (0x7500 or decimal)
//! emergency I CODE  drive at bus position I sends a CoE emergency with error code CODE: raised
//!                   by its next SDO request while configured (queued ahead of the response),
//!                   queued in its mailbox at once in SAFE-OP and OP
//! sync0 I NS         drive at bus position I fires its SYNC0 NS nanoseconds (may be negative)
//!                   after the programmed grid: process data then misses its window
//! refuse I STATE CODE  drive I refuses AL state STATE (2 PRE-OP, 4 SAFE-OP, 8 OP) with AL
//!                   status code CODE, e.g. `refuse 1 8 0x001d`
//! remove I INDEX    drive I does not have object INDEX (SDOs to it: abort 0x06020000)
//! unplug            pull the cable: no frame reaches the drives
//! plug              plug it back in: the drives come back power-cycled
//! status            print the counters
//! ```

use crate::segment::{Segment, SegmentError};
use std::time::Duration;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum KnobError {
    #[error(
        "unknown command {0:?} (drop N, delay MS, fault I CODE, emergency I CODE, sync0 I NS, \
         refuse I STATE CODE, remove I INDEX, unplug, plug, status)"
    )]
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

/// `I CODE`: a bus position and a 16-bit error code.
fn drive_and_code<'a>(
    command: &'static str,
    words: &mut impl Iterator<Item = &'a str>,
) -> Result<(usize, u16), KnobError> {
    let i = number(command, words.next())? as usize;
    let code = number(command, words.next())?;
    let code = u16::try_from(code).map_err(|_| KnobError::Number {
        command,
        value: code.to_string(),
    })?;
    Ok((i, code))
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
            let (i, code) = drive_and_code("fault", &mut words)?;
            segment.fault_drive(i, code)?;
            Ok(format!("drive {i} in fault {code:#06x}"))
        }
        Some("emergency") => {
            let (i, code) = drive_and_code("emergency", &mut words)?;
            segment.emergency(i, code)?;
            Ok(format!("drive {i} sends emergency {code:#06x}"))
        }
        Some("sync0") => {
            let i = number("sync0", words.next())? as usize;
            let v = words.next().unwrap_or("");
            let ns: i64 = v.parse().map_err(|_| KnobError::Number {
                command: "sync0",
                value: v.to_string(),
            })?;
            segment.shift_sync0(i, ns)?;
            Ok(format!("drive {i}: SYNC0 {ns} ns after the grid"))
        }
        Some("refuse") => {
            let i = number("refuse", words.next())? as usize;
            let state = number("refuse", words.next())?;
            let state = u8::try_from(state).map_err(|_| KnobError::Number {
                command: "refuse",
                value: state.to_string(),
            })?;
            let (_, code) = drive_and_code("refuse", &mut std::iter::once("0").chain(words))?;
            segment.refuse_state(i, state, code)?;
            Ok(format!(
                "drive {i} refuses AL state {state} with {code:#06x}"
            ))
        }
        Some("remove") => {
            let (i, object) = drive_and_code("remove", &mut words)?;
            segment.remove_object(i, object)?;
            Ok(format!("drive {i} has no object {object:#06x}"))
        }
        Some("unplug") => {
            segment.unplug();
            Ok("unplugged".into())
        }
        Some("plug") => {
            segment.plug();
            Ok("plugged".into())
        }
        Some("status") => {
            let drives = (0..segment.drives()).filter_map(|i| segment.esc(i));
            let al: Vec<String> = drives
                .clone()
                .map(|e| format!("{}/{:#06x}", e.al_state(), e.al_status_code()))
                .collect();
            // How long ago each drive's last watchdog expiry was due [ms] (-1: never).
            let now = std::time::Instant::now();
            // Per drive: SYNC0 cycle [ns] (0: not programmed), and the sync check's frames in
            // the window / late / SYNC0 events missed.
            let sync: Vec<String> = drives
                .clone()
                .map(|e| match (e.sync0(), e.dc()) {
                    (Some(s0), Some(u)) => format!(
                        "{}/{}/{}/{}",
                        s0.cycle, u.supervisor.in_window, u.supervisor.late, u.supervisor.missed
                    ),
                    (None, Some(_)) => "0".into(),
                    (_, None) => "no-dc".into(),
                })
                .collect();
            // Per drive: the sync error counter now / its peak / its limit (0x10F1:02) / the
            // SYNC0 events not counted because the emulator itself answered late, and the SYNC0
            // events missed in a row when it last went past the limit (-1: never).
            let sync_errors: Vec<String> = drives
                .clone()
                .map(|e| match e.dc() {
                    Some(u) => format!(
                        "{}/{}/{}/{}",
                        u.supervisor.counter(),
                        u.supervisor.peak,
                        e.app.sync_error_limit(),
                        u.supervisor.excused
                    ),
                    None => "no-dc".into(),
                })
                .collect();
            let sync_fault_after: Vec<i64> = drives
                .clone()
                .map(|e| {
                    e.dc()
                        .and_then(|u| u.supervisor.fault_after_events)
                        .map_or(-1, |n| n as i64)
                })
                .collect();
            let errors: Vec<String> = drives
                .clone()
                .map(|e| format!("{:#06x}", e.app.error_code()))
                .collect();
            // Per drive: its PDO profile and the input bytes of its mapping now.
            let profiles: Vec<String> = drives
                .clone()
                .map(|e| format!("{}/{}", e.app.profile().name, e.app.input_len()))
                .collect();
            // Per drive: the count at its auxiliary encoder input (0x60E4:01).
            let belt_counts: Vec<u32> = drives
                .clone()
                .map(|e| e.app.additional_position())
                .collect();
            let expired_ms_ago: Vec<i64> = drives
                .map(|e| {
                    e.watchdog_expiries().last().map_or(-1, |due| {
                        now.saturating_duration_since(*due).as_millis() as i64
                    })
                })
                .collect();
            Ok(format!(
                "{:?} plugged={} q={:?} al={al:?} sm_watchdog_expired_ms_ago={expired_ms_ago:?} \
                 sync0={sync:?} sync_errors={sync_errors:?} \
                 sync_fault_after_events={sync_fault_after:?} error_codes={errors:?} \
                 profiles={profiles:?} belt_counts={belt_counts:?} brakes={}",
                segment.stats(),
                segment.is_plugged(),
                segment.plant().state().q.as_slice(),
                segment.plant().brakes_engaged()
            ))
        }
        Some(other) => Err(KnobError::Unknown(other.to_string())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use delta_config::EthercatSection;
    use delta_robot::plant::{Plant, PlantKnobs, PlantState};
    use delta_robot::{DeltaKinematics, Geometry, MassParams, Vector3};

    fn segment() -> Segment {
        let q = DeltaKinematics::new(Geometry::RL5)
            .ik(&Vector3::new(0.0, 0.0, -0.9))
            .unwrap();
        let plant = Plant::new(
            Geometry::RL5,
            &MassParams::RL5,
            PlantKnobs::PAPER,
            100.0,
            0.0005,
            PlantState {
                q,
                qdot: Vector3::zeros(),
            },
        )
        .unwrap();
        Segment::new(&EthercatSection::shipped().drives, &[], plant, 0.0005).unwrap()
    }

    #[test]
    fn commands_turn_the_knobs() {
        let mut s = segment();
        apply(&mut s, "drop 3").unwrap();
        assert_eq!(s.knobs.drop_replies, 3);
        apply(&mut s, "delay 25").unwrap();
        assert_eq!(s.knobs.reply_delay, Duration::from_millis(25));
        apply(&mut s, "fault 2 0x7500").unwrap();
        assert!(s.esc(2).unwrap().app.state().is_fault());
        assert_eq!(s.esc(2).unwrap().app.error_code(), 0x7500);
        apply(&mut s, "emergency 1 0x8611").unwrap();
        assert_eq!(s.esc(1).unwrap().emergencies_waiting(), 1);
        apply(&mut s, "unplug").unwrap();
        assert!(!s.is_plugged());
        apply(&mut s, "plug").unwrap();
        assert!(s.is_plugged());
        assert!(!s.esc(2).unwrap().app.state().is_fault(), "power-cycled");
        assert!(apply(&mut s, "status").unwrap().contains("plugged=true"));
        assert_eq!(apply(&mut s, "").unwrap(), "");
    }

    #[test]
    fn bad_commands_say_what_is_allowed() {
        let mut s = segment();
        let e = apply(&mut s, "explode").unwrap_err().to_string();
        assert!(e.contains("drop N, delay MS"), "{e}");
        let e = apply(&mut s, "drop many").unwrap_err().to_string();
        assert_eq!(e, "drop: \"many\" is not a number");
        let e = apply(&mut s, "fault 7 1").unwrap_err().to_string();
        assert_eq!(e, "drive 7: no such drive (the segment has 3)");
        let e = apply(&mut s, "fault 0 70000").unwrap_err().to_string();
        assert!(e.contains("70000"), "{e}");
        let e = apply(&mut s, "emergency 3 0x8611").unwrap_err().to_string();
        assert_eq!(e, "drive 3: no such drive (the segment has 3)");
        let e = apply(&mut s, "emergency 0").unwrap_err().to_string();
        assert_eq!(e, "emergency: \"\" is not a number");
    }
}
