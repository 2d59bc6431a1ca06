//! The move to a plan's start runs at the profile's approach speeds (`limits.approach_*`): the
//! shortest duration that keeps every joint within them, a few seconds from home to the paper
//! line's start, and a plan that still passes every check of the preflight (torque, kappa,
//! speed) at that pace.

use pkmctl::bench::fixtures::{PAPER_3PRRR_ONGOING, paper_line_plan};
use pkmctl::plan::transfer::{transfer_duration_s, transfer_plan};
use pkmctl::plan::{Plan, preflight};
use pkmctl::profile::{AxisKind, Profile, TaskFile};
use std::path::Path;

fn profile() -> Profile {
    Profile::load(Path::new("profiles/usp-3prrr.toml")).unwrap()
}

/// Where homing leaves the rig: every axis at its home position (theta1..3, delta1..3).
fn home(p: &Profile) -> [f64; 6] {
    std::array::from_fn(|j| {
        let (kind, chain) = if j < 3 {
            (AxisKind::Revolute, j as u8 + 1)
        } else {
            (AxisKind::Prismatic, j as u8 - 2)
        };
        p.axis(kind, chain).unwrap().home_position
    })
}

fn paper_plan(p: &Profile) -> Plan {
    let tasks = TaskFile::tasks_dir_of(Path::new("profiles/usp-3prrr.toml"));
    paper_line_plan(p, &tasks, &PAPER_3PRRR_ONGOING).unwrap()
}

fn peak(rates: &[[f64; 3]]) -> f64 {
    rates
        .iter()
        .flat_map(|r| r.iter())
        .fold(0.0_f64, |m, v| m.max(v.abs()))
}

#[test]
fn the_move_to_the_paper_lines_start_takes_a_few_seconds_at_the_approach_speeds() {
    let p = profile();
    let transfer = transfer_plan(&p, &paper_plan(&p), &home(&p)).unwrap();
    let d = transfer_duration_s(&transfer);
    assert!((1.0..6.0).contains(&d), "{d} s");
    let l = &p.limits;
    let revolute = peak(&transfer.trace.theta_dot) / l.approach_revolute_rad_s;
    let prismatic = peak(&transfer.trace.delta_dot) / l.approach_prismatic_m_s;
    // Within the approach speeds, and no slower than it must be: one joint is at its speed.
    assert!(
        revolute <= 1.0 && prismatic <= 1.0,
        "{revolute} {prismatic}"
    );
    assert!(revolute.max(prismatic) > 0.95, "{revolute} {prismatic}");
    // The checks of any plan hold at this pace.
    let failures = preflight(&transfer, &p);
    assert!(failures.is_empty(), "{failures:?}");
}

#[test]
fn faster_approach_speeds_make_a_shorter_move() {
    let mut p = profile();
    let plan = paper_plan(&p);
    let slow = transfer_duration_s(&transfer_plan(&p, &plan, &home(&p)).unwrap());
    p.limits.approach_revolute_rad_s *= 1.25;
    p.limits.approach_prismatic_m_s =
        (p.limits.approach_prismatic_m_s * 1.25).min(p.limits.prismatic_speed_limit_m_s);
    let transfer = transfer_plan(&p, &plan, &home(&p)).unwrap();
    let fast = transfer_duration_s(&transfer);
    assert!(
        (fast / slow - 0.8).abs() < 0.02,
        "{slow} s at the shipped speeds, {fast} s at 1.25 x"
    );
    let failures = preflight(&transfer, &p);
    assert!(failures.is_empty(), "{failures:?}");
}
