//! CiA 402 drive profile: controlword commands, statusword decoding, a master-side
//! helper that walks a drive to a target state, a drive-side state machine for the
//! simulator, and the modes of operation (with EPOS2's negative modes).
//!
//! Source: CiA 402-2 §8.4.1 (figure 21, the device control state machine; tables of
//! controlword commands and statusword states), summarised in CANOPEN.md.

use std::fmt;

/// Controlword bits and commands (0x6040).
pub mod controlword {
    pub const SWITCH_ON: u16 = 1 << 0;
    pub const ENABLE_VOLTAGE: u16 = 1 << 1;
    /// Active low: 0 requests a quick stop.
    pub const QUICK_STOP: u16 = 1 << 2;
    pub const ENABLE_OPERATION: u16 = 1 << 3;
    /// Operation-mode-specific bits 4-6.
    pub const MODE_BITS: u16 = 0x0070;
    pub const FAULT_RESET: u16 = 1 << 7;
    pub const HALT: u16 = 1 << 8;

    pub const SHUTDOWN: u16 = 0x0006;
    pub const SWITCH_ON_CMD: u16 = 0x0007;
    pub const ENABLE_OPERATION_CMD: u16 = 0x000F;
    pub const DISABLE_VOLTAGE: u16 = 0x0000;
    pub const QUICK_STOP_CMD: u16 = 0x0002;
    pub const DISABLE_OPERATION: u16 = 0x0007;
    /// Fault reset: acts on the rising edge of bit 7, so send 0x0000 first.
    pub const FAULT_RESET_CMD: u16 = 0x0080;
    /// IPM: enable operation + bit 4 "enable IP mode" (EPOS2 IPM application note).
    pub const IPM_START: u16 = 0x001F;
    /// Homing: enable operation + bit 4 "homing operation start".
    pub const HOMING_START: u16 = 0x001F;
    /// Profile position: enable operation + bit 4 "new set-point" + bit 5 "change immediately".
    pub const PPM_NEW_SETPOINT_IMMEDIATE: u16 = 0x003F;
    /// Profile velocity: enable operation with halt (EPOS2: stop with the profile deceleration).
    pub const PV_HALT: u16 = 0x010F;
}

/// The device control commands (CiA 402-2 table "command coding").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Command {
    Shutdown,
    SwitchOn,
    EnableOperation,
    DisableVoltage,
    QuickStop,
    DisableOperation,
    FaultReset,
}

impl Command {
    pub fn controlword(self) -> u16 {
        use controlword::*;
        match self {
            Command::Shutdown => SHUTDOWN,
            Command::SwitchOn => SWITCH_ON_CMD,
            Command::EnableOperation => ENABLE_OPERATION_CMD,
            Command::DisableVoltage => DISABLE_VOLTAGE,
            Command::QuickStop => QUICK_STOP_CMD,
            Command::DisableOperation => DISABLE_OPERATION,
            Command::FaultReset => FAULT_RESET_CMD,
        }
    }
}

/// `cw` with the mode-specific bits 4-6 replaced by `bits` (0..=7).
pub fn with_mode_bits(cw: u16, bits: u8) -> u16 {
    (cw & !controlword::MODE_BITS) | ((u16::from(bits) & 0x7) << 4)
}

/// `cw` with the halt bit 8 set or cleared.
pub fn with_halt(cw: u16, halt: bool) -> u16 {
    if halt {
        cw | controlword::HALT
    } else {
        cw & !controlword::HALT
    }
}

/// The states of the CiA 402 device control state machine.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum State {
    NotReadyToSwitchOn,
    SwitchOnDisabled,
    ReadyToSwitchOn,
    SwitchedOn,
    OperationEnabled,
    QuickStopActive,
    FaultReactionActive,
    Fault,
}

/// A statusword that matches no state pattern.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("statusword 0x{0:04X} matches no CiA 402 state")]
pub struct UnknownStatusword(pub u16);

