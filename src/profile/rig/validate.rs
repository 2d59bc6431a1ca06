//! A profile's checks after parsing: every value in its range, the axes consistent, each
//! error naming its field.

use super::*;

impl Profile {
    pub(super) fn validate(&self) -> Result<(), Invalid> {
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
                    crate::profile::readable(l.kappa_limit)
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
                        crate::profile::readable(v)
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
        within(
            "bus.master_node_id",
            b.master_node_id,
            1..=127,
            "a node id",
            "",
        )?;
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
        within(
            "bus.connect_timeout_ms",
            b.connect_timeout_ms,
            1..=MAX_CONNECT_TIMEOUT_MS,
            "a time",
            " ms",
        )?;
        if b.heartbeat_timeout_ms <= b.heartbeat_period_ms {
            return Err(invalid(
                "bus.heartbeat_timeout_ms",
                format!(
                    "expected more than heartbeat_period_ms ({}), got {}",
                    b.heartbeat_period_ms, b.heartbeat_timeout_ms
                ),
            ));
        }
        within(
            "bus.ipm_record_ms",
            b.ipm_record_ms,
            1..=255,
            "a PVT record time",
            " ms (EPOS2 0x20C1's time byte)",
        )?;
        within(
            "bus.feedback_timeout_syncs",
            b.feedback_timeout_syncs,
            1..=MAX_FEEDBACK_TIMEOUT_SYNCS,
            "a count of SYNC periods",
            "",
        )?;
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
            within(f("node_id"), a.node_id, 1..=127, "a node id", "")?;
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

/// `value` within `range`, else the error naming `field`: "expected {what} in {range}{unit},
/// got {value}".
fn within<T: PartialOrd + std::fmt::Display>(
    field: impl Into<String>,
    value: T,
    range: std::ops::RangeInclusive<T>,
    what: &str,
    unit: &str,
) -> Result<(), Invalid> {
    if range.contains(&value) {
        return Ok(());
    }
    Err(invalid(
        field,
        format!(
            "expected {what} in {}..={}{unit}, got {value}",
            range.start(),
            range.end()
        ),
    ))
}
