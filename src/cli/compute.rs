//! `evaluate`, `plan`, `study`, `pareto`: the model and the optimiser from the command line.

use super::{BadInput, ProfileArg, bad_input, load_profile, load_task};
use anyhow::{Context, bail};
use clap::Args;
use pkmctl::console::{PARETO_POINTS, PARETO_RANGE};
use pkmctl::model::{Task, UnlockSet};
use pkmctl::plan::{Plan, PlanSummary};
use pkmctl::profile::Profile;
use pkmctl::resolve::study::{StudyRow, run_study, study_cases_with_splines};
use pkmctl::resolve::{
    FINE_SAMPLES, Objective, OptimiseOptions, Problem, ProblemSpec, SchemeKind, Weights, optimise,
};
use serde_json::json;
use std::io::IsTerminal;
use std::ops::RangeInclusive;
use std::sync::atomic::AtomicBool;

#[derive(Args, Debug, Clone)]
pub struct WeightArgs {
    /// Weight of the torque term (w1); default from the profile.
    #[arg(long, allow_negative_numbers = true)]
    pub w_torque: Option<f64>,
    /// Weight of the kappa term (w2); default from the profile.
    #[arg(long, allow_negative_numbers = true)]
    pub w_kappa: Option<f64>,
    /// Torque normaliser tau_max (N.m).
    #[arg(long, allow_negative_numbers = true)]
    pub torque_norm: Option<f64>,
    /// Kappa normaliser kappa_max.
    #[arg(long, allow_negative_numbers = true)]
    pub kappa_norm: Option<f64>,
    /// Energy normaliser (J).
    #[arg(long, allow_negative_numbers = true)]
    pub energy_norm: Option<f64>,
}

impl WeightArgs {
    pub fn weights(&self, p: &Profile) -> anyhow::Result<Weights> {
        let mut w = Weights::from(&p.cost);
        let set =
            |name: &str, v: Option<f64>, target: &mut f64, positive: bool| -> anyhow::Result<()> {
                if let Some(v) = v {
                    if !v.is_finite() || v < 0.0 || (positive && v == 0.0) {
                        bad_input!(
                            "--{name}: expected a {} number, got {v}",
                            if positive { "positive" } else { "non-negative" }
                        );
                    }
                    *target = v;
                }
                Ok(())
            };
        set("w-torque", self.w_torque, &mut w.w_torque, false)?;
        set("w-kappa", self.w_kappa, &mut w.w_kappa, false)?;
        set("torque-norm", self.torque_norm, &mut w.torque_norm_nm, true)?;
        set("kappa-norm", self.kappa_norm, &mut w.kappa_norm, true)?;
        set("energy-norm", self.energy_norm, &mut w.energy_norm_j, true)?;
        Ok(w)
    }
}

