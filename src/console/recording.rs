//! What the console records, as `record` messages (the recorder's own thread writes them).

use super::JointView;
use crate::plan::Plan;
use crate::record::*;
use crate::resolve::Progress;
use std::path::PathBuf;

pub const AXIS_NAMES: [&str; 6] = ["theta1", "theta2", "theta3", "delta1", "delta2", "delta3"];

pub fn wall_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

pub fn plan_msg(plan: &Plan, plan_id: &str, now_ns: u64) -> PlanMsg {
    let t = &plan.trace;
    let n = t.n_theta;
    let row = |f: &dyn Fn(usize) -> f64| -> Vec<f64> { (0..t.t_s.len()).map(f).collect() };
    PlanMsg {
        timestamp: Time::from_ns(now_ns),
        plan_id: plan_id.to_string(),
        machine: plan.machine_name(),
        unlocked: plan.unlocked.to_vec(),
        scheme: plan.scheme.to_string(),
        objective: format!(
            "{}: w1*tau/tau_max + w2*kappa/kappa_max, w1 = {}, w2 = {}",
            plan.objective, plan.weights.w_torque, plan.weights.w_kappa
        ),
        decision_variables: plan.x.clone(),
        cost: plan.cost.cost,
        cost_terms: vec![
            CostTerm {
                name: "torque".into(),
                value: plan.cost.torque_term,
                weight: plan.weights.w_torque,
            },
            CostTerm {
                name: "kappa".into(),
                value: plan.cost.kappa_term,
                weight: plan.weights.w_kappa,
            },
        ],
        joint_names: plan.joint_names.clone(),
        t_s: t.t_s.clone(),
        theta_rad: (0..3).map(|i| row(&|k| t.theta_rad[k][i])).collect(),
        delta_m: (0..3).map(|i| row(&|k| t.delta_m[k][i])).collect(),
        tau_nm: (0..n).map(|j| row(&|k| t.tau_nm[k][j])).collect(),
        kappa: t.kappa.clone(),
    }
}

pub fn joint_state_msg(j: &JointView, now_ns: u64) -> JointStateMsg {
    JointStateMsg {
        timestamp: Time::from_ns(now_ns),
        name: AXIS_NAMES.iter().map(|s| s.to_string()).collect(),
        position: j.position.to_vec(),
        velocity: j.velocity.to_vec(),
        effort: j.torque_nm.to_vec(),
        current: j.current_a.to_vec(),
    }
}

pub fn setpoints_msg(j: &JointView, plan_id: &str, now_ns: u64) -> SetpointsMsg {
    SetpointsMsg {
        timestamp: Time::from_ns(now_ns),
        plan_id: plan_id.to_string(),
        t_s: j.t_s,
        name: AXIS_NAMES.iter().map(|s| s.to_string()).collect(),
        position: j.setpoint.to_vec(),
        velocity: vec![],
    }
}

pub fn progress_msg(p: &Progress, now_ns: u64) -> OptimiserProgressMsg {
    OptimiserProgressMsg {
        timestamp: Time::from_ns(now_ns),
        phase: p.phase.to_string(),
        iteration: p.iteration as u64,
        evaluations: p.evaluations as u64,
        best_cost: p.best_cost,
        best_terms: vec![
            CostTerm {
                name: "torque".into(),
                value: p.torque_term,
                weight: 1.0,
            },
            CostTerm {
                name: "kappa".into(),
                value: p.kappa_term,
                weight: 1.0,
            },
        ],
        best_x: p.best_x.clone(),
        elapsed_s: p.elapsed_s,
    }
}

pub fn execution_msg(
    plan_id: &str,
    event: ExecutionEvent,
    start_ns: u64,
    end_ns: u64,
    outcome: &str,
) -> ExecutionMsg {
    ExecutionMsg {
        timestamp: Time::from_ns(end_ns),
        plan_id: plan_id.to_string(),
        event,
        start: Time::from_ns(start_ns),
        end: Time::from_ns(end_ns),
        outcome: outcome.to_string(),
    }
}

