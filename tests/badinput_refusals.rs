//! The plan preflight refuses what the rig must not run: each refusal is the right
//! `CheckFailure`, and its Display names the joint or the cause. Profiles with low limits are
//! copies of the real one, edited as text and loaded through the validating parser.

use pkmctl::model::{Task, UnlockSet};
use pkmctl::plan::{CheckFailure, Plan, check_against_rig, preflight};
use pkmctl::profile::{Profile, TaskFile};
use pkmctl::resolve::{Objective, Problem, SchemeKind, Weights};
use std::path::Path;

const PROFILE: &str = include_str!("../profiles/usp-3prrr.toml");

fn profile_with(edits: &[(&str, &str)]) -> Profile {
    let mut src = PROFILE.to_string();
    for (old, new) in edits {
        assert!(src.contains(old), "{old}");
        src = src.replacen(old, new, 1);
    }
    Profile::parse(&src, Path::new("edited.toml")).unwrap()
}

fn task() -> Task {
    Task::from_file(&TaskFile::load(Path::new("profiles/tasks/paper-line.toml")).unwrap())
}

fn plan(profile: &Profile, unlocked: UnlockSet, kind: SchemeKind, x: &[f64]) -> Plan {
    let task = task();
    let problem = Problem::new(
        profile,
        &task,
        unlocked,
        kind,
        Objective::Weighted,
        Weights::from(&profile.cost),
        1001,
    );
    Plan::build(&problem, &task, x).unwrap()
}

/// The 3PRRR ongoing plan the rig tests execute (it passes every check on the real profile).
fn plan_3prrr(profile: &Profile) -> Plan {
    plan(
        profile,
        UnlockSet::ALL,
        SchemeKind::Ongoing,
        &[0.036, 0.142, 0.25, 0.0876, 0.0905, 0.25],
    )
}

fn real() -> Profile {
    profile_with(&[])
}

#[test]
fn the_reference_plan_passes_every_check() {
    let p = real();
    let plan = plan_3prrr(&p);
    assert_eq!(preflight(&plan, &p), vec![]);
    assert_eq!(
        check_against_rig(&plan, &p, UnlockSet::ALL, &plan.start_position()),
        vec![]
    );
}

#[test]
fn a_kappa_above_the_limit_is_refused_with_its_value_time_and_limit() {
    let p = profile_with(&[("kappa_limit = 10.0", "kappa_limit = 1.0")]);
    let plan = plan_3prrr(&p);
    let f = preflight(&plan, &p);
    let [CheckFailure::Kappa { kappa, t_s, limit }] = f.as_slice() else {
        panic!("{f:?}")
    };
    assert_eq!(*limit, 1.0);
    assert_eq!(*kappa, plan.evaluation.max_kappa);
    assert!(*kappa > 1.0);
    assert!((0.0..=1.0).contains(t_s));
    let shown = f[0].to_string();
    assert!(shown.starts_with("kappa reaches "), "{shown}");
    assert!(
        shown.contains("above the singularity limit 1.000"),
        "{shown}"
    );
    assert!(shown.contains(&format!("at t = {t_s:.3} s")), "{shown}");
}

#[test]
fn a_torque_above_the_limit_is_refused_naming_each_joint() {
    let p = profile_with(&[("torque_limit_nm = 0.82", "torque_limit_nm = 0.01")]);
    let plan = plan_3prrr(&p);
    let f = preflight(&plan, &p);
    let torques: Vec<&CheckFailure> = f
        .iter()
        .filter(|c| matches!(c, CheckFailure::Torque { .. }))
        .collect();
    assert!(!torques.is_empty(), "{f:?}");
    assert_eq!(torques.len(), f.len(), "only torque refusals: {f:?}");
    for c in &torques {
        let CheckFailure::Torque {
            joint,
            torque_nm,
            limit_nm,
        } = c
        else {
            unreachable!()
        };
        assert!(plan.joint_names.contains(joint));
        assert!(*torque_nm > 0.01 && *limit_nm == 0.01);
        let shown = c.to_string();
        assert!(
            shown.starts_with(&format!("{joint} needs ")),
            "{shown} does not name the joint"
        );
        assert!(
            shown.ends_with("above the torque limit 0.010 N.m"),
            "{shown}"
        );
    }
    // the joint of the plan's peak torque is among them
    let peak = &plan.joint_names[plan.evaluation.max_torque_joint];
    assert!(
        torques
            .iter()
            .any(|c| matches!(c, CheckFailure::Torque { joint, .. } if joint == peak))
    );
}