#[derive(Args, Debug, Clone)]
pub struct MachineArgs {
    #[command(flatten)]
    pub profile: ProfileArg,
    /// Task name in profiles/tasks/ or a path.
    #[arg(long, default_value = "paper-line")]
    pub task: String,
    /// Unlocked prismatic axes, e.g. `1,3`; none by default (the 3RRR).
    #[arg(long, default_value = "")]
    pub unlock: String,
    /// none, prepositioning, ongoing, ongoing-spline[:K].
    #[arg(long, default_value = "none")]
    pub scheme: String,
    /// weighted (the paper's), torque, kappa, energy.
    #[arg(long, default_value = "weighted")]
    pub objective: String,
    #[command(flatten)]
    pub weights: WeightArgs,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

pub struct Setup {
    pub profile: Profile,
    pub task: Task,
    pub unlocked: UnlockSet,
    pub kind: SchemeKind,
    pub objective: Objective,
    pub weights: Weights,
}

impl MachineArgs {
    fn setup(&self) -> anyhow::Result<Setup> {
        let profile = load_profile(&self.profile.profile)?;
        let task = load_task(&self.task, &self.profile.profile)?;
        let unlocked: UnlockSet = self.unlock.parse().context("--unlock")?;
        let mut kind: SchemeKind = self.scheme.parse().context("--scheme")?;
        let objective: Objective = self.objective.parse()?;
        let weights = self.weights.weights(&profile)?;
        if unlocked.is_empty() && kind != SchemeKind::None {
            // Nothing unlocked: every scheme is the 3RRR.
            kind = SchemeKind::None;
        }
        Ok(Setup {
            profile,
            task,
            unlocked,
            kind,
            objective,
            weights,
        })
    }
}

#[derive(Args, Debug)]
pub struct EvaluateArgs {
    #[command(flatten)]
    pub machine: MachineArgs,
    /// Prepositioning: one delta per unlocked axis (m), e.g. `0.01,-0.02`.
    #[arg(long, allow_hyphen_values = true)]
    pub delta: Option<String>,
    /// Ongoing: delta at the start, one per unlocked axis (m).
    #[arg(long, allow_hyphen_values = true)]
    pub delta0: Option<String>,
    /// Ongoing: delta at the end, one per unlocked axis (m).
    #[arg(long, allow_hyphen_values = true)]
    pub deltaf: Option<String>,
    /// Ongoing-spline: all K+2 points per axis, points major (m).
    #[arg(long, allow_hyphen_values = true)]
    pub points: Option<String>,
    /// Samples of the task (2 to 100000).
    #[arg(long, default_value_t = FINE_SAMPLES.to_string(), allow_negative_numbers = true)]
    pub samples: String,
    /// Add per-sample arrays t_s, theta_rad, delta_m, tau_nm, kappa to the JSON.
    #[arg(long)]
    pub trace: bool,
}

/// The most samples `evaluate` takes: a trace of 100000 samples is already some 40 MB of JSON.
pub const MAX_SAMPLES: usize = 100_000;

/// A count as typed (`1001`, `1e3`, `-3`), within `range`; the error names the flag, what was
/// typed and the bound it broke.
fn count(flag: &str, text: &str, range: RangeInclusive<usize>) -> anyhow::Result<usize> {
    let (lo, hi) = (*range.start(), *range.end());
    let v = text
        .trim()
        .parse::<f64>()
        .ok()
        .filter(|v| v.is_finite() && v.fract() == 0.0)
        .ok_or_else(|| {
            BadInput(format!(
                "--{flag} {text}: expected a whole number in {lo}..={hi}"
            ))
        })?;
    if v < lo as f64 {
        bad_input!("--{flag} {text}: at least {lo}");
    }
    if v > hi as f64 {
        bad_input!("--{flag} {text}: at most {hi}");
    }
    Ok(v as usize)
}

fn parse_list(flag: &str, s: &str, expected: usize) -> anyhow::Result<Vec<f64>> {
    let v: Vec<f64> = s
        .split(',')
        .filter(|p| !p.trim().is_empty())
        .map(|p| {
            p.trim()
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    BadInput(format!("--{flag}: `{}` is not a number (metres)", p.trim())).into()
                })
        })
        .collect::<anyhow::Result<_>>()?;
    if v.len() != expected {
        bad_input!(
            "--{flag}: expected {expected} value(s), one per unlocked axis in chain order, got {}",
            v.len()
        );
    }
    Ok(v)
}

fn decision_vars(a: &EvaluateArgs, s: &Setup) -> anyhow::Result<Vec<f64>> {
    let x = decision_vars_unchecked(a, s)?;
    let [lo, hi] = s.profile.geometry.stroke_m;
    if let Some(v) = x.iter().find(|v| !(lo..=hi).contains(*v)) {
        let v = pkmctl::profile::readable(*v);
        bad_input!(
            "decision variable {v} m is outside the stroke [{lo}, {hi}] m (geometry.stroke_m)"
        );
    }
    Ok(x)
}

fn decision_vars_unchecked(a: &EvaluateArgs, s: &Setup) -> anyhow::Result<Vec<f64>> {
    let m = s.unlocked.len();
    match s.kind {
        SchemeKind::None => Ok(vec![]),
        SchemeKind::Prepositioning => {
            let d = a
                .delta
                .as_deref()
                .ok_or_else(|| BadInput("--scheme prepositioning needs --delta".into()))?;
            parse_list("delta", d, m)
        }
        SchemeKind::Ongoing => {
            let d0 = a
                .delta0
                .as_deref()
                .ok_or_else(|| BadInput("--scheme ongoing needs --delta0 and --deltaf".into()))?;
            let df = a
                .deltaf
                .as_deref()
                .ok_or_else(|| BadInput("--scheme ongoing needs --delta0 and --deltaf".into()))?;
            let mut x = parse_list("delta0", d0, m)?;
            x.extend(parse_list("deltaf", df, m)?);
            Ok(x)
        }
        SchemeKind::OngoingSpline { via } => {
            let p = a
                .points
                .as_deref()
                .ok_or_else(|| BadInput("--scheme ongoing-spline needs --points".into()))?;
            parse_list("points", p, (via + 2) * m)
        }
    }
}

