//! The model against the paper (Table 5, MODEL.md) and against itself (Jacobians by central
//! differences, power balance).

use pkmctl::model::task::Task;
use pkmctl::model::*;
use pkmctl::profile::{Profile, TaskFile};
use std::path::Path;

fn profile() -> Profile {
    Profile::load(Path::new("profiles/usp-3prrr.toml")).expect("profile loads")
}

fn paper_task() -> Task {
    Task::from_file(&TaskFile::load(Path::new("profiles/tasks/paper-line.toml")).unwrap())
}

fn locked(m: &Manipulator) -> DeltaRates {
    DeltaRates {
        delta_m: m.locked_delta_m(),
        ..DeltaRates::default()
    }
}

/// Quintic delta from d0 to df over [0, T] (the ongoing scheme), for chain-indexed arrays.
fn ongoing(t: f64, big_t: f64, d0: [f64; 3], df: [f64; 3]) -> DeltaRates {
    let (s, sd, sdd) = TimeLaw::Quintic.eval(t / big_t);
    let mut d = DeltaRates::default();
    for i in 0..3 {
        let span = df[i] - d0[i];
        d.delta_m[i] = d0[i] + span * s;
        d.delta_dot[i] = span * sd / big_t;
        d.delta_ddot[i] = span * sdd / (big_t * big_t);
    }
    d
}

#[test]
fn table5_3rrr_row_max_kappa_and_torque() {
    let p = profile();
    let m = Manipulator::new(&p, UnlockSet::NONE);
    let samples = paper_task().sample(1001);
    let d = locked(&m);
    let ev = evaluate_trajectory(
        &m,
        &samples,
        |_| d,
        TrajectoryInput {
            count_prismatic: false,
        },
        None,
    )
    .unwrap();
    // Table 5: max kappa 2.508 (paper), within 0.05 %; max kappa at t = 0 (MODEL.md).
    assert!(
        (ev.max_kappa - 2.508).abs() / 2.508 < 5e-4,
        "max kappa {}",
        ev.max_kappa
    );
    assert_eq!(ev.max_kappa_sample, 0);
    // MODEL.md: 0.2555 N.m on theta_2, within 0.5 %.
    assert!(
        (ev.max_torque_nm - 0.2555).abs() / 0.2555 < 5e-3,
        "max torque {}",
        ev.max_torque_nm
    );
    assert_eq!(ev.max_torque_joint, 1, "theta_2");
    assert!(!ev.singular);
}

#[test]
fn an_unlocked_axis_held_still_leaves_the_3rrr_figures_and_reports_its_holding_effort() {
    // Prepositioning at delta = 0 is the 3RRR: same torques and kappa; the held axis's effort
    // (MODEL.md: about 0.0015 N.m) is reported apart, not counted.
    let p = profile();
    let samples = paper_task().sample(1001);
    let m0 = Manipulator::new(&p, UnlockSet::NONE);
    let m1 = Manipulator::new(&p, UnlockSet::from_chains(&[1]).unwrap());
    let d = locked(&m0);
    let input = TrajectoryInput {
        count_prismatic: false,
    };
    let a = evaluate_trajectory(&m0, &samples, |_| d, input, None).unwrap();
    let b = evaluate_trajectory(&m1, &samples, |_| d, input, None).unwrap();
    assert!((a.max_torque_nm - b.max_torque_nm).abs() < 1e-12);
    assert!((a.max_kappa - b.max_kappa).abs() < 1e-12);
    assert!(
        b.max_hold_nm > 0.0 && b.max_hold_nm < 0.01,
        "hold {}",
        b.max_hold_nm
    );
}

#[test]
fn every_unlock_subset_evaluates() {
    let p = profile();
    let samples = paper_task().sample(201);
    for set in UnlockSet::all_subsets() {
        let m = Manipulator::new(&p, set);
        let ev = evaluate_trajectory(
            &m,
            &samples,
            |k| ongoing(samples.t_s[k], 1.0, [0.02, -0.03, 0.01], [-0.01, 0.04, 0.0]),
            TrajectoryInput {
                count_prismatic: true,
            },
            None,
        )
        .unwrap_or_else(|e| panic!("{set}: {e}"));
        assert!(
            ev.max_torque_nm.is_finite() && ev.max_kappa.is_finite(),
            "{set}"
        );
        assert_eq!(m.n_theta(), 3 + set.len());
    }
}