#[test]
fn speeds_above_the_limits_are_refused_naming_the_joint_and_unit() {
    let p = profile_with(&[
        (
            "revolute_speed_limit_rad_s = 125.66",
            "revolute_speed_limit_rad_s = 0.01",
        ),
        (
            "prismatic_speed_limit_m_s = 0.2",
            "prismatic_speed_limit_m_s = 0.0001",
        ),
        // The approach speeds may not exceed the limits (the profile is refused otherwise).
        (
            "approach_revolute_rad_s = 2.0",
            "approach_revolute_rad_s = 0.01",
        ),
        (
            "approach_prismatic_m_s = 0.15",
            "approach_prismatic_m_s = 0.0001",
        ),
    ]);
    let plan = plan_3prrr(&p);
    let f = preflight(&plan, &p);
    let mut units = Vec::new();
    for c in &f {
        let CheckFailure::Speed {
            joint, rate, unit, ..
        } = c
        else {
            panic!("only speed refusals: {f:?}")
        };
        units.push(*unit);
        let shown = c.to_string();
        assert!(shown.starts_with(&format!("{joint} moves at ")), "{shown}");
        assert!(shown.contains(unit), "{shown}");
        if joint.starts_with("theta") {
            assert_eq!(*unit, "rad/s");
            assert!(shown.ends_with("above the limit 0.0100 rad/s"), "{shown}");
        } else {
            assert!(joint.starts_with("delta"), "{joint}");
            assert_eq!(*unit, "m/s");
            assert!(shown.ends_with("above the limit 0.0001 m/s"), "{shown}");
        }
        assert!(*rate > 0.0001);
    }
    // three arms and the two carriages that move (delta3 stays at 0.25 m: no refusal)
    assert_eq!(units.iter().filter(|u| **u == "rad/s").count(), 3, "{f:?}");
    assert_eq!(units.iter().filter(|u| **u == "m/s").count(), 2, "{f:?}");
    assert!(
        !f.iter().any(|c| c.to_string().starts_with("delta3")),
        "{f:?}"
    );
}

#[test]
fn a_singular_trajectory_is_refused_as_singular() {
    // PRRR+2RRR prepositioning at delta1 = -0.2745 m crosses a singularity on the paper line.
    let p = real();
    let plan = plan(
        &p,
        UnlockSet::from_chains(&[1]).unwrap(),
        SchemeKind::Prepositioning,
        &[-0.2745],
    );
    assert!(plan.evaluation.singular);
    let f = preflight(&plan, &p);
    assert_eq!(f.first(), Some(&CheckFailure::Singular), "{f:?}");
    assert!(
        !f.iter().any(|c| matches!(c, CheckFailure::Kappa { .. })),
        "singular, not a finite kappa: {f:?}"
    );
    assert_eq!(
        f[0].to_string(),
        "the trajectory crosses or touches a singularity"
    );
}

#[test]
fn a_delta_outside_the_stroke_is_refused_naming_the_axis() {
    // Planned on the real guide, checked against a rig with a shorter one.
    let plan = plan_3prrr(&real());
    let short = profile_with(&[("stroke_m = [-0.3, 0.3]", "stroke_m = [-0.2, 0.2]")]);
    let f = preflight(&plan, &short);
    let strokes: Vec<&CheckFailure> = f
        .iter()
        .filter(|c| matches!(c, CheckFailure::Stroke { .. }))
        .collect();
    // delta3 goes to 0.25 m and delta1 ends at 0.25 m
    assert!(!strokes.is_empty(), "{f:?}");
    for c in strokes {
        let CheckFailure::Stroke { chain, delta_m, .. } = c else {
            unreachable!()
        };
        assert!(delta_m.abs() > 0.2);
        let shown = c.to_string();
        assert!(
            shown.starts_with(&format!("delta{chain} reaches ")),
            "{shown}"
        );
        assert!(
            shown.contains("outside the stroke [-0.200, 0.200] m"),
            "{shown}"
        );
    }
}

