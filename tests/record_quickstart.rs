//! A quickstart log: what it holds (setpoints with velocities and plan time, the predicted
//! trajectory on the plan's time axis, the connect's frames, metadata and attachments), and
//! the same log with damage: a flipped byte in a chunk, a damaged record length, a lost
//! summary. `pkmctl log` skips what it cannot read, says where and how much, goes on with the
//! rest and exits non-zero; the Python `mcap` package, on the undamaged file, is the
//! independent count of what there was. Also: a file that is not MCAP is refused from its
//! first bytes (`/dev/zero`), and one topic exports as CSV or JSON lines.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use pkmctl::record::*;
use serde_json::Value;

#[path = "interop/python.rs"]
mod python;

/// The README's quickstart: plan the 3PRRR, connect, home, jog, execute.
const QUICKSTART: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/profiles/scripts/quickstart.pkm"
);

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pkmctl-damage-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A quickstart log (`pkmctl run` on the simulated rig), made once, with what Python's `mcap`
/// reads of it.
struct SessionLog {
    path: PathBuf,
    bytes: Vec<u8>,
    python: Value,
}

fn session_log() -> &'static SessionLog {
    static LOG: OnceLock<SessionLog> = OnceLock::new();
    LOG.get_or_init(|| {
        // The simulated rig runs in real time: on a machine starved of CPU a drive can lag
        // into a following-error fault. Such a run is retried (twice at most), never passed.
        let mut attempt = 0;
        let dir = loop {
            attempt += 1;
            let dir = temp_dir(&format!("session{attempt}"));
            let out = Command::new(env!("CARGO_BIN_EXE_pkmctl"))
                .args(["run", "--log-dir"])
                .arg(dir.join("logs"))
                .arg(QUICKSTART)
                .output()
                .unwrap();
            let err = String::from_utf8_lossy(&out.stderr);
            if out.status.success() {
                break dir;
            }
            assert!(
                attempt < 3 && err.contains("following error"),
                "attempt {attempt}: {err}"
            );
        };
        let path = std::fs::read_dir(dir.join("logs"))
            .unwrap()
            .filter_map(|e| e.ok().map(|e| e.path()))
            .find(|p| p.extension().is_some_and(|x| x == "mcap"))
            .expect("a session log");
        let python = python::read_mcap(&path, &["--chunks"]);
        assert_eq!(python["complete"], true, "{python}");
        SessionLog {
            bytes: std::fs::read(&path).unwrap(),
            path,
            python,
        }
    })
}

impl SessionLog {
    fn total(&self) -> u64 {
        self.python["message_count"].as_u64().unwrap()
    }

    /// (offset, length) of every chunk, from Python's reading of the summary.
    fn chunks(&self) -> Vec<(u64, u64)> {
        self.python["summary"]["chunks"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| (c["offset"].as_u64().unwrap(), c["length"].as_u64().unwrap()))
            .collect()
    }

    /// The log with `f` applied, written beside the original.
    fn damaged(&self, name: &str, f: impl FnOnce(&mut Vec<u8>)) -> PathBuf {
        let mut bytes = self.bytes.clone();
        f(&mut bytes);
        let path = self.path.with_file_name(format!("{name}.mcap"));
        std::fs::write(&path, bytes).unwrap();
        path
    }
}

fn pkmctl_log(args: &[&str], file: &Path) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_pkmctl"))
        .arg("log")
        .arg(file)
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn the_session_log_reads_whole_and_undamaged() {
    let log = session_log();
    let s = read_log(&log.path).unwrap();
    assert!(s.complete);
    assert!(!s.is_damaged());
    assert_eq!(s.message_count, log.total());
    assert_eq!(s.messages_expected, Some(log.total()));
    assert_eq!(s.messages_lost(), Some(0));
    assert_eq!(s.chunks, log.chunks().len() as u64);
    assert!(log.chunks().len() >= 5, "{} chunks", log.chunks().len());
    let (code, out, err) = pkmctl_log(&[], &log.path);
    assert_eq!(code, 0, "{out}{err}");
    assert!(!out.contains("damaged"), "{out}");
}

