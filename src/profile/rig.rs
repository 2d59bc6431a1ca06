//! The rig profile: geometry, inertias, friction, limits, motors, bus and drives.

use super::{ConfigError, Invalid, finite, in_range, invalid, non_negative, positive};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The profile's checks after parsing.
mod validate;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Profile {
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub geometry: Geometry,
    pub inertia: Inertia,
    pub friction: Friction,
    pub transmission: Transmission,
    pub cost: CostWeights,
    pub limits: Limits,
    pub motor: Motor,
    pub bus: Bus,
    pub axis: Vec<Axis>,
    #[serde(default)]
    pub sim: SimSettings,
}

/// Section 5 of the paper and MODEL.md's conventions. Angles in rad, lengths in m.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Geometry {
    /// a: distance from O to each guide.
    pub base_distance_m: f64,
    /// h: distance from the platform centre D to each C_i.
    pub platform_radius_m: f64,
    /// l1 = |A_i B_i|.
    pub link1_m: f64,
    /// l2 = |B_i C_i|.
    pub link2_m: f64,
    /// lambda_i: guide i passes through a e(lambda_i).
    pub lambda_rad: [f64; 3],
    /// gamma_i: direction of guide i.
    pub gamma_rad: [f64; 3],
    /// eta_i: angle of C_i on the platform relative to alpha (MODEL.md: lambda_i + pi).
    pub eta_rad: [f64; 3],
    /// m_i: +1 or -1, the root of eq. 1.
    pub working_mode: [i8; 3],
    /// [delta_min, delta_max] of every guide.
    pub stroke_m: [f64; 2],
    /// Where a locked prismatic axis stands.
    pub locked_delta_m: [f64; 3],
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InertiaReference {
    /// Table 3's I1, I2 are about the mass centre (MODEL.md): I_P = I + m s^2.
    CentreOfMass,
    /// I1, I2 are already about the pivot.
    Pivot,
}

/// Table 3 of the paper.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Inertia {
    pub link1_mass_kg: f64,
    pub link1_inertia_kg_m2: f64,
    /// s1: pivot A_i to the mass centre of link 1.
    pub link1_com_m: f64,
    pub link2_mass_kg: f64,
    pub link2_inertia_kg_m2: f64,
    /// s2: pivot B_i to the mass centre of link 2.
    pub link2_com_m: f64,
    pub inertia_reference: InertiaReference,
    /// m0: carriage and motor at A_i, a point mass on an unlocked axis.
    pub carriage_mass_kg: f64,
    /// I0 of Table 3 (the carriage does not rotate; kept for completeness).
    pub carriage_inertia_kg_m2: f64,
    pub end_effector_mass_kg: f64,
    pub end_effector_inertia_kg_m2: f64,
    /// Rotor (and gearhead input) inertia of each motor about its shaft; the model reflects
    /// it through the gear (and the screw lead). 0 (the paper's model) if absent.
    #[serde(default)]
    pub motor_rotor_inertia_kg_m2: f64,
}

/// Eq. 21: viscous sliding friction on each unlocked guide.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Friction {
    pub prismatic_viscous_n_s_per_m: f64,
    /// Viscous friction at each revolute joint (after the gear), N.m per rad/s; 0 if absent.
    #[serde(default)]
    pub revolute_viscous_nm_s_per_rad: f64,
    /// Coulomb friction at each revolute joint (after the gear), N.m; 0 if absent.
    #[serde(default)]
    pub revolute_coulomb_nm: f64,
}

/// `[sim.plant]`: the simulated manipulator's own values of any key of `[inertia]` and
/// `[friction]`, where the plant the drives move differs from the planning profile.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantOverrides {
    pub link1_mass_kg: Option<f64>,
    pub link1_inertia_kg_m2: Option<f64>,
    pub link1_com_m: Option<f64>,
    pub link2_mass_kg: Option<f64>,
    pub link2_inertia_kg_m2: Option<f64>,
    pub link2_com_m: Option<f64>,
    pub carriage_mass_kg: Option<f64>,
    pub carriage_inertia_kg_m2: Option<f64>,
    pub end_effector_mass_kg: Option<f64>,
    pub end_effector_inertia_kg_m2: Option<f64>,
    pub motor_rotor_inertia_kg_m2: Option<f64>,
    pub prismatic_viscous_n_s_per_m: Option<f64>,
    pub revolute_viscous_nm_s_per_rad: Option<f64>,
    pub revolute_coulomb_nm: Option<f64>,
}