/// theta(X, delta) by inverse kinematics, in chain order.
fn ik_theta(m: &Manipulator, x: [f64; 3], delta: [f64; 3], ws: &mut Workspace) -> [f64; 3] {
    let pose = PoseRates {
        x,
        ..PoseRates::default()
    };
    let d = DeltaRates {
        delta_m: delta,
        ..DeltaRates::default()
    };
    inverse_kinematics(m, &pose, &d, ws).unwrap();
    [0, 1, 2].map(|i| ws.chains[i].theta_rad())
}

#[test]
fn jacobians_match_central_differences_of_inverse_kinematics() {
    let p = profile();
    let m = Manipulator::new(&p, UnlockSet::ALL);
    let mut ws = Workspace::new();
    let x = [0.012, -0.021, 0.07];
    let delta = [0.03, -0.05, 0.02];
    let x_dot = [0.11, -0.07, 0.4];
    let delta_dot = [0.05, 0.02, -0.03];
    let pose = PoseRates {
        x,
        x_dot,
        ..PoseRates::default()
    };
    let d = DeltaRates {
        delta_m: delta,
        delta_dot,
        ..DeltaRates::default()
    };
    inverse_kinematics(&m, &pose, &d, &mut ws).unwrap();
    let jac = jacobians(&m, &ws);
    let analytic_theta_dot = [0, 1, 2].map(|i| ws.chains[i].theta_dot);
    let analytic_beta_dot = [0, 1, 2].map(|i| ws.chains[i].beta_dot);
    let analytic_b_dot = [0, 1, 2].map(|i| ws.chains[i].b_dot);
    // Central differences along (x_dot, delta_dot).
    let e = 1e-6;
    let step = |s: f64| {
        (
            [0, 1, 2].map(|k| x[k] + s * x_dot[k]),
            [0, 1, 2].map(|k| delta[k] + s * delta_dot[k]),
        )
    };
    let (xp, dp) = step(e);
    let (xm, dm) = step(-e);
    let tp = ik_theta(&m, xp, dp, &mut ws);
    let bp = [0, 1, 2].map(|i| ws.chains[i].beta_rad());
    let tm = ik_theta(&m, xm, dm, &mut ws);
    let bm = [0, 1, 2].map(|i| ws.chains[i].beta_rad());
    let mut theta_dot = nalgebra::SVector::<f64, 6>::zeros();
    for i in 0..3 {
        let fd = (tp[i] - tm[i]) / (2.0 * e);
        assert!(
            (fd - analytic_theta_dot[i]).abs() < 1e-6 * (1.0 + fd.abs()),
            "theta_dot {i}"
        );
        let fdb = (bp[i] - bm[i]) / (2.0 * e);
        assert!(
            (fdb - analytic_beta_dot[i]).abs() < 1e-6 * (1.0 + fdb.abs()),
            "beta_dot {i}"
        );
        theta_dot[i] = fd;
        theta_dot[3 + i] = delta_dot[i];
    }
    // A X_dot = B Theta_dot and X_dot = J Theta_dot.
    let xd = nalgebra::Vector3::from(x_dot);
    let lhs = jac.a * xd;
    let rhs = jac.b * theta_dot;
    assert!(
        (lhs - rhs).norm() < 1e-8,
        "A X_dot = B Theta_dot: {lhs} vs {rhs}"
    );
    let j = jac.j.expect("regular");
    assert!((j * theta_dot - xd).norm() < 1e-6, "J Theta_dot = X_dot");
    // Body Jacobians: link 2's angle rate through K_i2, link 1's through K_i1.
    for i in 0..3 {
        let k2 = &jac.bodies[i].k2;
        let beta_dot = (k2.row(2) * theta_dot)[0];
        assert!(
            (beta_dot - analytic_beta_dot[i]).abs() < 1e-6,
            "K_{i}2 beta_dot"
        );
        // K_i2's position rows give B_i's velocity, K_i1's angle row theta_i's rate.
        let b_dot = [(k2.row(0) * theta_dot)[0], (k2.row(1) * theta_dot)[0]];
        let analytic = analytic_b_dot[i];
        assert!(
            (b_dot[0] - analytic[0]).abs() < 1e-6 && (b_dot[1] - analytic[1]).abs() < 1e-6,
            "K_{i}2 B_dot {b_dot:?} vs {analytic:?}"
        );
        let k1 = &jac.bodies[i].k1;
        assert!(((k1.row(2) * theta_dot)[0] - analytic_theta_dot[i]).abs() < 1e-6);
    }
}

