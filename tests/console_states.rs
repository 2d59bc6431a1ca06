//! The console as a state machine, transition by transition, with its refusals.

use pkmctl::console::*;
use pkmctl::model::{Task, UnlockSet};
use pkmctl::plan::{Plan, PlanningError};
use pkmctl::profile::{Profile, TaskFile};
use pkmctl::resolve::{Objective, Problem, SchemeKind, Weights};
use std::path::Path;

fn profile() -> Profile {
    Profile::load(Path::new("profiles/usp-3prrr.toml")).unwrap()
}

fn plan_for(p: &Profile, chains: &[u8], kind: SchemeKind, x: &[f64]) -> Plan {
    let task =
        Task::from_file(&TaskFile::load(Path::new("profiles/tasks/paper-line.toml")).unwrap());
    let u = UnlockSet::from_chains(chains).unwrap();
    let prob = Problem::new(
        p,
        &task,
        u,
        kind,
        Objective::Weighted,
        Weights::from(&p.cost),
        1001,
    );
    Plan::build(&prob, &task, x).unwrap()
}

/// A console that has planned the 3PRRR ongoing scheme (the paper's deltas), and the plan.
fn planned_3prrr_ongoing() -> (Console, Plan) {
    let p = profile();
    let mut c = Console::new(p.clone());
    cmd(&mut c, "unlock 1,2,3").unwrap();
    cmd(&mut c, "scheme ongoing").unwrap();
    cmd(&mut c, "optimise").unwrap();
    let plan = plan_for(
        &p,
        &[1, 2, 3],
        SchemeKind::Ongoing,
        &[0.036, 0.142, 0.29, 0.088, 0.091, 0.29],
    );
    c.event(Event::Planned(Ok(Box::new(plan.clone()))));
    (c, plan)
}

fn cmd(c: &mut Console, line: &str) -> Result<Vec<Effect>, Refusal> {
    let mut all = Vec::new();
    for k in parse_command(line).unwrap() {
        all.extend(c.command(&k)?);
    }
    Ok(all)
}

/// The rig reports it is connected, holding the lock pattern it was asked for.
fn connected(c: &mut Console) -> Vec<Effect> {
    let held = c.selection.unlocked;
    c.event(Event::Connected(Ok(held)))
}

fn refused(c: &mut Console, line: &str) -> String {
    cmd(c, line).unwrap_err().to_string()
}

#[test]
fn refusals_say_why() {
    let mut c = Console::new(profile());
    assert_eq!(refused(&mut c, "execute"), "execute: no plan yet");
    assert_eq!(refused(&mut c, "home"), "home: not connected");
    assert_eq!(
        refused(&mut c, "cancel"),
        "cancel: nothing to cancel: not planning"
    );
    assert_eq!(
        refused(&mut c, "scheme ongoing"),
        "scheme: no prismatic axis is unlocked: the 3RRR has no scheme but none"
    );
    assert_eq!(refused(&mut c, "stop"), "stop: nothing is moving");
    assert_eq!(refused(&mut c, "reset"), "reset: nothing to reset (idle)");
}

