//! The search: CMA-ES (the `cmaes` crate) on the unit cube of a [`Space`], a generation's
//! candidates evaluated in parallel on a rayon pool of the chosen size.
//!
//! Deterministic for a seed whatever the pool's size: the crate draws every sample from one
//! seeded ChaCha stream on the calling thread, evaluates the generation with `into_par_iter`
//! (collected in sample order), and with `parallel_update` off updates the distribution
//! sequentially; each evaluation is itself a fixed-order reduction. The best candidate of a
//! generation is picked by (objective, point) so that ties resolve the same way too.
//!
//! CMA-ES does not take bounds: a sample outside the cube is evaluated at its projection onto
//! the cube, and its value is multiplied by 1 + 100 · (squared distance to the cube), which
//! leads the distribution back inside without a discontinuity.

use super::objective::Bench;
use super::space::Space;
use anyhow::{Result, anyhow};
use cmaes::{CMAESOptions, DVector, TerminationReason};
use std::sync::{Mutex, PoisonError};

/// Initial step size on the unit cube: a quarter of every coordinate's range.
pub const INITIAL_STEP: f64 = 0.25;
/// Weight of the squared distance outside the cube.
const OUTSIDE_WEIGHT: f64 = 100.0;

/// CMA-ES's default population for `dim` coordinates, 4 + ⌊3 ln n⌋.
pub fn population(dim: usize) -> usize {
    4 + (3.0 * (dim as f64).ln()).floor() as usize
}

/// One generation of the search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Generation {
    /// Evaluations of the search so far, this generation's included.
    pub evaluations: usize,
    /// The best objective of this generation's candidates.
    pub best: f64,
    /// The best objective so far (the starting profile's included).
    pub best_so_far: f64,
}

/// What the search found.
#[derive(Debug, Clone)]
pub struct Found {
    /// The best point of the cube (the starting point if nothing beat it).
    pub point: Vec<f64>,
    pub objective: f64,
    pub history: Vec<Generation>,
    pub evaluations: usize,
    /// Why CMA-ES stopped (the budget, or one of its own convergence criteria).
    pub stopped_because: String,
}

/// Runs CMA-ES from `start` (whose objective is `start_objective`) for at most `budget`
/// evaluations, whole generations only, on the rayon pool it is called in (`install`);
/// `progress` sees every generation.
pub fn search(
    bench: &Bench,
    space: &Space,
    start: &[f64],
    start_objective: f64,
    budget: usize,
    seed: u64,
    progress: &(dyn Fn(&Generation) + Sync),
) -> Result<Found> {
    let lambda = population(space.dim());
    let generations = budget / lambda;
    let evaluated: Mutex<Vec<(f64, Vec<f64>)>> = Mutex::new(Vec::with_capacity(lambda));
    let objective = |x: &DVector<f64>| -> f64 {
        let inside: Vec<f64> = x.iter().map(|u| u.clamp(0.0, 1.0)).collect();
        let outside: f64 = x.iter().zip(&inside).map(|(u, c)| (u - c) * (u - c)).sum();
        let value = bench.evaluate(&space.profile(&inside)).objective;
        evaluated
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .push((value, inside));
        value * (1.0 + OUTSIDE_WEIGHT * outside)
    };
    let mut cmaes = CMAESOptions::new(start.to_vec(), INITIAL_STEP)
        .population_size(lambda)
        .max_generations(generations)
        .seed(seed)
        .build(objective)
        .map_err(|e| anyhow!("CMA-ES refused its options: {e:?}"))?;
    let mut best = (start_objective, start.to_vec());
    let mut history = Vec::with_capacity(generations);
    let mut evaluations = 0;
    let reasons = loop {
        let stop = cmaes.next_parallel();
        let mut generation =
            std::mem::take(&mut *evaluated.lock().unwrap_or_else(PoisonError::into_inner));
        evaluations += generation.len();
        generation.sort_by(|a, b| a.0.total_cmp(&b.0).then_with(|| cmp_points(&a.1, &b.1)));
        if let Some((value, point)) = generation.into_iter().next() {
            if value < best.0 {
                best = (value, point);
            }
            let g = Generation {
                evaluations,
                best: value,
                best_so_far: best.0,
            };
            progress(&g);
            history.push(g);
        }
        if let Some(data) = stop {
            break data.reasons;
        }
    };
    Ok(Found {
        point: best.1,
        objective: best.0,
        history,
        evaluations,
        stopped_because: describe(&reasons),
    })
}

fn cmp_points(a: &[f64], b: &[f64]) -> std::cmp::Ordering {
    a.iter()
        .zip(b)
        .map(|(x, y)| x.total_cmp(y))
        .find(|o| o.is_ne())
        .unwrap_or(std::cmp::Ordering::Equal)
}

fn describe(reasons: &[TerminationReason]) -> String {
    if reasons.is_empty() {
        return "no reason given".into();
    }
    reasons
        .iter()
        .map(|r| match r {
            TerminationReason::MaxGenerations => "the budget was spent".to_string(),
            other => format!("CMA-ES converged or stalled ({other:?})"),
        })
        .collect::<Vec<_>>()
        .join(", ")
}