impl PlantOverrides {
    fn apply(&self, n: &mut Inertia, f: &mut Friction) {
        let set = |dst: &mut f64, v: Option<f64>| {
            if let Some(v) = v {
                *dst = v;
            }
        };
        set(&mut n.link1_mass_kg, self.link1_mass_kg);
        set(&mut n.link1_inertia_kg_m2, self.link1_inertia_kg_m2);
        set(&mut n.link1_com_m, self.link1_com_m);
        set(&mut n.link2_mass_kg, self.link2_mass_kg);
        set(&mut n.link2_inertia_kg_m2, self.link2_inertia_kg_m2);
        set(&mut n.link2_com_m, self.link2_com_m);
        set(&mut n.carriage_mass_kg, self.carriage_mass_kg);
        set(&mut n.carriage_inertia_kg_m2, self.carriage_inertia_kg_m2);
        set(&mut n.end_effector_mass_kg, self.end_effector_mass_kg);
        set(
            &mut n.end_effector_inertia_kg_m2,
            self.end_effector_inertia_kg_m2,
        );
        set(
            &mut n.motor_rotor_inertia_kg_m2,
            self.motor_rotor_inertia_kg_m2,
        );
        set(
            &mut f.prismatic_viscous_n_s_per_m,
            self.prismatic_viscous_n_s_per_m,
        );
        set(
            &mut f.revolute_viscous_nm_s_per_rad,
            self.revolute_viscous_nm_s_per_rad,
        );
        set(&mut f.revolute_coulomb_nm, self.revolute_coulomb_nm);
    }
}

/// Eq. 22: ball-screw lead turning guide forces into motor torques.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Transmission {
    pub screw_lead_m: f64,
}

impl Transmission {
    /// Eq. 22: the guide's axial force (N) a prismatic motor's torque (N.m) pushes with.
    pub fn axial_force_n(&self, tau_nm: f64) -> f64 {
        tau_nm * std::f64::consts::TAU / self.screw_lead_m
    }
}

/// Eq. 26/31: weights and normalisers of the cost.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CostWeights {
    pub w_torque: f64,
    pub w_kappa: f64,
    /// tau_max of the paper (normaliser, not a limit).
    pub torque_norm_nm: f64,
    /// kappa_max of the paper (normaliser, not a limit).
    pub kappa_norm: f64,
    /// Normaliser of the energy objective.
    #[serde(default = "default_energy_norm")]
    pub energy_norm_j: f64,
}

fn default_energy_norm() -> f64 {
    1.0
}

/// What a plan must respect before the rig moves.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Limits {
    /// The singularity limit: a plan whose kappa exceeds it is refused.
    pub kappa_limit: f64,
    /// Largest |tau| a plan may ask of a motor (after the gearhead).
    pub torque_limit_nm: f64,
    pub revolute_speed_limit_rad_s: f64,
    pub prismatic_speed_limit_m_s: f64,
    /// Following error that faults a drive, joint units.
    pub following_error_rad: f64,
    pub following_error_m: f64,
    /// Start pose of the plan and the rig must agree within these.
    pub start_tolerance_rad: f64,
    pub start_tolerance_m: f64,
    /// From a fault or e-stop to every axis stopped.
    pub reaction_time_s: f64,
    /// The fastest jog the console accepts: of one joint, and of the platform along x or y
    /// and about alpha. Slow enough to stop by hand within a reaction time.
    #[serde(default = "default_jog_revolute")]
    pub jog_revolute_rad_s: f64,
    #[serde(default = "default_jog_prismatic")]
    pub jog_prismatic_m_s: f64,
    #[serde(default = "default_jog_platform_speed")]
    pub jog_platform_m_s: f64,
    #[serde(default = "default_jog_platform_rate")]
    pub jog_platform_rad_s: f64,
    /// The peak joint speeds of the move to a plan's start (`start`): its duration is the
    /// shortest that keeps every revolute and every prismatic joint within these.
    #[serde(default = "default_approach_revolute")]
    pub approach_revolute_rad_s: f64,
    #[serde(default = "default_approach_prismatic")]
    pub approach_prismatic_m_s: f64,
    /// An execution is done only when every drive stands within these of the plan's last
    /// point (and its statusword says the trajectory ended).
    #[serde(default = "default_end_tolerance_rad")]
    pub end_tolerance_rad: f64,
    #[serde(default = "default_end_tolerance_m")]
    pub end_tolerance_m: f64,
    /// [min, max] of every arm angle, written to its drive as software position limits
    /// 0x607D; none: the arms may turn without limit (the drive's limits are disabled).
    #[serde(default)]
    pub revolute_range_rad: Option<[f64; 2]>,
    /// Maximum acceleration 0x60C5 of every motor, rpm/s at the motor. It also bounds the
    /// drive's quick stop, so it may not be below the rig's quick stop deceleration.
    #[serde(default = "default_motor_acceleration_limit")]
    pub motor_acceleration_limit_rpm_s: f64,
    /// The largest ratio of the streamed motion's peak torque (the model along the PVT
    /// splines the drives will follow) to the plan's that the rig executes; above it the
    /// execution is refused before anything moves.
    #[serde(default = "default_streamed_torque_ratio_limit")]
    pub streamed_torque_ratio_limit: f64,
}

