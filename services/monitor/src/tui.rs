//! The terminal UI: one screen drawn from a [`Snapshot`] and the sparkline histories.

use crate::model::{CellState, Model, Snapshot, Stats};
use delta_service::NodeLiveness;
use ratatui::Frame;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Borders, Paragraph, Sparkline};
use std::collections::VecDeque;

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "—".to_string(), |x| format!("{x:+.digits$}"))
}

fn stats(s: &Option<Stats>) -> String {
    s.map_or_else(
        || "—".to_string(),
        |s| {
            format!(
                "last {:>8.1}  p50 {:>8.1}  p99 {:>8.1}  min {:>8.1}  max {:>8.1}",
                s.last, s.p50, s.p99, s.min, s.max
            )
        },
    )
}

/// A history as sparkline bars: scaled to 0..=100 over its own range.
fn bars(h: &VecDeque<f64>) -> Vec<u64> {
    let (lo, hi) = h
        .iter()
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let span = hi - lo;
    h.iter()
        .map(|&v| {
            if !v.is_finite() || span.is_nan() || span <= 0.0 {
                50
            } else {
                (1.0 + 99.0 * (v - lo) / span).round() as u64
            }
        })
        .collect()
}

fn range_text(h: &VecDeque<f64>) -> String {
    let (lo, hi) = h
        .iter()
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    if lo.is_finite() {
        format!("[{lo:+.3e} … {hi:+.3e}]")
    } else {
        String::new()
    }
}

fn key(s: &str) -> Span<'static> {
    Span::styled(s.to_string(), Style::default().fg(Color::Gray))
}

fn val(s: impl Into<String>) -> Span<'static> {
    Span::styled(s.into(), Style::default().add_modifier(Modifier::BOLD))
}

fn bad(s: impl Into<String>) -> Span<'static> {
    Span::styled(
        s.into(),
        Style::default().fg(Color::Red).add_modifier(Modifier::BOLD),
    )
}

/// Draws the whole screen; `note` goes on the title line (the Foxglove address, the cells to
/// choose from).
pub fn draw(frame: &mut Frame, snap: &Snapshot, model: &Model, note: Option<&str>) {
    let [title, joints, middle, bottom] = Layout::vertical([
        Constraint::Length(1),
        Constraint::Length(3 * 3 + 2),
        Constraint::Length(9),
        Constraint::Min(4),
    ])
    .areas(frame.area());
    let (state_text, state_style) = match snap.state {
        CellState::Running => ("RUNNING", Style::default().fg(Color::Green)),
        CellState::Stale => (
            "STALE (no fresh status)",
            Style::default().fg(Color::Yellow),
        ),
        CellState::Absent => (
            "CELL ABSENT — waiting for it to come back",
            Style::default().fg(Color::Red),
        ),
    };
    let mut head = vec![
        val(format!("delta-monitor  cell {}  ", snap.cell)),
        Span::styled(state_text, state_style.add_modifier(Modifier::BOLD)),
    ];
    if let Some(n) = note {
        head.push(key(format!("  {n}").as_str()));
    }
    head.push(key("   q: quit"));
    frame.render_widget(Paragraph::new(Line::from(head)), title);
    draw_joints(frame, joints, snap, model);
    let [ctrl, side] =
        Layout::horizontal([Constraint::Percentage(60), Constraint::Percentage(40)]).areas(middle);
    draw_controller(frame, ctrl, snap);
    draw_planner_io(frame, side, snap);
    draw_processes(frame, bottom, snap);
}

fn draw_joints(frame: &mut Frame, area: Rect, snap: &Snapshot, model: &Model) {
    let block = Block::default()
        .borders(Borders::ALL)
        .title(" joints: q, q_d, error, torque (sparklines: error | torque) ");
    let inner = block.inner(area);
    frame.render_widget(block, area);
    let rows = Layout::vertical([Constraint::Length(3); 3]).split(inner);
    for (j, row) in rows.iter().enumerate() {
        let [text, spark_e, spark_t] = Layout::horizontal([
            Constraint::Length(44),
            Constraint::Percentage(50),
            Constraint::Percentage(50),
        ])
        .areas(*row);
        let v = &snap.joints[j];
        let lines = vec![
            Line::from(vec![val(format!("joint {}", j + 1))]),
            Line::from(vec![
                key("q "),
                val(opt(v.q, 5)),
                key("  q_d "),
                val(opt(v.q_d, 5)),
                key(" rad"),
            ]),
            Line::from(vec![
                key("e "),
                val(v.error.map_or("—".into(), |e| format!("{e:+.3e}"))),
                key("  τ "),
                val(opt(v.torque, 3)),
                key(" N m"),
            ]),
        ];
        frame.render_widget(Paragraph::new(lines), text);
        let (errors, torques) = model.histories(j);
        let spark = |h: &VecDeque<f64>, title: &str, color: Color| {
            Sparkline::default()
                .block(
                    Block::default()
                        .borders(Borders::LEFT)
                        .title(format!("{title} {}", range_text(h))),
                )
                .data(bars(h))
                .max(100)
                .style(Style::default().fg(color))
        };
        frame.render_widget(spark(errors, "e", Color::Cyan), spark_e);
        frame.render_widget(spark(torques, "τ", Color::Magenta), spark_t);
    }
}