#[test]
fn a_rig_away_from_the_start_pose_is_refused_naming_the_joint() {
    let p = real();
    let plan = plan_3prrr(&p);
    let mut at = plan.start_position();
    at[1] += 0.02; // theta2, beyond start_tolerance_rad = 0.01
    at[5] -= 0.005; // delta3, beyond start_tolerance_m = 0.001
    at[0] += 0.005; // theta1, within tolerance
    let f = check_against_rig(&plan, &p, UnlockSet::ALL, &at);
    assert_eq!(f.len(), 2, "{f:?}");
    let CheckFailure::StartPose {
        joint, tolerance, ..
    } = &f[0]
    else {
        panic!("{f:?}")
    };
    assert_eq!(joint, "theta2");
    assert_eq!(*tolerance, 0.01);
    assert!(
        f[0].to_string().starts_with("theta2 stands at "),
        "{}",
        f[0]
    );
    assert!(f[0].to_string().ends_with("(tolerance 0.0100)"), "{}", f[0]);
    let CheckFailure::StartPose { joint, .. } = &f[1] else {
        panic!("{f:?}")
    };
    assert_eq!(joint, "delta3");
    assert!(
        f[1].to_string().starts_with("delta3 stands at "),
        "{}",
        f[1]
    );
    assert!(f[1].to_string().ends_with("(tolerance 0.0010)"), "{}", f[1]);
}

#[test]
fn a_rig_with_another_lock_pattern_is_refused_naming_both() {
    let p = real();
    let plan = plan_3prrr(&p);
    let rig = UnlockSet::from_chains(&[1, 3]).unwrap();
    let f = check_against_rig(&plan, &p, rig, &plan.start_position());
    assert_eq!(f.len(), 1, "{f:?}");
    let CheckFailure::LockPattern { plan: pl, rig: r } = &f[0] else {
        panic!("{f:?}")
    };
    assert!(pl.contains(&UnlockSet::ALL.machine_name()), "{pl}");
    assert!(r.contains(&rig.machine_name()), "{r}");
    assert_eq!(
        f[0].to_string(),
        format!(
            "the plan is for {} {} but the rig has {} {} unlocked",
            UnlockSet::ALL.machine_name(),
            UnlockSet::ALL,
            rig.machine_name(),
            rig
        )
    );
}

/// Only a plan that passed every check against the rig becomes a `CheckedPlan`: its own
/// limits, the rig's lock pattern, the rig's position at its start (a locked axis compared at
/// the plan's own start: it stands where the profile locks it).
#[test]
fn a_checked_plan_is_made_only_by_passing_every_check_against_the_rig() {
    use pkmctl::plan::{CheckedPlan, RigStanding};
    use std::sync::Arc;
    let p = real();
    let reference = Arc::new(plan_3prrr(&p));
    let at_start = RigStanding {
        unlocked: UnlockSet::ALL,
        position: reference.start_position(),
    };
    let c = CheckedPlan::check(reference.clone(), &p, &at_start).unwrap();
    assert_eq!(c.unlocked(), UnlockSet::ALL);
    assert_eq!(c.plan(), &*reference);
    let other = RigStanding {
        unlocked: UnlockSet::from_chains(&[1, 3]).unwrap(),
        ..at_start
    };
    let f = CheckedPlan::check(reference.clone(), &p, &other).unwrap_err();
    assert!(matches!(f[0], CheckFailure::LockPattern { .. }), "{f:?}");
    let mut away = at_start;
    away.position[0] += 0.1;
    let f = CheckedPlan::check(reference.clone(), &p, &away).unwrap_err();
    assert!(f[0].is_start_pose() && !f[0].is_of_plan(), "{f:?}");
    // Its own limits first: a profile with a low kappa limit refuses it wherever the rig is.
    let low = profile_with(&[("kappa_limit = 10.0", "kappa_limit = 1.0")]);
    let f = CheckedPlan::check(reference, &low, &away).unwrap_err();
    assert!(
        matches!(f[0], CheckFailure::Kappa { .. }) && f[0].is_of_plan(),
        "{f:?}"
    );
    assert!(f.last().unwrap().is_start_pose(), "{f:?}");
    // A 3RRR plan: the locked carriages are compared at the plan's own start.
    let locked = Arc::new(plan(&p, UnlockSet::NONE, SchemeKind::None, &[]));
    let mut rig = RigStanding {
        unlocked: UnlockSet::NONE,
        position: locked.start_position(),
    };
    rig.position[3..].copy_from_slice(&[0.2, -0.2, 0.1]);
    assert!(CheckedPlan::check(locked, &p, &rig).is_ok());
}