impl State {
    /// (mask, value) of the state in the statusword (CANOPEN.md, CiA 402-2 table 30).
    pub fn pattern(self) -> (u16, u16) {
        match self {
            State::NotReadyToSwitchOn => (0x4F, 0x00),
            State::SwitchOnDisabled => (0x4F, 0x40),
            State::ReadyToSwitchOn => (0x6F, 0x21),
            State::SwitchedOn => (0x6F, 0x23),
            State::OperationEnabled => (0x6F, 0x27),
            State::QuickStopActive => (0x6F, 0x07),
            State::FaultReactionActive => (0x4F, 0x0F),
            State::Fault => (0x4F, 0x08),
        }
    }

    pub const ALL: [State; 8] = [
        State::NotReadyToSwitchOn,
        State::SwitchOnDisabled,
        State::ReadyToSwitchOn,
        State::SwitchedOn,
        State::OperationEnabled,
        State::QuickStopActive,
        State::FaultReactionActive,
        State::Fault,
    ];

    pub fn from_statusword(sw: u16) -> Result<State, UnknownStatusword> {
        State::ALL
            .into_iter()
            .find(|s| {
                let (mask, value) = s.pattern();
                sw & mask == value
            })
            .ok_or(UnknownStatusword(sw))
    }

    pub fn name(self) -> &'static str {
        match self {
            State::NotReadyToSwitchOn => "not ready to switch on",
            State::SwitchOnDisabled => "switch on disabled",
            State::ReadyToSwitchOn => "ready to switch on",
            State::SwitchedOn => "switched on",
            State::OperationEnabled => "operation enabled",
            State::QuickStopActive => "quick stop active",
            State::FaultReactionActive => "fault reaction active",
            State::Fault => "fault",
        }
    }
}

impl fmt::Display for State {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The statusword 0x6041 with its bits named.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Statusword(pub u16);

impl Statusword {
    pub fn state(self) -> Result<State, UnknownStatusword> {
        State::from_statusword(self.0)
    }
    fn bit(self, n: u8) -> bool {
        self.0 & (1 << n) != 0
    }
    pub fn voltage_enabled(self) -> bool {
        self.bit(4)
    }
    /// Bit 5 (active low: false while a quick stop is active).
    pub fn quick_stop(self) -> bool {
        self.bit(5)
    }
    pub fn warning(self) -> bool {
        self.bit(7)
    }
    pub fn remote(self) -> bool {
        self.bit(9)
    }
    pub fn target_reached(self) -> bool {
        self.bit(10)
    }
    pub fn internal_limit_active(self) -> bool {
        self.bit(11)
    }
    /// Bit 12, mode specific.
    pub fn mode_bit_12(self) -> bool {
        self.bit(12)
    }
    /// Bit 13, mode specific.
    pub fn mode_bit_13(self) -> bool {
        self.bit(13)
    }
    /// IPM: bit 12 "IP mode active".
    pub fn ip_mode_active(self) -> bool {
        self.bit(12)
    }
    /// Homing: bit 12 "homing attained".
    pub fn homing_attained(self) -> bool {
        self.bit(12)
    }
    /// Homing: bit 13 "homing error".
    pub fn homing_error(self) -> bool {
        self.bit(13)
    }
    /// Profile position: bit 12 "set-point acknowledge".
    pub fn setpoint_acknowledge(self) -> bool {
        self.bit(12)
    }
    /// Profile position / CSP: bit 13 "following error".
    pub fn following_error(self) -> bool {
        self.bit(13)
    }
}

/// States the master can ask a drive to reach.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Target {
    SwitchOnDisabled,
    ReadyToSwitchOn,
    SwitchedOn,
    OperationEnabled,
}

impl Target {
    pub fn state(self) -> State {
        match self {
            Target::SwitchOnDisabled => State::SwitchOnDisabled,
            Target::ReadyToSwitchOn => State::ReadyToSwitchOn,
            Target::SwitchedOn => State::SwitchedOn,
            Target::OperationEnabled => State::OperationEnabled,
        }
    }
}