#[test]
fn plan_connect_home_execute_done() {
    let p = profile();
    let mut c = Console::new(p.clone());
    cmd(&mut c, "unlock 1,2,3").unwrap();
    assert_eq!(c.selection.unlocked, UnlockSet::ALL);
    assert_eq!(c.selection.scheme, SchemeKind::Prepositioning);
    cmd(&mut c, "scheme ongoing").unwrap();
    let fx = cmd(&mut c, "optimise").unwrap();
    assert!(matches!(fx[0], Effect::StartOptimiser(_)));
    assert_eq!(c.state, State::Planning);
    assert!(refused(&mut c, "unlock 2").contains("cancel first"));
    let plan = plan_for(
        &p,
        &[1, 2, 3],
        SchemeKind::Ongoing,
        &[0.036, 0.142, 0.29, 0.088, 0.091, 0.29],
    );
    c.event(Event::Planned(Ok(Box::new(plan.clone()))));
    assert_eq!(c.state, State::Planned);
    assert!(c.checks.is_empty(), "{:?}", c.checks);
    assert_eq!(refused(&mut c, "execute"), "execute: not connected");
    assert_eq!(
        cmd(&mut c, "connect").unwrap()[0],
        Effect::Connect(UnlockSet::ALL)
    );
    assert_eq!(c.state, State::Connecting);
    connected(&mut c);
    assert_eq!(c.state, State::Connected);
    assert!(refused(&mut c, "unlock 2").contains("disconnect before"));
    assert_eq!(refused(&mut c, "execute"), "execute: not homed: home first");
    cmd(&mut c, "home").unwrap();
    assert_eq!(c.state, State::Homing);
    assert!(refused(&mut c, "execute").contains("busy (homing)"));
    c.event(Event::Homed(Ok(())));
    assert_eq!(c.state, State::Ready);
    // Not at the start pose: refused, go to start first.
    assert!(refused(&mut c, "execute").contains("go to start first"));
    assert!(matches!(
        cmd(&mut c, "start").unwrap()[0],
        Effect::PlanMoveToStart { .. }
    ));
    assert_eq!(c.state, State::Moving);
    // The move planned (here: one that starts where the rig stands) is checked, then run.
    c.event(Event::Joints(JointView {
        position: plan.start_position(),
        ..JointView::default()
    }));
    let fx = c.event(Event::MoveToStartPlanned(Ok(Box::new(plan.clone()))));
    assert!(matches!(fx[0], Effect::MoveToStart(_)), "{fx:?}");
    c.event(Event::MovedToStart(Ok(())));
    assert!(matches!(
        cmd(&mut c, "execute").unwrap()[0],
        Effect::Execute(_)
    ));
    assert_eq!(c.state, State::Executing);
    c.event(Event::Executed(Ok(Execution {
        duration_s: 1.0,
        measured_peak_nm: [0.18; 6],
        predicted_peak_nm: [0.18; 6],
        streamed_peak_nm: None,
        peak_following_error: [0.0; 6],
    })));
    assert_eq!(c.state, State::Done);
    assert_eq!(c.measured_peak_nm(), Some(0.18));
}

#[test]
fn estop_is_accepted_everywhere_and_holds_until_reset() {
    // From every state on the way to execution.
    let steps: [&dyn Fn(&mut Console); 5] = [
        &|_| {},
        &|c| {
            cmd(c, "connect").unwrap();
        },
        &|c| {
            connected(c);
        },
        &|c| {
            cmd(c, "home").unwrap();
        },
        &|c| {
            c.event(Event::Homed(Ok(())));
            cmd(c, "jog 1 0.1").unwrap();
        },
    ];
    for n in 0..steps.len() {
        let mut c = Console::new(profile());
        for s in &steps[..=n] {
            s(&mut c);
        }
        let before = c.state;
        let fx = cmd(&mut c, "estop").unwrap();
        assert!(matches!(fx[0], Effect::EStop(_)), "from {before}");
        assert_eq!(c.state, State::EStopped, "from {before}");
    }
    let mut c = Console::new(profile());
    cmd(&mut c, "estop").unwrap();
    assert!(refused(&mut c, "optimise").contains("e-stopped"));
    cmd(&mut c, "reset").unwrap();
    assert_eq!(c.state, State::Idle);
    // During planning: e-stop cancels the optimiser too, and a late plan is ignored.
    cmd(&mut c, "optimise").unwrap();
    let fx = cmd(&mut c, "estop").unwrap();
    assert!(fx.contains(&Effect::CancelOptimiser));
    let p = profile();
    c.event(Event::Planned(Ok(Box::new(plan_for(
        &p,
        &[],
        SchemeKind::None,
        &[],
    )))));
    assert_eq!(c.state, State::EStopped);
}