fn draw_controller(frame: &mut Frame, area: Rect, snap: &Snapshot) {
    let block = Block::default()
        .borders(Borders::ALL)
        .title(" controller (timing over the newest cycles, µs) ");
    let lines = match &snap.controller {
        None => vec![Line::from(key("no controller status"))],
        Some(c) => {
            let misses = if c.deadline_misses > 0 {
                bad(c.deadline_misses.to_string())
            } else {
                val("0")
            };
            vec![
                Line::from(vec![
                    key("mode "),
                    val(c.mode.clone()),
                    key("  law "),
                    val(c.law.clone()),
                    key("  cycle "),
                    val(c.cycle.to_string()),
                    key("  machine "),
                    val(c.machine.as_str()),
                ]),
                Line::from(vec![
                    key("deadline misses "),
                    misses,
                    key(format!("  ({} in a row)", c.consecutive_misses).as_str()),
                    key("  B̂0 "),
                    val(format!("{:.3e}", c.b0)),
                    key("  B̂1 "),
                    val(format!("{:.3e}", c.b1)),
                ]),
                Line::from(vec![key("wake    "), val(stats(&c.wake_latency_us))]),
                Line::from(vec![key("compute "), val(stats(&c.compute_us))]),
                Line::from(vec![key("slack   "), val(stats(&c.slack_us))]),
                Line::from(vec![key(
                    format!("over {} cycles", c.timing_cycles).as_str()
                )]),
                Line::from(match &c.fault {
                    None => vec![key("fault "), val("none")],
                    Some(f) => vec![key("fault "), bad(f.clone())],
                }),
            ]
        }
    };
    frame.render_widget(Paragraph::new(lines).block(block), area);
}

fn draw_planner_io(frame: &mut Frame, area: Rect, snap: &Snapshot) {
    let [planner, io] = Layout::vertical([Constraint::Length(4), Constraint::Min(3)]).areas(area);
    let lines = match &snap.planner {
        None => vec![Line::from(key("no controller status"))],
        Some(p) => vec![
            Line::from(vec![
                key("verdict "),
                val(p.verdict.clone()),
                key("  epoch "),
                val(p.epoch.clone()),
            ]),
            Line::from(vec![
                key("setpoints to "),
                val(p.setpoints_end.to_string()),
                key("  lead "),
                val(format!("{} cycles", p.lead_cycles)),
            ]),
        ],
    };
    frame.render_widget(
        Paragraph::new(lines).block(Block::default().borders(Borders::ALL).title(" planner ")),
        planner,
    );
    let lines = match &snap.io {
        None => vec![Line::from(key("no I/O status"))],
        Some(i) => vec![
            Line::from(vec![
                key("watchdog "),
                if i.watchdog == "Tripped" {
                    bad(i.watchdog.clone())
                } else {
                    val(i.watchdog.clone())
                },
                key("  "),
                val(format!("{} {}", i.backend, i.clock)),
                key(format!(" {:.0} µs", i.bus_period_us).as_str()),
            ]),
            Line::from(vec![
                key("overruns "),
                val(i.overruns.to_string()),
                key("  bus errors "),
                val(i.bus_errors.to_string()),
                key("  no torque "),
                val(i.cycles_without_torque.to_string()),
            ]),
            Line::from(match &i.fault {
                None => vec![key("fault "), val("none")],
                Some(f) => vec![key("fault "), bad(f.clone())],
            }),
        ],
    };
    frame.render_widget(
        Paragraph::new(lines).block(Block::default().borders(Borders::ALL).title(" I/O ")),
        io,
    );
}

