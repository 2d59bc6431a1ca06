//! The paper's study (Table 5): every machine and scheme optimised on one task, beside the
//! paper's numbers.

use super::{
    Objective, OptimiseOptions, ProblemSpec, SchemeKind, Solved, Weights, optimise_sharing,
};
use crate::model::{Task, UnlockSet};
use crate::profile::Profile;
use rayon::prelude::*;
use serde::Deserialize;
use std::sync::atomic::AtomicBool;

/// Table 5 of the paper (profiles/reference/table5.toml, copied from the paper).
pub const TABLE5_TOML: &str = include_str!("../../profiles/reference/table5.toml");

#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
pub struct PaperRow {
    pub machine: String,
    pub unlocked: Vec<u8>,
    pub scheme: String,
    pub cost: f64,
    pub kappa: f64,
    pub torque_nm: f64,
    pub experimental_torque_nm: f64,
}

#[derive(Deserialize)]
struct Table5 {
    row: Vec<PaperRow>,
}

/// The rows of Table 5.
pub fn paper_rows() -> Vec<PaperRow> {
    toml::from_str::<Table5>(TABLE5_TOML)
        .map(|t| t.row)
        .unwrap_or_default()
}

/// One row of the study.
#[derive(Debug, Clone, PartialEq)]
pub struct StudyRow {
    pub unlocked: UnlockSet,
    pub scheme: SchemeKind,
    pub x: Vec<f64>,
    pub cost: f64,
    pub torque_term: f64,
    pub kappa_term: f64,
    pub max_torque_nm: f64,
    pub max_torque_joint: usize,
    pub max_torque_t_s: f64,
    pub max_kappa: f64,
    pub max_kappa_t_s: f64,
    pub max_hold_nm: f64,
    pub evaluations: usize,
    pub wall_s: f64,
    pub paper: Option<PaperRow>,
}

/// The machines and schemes of the study: the paper's seven rows, and with `all_unlock_sets` the
/// other four non-empty unlock sets in both schemes.
pub fn study_cases(all_unlock_sets: bool) -> Vec<(UnlockSet, SchemeKind)> {
    let mut cases = vec![(UnlockSet::NONE, SchemeKind::None)];
    let mut sets: Vec<UnlockSet> = [&[1u8][..], &[1, 2], &[1, 2, 3]]
        .iter()
        .map(|c| UnlockSet::from_chains(c).unwrap_or_default())
        .collect();
    if all_unlock_sets {
        sets.extend(
            [&[2u8][..], &[3], &[1, 3], &[2, 3]]
                .iter()
                .map(|c| UnlockSet::from_chains(c).unwrap_or_default()),
        );
    }
    for s in sets {
        cases.push((s, SchemeKind::Prepositioning));
        cases.push((s, SchemeKind::Ongoing));
    }
    cases
}

/// `study_cases`, with the ongoing-spline:K rows (K = 1..=`max_via`) after each machine's
/// ongoing row: the richer schemes beside the paper's.
pub fn study_cases_with_splines(
    all_unlock_sets: bool,
    max_via: usize,
) -> Vec<(UnlockSet, SchemeKind)> {
    let mut cases = Vec::new();
    for (unlocked, kind) in study_cases(all_unlock_sets) {
        cases.push((unlocked, kind));
        if kind == SchemeKind::Ongoing {
            cases.extend((1..=max_via).map(|via| (unlocked, SchemeKind::OngoingSpline { via })));
        }
    }
    cases
}

/// Optimise every case with the paper's weighted objective: the machines in parallel, each
/// machine's cases in order with one [`Solved`] between them, so a row's contained schemes
/// (prepositioning in ongoing, ongoing and the splines below in a spline) are taken from the
/// rows before it, not solved again; the answers are those of each case optimised alone
/// (`resolve_study` tests it). A row's evaluations and wall are its own search's.
pub fn run_study(
    profile: &Profile,
    task: &Task,
    cases: &[(UnlockSet, SchemeKind)],
    opts: &OptimiseOptions,
) -> Vec<StudyRow> {
    let paper = paper_rows();
    let weights = Weights::from(&profile.cost);
    let mut machines: Vec<UnlockSet> = Vec::new();
    for &(unlocked, _) in cases {
        if !machines.contains(&unlocked) {
            machines.push(unlocked);
        }
    }
    let rows: Vec<Vec<(usize, StudyRow)>> = machines
        .par_iter()
        .map(|&machine| {
            let mut solved = Solved::default();
            cases
                .iter()
                .enumerate()
                .filter(|(_, (unlocked, _))| *unlocked == machine)
                .map(|(i, &(unlocked, kind))| {
                    let spec = ProblemSpec {
                        profile,
                        task,
                        unlocked,
                        scheme: kind,
                        objective: Objective::Weighted,
                        weights,
                    };
                    (i, study_row(&spec, opts, &paper, &mut solved))
                })
                .collect()
        })
        .collect();
    let mut rows: Vec<(usize, StudyRow)> = rows.into_iter().flatten().collect();
    rows.sort_by_key(|(i, _)| *i);
    rows.into_iter().map(|(_, r)| r).collect()
}

/// One case of the study, its contained schemes' optima shared through `solved`.
fn study_row(
    spec: &ProblemSpec<'_>,
    opts: &OptimiseOptions,
    paper: &[PaperRow],
    solved: &mut Solved,
) -> StudyRow {
    let (unlocked, kind) = (spec.unlocked, spec.scheme);
    let s = spec.samplings(opts.clone());
    let (coarse, mid, fine) = (&s.coarse, &s.mid, &s.fine);
    let cancel = AtomicBool::new(false);
    let r = optimise_sharing(coarse, mid, fine, &s.opts, &cancel, &mut |_| {}, solved);
    let ev = r.eval.evaluation;
    let t_of = |k: usize| fine.samples.t_s.get(k).copied().unwrap_or(f64::NAN);
    let scheme_name = kind.to_string();
    StudyRow {
        unlocked,
        scheme: kind,
        x: r.x.clone(),
        cost: r.eval.cost,
        torque_term: r.eval.torque_term,
        kappa_term: r.eval.kappa_term,
        max_torque_nm: ev.map_or(f64::INFINITY, |e| e.max_torque_nm),
        max_torque_joint: ev.map_or(0, |e| e.max_torque_joint),
        max_torque_t_s: ev.map_or(f64::NAN, |e| t_of(e.max_torque_sample)),
        max_kappa: ev.map_or(f64::INFINITY, |e| e.max_kappa),
        max_kappa_t_s: ev.map_or(f64::NAN, |e| t_of(e.max_kappa_sample)),
        max_hold_nm: ev.map_or(0.0, |e| e.max_hold_nm),
        evaluations: r.evaluations,
        wall_s: r.wall_s,
        paper: paper
            .iter()
            .find(|p| p.unlocked == unlocked.to_vec() && p.scheme == scheme_name)
            .cloned(),
    }
}