/// The session's log: the recorder (started at the first plan or connection), its health, and
/// the last lines the faces show.
pub(super) struct SessionLog {
    dir: Option<PathBuf>,
    options: RecorderOptions,
    recorder: Option<RecorderHandle>,
    /// Why there is no recorder (it could not start, or failed).
    error: Option<String>,
    finished: Option<PathBuf>,
    /// Why the last log failed, for the first message of the next one.
    failed: Option<String>,
    plan_seq: u64,
    plan_id: String,
    exec_start_ns: u64,
    next_flush: tokio::time::Instant,
    lines: Vec<String>,
}

/// Lines the faces keep.
const KEEP_LINES: usize = 200;
/// While connected the session flushes its log this often on its own clock (the simulated
/// one in tests), besides the recorder's own flush each second of wall time.
const LOG_FLUSH: std::time::Duration = std::time::Duration::from_millis(250);

impl SessionLog {
    /// A log in `dir` (None records nothing).
    pub fn new(dir: Option<PathBuf>, options: Option<RecorderOptions>) -> SessionLog {
        SessionLog {
            dir,
            options: options.unwrap_or_default(),
            recorder: None,
            error: None,
            finished: None,
            failed: None,
            plan_seq: 0,
            plan_id: String::new(),
            exec_start_ns: 0,
            next_flush: tokio::time::Instant::now(),
            lines: Vec::new(),
        }
    }

    /// Start recording (the file named for `machine`) unless it runs or cannot.
    pub fn ensure(&mut self, machine: &str) {
        if self.recorder.is_some() || self.error.is_some() {
            return;
        }
        let Some(dir) = self.dir.clone() else {
            return;
        };
        // The first flush proves the file takes data (a full disk fails here, not later).
        let started = Recorder::new(dir, machine)
            .options(self.options.clone())
            .start(wall_ns())
            .and_then(|h| h.flush_sync().map(|()| h));
        match started {
            Ok(h) => {
                install_panic_flush(&h);
                self.line(
                    LogLevel::Info,
                    format!("recording to {}", h.path().display()),
                );
                self.recorder = Some(h);
                if let Some(prev) = self.failed.take() {
                    // The new file says why the one before it ends early.
                    self.fault("log", 0, &prev);
                }
            }
            Err(e) => {
                let msg = format!("not recording: {e}");
                self.line(LogLevel::Info, msg.clone());
                self.error = Some(msg);
            }
        }
    }

    /// Writes to a directory (it may still fail to).
    pub fn has_dir(&self) -> bool {
        self.dir.is_some()
    }

    pub fn is_recording(&self) -> bool {
        self.recorder.is_some()
    }

    /// Why the log cannot be written, if it cannot.
    pub fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    /// Try a new file after a failed one (at reset); the error if that fails too.
    pub fn restart(&mut self, machine: &str) -> Option<&str> {
        if self.error.is_some() && self.recorder.is_none() && self.dir.is_some() {
            self.error = None;
            self.ensure(machine);
        }
        self.error()
    }

    pub fn record(&self, msg: impl Into<LogMessage>) {
        if let Some(r) = &self.recorder {
            // A full queue drops and counts; the status reports it.
            let _ = r.log(wall_ns(), msg);
        }
    }

    fn flush(&self) {
        if let Some(r) = &self.recorder {
            r.flush();
        }
    }

    /// A line of the session log, recorded at `level`.
    pub fn line(&mut self, level: LogLevel, line: String) {
        self.record(LogMsg::new(wall_ns(), level, "console", &line));
        self.lines.push(line);
        if self.lines.len() > KEEP_LINES {
            self.lines.drain(..self.lines.len() - KEEP_LINES);
        }
    }

    pub fn lines(&self) -> &[String] {
        &self.lines
    }

    /// A fault, flushed at once.
    pub fn fault(&self, source: &str, code: u32, text: &str) {
        self.record(FaultMsg {
            timestamp: Time::from_ns(wall_ns()),
            source: source.to_string(),
            code,
            text: text.to_string(),
        });
        self.flush();
    }