#[test]
fn a_flipped_byte_in_any_chunk_loses_that_chunk_only() {
    let log = session_log();
    let total = log.total();
    let chunks = log.chunks();
    for (i, &(offset, length)) in chunks.iter().enumerate() {
        // A byte in the middle of the compressed records (past the chunk's own header).
        let at = (offset + 9 + 40 + (length - 49) / 2) as usize;
        let mut bytes = log.bytes.clone();
        bytes[at] ^= 0x5A;
        let s = read_log_bytes(&log.path, &bytes).unwrap();
        assert!(s.complete, "chunk {i}");
        assert_eq!(s.damage.len(), 1, "chunk {i}: {:?}", s.damage);
        let d = &s.damage[0];
        assert_eq!(d.chunk, Some(i as u64 + 1), "{d:?}");
        assert_eq!(d.offset, offset);
        assert_eq!(d.skipped_bytes, length);
        assert_eq!(s.chunks, chunks.len() as u64, "every later chunk is read");
        // What was read plus what the message index says was lost is everything.
        let lost = d.messages_lost.unwrap();
        assert_eq!(s.message_count + lost, total, "chunk {i}");
        assert_eq!(s.messages_lost(), Some(lost));
    }
}

#[test]
fn pkmctl_log_of_a_damaged_chunk_reads_nine_tenths_and_exits_non_zero() {
    let log = session_log();
    let chunks = log.chunks();
    let (offset, length) = chunks[chunks.len() / 2];
    let path = log.damaged("middle-chunk", |b| {
        b[(offset + length - 20) as usize] ^= 0x01;
    });
    let (code, out, err) = pkmctl_log(&[], &path);
    assert_eq!(code, 1, "{out}{err}");
    assert!(err.contains("damaged"), "{err}");
    let s = read_log(&path).unwrap();
    let total = log.total();
    assert!(
        s.message_count * 10 >= total * 9,
        "read {} of {total}",
        s.message_count
    );
    let chunk_no = chunks.len() / 2 + 1;
    assert!(
        out.contains(&format!("chunk {chunk_no} of {}", chunks.len())),
        "{out}"
    );
    assert!(
        out.contains(&format!("messages  {}", s.message_count)),
        "{out}"
    );
    // The JSON report says the same.
    let (code, out, _) = pkmctl_log(&["--json"], &path);
    assert_eq!(code, 1);
    let j: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(j["message_count"], s.message_count);
    assert_eq!(j["messages_lost"], total - s.message_count);
    assert_eq!(j["damage"][0]["chunk"], chunk_no);
}

#[test]
fn a_damaged_record_length_is_passed_by_the_index_or_by_scanning() {
    let log = session_log();
    let chunks = log.chunks();
    let total = log.total();
    let (offset, length) = chunks[2];
    let bad_length = |b: &mut Vec<u8>| b[offset as usize + 6] ^= 0x10;
    // With the summary: the chunk index names the next chunk.
    let indexed = log.damaged("bad-length", bad_length);
    let s = read_log(&indexed).unwrap();
    assert_eq!(s.damage.len(), 1, "{:?}", s.damage);
    assert_eq!(s.damage[0].offset, offset);
    assert!(s.damage[0].skipped_bytes >= length, "{:?}", s.damage);
    assert!(s.complete);
    assert_eq!(s.chunks, chunks.len() as u64 - 1);
    let lost = s.messages_lost().unwrap();
    assert!(lost > 0 && s.message_count + lost == total);

    // Without it (the file cut before its summary, as a killed writer leaves it): found by
    // scanning for the next record that parses whole.
    let data_end = log.python["summary"]["chunks"]
        .as_array()
        .unwrap()
        .last()
        .map(|c| c["offset"].as_u64().unwrap() + c["length"].as_u64().unwrap())
        .unwrap();
    let scanned = log.damaged("bad-length-no-summary", |b| {
        bad_length(b);
        b.truncate(data_end as usize);
    });
    let t = read_log(&scanned).unwrap();
    assert!(!t.complete);
    assert_eq!(t.damage.len(), 1, "{:?}", t.damage);
    assert_eq!(t.damage[0].offset, offset);
    assert_eq!(t.chunks, chunks.len() as u64 - 1, "every later chunk found");
    // The bytes skipped run to the next record after the chunk's message indexes (a chunk, or
    // the metadata and attachment of a plan).
    let mut next = offset + length;
    while log.bytes[next as usize] == 0x07 {
        let len = u64::from_le_bytes(
            log.bytes[next as usize + 1..next as usize + 9]
                .try_into()
                .unwrap(),
        );
        next += 9 + len;
    }
    assert_eq!(t.damage[0].offset + t.damage[0].skipped_bytes, next);
    assert_eq!(t.message_count, s.message_count);
    assert_eq!(t.metadata, s.metadata);
    assert_eq!(t.attachments, s.attachments);
}

