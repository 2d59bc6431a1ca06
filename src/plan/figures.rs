//! A plan's torque figures: its peak and RMS over the joints that count, what the streamed
//! motion's and the measured torques are held against.

use super::Plan;
use crate::model::Manipulator;
use crate::resolve::SchemeKind;
use serde::Serialize;

/// Peak |tau| and RMS tau of a motion over its counted joints (N.m; prismatic at the screw).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct TorqueFigures {
    pub peak_nm: f64,
    /// Joint order theta1..3, delta1..3.
    pub peak_joint: usize,
    pub peak_t_s: f64,
    /// sqrt of the mean over time of the mean over counted joints of tau^2.
    pub rms_nm: f64,
}

/// Accumulates [`TorqueFigures`] over equally spaced samples.
#[derive(Debug, Clone, Default)]
pub struct TorqueAccumulator {
    figures: TorqueFigures,
    sum_sq: f64,
    count: usize,
}

impl TorqueAccumulator {
    /// One sample at `t_s`: the torques of the six joints, `counted[j]` those that count.
    pub fn add(&mut self, t_s: f64, tau_nm: &[f64; 6], counted: &[bool; 6]) {
        for j in (0..6).filter(|&j| counted[j]) {
            let t = tau_nm[j];
            self.sum_sq += t * t;
            self.count += 1;
            if t.abs() > self.figures.peak_nm {
                self.figures.peak_nm = t.abs();
                self.figures.peak_joint = j;
                self.figures.peak_t_s = t_s;
            }
        }
    }
    pub fn figures(&self) -> TorqueFigures {
        let mut f = self.figures;
        f.rms_nm = if self.count == 0 {
            0.0
        } else {
            (self.sum_sq / self.count as f64).sqrt()
        };
        f
    }
}

impl Plan {
    /// The joints whose torques count, joint order: the arms always, an unlocked carriage
    /// where the scheme moves it (a prepositioned carriage only holds, as in the plan's
    /// max torque).
    pub fn counted_joints(&self) -> [bool; 6] {
        let moves = matches!(
            self.scheme,
            SchemeKind::Ongoing | SchemeKind::OngoingSpline { .. }
        );
        std::array::from_fn(|j| j < 3 || (moves && self.unlocked.contains(j - 2)))
    }

    /// The peak and RMS of the plan's own predicted torques.
    pub fn torque_figures(&self, manipulator: &Manipulator) -> TorqueFigures {
        let counted = self.counted_joints();
        let mut acc = TorqueAccumulator::default();
        for k in 0..self.trace.tau_nm.len() {
            acc.add(self.t_s(k), &self.torque_nm(k, manipulator), &counted);
        }
        acc.figures()
    }
}

/// Table 5's rows at the README's decision variables, sampled as plans are (for the tests of
/// what the rig streams for them).
#[cfg(test)]
pub(crate) mod table5 {
    use super::Plan;
    use crate::model::{Task, UnlockSet};
    use crate::profile::{Profile, TaskFile};
    use crate::resolve::{FINE_SAMPLES, Objective, ProblemSpec, SchemeKind, Weights};
    use std::path::Path;

    /// Table 5's rows at the README's decision variables.
    pub(crate) fn table5_plans(profile: &Profile) -> Vec<(String, Plan)> {
        let task =
            Task::from_file(&TaskFile::load(Path::new("profiles/tasks/paper-line.toml")).unwrap());
        let rows: [(&str, SchemeKind, Vec<f64>); 7] = [
            ("", SchemeKind::None, vec![]),
            ("1", SchemeKind::Prepositioning, vec![-0.0591]),
            ("1", SchemeKind::Ongoing, vec![-0.0591, -0.1011]),
            ("1,2", SchemeKind::Prepositioning, vec![-0.0602, 0.1075]),
            (
                "1,2",
                SchemeKind::Ongoing,
                vec![-0.0498, 0.1746, -0.0463, 0.1340],
            ),
            ("all", SchemeKind::Prepositioning, vec![0.0474, 0.0726, 0.3]),
            (
                "all",
                SchemeKind::Ongoing,
                vec![0.0361, 0.1419, 0.3, 0.0876, 0.0905, 0.3],
            ),
        ];
        rows.into_iter()
            .map(|(u, scheme, x)| {
                let unlocked = if u.is_empty() {
                    UnlockSet::NONE
                } else {
                    u.parse().unwrap()
                };
                let problem = ProblemSpec {
                    profile,
                    task: &task,
                    unlocked,
                    scheme,
                    objective: Objective::Weighted,
                    weights: Weights::from(&profile.cost),
                }
                .problem(FINE_SAMPLES);
                let plan = Plan::build(&problem, &task, &x).unwrap();
                (format!("{} {scheme}", unlocked.machine_name()), plan)
            })
            .collect()
    }
}
