//! The JSON Schemas of the recorded topics, one per message struct of `messages`.

macro_rules! time_schema {
    ($desc:literal) => {
        concat!(
            r#"{"type":"object","title":"time","description":""#,
            $desc,
            r#"","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}},"required":["sec","nsec"]}"#
        )
    };
}

macro_rules! cost_terms_schema {
    ($desc:literal) => {
        concat!(
            r#"{"type":"array","description":""#,
            $desc,
            r#"","items":{"type":"object","properties":{"name":{"type":"string"},"value":{"type":["number","null"]},"weight":{"type":["number","null"]}},"required":["name","value","weight"]}}"#
        )
    };
}

macro_rules! numbers {
    ($desc:literal) => {
        concat!(
            r#"{"type":"array","description":""#,
            $desc,
            r#"","items":{"type":"number"}}"#
        )
    };
}
macro_rules! rows {
    ($desc:literal) => {
        concat!(
            r#"{"type":"array","description":""#,
            $desc,
            r#"","items":{"type":"array","items":{"type":"number"}}}"#
        )
    };
}
macro_rules! strings {
    ($desc:literal) => {
        concat!(
            r#"{"type":"array","description":""#,
            $desc,
            r#"","items":{"type":"string"}}"#
        )
    };
}

pub const PLAN_SCHEMA: &str = concat!(
    r#"{"title":"pkmctl.Plan","description":"A plan as optimised, with its predicted joint trajectories (arrays indexed [row][sample])","type":"object","properties":{"#,
    r#""timestamp":"#,
    time_schema!("When the plan was made"),
    r#","plan_id":{"type":"string","description":"Plan identifier, referenced by /execution"}"#,
    r#","machine":{"type":"string","description":"Machine name, e.g. PRRR+2RRR"}"#,
    r#","unlocked":{"type":"array","description":"Chains (1-based) whose prismatic joint is actuated","items":{"type":"integer","minimum":0}}"#,
    r#","scheme":{"type":"string","description":"Redundancy resolution scheme"}"#,
    r#","objective":{"type":"string","description":"Objective function"}"#,
    r#","decision_variables":"#,
    numbers!("Optimal decision variables"),
    r#","cost":{"type":["number","null"],"description":"Cost at the optimum"}"#,
    r#","cost_terms":"#,
    cost_terms_schema!("Terms of the cost"),
    r#","joint_names":"#,
    strings!("Names of the actuated joints, rows of tau_nm"),
    r#","t_s":"#,
    numbers!("Sample times (s)"),
    r#","theta_rad":"#,
    rows!("Actuated revolute joint angles per chain (rad)"),
    r#","delta_m":"#,
    rows!("Prismatic joint positions per chain (m)"),
    r#","tau_nm":"#,
    rows!(
        "Predicted motor torque per actuated joint (N.m on every axis; a prismatic axis' screw torque, eq. 22)"
    ),
    r#","kappa":"#,
    numbers!("Condition number of the homogenised Jacobian per sample"),
    r#"},"required":["timestamp","plan_id","machine","unlocked","scheme","objective","decision_variables","cost","cost_terms","joint_names","t_s","theta_rad","delta_m","tau_nm","kappa"]}"#
);

pub const SETPOINTS_SCHEMA: &str = concat!(
    r#"{"title":"pkmctl.Setpoints","description":"Commanded position, velocity and acceleration per axis, from the records streamed to the drives","type":"object","properties":{"#,
    r#""timestamp":"#,
    time_schema!("When the setpoint was commanded"),
    r#","plan_id":{"type":"string","description":"Plan being executed"}"#,
    r#","t_s":{"type":"number","description":"Rig clock: s since the connect began"}"#,
    r#","t_plan_s":{"type":"number","description":"Plan time: s since the motion started"}"#,
    r#","name":"#,
    strings!("Axis names"),
    r#","position":"#,
    numbers!("Commanded position (rad or m)"),
    r#","velocity":"#,
    numbers!("Commanded velocity (rad/s or m/s)"),
    r#","acceleration":"#,
    numbers!("Commanded acceleration (rad/s^2 or m/s^2)"),
    r#"},"required":["timestamp","plan_id","t_s","t_plan_s","name","position","velocity","acceleration"]}"#
);

pub const PLAN_SAMPLE_SCHEMA: &str = concat!(
    r#"{"title":"pkmctl.PlanSample","description":"One sample of the predicted trajectory of the plan being executed, stamped when it is due","type":"object","properties":{"#,
    r#""timestamp":"#,
    time_schema!("Execution start + t_plan_s"),
    r#","plan_id":{"type":"string","description":"Plan being executed"}"#,
    r#","t_plan_s":{"type":"number","description":"Plan time (s)"}"#,
    r#","name":"#,
    strings!("Joint names, as in /joint_state"),
    r#","position":"#,
    numbers!("Predicted joint position (rad or m)"),
    r#","effort_name":"#,
    strings!("Actuated joints, names of effort"),
    r#","effort":"#,
    numbers!("Predicted motor torque (N.m on every axis; a prismatic axis' screw torque, eq. 22)"),
    r#","kappa":{"type":["number","null"],"description":"Condition number of the homogenised Jacobian"}"#,
    r#"},"required":["timestamp","plan_id","t_plan_s","name","position","effort_name","effort","kappa"]}"#
);

