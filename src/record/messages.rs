//! The messages pkmctl records, one struct per topic. pkmctl's own topics have a
//! hand-written JSON Schema (schema encoding `jsonschema`, message encoding `json`, Foxglove
//! conventions: times are `{sec, nsec}` objects titled `time`, arrays of numbers plot
//! directly); the well-known ones (`/console/log` as `foxglove.Log`, `/scene` as
//! `foxglove.SceneUpdate`) are the Foxglove SDK's types in its encoding (protobuf, with the
//! SDK's descriptors as schema), which the Foxglove app reads natively.
//!
//! The structs are the wire format: field names are the JSON keys. Units are in the
//! field names where they are not obvious.

use foxglove::Encode as _;
use serde::{Deserialize, Deserializer, Serialize};

/// Schema encoding of pkmctl's own topics.
pub const SCHEMA_ENCODING: &str = "jsonschema";
/// Message encoding of pkmctl's own topics.
pub const MESSAGE_ENCODING: &str = "json";
/// Encoding (schema and message) of the Foxglove SDK's well-known types.
pub const PROTOBUF: &str = "protobuf";

pub use foxglove::messages::SceneUpdate;

/// Why a message body did not decode.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct DecodeError(pub String);

/// A Foxglove `time`: seconds and nanoseconds since the Unix epoch.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Time {
    pub sec: u32,
    pub nsec: u32,
}

impl Time {
    /// From nanoseconds since the epoch (saturates at the u32 seconds limit, year 2106).
    pub fn from_ns(ns: u64) -> Time {
        let sec = (ns / 1_000_000_000).min(u64::from(u32::MAX)) as u32;
        Time {
            sec,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }

    pub fn as_ns(self) -> u64 {
        u64::from(self.sec) * 1_000_000_000 + u64::from(self.nsec)
    }
}

/// Serde helper: a number that may have been written as `null` (serde_json writes
/// non-finite floats as `null`) reads back as NaN instead of failing.
fn f64_or_nan<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// One named term of a cost, e.g. `torque` = max |tau| / tau_max.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CostTerm {
    pub name: String,
    #[serde(deserialize_with = "f64_or_nan")]
    pub value: f64,
    #[serde(deserialize_with = "f64_or_nan")]
    pub weight: f64,
}

/// `/plan`: a plan as optimised, with its predicted trajectories.
///
/// Trajectory arrays are indexed `[row][sample]`, samples at `t_s`. `theta_rad` and
/// `delta_m` have one row per chain; `tau_nm` has one row per actuated joint, named by
/// `joint_names` (motor torque, N.m on every axis: a prismatic joint's is its screw torque).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanMsg {
    pub timestamp: Time,
    /// Identifies the plan; `/execution` markers refer to it.
    pub plan_id: String,
    pub machine: String,
    /// Chains whose prismatic joint is actuated, 1-based (Table 4 numbering).
    pub unlocked: Vec<u8>,
    pub scheme: String,
    /// The objective, e.g. `w1*tau/tau_max + w2*kappa/kappa_max`.
    pub objective: String,
    pub decision_variables: Vec<f64>,
    #[serde(deserialize_with = "f64_or_nan")]
    pub cost: f64,
    pub cost_terms: Vec<CostTerm>,
    pub joint_names: Vec<String>,
    pub t_s: Vec<f64>,
    pub theta_rad: Vec<Vec<f64>>,
    pub delta_m: Vec<Vec<f64>>,
    pub tau_nm: Vec<Vec<f64>>,
    pub kappa: Vec<f64>,
}

/// `/setpoints`: commanded position, velocity and acceleration per axis, as the records
/// streamed to the drives command them, at rig time `t_s` and plan time `t_plan_s`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SetpointsMsg {
    pub timestamp: Time,
    pub plan_id: String,
    /// Rig clock: s since the connect began (the session's time, not the plan's).
    pub t_s: f64,
    /// The plan's own time: s since the motion started (0 before it has).
    #[serde(default)]
    pub t_plan_s: f64,
    pub name: Vec<String>,
    /// rad for revolute axes, m for prismatic axes.
    pub position: Vec<f64>,
    /// rad/s or m/s.
    pub velocity: Vec<f64>,
    /// rad/s^2 or m/s^2.
    #[serde(default)]
    pub acceleration: Vec<f64>,
}

