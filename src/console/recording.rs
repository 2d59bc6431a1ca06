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
        t_s: j.t_s,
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
        velocity: j.setpoint_velocity.to_vec(),
        acceleration: j.setpoint_acceleration.to_vec(),
        t_plan_s: j.t_plan_s.unwrap_or(0.0),
    }
}

/// The predicted trajectory of `plan` as one message per sample, each stamped when it is
/// due if execution starts at `start_ns`: (log time, message).
pub fn plan_samples(
    plan: &Plan,
    plan_id: &str,
    start_ns: u64,
) -> impl Iterator<Item = (u64, PlanSampleMsg)> {
    let t = &plan.trace;
    let names: Vec<String> = AXIS_NAMES.iter().map(|s| s.to_string()).collect();
    (0..t.t_s.len()).map(move |k| {
        let at = start_ns.saturating_add((t.t_s[k].max(0.0) * 1e9) as u64);
        let mut position = t.theta_rad[k].to_vec();
        position.extend_from_slice(&t.delta_m[k]);
        let msg = PlanSampleMsg {
            timestamp: Time::from_ns(at),
            plan_id: plan_id.to_string(),
            t_plan_s: t.t_s[k],
            name: names.clone(),
            position,
            effort_name: plan.joint_names.clone(),
            effort: (0..t.n_theta).map(|j| t.tau_nm[k][j]).collect(),
            kappa: t.kappa[k],
        };
        (at, msg)
    })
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

/// Attaches the file at `path` as `PREFIX/FILE_NAME`; the attachment's name, if it was read.
fn attach_file(
    r: &RecorderHandle,
    prefix: &str,
    path: &std::path::Path,
    media_type: &str,
) -> Option<String> {
    let bytes = std::fs::read(path).ok()?;
    let file = path
        .file_name()
        .map_or_else(|| prefix.to_string(), |n| n.to_string_lossy().into_owned());
    let name = format!("{prefix}/{file}");
    r.attach(wall_ns(), &name, media_type, bytes).ok()?;
    Some(name)
}

/// An unlock set as the `unlock` command takes it: `1,3`, or `none`.
fn unlock_words(set: &crate::model::UnlockSet) -> String {
    let chains: Vec<String> = set.chains().map(|c| c.to_string()).collect();
    if chains.is_empty() {
        "none".into()
    } else {
        chains.join(",")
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
    /// The reason of the rig fault just recorded with its details (its `Event::Fault` follows).
    rig_fault: Option<String>,
    /// The wall clock (ns) at rig time 0, for frames logged at their own stamps.
    rig_epoch_ns: Option<u64>,
    next_flush: tokio::time::Instant,
    lines: Vec<String>,
    /// Bus URI and profile file, for the log's metadata and attachments.
    bus_uri: String,
    profile_path: Option<PathBuf>,
    /// The script of `pkmctl run`, attached beside the profile.
    script_path: Option<PathBuf>,
    /// The seed and task file of the optimisation under way, for its plan's metadata.
    planning: Option<(u64, PathBuf)>,
    /// The live view (`--foxglove`): sent every message the log is sent.
    live: Option<LiveServer>,
    /// The model of the connected rig, for `/scene`, with the last pose it showed.
    model: Option<crate::model::Manipulator>,
    last_pose: Option<[f64; 3]>,
    scene_ws: crate::model::Workspace,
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
            rig_fault: None,
            rig_epoch_ns: None,
            next_flush: tokio::time::Instant::now(),
            lines: Vec::new(),
            bus_uri: String::new(),
            profile_path: None,
            script_path: None,
            planning: None,
            live: None,
            model: None,
            last_pose: None,
            scene_ws: crate::model::Workspace::new(),
        }
    }

    /// What the log's first records say of the session: the bus and the profile file.
    pub fn with_provenance(mut self, bus_uri: &str, profile_path: &std::path::Path) -> SessionLog {
        self.bus_uri = bus_uri.to_string();
        self.profile_path = Some(profile_path.to_path_buf());
        self
    }

    /// The script the session runs (`pkmctl run SCRIPT`), attached to the log.
    pub fn with_script(mut self, script_path: Option<&std::path::Path>) -> SessionLog {
        self.script_path = script_path.map(std::path::Path::to_path_buf);
        self
    }

    /// The live view that streams what is logged.
    pub fn with_live(mut self, live: Option<LiveServer>) -> SessionLog {
        self.live = live;
        self
    }

    /// Sends to the log and the live view.
    fn send(&self, at_ns: u64, msg: impl Into<LogMessage>) {
        let msg = msg.into();
        if let Some(l) = &self.live {
            l.publish(at_ns, &msg);
        }
        if let Some(r) = &self.recorder {
            // A full queue drops and counts; the status reports it.
            let _ = r.log(at_ns, msg);
        }
    }

    /// An optimisation of `sel` starts, with its task from `task_path`: its plan's metadata
    /// carries the seed and the task file is attached, so the log alone re-plans it.
    pub fn planning(&mut self, seed: u64, task_path: PathBuf) {
        self.planning = Some((seed, task_path));
    }

    /// The `pkmctl` metadata record (build, command line, bus, machine, profile) and the
    /// profile file as an attachment: a log says what made it.
    fn write_provenance(&self, r: &RecorderHandle, machine: &str) {
        let mut m = std::collections::BTreeMap::new();
        m.insert("version".to_string(), VERSION.to_string());
        m.insert("git_commit".to_string(), GIT_COMMIT.to_string());
        let args: Vec<String> = std::env::args().collect();
        m.insert("command_line".to_string(), args.join(" "));
        m.insert("bus_uri".to_string(), self.bus_uri.clone());
        m.insert("machine".to_string(), machine.to_string());
        if let Some(p) = &self.profile_path {
            m.insert("profile".to_string(), p.display().to_string());
        }
        if let Ok(h) = std::env::var("HOSTNAME")
            .or_else(|_| std::fs::read_to_string("/etc/hostname").map(|s| s.trim().to_string()))
        {
            m.insert("host".to_string(), h);
        }
        if let Some(p) = &self.script_path {
            m.insert("script".to_string(), p.display().to_string());
        }
        let _ = r.metadata("pkmctl", m);
        if let Some(p) = &self.profile_path {
            attach_file(r, "profile", p, "application/toml");
        }
        if let Some(p) = &self.script_path {
            attach_file(r, "script", p, "text/plain");
        }
    }

    /// A plan's metadata record (what re-planning it needs) and the plan as JSON.
    fn write_plan_provenance(&self, plan: &Plan, msg: &PlanMsg) {
        let Some(r) = &self.recorder else {
            return;
        };
        let mut m = std::collections::BTreeMap::new();
        m.insert("machine".to_string(), msg.machine.clone());
        m.insert("task".to_string(), plan.task.clone());
        m.insert("unlocked".to_string(), format!("{:?}", msg.unlocked));
        m.insert("scheme".to_string(), msg.scheme.clone());
        m.insert("objective".to_string(), msg.objective.clone());
        m.insert("w_torque".to_string(), plan.weights.w_torque.to_string());
        m.insert("w_kappa".to_string(), plan.weights.w_kappa.to_string());
        m.insert("decision_variables".to_string(), format!("{:?}", plan.x));
        m.insert("variable_names".to_string(), plan.var_names.join(","));
        m.insert("cost".to_string(), plan.cost.cost.to_string());
        m.insert("evaluations".to_string(), plan.evaluations.to_string());
        // In the words of the script commands that re-plan it (unlock, scheme, objective ...).
        m.insert("unlock".to_string(), unlock_words(&plan.unlocked));
        m.insert("objective_name".to_string(), plan.objective.to_string());
        if let Some((seed, task_path)) = &self.planning {
            m.insert("seed".to_string(), seed.to_string());
            if let Some(name) = attach_file(r, &msg.plan_id, task_path, "application/toml") {
                m.insert("task_attachment".to_string(), name);
            }
        }
        let _ = r.metadata(&msg.plan_id, m);
        if let Ok(json) = serde_json::to_vec_pretty(msg) {
            let _ = r.attach(
                msg.timestamp.as_ns(),
                &format!("{}.json", msg.plan_id),
                "application/json",
                json,
            );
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
                self.write_provenance(&h, machine);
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
        self.send(wall_ns(), msg);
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
        self.record(FaultMsg::plain(wall_ns(), source, code, text));
        self.flush();
    }

    /// A fault of the rig with its EMCY code and register, drive and axis, flushed at once.
    pub fn rig_fault(&mut self, f: &crate::rig::RigFault) {
        self.record(FaultMsg {
            source: f.axis.clone(),
            code: f.code.map_or(0, u32::from),
            error_register: f.error_register,
            drive: f.node,
            axis: f.axis.clone(),
            ..FaultMsg::plain(wall_ns(), "", 0, &f.reason)
        });
        self.flush();
        self.rig_fault = Some(f.reason.clone());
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

    /// An execution of `plan` starts: its marker, and its predicted trajectory stamped on the
    /// plan's time axis from now.
    pub fn execution_started(&mut self, plan: &Plan) {
        self.exec_start_ns = wall_ns();
        if let Some(m) = &self.model {
            self.send(
                self.exec_start_ns,
                super::scene::planned_path_scene(m, plan, self.exec_start_ns),
            );
        }
        if self.recorder.is_some() || self.live.is_some() {
            for (at, m) in plan_samples(plan, &self.plan_id, self.exec_start_ns) {
                self.send(at, m);
            }
        }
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
                let now = wall_ns();
                let msg = plan_msg(plan, &self.plan_id, now);
                self.write_plan_provenance(plan, &msg);
                self.record(msg);
                if let Some(m) = &self.model {
                    self.send(now, super::scene::planned_path_scene(m, plan, now));
                }
            }
            Event::Joints(j) => {
                let now = wall_ns();
                self.record(joint_state_msg(j, now));
                // The scene at the rate of /joint_state, from the measured joints.
                if let Some(m) = &self.model
                    && let Some((s, x)) = super::scene::manipulator_scene(
                        m,
                        j.position,
                        self.last_pose,
                        now,
                        &mut self.scene_ws,
                    )
                {
                    self.last_pose = Some(x);
                    self.send(now, s);
                }
                if executing {
                    self.record(setpoints_msg(j, &self.plan_id, wall_ns()));
                }
            }
            // Recorded with its details by `rig_fault` just before, unless it is another.
            Event::Fault(reason) if self.rig_fault.take().as_ref() != Some(reason) => {
                self.fault("rig", 0, reason)
            }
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

    /// The model of the rig now connected (its unlock set), for the `/scene` of its joints.
    pub fn set_model(&mut self, m: crate::model::Manipulator) {
        self.model = Some(m);
        self.last_pose = None;
    }

    /// Rig time 0 on the wall clock (ns), for [`frame`](Self::frame).
    pub fn set_rig_epoch(&mut self, wall_ns: u64) {
        self.rig_epoch_ns = Some(wall_ns);
    }

    /// A CAN frame the rig sent (`tx`) or received at rig time `at_s`, logged at that time
    /// (the frames of the connect reach the session after it, in one go).
    pub fn frame(&self, tx: bool, frame: &crate::rig::Frame, at_s: f64) {
        use crate::rig::FrameKind;
        if self.recorder.is_none() && self.live.is_none() {
            return;
        }
        let (kind, err) = match frame.kind() {
            FrameKind::Data => (CanFrameKind::Data, None),
            FrameKind::Remote => (CanFrameKind::Remote, None),
            FrameKind::Error(e) => (CanFrameKind::Error, Some(e.to_string())),
        };
        let at = self
            .rig_epoch_ns
            .map_or_else(wall_ns, |e| e.saturating_add((at_s.max(0.0) * 1e9) as u64));
        let mut msg = CanFrameMsg::new(
            at,
            u32::from(frame.id()),
            frame.len() as u8,
            frame.payload(),
            kind,
            if tx { Direction::Tx } else { Direction::Rx },
        );
        if let Some(e) = err {
            msg.error = e;
        }
        self.send(at, msg);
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rig_fault_is_logged_once_with_its_emcy_code_register_drive_and_axis() {
        let dir = std::env::temp_dir().join(format!("pkmctl-rec-fault-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut log = SessionLog::new(Some(dir.clone()), None);
        log.ensure("3PRRR");
        let f = crate::rig::RigFault {
            node: 4,
            axis: "delta1".into(),
            reason: "delta1 (node 4): EMCY 0x8611 following error".into(),
            code: Some(0x8611),
            error_register: Some(0x21),
        };
        log.rig_fault(&f);
        // The console's event for the same fault adds nothing; another fault is logged.
        log.event(&super::super::Event::Fault(f.reason.clone()), true);
        log.event(&super::super::Event::Fault("stop: gone".into()), false);
        let path = log.status().0.unwrap();
        log.finish();
        let s = read_log(&path).unwrap();
        let _ = std::fs::remove_dir_all(&dir);
        assert_eq!(s.faults.len(), 2, "{:?}", s.faults);
        let emcy = &s.faults[0];
        assert_eq!(
            (
                emcy.code,
                emcy.error_register,
                emcy.drive,
                emcy.axis.as_str()
            ),
            (0x8611, Some(0x21), 4, "delta1")
        );
        assert_eq!(emcy.text, f.reason);
        assert_eq!((s.faults[1].code, s.faults[1].drive), (0, 0));
        assert_eq!(s.faults[1].text, "stop: gone");
    }
}