/// What the master should do next.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Step {
    /// Write this controlword, then wait for the statusword to change.
    Send(u16),
    /// The drive moves on by itself (not ready to switch on, fault reaction active).
    Wait,
    /// The drive is in the target state.
    Reached,
}

/// The next controlword to bring a drive from `current` to `target`, one transition
/// at a time. `last_controlword` is the last one sent: fault reset needs a rising edge
/// of bit 7, so from Fault this yields 0x0000, then 0x0080 (and again after a failed
/// reset). From quick stop active, the way back is via switch on disabled.
pub fn next_step(current: State, target: Target, last_controlword: u16) -> Step {
    use controlword::*;
    if current == target.state() {
        return Step::Reached;
    }
    let send = match current {
        State::NotReadyToSwitchOn | State::FaultReactionActive => return Step::Wait,
        State::Fault => {
            if last_controlword == DISABLE_VOLTAGE {
                FAULT_RESET_CMD
            } else {
                DISABLE_VOLTAGE
            }
        }
        State::QuickStopActive => DISABLE_VOLTAGE,
        State::SwitchOnDisabled => SHUTDOWN,
        State::ReadyToSwitchOn => match target {
            Target::SwitchOnDisabled => DISABLE_VOLTAGE,
            _ => SWITCH_ON_CMD,
        },
        State::SwitchedOn => match target {
            Target::SwitchOnDisabled => DISABLE_VOLTAGE,
            Target::ReadyToSwitchOn => SHUTDOWN,
            _ => ENABLE_OPERATION_CMD,
        },
        State::OperationEnabled => match target {
            Target::SwitchOnDisabled => DISABLE_VOLTAGE,
            Target::ReadyToSwitchOn => SHUTDOWN,
            _ => DISABLE_OPERATION,
        },
    };
    Step::Send(send)
}

/// The command a controlword encodes (CiA 402-2 table "command coding"; bit 7 handled
/// separately as the fault-reset edge).
fn decode_command(cw: u16) -> Command {
    use controlword::*;
    if cw & ENABLE_VOLTAGE == 0 {
        Command::DisableVoltage
    } else if cw & QUICK_STOP == 0 {
        Command::QuickStop
    } else if cw & SWITCH_ON == 0 {
        Command::Shutdown
    } else if cw & ENABLE_OPERATION == 0 {
        Command::SwitchOn
    } else {
        Command::EnableOperation
    }
}

/// The effect of one controlword on a [`DriveStateMachine`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Applied {
    pub from: State,
    pub to: State,
    /// Controlword bits that went from 0 to 1 (e.g. bit 4 to start IPM or homing).
    pub rising: u16,
}

/// The drive side of the CiA 402 state machine, for simulated drives.
///
/// Quick stop follows quick stop option code 2 (EPOS2 default: decelerate with the
/// quick stop ramp, then switch on disabled): from quick stop active the simulator
/// calls [`quick_stop_complete`](Self::quick_stop_complete) when the axis has stopped;
/// transition 16 (back to operation enabled) is not offered.
#[derive(Clone, Debug)]
pub struct DriveStateMachine {
    state: State,
    last_controlword: u16,
}

impl Default for DriveStateMachine {
    fn default() -> Self {
        DriveStateMachine::new()
    }
}

impl DriveStateMachine {
    /// A drive just powered: not ready to switch on.
    pub fn new() -> DriveStateMachine {
        DriveStateMachine {
            state: State::NotReadyToSwitchOn,
            last_controlword: 0,
        }
    }

    pub fn state(&self) -> State {
        self.state
    }

    pub fn last_controlword(&self) -> u16 {
        self.last_controlword
    }

    /// Transition 1: initialisation done, now switch on disabled.
    pub fn init_complete(&mut self) {
        if self.state == State::NotReadyToSwitchOn {
            self.state = State::SwitchOnDisabled;
        }
    }

    /// Transition 13: a fault occurred; fault reaction active (unless already faulted).
    pub fn fault(&mut self) {
        if !matches!(self.state, State::Fault | State::FaultReactionActive) {
            self.state = State::FaultReactionActive;
        }
    }