#[test]
fn a_file_that_is_not_mcap_is_refused_from_its_first_bytes() {
    // /dev/zero never ends: reading it whole would never return.
    let e = read_log(Path::new("/dev/zero")).unwrap_err();
    assert!(matches!(e, ReadError::NotMcap { .. }), "{e}");
    let (code, _, err) = pkmctl_log(&[], Path::new("/dev/zero"));
    // Bad input, by the exit code table.
    assert_eq!(code, 2);
    assert!(err.contains("not an MCAP file"), "{err}");
}

#[test]
fn one_topic_exports_as_csv_and_json_lines_with_every_message() {
    let log = session_log();
    let want = log.python["topics"]["/joint_state"]["count"]
        .as_u64()
        .unwrap();
    assert!(want > 10);
    let (code, csv, err) = pkmctl_log(&["--topic", "/joint_state", "--csv"], &log.path);
    assert_eq!(code, 0, "{err}");
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header[0], "log_time_ns");
    for col in [
        "timestamp",
        "name[0]",
        "position[0]",
        "effort[5]",
        "current[2]",
    ] {
        assert!(header.contains(&col), "{col} missing from {header:?}");
    }
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len() as u64, want);
    assert!(rows.iter().all(|r| r.len() == header.len()));
    let pos = header.iter().position(|c| *c == "position[1]").unwrap();
    assert!(rows.iter().all(|r| r[pos].parse::<f64>().is_ok()));

    let (code, jl, _) = pkmctl_log(&["--topic", "joint_state", "--json"], &log.path);
    assert_eq!(code, 0);
    let objs: Vec<Value> = jl
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(objs.len() as u64, want);
    assert_eq!(objs[0]["topic"], "/joint_state");
    assert_eq!(objs[0]["message"]["name"][0], "theta1");

    let (code, _, err) = pkmctl_log(&["--topic", "/nope", "--csv"], &log.path);
    assert_eq!(code, 1);
    assert!(
        err.contains("no topic /nope") && err.contains("/joint_state"),
        "{err}"
    );
}

fn on(s: &LogSummary, topic: Topic) -> Vec<(&LoggedMessage, &LogMessage)> {
    s.on(topic).collect()
}

#[test]
fn setpoints_carry_velocity_acceleration_and_plan_time() {
    let s = read_log(&session_log().path).unwrap();
    let setpoints: Vec<&SetpointsMsg> = on(&s, Topic::Setpoints)
        .into_iter()
        .filter_map(|(_, m)| match m {
            LogMessage::Setpoints(p) => Some(p),
            _ => None,
        })
        .collect();
    assert!(setpoints.len() > 20, "{} setpoints", setpoints.len());
    for p in &setpoints {
        assert_eq!(p.velocity.len(), 6);
        assert_eq!(p.acceleration.len(), 6);
        assert!(p.t_plan_s >= 0.0 && p.t_plan_s < p.t_s, "{p:?}");
    }
    let moving = setpoints
        .iter()
        .filter(|p| p.velocity.iter().any(|v| v.abs() > 1e-3))
        .count();
    assert!(
        moving * 2 > setpoints.len(),
        "{moving} of {}",
        setpoints.len()
    );
    assert!(
        setpoints
            .iter()
            .any(|p| p.acceleration.iter().any(|a| a.abs() > 1e-3))
    );
    // Plan time runs with the rig clock during one execution.
    let w = &setpoints[setpoints.len() / 2..setpoints.len() / 2 + 2];
    let (dt_plan, dt_rig) = (w[1].t_plan_s - w[0].t_plan_s, w[1].t_s - w[0].t_s);
    assert!(
        dt_plan > 0.0 && (dt_plan - dt_rig).abs() < 1e-6,
        "{dt_plan} {dt_rig}"
    );
    // The velocity is the slope of the commanded position (here: over one sample).
    let i = (0..6)
        .max_by(|&a, &b| w[0].velocity[a].abs().total_cmp(&w[0].velocity[b].abs()))
        .unwrap();
    let slope = (w[1].position[i] - w[0].position[i]) / dt_plan;
    let mean_v = 0.5 * (w[0].velocity[i] + w[1].velocity[i]);
    assert!(
        (slope - mean_v).abs() < 0.1 * mean_v.abs() + 1e-3,
        "axis {i}: slope {slope} velocity {mean_v}"
    );
}

