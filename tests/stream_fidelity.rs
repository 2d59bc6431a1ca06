//! The digital twin to 2 %: with the simulated drives' current noise off, every Table 5 row of
//! the paper's experiment measures (Kt x current x gear, from the 0x6078 the drives send at
//! every SYNC) a peak torque within 2 % of the plan's, and the report puts the streamed
//! motion's predicted peak beside both. Paused tokio time; the simulated plant is the
//! planning profile's.

use pkmctl::console::Command;
use pkmctl::console::session::{SessionOptions, Snapshot};
use pkmctl::profile::Profile;
use pkmctl::script::{Reporter, ScriptLine, parse_script, run_script};
use std::path::{Path, PathBuf};

struct Collect(Vec<String>);

impl Reporter for Collect {
    fn step(&mut self, _: &ScriptLine, _: bool, _: &str, _: &Snapshot) {}
    fn text(&mut self, text: &str) {
        self.0.push(text.to_string());
    }
}

/// The figure after `key` in a report row (`predicted 0.2555 N.m`).
fn figure(row: &str, key: &str) -> f64 {
    let rest = &row[row.find(key).unwrap_or_else(|| panic!("{key} in {row}")) + key.len()..];
    rest.split_whitespace().next().unwrap().parse().unwrap()
}

#[tokio::test(start_paused = true)]
async fn with_the_noise_off_every_table5_row_measures_the_plans_peak_torque_within_2_percent() {
    let path = Path::new("profiles/scripts/paper-experiment.pkm");
    let lines = parse_script(&std::fs::read_to_string(path).unwrap(), path).unwrap();
    let profile_path = PathBuf::from("profiles/usp-3prrr.toml");
    let mut profile = Profile::load(&profile_path).unwrap();
    profile.sim.current_noise = 0.0;
    let log_dir = std::env::temp_dir().join(format!("pkmctl-fidelity-{}", std::process::id()));
    let (handle, join) = pkmctl::wiring::spawn_session(SessionOptions {
        profile,
        profile_path,
        bus_uri: "sim".into(),
        log_dir: Some(log_dir.clone()),
        script_path: None,
        live: None,
    });
    let mut rep = Collect(Vec::new());
    let r = run_script(&lines, path, &handle, &mut rep).await;
    let _ = handle.submit(Command::Quit).await;
    join.await.unwrap();
    let _ = std::fs::remove_dir_all(&log_dir);
    assert!(r.is_ok(), "{r:?}\n{}", rep.0.join("\n"));
    let rows: Vec<&String> = rep.0.iter().filter(|l| l.contains("measured")).collect();
    assert_eq!(rows.len(), 7, "{}", rep.0.join("\n"));
    for row in rows {
        eprintln!("{row}");
        let predicted = figure(row, "predicted ");
        let streamed = figure(row, "streamed ");
        let measured = figure(row, "measured ");
        assert!(
            (measured / predicted - 1.0).abs() < 0.02,
            "measured {measured} against the plan's {predicted}: {row}"
        );
        assert!(
            (streamed / predicted - 1.0).abs() < 0.02,
            "streamed {streamed} against the plan's {predicted}: {row}"
        );
    }
}