impl Setup {
    fn spec(&self) -> ProblemSpec<'_> {
        ProblemSpec {
            profile: &self.profile,
            task: &self.task,
            unlocked: self.unlocked,
            scheme: self.kind,
            objective: self.objective,
            weights: self.weights,
        }
    }

    /// The problem and its samplings, optimised with `seed`.
    fn samplings(&self, seed: u64) -> pkmctl::resolve::Samplings {
        self.spec().samplings(OptimiseOptions {
            seed,
            ..OptimiseOptions::default()
        })
    }
}

fn problem(s: &Setup, samples: usize) -> Problem {
    s.spec().problem(samples)
}

pub fn evaluate(a: EvaluateArgs) -> anyhow::Result<i32> {
    let s = a.machine.setup()?;
    let samples = count("samples", &a.samples, 2..=MAX_SAMPLES)?;
    let x = decision_vars(&a, &s)?;
    let prob = problem(&s, samples);
    match Plan::build(&prob, &s.task, &x) {
        Ok(plan) => {
            print_plan(&plan, a.machine.json, a.trace)?;
            Ok(0)
        }
        Err(e) => report_unreachable(&e.to_string(), &s, a.machine.json),
    }
}

fn report_unreachable(msg: &str, s: &Setup, json: bool) -> anyhow::Result<i32> {
    if json {
        outln!(
            "{}",
            json!({"error": msg, "exit_code": super::exit::BAD_INPUT, "unlock": s.unlocked.to_vec(), "scheme": s.kind.to_string()})
        )?;
    } else {
        errln!("pkmctl: unreachable: {msg}");
    }
    Ok(super::exit::BAD_INPUT)
}

fn print_plan(plan: &Plan, json: bool, trace: bool) -> anyhow::Result<()> {
    let summary = plan.summary();
    if json {
        let mut v = serde_json::to_value(&summary).unwrap_or_default();
        if trace {
            let t = &plan.trace;
            let n = t.n_theta;
            v["t_s"] = json!(t.t_s);
            v["theta_rad"] = json!(t.theta_rad);
            v["delta_m"] = json!(t.delta_m);
            v["tau_nm"] = json!(t.tau_nm.iter().map(|r| r[..n].to_vec()).collect::<Vec<_>>());
            v["tau_joints"] = json!(plan.joint_names);
            v["kappa"] = json!(
                t.kappa
                    .iter()
                    .map(|k| k.is_finite().then_some(*k))
                    .collect::<Vec<_>>()
            );
        }
        outln!("{v}")?;
    } else {
        out!("{}", plan_text(&summary))?;
    }
    Ok(())
}

fn opt(v: Option<f64>, prec: usize) -> String {
    v.map_or_else(|| "inf".to_string(), |v| format!("{v:.prec$}"))
}

pub fn plan_text(s: &PlanSummary) -> String {
    let vars: Vec<String> = s
        .decision_var_names
        .iter()
        .zip(&s.decision_vars_m)
        .map(|(n, v)| format!("{n} = {v:+.4} m"))
        .collect();
    let mut out = String::new();
    out += &format!("machine    {}  unlocked {:?}\n", s.machine, s.unlock);
    out += &format!("task       {} ({} samples)\n", s.task, s.samples);
    out += &format!(
        "scheme     {}  {}\n",
        s.scheme,
        if vars.is_empty() {
            "(no decision variables)".to_string()
        } else {
            vars.join(", ")
        }
    );
    out += &format!(
        "max |tau|  {} N.m on {} at t = {:.3} s\n",
        opt(s.max_torque_nm, 4),
        s.max_torque_joint,
        s.max_torque_t_s
    );
    out += &format!(
        "max kappa  {} at t = {:.3} s\n",
        opt(s.max_kappa, 4),
        s.max_kappa_t_s
    );
    out += &format!(
        "cost       {} ({}: torque term {} + kappa term {})\n",
        opt(s.cost, 4),
        s.objective,
        opt(s.torque_term, 4),
        opt(s.kappa_term, 4)
    );
    if s.scheme == "prepositioning" {
        out += &format!(
            "holding    {:.4} N.m on the held axes (not counted)\n",
            s.max_hold_nm
        );
    }
    out += &format!("energy     {:.4} J\n", s.energy_j);
    if s.singular {
        out += "singular   the trajectory crosses a singularity: infeasible\n";
    }
    if s.evaluations > 1 {
        out += &format!(
            "search     {} evaluations in {:.3} s\n",
            s.evaluations, s.wall_s
        );
    }
    out
}

