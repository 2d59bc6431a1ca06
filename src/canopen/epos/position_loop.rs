//! The drive's position loop as pkmctl models it, one piece for both sides: the simulated
//! drive runs it (`sim::drive`) and the rig predicts with it what an EPOS4 makes of its CSP
//! targets (`rig::streamed`), so retuning it changes both at once.

/// A point of the demand: position, velocity, acceleration (drive units: qc, qc/s, qc/s^2).
pub type LoopDemand = [f64; 3];

/// Sub-steps a tick is integrated in (semi-implicit Euler).
pub const LOOP_SUB_STEPS: u32 = 4;

/// One tick of `dt_s` of a critically damped second-order loop at `wn_rad_s` with velocity
/// and acceleration feed-forward, moving `pos`/`vel` after a demand that goes linearly from
/// `start` to `end` within the tick (so the loop sees no staircase). Each sub-step's
/// acceleration is taken at its start, state and demand alike (semi-implicit Euler), so a
/// fed-forward ramp is followed exactly: with the demand at the sub-step's end the loop led
/// it by one sub-step (0.25 ms of motion). `constrain` runs after every sub-step (a hard
/// stop). Returns the mean acceleration over the tick.
pub fn loop_tick(
    pos: &mut f64,
    vel: &mut f64,
    start: LoopDemand,
    end: LoopDemand,
    wn_rad_s: f64,
    dt_s: f64,
    mut constrain: impl FnMut(&mut f64, &mut f64),
) -> f64 {
    let h = dt_s / f64::from(LOOP_SUB_STEPS);
    let mut acc_sum = 0.0;
    for k in 0..LOOP_SUB_STEPS {
        let f = f64::from(k) / f64::from(LOOP_SUB_STEPS);
        let [dp, dv, da] = std::array::from_fn(|i| start[i] + (end[i] - start[i]) * f);
        let a = da + wn_rad_s * wn_rad_s * (dp - *pos) + 2.0 * wn_rad_s * (dv - *vel);
        *vel += a * h;
        *pos += *vel * h;
        acc_sum += a;
        constrain(pos, vel);
    }
    acc_sum / f64::from(LOOP_SUB_STEPS)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Fed its own motion exactly (position, velocity and acceleration), the loop follows
    /// it with no error; a step it follows critically damped, without overshoot.
    #[test]
    fn the_loop_follows_a_fed_forward_motion_and_a_step_without_overshoot() {
        let wn = std::f64::consts::TAU * 60.0;
        let (mut pos, mut vel) = (0.0, 1000.0);
        let at = |t: f64| [1000.0 * t, 1000.0, 0.0];
        for ms in 0..100 {
            let t = f64::from(ms) / 1000.0;
            loop_tick(
                &mut pos,
                &mut vel,
                at(t),
                at(t + 0.001),
                wn,
                0.001,
                |_, _| {},
            );
        }
        assert!((pos - 100.0).abs() < 1e-9, "{pos}");
        let (mut pos, mut vel, mut peak) = (0.0, 0.0, 0.0f64);
        for _ in 0..200 {
            let d = [100.0, 0.0, 0.0];
            loop_tick(&mut pos, &mut vel, d, d, wn, 0.001, |_, _| {});
            peak = peak.max(pos);
        }
        assert!(
            peak <= 100.0 + 1e-6 && (pos - 100.0).abs() < 1e-3,
            "{peak} {pos}"
        );
    }
}
