//! `pkmctl bench`: figures with units and the machine they ran on.

use super::{ProfileArg, load_profile, load_task};
use clap::{Args, ValueEnum};
use pkmctl::model::UnlockSet;
use pkmctl::resolve::{FINE_SAMPLES, Objective, ProblemSpec, SchemeKind, Weights};
use std::time::Instant;

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum BenchKind {
    /// ns per sample of the full evaluation (kinematics, dynamics, kappa), single thread.
    Model,
    /// Wall time of the whole Table 5 study on all cores.
    Study,
    /// Frames/s through the slcan codec and the sim bus, e-stop latency, streaming bus load.
    Bus,
    /// Time to draw one TUI frame at 80x24 and 200x60.
    Tui,
    /// The fault matrix on the simulated rig: one row per case, reaction times on the sim clock.
    Faults,
    /// The quickstart and the paper experiment on the simulated rig in real time while
    /// every core runs other work: runs and spurious faults (goal: none).
    Load,
    /// The optimiser's reliability: per Table 5 row and 3PRRR spline:K, the cost over seeds,
    /// a long-run reference, the gap, evaluations and wall time.
    Optimiser,
}

/// Most runs `bench load` and `bench bus` take (each run is real time).
pub const MAX_RUNS: usize = 10_000;

#[derive(Args, Debug)]
pub struct BenchArgs {
    pub what: BenchKind,
    #[command(flatten)]
    pub profile: ProfileArg,
    /// `bus`: measure the e-stop latency with every core busy (twice as many busy
    /// processes as cores).
    #[arg(long)]
    pub load: bool,
    /// `load`: runs of each script; `bus`: e-stop runs (default 50, 500 with --load).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=MAX_RUNS as u64))]
    pub runs: Option<u64>,
    /// `optimiser`: seeds 1..N per scheme.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u64).range(1..=100))]
    pub seeds: u64,
    /// `optimiser`: the reference's budget, in multiples of a seeded run's evaluations.
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(1..=1000))]
    pub reference_factor: u64,
    /// `optimiser`: the 3PRRR splines K = 1..N after the Table 5 rows (0: none).
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u64).range(0..=8))]
    pub max_via: u64,
    /// `optimiser`: the local method of the seeded runs (gradient or direct), to compare them.
    #[arg(long, default_value = "gradient", value_parser = ["gradient", "direct"])]
    pub local: String,
}

pub fn machine_line() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".to_string());
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    format!(
        "machine: {cpu}, {cores} cores; build: {}",
        match env!("PKMCTL_BUILD_PROFILE") {
            _ if cfg!(debug_assertions) => "debug (use --release for figures)",
            "opt" => "opt (the release build without its fat LTO)",
            "release" => "release",
            _ => "optimised",
        }
    )
}

pub fn run(a: BenchArgs) -> anyhow::Result<i32> {
    outln!("{}", machine_line())?;
    match a.what {
        BenchKind::Model => bench_model(&a),
        BenchKind::Study => bench_study(&a),
        BenchKind::Bus => bench_bus(&a),
        BenchKind::Faults => bench_faults(&a),
        BenchKind::Load => bench_load(&a),
        BenchKind::Optimiser => bench_optimiser(&a),
        BenchKind::Tui => {
            for (w, h, d) in pkmctl::bench::tui::frame_times() {
                outln!(
                    "draw one frame at {w}x{h}: {:.3} ms (median)",
                    d.as_secs_f64() * 1e3
                )?;
            }
            Ok(0)
        }
    }
}

fn bench_model(a: &BenchArgs) -> anyhow::Result<i32> {
    let profile = load_profile(&a.profile.profile)?;
    let task = load_task("paper-line", &a.profile.profile)?;
    let weights = Weights::from(&profile.cost);
    let cases = [
        ("3RRR {}", UnlockSet::NONE, SchemeKind::None, vec![]),
        (
            "3PRRR {1,2,3} ongoing",
            UnlockSet::ALL,
            SchemeKind::Ongoing,
            vec![0.036, 0.142, 0.29, 0.0876, 0.0905, 0.29],
        ),
    ];
    outln!(
        "full evaluation (inverse kinematics, rates, generalised forces, friction, kappa) at {FINE_SAMPLES} samples, single thread, {}:",
        pkmctl::model::batched_evaluation()
    )?;
    for (name, unlocked, kind, x) in cases {
        let p = ProblemSpec {
            profile: &profile,
            task: &task,
            unlocked,
            scheme: kind,
            objective: Objective::Weighted,
            weights,
        }
        .problem(FINE_SAMPLES);
        // Warm up, then the best of 7 rounds of ~0.15 s.
        for _ in 0..50 {
            std::hint::black_box(p.cost(&x));
        }
        let mut best = f64::INFINITY;
        for _ in 0..7 {
            let t0 = Instant::now();
            let mut n = 0usize;
            while t0.elapsed().as_secs_f64() < 0.15 {
                std::hint::black_box(p.cost(std::hint::black_box(&x)));
                n += 1;
            }
            let ns = t0.elapsed().as_secs_f64() * 1e9 / (n as f64 * FINE_SAMPLES as f64);
            best = best.min(ns);
        }
        outln!(
            "  {name:<24} {best:>8.1} ns/sample  ({:.1} us per {FINE_SAMPLES}-sample trajectory)",
            best * FINE_SAMPLES as f64 / 1e3
        )?;
    }
    Ok(0)
}