#[test]
fn locked_axis_jog_refused_and_fault_needs_reset() {
    let mut c = Console::new(profile());
    cmd(&mut c, "unlock 1").unwrap();
    cmd(&mut c, "connect").unwrap();
    connected(&mut c);
    cmd(&mut c, "home").unwrap();
    c.event(Event::Homed(Ok(())));
    assert_eq!(
        refused(&mut c, "jog 5 0.01"),
        "jog: axis 5 (delta2) is locked"
    );
    cmd(&mut c, "jog 4 0.01").unwrap();
    assert_eq!(c.state, State::Jogging);
    cmd(&mut c, "jog 4 0.01").unwrap(); // the dead-man refresh
    c.event(Event::Fault(
        "delta1 (node 4): EMCY 0x8611 following error".into(),
    ));
    assert_eq!(c.state, State::Faulted);
    assert!(c.reason.contains("node 4"));
    assert!(refused(&mut c, "home").contains("faulted"));
    assert_eq!(cmd(&mut c, "reset").unwrap(), vec![Effect::FaultReset]);
    c.event(Event::ResetDone(Ok(())));
    assert_eq!(c.state, State::Ready);
}

#[test]
fn a_plan_for_another_lock_pattern_is_refused() {
    let p = profile();
    let mut c = Console::new(p.clone());
    cmd(&mut c, "unlock 1").unwrap();
    cmd(&mut c, "connect").unwrap();
    connected(&mut c);
    cmd(&mut c, "home").unwrap();
    c.event(Event::Homed(Ok(())));
    // A plan made for the 3PRRR arrives (e.g. loaded): execution is refused.
    cmd(&mut c, "optimise").unwrap();
    c.event(Event::Planned(Ok(Box::new(plan_for(
        &p,
        &[1, 2, 3],
        SchemeKind::Ongoing,
        &[0.036, 0.142, 0.29, 0.088, 0.091, 0.29],
    )))));
    let r = refused(&mut c, "execute");
    assert!(r.contains("the plan is for 3PRRR"), "{r}");
}

#[test]
fn selection_change_discards_the_plan_and_quit_stops_motion() {
    let p = profile();
    let mut c = Console::new(p.clone());
    cmd(&mut c, "optimise").unwrap();
    c.event(Event::Planned(Ok(Box::new(plan_for(
        &p,
        &[],
        SchemeKind::None,
        &[],
    )))));
    assert!(c.plan.is_some());
    cmd(&mut c, "unlock 2").unwrap();
    assert!(c.plan.is_none());
    assert_eq!(c.state, State::Idle);
    cmd(&mut c, "connect").unwrap();
    connected(&mut c);
    cmd(&mut c, "home").unwrap();
    let fx = cmd(&mut c, "quit").unwrap();
    assert!(matches!(fx[0], Effect::EStop(_)));
    assert!(fx.contains(&Effect::Disconnect));
    assert!(fx.contains(&Effect::Quit));
}

fn optimum(w1: f64, tau: f64, kappa: f64) -> pkmctl::resolve::ParetoPoint {
    pkmctl::resolve::ParetoPoint {
        w_torque: w1,
        w_kappa: 1.0 - w1,
        max_torque_nm: tau,
        max_kappa: kappa,
        x: vec![0.0],
    }
}