fn draw_processes(frame: &mut Frame, area: Rect, snap: &Snapshot) {
    let mut lines: Vec<Line> = snap
        .processes
        .iter()
        .map(|p| {
            let state = if p.state == NodeLiveness::Alive {
                val(p.state.name())
            } else {
                bad(p.state.name())
            };
            Line::from(vec![
                val(format!("{:<28}", p.role.as_deref().unwrap_or(&p.name))),
                key(format!("pid {:<8} ", p.pid).as_str()),
                state,
            ])
        })
        .collect();
    if lines.is_empty() {
        lines.push(Line::from(key("no process of the cell seen from here")));
    }
    if !snap.attached.is_empty() {
        lines.push(Line::from(vec![
            key("receiving "),
            val(snap.attached.join(", ")),
        ]));
    }
    for l in &snap.loggers {
        lines.push(Line::from(vec![
            key("logger "),
            val(l.epoch.clone()),
            key(format!(
                "  {}  files {}  {} bytes  gaps ",
                l.state, l.files, l.bytes_written
            )
            .as_str()),
            if l.gaps > 0 {
                bad(l.gaps.to_string())
            } else {
                val("0")
            },
        ]));
        if l.snapshots > 0 {
            let when = match l.snapshot_age_ms {
                Some(ms) => format!(" (the newest {:.1} s ago)", ms as f64 / 1e3),
                None => String::new(),
            };
            lines.push(Line::from(vec![
                key("  flight recorder: "),
                bad(format!("{} snapshot(s) written{when}", l.snapshots)),
            ]));
        }
    }
    for e in &snap.errors {
        lines.push(Line::from(bad(e.clone())));
    }
    frame.render_widget(
        Paragraph::new(lines).block(
            Block::default()
                .borders(Borders::ALL)
                .title(" processes (iceoryx2 nodes of the cell) "),
        ),
        area,
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Sample;
    use delta_protocol::{
        BackendKind, ClockKind, ControllerKind, ControllerMode, ControllerStatus, Epoch, Header,
        IoStatus, TorqueCommand,
    };
    use delta_service::NodeEntry;
    use ratatui::Terminal;
    use ratatui::backend::TestBackend;
    use std::time::Instant;

    fn screen(snap: &Snapshot, model: &Model, size: (u16, u16)) -> String {
        let mut terminal = Terminal::new(TestBackend::new(size.0, size.1)).unwrap();
        terminal
            .draw(|f| draw(f, snap, model, Some("ws://127.0.0.1:8765 (1 clients)")))
            .unwrap();
        let buffer = terminal.backend().buffer().clone();
        let mut text = String::new();
        for y in 0..buffer.area.height {
            for x in 0..buffer.area.width {
                text.push_str(buffer[(x, y)].symbol());
            }
            text.push('\n');
        }
        text
    }

    #[test]
    fn the_screen_shows_the_cell() {
        let now = Instant::now();
        let mut model = Model::new(50);
        let epoch = Epoch::from_raw(3).unwrap();
        for k in 0..60u64 {
            let h = Header::new(k, 1, epoch);
            let mut c =
                ControllerStatus::new(h, ControllerKind::AbfNtsmc, ControllerMode::Tracking);
            c.error = [1e-6 * (k as f64).sin(), 0.0, -1e-6];
            c.compute_ns = 5000 + k;
            model.ingest(&Sample::Controller(c), now);
            let t = TorqueCommand::new(h, 1, [-20.0 + k as f64 * 0.1, 1.0, 2.0]);
            model.ingest(&Sample::Torque(t), now);
            model.tick();
        }
        let io = IoStatus::new(
            Header::new(59, 1, epoch),
            BackendKind::Simulation,
            ClockKind::Realtime,
            500_000,
        );
        model.ingest(&Sample::Io(io), now);
        let processes = vec![NodeEntry {
            name: "controller.cell0".into(),
            role: Some("controller".into()),
            pid: 42,
            state: NodeLiveness::Alive,
        }];
        let snap = model.snapshot("cell0", true, processes, vec![], vec![], now);
        let text = screen(&snap, &model, (150, 50));
        for want in [
            "RUNNING",
            "joint 3",
            "Tracking",
            "AbfNtsmc",
            "controller ",
            "Disarmed",
            "ws://127.0.0.1:8765",
            "q: quit",
        ] {
            assert!(text.contains(want), "{want} missing:\n{text}");
        }
        // Sparkline bars were drawn.
        assert!(text.contains('█'), "{text}");
        let gone = model.snapshot("cell0", false, vec![], vec![], vec![], now);
        assert!(screen(&gone, &model, (150, 50)).contains("CELL ABSENT"));
        // A tiny terminal is drawn without a panic.
        screen(&gone, &model, (20, 5));
    }
}