    /// Transition 14: the fault reaction is over; fault.
    pub fn fault_reaction_complete(&mut self) {
        if self.state == State::FaultReactionActive {
            self.state = State::Fault;
        }
    }

    /// Transition 12: the quick stop ramp has ended; switch on disabled.
    pub fn quick_stop_complete(&mut self) {
        if self.state == State::QuickStopActive {
            self.state = State::SwitchOnDisabled;
        }
    }

    /// Whether the power stage drives the motor (operation enabled or quick stopping).
    pub fn is_power_enabled(&self) -> bool {
        matches!(
            self.state,
            State::OperationEnabled | State::QuickStopActive | State::FaultReactionActive
        )
    }

    /// Applies a controlword written to 0x6040.
    pub fn apply_controlword(&mut self, cw: u16) -> Applied {
        let from = self.state;
        let rising = cw & !self.last_controlword;
        self.last_controlword = cw;
        let fault_reset_edge = rising & controlword::FAULT_RESET != 0;
        let cmd = decode_command(cw);
        self.state = match (from, cmd) {
            (State::Fault, _) if fault_reset_edge => State::SwitchOnDisabled, // 15
            (State::Fault | State::FaultReactionActive | State::NotReadyToSwitchOn, _) => from,
            (_, _) if cw & controlword::FAULT_RESET != 0 => from,
            (State::SwitchOnDisabled, Command::Shutdown) => State::ReadyToSwitchOn, // 2
            (State::ReadyToSwitchOn, Command::SwitchOn) => State::SwitchedOn,       // 3
            (State::ReadyToSwitchOn, Command::EnableOperation) => State::OperationEnabled, // 3+4
            (State::ReadyToSwitchOn, Command::DisableVoltage | Command::QuickStop) => {
                State::SwitchOnDisabled // 7
            }
            (State::SwitchedOn, Command::EnableOperation) => State::OperationEnabled, // 4
            (State::SwitchedOn, Command::Shutdown) => State::ReadyToSwitchOn,         // 6
            (State::SwitchedOn, Command::DisableVoltage | Command::QuickStop) => {
                State::SwitchOnDisabled // 10
            }
            (State::OperationEnabled, Command::SwitchOn) => State::SwitchedOn, // 5
            (State::OperationEnabled, Command::Shutdown) => State::ReadyToSwitchOn, // 8
            (State::OperationEnabled, Command::DisableVoltage) => State::SwitchOnDisabled, // 9
            (State::OperationEnabled, Command::QuickStop) => State::QuickStopActive, // 11
            (State::QuickStopActive, Command::DisableVoltage) => State::SwitchOnDisabled, // 12
            (s, _) => s,
        };
        Applied {
            from,
            to: self.state,
            rising,
        }
    }

    /// The statusword: the state pattern, plus `extra` bits owned by the simulator
    /// (voltage enabled, warning, remote, target reached, bits 12/13, ...). Extra bits
    /// that would change the state pattern (0-3, 5, 6) are ignored.
    pub fn statusword(&self, extra: u16) -> u16 {
        let (_, value) = self.state.pattern();
        (extra & !0x006F) | value
    }
}

/// Modes of operation 0x6060 / display 0x6061 (i8), CiA 402 and EPOS2 specific.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Mode {
    ProfilePosition,
    ProfileVelocity,
    ProfileTorque,
    Homing,
    InterpolatedPosition,
    CyclicSyncPosition,
    CyclicSyncVelocity,
    CyclicSyncTorque,
    /// EPOS2 -1
    Position,
    /// EPOS2 -2
    Velocity,
    /// EPOS2 -3
    Current,
    /// EPOS2 -5
    MasterEncoder,
    /// EPOS2 -6
    StepDirection,
}

/// A 0x6061 value that names no known mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("unknown mode of operation {0}")]
pub struct UnknownMode(pub i8);