#[test]
fn a_pareto_sweep_plans_without_losing_the_plan_and_ignores_stale_outcomes() {
    let p = profile();
    let mut c = Console::new(p.clone());
    cmd(&mut c, "unlock 1").unwrap();
    cmd(&mut c, "optimise").unwrap();
    c.event(Event::Planned(Ok(Box::new(plan_for(
        &p,
        &[1],
        SchemeKind::Prepositioning,
        &[-0.0591],
    )))));
    assert_eq!(c.state, State::Planned);
    let fx = cmd(&mut c, "pareto 3").unwrap();
    let Effect::StartPareto { id, points, .. } = fx[0].clone() else {
        panic!("{fx:?}")
    };
    assert_eq!((points, c.state), (3, State::Planning));
    assert!(c.plan.is_some(), "the sweep keeps the plan");
    assert_eq!(refused(&mut c, "optimise"), "optimise: busy (planning)");
    // An optimiser's late answer does not end the sweep; an older sweep's points are dropped.
    c.event(Event::Planned(Err(PlanningError::Cancelled)));
    c.event(Event::ParetoPoint(id - 1, optimum(0.0, 9.0, 9.0)));
    assert_eq!(c.state, State::Planning);
    c.event(Event::ParetoPoint(id, optimum(0.0, 0.20, 1.40)));
    c.event(Event::ParetoPoint(id, optimum(0.5, 0.19, 1.45)));
    c.event(Event::ParetoPoint(id, optimum(1.0, 0.19, 1.50)));
    c.event(Event::ParetoDone(id, Ok(())));
    assert_eq!(c.state, State::Planned);
    assert_eq!(c.pareto.points.len(), 3);
    assert_eq!(c.pareto.front(), vec![true, true, false]);
    assert!(!c.pareto.running);
    assert!(
        c.reason.contains("3 points, 2 on the front"),
        "{}",
        c.reason
    );
    // Cancel ends a sweep through its own outcome; an e-stop ends it at once.
    cmd(&mut c, "pareto").unwrap();
    assert_eq!(c.pareto.total, PARETO_POINTS);
    assert!(matches!(
        cmd(&mut c, "cancel").unwrap()[0],
        Effect::CancelOptimiser
    ));
    c.event(Event::ParetoDone(
        c.pareto.id,
        Err(PlanningError::Cancelled),
    ));
    assert_eq!(c.state, State::Planned);
    assert!(
        c.reason.contains("after 0 of 11 points: cancelled"),
        "{}",
        c.reason
    );
    cmd(&mut c, "pareto 2").unwrap();
    let fx = cmd(&mut c, "estop").unwrap();
    assert!(fx.contains(&Effect::CancelOptimiser));
    assert!(!c.pareto.running);
    c.event(Event::ParetoPoint(c.pareto.id, optimum(0.0, 0.2, 1.4)));
    c.event(Event::ParetoDone(c.pareto.id, Ok(())));
    assert_eq!(c.state, State::EStopped);
    assert!(c.pareto.points.is_empty());
}

#[test]
fn a_jog_beyond_the_profile_jog_limits_is_refused_and_the_rig_stays_ready() {
    let p = profile();
    let mut c = Console::new(p);
    cmd(&mut c, "unlock 1,2,3").unwrap();
    cmd(&mut c, "connect").unwrap();
    connected(&mut c);
    cmd(&mut c, "home").unwrap();
    c.event(Event::Homed(Ok(())));
    assert_eq!(c.state, State::Ready);
    assert_eq!(
        refused(&mut c, "jog theta1 1e308"),
        "jog: 1e308 rad/s is beyond the jog limit 1 rad/s (limits.jog_revolute_rad_s)"
    );
    assert_eq!(
        refused(&mut c, "jog delta2 -0.05"),
        "jog: -0.05 m/s is beyond the jog limit 0.02 m/s (limits.jog_prismatic_m_s)"
    );
    assert_eq!(
        refused(&mut c, "jog x 0.5"),
        "jog: 0.5 m/s is beyond the jog limit 0.02 m/s (limits.jog_platform_m_s)"
    );
    assert_eq!(
        refused(&mut c, "jog alpha -1e9"),
        "jog: -1e9 rad/s is beyond the jog limit 0.5 rad/s (limits.jog_platform_rad_s)"
    );
    assert_eq!(c.state, State::Ready);
    // At the limit, accepted.
    assert!(matches!(
        cmd(&mut c, "jog alpha 0.5").unwrap()[0],
        Effect::JogPlatform { .. }
    ));
    assert_eq!(c.state, State::Jogging);
}

