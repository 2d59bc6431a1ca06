//! The rig profile: geometry, inertias, friction, limits, motors, bus and drives.

use super::{ConfigError, Invalid, finite, in_range, invalid, non_negative, positive};
use serde::{Deserialize, Serialize};
use std::path::Path;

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

    fn validate(&self) -> Result<(), Invalid> {
        let g = &self.geometry;
        positive("geometry.base_distance_m", g.base_distance_m)?;
        positive("geometry.platform_radius_m", g.platform_radius_m)?;
        positive("geometry.link1_m", g.link1_m)?;
        positive("geometry.link2_m", g.link2_m)?;
        for i in 0..3 {
            finite(&format!("geometry.lambda_rad[{i}]"), g.lambda_rad[i])?;
            finite(&format!("geometry.gamma_rad[{i}]"), g.gamma_rad[i])?;
            finite(&format!("geometry.eta_rad[{i}]"), g.eta_rad[i])?;
            if g.working_mode[i] != 1 && g.working_mode[i] != -1 {
                return Err(invalid(
                    format!("geometry.working_mode[{i}]"),
                    format!("expected +1 or -1, got {}", g.working_mode[i]),
                ));
            }
        }
        finite("geometry.stroke_m[0]", g.stroke_m[0])?;
        finite("geometry.stroke_m[1]", g.stroke_m[1])?;
        if g.stroke_m[0] >= g.stroke_m[1] {
            return Err(invalid(
                "geometry.stroke_m",
                format!(
                    "expected [min, max] with min < max, got [{}, {}]",
                    g.stroke_m[0], g.stroke_m[1]
                ),
            ));
        }
        for i in 0..3 {
            in_range(
                &format!("geometry.locked_delta_m[{i}]"),
                g.locked_delta_m[i],
                g.stroke_m[0],
                g.stroke_m[1],
            )?;
        }
        dynamics_checks(&self.inertia, &self.friction, g, &|table, key| {
            format!("{table}.{key}")
        })?;
        if let Some(o) = &self.sim.plant {
            let (mut n, mut f) = (self.inertia.clone(), self.friction.clone());
            o.apply(&mut n, &mut f);
            dynamics_checks(&n, &f, g, &|_, key| format!("sim.plant.{key}"))?;
        }
        positive("transmission.screw_lead_m", self.transmission.screw_lead_m)?;
        let c = &self.cost;
        non_negative("cost.w_torque", c.w_torque)?;
        non_negative("cost.w_kappa", c.w_kappa)?;
        positive("cost.torque_norm_nm", c.torque_norm_nm)?;
        positive("cost.kappa_norm", c.kappa_norm)?;
        positive("cost.energy_norm_j", c.energy_norm_j)?;
        let l = &self.limits;
        if !(l.kappa_limit.is_finite() && l.kappa_limit >= 1.0) {
            return Err(invalid(
                "limits.kappa_limit",
                format!(
                    "expected a finite number >= 1, got {}",
                    super::readable(l.kappa_limit)
                ),
            ));
        }
        positive("limits.torque_limit_nm", l.torque_limit_nm)?;
        positive(
            "limits.revolute_speed_limit_rad_s",
            l.revolute_speed_limit_rad_s,
        )?;
        positive(
            "limits.prismatic_speed_limit_m_s",
            l.prismatic_speed_limit_m_s,
        )?;
        positive("limits.following_error_rad", l.following_error_rad)?;
        positive("limits.following_error_m", l.following_error_m)?;
        positive("limits.start_tolerance_rad", l.start_tolerance_rad)?;
        positive("limits.start_tolerance_m", l.start_tolerance_m)?;
        in_range("limits.reaction_time_s", l.reaction_time_s, 1e-3, 10.0)?;
        positive("limits.jog_revolute_rad_s", l.jog_revolute_rad_s)?;
        positive("limits.jog_prismatic_m_s", l.jog_prismatic_m_s)?;
        positive("limits.jog_platform_m_s", l.jog_platform_m_s)?;
        positive("limits.jog_platform_rad_s", l.jog_platform_rad_s)?;
        for (field, v, limit_field, limit, unit) in [
            (
                "limits.approach_revolute_rad_s",
                l.approach_revolute_rad_s,
                "revolute_speed_limit_rad_s",
                l.revolute_speed_limit_rad_s,
                "rad/s",
            ),
            (
                "limits.approach_prismatic_m_s",
                l.approach_prismatic_m_s,
                "prismatic_speed_limit_m_s",
                l.prismatic_speed_limit_m_s,
                "m/s",
            ),
        ] {
            finite(field, v)?;
            if !(v > 0.0 && v <= limit) {
                return Err(invalid(
                    field,
                    format!(
                        "expected a speed in (0, {limit}] {unit} (up to limits.{limit_field}), got {}",
                        super::readable(v)
                    ),
                ));
            }
        }
        positive("limits.end_tolerance_rad", l.end_tolerance_rad)?;
        positive("limits.end_tolerance_m", l.end_tolerance_m)?;
        if let Some(r) = l.revolute_range_rad {
            finite("limits.revolute_range_rad[0]", r[0])?;
            finite("limits.revolute_range_rad[1]", r[1])?;
            if r[0] >= r[1] {
                return Err(invalid(
                    "limits.revolute_range_rad",
                    format!(
                        "expected [min, max] with min < max, got [{}, {}]",
                        r[0], r[1]
                    ),
                ));
            }
        }
        in_range(
            "limits.streamed_torque_ratio_limit",
            l.streamed_torque_ratio_limit,
            1.0,
            10.0,
        )?;
        in_range(
            "limits.motor_acceleration_limit_rpm_s",
            l.motor_acceleration_limit_rpm_s,
            1.0,
            f64::from(u32::MAX),
        )?;
        let m = &self.motor;
        positive("motor.nominal_torque_nm", m.nominal_torque_nm)?;
        positive("motor.nominal_speed_rpm", m.nominal_speed_rpm)?;
        positive("motor.gear_ratio", m.gear_ratio)?;
        positive("motor.torque_constant_nm_per_a", m.torque_constant_nm_per_a)?;
        if m.encoder_qc_per_rev == 0 {
            return Err(invalid(
                "motor.encoder_qc_per_rev",
                "expected a positive count per revolution, got 0",
            ));
        }
        if let Some(a) = m.continuous_current_a {
            // The EPOS2 holds it in mA in a 16-bit object.
            in_range("motor.continuous_current_a", a, 1e-3, 32.767)?;
        }
        in_range(
            "motor.position_loop_bandwidth_hz",
            m.position_loop_bandwidth_hz,
            1.0,
            1000.0,
        )?;
        let cont = m.continuous_current_limit_a();
        if let Some(a) = m.peak_current_a {
            in_range("motor.peak_current_a", a, cont, 2.0 * cont)?;
        }
        let b = &self.bus;
        if b.uri.trim().is_empty() {
            return Err(invalid("bus.uri", "expected a bus URI such as `sim`"));
        }
        // The form is checked here, where the profile names it; the device is opened at connect.
        if let Err(e) = crate::can::CanUri::parse(b.uri.trim()) {
            return Err(invalid("bus.uri", e.to_string()));
        }
        if !matches!(
            b.bitrate_bps,
            10_000 | 20_000 | 50_000 | 100_000 | 125_000 | 250_000 | 500_000 | 800_000 | 1_000_000
        ) {
            return Err(invalid(
                "bus.bitrate_bps",
                format!(
                    "expected a CiA bitrate (10000, 20000, 50000, 100000, 125000, 250000, 500000, 800000 or 1000000), got {}",
                    b.bitrate_bps
                ),
            ));
        }
        if !(1..=127).contains(&b.master_node_id) {
            return Err(invalid(
                "bus.master_node_id",
                format!("expected a node id in 1..=127, got {}", b.master_node_id),
            ));
        }
        for (f, v) in [
            ("bus.heartbeat_period_ms", b.heartbeat_period_ms),
            ("bus.heartbeat_timeout_ms", b.heartbeat_timeout_ms),
            ("bus.sdo_timeout_ms", b.sdo_timeout_ms),
            ("bus.sync_period_ms", b.sync_period_ms),
        ] {
            if v == 0 {
                return Err(invalid(f, "expected a positive time in ms, got 0"));
            }
        }
        if !(1..=MAX_CONNECT_TIMEOUT_MS).contains(&b.connect_timeout_ms) {
            return Err(invalid(
                "bus.connect_timeout_ms",
                format!(
                    "expected a time in 1..={MAX_CONNECT_TIMEOUT_MS} ms, got {}",
                    b.connect_timeout_ms
                ),
            ));
        }
        if b.heartbeat_timeout_ms <= b.heartbeat_period_ms {
            return Err(invalid(
                "bus.heartbeat_timeout_ms",
                format!(
                    "expected more than heartbeat_period_ms ({}), got {}",
                    b.heartbeat_period_ms, b.heartbeat_timeout_ms
                ),
            ));
        }
        if !(1..=255).contains(&b.ipm_record_ms) {
            return Err(invalid(
                "bus.ipm_record_ms",
                format!(
                    "expected a PVT record time in 1..=255 ms (EPOS2 0x20C1's time byte), got {}",
                    b.ipm_record_ms
                ),
            ));
        }
        if !(1..=MAX_FEEDBACK_TIMEOUT_SYNCS).contains(&b.feedback_timeout_syncs) {
            return Err(invalid(
                "bus.feedback_timeout_syncs",
                format!(
                    "expected a count of SYNC periods in 1..={MAX_FEEDBACK_TIMEOUT_SYNCS}, got {}",
                    b.feedback_timeout_syncs
                ),
            ));
        }
        self.validate_axes()?;
        in_range("sim.current_noise", self.sim.current_noise, 0.0, 1.0)?;
        non_negative("sim.revolute_friction_nm", self.sim.revolute_friction_nm)?;
        Ok(())
    }

    fn validate_axes(&self) -> Result<(), Invalid> {
        for (k, a) in self.axis.iter().enumerate() {
            let f = |name: &str| format!("axis[{k}].{name}");
            if !(1..=3).contains(&a.chain) {
                return Err(invalid(
                    f("chain"),
                    format!("expected a chain number 1, 2 or 3, got {}", a.chain),
                ));
            }
            if !(1..=127).contains(&a.node_id) {
                return Err(invalid(
                    f("node_id"),
                    format!("expected a node id in 1..=127, got {}", a.node_id),
                ));
            }
            if a.node_id == self.bus.master_node_id {
                return Err(invalid(
                    f("node_id"),
                    format!("node id {} clashes with bus.master_node_id", a.node_id),
                ));
            }
            if let Some((j, other)) = self.axis[..k]
                .iter()
                .enumerate()
                .find(|(_, o)| o.node_id == a.node_id)
            {
                return Err(invalid(
                    f("node_id"),
                    format!(
                        "node id {} clashes with axis[{j}] ({}); node ids must be unique",
                        a.node_id, other.name
                    ),
                ));
            }
            if self.axis[..k]
                .iter()
                .any(|o| o.kind == a.kind && o.chain == a.chain)
            {
                return Err(invalid(
                    f("chain"),
                    format!(
                        "a second {} axis for chain {}; expected one per joint",
                        format!("{:?}", a.kind).to_lowercase(),
                        a.chain
                    ),
                ));
            }
            if a.direction != 1 && a.direction != -1 {
                return Err(invalid(
                    f("direction"),
                    format!("expected +1 or -1, got {}", a.direction),
                ));
            }
            finite(&f("home_position"), a.home_position)?;
            if a.kind == AxisKind::Prismatic {
                in_range(
                    &f("home_position"),
                    a.home_position,
                    self.geometry.stroke_m[0],
                    self.geometry.stroke_m[1],
                )?;
            }
        }
        for kind in [AxisKind::Revolute, AxisKind::Prismatic] {
            for chain in 1..=3 {
                if self.axis(kind, chain).is_none() {
                    return Err(invalid(
                        "axis",
                        format!(
                            "expected a {} axis on chain {chain} (six axes: theta1..3, delta1..3)",
                            format!("{kind:?}").to_lowercase()
                        ),
                    ));
                }
            }
        }
        Ok(())
    }
}

