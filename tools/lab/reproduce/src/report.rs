//! `REPORT.md`: the measured tables, the figures, and which of the paper's claims hold on this
//! plant. Every verdict and every sentence with a number is derived from the runs of this
//! invocation; nothing about the outcome is written in advance.

use super::figures::{FigureKind, FigureTask};
use super::reference::{RefCi, SPEC_TOLERANCE, mean, paper_error_ranking, paper_row, spec_row};
use super::table::sig;
use super::{Combo, Run, Session};
use delta_control::ControllerKind;
use delta_sim::Metrics;
use std::fmt::Write as _;
use std::path::PathBuf;

/// Chattering index at or below which a law is called chattering-free (torque activity at most
/// 50 % above what the trajectory itself needs).
pub const CHATTER_FREE_CI: f64 = 1.5;
/// Chattering index at or above which a law is called chattering.
pub const CHATTERING_CI: f64 = 10.0;
/// The paper's bound on the proposed law's RMS error (its §5.2, Fig. 7) [rad].
pub const PAPER_ABF_RMS_BOUND_RAD: f64 = 1e-3;

pub struct Timing {
    pub simulation_wall_s: f64,
    pub simulation_summed_s: f64,
    pub figures_wall_s: f64,
    pub total_wall_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    Holds,
    Partly,
    Fails,
    NotTested,
}

impl Verdict {
    fn text(self) -> &'static str {
        match self {
            Verdict::Holds => "**holds**",
            Verdict::Partly => "partly",
            Verdict::Fails => "**does not hold**",
            Verdict::NotTested => "not tested",
        }
    }
}

/// One claim checked on one combination (or pair of combinations).
pub struct Finding {
    pub claim: &'static str,
    pub source: String,
    pub scope: String,
    pub verdict: Verdict,
    pub evidence: String,
}

fn joints(v: &[f64; 3]) -> String {
    format!("{} / {} / {}", sig(v[0]), sig(v[1]), sig(v[2]))
}

fn name(k: ControllerKind) -> &'static str {
    k.display_name()
}