    /// A state change, flushed at once.
    pub fn transition(&self, from: &str, to: &str, reason: &str) {
        self.record(StateTransitionMsg {
            timestamp: Time::from_ns(wall_ns()),
            from: from.to_string(),
            to: to.to_string(),
            reason: reason.to_string(),
        });
        self.flush();
    }

    pub fn execution_started(&mut self) {
        self.exec_start_ns = wall_ns();
        self.record(execution_msg(
            &self.plan_id,
            ExecutionEvent::Start,
            self.exec_start_ns,
            self.exec_start_ns,
            "",
        ));
    }

    /// What an event leaves in the log; `executing` says whether joint states are setpoints of
    /// the running plan.
    pub fn event(&mut self, ev: &super::Event, executing: bool) {
        use super::Event;
        match ev {
            Event::Progress(p) => self.record(progress_msg(p, wall_ns())),
            Event::Planned(Ok(plan)) => {
                self.plan_seq += 1;
                self.plan_id = format!("plan-{}", self.plan_seq);
                self.record(plan_msg(plan, &self.plan_id, wall_ns()));
            }
            Event::Joints(j) => {
                self.record(joint_state_msg(j, wall_ns()));
                if executing {
                    self.record(setpoints_msg(j, &self.plan_id, wall_ns()));
                }
            }
            Event::Fault(reason) => self.fault("rig", 0, reason),
            Event::Connected(Err(e)) => self.fault("connect", 0, &e.to_string()),
            Event::Executed(r) => {
                let outcome = if r.is_ok() { "completed" } else { "faulted" };
                self.record(execution_msg(
                    &self.plan_id,
                    ExecutionEvent::End,
                    self.exec_start_ns,
                    wall_ns(),
                    outcome,
                ));
            }
            _ => {}
        }
    }

    /// A CAN frame the rig sent (`tx`) or received.
    pub fn frame(&self, tx: bool, frame: &crate::rig::Frame) {
        use crate::rig::FrameKind;
        if self.recorder.is_none() {
            return;
        }
        let (kind, err) = match frame.kind() {
            FrameKind::Data => (CanFrameKind::Data, None),
            FrameKind::Remote => (CanFrameKind::Remote, None),
            FrameKind::Error(e) => (CanFrameKind::Error, Some(e.to_string())),
        };
        let mut msg = CanFrameMsg::new(
            wall_ns(),
            u32::from(frame.id()),
            frame.len() as u8,
            frame.payload(),
            kind,
            if tx { Direction::Tx } else { Direction::Rx },
        );
        if let Some(e) = err {
            msg.error = e;
        }
        self.record(msg);
    }

    /// Flush when due; if the recorder has failed, drop it and say why (once).
    pub fn check(&mut self) -> Option<String> {
        let r = self.recorder.as_ref()?;
        let now = tokio::time::Instant::now();
        if now >= self.next_flush {
            self.next_flush = now + LOG_FLUSH;
            r.flush();
        }
        let RecorderState::Failed(e) = r.status().state else {
            return None;
        };
        let reason = format!("session log failed: {e}");
        self.recorder = None;
        self.failed = Some(reason.clone());
        self.error = Some(reason.clone());
        Some(reason)
    }

    /// Where the log is and how it goes, as the faces show it.
    pub fn status(&self) -> (Option<PathBuf>, String) {
        match (&self.recorder, &self.error) {
            (Some(r), _) => {
                let st = r.status();
                let text = match &st.state {
                    RecorderState::Recording => format!(
                        "recording ({} messages, {} dropped)",
                        st.written, st.dropped
                    ),
                    RecorderState::Finished => "finished".to_string(),
                    RecorderState::Failed(e) => format!("log failed: {e}"),
                };
                (Some(r.path().to_path_buf()), text)
            }
            (None, Some(e)) => (self.finished.clone(), e.clone()),
            (None, None) if self.finished.is_some() => (self.finished.clone(), "finished".into()),
            (None, None) => (None, "not recording".into()),
        }
    }

    /// Finish the file (at quit).
    pub fn finish(&mut self) {
        if let Some(r) = self.recorder.take() {
            let _ = r.finish();
            self.finished = Some(r.path().to_path_buf());
        }
    }
}