#[derive(Args, Debug)]
pub struct PlanArgs {
    #[command(flatten)]
    pub machine: MachineArgs,
    /// Seed of the global phase.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// Optimise one problem with a progress line on a terminal.
pub fn optimise_plan(
    s: &Setup,
    seed: u64,
    show_progress: bool,
) -> Result<Plan, pkmctl::model::TrajectoryUnreachable> {
    let sampled = s.samplings(seed);
    let cancel = AtomicBool::new(false);
    let tty = show_progress && std::io::stderr().is_terminal();
    let (mid, fine) = (&sampled.mid, &sampled.fine);
    let mut throttle = pkmctl::script::Throttle::default();
    let r = optimise(
        &sampled.coarse,
        mid,
        fine,
        &sampled.opts,
        &cancel,
        &mut |p| {
            if tty && throttle.due(p.elapsed_s) {
                super::out::write_err(format_args!(
                    "\r{:<6} iter {:>4}  evals {:>6}  best {:.5}  {:.2} s   ",
                    p.phase.to_string(),
                    p.iteration,
                    p.evaluations,
                    p.best_cost,
                    p.elapsed_s
                ));
            }
        },
    );
    if tty {
        errln!();
    }
    let mut plan = Plan::build(fine, &s.task, &r.x)?;
    plan.evaluations = r.evaluations;
    plan.wall_s = r.wall_s;
    Ok(plan)
}

pub fn plan(a: PlanArgs) -> anyhow::Result<i32> {
    let s = a.machine.setup()?;
    match optimise_plan(&s, a.seed, !a.machine.json) {
        Ok(plan) => {
            if !plan.cost.feasible() {
                if a.machine.json {
                    outln!(
                        "{}",
                        json!({"error": "no feasible plan: every candidate was unreachable, singular or outside the stroke", "exit_code": super::exit::BAD_INPUT})
                    )?;
                } else {
                    errln!("pkmctl: no feasible plan found");
                }
                return Ok(super::exit::BAD_INPUT);
            }
            print_plan(&plan, a.machine.json, false)?;
            if !a.machine.json {
                // The preflight: what the rig's streamed records will make of it.
                match pkmctl::rig::PreparedMotion::new(&s.profile, &plan) {
                    Ok(p) => {
                        let pf = pkmctl::console::Preflight::of(&p);
                        outln!("streamed   {}", pf.text())?;
                    }
                    Err(e) => outln!("streamed   cannot be predicted: {e}")?,
                }
            }
            Ok(0)
        }
        Err(e) => report_unreachable(&e.to_string(), &s, a.machine.json),
    }
}

#[derive(Args, Debug)]
pub struct StudyArgs {
    #[command(flatten)]
    pub profile: ProfileArg,
    #[arg(long, default_value = "paper-line")]
    pub task: String,
    /// Add the unlock sets {2}, {3}, {1,3}, {2,3}.
    #[arg(long)]
    pub all_unlock_sets: bool,
    /// `paper`: Table 5's schemes; `all`: also ongoing-spline:1..8 after each ongoing row.
    #[arg(long, default_value = "paper", value_parser = ["paper", "all"])]
    pub schemes: String,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[arg(long)]
    pub json: bool,
}

pub fn run_study_rows(a: &StudyArgs) -> anyhow::Result<(Vec<StudyRow>, f64)> {
    let profile = load_profile(&a.profile.profile)?;
    let task = load_task(&a.task, &a.profile.profile)?;
    let t0 = std::time::Instant::now();
    let opts = OptimiseOptions {
        seed: a.seed,
        ..OptimiseOptions::default()
    };
    let max_via = if a.schemes == "all" { 8 } else { 0 };
    let cases = study_cases_with_splines(a.all_unlock_sets, max_via);
    let rows = run_study(&profile, &task, &cases, &opts);
    Ok((rows, t0.elapsed().as_secs_f64()))
}

fn joint_name(unlocked: UnlockSet, j: usize) -> String {
    if j < 3 {
        format!("theta{}", j + 1)
    } else {
        unlocked
            .chains()
            .nth(j - 3)
            .map_or_else(|| format!("joint{j}"), |c| format!("delta{c}"))
    }
}

pub fn study(a: StudyArgs) -> anyhow::Result<i32> {
    let (rows, wall) = run_study_rows(&a)?;
    if a.json {
        let v: Vec<serde_json::Value> = rows
            .iter()
            .map(|r| {
                json!({
                    "machine": r.unlocked.machine_name(),
                    "unlock": r.unlocked.to_vec(),
                    "scheme": r.scheme.to_string(),
                    "cost": r.cost,
                    "torque_term": r.torque_term,
                    "kappa_term": r.kappa_term,
                    "max_torque_nm": r.max_torque_nm,
                    "max_torque_joint": joint_name(r.unlocked, r.max_torque_joint),
                    "max_torque_t_s": r.max_torque_t_s,
                    "max_kappa": r.max_kappa,
                    "max_kappa_t_s": r.max_kappa_t_s,
                    "max_hold_nm": r.max_hold_nm,
                    "decision_vars_m": r.x,
                    "samples": FINE_SAMPLES,
                    "evaluations": r.evaluations,
                    "wall_s": r.wall_s,
                    "paper": r.paper,
                })
            })
            .collect();
        outln!("{}", serde_json::Value::Array(v))?;
    } else {
        out!("{}", study_table(&rows, wall))?;
    }
    Ok(0)
}

/// The study as a Markdown table (the README's table is this output).
pub fn study_table(rows: &[StudyRow], wall_s: f64) -> String {
    let mut out = String::from(
        "| machine | unlocked | scheme | decision variables (m) | cost (paper) | max kappa (paper) | max torque N.m (paper) | time |\n|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let vars: Vec<String> = r.x.iter().map(|v| format!("{v:+.4}")).collect();
        let p = r.paper.as_ref();
        let paper =
            |v: Option<f64>, prec: usize| v.map_or("—".to_string(), |v| format!("{v:.prec$}"));
        out += &format!(
            "| {} | {} | {} | {} | {:.4} ({}) | {:.3} ({}) | {:.4} ({}) on {} | {:.0} ms |\n",
            r.unlocked.machine_name(),
            r.unlocked,
            r.scheme,
            if vars.is_empty() {
                "—".to_string()
            } else {
                vars.join(", ")
            },
            r.cost,
            paper(p.map(|p| p.cost), 3),
            r.max_kappa,
            paper(p.map(|p| p.kappa), 3),
            r.max_torque_nm,
            paper(p.map(|p| p.torque_nm), 3),
            joint_name(r.unlocked, r.max_torque_joint),
            r.wall_s * 1e3
        );
    }
    out += &format!(
        "\nwhole study: {:.3} s wall on {} threads\n",
        wall_s,
        rayon::current_num_threads()
    );
    out
}

#[derive(Args, Debug)]
pub struct ParetoArgs {
    #[command(flatten)]
    pub machine: MachineArgs,
    /// Number of weight pairs from w1 = 0 to w1 = 1 (w2 = 1 - w1), 2 to 101.
    #[arg(long, default_value_t = PARETO_POINTS.to_string(), allow_negative_numbers = true)]
    pub points: String,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

pub fn pareto(a: ParetoArgs) -> anyhow::Result<i32> {
    use pkmctl::resolve::pareto::{front, sweep};
    let s = a.machine.setup()?;
    let points = count("points", &a.points, PARETO_RANGE)?;
    let sm = s.samplings(a.seed);
    let cancel = AtomicBool::new(false);
    let Some(pts) = sweep(
        &sm.coarse,
        &sm.mid,
        &sm.fine,
        points,
        &sm.opts,
        &cancel,
        &mut |_| {},
    ) else {
        bail!("the Pareto sweep was cancelled");
    };
    // Only the non-dominated optima, in weight order.
    let front = front(&pts);
    let dropped = pts.len() - front.len();
    if a.machine.json {
        let v: Vec<serde_json::Value> = front
            .iter()
            .map(|p| json!({"w_torque": p.w_torque, "w_kappa": p.w_kappa, "max_torque_nm": p.max_torque_nm, "max_kappa": p.max_kappa, "x": p.x}))
            .collect();
        outln!("{}", serde_json::Value::Array(v))?;
    } else {
        outln!("{} {} {}", s.unlocked.machine_name(), s.unlocked, s.kind)?;
        outln!(
            "{:>6} {:>6} {:>12} {:>10}",
            "w1",
            "w2",
            "max |tau|",
            "max kappa"
        )?;
        for p in &front {
            outln!(
                "{:>6.2} {:>6.2} {:>12.4} {:>10.4}",
                p.w_torque,
                p.w_kappa,
                p.max_torque_nm,
                p.max_kappa,
            )?;
        }
        if dropped > 0 {
            outln!(
                "({dropped} of {} weight pairs gave a dominated or repeated optimum, not shown)",
                pts.len()
            )?;
        }
    }
    Ok(0)
}