impl Mode {
    pub fn value(self) -> i8 {
        match self {
            Mode::ProfilePosition => 1,
            Mode::ProfileVelocity => 3,
            Mode::ProfileTorque => 4,
            Mode::Homing => 6,
            Mode::InterpolatedPosition => 7,
            Mode::CyclicSyncPosition => 8,
            Mode::CyclicSyncVelocity => 9,
            Mode::CyclicSyncTorque => 10,
            Mode::Position => -1,
            Mode::Velocity => -2,
            Mode::Current => -3,
            Mode::MasterEncoder => -5,
            Mode::StepDirection => -6,
        }
    }

    pub fn from_value(v: i8) -> Result<Mode, UnknownMode> {
        Ok(match v {
            1 => Mode::ProfilePosition,
            3 => Mode::ProfileVelocity,
            4 => Mode::ProfileTorque,
            6 => Mode::Homing,
            7 => Mode::InterpolatedPosition,
            8 => Mode::CyclicSyncPosition,
            9 => Mode::CyclicSyncVelocity,
            10 => Mode::CyclicSyncTorque,
            -1 => Mode::Position,
            -2 => Mode::Velocity,
            -3 => Mode::Current,
            -5 => Mode::MasterEncoder,
            -6 => Mode::StepDirection,
            _ => return Err(UnknownMode(v)),
        })
    }

