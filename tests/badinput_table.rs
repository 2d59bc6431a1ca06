//! Hand-written bad inputs (fixtures in `tests/badinput/`), each with the exact error it gets:
//! file:line:column, the field and the message. A change in what the code says for any of
//! them fails here, and `docs/bad-inputs.md` is checked to be this table.
//!
//! To regenerate the Markdown table after an intended change:
//! `PKMCTL_BLESS=1 cargo test --test badinput_table` (it writes only `docs/bad-inputs.md`).

use pkmctl::profile::{ConfigError, Profile, TaskFile};
use pkmctl::script::parse_script;
use std::path::Path;
use std::process::Command;

#[derive(Clone, Copy, PartialEq)]
enum Kind {
    Profile,
    Task,
    Script,
}

struct Case {
    kind: Kind,
    fixture: &'static str,
    what: &'static str,
    /// The error's Display, exactly.
    expected: &'static str,
}

const fn case(
    kind: Kind,
    fixture: &'static str,
    what: &'static str,
    expected: &'static str,
) -> Case {
    Case {
        kind,
        fixture,
        what,
        expected,
    }
}

use Kind::{Profile as P, Script as S, Task as T};

const CASES: &[Case] = &[
    case(
        P,
        "profile-missing-key.toml",
        "a missing key (`geometry.link2_m` deleted)",
        "tests/badinput/profile-missing-key.toml:7:1: missing field `link2_m`",
    ),
    case(
        P,
        "profile-unknown-key.toml",
        "an unknown key (`limits.jerk_limit`)",
        "tests/badinput/profile-unknown-key.toml:46:1: field `limits.jerk_limit`: unknown field `jerk_limit`, expected one of `kappa_limit`, `torque_limit_nm`, `revolute_speed_limit_rad_s`, `prismatic_speed_limit_m_s`, `following_error_rad`, `following_error_m`, `start_tolerance_rad`, `start_tolerance_m`, `reaction_time_s`, `jog_revolute_rad_s`, `jog_prismatic_m_s`, `jog_platform_m_s`, `jog_platform_rad_s`, `approach_revolute_rad_s`, `approach_prismatic_m_s`, `end_tolerance_rad`, `end_tolerance_m`, `revolute_range_rad`, `motor_acceleration_limit_rpm_s`, `streamed_torque_ratio_limit`",
    ),
    case(
        P,
        "profile-units-key.toml",
        "a wrong units key (`link1_mm = 191.0` for `link1_m`)",
        "tests/badinput/profile-units-key.toml:10:1: field `geometry.link1_mm`: unknown field `link1_mm`, expected one of `base_distance_m`, `platform_radius_m`, `link1_m`, `link2_m`, `lambda_rad`, `gamma_rad`, `eta_rad`, `working_mode`, `stroke_m`, `locked_delta_m`",
    ),
    case(
        P,
        "profile-ipm-record.toml",
        "a PVT record time beyond the EPOS2's byte (`ipm_record_ms = 300`)",
        "tests/badinput/profile-ipm-record.toml:72:1: field `bus.ipm_record_ms`: expected a PVT record time in 1..=255 ms (EPOS2 0x20C1's time byte), got 300",
    ),
    case(
        P,
        "profile-wrong-type.toml",
        "a value of the wrong type (`heartbeat_period_ms = \"50\"`)",
        "tests/badinput/profile-wrong-type.toml:68:23: field `bus.heartbeat_period_ms`: invalid type: string \"50\", expected u16",
    ),
    case(
        P,
        "profile-bad-uri.toml",
        "a bus URI without its scheme (`uri = \"can0\"`)",
        "tests/badinput/profile-bad-uri.toml:65:1: field `bus.uri`: unknown CAN URI \"can0\"; valid forms: sim[:NAME], socketcan:IFACE, slcan:/dev/ttyXXX[@BITRATE], slcan+tcp:HOST:PORT[@BITRATE] (BITRATE in bit/s, e.g. 500000 or 500k; default 1M)",
    ),
    case(
        P,
        "profile-huge-number.toml",
        "a number too long to print (`current_noise = 1e300`)",
        "tests/badinput/profile-huge-number.toml:150:1: field `sim.current_noise`: expected a value in [0, 1], got 1e300",
    ),
    case(
        P,
        "profile-sim-plant-key.toml",
        "a `[sim.plant]` key without its unit (`link2_mass = 0.7`)",
        "tests/badinput/profile-sim-plant-key.toml:171:1: field `sim.plant.link2_mass`: unknown field `link2_mass`, expected one of `link1_mass_kg`, `link1_inertia_kg_m2`, `link1_com_m`, `link2_mass_kg`, `link2_inertia_kg_m2`, `link2_com_m`, `carriage_mass_kg`, `carriage_inertia_kg_m2`, `end_effector_mass_kg`, `end_effector_inertia_kg_m2`, `motor_rotor_inertia_kg_m2`, `prismatic_viscous_n_s_per_m`, `revolute_viscous_nm_s_per_rad`, `revolute_coulomb_nm`",
    ),
    case(
        P,
        "profile-sim-plant-negative.toml",
        "a negative friction of the simulated plant (`[sim.plant] prismatic_viscous_n_s_per_m = -1800.0`)",
        "tests/badinput/profile-sim-plant-negative.toml:170:1: field `sim.plant.prismatic_viscous_n_s_per_m`: expected a number >= 0, got -1800",
    ),
    case(
        P,
        "profile-nan.toml",
        "NaN (`link2_m = nan`)",
        "tests/badinput/profile-nan.toml:11:1: field `geometry.link2_m`: expected a finite number, got NaN",
    ),
    case(
        P,
        "profile-negative-length.toml",
        "a negative length (`link1_m = -0.191`)",
        "tests/badinput/profile-negative-length.toml:10:1: field `geometry.link1_m`: expected a positive number, got -0.191",
    ),
    case(
        P,
        "profile-stroke-reversed.toml",
        "a reversed stroke (`stroke_m = [0.3, -0.3]`)",
        "tests/badinput/profile-stroke-reversed.toml:16:1: field `geometry.stroke_m`: expected [min, max] with min < max, got [0.3, -0.3]",
    ),
    case(
        P,
        "profile-locked-delta.toml",
        "`locked_delta_m[1] = 0.35` outside the stroke",
        "tests/badinput/profile-locked-delta.toml:17:24: field `geometry.locked_delta_m[1]`: expected a value in [-0.3, 0.3], got 0.35",
    ),
    case(
        P,
        "profile-node-clash.toml",
        "two axes on one node id (delta2 on node 2)",
        "tests/badinput/profile-node-clash.toml:127:1: field `axis[4].node_id`: node id 2 clashes with axis[1] (theta2); node ids must be unique",
    ),
    case(
        P,
        "profile-master-node.toml",
        "an axis on the master's node id (theta3 on 127)",
        "tests/badinput/profile-master-node.toml:102:1: field `axis[2].node_id`: node id 127 clashes with bus.master_node_id",
    ),
    case(
        P,
        "profile-duplicate-axis.toml",
        "two prismatic axes for chain 2",
        "tests/badinput/profile-duplicate-axis.toml:139:1: field `axis[5].chain`: a second prismatic axis for chain 2; expected one per joint",
    ),
    case(
        P,
        "profile-missing-axis.toml",
        "a missing axis (delta3 deleted)",
        "tests/badinput/profile-missing-axis.toml:74:3: field `axis`: expected a prismatic axis on chain 3 (six axes: theta1..3, delta1..3)",
    ),
    case(
        P,
        "profile-approach-speed.toml",
        "an approach speed above the speed limit (`approach_prismatic_m_s = 0.5`)",
        "tests/badinput/profile-approach-speed.toml:60:1: field `limits.approach_prismatic_m_s`: expected a speed in (0, 0.2] m/s (up to limits.prismatic_speed_limit_m_s), got 0.5",
    ),
    case(
        P,
        "profile-connect-timeout.toml",
        "a connect timeout of nothing (`connect_timeout_ms = 0`)",
        "tests/badinput/profile-connect-timeout.toml:79:1: field `bus.connect_timeout_ms`: expected a time in 1..=60000 ms, got 0",
    ),
    case(
        T,
        "task-unknown-kind.toml",
        "an unknown path kind (`spiral`)",
        "tests/badinput/task-unknown-kind.toml:7:8: field `path.kind`: unknown variant `spiral`, expected one of `line`, `arc`, `fourier`, `waypoints`",
    ),
    case(
        T,
        "task-one-waypoint.toml",
        "a waypoint list of one pose",
        "tests/badinput/task-one-waypoint.toml:9:1: field `path.poses`: expected at least 2 poses, got 1",
    ),
    case(
        T,
        "task-accel-quintic.toml",
        "`accel_fraction` on a quintic law",
        "tests/badinput/task-accel-quintic.toml:6:1: field `accel_fraction`: only the trapezoidal time law takes accel_fraction",
    ),
    case(
        T,
        "task-tiny-duration.toml",
        "a duration of a nanosecond",
        "tests/badinput/task-tiny-duration.toml:4:1: field `duration_s`: expected a duration in [0.001, 86400] s, got 1e-9",
    ),
    case(
        T,
        "task-negative-duration.toml",
        "a negative duration",
        "tests/badinput/task-negative-duration.toml:4:1: field `duration_s`: expected a positive number, got -1",
    ),
    case(
        S,
        "script-unknown-command.pkm",
        "an unknown command",
        "tests/badinput/script-unknown-command.pkm:3:1: unknown command `teleport`; expected one of: unlock N[,N] | lock N[,N] | task NAME | scheme none|prepositioning|ongoing|ongoing-spline[:K] | objective weighted|torque|kappa|energy | weights W1 W2 | seed S | optimise | pareto [N] | choose K | cancel | connect | home | jog AXIS VEL | jog x|y|alpha VEL | jog stop | start | execute | stop | estop | reset | disconnect | quit",
    ),
    case(
        S,
        "script-bad-number.pkm",
        "a bad number",
        "tests/badinput/script-bad-number.pkm:2:13: expected the kappa weight w2, got `heavy`",
    ),
    case(
        S,
        "script-bad-state.pkm",
        "a bad state name in `wait state`",
        "tests/badinput/script-bad-state.pkm:3:12: expected a state (idle, planning, planned, connecting, connected, homing, ready, jogging, moving, executing, stopping, done, faulted, e-stopped), got `flying`",
    ),
    case(
        S,
        "script-bad-comparison.pkm",
        "a bad comparison",
        "tests/badinput/script-bad-comparison.pkm:3:13: expected a comparison: <, <=, >, >=, ==, got `<>`",
    ),
    case(
        S,
        "script-jog-for-spaced.pkm",
        "a bad velocity in a timed jog, with extra spaces",
        "tests/badinput/script-jog-for-spaced.pkm:2:12: expected a velocity (rad/s or m/s), got `fast`",
    ),
    case(
        S,
        "script-unicode-column.pkm",
        "a bad quantity after a non-ASCII word (columns count characters)",
        "tests/badinput/script-unicode-column.pkm:2:10: expected a quantity (cost, max_torque_nm, max_kappa, measured_torque_nm, torque_ratio, evaluations, energy_j, faults), `state` or `refused`, got `θ₁`",
    ),
];