#[test]
fn the_predicted_trajectory_is_logged_on_the_plans_time_axis() {
    let s = read_log(&session_log().path).unwrap();
    let plan = on(&s, Topic::Plan)
        .into_iter()
        .find_map(|(_, m)| match m {
            LogMessage::Plan(p) => Some(p.clone()),
            _ => None,
        })
        .unwrap();
    let start = on(&s, Topic::Execution)
        .into_iter()
        .find_map(|(_, e)| match e {
            LogMessage::Execution(e) if e.event == ExecutionEvent::Start => Some(e.start.as_ns()),
            _ => None,
        })
        .expect("an execution");
    let samples: Vec<(&LoggedMessage, &PlanSampleMsg)> = on(&s, Topic::PlanTrajectory)
        .into_iter()
        .filter_map(|(m, p)| match p {
            LogMessage::PlanSample(p) => Some((m, p)),
            _ => None,
        })
        .collect();
    assert_eq!(samples.len(), plan.t_s.len());
    for (k, (m, p)) in samples.iter().enumerate() {
        assert_eq!(p.plan_id, plan.plan_id);
        assert_eq!(p.t_plan_s, plan.t_s[k]);
        let due = start + (p.t_plan_s * 1e9) as u64;
        assert_eq!(m.log_time_ns, due, "sample {k}");
        assert_eq!(p.position[0], plan.theta_rad[0][k]);
        assert_eq!(p.position[3], plan.delta_m[0][k]);
        assert_eq!(p.effort_name, plan.joint_names);
        assert_eq!(p.effort[1], plan.tau_nm[1][k]);
        assert_eq!(p.kappa, plan.kappa[k]);
    }
}

#[test]
fn can_frames_run_from_the_connect_to_the_disconnect() {
    let s = read_log(&session_log().path).unwrap();
    let connected = on(&s, Topic::ConsoleState)
        .into_iter()
        .find_map(|(m, t)| match t {
            LogMessage::ConsoleState(t) if t.to == "connected" => Some(m.log_time_ns),
            _ => None,
        })
        .expect("a connected transition");
    let before: Vec<&CanFrameMsg> = on(&s, Topic::CanFrames)
        .into_iter()
        .filter(|(m, _)| m.log_time_ns < connected)
        .filter_map(|(_, f)| match f {
            LogMessage::CanFrame(f) => Some(f),
            _ => None,
        })
        .collect();
    // The NMT command that starts the connect, and the configuration SDOs to every drive.
    assert!(
        before
            .iter()
            .any(|f| f.id == 0 && f.direction == Direction::Tx),
        "no NMT frame before connected"
    );
    for node in 1..=6u32 {
        assert!(
            before
                .iter()
                .any(|f| f.id == 0x600 + node && f.direction == Direction::Tx),
            "no SDO to node {node} before connected"
        );
    }
    // And the disconnect at quit: its NMT command comes after the execution has ended.
    let ended = on(&s, Topic::Execution)
        .into_iter()
        .map(|(m, _)| m.log_time_ns)
        .max()
        .unwrap();
    assert!(
        on(&s, Topic::CanFrames).into_iter().any(|(m, f)| {
            matches!(f, LogMessage::CanFrame(f) if f.id == 0 && f.direction == Direction::Tx)
                && m.log_time_ns > ended
        }),
        "no NMT frame of the disconnect"
    );
}