fn bench_study(a: &BenchArgs) -> anyhow::Result<i32> {
    let args = super::compute::StudyArgs {
        profile: a.profile.clone(),
        task: "paper-line".into(),
        all_unlock_sets: false,
        schemes: "paper".into(),
        seed: 1,
        json: false,
    };
    let mut walls = Vec::new();
    for _ in 0..3 {
        let (rows, wall) = super::compute::run_study_rows(&args)?;
        walls.push((wall, rows));
    }
    walls.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (wall, rows) = &walls[1];
    out!("{}", super::compute::study_table(rows, *wall))?;
    let evals: usize = rows.iter().map(|r| r.evaluations).sum();
    outln!(
        "study (7 rows, seed 1): median of 3 runs {:.3} s wall, {} evaluations, on {} threads",
        wall,
        evals,
        rayon::current_num_threads()
    )?;
    Ok(0)
}

fn bench_bus(a: &BenchArgs) -> anyhow::Result<i32> {
    let r = pkmctl::bench::bus::run(200_000);
    outln!(
        "slcan codec (encode + decode): {:>12.0} frames/s",
        r.slcan_codec_frames_per_s
    )?;
    outln!(
        "sim bus (send -> receive):     {:>12.0} frames/s",
        r.sim_bus_frames_per_s
    )?;
    let profile = load_profile(&a.profile.profile)?;
    let runs = a.runs.map_or(if a.load { 500 } else { 50 }, |n| n as usize);
    let load = if a.load {
        Some(pkmctl::bench::load::BusyLoad::every_core_twice()?)
    } else {
        None
    };
    let rt = pkmctl::wiring::console_runtime()?;
    let lat = rt.block_on(pkmctl::bench::rig::estop_latency(&profile, runs))?;
    let under = load.as_ref().map_or(String::new(), |l| {
        format!(", every core busy ({} busy processes)", l.processes())
    });
    drop(load);
    outln!(
        "e-stop latency (Rig::estop -> last quick-stop frame on the bus, {} runs{under}): min {:.1} us, p50 {:.1} us, p99 {:.1} us, max {:.1} us",
        lat.runs,
        lat.min.as_secs_f64() * 1e6,
        lat.median.as_secs_f64() * 1e6,
        lat.p99.as_secs_f64() * 1e6,
        lat.max.as_secs_f64() * 1e6
    )?;
    if !lat.resets_failed.is_empty() {
        outln!(
            "  {} fault resets between runs failed (a drive faulted meanwhile), first: {}",
            lat.resets_failed.len(),
            lat.resets_failed[0]
        )?;
    }
    if a.load {
        let ok = lat.p99 < std::time::Duration::from_micros(100)
            && lat.max < std::time::Duration::from_millis(1);
        outln!(
            "goal p99 < 100 us, max < 1 ms: {}",
            if ok { "met" } else { "NOT met" }
        )?;
    }
    let tasks = pkmctl::profile::TaskFile::tasks_dir_of(&a.profile.profile);
    let plan = pkmctl::bench::fixtures::paper_line_plan(
        &profile,
        &tasks,
        &[0.036, 0.142, 0.29, 0.0876, 0.0905, 0.29],
    )?;
    let (fps, bps, frac) = pkmctl::bench::rig::streaming_bus_load(&profile, &plan);
    outln!(
        "bus load streaming the 3PRRR ongoing plan ({} ms PVT records, {} ms SYNC): {:.0} frames/s, {:.1} kbit/s = {:.1} % of {} kbit/s ({:.1} % of the 1 Mbit/s physical limit)",
        profile.bus.ipm_record_ms,
        profile.bus.sync_period_ms,
        fps,
        bps / 1e3,
        100.0 * bps / f64::from(profile.bus.bitrate_bps),
        profile.bus.bitrate_bps / 1000,
        100.0 * frac
    )?;
    Ok(0)
}