pub const JOINT_STATE_SCHEMA: &str = concat!(
    r#"{"title":"pkmctl.JointState","description":"Measured joint state per axis (sensor_msgs/JointState fields plus current)","type":"object","properties":{"#,
    r#""timestamp":"#,
    time_schema!("When the state was logged"),
    r#","t_s":{"type":"number","description":"Rig clock at the SYNC this state answers (s since the connect)"}"#,
    r#","name":"#,
    strings!("Axis names"),
    r#","position":"#,
    numbers!("Position (rad or m)"),
    r#","velocity":"#,
    numbers!("Velocity (rad/s or m/s)"),
    r#","effort":"#,
    numbers!(
        "Motor torque after the gear (N.m on every axis; a prismatic axis' screw torque, eq. 22)"
    ),
    r#","current":"#,
    numbers!("Motor current (A)"),
    r#"},"required":["timestamp","name","position","velocity","effort","current"]}"#
);

pub const CAN_FRAME_SCHEMA: &str = concat!(
    r#"{"title":"pkmctl.CanFrame","description":"A raw CAN 2.0A frame","type":"object","properties":{"#,
    r#""timestamp":"#,
    time_schema!("When the frame was sent or received"),
    r#","id":{"type":"integer","minimum":0,"maximum":2047,"description":"11-bit identifier"}"#,
    r#","dlc":{"type":"integer","minimum":0,"maximum":15,"description":"Data length code"}"#,
    r#","data":{"type":"array","description":"Payload bytes","items":{"type":"integer","minimum":0,"maximum":255},"maxItems":8}"#,
    r#","data_hex":{"type":"string","description":"Payload as hex"}"#,
    r#","kind":{"type":"string","enum":["data","remote","error"],"description":"Frame kind"}"#,
    r#","direction":{"type":"string","enum":["tx","rx"],"description":"Sent (tx) or received (rx)"}"#,
    r#","error":{"type":"string","description":"Bus error of an error frame"}"#,
    r#"},"required":["timestamp","id","dlc","data","data_hex","kind","direction","error"]}"#
);

pub const STATE_TRANSITION_SCHEMA: &str = concat!(
    r#"{"title":"pkmctl.StateTransition","description":"A transition of the operator console state machine","type":"object","properties":{"#,
    r#""timestamp":"#,
    time_schema!("When the transition happened"),
    r#","from":{"type":"string","description":"State left"}"#,
    r#","to":{"type":"string","description":"State entered"}"#,
    r#","reason":{"type":"string","description":"Command or event that caused it"}"#,
    r#"},"required":["timestamp","from","to","reason"]}"#
);

pub const LOG_SCHEMA: &str = concat!(
    r#"{"title":"foxglove.Log","description":"A log message","type":"object","properties":{"#,
    r#""timestamp":"#,
    time_schema!("Timestamp of log message"),
    r#","level":{"title":"foxglove.LogLevel","description":"Log level","oneOf":[{"title":"UNKNOWN","const":0},{"title":"DEBUG","const":1},{"title":"INFO","const":2},{"title":"WARNING","const":3},{"title":"ERROR","const":4},{"title":"FATAL","const":5}]}"#,
    r#","message":{"type":"string","description":"Log message"}"#,
    r#","name":{"type":"string","description":"Process or node name"}"#,
    r#","file":{"type":"string","description":"Filename"}"#,
    r#","line":{"type":"integer","minimum":0,"description":"Line number in the file"}"#,
    r#"}}"#
);

pub const FAULT_SCHEMA: &str = concat!(
    r#"{"title":"pkmctl.Fault","description":"A fault of a drive, the bus, a watchdog or the console","type":"object","properties":{"#,
    r#""timestamp":"#,
    time_schema!("When the fault was detected"),
    r#","source":{"type":"string","description":"Drive node or axis name, or the cause"}"#,
    r#","code":{"type":"integer","minimum":0,"description":"Device error code (the EMCY code), 0 if none"}"#,
    r#","text":{"type":"string","description":"Description"}"#,
    r#","error_register":{"type":["integer","null"],"minimum":0,"maximum":255,"description":"EMCY error register (0x1001), null if none"}"#,
    r#","drive":{"type":"integer","minimum":0,"maximum":127,"description":"Node id of the drive, 0 if none"}"#,
    r#","axis":{"type":"string","description":"Axis name, or bus/console; empty if none"}"#,
    r#"},"required":["timestamp","source","code","text","error_register","drive","axis"]}"#
);

pub const OPTIMISER_PROGRESS_SCHEMA: &str = concat!(
    r#"{"title":"pkmctl.OptimiserProgress","description":"Best point so far of a running optimisation","type":"object","properties":{"#,
    r#""timestamp":"#,
    time_schema!("When progress was reported"),
    r#","phase":{"type":"string","description":"global or local"}"#,
    r#","iteration":{"type":"integer","minimum":0}"#,
    r#","evaluations":{"type":"integer","minimum":0,"description":"Cost evaluations so far"}"#,
    r#","best_cost":{"type":["number","null"],"description":"Best cost so far"}"#,
    r#","best_terms":"#,
    cost_terms_schema!("Terms of the best cost"),
    r#","best_x":"#,
    numbers!("Best decision variables so far"),
    r#","elapsed_s":{"type":"number","description":"Time since the optimisation started (s)"}"#,
    r#"},"required":["timestamp","phase","iteration","evaluations","best_cost","best_terms","best_x","elapsed_s"]}"#
);

pub const EXECUTION_SCHEMA: &str = concat!(
    r#"{"title":"pkmctl.Execution","description":"Start or end marker of the execution of a plan","type":"object","properties":{"#,
    r#""timestamp":"#,
    time_schema!("When the marker was logged"),
    r#","plan_id":{"type":"string","description":"Plan executed"}"#,
    r#","event":{"type":"string","enum":["start","end"]}"#,
    r#","start":"#,
    time_schema!("When motion started"),
    r#","end":"#,
    time_schema!("When motion ended (equal to start in a start marker)"),
    r#","outcome":{"type":"string","description":"completed, stopped, faulted or e-stopped; empty at start"}"#,
    r#"},"required":["timestamp","plan_id","event","start","end","outcome"]}"#
);