#[test]
fn provenance_metadata_and_attachments_are_enough_to_replan() {
    let log = session_log();
    let s = read_log(&log.path).unwrap();
    let (_, m) = s
        .metadata
        .iter()
        .find(|(n, _)| n == "pkmctl")
        .expect("pkmctl metadata");
    assert_eq!(m["version"], pkmctl::record::VERSION);
    assert_eq!(m["git_commit"], pkmctl::record::GIT_COMMIT);
    assert!(m["command_line"].contains("quickstart.pkm"), "{m:?}");
    assert_eq!(m["bus_uri"], "sim");
    assert_eq!(m["machine"], "3PRRR");
    let (_, p) = s
        .metadata
        .iter()
        .find(|(n, _)| n == "plan-1")
        .expect("plan metadata");
    assert_eq!(p["scheme"], "ongoing");
    assert_eq!(p["machine"], "3PRRR");
    for key in [
        "task",
        "objective",
        "decision_variables",
        "w_torque",
        "w_kappa",
        "unlocked",
    ] {
        assert!(p.contains_key(key), "{key} missing: {p:?}");
    }
    let names: Vec<&str> = s.attachments.iter().map(|a| a.name.as_str()).collect();
    assert!(names.contains(&"profile/usp-3prrr.toml"), "{names:?}");
    assert!(names.contains(&"plan-1.json"), "{names:?}");
    // Python's mcap reads the same metadata and attachments, the profile byte for byte.
    let py = &log.python["summary"];
    assert_eq!(py["metadata"]["pkmctl"]["bus_uri"], "sim");
    assert_eq!(py["metadata"]["plan-1"]["scheme"], "ongoing");
    let profile = std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/profiles/usp-3prrr.toml"
    ))
    .unwrap();
    assert_eq!(
        py["attachments"]["profile/usp-3prrr.toml"]["size"],
        profile.len()
    );
    assert_eq!(
        py["attachments"]["plan-1.json"]["media_type"],
        "application/json"
    );
    // The report lists them.
    let (_, out, _) = pkmctl_log(&[], &log.path);
    assert!(
        out.contains("metadata  pkmctl") && out.contains("plan-1.json"),
        "{out}"
    );
}

/// The attachments of `bytes` by name, with their contents (the mcap crate's summary reader).
fn attachments(bytes: &[u8]) -> std::collections::BTreeMap<String, Vec<u8>> {
    let summary = mcap::read::Summary::read(bytes)
        .unwrap()
        .expect("a summary");
    summary
        .attachment_indexes
        .iter()
        .map(|i| {
            let a = mcap::read::attachment(bytes, i).unwrap();
            (a.name.clone(), a.data.into_owned())
        })
        .collect()
}

#[test]
fn a_log_alone_replans_the_run_to_the_same_cost() {
    let log = session_log();
    let s = read_log(&log.path).unwrap();
    let plan = |s: &LogSummary| {
        s.metadata
            .iter()
            .find(|(n, _)| n == "plan-1")
            .map(|(_, m)| m.clone())
            .expect("plan-1 metadata")
    };
    let p = plan(&s);
    let files = attachments(&log.bytes);
    // The script ran is attached byte for byte.
    assert_eq!(
        files["script/quickstart.pkm"],
        std::fs::read(QUICKSTART).unwrap()
    );
    assert_eq!(p["seed"], "1");
    // From the log only: its profile and task file, and a script of the plan's metadata.
    let dir = temp_dir("replan");
    let profile = dir.join("profile.toml");
    std::fs::write(&profile, &files["profile/usp-3prrr.toml"]).unwrap();
    let task = dir.join("task.toml");
    std::fs::write(&task, &files[&p["task_attachment"]]).unwrap();
    let script = dir.join("replan.pkm");
    std::fs::write(
        &script,
        format!(
            "unlock {}\ntask {}\nscheme {}\nobjective {}\nweights {} {}\nseed {}\noptimise\nexpect state planned\n",
            p["unlock"],
            task.display(),
            p["scheme"],
            p["objective_name"],
            p["w_torque"],
            p["w_kappa"],
            p["seed"]
        ),
    )
    .unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_pkmctl"))
        .arg("run")
        .arg("--profile")
        .arg(&profile)
        .arg("--log-dir")
        .arg(dir.join("logs"))
        .arg(&script)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let again = std::fs::read_dir(dir.join("logs"))
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .expect("the re-plan's log");
    let q = plan(&read_log(&again).unwrap());
    let cost = |m: &std::collections::BTreeMap<String, String>| m["cost"].parse::<f64>().unwrap();
    assert!(
        (cost(&q) - cost(&p)).abs() <= 1e-9 * cost(&p).abs(),
        "re-planned cost {} != logged {}",
        q["cost"],
        p["cost"]
    );
    assert_eq!(q["decision_variables"], p["decision_variables"]);
}

