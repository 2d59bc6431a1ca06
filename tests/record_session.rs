//! A recorded session with every topic, read back by our reader and by the reference
//! Python `mcap` package; flushing on an injected clock; finishing on drop.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use pkmctl::record::*;
use serde_json::Value;

/// 2023-11-14T22:13:20Z.
const WALL: u64 = 1_700_000_000_000_000_000;
const MS: u64 = 1_000_000;

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pkmctl-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Runs tests/interop/read_mcap.py; fails (never skips) if the Python package is missing.
#[path = "interop/python.rs"]
mod python;

/// The independent reader: the Python `mcap` package.
fn python_read(path: &Path, extra: &[&str]) -> Value {
    python::read_mcap(path, extra)
}

fn plan() -> PlanMsg {
    let n = 11;
    let t_s: Vec<f64> = (0..n).map(|i| i as f64 * 0.1).collect();
    let wave = |amp: f64| {
        t_s.iter()
            .map(|t| amp * (6.0 * t).sin())
            .collect::<Vec<_>>()
    };
    PlanMsg {
        timestamp: Time::from_ns(WALL),
        plan_id: "p1".into(),
        machine: "PRRR+2RRR".into(),
        unlocked: vec![1],
        scheme: "prepositioning".into(),
        objective: "tau/tau_max + kappa/kappa_max".into(),
        decision_variables: vec![0.012],
        cost: 1.203,
        cost_terms: vec![
            CostTerm {
                name: "torque".into(),
                value: 0.44,
                weight: 1.0,
            },
            CostTerm {
                name: "kappa".into(),
                value: 0.762,
                weight: 1.0,
            },
        ],
        joint_names: vec![
            "theta1".into(),
            "theta2".into(),
            "theta3".into(),
            "delta1".into(),
        ],
        theta_rad: vec![wave(1.0), wave(0.5), wave(0.25)],
        delta_m: vec![vec![0.012; n], vec![0.0; n], vec![0.0; n]],
        // Peaks: 0.176 (theta1, Table 5 PRRR+2RRR prepositioning), 0.1, 0.05, 2.0 N.
        tau_nm: vec![
            t_s.iter().map(|t| -0.176 * (t * 10.0 / 10.0)).collect(),
            vec![0.1; n],
            vec![-0.05; n],
            vec![2.0; n],
        ],
        kappa: t_s.iter().map(|t| 2.0 + 0.286 * t).collect(),
        t_s,
    }
}

const N_SAMPLES: usize = 100;

