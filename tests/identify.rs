//! Identification of a perturbed plant (issue 14 point 4): the simulated plant's link-2 mass
//! is 1.2x and its prismatic viscous friction 1.5x the planning profile's ([sim.plant]),
//! the drives' current noise off. `pkmctl identify` on the session's log recovers both within
//! 5 %, writes a profile with them, and planning with that profile predicts the peak torque
//! within 2 % of what the plant then measures (the nominal profile misses it by more).
//! Paused tokio time for the sessions; the fit runs in the binary.

use pkmctl::bench::fixtures;
use pkmctl::profile::Profile;
use pkmctl::script::parse_script;
use std::path::{Path, PathBuf};

fn figure(row: &str, key: &str) -> f64 {
    let rest = &row[row.find(key).unwrap_or_else(|| panic!("{key} in {row}")) + key.len()..];
    rest.split_whitespace().next().unwrap().parse().unwrap()
}

/// The excitation on the 3RRR (no optimisation), then the paper line on the PRRR+2RRR with
/// the ongoing scheme (the carriage moves in the move to the start and in the task).
const EXCITE: &str = "\
task profiles/tasks/excitation.toml
scheme none
optimise
connect
home
start
execute
expect state done
disconnect
";

const CHECK: &str = "\
unlock 1
task profiles/tasks/paper-line.toml
scheme ongoing
optimise
connect
home
start
execute
expect state done
report paper line
disconnect
";

/// Run a script on the simulated rig with `profile_path`'s profile; the report rows and the
/// logs written.
async fn session(script: &str, profile_path: &Path, log_dir: &Path) -> (Vec<String>, Vec<PathBuf>) {
    let path = Path::new("identify.pkm");
    let lines = parse_script(script, path).unwrap();
    let profile = Profile::load(profile_path).unwrap();
    let run = fixtures::run_script_on_sim(profile, profile_path, path, &lines, log_dir).await;
    assert!(
        run.result.is_ok(),
        "{:?}\n{}",
        run.result,
        run.text.join("\n")
    );
    let logs = std::fs::read_dir(log_dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    let rows = run
        .text
        .into_iter()
        .filter(|l| l.contains("measured"))
        .collect();
    (rows, logs)
}

#[tokio::test(start_paused = true)]
async fn identify_recovers_a_perturbed_plant_and_its_profile_predicts_the_measured_peak() {
    let dir = std::env::temp_dir().join(format!("pkmctl-identify-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("logs1")).unwrap();
    std::fs::create_dir_all(dir.join("logs2")).unwrap();
    let shipped = std::fs::read_to_string("profiles/usp-3prrr.toml").unwrap();
    let nominal = Profile::load(Path::new("profiles/usp-3prrr.toml")).unwrap();
    let (m2, mu) = (
        nominal.inertia.link2_mass_kg,
        nominal.friction.prismatic_viscous_n_s_per_m,
    );
    assert!(shipped.contains("current_noise = 0.01"));
    let src = format!(
        "{}\n[sim.plant]\nlink2_mass_kg = {}\nprismatic_viscous_n_s_per_m = {}\n",
        shipped.replace("current_noise = 0.01", "current_noise = 0.0"),
        1.2 * m2,
        1.5 * mu
    );
    let profile_path = dir.join("plant.toml");
    std::fs::write(&profile_path, src).unwrap();

    let script = format!("{EXCITE}{CHECK}");
    let (rows, logs) = session(&script, &profile_path, &dir.join("logs1")).await;
    assert_eq!(logs.len(), 1, "{logs:?}");
    // The nominal profile misses the heavier plant.
    let before = figure(&rows[0], "measured ") / figure(&rows[0], "predicted ");
    eprintln!("nominal profile: {}", rows[0]);
    assert!(before > 1.05, "{}", rows[0]);

    let written = dir.join("fitted.toml");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_pkmctl"))
        .arg("identify")
        .arg(&logs[0])
        .arg("--profile")
        .arg(&profile_path)
        .arg("--json")
        .arg("--write-profile")
        .arg(&written)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    eprintln!("{stdout}");
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    let keys: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
    assert_eq!(
        keys,
        [
            "parameters",
            "rms_residual_after_nm",
            "rms_residual_before_nm",
            "samples"
        ]
    );
    let fitted = |name: &str| {
        let p = v["parameters"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["name"] == name)
            .unwrap_or_else(|| panic!("{name} not fitted: {stdout}"));
        assert!(p["ci95"].as_f64().unwrap() >= 0.0);
        p["fitted"].as_f64().unwrap()
    };
    let m2_fit = fitted("inertia.link2_mass_kg");
    let mu_fit = fitted("friction.prismatic_viscous_n_s_per_m");
    assert!((m2_fit / (1.2 * m2) - 1.0).abs() < 0.05, "m2 {m2_fit}");
    assert!((mu_fit / (1.5 * mu) - 1.0).abs() < 0.05, "mu {mu_fit}");
    let after = v["rms_residual_after_nm"].as_f64().unwrap();
    assert!(after < 0.5 * v["rms_residual_before_nm"].as_f64().unwrap());

    // The written profile keeps the file's comments and the plant table.
    let text = std::fs::read_to_string(&written).unwrap();
    assert!(text.contains("# The 3PRRR prototype") && text.contains("[sim.plant]"));
    let (rows, _) = session(CHECK, &written, &dir.join("logs2")).await;
    eprintln!("fitted profile: {}", rows[0]);
    let ratio = figure(&rows[0], "measured ") / figure(&rows[0], "predicted ");
    assert!((ratio - 1.0).abs() < 0.02, "{}", rows[0]);
    let _ = std::fs::remove_dir_all(&dir);
}