/// The metrics of the four laws of one combination, if all four runs succeeded.
struct Four<'a> {
    m: [(ControllerKind, &'a Metrics); 4],
}

impl<'a> Four<'a> {
    fn of(runs: &[&'a Run]) -> Option<Four<'a>> {
        let get = |k: ControllerKind| {
            runs.iter()
                .find(|r| r.controller == k)
                .and_then(|r| r.metrics())
                .map(|m| (k, m))
        };
        Some(Four {
            m: [
                get(ControllerKind::Pid)?,
                get(ControllerKind::Fopid)?,
                get(ControllerKind::Instsmc)?,
                get(ControllerKind::AbfNtsmc)?,
            ],
        })
    }

    fn get(&self, k: ControllerKind) -> &'a Metrics {
        self.m
            .iter()
            .find(|(kind, _)| *kind == k)
            .map(|(_, m)| *m)
            .unwrap_or(self.m[0].1)
    }

    /// Per joint, the law other than `k` with the smallest value of `f`.
    fn best_other(
        &self,
        k: ControllerKind,
        f: impl Fn(&Metrics) -> [f64; 3],
    ) -> [(ControllerKind, f64); 3] {
        [0, 1, 2].map(|j| {
            self.m
                .iter()
                .filter(|(kind, _)| *kind != k)
                .map(|(kind, m)| (*kind, f(m)[j]))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap_or((k, f64::NAN))
        })
    }
}

fn findings_for_combo(combo: &Combo, four: &Four) -> Vec<Finding> {
    use ControllerKind::{AbfNtsmc, Fopid, Instsmc, Pid};
    let scope = combo.label();
    let mut out = Vec::new();
    let err = |k| four.get(k).rms_error_rad;

    // 1. Smallest error on every joint.
    let abf = err(AbfNtsmc);
    let best = four.best_other(AbfNtsmc, |m| m.rms_error_rad);
    let beaten: Vec<String> = (0..3)
        .filter(|&j| abf[j] >= best[j].1)
        .map(|j| {
            format!(
                "joint {}: {} {} ≤ ABF-NTSMC {}",
                j + 1,
                name(best[j].0),
                sig(best[j].1),
                sig(abf[j])
            )
        })
        .collect();
    out.push(Finding {
        claim: "ABF-NTSMC has the smallest RMS joint error of the four laws, on every joint",
        source: "paper Table 2, Figs. 3 and 7".into(),
        scope: scope.clone(),
        verdict: match beaten.len() {
            0 => Verdict::Holds,
            3 => Verdict::Fails,
            _ => Verdict::Partly,
        },
        evidence: if beaten.is_empty() {
            format!(
                "ABF-NTSMC {} rad; next best per joint: {}",
                joints(&abf),
                (0..3)
                    .map(|j| format!("{} {}", name(best[j].0), sig(best[j].1)))
                    .collect::<Vec<_>>()
                    .join(" / ")
            )
        } else {
            beaten.join("; ")
        },
    });

    // 2. The full ranking of Table 2 (mean over joints).
    let mut ranked: Vec<(ControllerKind, f64)> = four
        .m
        .iter()
        .map(|(k, m)| (*k, mean(&m.rms_error_rad)))
        .collect();
    ranked.sort_by(|a, b| b.1.total_cmp(&a.1));
    let paper = paper_error_ranking();
    let measured: Vec<ControllerKind> = ranked.iter().map(|r| r.0).collect();
    out.push(Finding {
        claim: "error ranking PID > INSTSMC > FOPID > ABF-NTSMC (mean RMS over the joints)",
        source: "paper Table 2".into(),
        scope: scope.clone(),
        verdict: if measured == paper {
            Verdict::Holds
        } else if measured.last() == paper.last() {
            Verdict::Partly
        } else {
            Verdict::Fails
        },
        evidence: format!(
            "measured {}",
            ranked
                .iter()
                .map(|(k, v)| format!("{} {}", name(*k), sig(*v)))
                .collect::<Vec<_>>()
                .join(" > ")
        ),
    });

    // 3. and 4. The text's pairwise statements.
    let better_on = |a: ControllerKind, than: &[ControllerKind]| -> usize {
        (0..3)
            .filter(|&j| than.iter().all(|b| err(a)[j] < err(*b)[j]))
            .count()
    };
    let count_verdict = |n: usize| match n {
        3 => Verdict::Holds,
        0 => Verdict::Fails,
        _ => Verdict::Partly,
    };
    let n = better_on(Fopid, &[Pid]);
    out.push(Finding {
        claim: "FOPID tracks better than PID",
        source: "paper §5.1: less overshoot and settling time than PID".into(),
        scope: scope.clone(),
        verdict: count_verdict(n),
        evidence: format!(
            "RMS error FOPID {} vs PID {} rad: lower on {n} of 3 joints",
            joints(&err(Fopid)),
            joints(&err(Pid))
        ),
    });
    let n = better_on(Instsmc, &[Pid, Fopid]);
    out.push(Finding {
        claim: "INSTSMC tracks better than both PID and FOPID",
        source: {
            let paper_inst = paper_row(Instsmc).rms_error_rad;
            let paper_fopid = paper_row(Fopid).rms_error_rad;
            let against: Vec<String> = (0..3)
                .filter(|&j| paper_fopid[j] < paper_inst[j])
                .map(|j| (j + 1).to_string())
                .collect();
            if against.is_empty() {
                "paper §5.1".into()
            } else {
                format!(
                    "paper §5.1; its own Table 2 has FOPID lower on joint(s) {}",
                    against.join(", ")
                )
            }
        },
        scope: scope.clone(),
        verdict: count_verdict(n),
        evidence: format!(
            "RMS error INSTSMC {} vs PID {}, FOPID {} rad: lower than both on {n} of 3 joints",
            joints(&err(Instsmc)),
            joints(&err(Pid)),
            joints(&err(Fopid))
        ),
    });

    // 5. The bound of Fig. 7.
    let worst = abf.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    out.push(Finding {
        claim: "ABF-NTSMC keeps the RMS error within 1e-3 rad",
        source: "paper §5.2, Fig. 7".into(),
        scope: scope.clone(),
        verdict: if worst <= PAPER_ABF_RMS_BOUND_RAD {
            Verdict::Holds
        } else {
            Verdict::Fails
        },
        evidence: format!(
            "largest joint RMS error {} rad ({:.1e} of the bound)",
            sig(worst),
            worst / PAPER_ABF_RMS_BOUND_RAD
        ),
    });

    // 6. Chattering: the paper's INSTSMC and ABF-NTSMC switch with sign(); a profile that gives
    // either a boundary layer is not the paper's law as far as chattering goes.
    let ci_abf = four.get(AbfNtsmc).ci;
    let ci_inst = four.get(Instsmc).ci;
    let abf_free = ci_abf.iter().all(|c| *c <= CHATTER_FREE_CI);
    let inst_chatters = ci_inst.iter().all(|c| *c >= CHATTERING_CI);
    let abf_lower = (0..3).all(|j| ci_abf[j] < ci_inst[j]);
    let layers = (
        combo.gains.instsmc.boundary_layer,
        combo.gains.abf_ntsmc.boundary_layer,
    );
    let pure_sign = layers == (0.0, 0.0);
    out.push(Finding {
        claim: "INSTSMC chatters while ABF-NTSMC does not",
        source: "paper Figs. 4 and 8".into(),
        scope: scope.clone(),
        verdict: if !pure_sign {
            Verdict::NotTested
        } else if abf_free && inst_chatters {
            Verdict::Holds
        } else if abf_free || abf_lower {
            Verdict::Partly
        } else {
            Verdict::Fails
        },
        evidence: format!(
            "{}chattering index INSTSMC {}, ABF-NTSMC {} (chattering-free: CI ≤ {CHATTER_FREE_CI}, \
             chattering: CI ≥ {CHATTERING_CI}); {}",
            if pure_sign {
                String::new()
            } else {
                format!(
                    "this profile replaces sign() by a boundary layer (φ = {} for INSTSMC, {} for \
                     ABF-NTSMC), the paper's laws do not; ",
                    layers.0, layers.1
                )
            },
            joints(&ci_inst),
            joints(&ci_abf),
            match (abf_free, inst_chatters) {
                (true, true) => "INSTSMC chatters, ABF-NTSMC does not".to_string(),
                (true, false) => "ABF-NTSMC is chattering-free, but INSTSMC does not chatter either".into(),
                (false, true) => "both chatter".into(),
                (false, false) if abf_lower => "ABF-NTSMC chatters less than INSTSMC".into(),
                (false, false) => format!(
                    "ABF-NTSMC chatters, INSTSMC does not; ABF-NTSMC's CI is the higher on {} joint(s)",
                    (0..3).filter(|&j| ci_abf[j] >= ci_inst[j]).count()
                ),
            }
        ),
    });

    // 7. Torque.
    let tau_abf = four.get(AbfNtsmc).rms_torque_nm;
    let best_tau = four.best_other(AbfNtsmc, |m| m.rms_torque_nm);
    let strictly = (0..3).all(|j| tau_abf[j] < best_tau[j].1 * (1.0 - 1e-3));
    let tied = (0..3).all(|j| tau_abf[j] <= best_tau[j].1 * (1.0 + 1e-3));
    let paper_abf = paper_row(AbfNtsmc).rms_torque_nm;
    out.push(Finding {
        claim: "ABF-NTSMC needs the least RMS torque, on every joint",
        source: "paper Table 2".into(),
        scope: scope.clone(),
        verdict: if strictly {
            Verdict::Holds
        } else if tied {
            Verdict::Partly
        } else {
            Verdict::Fails
        },
        evidence: format!(
            "ABF-NTSMC {} N·m; least other per joint: {}{}. The absolute values are {:.0}× the \
             paper's, which cannot hold a gravity-loaded arm (CONTROL.md §12.19)",
            joints(&tau_abf),
            (0..3)
                .map(|j| format!("{} {}", name(best_tau[j].0), sig(best_tau[j].1)))
                .collect::<Vec<_>>()
                .join(" / "),
            if tied && !strictly {
                " (equal within 0.1 %)"
            } else {
                ""
            },
            mean(&tau_abf) / mean(&paper_abf)
        ),
    });

    // 8. End-effector path.
    let cart: Vec<(ControllerKind, f64)> =
        four.m.iter().map(|(k, m)| (*k, m.cart_rms_mm)).collect();
    let largest = cart.iter().max_by(|a, b| a.1.total_cmp(&b.1)).map(|c| c.0);
    let smallest = cart.iter().min_by(|a, b| a.1.total_cmp(&b.1)).map(|c| c.0);
    let hits = usize::from(largest == Some(Pid)) + usize::from(smallest == Some(AbfNtsmc));
    out.push(Finding {
        claim: "PID has the largest and ABF-NTSMC the smallest end-effector error",
        source: "paper Fig. 6".into(),
        scope,
        verdict: match hits {
            2 => Verdict::Holds,
            1 => Verdict::Partly,
            _ => Verdict::Fails,
        },
        evidence: format!(
            "Cartesian RMS error {} mm",
            cart.iter()
                .map(|(k, v)| format!("{} {}", name(*k), sig(*v)))
                .collect::<Vec<_>>()
                .join(", ")
        ),
    });
    out
}

/// The boundary layer: the same scenario and path with a profile on pure sign() (φ = 0) and one
/// with a layer (φ > 0), for ABF-NTSMC (where the profiles differ only in the layer, its
/// dead-zone and B_max) and INSTSMC (where they may differ in other gains too).
fn boundary_layer_findings(ctx: &Session, runs: &[Run]) -> Vec<Finding> {
    let mut out = Vec::new();
    let metrics = |c: usize, k: ControllerKind| {
        runs.iter()
            .find(|r| r.combo == c && r.controller == k)
            .and_then(|r| r.metrics().map(|m| (m, r.series.b0_max)))
    };
    for (a, ca) in ctx.combos.iter().enumerate() {
        for (b, cb) in ctx.combos.iter().enumerate() {
            if ca.scenario != cb.scenario || ca.path != cb.path {
                continue;
            }
            let scope = format!(
                "{} / {}: {} → {}",
                ca.scenario, ca.path, ca.profile, cb.profile
            );
            let (ga, gb) = (&ca.gains.abf_ntsmc, &cb.gains.abf_ntsmc);
            if ga.boundary_layer == 0.0
                && gb.boundary_layer > 0.0
                && let (Some((ma, b0a)), Some((mb, b0b))) = (
                    metrics(a, ControllerKind::AbfNtsmc),
                    metrics(b, ControllerKind::AbfNtsmc),
                )
            {
                let (ci_a, ci_b) = (max3(&ma.ci), max3(&mb.ci));
                let (ea, eb) = (mean(&ma.rms_error_rad), mean(&mb.rms_error_rad));
                let mut same = *ga;
                same.boundary_layer = gb.boundary_layer;
                same.adaptation_dead_zone = gb.adaptation_dead_zone;
                same.b_max = gb.b_max;
                let verdict = if ci_a <= CHATTER_FREE_CI {
                    Verdict::NotTested
                } else if ci_b <= CHATTER_FREE_CI && eb <= 2.0 * ea {
                    Verdict::Holds
                } else if ci_b < ci_a {
                    Verdict::Partly
                } else {
                    Verdict::Fails
                };
                let why = if ci_a <= CHATTER_FREE_CI {
                    format!(
                        "sign() does not chatter here (largest CI {}, B̂0 reaches only {} N·m), so \
                         there is nothing for the layer to remove; ",
                        sig(ci_a),
                        sig(b0a)
                    )
                } else {
                    String::new()
                };
                out.push(Finding {
                    claim: "a boundary layer sat(s/φ) removes the chattering that sign() causes \
                            through the adaptive term of ABF-NTSMC, at little cost in accuracy",
                    source: "CONTROL.md §7.4 and §12.14; the paper uses sign() throughout".into(),
                    scope: scope.clone(),
                    verdict,
                    evidence: format!(
                        "{why}ABF-NTSMC CI {} → {} (largest {} → {}), mean RMS error {} → {} rad \
                         ({:+.0} %), B̂0 max {} → {} N·m{}",
                        joints(&ma.ci),
                        joints(&mb.ci),
                        sig(ci_a),
                        sig(ci_b),
                        sig(ea),
                        sig(eb),
                        100.0 * (eb / ea - 1.0),
                        sig(b0a),
                        sig(b0b),
                        if same == *gb {
                            "; the profiles differ only in φ, the dead-zone and B_max"
                        } else {
                            "; the profiles also differ in other ABF-NTSMC gains"
                        }
                    ),
                });
            }
            let (ia, ib) = (&ca.gains.instsmc, &cb.gains.instsmc);
            if ia.boundary_layer == 0.0
                && ib.boundary_layer > 0.0
                && let (Some((ma, _)), Some((mb, _))) = (
                    metrics(a, ControllerKind::Instsmc),
                    metrics(b, ControllerKind::Instsmc),
                )
            {
                let (ci_a, ci_b) = (max3(&ma.ci), max3(&mb.ci));
                let mut same = *ia;
                same.boundary_layer = ib.boundary_layer;
                let confounded = same != *ib;
                out.push(Finding {
                    claim: "a boundary layer sat(σ/φ) removes the chattering of INSTSMC",
                    source: "CONTROL.md §7.3 and §12.14".into(),
                    scope: scope.clone(),
                    verdict: if ci_a <= CHATTER_FREE_CI {
                        Verdict::NotTested
                    } else if ci_b <= CHATTER_FREE_CI {
                        Verdict::Holds
                    } else if ci_b < ci_a {
                        Verdict::Partly
                    } else {
                        Verdict::Fails
                    },
                    evidence: format!(
                        "INSTSMC CI {} → {}, mean RMS error {} → {} rad{}",
                        joints(&ma.ci),
                        joints(&mb.ci),
                        sig(mean(&ma.rms_error_rad)),
                        sig(mean(&mb.rms_error_rad)),
                        if confounded {
                            "; the profiles also change kv and ε, so this is not the layer alone"
                        } else {
                            ""
                        }
                    ),
                });
            }
        }
    }
    out
}

fn max3(v: &[f64; 3]) -> f64 {
    v.iter().copied().fold(f64::NEG_INFINITY, f64::max)
}

fn figure_caption(kind: FigureKind) -> &'static str {
    match kind {
        FigureKind::Joints => "Joint tracking and error per law (cf. paper Figs. 3 and 7)",
        FigureKind::Torque => {
            "Applied torque per law with τ_id, and a 50 ms window at full resolution (cf. paper \
             Figs. 4 and 8)"
        }
        FigureKind::Cartesian => {
            "Platform path: top view, side view and a zoom on a rounded corner (cf. paper Fig. 6)"
        }
        FigureKind::Summary => "Mean RMS joint error of every run",
    }
}

pub fn markdown(
    ctx: &Session,
    runs: &[Run],
    figures: &[(FigureTask, PathBuf)],
    timing: &Timing,
) -> String {
    let mut s = String::new();
    let cell = &ctx.config.cell;
    let _ = writeln!(
        s,
        "# Zhu, He & Li (2024) reproduced on the delta-rt plant\n\n\
         Generated by `deltactl reproduce` from the runs listed below: {} runs ({} combination(s) of \
         scenario, path and gain profile, each with PID, FOPID, INSTSMC and ABF-NTSMC), {} s each at \
         Ts = {} s, torque limit ±{} N·m, configuration `{}`. The plant and the control laws are \
         exactly the code of the real-time services (`delta_sim::run`). Every verdict and number \
         below is computed from these runs; run the command again to refresh this file.\n",
        runs.len(),
        ctx.combos.len(),
        ctx.duration_s,
        cell.control_period_s,
        cell.torque_limit_nm,
        ctx.config_path.display()
    );

    // --- Findings ---
    let mut findings = Vec::new();
    let mut failed_combos = Vec::new();
    for (i, combo) in ctx.combos.iter().enumerate() {
        let combo_runs: Vec<&Run> = runs.iter().filter(|r| r.combo == i).collect();
        match Four::of(&combo_runs) {
            Some(four) => findings.extend(findings_for_combo(combo, &four)),
            None => failed_combos.push(combo.label()),
        }
    }
    findings.extend(boundary_layer_findings(ctx, runs));
    let count = |v: Verdict| findings.iter().filter(|f| f.verdict == v).count();
    let _ = writeln!(s, "## Which claims of the paper hold on this plant\n");
    let _ = writeln!(
        s,
        "{} claim checks: {} hold, {} hold partly, {} do not hold, {} could not be tested here.{}\n",
        findings.len(),
        count(Verdict::Holds),
        count(Verdict::Partly),
        count(Verdict::Fails),
        count(Verdict::NotTested),
        if failed_combos.is_empty() {
            String::new()
        } else {
            format!(
                " Not evaluated because a run failed: {}.",
                failed_combos.join(", ")
            )
        }
    );
    // One paragraph per claim: where it holds and where it does not.
    let mut claims: Vec<&'static str> = Vec::new();
    for f in &findings {
        if !claims.contains(&f.claim) {
            claims.push(f.claim);
        }
    }
    for claim in &claims {
        let of: Vec<&Finding> = findings.iter().filter(|f| f.claim == *claim).collect();
        let list = |v: Verdict| -> Vec<String> {
            of.iter()
                .filter(|f| f.verdict == v)
                .map(|f| format!("`{}`", f.scope))
                .collect()
        };
        let mut parts = Vec::new();
        for (v, word) in [
            (Verdict::Holds, "holds in"),
            (Verdict::Partly, "holds partly in"),
            (Verdict::Fails, "does not hold in"),
            (Verdict::NotTested, "cannot be tested in"),
        ] {
            let l = list(v);
            if !l.is_empty() {
                parts.push(format!("{word} {}", l.join(", ")));
            }
        }
        let _ = writeln!(
            s,
            "* *{}* ({}): {}.",
            claim,
            of.first().map_or("", |f| f.source.as_str()),
            parts.join("; ")
        );
    }
    let _ = writeln!(
        s,
        "\n| claim | source | combination | verdict | evidence (measured) |\n|---|---|---|---|---|"
    );
    for f in &findings {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} |",
            f.claim,
            f.source,
            f.scope,
            f.verdict.text(),
            f.evidence.replace('|', "\\|")
        );
    }
    let _ = writeln!(
        s,
        "\nThresholds: chattering-free means CI ≤ {CHATTER_FREE_CI} on every joint, chattering \
         CI ≥ {CHATTERING_CI}, with CI = TV(τ)/TV(τ_id) (CONTROL.md §9). The paper's Table 2 labels the \
         joint errors in metres; they are radians. Its RMS torques (0.002–0.012 N·m) are not \
         physically consistent with its own gains nor with a gravity-loaded Delta robot, so only \
         their ordering is compared (CONTROL.md §12.19).\n"
    );
    if let Some((task, path)) = figures.iter().find(|(t, _)| t.kind == FigureKind::Summary) {
        let _ = writeln!(s, "![{}]({})\n", figure_caption(task.kind), path.display());
    }

    // --- Per combination ---
    let _ = writeln!(s, "## Results per combination\n");
    for (i, combo) in ctx.combos.iter().enumerate() {
        let combo_runs: Vec<&Run> = runs.iter().filter(|r| r.combo == i).collect();
        let _ = writeln!(s, "### {}\n", combo.label());
        let _ = writeln!(
            s,
            "| law | RMS e [rad] 1# / 2# / 3# | paper Table 2 [rad] | max \\|e\\| [rad] | RMS τ [N·m] | \
             paper Table 2 τ [N·m] | RMS τ − τ_id [N·m] | TV(τ) [N·m] | CI | Cart. RMS [mm] | wall [s] |\n\
             |---|---|---|---|---|---|---|---|---|---|---|"
        );
        for run in &combo_runs {
            let p = paper_row(run.controller);
            let paper3 = |v: &[f64; 3]| format!("{:.4} / {:.4} / {:.4}", v[0], v[1], v[2]);
            match &run.outcome {
                Ok(m) => {
                    let _ = writeln!(
                        s,
                        "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {:.3} |",
                        name(run.controller),
                        joints(&m.rms_error_rad),
                        paper3(&p.rms_error_rad),
                        joints(&m.max_error_rad),
                        joints(&m.rms_torque_nm),
                        paper3(&p.rms_torque_nm),
                        joints(&m.rms_correction_nm),
                        joints(&m.tv_nm),
                        joints(&m.ci),
                        sig(m.cart_rms_mm),
                        run.wall_s
                    );
                    if !m.all_finite {
                        let _ = writeln!(
                            s,
                            "| ⚠ {} | non-finite values in this run | | | | | | | | | |",
                            name(run.controller)
                        );
                    }
                }
                Err(e) => {
                    let _ = writeln!(
                        s,
                        "| {} | failed: {} | | | | | | | | | {:.3} |",
                        name(run.controller),
                        e.replace('|', "\\|"),
                        run.wall_s
                    );
                }
            }
        }
        let tv_id = combo_runs
            .iter()
            .find_map(|r| r.metrics())
            .map(|m| m.tv_id_nm);
        if let Some(tv) = tv_id {
            let _ = writeln!(
                s,
                "\nTV(τ_id) along this reference: {} N·m (the CI's denominator).",
                joints(&tv)
            );
        }
        for (task, path) in figures.iter().filter(|(t, _)| t.combo == Some(i)) {
            let _ = writeln!(
                s,
                "\n{}:\n\n![{}]({})",
                figure_caption(task.kind),
                figure_caption(task.kind),
                path.display()
            );
        }
        let _ = writeln!(s);
    }

    // --- CONTROL.md §10 ---
    spec_section(&mut s, ctx, runs);

    // --- Files and timing ---
    let _ = writeln!(
        s,
        "## Files and timing\n\n\
         * `results.json`: one object per run (metrics of CONTROL.md §9 per joint, wall time).\n\
         * `csv/<scenario>_<path>_<profile>_<law>.csv`: every control sample, columns `{}` \
         (SI units; e = q − q_d; τ the saturated torque applied; s the sliding variable: σ for \
         INSTSMC, s for ABF-NTSMC, 0 for PID and FOPID; b0, b1 the ABF-NTSMC estimates).\n\
         * `figures/*.png`: the figures above.\n\n\
         Simulation: {} runs in {:.2} s wall on {} worker(s) ({:.2} s of run time in total); \
         figures {:.2} s; whole command {:.2} s (until this file was written).\n",
        super::results::CSV_HEADER,
        runs.len(),
        timing.simulation_wall_s,
        ctx.workers,
        timing.simulation_summed_s,
        timing.figures_wall_s,
        timing.total_wall_s
    );
    let _ = writeln!(
        s,
        "| run | simulated [s] | wall [s] | simulated s per wall s |\n|---|---|---|---|"
    );
    for run in runs {
        let _ = writeln!(
            s,
            "| {} {} | {:.2} | {:.3} | {:.1} |",
            ctx.combos[run.combo].label(),
            name(run.controller),
            run.simulated_s,
            run.wall_s,
            run.simulated_s / run.wall_s.max(1e-9)
        );
    }
    s
}