/// The checks of the inertia and friction values; `name(table, key)` names a field.
fn dynamics_checks(
    n: &Inertia,
    f: &Friction,
    g: &Geometry,
    name: &dyn Fn(&str, &str) -> String,
) -> Result<(), Invalid> {
    let i = |k: &str| name("inertia", k);
    positive(&i("link1_mass_kg"), n.link1_mass_kg)?;
    non_negative(&i("link1_inertia_kg_m2"), n.link1_inertia_kg_m2)?;
    in_range(&i("link1_com_m"), n.link1_com_m, 0.0, g.link1_m)?;
    positive(&i("link2_mass_kg"), n.link2_mass_kg)?;
    non_negative(&i("link2_inertia_kg_m2"), n.link2_inertia_kg_m2)?;
    in_range(&i("link2_com_m"), n.link2_com_m, 0.0, g.link2_m)?;
    non_negative(&i("carriage_mass_kg"), n.carriage_mass_kg)?;
    non_negative(&i("carriage_inertia_kg_m2"), n.carriage_inertia_kg_m2)?;
    non_negative(&i("end_effector_mass_kg"), n.end_effector_mass_kg)?;
    non_negative(
        &i("end_effector_inertia_kg_m2"),
        n.end_effector_inertia_kg_m2,
    )?;
    non_negative(&i("motor_rotor_inertia_kg_m2"), n.motor_rotor_inertia_kg_m2)?;
    let fr = |k: &str| name("friction", k);
    non_negative(
        &fr("prismatic_viscous_n_s_per_m"),
        f.prismatic_viscous_n_s_per_m,
    )?;
    non_negative(
        &fr("revolute_viscous_nm_s_per_rad"),
        f.revolute_viscous_nm_s_per_rad,
    )?;
    non_negative(&fr("revolute_coulomb_nm"), f.revolute_coulomb_nm)?;
    Ok(())
}