/// Logs one message of every kind, an execution of `p1` with `N_SAMPLES` samples, a fault.
fn record_session(h: &RecorderHandle) {
    let mut t = WALL;
    let mut at = |dt_ms: u64| {
        t += dt_ms * MS;
        t
    };
    let ts = |t: u64| Time::from_ns(t);
    let t1 = at(1);
    h.log(
        t1,
        StateTransitionMsg {
            timestamp: ts(t1),
            from: "idle".into(),
            to: "planning".into(),
            reason: "optimise".into(),
        },
    )
    .unwrap();
    for i in 0..3u64 {
        let t = at(10);
        h.log(
            t,
            OptimiserProgressMsg {
                timestamp: ts(t),
                phase: if i < 2 {
                    "global".into()
                } else {
                    "local".into()
                },
                iteration: i,
                evaluations: 100 * (i + 1),
                best_cost: 1.3 - 0.03 * i as f64,
                best_terms: vec![],
                best_x: vec![0.01 * i as f64],
                elapsed_s: 0.01 * i as f64,
            },
        )
        .unwrap();
    }
    let t2 = at(1);
    h.log(t2, plan()).unwrap();
    h.flush();
    let t3 = at(1);
    h.log(t3, LogMsg::new(t3, LogLevel::Info, "console", "execute p1"))
        .unwrap();
    let t4 = at(1);
    h.log(
        t4,
        CanFrameMsg::new(t4, 0x080, 0, &[], CanFrameKind::Data, Direction::Tx),
    )
    .unwrap();
    h.log(
        t4,
        CanFrameMsg::new(t4, 0x282, 8, &[], CanFrameKind::Remote, Direction::Tx),
    )
    .unwrap();
    let mut err = CanFrameMsg::new(t4, 0, 0, &[], CanFrameKind::Error, Direction::Rx);
    err.error = "error passive".into();
    h.log(t4, err).unwrap();
    h.log(
        t4,
        CanFrameMsg::new(
            t4,
            0x181,
            4,
            &[0xde, 0xad, 0xbe, 0xef],
            CanFrameKind::Data,
            Direction::Rx,
        ),
    )
    .unwrap();
    let start = at(1);
    h.log(
        start,
        ExecutionMsg {
            timestamp: ts(start),
            plan_id: "p1".into(),
            event: ExecutionEvent::Start,
            start: ts(start),
            end: ts(start),
            outcome: String::new(),
        },
    )
    .unwrap();
    let names: Vec<String> = ["theta1", "theta2", "theta3", "delta1"]
        .map(String::from)
        .to_vec();
    for i in 0..N_SAMPLES {
        let t = at(10);
        let x = i as f64 / N_SAMPLES as f64;
        h.log(
            t,
            SetpointsMsg {
                timestamp: ts(t),
                plan_id: "p1".into(),
                t_s: x,
                t_plan_s: x,
                name: names.clone(),
                position: vec![x; 4],
                velocity: vec![1.0; 4],
                acceleration: vec![0.0; 4],
            },
        )
        .unwrap();
        // Measured peaks: 0.315 (theta1, Table 5 experimental), 0.12, 0.05, 2.5 N.
        let theta1 = if i == 50 { -0.315 } else { 0.2 * x };
        h.log(
            t,
            JointStateMsg {
                timestamp: ts(t),
                t_s: 0.0,
                name: names.clone(),
                position: vec![x; 4],
                velocity: vec![1.0; 4],
                effort: vec![theta1, 0.12, 0.05, 2.5],
                current: vec![0.5; 4],
            },
        )
        .unwrap();
    }
    let tf = at(1);
    h.log(tf, FaultMsg::plain(tf, "node 2", 0x8611, "following error"))
        .unwrap();
    let end = at(1);
    h.log(
        end,
        ExecutionMsg {
            timestamp: ts(end),
            plan_id: "p1".into(),
            event: ExecutionEvent::End,
            start: ts(start),
            end: ts(end),
            outcome: "completed".into(),
        },
    )
    .unwrap();
    let t5 = at(1);
    h.log(
        t5,
        StateTransitionMsg {
            timestamp: ts(t5),
            from: "executing".into(),
            to: "ready".into(),
            reason: "execution completed".into(),
        },
    )
    .unwrap();
    // A joint state after the execution must not count in it.
    let t6 = at(10);
    h.log(
        t6,
        JointStateMsg {
            timestamp: ts(t6),
            t_s: 0.0,
            name: names.clone(),
            position: vec![0.0; 4],
            velocity: vec![0.0; 4],
            effort: vec![9.0; 4],
            current: vec![0.0; 4],
        },
    )
    .unwrap();
}

fn assert_json_close(a: &Value, b: &Value) {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            assert!((x - y).abs() <= 1e-15 * x.abs().max(1.0), "{x} != {y}");
        }
        (Value::Array(x), Value::Array(y)) => {
            assert_eq!(x.len(), y.len());
            x.iter().zip(y).for_each(|(x, y)| assert_json_close(x, y));
        }
        (Value::Object(x), Value::Object(y)) => {
            assert_eq!(x.len(), y.len());
            for (k, v) in x {
                assert_json_close(v, &y[k]);
            }
        }
        _ => assert_eq!(a, b),
    }
}

fn expected_counts() -> Vec<(&'static str, u64)> {
    vec![
        ("/plan", 1),
        ("/setpoints", N_SAMPLES as u64),
        ("/joint_state", N_SAMPLES as u64 + 1),
        ("/can/frames", 4),
        ("/console/state", 2),
        ("/console/log", 1),
        ("/faults", 1),
        ("/optimiser/progress", 3),
        ("/execution", 2),
    ]
}