/// `/plan/trajectory`: one sample of the predicted trajectory of a plan being executed,
/// logged at the time it is due (execution start + `t_plan_s`), so predicted and measured
/// share one time axis.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanSampleMsg {
    pub timestamp: Time,
    pub plan_id: String,
    pub t_plan_s: f64,
    /// Joint positions in the order of `/joint_state` (theta1..3 in rad, delta1..3 in m).
    pub name: Vec<String>,
    pub position: Vec<f64>,
    /// Predicted motor torque per actuated joint, named by `effort_name`, N.m on every axis:
    /// for a prismatic joint the ball screw's drive torque (eq. 22; its axial force in N is
    /// `profile::Transmission::axial_force_n` of it).
    pub effort_name: Vec<String>,
    pub effort: Vec<f64>,
    #[serde(deserialize_with = "f64_or_nan")]
    pub kappa: f64,
}

/// `/joint_state`: measured per axis, shaped like `sensor_msgs/JointState` plus `current`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JointStateMsg {
    pub timestamp: Time,
    /// Rig clock: s since the connect began, at the SYNC this state answers (the drives'
    /// own sampling instant; `timestamp` is when the console logged it). 0 in older logs.
    #[serde(default)]
    pub t_s: f64,
    pub name: Vec<String>,
    /// rad or m.
    pub position: Vec<f64>,
    /// rad/s or m/s.
    pub velocity: Vec<f64>,
    /// Motor torque after the gear, N.m on every axis (Kt x current x gear): for a prismatic
    /// axis the screw's drive torque, not its axial force (eq. 22 converts).
    pub effort: Vec<f64>,
    /// Motor current in A.
    pub current: Vec<f64>,
}

/// Kind of a recorded CAN frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CanFrameKind {
    Data,
    Remote,
    Error,
}

/// Direction of a recorded CAN frame, as seen from pkmctl.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Direction {
    Tx,
    Rx,
}

/// `/can/frames`: one raw CAN frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CanFrameMsg {
    pub timestamp: Time,
    /// 11-bit identifier.
    pub id: u32,
    /// Data length code (bytes requested for a remote frame).
    pub dlc: u8,
    /// Payload bytes (empty for remote and error frames).
    pub data: Vec<u8>,
    /// The payload as upper-case hex, for reading in a table.
    pub data_hex: String,
    pub kind: CanFrameKind,
    pub direction: Direction,
    /// The bus error of an error frame, e.g. `bus-off`; empty otherwise.
    pub error: String,
}

impl CanFrameMsg {
    /// A data or remote frame; `data` is truncated to 8 bytes.
    pub fn new(
        time_ns: u64,
        id: u32,
        dlc: u8,
        data: &[u8],
        kind: CanFrameKind,
        direction: Direction,
    ) -> CanFrameMsg {
        let data = &data[..data.len().min(8)];
        CanFrameMsg {
            timestamp: Time::from_ns(time_ns),
            id,
            dlc,
            data: data.to_vec(),
            data_hex: hex(data),
            kind,
            direction,
            error: String::new(),
        }
    }
}

fn hex(data: &[u8]) -> String {
    use std::fmt::Write;
    let mut s = String::with_capacity(data.len() * 2);
    for b in data {
        let _ = write!(s, "{b:02X}");
    }
    s
}

/// `/console/state`: a transition of the operator state machine.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StateTransitionMsg {
    pub timestamp: Time,
    pub from: String,
    pub to: String,
    pub reason: String,
}

/// Levels of `foxglove.Log`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
#[repr(u8)]
pub enum LogLevel {
    Unknown = 0,
    Debug = 1,
    Info = 2,
    Warning = 3,
    Error = 4,
    Fatal = 5,
}

/// `/console/log`: exactly `foxglove.Log`. `level` is 0 (unknown) to 5 (fatal), see [`LogLevel`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LogMsg {
    pub timestamp: Time,
    pub level: u8,
    pub message: String,
    pub name: String,
    pub file: String,
    pub line: u32,
}

impl LogMsg {
    /// As the SDK's `foxglove.Log`.
    pub fn to_foxglove(&self) -> foxglove::messages::Log {
        foxglove::messages::Log {
            timestamp: Some(foxglove::messages::Timestamp::new(
                self.timestamp.sec,
                self.timestamp.nsec,
            )),
            level: i32::from(self.level),
            message: self.message.clone(),
            name: self.name.clone(),
            file: self.file.clone(),
            line: self.line,
        }
    }