fn spec_section(s: &mut String, ctx: &Session, runs: &[Run]) {
    let _ = writeln!(
        s,
        "## Against the independent reference implementation (CONTROL.md §10)\n"
    );
    let rows: Vec<(&Run, &super::reference::SpecRow)> = runs
        .iter()
        .filter_map(|r| {
            spec_row(
                &ctx.config,
                ctx.duration_s,
                &ctx.combos[r.combo],
                r.controller,
            )
            .map(|row| (r, row))
        })
        .collect();
    if rows.is_empty() {
        let _ = writeln!(
            s,
            "CONTROL.md §10 gives 10 s runs of the door path with the shipped robot, cell, scenarios \
             and profiles (paper/table1, robust/table1, robust/recommended); none of this invocation's \
             runs is one of them, so there is nothing to compare.\n"
        );
        return;
    }
    let _ = writeln!(
        s,
        "Deviation = measured / reference − 1 of the RMS joint error, largest over the joints; \
         flagged above {:.0} % (the reference is printed with 2–3 significant digits).\n\n\
         | run | RMS e measured [rad] | RMS e CONTROL.md §10 [rad] | deviation | CI measured | CI CONTROL.md §10 | flag |\n\
         |---|---|---|---|---|---|---|",
        100.0 * SPEC_TOLERANCE
    );
    let mut flagged = 0;
    for (run, row) in &rows {
        let Some(m) = run.metrics() else {
            let _ = writeln!(
                s,
                "| {} {} | failed | {} | | | | ⚠ |",
                ctx.combos[run.combo].label(),
                name(run.controller),
                joints(&row.rms_error_rad)
            );
            flagged += 1;
            continue;
        };
        let dev = (0..3)
            .map(|j| m.rms_error_rad[j] / row.rms_error_rad[j] - 1.0)
            .max_by(|a, b| a.abs().total_cmp(&b.abs()))
            .unwrap_or(f64::NAN);
        // A NaN deviation (a zero reference, a non-finite measurement) is flagged too.
        let within = dev.abs() <= SPEC_TOLERANCE;
        let bad = !within;
        flagged += usize::from(bad);
        let ci_ref = match row.ci {
            RefCi::PerJoint(v) => joints(&v),
            RefCi::Overall(x) => sig(x),
        };
        let _ = writeln!(
            s,
            "| {} {} | {} | {} | {:+.1} % | {} | {} | {} |",
            ctx.combos[run.combo].label(),
            name(run.controller),
            joints(&m.rms_error_rad),
            joints(&row.rms_error_rad),
            100.0 * dev,
            joints(&m.ci),
            ci_ref,
            if bad { "⚠ differs" } else { "ok" }
        );
    }
    let _ = writeln!(
        s,
        "\n{} of {} runs differ from CONTROL.md §10 by more than {:.0} %{}\n",
        flagged,
        rows.len(),
        100.0 * SPEC_TOLERANCE,
        if flagged == 0 {
            "."
        } else {
            ": that points at a difference in the control laws or the plant and needs a look."
        }
    );
}