#[test]
fn a_session_with_every_topic_reads_back_with_our_reader_and_python_mcap() {
    let dir = temp_dir("session");
    let h = Recorder::new(&dir, "PRRR+2RRR").start(WALL).unwrap();
    assert_eq!(h.path(), dir.join("20231114-221320-PRRR+2RRR.mcap"));
    record_session(&h);
    let path = h.finish().unwrap();
    assert_eq!(h.status().state, RecorderState::Finished);

    // Our reader.
    let s = read_log(&path).unwrap();
    assert!(s.complete, "{:?}", s.truncated);
    assert_eq!(s.decode_errors, 0);
    for (topic, count) in expected_counts() {
        let t = s
            .topics
            .iter()
            .find(|t| t.topic == topic)
            .unwrap_or_else(|| panic!("{topic}"));
        assert_eq!(t.count, count, "{topic}");
        let ours = Topic::from_name(topic).unwrap();
        assert_eq!(t.schema_encoding, ours.schema_encoding(), "{topic}");
        assert_eq!(t.message_encoding, ours.message_encoding(), "{topic}");
    }
    assert_eq!(
        s.topics
            .iter()
            .find(|t| t.topic == "/console/log")
            .unwrap()
            .schema_name,
        "foxglove.Log"
    );
    let total: u64 = expected_counts().iter().map(|c| c.1).sum();
    assert_eq!(s.message_count, total);
    assert_eq!(s.start_ns, Some(WALL + MS));
    assert_eq!(s.faults.len(), 1);
    assert_eq!(s.faults[0].code, 0x8611);
    let (_, LogMessage::Plan(p)) = s.on(Topic::Plan).next().unwrap() else {
        panic!()
    };
    // serde_json without `float_roundtrip` may parse the last digit of a float 1 ulp off.
    assert_json_close(
        &serde_json::to_value(p).unwrap(),
        &serde_json::to_value(plan()).unwrap(),
    );

    // The report: summary and the Table 5-style block.
    let text = report(&s);
    assert!(text.contains("file      complete"), "{text}");
    assert!(text.contains("/joint_state"), "{text}");
    assert!(text.contains("faults    1"), "{text}");
    assert!(text.contains("following error"), "{text}");
    assert!(text.contains("executions 1"), "{text}");
    assert!(
        text.contains("PRRR+2RRR  unlocked [1]  prepositioning  completed"),
        "{text}"
    );
    let execs = pkmctl::record::report::executions(&s);
    let e = &execs[0];
    assert_eq!(e.joint_state_samples, N_SAMPLES);
    let theta1 = &e.joints[0];
    assert_eq!(theta1.name, "theta1");
    assert!((theta1.predicted_nm.unwrap() - 0.176).abs() < 1e-12);
    assert!((theta1.measured_nm.unwrap() - 0.315).abs() < 1e-12);
    assert!((theta1.ratio.unwrap() - 0.315 / 0.176).abs() < 1e-12);
    assert_eq!(e.predicted_max_nm, Some(0.176));
    assert_eq!(e.measured_max_nm, Some(0.315));
    assert_eq!(
        e.joints[3].measured_nm,
        Some(2.5),
        "delta1 sample after the end not counted"
    );
    assert!(
        text.contains("torque (N.m) predicted 0.176  measured 0.315  ratio 1.79"),
        "{text}"
    );

    // The reference Python reader, linear and indexed.
    let py = python_read(&path, &[]);
    assert_eq!(py["complete"], true, "{py}");
    assert_eq!(py["error"], Value::Null, "{py}");
    assert_eq!(py["invalid_json"], serde_json::json!([]), "{py}");
    assert_eq!(py["message_count"], total);
    for (topic, count) in expected_counts() {
        let t = &py["topics"][topic];
        assert_eq!(t["count"], count, "{topic}: {py}");
        let known = Topic::from_name(topic).unwrap();
        assert_eq!(t["schema_encoding"], known.schema_encoding(), "{topic}");
        assert_eq!(t["message_encoding"], known.message_encoding(), "{topic}");
        let ours = s.topics.iter().find(|x| x.topic == topic).unwrap();
        assert_eq!(t["schema_name"], ours.schema_name.as_str());
        assert_eq!(
            py["summary"]["channel_message_counts"][topic], count,
            "{py}"
        );
        assert_eq!(py["summary"]["indexed_counts"][topic], count, "{py}");
    }
    assert_eq!(py["topics"]["/console/log"]["schema_name"], "foxglove.Log");
    assert_eq!(py["summary"]["message_count"], total);
}

#[test]
fn log_command_gives_the_report_as_text_and_json() {
    let dir = temp_dir("command");
    let h = Recorder::new(&dir, "3PRRR").start(WALL).unwrap();
    record_session(&h);
    let path = h.finish().unwrap();
    let text = log_command(&path, false).unwrap().text;
    assert!(text.contains("executions 1"));
    let json: Value = serde_json::from_str(&log_command(&path, true).unwrap().text).unwrap();
    assert_eq!(json["complete"], true);
    assert_eq!(json["executions"][0]["plan_id"], "p1");
    assert_eq!(json["executions"][0]["joints"][0]["measured_nm"], 0.315);
    assert_eq!(json["faults"][0]["source"], "node 2");
    let missing = log_command(&dir.join("nope.mcap"), false).unwrap_err();
    assert!(format!("{missing:#}").contains("nope.mcap"), "{missing:#}");
}