fn bench_optimiser(a: &BenchArgs) -> anyhow::Result<i32> {
    use pkmctl::bench::optimiser::{TABLE_HEADER, cases, row, run_case};
    let profile = load_profile(&a.profile.profile)?;
    let task = load_task("paper-line", &a.profile.profile)?;
    outln!(
        "paper line, weighted objective; seeds 1..{}, {} local method; reference: restarted long runs on {} times a seeded run's evaluations",
        a.seeds,
        a.local,
        a.reference_factor
    )?;
    outln!()?;
    outln!("{TABLE_HEADER}")?;
    let mut rows = Vec::new();
    for case in cases(a.max_via as usize) {
        let local = if a.local == "direct" {
            pkmctl::resolve::LocalMethod::Direct
        } else {
            pkmctl::resolve::LocalMethod::Gradient
        };
        let r = run_case(
            &profile,
            &task,
            case,
            a.seeds,
            a.reference_factor as usize,
            local,
        );
        outln!("{}", row(&r))?;
        rows.push(r);
    }
    let v = pkmctl::bench::optimiser::verdict(&rows);
    outln!()?;
    outln!("{}", pkmctl::bench::optimiser::speed_line(&rows))?;
    outln!("{v}")?;
    Ok(if v.met() { 0 } else { 1 })
}

fn bench_load(a: &BenchArgs) -> anyhow::Result<i32> {
    use pkmctl::bench::load::{BusyLoad, load_scripts, run_script_once};
    let profile = load_profile(&a.profile.profile)?;
    let runs = a.runs.map_or(1, |n| n as usize);
    let logs = std::env::temp_dir().join(format!("pkmctl-bench-load-{}", std::process::id()));
    std::fs::create_dir_all(&logs)?;
    let load = BusyLoad::every_core_twice()?;
    outln!(
        "every core busy: {} busy processes; the simulated rig in real time; logs in {}",
        load.processes(),
        logs.display()
    )?;
    let rt = pkmctl::wiring::console_runtime()?;
    let (mut total, mut spurious, mut stalls) = (0usize, 0usize, 0usize);
    for script in load_scripts(&a.profile.profile) {
        let name = script.file_name().map_or_else(
            || script.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        for k in 1..=runs {
            let r = rt.block_on(run_script_once(
                &profile,
                &a.profile.profile,
                &script,
                &logs,
            ))?;
            total += 1;
            spurious += r.faults.len();
            stalls += r.stall_warnings.len();
            outln!(
                "  {name} run {k}: {} in {:.1} s, {} faults, {} console-stall warnings",
                if r.passed { "passed" } else { "FAILED" },
                r.wall.as_secs_f64(),
                r.faults.len(),
                r.stall_warnings.len()
            )?;
            for f in &r.faults {
                outln!("    fault: {f}")?;
            }
            for w in &r.stall_warnings {
                outln!("    {w}")?;
            }
            if let Some(e) = &r.error {
                outln!("    error: {e}")?;
            }
        }
    }
    drop(load);
    outln!("{total} runs, {spurious} spurious faults (goal 0), {stalls} console-stall warnings")?;
    Ok(if spurious == 0 { 0 } else { 1 })
}

fn bench_faults(a: &BenchArgs) -> anyhow::Result<i32> {
    use pkmctl::bench::faults::{Campaign, TABLE_HEADER, matrix, run_case_blocking};
    let logs = std::env::temp_dir().join(format!("pkmctl-bench-faults-{}", std::process::id()));
    let campaign = Campaign::new(&a.profile.profile, &logs)?;
    let p = &campaign.profile;
    outln!(
        "profile {}: reaction time {:.0} ms, drive heartbeat timeout {} ms; times on the sim clock \
         (the slcan case in real time); logs in {}",
        p.name,
        p.limits.reaction_time_s * 1e3,
        p.bus.heartbeat_timeout_ms,
        logs.display()
    )?;
    outln!()?;
    outln!("{TABLE_HEADER}")?;
    let mut failed = 0;
    let cases = matrix();
    for case in &cases {
        let out = run_case_blocking(&campaign, *case)?;
        if !out.passed() {
            failed += 1;
        }
        outln!("{}", out.row())?;
    }
    outln!()?;
    outln!(
        "{} cases, {} passed, {failed} failed",
        cases.len(),
        cases.len() - failed
    )?;
    Ok(if failed == 0 { 0 } else { 1 })
}
