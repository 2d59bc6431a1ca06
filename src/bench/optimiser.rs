//! `pkmctl bench optimiser`: how reliably the optimiser finds the optimum. Per machine and
//! scheme (the Table 5 rows, then the 3PRRR's ongoing-spline:K for K in 1..8): the cost over
//! seeds 1..N (min, median, max and their spread), a reference from long runs (many
//! restarts, a budget of `reference_factor` times the seeded runs' evaluations), the gap of
//! the median to it, the evaluations and the wall time of a run.

use crate::model::{Task, UnlockSet};
use crate::profile::Profile;
use crate::resolve::study::study_cases;
use crate::resolve::{
    LocalMethod, Objective, OptimiseOptions, ProblemSpec, SchemeKind, Weights, optimise,
};
use std::sync::atomic::AtomicBool;

/// One row of the figures.
#[derive(Debug, Clone, PartialEq)]
pub struct OptimiserRow {
    pub unlocked: UnlockSet,
    pub scheme: SchemeKind,
    /// The cost of each seed, seeds 1..N in order.
    pub costs: Vec<f64>,
    pub reference: f64,
    pub median_evaluations: usize,
    pub median_wall_s: f64,
    /// The slowest seeded run's wall and its seed.
    pub max_wall: (f64, u64),
}

impl OptimiserRow {
    fn sorted(&self) -> Vec<f64> {
        let mut c = self.costs.clone();
        c.sort_by(f64::total_cmp);
        c
    }
    pub fn min(&self) -> f64 {
        self.sorted().first().copied().unwrap_or(f64::NAN)
    }
    pub fn median(&self) -> f64 {
        let c = self.sorted();
        c.get(c.len() / 2).copied().unwrap_or(f64::NAN)
    }
    pub fn max(&self) -> f64 {
        self.sorted().last().copied().unwrap_or(f64::NAN)
    }
    /// (max - min) / min, the spread over the seeds.
    pub fn spread(&self) -> f64 {
        (self.max() - self.min()) / self.min()
    }
    /// (median - reference) / reference.
    pub fn gap(&self) -> f64 {
        (self.median() - self.reference) / self.reference
    }
}

/// The cases of the figures: Table 5's rows, then the 3PRRR splines K = 1..=max_via.
pub fn cases(max_via: usize) -> Vec<(UnlockSet, SchemeKind)> {
    let mut c = study_cases(false);
    c.extend((1..=max_via).map(|via| (UnlockSet::ALL, SchemeKind::OngoingSpline { via })));
    c
}

/// Runs one case: `seeds` seeded runs with the default options and the `local` method, then
/// long reference runs (the gradient method from many starts after a long global phase).
pub fn run_case(
    profile: &Profile,
    task: &Task,
    (unlocked, scheme): (UnlockSet, SchemeKind),
    seeds: u64,
    reference_factor: usize,
    local: LocalMethod,
) -> OptimiserRow {
    let spec = ProblemSpec {
        profile,
        task,
        unlocked,
        scheme,
        objective: Objective::Weighted,
        weights: Weights::from(&profile.cost),
    };
    let cancel = AtomicBool::new(false);
    let run = |opts: OptimiseOptions| {
        let s = spec.samplings(opts);
        optimise(&s.coarse, &s.mid, &s.fine, &s.opts, &cancel, &mut |_| {})
    };
    let mut costs = Vec::new();
    let mut evaluations = Vec::new();
    let mut walls = Vec::new();
    for seed in 1..=seeds.max(1) {
        let r = run(OptimiseOptions {
            seed,
            local,
            ..OptimiseOptions::default()
        });
        costs.push(r.eval.cost);
        evaluations.push(r.evaluations);
        walls.push((r.wall_s, seed));
    }
    evaluations.sort_unstable();
    walls.sort_by(|a, b| a.0.total_cmp(&b.0));
    let median_evaluations = evaluations[evaluations.len() / 2];
    // The reference: restarts with a larger population and a longer global phase, on seeds the
    // figures do not use, until the budget is spent; the lowest cost seen anywhere.
    let budget = median_evaluations.saturating_mul(reference_factor);
    let mut spent = 0;
    let mut reference = costs.iter().copied().fold(f64::INFINITY, f64::min);
    let mut seed = 1000;
    while spent < budget {
        let r = run(OptimiseOptions {
            seed,
            population: Some(90),
            max_generations: 1000,
            stall_generations: 100,
            stall_tolerance: 1e-6,
            local: LocalMethod::Gradient,
            local_starts: 16,
            ..OptimiseOptions::default()
        });
        spent += r.evaluations.max(1);
        reference = reference.min(r.eval.cost);
        seed += 1;
    }
    OptimiserRow {
        unlocked,
        scheme,
        costs,
        reference,
        median_evaluations,
        median_wall_s: walls[walls.len() / 2].0,
        max_wall: walls[walls.len() - 1],
    }
}