#[test]
fn the_scene_follows_the_measured_joints_and_shows_the_planned_path() {
    let log = session_log();
    let mut arms = 0usize;
    let mut paths = 0usize;
    let s = read_log(&log.path).unwrap();
    assert_eq!(s.decode_errors, 0, "{:?}", s.first_decode_error);
    let joints = s.on(Topic::JointState).count();
    for (_, m) in s.on(Topic::Scene) {
        let LogMessage::Scene(u) = m else {
            unreachable!()
        };
        for e in &u.entities {
            assert_eq!(e.frame_id, "base");
            match e.id.as_str() {
                "manipulator" => {
                    // Guides, three arms of three points, the platform triangle.
                    assert_eq!(e.lines.len(), 5);
                    assert!(e.lines[1..4].iter().all(|l| l.points.len() == 3));
                    assert_eq!(e.lines[4].points.len(), 3);
                    arms += 1;
                }
                "planned_path" => {
                    assert!(e.lines[0].points.len() > 10);
                    paths += 1;
                }
                other => panic!("entity {other}"),
            }
        }
    }
    // A scene per joint sample (the measured joints of a sample that does not assemble, as
    // noise near a singular pose may make, leave the last scene standing).
    assert!(joints > 100, "{joints}");
    assert!(
        arms <= joints && arms * 10 >= joints * 9,
        "{arms} of {joints}"
    );
    assert!(paths >= 1);
    let t = log.python["topics"]["/scene"].clone();
    assert_eq!(t["schema_name"], "foxglove.SceneUpdate");
    assert_eq!(t["message_encoding"], "protobuf");
}

#[test]
fn every_message_validates_against_the_json_schema_of_the_schema_it_names() {
    let log = session_log();
    let out = Command::new(python::python())
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/interop/validate_foxglove.py"
        ))
        .arg(&log.path)
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/foxglove-schemas"
        ))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["errors"], serde_json::json!([]), "{v}");
    assert_eq!(v["unknown"], serde_json::json!([]), "{v}");
    let validated = v["validated"].as_object().unwrap();
    // The SDK's types against the published Foxglove schemas, ours against the log's own.
    for name in ["foxglove.Log", "foxglove.SceneUpdate", "pkmctl.JointState"] {
        assert!(
            validated.get(name).and_then(Value::as_u64).unwrap_or(0) > 0,
            "{v}"
        );
    }
    let total: u64 = validated.values().map(|n| n.as_u64().unwrap()).sum();
    assert_eq!(total, log.total(), "every message validated: {v}");
}

/// The layout's panels are all placed, and every path it plots is a field of a log topic.
#[test]
fn the_shipped_foxglove_layout_plots_fields_the_log_holds() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/docs/foxglove-layout.json"
    ))
    .unwrap();
    let layout: Value = serde_json::from_str(&text).unwrap();
    let configs = layout["configById"].as_object().unwrap();
    fn placed(v: &Value, out: &mut Vec<String>) {
        match v {
            Value::String(s) => out.push(s.clone()),
            Value::Object(m) => {
                placed(&m["first"], out);
                placed(&m["second"], out);
            }
            _ => panic!("layout node {v}"),
        }
    }
    let mut ids = Vec::new();
    placed(&layout["layout"], &mut ids);
    let mut sorted = ids.clone();
    sorted.sort();
    let mut keys: Vec<String> = configs.keys().cloned().collect();
    keys.sort();
    assert_eq!(sorted, keys);
    for kind in ["3D!", "RosOut!", "Plot!kappa", "Plot!tau_theta1"] {
        assert!(ids.iter().any(|i| i.starts_with(kind)), "{kind}");
    }
    // Each plotted path, against a message of its topic in the quickstart log.
    let s = read_log(&session_log().path).unwrap();
    let mut paths = 0;
    for c in configs.values() {
        for p in c["paths"].as_array().into_iter().flatten() {
            let path = p["value"].as_str().unwrap();
            let (topic, field) = path.split_once('.').unwrap();
            let (field, index) = field.split_once('[').map_or((field, None), |(f, i)| {
                (f, Some(i.trim_end_matches(']').parse::<usize>().unwrap()))
            });
            let t = Topic::from_name(topic).unwrap_or_else(|| panic!("{path}: no such topic"));
            let (_, m) = s
                .on(t)
                .last()
                .unwrap_or_else(|| panic!("{path}: empty topic"));
            let v: Value = serde_json::from_slice(&m.to_json().unwrap()).unwrap();
            let f = &v[field];
            match index {
                Some(i) => assert!(f[i].is_number(), "{path}: {f}"),
                None => assert!(f.is_number(), "{path}: {f}"),
            }
            paths += 1;
        }
    }
    assert_eq!(paths, 13);
    for c in configs.values() {
        if let Some(t) = c["topicToRender"].as_str() {
            assert_eq!(t, "/console/log");
        }
    }
}