    /// From the SDK's `foxglove.Log` (an unknown level reads as 0, unknown).
    pub fn from_foxglove(l: &foxglove::messages::Log) -> LogMsg {
        let t = l.timestamp.unwrap_or_default();
        LogMsg {
            timestamp: Time {
                sec: t.sec(),
                nsec: t.nsec(),
            },
            level: u8::try_from(l.level).ok().filter(|v| *v <= 5).unwrap_or(0),
            message: l.message.clone(),
            name: l.name.clone(),
            file: l.file.clone(),
            line: l.line,
        }
    }

    /// A console log line with no source location.
    pub fn new(time_ns: u64, level: LogLevel, name: &str, message: impl Into<String>) -> LogMsg {
        LogMsg {
            timestamp: Time::from_ns(time_ns),
            level: level as u8,
            message: message.into(),
            name: name.to_string(),
            file: String::new(),
            line: 0,
        }
    }
}

/// `/faults`: a fault from a drive, the bus, a watchdog or the console.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FaultMsg {
    pub timestamp: Time,
    /// Drive node or axis name, or the cause (`heartbeat`, `following-error`, ...).
    pub source: String,
    /// Device error code (e.g. the EMCY error code), 0 if none.
    pub code: u32,
    pub text: String,
    /// The EMCY's error register (0x1001), if the fault came with one.
    #[serde(default)]
    pub error_register: Option<u8>,
    /// The drive's node id, 0 if the fault is not a drive's.
    #[serde(default)]
    pub drive: u8,
    /// The axis (`theta1` ... `delta3`), or `bus` / `console`; empty if none.
    #[serde(default)]
    pub axis: String,
}

impl FaultMsg {
    /// A fault that is not a drive's (no code, register, drive or axis).
    pub fn plain(time_ns: u64, source: &str, code: u32, text: &str) -> FaultMsg {
        FaultMsg {
            timestamp: Time::from_ns(time_ns),
            source: source.to_string(),
            code,
            text: text.to_string(),
            error_register: None,
            drive: 0,
            axis: String::new(),
        }
    }
}

/// `/optimiser/progress`: the best point so far of a running optimisation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OptimiserProgressMsg {
    pub timestamp: Time,
    /// `global` or `local`.
    pub phase: String,
    pub iteration: u64,
    pub evaluations: u64,
    #[serde(deserialize_with = "f64_or_nan")]
    pub best_cost: f64,
    pub best_terms: Vec<CostTerm>,
    pub best_x: Vec<f64>,
    pub elapsed_s: f64,
}

/// Whether an `/execution` marker opens or closes an execution.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ExecutionEvent {
    Start,
    End,
}

/// `/execution`: start and end markers of the execution of a plan. Samples logged between
/// a start and the matching end belong to that execution.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExecutionMsg {
    pub timestamp: Time,
    pub plan_id: String,
    pub event: ExecutionEvent,
    /// When motion started.
    pub start: Time,
    /// When motion ended (equal to `start` in a start marker).
    pub end: Time,
    /// Empty in a start marker; `completed`, `stopped`, `faulted`, `e-stopped` in an end marker.
    pub outcome: String,
}

/// A message of any topic, as sent to the recorder and read back from a log.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "type", content = "message", rename_all = "snake_case")]
pub enum LogMessage {
    Plan(PlanMsg),
    PlanSample(PlanSampleMsg),
    Setpoints(SetpointsMsg),
    JointState(JointStateMsg),
    CanFrame(CanFrameMsg),
    ConsoleState(StateTransitionMsg),
    ConsoleLog(LogMsg),
    Fault(FaultMsg),
    OptimiserProgress(OptimiserProgressMsg),
    Execution(ExecutionMsg),
    Scene(SceneUpdate),
}

macro_rules! from_msg {
    ($($ty:ident => $var:ident),* $(,)?) => {$(
        impl From<$ty> for LogMessage {
            fn from(m: $ty) -> LogMessage {
                LogMessage::$var(m)
            }
        }
    )*};
}
from_msg!(
    PlanMsg => Plan,
    PlanSampleMsg => PlanSample,
    SetpointsMsg => Setpoints,
    JointStateMsg => JointState,
    CanFrameMsg => CanFrame,
    StateTransitionMsg => ConsoleState,
    LogMsg => ConsoleLog,
    FaultMsg => Fault,
    OptimiserProgressMsg => OptimiserProgress,
    ExecutionMsg => Execution,
    SceneUpdate => Scene,
);