pub const TABLE_HEADER: &str = "| machine | unlocked | scheme | cost min | median | max | spread | reference | gap | evaluations | wall median | wall max |\n|---|---|---|---|---|---|---|---|---|---|---|---|";

/// One line of the table.
pub fn row(r: &OptimiserRow) -> String {
    format!(
        "| {} | {} | {} | {:.5} | {:.5} | {:.5} | {:.3} % | {:.5} | {:.3} % | {} | {:.0} ms | {:.0} ms |",
        r.unlocked.machine_name(),
        r.unlocked,
        r.scheme,
        r.min(),
        r.median(),
        r.max(),
        100.0 * r.spread(),
        r.reference,
        100.0 * r.gap(),
        r.median_evaluations,
        r.median_wall_s * 1e3,
        r.max_wall.0 * 1e3
    )
}

/// The wall issue 15 asks a single plan (K up to 8) to stay under: 0.5 s on two cores.
pub const MAX_PLAN_WALL_S: f64 = 0.5;

/// The slowest seeded run of `rows` against [`MAX_PLAN_WALL_S`]: a figure of this machine at
/// this moment (a shared host is noisy), so it is printed, not part of the verdict.
pub fn speed_line(rows: &[OptimiserRow]) -> String {
    let slowest = rows
        .iter()
        .max_by(|a, b| a.max_wall.0.total_cmp(&b.max_wall.0));
    match slowest {
        Some(r) => format!(
            "slowest seeded run {:.0} ms ({} {}, seed {}; a plan asks at most {:.0} ms on two cores): {}",
            r.max_wall.0 * 1e3,
            r.unlocked.machine_name(),
            r.scheme,
            r.max_wall.1,
            MAX_PLAN_WALL_S * 1e3,
            if r.max_wall.0 < MAX_PLAN_WALL_S {
                "under"
            } else {
                "NOT under"
            }
        ),
        None => String::from("no runs"),
    }
}

/// The spread issue 15 asks for at most: 0.1 % over the seeds.
pub const MAX_SPREAD: f64 = 1e-3;

/// Whether the figures meet issue 15: every row's spread within [`MAX_SPREAD`], and each
/// 3PRRR spline at or below the 3PRRR ongoing optimum of the same seed.
#[derive(Debug, Clone, PartialEq)]
pub struct Verdict {
    /// The largest spread and its row's scheme.
    pub worst_spread: (f64, String),
    /// (scheme, seed, spline cost, ongoing cost) where a spline is above ongoing.
    pub above_ongoing: Vec<(SchemeKind, u64, f64, f64)>,
}

impl Verdict {
    pub fn met(&self) -> bool {
        self.worst_spread.0 <= MAX_SPREAD && self.above_ongoing.is_empty()
    }
}