fn path(fixture: &str) -> String {
    format!("tests/badinput/{fixture}")
}

/// Check the structured error agrees with its Display's `file:line:col:` prefix.
fn config_error(e: ConfigError) -> String {
    let shown = e.to_string();
    let prefix = format!("{}:{}:{}: ", e.file.display(), e.line, e.column);
    assert!(shown.starts_with(&prefix), "{shown}");
    if !e.field.is_empty() {
        assert!(shown.contains(&format!("field `{}`", e.field)), "{shown}");
    }
    shown
}

fn actual(c: &Case) -> String {
    let p = path(c.fixture);
    let file = Path::new(&p);
    match c.kind {
        Kind::Profile => match Profile::load(file) {
            Ok(_) => "loaded".into(),
            Err(e) => config_error(e),
        },
        Kind::Task => match TaskFile::load(file) {
            Ok(_) => "loaded".into(),
            Err(e) => config_error(e),
        },
        Kind::Script => {
            let src = std::fs::read_to_string(file).unwrap();
            match parse_script(&src, file) {
                Ok(_) => "parsed".into(),
                Err(e) => {
                    let shown = e.to_string();
                    let line = src.lines().nth(e.line - 1).unwrap();
                    assert!(e.column <= line.chars().count() + 1, "{shown}");
                    shown
                }
            }
        }
    }
}