/// The topics of a pkmctl log.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Topic {
    Plan,
    PlanTrajectory,
    Setpoints,
    JointState,
    CanFrames,
    ConsoleState,
    ConsoleLog,
    Faults,
    OptimiserProgress,
    Execution,
    Scene,
}

impl Topic {
    pub const ALL: [Topic; 11] = [
        Topic::Plan,
        Topic::PlanTrajectory,
        Topic::Setpoints,
        Topic::JointState,
        Topic::CanFrames,
        Topic::ConsoleState,
        Topic::ConsoleLog,
        Topic::Faults,
        Topic::OptimiserProgress,
        Topic::Execution,
        Topic::Scene,
    ];

    /// The MCAP channel topic.
    pub fn name(self) -> &'static str {
        match self {
            Topic::Plan => "/plan",
            Topic::PlanTrajectory => "/plan/trajectory",
            Topic::Setpoints => "/setpoints",
            Topic::JointState => "/joint_state",
            Topic::CanFrames => "/can/frames",
            Topic::ConsoleState => "/console/state",
            Topic::ConsoleLog => "/console/log",
            Topic::Faults => "/faults",
            Topic::OptimiserProgress => "/optimiser/progress",
            Topic::Execution => "/execution",
            Topic::Scene => "/scene",
        }
    }

    pub fn from_name(name: &str) -> Option<Topic> {
        Topic::ALL.into_iter().find(|t| t.name() == name)
    }

    /// The schema name (`foxglove.*` for the well-known types, `pkmctl.*` otherwise).
    pub fn schema_name(self) -> &'static str {
        match self {
            Topic::Plan => "pkmctl.Plan",
            Topic::PlanTrajectory => "pkmctl.PlanSample",
            Topic::Setpoints => "pkmctl.Setpoints",
            Topic::JointState => "pkmctl.JointState",
            Topic::CanFrames => "pkmctl.CanFrame",
            Topic::ConsoleState => "pkmctl.StateTransition",
            Topic::ConsoleLog => "foxglove.Log",
            Topic::Faults => "pkmctl.Fault",
            Topic::OptimiserProgress => "pkmctl.OptimiserProgress",
            Topic::Execution => "pkmctl.Execution",
            Topic::Scene => "foxglove.SceneUpdate",
        }
    }

    /// Whether the topic is one of the SDK's well-known types (protobuf).
    pub fn is_foxglove(self) -> bool {
        matches!(self, Topic::ConsoleLog | Topic::Scene)
    }

    /// `protobuf` for the SDK's types, `jsonschema` for ours.
    pub fn schema_encoding(self) -> &'static str {
        if self.is_foxglove() {
            PROTOBUF
        } else {
            SCHEMA_ENCODING
        }
    }

    /// `protobuf` for the SDK's types, `json` for ours.
    pub fn message_encoding(self) -> &'static str {
        if self.is_foxglove() {
            PROTOBUF
        } else {
            MESSAGE_ENCODING
        }
    }

    /// The schema record's data: the SDK's descriptor set for its types, else the JSON Schema.
    pub fn schema_data(self) -> std::borrow::Cow<'static, [u8]> {
        let sdk = match self {
            Topic::ConsoleLog => foxglove::messages::Log::get_schema(),
            Topic::Scene => SceneUpdate::get_schema(),
            _ => None,
        };
        match sdk {
            Some(s) => s.data,
            None => std::borrow::Cow::Borrowed(self.schema().as_bytes()),
        }
    }

    /// The JSON Schema of pkmctl's own topics (the SDK's types are described by
    /// [`schema_data`](Self::schema_data); for them this is the published JSON Schema's title only).
    pub fn schema(self) -> &'static str {
        match self {
            Topic::Plan => PLAN_SCHEMA,
            Topic::PlanTrajectory => PLAN_SAMPLE_SCHEMA,
            Topic::Setpoints => SETPOINTS_SCHEMA,
            Topic::JointState => JOINT_STATE_SCHEMA,
            Topic::CanFrames => CAN_FRAME_SCHEMA,
            Topic::ConsoleState => STATE_TRANSITION_SCHEMA,
            Topic::ConsoleLog => LOG_SCHEMA,
            Topic::Faults => FAULT_SCHEMA,
            Topic::OptimiserProgress => OPTIMISER_PROGRESS_SCHEMA,
            Topic::Execution => EXECUTION_SCHEMA,
            Topic::Scene => r#"{"title":"foxglove.SceneUpdate"}"#,
        }
    }
}