fn default_streamed_torque_ratio_limit() -> f64 {
    1.05
}

fn default_end_tolerance_rad() -> f64 {
    0.01
}
fn default_end_tolerance_m() -> f64 {
    0.001
}
fn default_motor_acceleration_limit() -> f64 {
    50_000.0
}

fn default_jog_revolute() -> f64 {
    1.0
}
fn default_jog_prismatic() -> f64 {
    0.02
}
fn default_jog_platform_speed() -> f64 {
    0.02
}
fn default_jog_platform_rate() -> f64 {
    0.5
}
/// A few seconds to the paper line's start from home (the carriages travel up to 0.29 m).
fn default_approach_revolute() -> f64 {
    2.0
}
fn default_approach_prismatic() -> f64 {
    0.15
}

/// Maxon EC60 flat with GP52C 3.5:1 (Section 2 of the paper).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Motor {
    pub model: String,
    /// After the gearhead: 0.82 N.m.
    pub nominal_torque_nm: f64,
    /// After the gearhead: 1200 rpm.
    pub nominal_speed_rpm: f64,
    pub gear_ratio: f64,
    /// At the motor shaft (data sheet).
    pub torque_constant_nm_per_a: f64,
    /// Quadrature counts per motor revolution (4 x encoder pulses).
    pub encoder_qc_per_rev: u32,
    /// Continuous current limit of the drive (EPOS2 0x6410 sub1), A; none: the nominal
    /// current, nominal torque / gear ratio / torque constant.
    #[serde(default)]
    pub continuous_current_a: Option<f64>,
    /// Output (peak) current limit (EPOS2 0x6410 sub2), A, between the continuous limit and
    /// twice it (the EPOS2's range); none: twice the continuous limit.
    #[serde(default)]
    pub peak_current_a: Option<f64>,
    /// The drives' position-loop bandwidth as tuned, Hz (critically damped second order,
    /// velocity feed-forward from the position demand): the simulated drives run this loop,
    /// and the EPOS4 (CSP) preflight predicts the motion through it, since in CSP the
    /// drive's loop, not a spline, shapes the motion between the SYNC targets.
    #[serde(default = "default_position_loop_bandwidth_hz")]
    pub position_loop_bandwidth_hz: f64,
}

fn default_position_loop_bandwidth_hz() -> f64 {
    60.0
}

impl Motor {
    /// The continuous current limit, A (see [`Motor::continuous_current_a`]).
    pub fn continuous_current_limit_a(&self) -> f64 {
        self.continuous_current_a
            .unwrap_or(self.nominal_torque_nm / self.gear_ratio / self.torque_constant_nm_per_a)
    }