#[test]
fn every_bad_input_gets_its_exact_error() {
    let mut wrong = Vec::new();
    for c in CASES {
        let got = actual(c);
        if got != c.expected {
            wrong.push(format!(
                "{}:\n  expected {:?}\n  got      {:?}",
                c.fixture, c.expected, got
            ));
        }
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}

// ---- the command line ---------------------------------------------------------------------

struct Cli {
    args: &'static [&'static str],
    what: &'static str,
    code: i32,
    /// stdout for `--json`, stderr otherwise, exactly (trimmed).
    expected: &'static str,
}

const CLI: &[Cli] = &[
    Cli {
        args: &["evaluate", "--task", "tests/badinput/unreachable-task.toml"],
        what: "an unreachable task",
        code: 2,
        expected: "pkmctl: unreachable: at sample 691 (t = 0.6910 s): chain 3 cannot reach the pose (x=0.2438 m, y=-0.0280 m, alpha=0.0000 rad) with delta=0.0000 m: |C-A| = 0.4232 m outside [0.0410, 0.4230] m",
    },
    Cli {
        args: &[
            "evaluate",
            "--task",
            "tests/badinput/unreachable-task.toml",
            "--json",
        ],
        what: "an unreachable task, `--json`",
        code: 2,
        expected: "{\"error\":\"at sample 691 (t = 0.6910 s): chain 3 cannot reach the pose (x=0.2438 m, y=-0.0280 m, alpha=0.0000 rad) with delta=0.0000 m: |C-A| = 0.4232 m outside [0.0410, 0.4230] m\",\"exit_code\":2,\"scheme\":\"none\",\"unlock\":[]}",
    },
    Cli {
        args: &[
            "evaluate",
            "--unlock",
            "1",
            "--scheme",
            "prepositioning",
            "--delta",
            "0.5",
        ],
        what: "a prepositioning beyond the guide",
        code: 2,
        expected: "pkmctl: decision variable 0.5 m is outside the stroke [-0.3, 0.3] m (geometry.stroke_m)",
    },
    Cli {
        args: &[
            "evaluate",
            "--profile",
            "tests/badinput/profile-units-key.toml",
        ],
        what: "a bad profile on the command line",
        code: 2,
        expected: "pkmctl: tests/badinput/profile-units-key.toml:10:1: field `geometry.link1_mm`: unknown field `link1_mm`, expected one of `base_distance_m`, `platform_radius_m`, `link1_m`, `link2_m`, `lambda_rad`, `gamma_rad`, `eta_rad`, `working_mode`, `stroke_m`, `locked_delta_m`",
    },
    Cli {
        args: &["evaluate", "--samples", "1e11"],
        what: "a sample count beyond the maximum",
        code: 2,
        expected: "pkmctl: --samples 1e11: at most 100000",
    },
    Cli {
        args: &["evaluate", "--samples", "-3"],
        what: "a negative sample count (taken as a value)",
        code: 2,
        expected: "pkmctl: --samples -3: at least 2",
    },
    Cli {
        args: &["pareto", "--points", "1000"],
        what: "a Pareto sweep beyond the maximum",
        code: 2,
        expected: "pkmctl: --points 1000: at most 101",
    },
    Cli {
        args: &["evaluate", "--kappa-norm", "-3"],
        what: "a negative normaliser (taken as a value)",
        code: 2,
        expected: "pkmctl: --kappa-norm: expected a positive number, got -3",
    },
    Cli {
        args: &[
            "run",
            "--bus",
            "can0",
            "--log-dir",
            BAD_BUS_LOG_DIR,
            "profiles/scripts/quickstart.pkm",
        ],
        what: "a bus URI without its scheme on the command line (before any session or log)",
        code: 2,
        expected: "pkmctl: --bus: unknown CAN URI \"can0\"; valid forms: sim[:NAME], socketcan:IFACE, slcan:/dev/ttyXXX[@BITRATE], slcan+tcp:HOST:PORT[@BITRATE] (BITRATE in bit/s, e.g. 500000 or 500k; default 1M)",
    },
];

