//! Object indices used by pkmctl (EPOS2 Firmware Specification; EPOS4 noted).
#![allow(missing_docs)]

pub const DEVICE_TYPE: u16 = 0x1000;
pub const ERROR_REGISTER: u16 = 0x1001;
pub const DEVICE_NAME: u16 = 0x1008;
pub const CONSUMER_HEARTBEAT_TIME: u16 = 0x1016;
pub const PRODUCER_HEARTBEAT_TIME: u16 = 0x1017;
/// Identity: sub1 vendor id, sub2 product code, sub3 revision, sub4 serial number.
pub const IDENTITY: u16 = 0x1018;
pub const HARDWARE_VERSION_EPOS2: u16 = 0x2003;
pub const HOME_CURRENT_THRESHOLD: u16 = 0x2080;
pub const HOME_POSITION: u16 = 0x2081;
pub const CURRENT_ACTUAL_AVERAGED: u16 = 0x2027;
pub const VELOCITY_ACTUAL_AVERAGED: u16 = 0x2028;
pub const FOLLOWING_ERROR_ACTUAL: u16 = 0x20F4;
/// EPOS2 IPM interpolation data record (u64, write-only, mappable).
pub const IPM_DATA_RECORD: u16 = 0x20C1;
/// EPOS2 IPM buffer: sub1 status, sub2 underflow warning level, sub3 overflow warning level.
pub const IPM_BUFFER_STATUS: u16 = 0x20C4;
pub const IPM_BUFFER_STATUS_SUB: u8 = 1;
pub const IPM_UNDERFLOW_LEVEL_SUB: u8 = 2;
pub const IPM_OVERFLOW_LEVEL_SUB: u8 = 3;
/// Encoder: sub1 pulses per turn (qc = 4 x pulses).
pub const ENCODER: u16 = 0x2210;
pub const ABORT_CONNECTION_OPTION: u16 = 0x6007;
pub const CONTROLWORD: u16 = 0x6040;
pub const STATUSWORD: u16 = 0x6041;
pub const QUICK_STOP_OPTION: u16 = 0x605A;
pub const MODES_OF_OPERATION: u16 = 0x6060;
pub const MODES_OF_OPERATION_DISPLAY: u16 = 0x6061;
pub const POSITION_ACTUAL: u16 = 0x6064;
pub const FOLLOWING_ERROR_WINDOW: u16 = 0x6065;
pub const VELOCITY_ACTUAL: u16 = 0x606C;
pub const TORQUE_ACTUAL_EPOS4: u16 = 0x6077;
pub const CURRENT_ACTUAL: u16 = 0x6078;
pub const TARGET_POSITION: u16 = 0x607A;
pub const HOME_OFFSET: u16 = 0x607C;
/// sub1 min, sub2 max position limit.
pub const SOFTWARE_POSITION_LIMIT: u16 = 0x607D;
pub const MAX_PROFILE_VELOCITY: u16 = 0x607F;
pub const PROFILE_ACCELERATION: u16 = 0x6083;
pub const PROFILE_DECELERATION: u16 = 0x6084;
pub const QUICK_STOP_DECELERATION: u16 = 0x6085;
pub const HOMING_METHOD: u16 = 0x6098;
/// sub1 speed for switch search, sub2 speed for zero search.
pub const HOMING_SPEEDS: u16 = 0x6099;
pub const HOMING_ACCELERATION: u16 = 0x609A;
/// IPM submode (EPOS2: -1 PVT only).
pub const INTERPOLATION_SUBMODE: u16 = 0x60C0;
/// Interpolation time period: sub1 value, sub2 index (-3 = ms).
pub const INTERPOLATION_TIME_PERIOD: u16 = 0x60C2;
/// IPM buffer configuration: sub1 max, sub2 actual size, sub4 used, sub5 record size, sub6 clear.
pub const INTERPOLATION_DATA_CONFIG: u16 = 0x60C4;
pub const IPM_USED_ENTRIES_SUB: u8 = 4;
pub const IPM_BUFFER_CLEAR_SUB: u8 = 6;
pub const MAX_ACCELERATION: u16 = 0x60C5;
pub const TARGET_VELOCITY: u16 = 0x60FF;
/// EPOS4: current actual values (sub1 averaged, sub2 actual; i32 mA).
pub const CURRENT_ACTUAL_EPOS4: u16 = 0x30D1;
/// EPOS2 motor data: sub1 continuous current limit, sub2 output current limit (u16 mA),
/// sub3 pole pairs, sub4 max speed in current mode, sub5 thermal time constant.
pub const MOTOR_DATA_EPOS2: u16 = 0x6410;
/// EPOS4 motor data: sub1 nominal current, sub2 output current limit (u32 mA), sub5
/// torque constant.
pub const MOTOR_DATA_EPOS4: u16 = 0x3001;
/// EPOS4 rated torque (mN.m at the motor), the unit of 0x6077.
pub const RATED_TORQUE_EPOS4: u16 = 0x6076;
/// EPOS4 velocity actual values (sub1 averaged, i32 rpm).
pub const VELOCITY_ACTUAL_AVERAGED_EPOS4: u16 = 0x30D3;
/// EPOS4 following error actual value (i32, qc).
pub const FOLLOWING_ERROR_ACTUAL_EPOS4: u16 = 0x60F4;
/// EPOS4 homing: home position (i32), home offset move distance (i32), current threshold.
pub const HOME_POSITION_EPOS4: u16 = 0x30B0;
pub const HOME_OFFSET_MOVE_DISTANCE_EPOS4: u16 = 0x30B1;
pub const HOME_CURRENT_THRESHOLD_EPOS4: u16 = 0x30B2;

/// 0x6007 value "quick stop" (stop when the master's heartbeat is lost).
pub const ABORT_CONNECTION_QUICK_STOP: i16 = 3;
/// 0x60C0 value for PVT (EPOS2).
pub const SUBMODE_PVT: i16 = -1;