    /// The output (peak) current limit, A.
    pub fn peak_current_limit_a(&self) -> f64 {
        self.peak_current_a
            .unwrap_or(2.0 * self.continuous_current_limit_a())
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bus {
    /// `sim`, `socketcan:can0`, `slcan:/dev/ttyACM0`, `slcan+tcp:127.0.0.1:5000`.
    pub uri: String,
    pub bitrate_bps: u32,
    /// The console's own CANopen node id (its heartbeat producer).
    pub master_node_id: u8,
    pub heartbeat_period_ms: u16,
    /// Drives watch the master's heartbeat (0x1016) with this timeout, and we theirs.
    pub heartbeat_timeout_ms: u16,
    pub sdo_timeout_ms: u16,
    /// SYNC period (EPOS4 CSP) and PVT record spacing (EPOS2 IPM).
    pub sync_period_ms: u16,
    pub ipm_record_ms: u32,
    /// How long opening the bus may take to reach the adapter (the TCP connect of
    /// `slcan+tcp:`) before connect gives up naming this key.
    #[serde(default = "default_connect_timeout")]
    pub connect_timeout_ms: u32,
    /// During motion, a drive whose feedback TPDO has not answered this many SYNCs in a
    /// row stops the rig (stale feedback), long before its heartbeat is missed.
    #[serde(default = "default_feedback_timeout_syncs")]
    pub feedback_timeout_syncs: u16,
}

/// The longest `bus.connect_timeout_ms` (a minute: an adapter that takes longer is not there).
pub const MAX_CONNECT_TIMEOUT_MS: u32 = 60_000;

fn default_connect_timeout() -> u32 {
    2000
}

/// Five SYNC periods: 50 ms at the 10 ms SYNC, a third of the heartbeat timeout.
pub const DEFAULT_FEEDBACK_TIMEOUT_SYNCS: u16 = 5;
/// More would wait longer than a heartbeat timeout at any sensible SYNC period.
pub const MAX_FEEDBACK_TIMEOUT_SYNCS: u16 = 100;

fn default_feedback_timeout_syncs() -> u16 {
    DEFAULT_FEEDBACK_TIMEOUT_SYNCS
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AxisKind {
    Revolute,
    Prismatic,
}

/// The drive family of an axis (`drive = "epos2"` or `"epos4"`). The profile reads it
/// straight into the protocol's own type: `canopen::epos` is a leaf (no I/O, no profile),
/// and one type for the family keeps what an EPOS2 or EPOS4 does in one place.
pub use crate::canopen::epos::DriveFamily;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HoldMode {
    /// Enabled at its position (position control holds it).
    Enabled,
    /// Disabled (the ball screw holds it).
    Disabled,
}

/// One motor on the bus.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Axis {
    /// Joint name in the paper's words: theta1..theta3, delta1..delta3.
    pub name: String,
    pub kind: AxisKind,
    /// Chain 1..3.
    pub chain: u8,
    pub node_id: u8,
    pub drive: DriveFamily,
    /// +1 or -1: motor sense relative to the model's joint sense.
    pub direction: i8,
    /// CiA 402 homing method (0x6098), e.g. -3 current threshold positive.
    pub homing_method: i8,
    /// Joint position at the home (rad or m).
    pub home_position: f64,
    pub homing_current_ma: u16,
    pub homing_speed_rpm: u32,
    /// How a locked prismatic axis is held.
    #[serde(default = "default_hold")]
    pub locked_hold: HoldMode,
}

fn default_hold() -> HoldMode {
    HoldMode::Enabled
}

/// Simulated rig behaviour.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimSettings {
    /// Relative noise on the simulated current.
    pub current_noise: f64,
    /// Coulomb friction at each revolute joint, N.m (the model has none).
    pub revolute_friction_nm: f64,
    pub seed: u64,
    /// The simulated plant's own inertia and friction values (see [`PlantOverrides`]).
    pub plant: Option<PlantOverrides>,
}

impl Default for SimSettings {
    fn default() -> Self {
        SimSettings {
            current_noise: 0.01,
            revolute_friction_nm: 0.0,
            seed: 1,
            plant: None,
        }
    }
}

impl Profile {
    /// Load and validate a profile file.
    pub fn load(path: &Path) -> Result<Profile, ConfigError> {
        let src = super::read_file(path)?;
        Profile::parse(&src, path)
    }

    /// Parse and validate profile text; `file` names it in errors.
    pub fn parse(src: &str, file: &Path) -> Result<Profile, ConfigError> {
        super::parse_validated(src, file, Profile::validate)
    }

    /// The profile of the simulated plant: this one with `[sim.plant]`'s values (the planning
    /// profile itself where there is no such table).
    pub fn plant_profile(&self) -> Profile {
        let mut p = self.clone();
        if let Some(o) = &self.sim.plant {
            o.apply(&mut p.inertia, &mut p.friction);
        }
        p
    }

    /// The axis of a joint: revolute chain i (theta_i) or prismatic chain i (delta_i).
    pub fn axis(&self, kind: AxisKind, chain: u8) -> Option<&Axis> {
        self.axis
            .iter()
            .find(|a| a.kind == kind && a.chain == chain)
    }
}