/// Issue 12: `connect` then at once `unlock 2` was accepted while the rig connected as
/// PRRR+2RRR; the rig holds its lock pattern from the connect on.
#[test]
fn the_lock_pattern_is_refused_while_connecting_and_connected() {
    let mut c = Console::new(profile());
    cmd(&mut c, "unlock 1").unwrap();
    let fx = cmd(&mut c, "connect").unwrap();
    assert_eq!(
        fx[0],
        Effect::Connect(UnlockSet::from_chains(&[1]).unwrap())
    );
    assert_eq!(c.state, State::Connecting);
    assert_eq!(
        refused(&mut c, "unlock 2"),
        "unlock: connecting: the rig connects as PRRR+2RRR {1}; disconnect once connected to \
         change the lock pattern"
    );
    assert!(refused(&mut c, "lock 1").starts_with("lock: connecting:"));
    assert_eq!(c.selection.unlocked, UnlockSet::from_chains(&[1]).unwrap());
    connected(&mut c);
    for s in ["unlock 2", "lock 1", "unlock all"] {
        assert!(refused(&mut c, s).contains("disconnect before"), "{s}");
    }
    cmd(&mut c, "home").unwrap();
    assert!(refused(&mut c, "unlock 3").contains("disconnect before"));
    c.event(Event::Homed(Ok(())));
    c.event(Event::Fault(
        "theta1 (node 1): EMCY 0x8611 following error".into(),
    ));
    assert_eq!(c.state, State::Faulted);
    assert!(refused(&mut c, "unlock 3").contains("disconnect before"));
    cmd(&mut c, "reset").unwrap();
    c.event(Event::ResetDone(Ok(())));
    cmd(&mut c, "disconnect").unwrap();
    // Disconnected: the pattern is the operator's again.
    cmd(&mut c, "unlock 2").unwrap();
    assert_eq!(
        c.selection.unlocked,
        UnlockSet::from_chains(&[1, 2]).unwrap()
    );
    // A failed connect leaves nothing held: the pattern may change after the reset.
    cmd(&mut c, "connect").unwrap();
    c.event(Event::Connected(Err(
        pkmctl::console::opener::ConnectError::Rig(pkmctl::rig::RigError::Gone),
    )));
    assert_eq!(c.state, State::Faulted);
    cmd(&mut c, "reset").unwrap();
    cmd(&mut c, "lock 1,2").unwrap();
    assert_eq!(c.selection.unlocked, UnlockSet::NONE);
}

/// The console shows the pattern the rig reports, and checks plans against it, not against
/// what it asked for.
#[test]
fn the_console_takes_the_rigs_lock_pattern_from_its_report() {
    let (mut c, plan) = planned_3prrr_ongoing();
    cmd(&mut c, "connect").unwrap();
    let rig = UnlockSet::from_chains(&[1]).unwrap();
    c.event(Event::Connected(Ok(rig)));
    assert_eq!(c.rig_unlocked, Some(rig));
    assert_eq!(c.machine(), rig);
    assert!(
        c.messages
            .last()
            .unwrap()
            .starts_with("warning: the rig holds PRRR+2RRR {1}"),
        "{:?}",
        c.messages
    );
    cmd(&mut c, "home").unwrap();
    c.event(Event::Homed(Ok(())));
    c.event(Event::Joints(JointView {
        position: plan.start_position(),
        ..JointView::default()
    }));
    let want = "the plan is for 3PRRR {1,2,3} but the rig has PRRR+2RRR {1} unlocked";
    assert_eq!(refused(&mut c, "execute"), format!("execute: {want}"));
    assert_eq!(refused(&mut c, "start"), format!("start: {want}"));
    assert_eq!(
        refused(&mut c, "jog delta2 0.01"),
        "jog: axis 5 (delta2) is locked"
    );
}

/// The move to the start is itself checked against the rig before it runs, and one planned
/// after a stop does not run.
#[test]
fn the_move_to_start_runs_only_checked_and_only_while_moving() {
    let (mut c, plan) = planned_3prrr_ongoing();
    cmd(&mut c, "connect").unwrap();
    connected(&mut c);
    cmd(&mut c, "home").unwrap();
    c.event(Event::Homed(Ok(())));
    // A move planned, then stopped before it came back: it is dropped.
    cmd(&mut c, "start").unwrap();
    cmd(&mut c, "stop").unwrap();
    c.event(Event::Stopped("operator stop".into()));
    assert_eq!(c.state, State::Ready);
    let fx = c.event(Event::MoveToStartPlanned(Ok(Box::new(plan.clone()))));
    assert!(fx.is_empty(), "{fx:?}");
    // A move that does not start where the rig stands (all joints at 0) is refused.
    cmd(&mut c, "start").unwrap();
    let fx = c.event(Event::MoveToStartPlanned(Ok(Box::new(plan.clone()))));
    assert!(
        !fx.iter().any(|e| matches!(e, Effect::MoveToStart(_))),
        "{fx:?}"
    );
    assert_eq!(c.state, State::Faulted);
    assert!(
        c.reason
            .starts_with("move to start refused: theta1 stands at"),
        "{}",
        c.reason
    );
}