#[test]
fn power_balance_holds_at_every_sample_of_a_moving_3prrr_task() {
    // tau_g . Theta_dot = dT/dt, with dT/dt from the body velocities (no Jacobian involved).
    let mut p = profile();
    p.friction.prismatic_viscous_n_s_per_m = 0.0;
    let m = Manipulator::new(&p, UnlockSet::ALL);
    let task = paper_task();
    let samples = task.sample(401);
    let mut ws = Workspace::new();
    let mut worst: f64 = 0.0;
    for (k, x) in samples.points.iter().enumerate() {
        let d = ongoing(
            samples.t_s[k],
            1.0,
            [0.05, -0.04, 0.03],
            [-0.06, 0.05, -0.02],
        );
        inverse_kinematics(&m, x, &d, &mut ws).unwrap();
        assert!(generalised_forces(&m, x, &mut ws));
        let power: f64 = (0..m.n_theta())
            .map(|j| ws.tau_g[j] * ws.theta_dot[j])
            .sum();
        let dtdt = kinetic_energy_rate(&m, x, &ws);
        let scale = dtdt.abs().max(power.abs());
        if scale > 1e-9 {
            let rel = (power - dtdt).abs() / scale;
            worst = worst.max(rel);
            assert!(rel < 1e-8, "sample {k}: power {power} vs dT/dt {dtdt}");
        } else {
            assert!((power - dtdt).abs() < 1e-15, "sample {k}");
        }
    }
    assert!(worst < 1e-8);
}

#[test]
fn unreachable_pose_names_chain_and_singular_pose_gives_infinite_kappa() {
    let p = profile();
    let m = Manipulator::new(&p, UnlockSet::NONE);
    let mut ws = Workspace::new();
    let far = PoseRates {
        x: [0.4, 0.0, 0.0],
        ..PoseRates::default()
    };
    let err = inverse_kinematics(&m, &far, &locked(&m), &mut ws).unwrap_err();
    assert!(err.chain >= 1 && err.chain <= 3);
    assert!(err.to_string().contains(&format!("chain {}", err.chain)));

    // A Type-II singularity near delta_1 = -0.2745 for PRRR+2RRR prepositioning (MODEL.md): along
    // the task kappa blows up and det(A) changes sign while the poses stay reachable; never NaN.
    let m1 = Manipulator::new(&p, UnlockSet::from_chains(&[1]).unwrap());
    let samples = paper_task().sample(1001);
    let input = TrajectoryInput {
        count_prismatic: false,
    };
    let mut singular_at = Vec::new();
    let mut kmax: f64 = 0.0;
    for k in 0..=60 {
        let delta = -0.29 + k as f64 * 0.0005;
        let d = DeltaRates {
            delta_m: [delta, 0.0, 0.0],
            ..DeltaRates::default()
        };
        let ev = evaluate_trajectory(&m1, &samples, |_| d, input, None).unwrap();
        assert!(!ev.max_kappa.is_nan() && !ev.max_torque_nm.is_nan());
        if ev.singular {
            singular_at.push(delta);
        } else {
            kmax = kmax.max(ev.max_kappa);
        }
    }
    assert!(
        singular_at.iter().any(|d| (d + 0.2745).abs() < 0.002),
        "singular strokes {singular_at:?}"
    );
    assert!(kmax > 100.0, "kappa blows up near the singularity: {kmax}");
    // Exactly singular A (two identical rows) gives +inf.
    assert_eq!(
        kappa_of(&[[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]], 0.08).kappa,
        f64::INFINITY
    );
}

#[test]
fn planned_joint_angles_are_continuous_across_plus_minus_pi() {
    // theta2 of the paper's 3PRRR ongoing plan crosses -pi: the trace must not jump by 2 pi.
    let p = profile();
    let m = Manipulator::new(&p, UnlockSet::ALL);
    let samples = paper_task().sample(1001);
    let mut trace = Trace::default();
    evaluate_trajectory(
        &m,
        &samples,
        |k| {
            ongoing(
                samples.t_s[k],
                1.0,
                [0.036, 0.142, 0.25],
                [0.0876, 0.0905, 0.25],
            )
        },
        TrajectoryInput {
            count_prismatic: true,
        },
        Some(&mut trace),
    )
    .unwrap();
    let worst = trace
        .theta_rad
        .windows(2)
        .flat_map(|w| (0..3).map(move |i| (w[1][i] - w[0][i]).abs()))
        .fold(0.0, f64::max);
    assert!(worst < 0.1, "largest step between samples {worst} rad");
}