fn wait_until(what: &str, mut f: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !f() {
        assert!(
            t0.elapsed() < Duration::from_secs(5),
            "timed out waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
}

#[test]
fn periodic_flush_follows_the_injected_clock_and_explicit_flushes_are_immediate() {
    let dir = temp_dir("flush");
    let clock = Arc::new(ManualClock::default());
    let options = RecorderOptions {
        clock: clock.clone(),
        ..RecorderOptions::default()
    };
    let h = Recorder::new(&dir, "3RRR")
        .options(options)
        .start(WALL)
        .unwrap();
    let log = |i: u64| {
        h.log(
            WALL + i,
            LogMsg::new(WALL + i, LogLevel::Info, "t", format!("m{i}")),
        )
        .unwrap()
    };

    log(1);
    wait_until("m1 written", || h.status().written == 1);
    assert_eq!(h.status().flushes, 0, "no flush before the interval");

    clock.advance(Duration::from_millis(1000));
    log(2);
    wait_until("periodic flush", || h.status().flushes == 1);
    assert_eq!(h.status().flushed, 2);

    clock.advance(Duration::from_millis(500));
    log(3);
    h.flush_sync().unwrap();
    let st = h.status();
    assert_eq!(
        (st.flushes, st.flushed),
        (2, 3),
        "half an interval: only the explicit flush"
    );

    log(4);
    h.flush();
    wait_until("explicit flush", || h.status().flushes == 3);
    // Data flushed so far reads back from the unfinished file.
    let s = read_log(h.path()).unwrap();
    assert!(!s.complete);
    assert_eq!(s.message_count, 4);
    h.finish().unwrap();
}

#[test]
fn dropping_the_last_handle_finishes_the_file() {
    let dir = temp_dir("drop");
    let h = Recorder::new(&dir, "2PRRR+RRR").start(WALL).unwrap();
    let path = h.path().to_path_buf();
    let h2 = h.clone();
    let t = std::thread::spawn(move || {
        h2.log(
            WALL + 5,
            LogMsg::new(WALL + 5, LogLevel::Warning, "thread", "from another thread"),
        )
        .unwrap();
    });
    t.join().unwrap();
    h.log(
        WALL + 6,
        LogMsg::new(WALL + 6, LogLevel::Info, "main", "last"),
    )
    .unwrap();
    drop(h);
    let s = read_log(&path).unwrap();
    assert!(s.complete, "{:?}", s.truncated);
    assert_eq!(s.message_count, 2);
}

#[test]
fn messages_after_finish_are_dropped_and_counted() {
    let dir = temp_dir("after-finish");
    let h = Recorder::new(&dir, "3PRRR").start(WALL).unwrap();
    h.log(WALL, LogMsg::new(WALL, LogLevel::Info, "t", "kept"))
        .unwrap();
    let path = h.finish().unwrap();
    assert_eq!(h.finish().unwrap(), path, "finish twice is harmless");
    h.log(WALL + 1, LogMsg::new(WALL + 1, LogLevel::Info, "t", "late"))
        .unwrap();
    h.flush_sync().unwrap();
    let st = h.status();
    assert_eq!((st.written, st.dropped), (1, 1));
    assert_eq!(read_log(&path).unwrap().message_count, 1);
}

#[test]
fn a_tiny_queue_drops_messages_instead_of_blocking_the_sender() {
    let dir = temp_dir("queue");
    let options = RecorderOptions {
        capacity: 1,
        ..RecorderOptions::default()
    };
    let h = Recorder::new(&dir, "3PRRR")
        .options(options)
        .start(WALL)
        .unwrap();
    let n = 5_000u64;
    let t0 = Instant::now();
    let mut refused = 0;
    for i in 0..n {
        if h.log(WALL + i, LogMsg::new(WALL + i, LogLevel::Debug, "t", "x"))
            .is_err()
        {
            refused += 1;
        }
    }
    assert!(t0.elapsed() < Duration::from_secs(2));
    h.finish().unwrap();
    let st = h.status();
    assert_eq!(st.dropped, refused);
    assert_eq!(st.written + st.dropped, n);
    assert_eq!(read_log(h.path()).unwrap().message_count, st.written);
}

#[test]
fn two_sessions_in_the_same_second_get_distinct_files() {
    let dir = temp_dir("same-second");
    let a = Recorder::new(&dir, "my rig/1").start(WALL).unwrap();
    let b = Recorder::new(&dir, "my rig/1").start(WALL).unwrap();
    assert_eq!(a.path(), dir.join("20231114-221320-my_rig_1.mcap"));
    assert_eq!(b.path(), dir.join("20231114-221320-my_rig_1-1.mcap"));
}