impl std::fmt::Display for Verdict {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "largest spread {:.3} % ({}; at most {:.1} %); ",
            100.0 * self.worst_spread.0,
            self.worst_spread.1,
            100.0 * MAX_SPREAD
        )?;
        if self.above_ongoing.is_empty() {
            write!(f, "every spline at or below ongoing on every seed")?;
        } else {
            for (k, seed, c, o) in &self.above_ongoing {
                write!(f, "{k} seed {seed}: {c:.5} above ongoing {o:.5}; ")?;
            }
        }
        write!(f, ": {}", if self.met() { "met" } else { "NOT met" })
    }
}

/// The verdict on `rows` (the spline rows compared with the 3PRRR ongoing row, seed by seed).
pub fn verdict(rows: &[OptimiserRow]) -> Verdict {
    let mut worst_spread = (0.0, String::from("-"));
    for r in rows {
        if r.spread() > worst_spread.0 || r.spread().is_nan() {
            worst_spread = (
                r.spread(),
                format!("{} {}", r.unlocked.machine_name(), r.scheme),
            );
        }
    }
    let ongoing = rows
        .iter()
        .find(|r| r.unlocked == UnlockSet::ALL && r.scheme == SchemeKind::Ongoing);
    let mut above_ongoing = Vec::new();
    if let Some(o) = ongoing {
        for r in rows.iter().filter(|r| r.unlocked == UnlockSet::ALL) {
            if !matches!(r.scheme, SchemeKind::OngoingSpline { .. }) {
                continue;
            }
            for (i, (&c, &oc)) in r.costs.iter().zip(&o.costs).enumerate() {
                if c > oc * (1.0 + 1e-9) {
                    above_ongoing.push((r.scheme, i as u64 + 1, c, oc));
                }
            }
        }
    }
    Verdict {
        worst_spread,
        above_ongoing,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_figures_of_a_row_are_its_order_statistics() {
        let r = OptimiserRow {
            unlocked: UnlockSet::ALL,
            scheme: SchemeKind::Ongoing,
            costs: vec![0.9, 0.8884, 0.8885],
            reference: 0.8880,
            median_evaluations: 10,
            median_wall_s: 0.1,
            max_wall: (0.2, 3),
        };
        assert_eq!((r.min(), r.median(), r.max()), (0.8884, 0.8885, 0.9));
        assert!((r.spread() - (0.9 - 0.8884) / 0.8884).abs() < 1e-15);
        assert!((r.gap() - (0.8885 - 0.888) / 0.888).abs() < 1e-15);
        assert!(row(&r).starts_with("| 3PRRR | {1,2,3} | ongoing | 0.88840 | 0.88850 | 0.90000 |"));
        assert!(row(&r).ends_with("| 10 | 100 ms | 200 ms |"), "{}", row(&r));
        let slow = OptimiserRow {
            max_wall: (0.6, 7),
            ..r.clone()
        };
        assert_eq!(
            speed_line(&[r.clone(), slow]),
            "slowest seeded run 600 ms (3PRRR ongoing, seed 7; a plan asks at most 500 ms on two cores): NOT under"
        );
        assert!(speed_line(std::slice::from_ref(&r)).ends_with("): under"));
        assert_eq!(cases(8).len(), 7 + 8);
        let spline = OptimiserRow {
            scheme: SchemeKind::OngoingSpline { via: 2 },
            costs: vec![0.877, 0.8886, 0.877],
            ..r.clone()
        };
        let v = verdict(&[r.clone(), spline.clone()]);
        assert!(!v.met());
        assert_eq!(v.above_ongoing, [(spline.scheme, 2, 0.8886, 0.8884)]);
        let tight = OptimiserRow {
            costs: vec![0.8884, 0.8884, 0.8884],
            ..r.clone()
        };
        let ok = OptimiserRow {
            costs: vec![0.877, 0.877, 0.8771],
            ..spline
        };
        let v = verdict(&[tight, ok]);
        assert!(v.met(), "{v}");
    }
}