/// Where the refused `run --bus can0` would have written its log: it must not exist.
const BAD_BUS_LOG_DIR: &str = "target/badinput-bad-bus-logs";

fn run(c: &Cli) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_pkmctl"))
        .args(c.args)
        .output()
        .unwrap();
    let json = c.args.contains(&"--json");
    let text = if json { &out.stdout } else { &out.stderr };
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(text).trim().to_string(),
    )
}

#[test]
fn the_command_line_refuses_bad_input_with_the_cause_and_exit_code() {
    let mut wrong = Vec::new();
    for c in CLI {
        let (code, text) = run(c);
        if code != c.code || text != c.expected {
            wrong.push(format!(
                "pkmctl {}:\n  expected {} {:?}\n  got      {} {:?}",
                c.args.join(" "),
                c.code,
                c.expected,
                code,
                text
            ));
        }
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}

#[test]
fn an_unreachable_task_names_the_chain_and_the_time() {
    let (code, text) = run(&CLI[0]);
    assert_eq!(code, 2);
    assert!(
        text.starts_with("pkmctl: unreachable: at sample "),
        "{text}"
    );
    assert!(text.contains("(t = 0."), "{text}");
    assert!(text.contains("chain 3 cannot reach the pose"), "{text}");
    let (code, text) = run(&CLI[1]);
    assert_eq!(code, 2);
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let e = v["error"].as_str().unwrap();
    assert!(e.contains("chain 3") && e.contains("t = 0."), "{e}");
}

#[test]
fn a_stroke_beyond_the_guide_is_refused_naming_the_stroke() {
    let (code, text) = run(&CLI[2]);
    assert_ne!(code, 0);
    assert!(text.contains("outside the stroke [-0.3, 0.3] m"), "{text}");
    assert!(text.contains("geometry.stroke_m"), "{text}");
}

#[test]
fn a_bad_bus_uri_is_refused_before_any_session_or_log_exists() {
    let _ = std::fs::remove_dir_all(BAD_BUS_LOG_DIR);
    let c = CLI
        .iter()
        .find(|c| c.args.contains(&BAD_BUS_LOG_DIR))
        .unwrap();
    let (code, text) = run(c);
    assert_eq!(code, 2, "{text}");
    assert!(
        text.contains("--bus") && text.contains("\"can0\""),
        "{text}"
    );
    assert!(
        !Path::new(BAD_BUS_LOG_DIR).exists(),
        "a log directory was made for a bus that cannot exist"
    );
}

// ---- docs/bad-inputs.md -------------------------------------------------------------------

const DOC: &str = "docs/bad-inputs.md";
const BEGIN: &str = "<!-- table: generated by tests/badinput_table.rs -->";
const END: &str = "<!-- end of table -->";

fn cell(s: &str) -> String {
    // a double-backtick code span keeps the message's own backticks
    format!("`` {} ``", s.replace('|', "\\|"))
}

fn table() -> String {
    let mut t = String::new();
    t += "| input | fixture | the exact error |\n|---|---|---|\n";
    for c in CASES {
        let kind = match c.kind {
            Kind::Profile => "profile",
            Kind::Task => "task",
            Kind::Script => "script",
        };
        t += &format!(
            "| {kind}: {} | [{}](../tests/badinput/{}) | {} |\n",
            c.what,
            c.fixture,
            c.fixture,
            cell(&actual(c))
        );
    }
    t += "\n| input | command | exit | what it prints |\n|---|---|---|---|\n";
    for c in CLI {
        let (code, text) = run(c);
        t += &format!(
            "| {} | {} | {code} | {} |\n",
            c.what,
            cell(&format!("pkmctl {}", c.args.join(" "))),
            cell(&text)
        );
    }
    t
}

#[test]
fn the_docs_table_is_what_the_code_prints() {
    let doc = std::fs::read_to_string(DOC).unwrap_or_default();
    let now = table();
    let (Some(a), Some(b)) = (doc.find(BEGIN), doc.find(END)) else {
        panic!("{DOC} has no generated table between {BEGIN} and {END}");
    };
    let current = &doc[a + BEGIN.len()..b];
    if current.trim() != now.trim() {
        if std::env::var_os("PKMCTL_BLESS").is_some() {
            let new = format!("{}{BEGIN}\n{now}{}", &doc[..a], &doc[b..]);
            std::fs::write(DOC, new).unwrap();
        } else {
            panic!(
                "{DOC} is out of date; run `PKMCTL_BLESS=1 cargo test --test badinput_table`.\nExpected:\n{now}"
            );
        }
    }
}