    /// The SDO bytes of 0x6060 for this mode.
    pub fn to_bytes(self) -> [u8; 1] {
        self.value().to_le_bytes()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // Golden: CANOPEN.md "Commands" (CiA 402-2 command coding).
    #[test]
    fn commands_encode_per_cia402() {
        assert_eq!(Command::Shutdown.controlword(), 0x0006);
        assert_eq!(Command::SwitchOn.controlword(), 0x0007);
        assert_eq!(Command::EnableOperation.controlword(), 0x000F);
        assert_eq!(Command::DisableVoltage.controlword(), 0x0000);
        assert_eq!(Command::QuickStop.controlword(), 0x0002);
        assert_eq!(Command::DisableOperation.controlword(), 0x0007);
        assert_eq!(Command::FaultReset.controlword(), 0x0080);
    }

    #[test]
    fn mode_bits_and_halt_compose_ipm_start_and_pv_halt() {
        // EPOS2 IPM application note: 0x001F starts IPM; CANOPEN.md: 0x010F halts PV
        assert_eq!(with_mode_bits(0x000F, 0b001), controlword::IPM_START);
        assert_eq!(with_mode_bits(0x007F, 0), 0x000F);
        assert_eq!(with_halt(0x000F, true), controlword::PV_HALT);
        assert_eq!(with_halt(0x010F, false), 0x000F);
    }

    // Golden statuswords: typical EPOS2 values (EPOS2 Firmware Specification, 0x6041);
    // EPOS2 sets bit 8 (offset current measured) and bit 9 (remote).
    #[test]
    fn statusword_decodes_states_per_cia402_table() {
        let cases = [
            (0x0000, State::NotReadyToSwitchOn),
            (0x0140, State::SwitchOnDisabled),
            (0x0121, State::ReadyToSwitchOn),
            (0x0123, State::SwitchedOn),
            (0x0137, State::OperationEnabled),
            (0x0537, State::OperationEnabled),
            (0x0117, State::QuickStopActive),
            (0x011F, State::FaultReactionActive),
            (0x0108, State::Fault),
        ];
        for (sw, state) in cases {
            assert_eq!(State::from_statusword(sw), Ok(state), "0x{sw:04X}");
        }
        // quick stop bit (5) set while bits 0-2 set = enabled/ready, not quick stop
        assert_eq!(State::from_statusword(0x0007), Ok(State::QuickStopActive));
        assert_eq!(
            State::from_statusword(0x0001),
            Err(UnknownStatusword(0x0001))
        );
    }

    #[test]
    fn statusword_bits_by_mode() {
        let sw = Statusword(0x1637);
        assert!(sw.target_reached());
        assert!(sw.ip_mode_active());
        assert!(sw.remote());
        assert!(!sw.homing_error());
        let homing_failed = Statusword(0x2437);
        assert!(homing_failed.homing_error() && !homing_failed.homing_attained());
        assert!(!Statusword(0x0017).quick_stop());
    }

    #[test]
    fn master_walks_switch_on_disabled_to_operation_enabled() {
        assert_eq!(
            next_step(State::SwitchOnDisabled, Target::OperationEnabled, 0),
            Step::Send(0x0006)
        );
        assert_eq!(
            next_step(State::ReadyToSwitchOn, Target::OperationEnabled, 6),
            Step::Send(0x0007)
        );
        assert_eq!(
            next_step(State::SwitchedOn, Target::OperationEnabled, 7),
            Step::Send(0x000F)
        );
        assert_eq!(
            next_step(State::OperationEnabled, Target::OperationEnabled, 0xF),
            Step::Reached
        );
    }

    #[test]
    fn master_resets_fault_with_0000_then_0080_rising_edge() {
        assert_eq!(
            next_step(State::Fault, Target::OperationEnabled, 0x001F),
            Step::Send(0x0000)
        );
        assert_eq!(
            next_step(State::Fault, Target::OperationEnabled, 0x0000),
            Step::Send(0x0080)
        );
        // reset did not clear the fault: a fresh edge
        assert_eq!(
            next_step(State::Fault, Target::OperationEnabled, 0x0080),
            Step::Send(0x0000)
        );
        assert_eq!(
            next_step(State::FaultReactionActive, Target::SwitchOnDisabled, 0),
            Step::Wait
        );
        assert_eq!(
            next_step(State::NotReadyToSwitchOn, Target::SwitchOnDisabled, 0),
            Step::Wait
        );
    }

    #[test]
    fn master_walks_down_and_out_of_quick_stop() {
        assert_eq!(
            next_step(State::OperationEnabled, Target::SwitchedOn, 0xF),
            Step::Send(0x0007)
        );
        assert_eq!(
            next_step(State::OperationEnabled, Target::ReadyToSwitchOn, 0xF),
            Step::Send(0x0006)
        );
        assert_eq!(
            next_step(State::OperationEnabled, Target::SwitchOnDisabled, 0xF),
            Step::Send(0x0000)
        );
        assert_eq!(
            next_step(State::SwitchedOn, Target::ReadyToSwitchOn, 7),
            Step::Send(0x0006)
        );
        assert_eq!(
            next_step(State::QuickStopActive, Target::OperationEnabled, 2),
            Step::Send(0x0000)
        );
    }

    /// Drives the master helper against the drive state machine until the target.
    fn converge(drive: &mut DriveStateMachine, target: Target) -> Vec<u16> {
        let mut sent = Vec::new();
        for _ in 0..10 {
            let state = State::from_statusword(drive.statusword(0)).unwrap();
            match next_step(state, target, drive.last_controlword()) {
                Step::Reached => return sent,
                Step::Wait => panic!("waiting in {state}"),
                Step::Send(cw) => {
                    sent.push(cw);
                    drive.apply_controlword(cw);
                }
            }
        }
        panic!("no convergence: {sent:04X?}")
    }

    #[test]
    fn master_and_drive_converge_from_fault_to_operation_enabled() {
        let mut d = DriveStateMachine::new();
        d.init_complete();
        assert_eq!(
            converge(&mut d, Target::OperationEnabled),
            vec![0x0006, 0x0007, 0x000F]
        );
        d.fault();
        assert_eq!(d.state(), State::FaultReactionActive);
        d.apply_controlword(0x0080); // ignored while reacting
        d.fault_reaction_complete();
        assert_eq!(d.state(), State::Fault);
        // last controlword was 0x0080 (bit 7 high): needs 0x0000 then the edge
        assert_eq!(
            converge(&mut d, Target::OperationEnabled),
            vec![0x0000, 0x0080, 0x0006, 0x0007, 0x000F]
        );
    }

    #[test]
    fn drive_fault_reset_needs_rising_edge() {
        let mut d = DriveStateMachine::new();
        d.init_complete();
        d.fault();
        d.fault_reaction_complete();
        d.apply_controlword(0x0080);
        assert_eq!(d.state(), State::SwitchOnDisabled, "0 -> 0x80 is an edge");
        d.fault();
        d.fault_reaction_complete();
        d.apply_controlword(0x0080);
        assert_eq!(d.state(), State::Fault, "bit 7 held high is no edge");
    }

    #[test]
    fn drive_transitions_per_cia402_figure() {
        let mut d = DriveStateMachine::new();
        assert_eq!(d.apply_controlword(0x0006).to, State::NotReadyToSwitchOn);
        d.init_complete();
        assert_eq!(
            d.apply_controlword(0x000F).to,
            State::SwitchOnDisabled,
            "no jump from 2"
        );
        assert_eq!(d.apply_controlword(0x0006).to, State::ReadyToSwitchOn); // 2
        assert_eq!(d.apply_controlword(0x000F).to, State::OperationEnabled); // 3+4
        assert_eq!(d.apply_controlword(0x0007).to, State::SwitchedOn); // 5
        assert_eq!(d.apply_controlword(0x000F).to, State::OperationEnabled); // 4
        assert_eq!(d.apply_controlword(0x0006).to, State::ReadyToSwitchOn); // 8
        d.apply_controlword(0x000F);
        assert_eq!(d.apply_controlword(0x0000).to, State::SwitchOnDisabled); // 9
        d.apply_controlword(0x0006);
        d.apply_controlword(0x0007);
        assert_eq!(d.apply_controlword(0x0002).to, State::SwitchOnDisabled); // 10
    }

    #[test]
    fn drive_quick_stop_active_then_switch_on_disabled() {
        let mut d = DriveStateMachine::new();
        d.init_complete();
        d.apply_controlword(0x0006);
        d.apply_controlword(0x000F);
        let a = d.apply_controlword(0x000B); // quick stop bit low, others high
        assert_eq!(
            (a.from, a.to),
            (State::OperationEnabled, State::QuickStopActive)
        ); // 11
        assert_eq!(
            State::from_statusword(d.statusword(0)),
            Ok(State::QuickStopActive)
        );
        assert!(d.is_power_enabled());
        d.apply_controlword(0x000F);
        assert_eq!(
            d.state(),
            State::QuickStopActive,
            "no transition 16 with option code 2"
        );
        d.quick_stop_complete();
        assert_eq!(d.state(), State::SwitchOnDisabled); // 12
        assert!(!d.is_power_enabled());
    }

    #[test]
    fn drive_reports_rising_mode_bits_for_ipm_start() {
        let mut d = DriveStateMachine::new();
        d.init_complete();
        d.apply_controlword(0x0006);
        d.apply_controlword(0x000F);
        let a = d.apply_controlword(controlword::IPM_START);
        assert_eq!(a.rising, 0x0010);
        assert_eq!(a.to, State::OperationEnabled);
        assert_eq!(d.apply_controlword(controlword::IPM_START).rising, 0);
    }

    #[test]
    fn drive_statusword_keeps_state_pattern_over_extra_bits() {
        let mut d = DriveStateMachine::new();
        d.init_complete();
        // extras try to set bits 0-3: ignored
        assert_eq!(d.statusword(0x040F | 0x0100), 0x0540);
        d.apply_controlword(0x0006);
        assert_eq!(d.statusword(0x0110), 0x0131);
    }

    #[test]
    fn modes_round_trip_including_epos2_negative_modes() {
        for v in [1i8, 3, 4, 6, 7, 8, 9, 10, -1, -2, -3, -5, -6] {
            assert_eq!(Mode::from_value(v).unwrap().value(), v);
        }
        assert_eq!(Mode::InterpolatedPosition.to_bytes(), [0x07]);
        assert_eq!(Mode::Current.to_bytes(), [0xFD]);
        assert_eq!(Mode::from_value(-4), Err(UnknownMode(-4)));
        assert_eq!(Mode::from_value(2), Err(UnknownMode(2)));
    }
}