impl LogMessage {
    pub fn topic(&self) -> Topic {
        match self {
            LogMessage::Plan(_) => Topic::Plan,
            LogMessage::PlanSample(_) => Topic::PlanTrajectory,
            LogMessage::Setpoints(_) => Topic::Setpoints,
            LogMessage::JointState(_) => Topic::JointState,
            LogMessage::CanFrame(_) => Topic::CanFrames,
            LogMessage::ConsoleState(_) => Topic::ConsoleState,
            LogMessage::ConsoleLog(_) => Topic::ConsoleLog,
            LogMessage::Fault(_) => Topic::Faults,
            LogMessage::OptimiserProgress(_) => Topic::OptimiserProgress,
            LogMessage::Execution(_) => Topic::Execution,
            LogMessage::Scene(_) => Topic::Scene,
        }
    }

    /// The message body as written to the log (and sent live), in the topic's encoding.
    pub fn encode(&self) -> Result<Vec<u8>, DecodeError> {
        let sdk = |r: Result<(), prost::EncodeError>| r.map_err(|e| DecodeError(e.to_string()));
        let mut buf = Vec::new();
        match self {
            LogMessage::ConsoleLog(m) => sdk(m.to_foxglove().encode(&mut buf))?,
            LogMessage::Scene(m) => sdk(m.encode(&mut buf))?,
            _ => return self.to_json().map_err(|e| DecodeError(e.to_string())),
        }
        Ok(buf)
    }

    /// The message as JSON (the SDK's types by their serde form), for exports.
    pub fn to_json(&self) -> serde_json::Result<Vec<u8>> {
        match self {
            LogMessage::Plan(m) => serde_json::to_vec(m),
            LogMessage::PlanSample(m) => serde_json::to_vec(m),
            LogMessage::Setpoints(m) => serde_json::to_vec(m),
            LogMessage::JointState(m) => serde_json::to_vec(m),
            LogMessage::CanFrame(m) => serde_json::to_vec(m),
            LogMessage::ConsoleState(m) => serde_json::to_vec(m),
            LogMessage::ConsoleLog(m) => serde_json::to_vec(m),
            LogMessage::Fault(m) => serde_json::to_vec(m),
            LogMessage::OptimiserProgress(m) => serde_json::to_vec(m),
            LogMessage::Execution(m) => serde_json::to_vec(m),
            LogMessage::Scene(m) => serde_json::to_vec(m),
        }
    }

    /// Decodes a message body of `topic`.
    pub fn decode(topic: Topic, data: &[u8]) -> Result<LogMessage, DecodeError> {
        let sdk = |e: prost::DecodeError| DecodeError(e.to_string());
        match topic {
            Topic::ConsoleLog => {
                let l = <foxglove::messages::Log as prost::Message>::decode(data).map_err(sdk)?;
                return Ok(LogMessage::ConsoleLog(LogMsg::from_foxglove(&l)));
            }
            Topic::Scene => {
                let s = <SceneUpdate as prost::Message>::decode(data).map_err(sdk)?;
                return Ok(LogMessage::Scene(s));
            }
            _ => {}
        }
        Self::decode_json(topic, data).map_err(|e| DecodeError(e.to_string()))
    }

    fn decode_json(topic: Topic, data: &[u8]) -> serde_json::Result<LogMessage> {
        Ok(match topic {
            Topic::Plan => LogMessage::Plan(serde_json::from_slice(data)?),
            Topic::PlanTrajectory => LogMessage::PlanSample(serde_json::from_slice(data)?),
            Topic::Setpoints => LogMessage::Setpoints(serde_json::from_slice(data)?),
            Topic::JointState => LogMessage::JointState(serde_json::from_slice(data)?),
            Topic::CanFrames => LogMessage::CanFrame(serde_json::from_slice(data)?),
            Topic::ConsoleState => LogMessage::ConsoleState(serde_json::from_slice(data)?),
            Topic::ConsoleLog => LogMessage::ConsoleLog(serde_json::from_slice(data)?),
            Topic::Scene => LogMessage::Scene(serde_json::from_slice(data)?),
            Topic::Faults => LogMessage::Fault(serde_json::from_slice(data)?),
            Topic::OptimiserProgress => {
                LogMessage::OptimiserProgress(serde_json::from_slice(data)?)
            }
            Topic::Execution => LogMessage::Execution(serde_json::from_slice(data)?),
        })
    }
}

// ---- JSON Schemas (hand-written; kept in step with the structs by tests) ----

pub use super::schemas::*;

#[cfg(test)]
mod tests;
