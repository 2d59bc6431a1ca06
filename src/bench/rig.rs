//! Figures of the rig for `pkmctl bench`: e-stop latency on the simulated bus and the bus
//! load of streaming a plan.

use std::time::Duration;

use crate::can::{Frame, FrameKind, SimBus};
use crate::canopen::epos::DriveFamily;
use crate::model::UnlockSet;
use crate::plan::Plan;
use crate::profile::Profile;
use crate::rig::{RigConfig, RigError, connect};
use crate::sim::{Mechanism, SimOptions, SimRig};

/// Bits on the wire of one CAN 2.0A frame, with the worst-case stuff-bit estimate:
/// 47 fixed bits + 8 per data byte, plus one stuff bit per 4 bits of the 34 + 8n bits
/// from SOF to the CRC that stuffing applies to.
pub fn frame_bits(frame: &Frame) -> u32 {
    let n = match frame.kind() {
        FrameKind::Data => frame.len() as u32,
        _ => 0,
    };
    let stuffed = 34 + 8 * n;
    47 + 8 * n + (stuffed - 1) / 4
}

fn bits_of_len(n: u32) -> u32 {
    47 + 8 * n + (34 + 8 * n - 1) / 4
}

/// Bus load while `plan` streams: (frames/s, bits/s, fraction of 1 Mbit/s). Counts
/// SYNC, TPDO2 from every drive each SYNC, heartbeats of the six drives and the
/// console, and per moving axis the PVT records (EPOS2, one per `ipm_record_ms`) or CSP
/// targets (EPOS4, one per SYNC) plus the TPDO1 buffer-status events of the refills
/// (four per refill of 56 records: warnings set and cleared).
pub fn streaming_bus_load(profile: &Profile, plan: &Plan) -> (f64, f64, f64) {
    let sync_hz = 1000.0 / f64::from(profile.bus.sync_period_ms.max(1));
    let hb_hz = 1000.0 / f64::from(profile.bus.heartbeat_period_ms.max(1));
    let record_hz = 1000.0 / f64::from(profile.bus.ipm_record_ms.max(1));
    let mut frames = 0.0;
    let mut bits = 0.0;
    let mut add = |hz: f64, len: u32| {
        frames += hz;
        bits += hz * f64::from(bits_of_len(len));
    };
    add(sync_hz, 0);
    add(7.0 * hb_hz, 1);
    let unlocked: UnlockSet = plan.unlocked;
    let cfg = RigConfig::new(profile, unlocked).ok();
    for j in 0..6 {
        let (active, drive) = match &cfg {
            Some(c) => (c.axes[j].active, c.axes[j].drive),
            None => (j < 3 || unlocked.contains(j - 2), DriveFamily::Epos2),
        };
        // The feedback TPDO of every drive at every SYNC.
        let feedback_bits: u32 = drive
            .feedback_tpdo()
            .iter()
            .map(|e| u32::from(e.bits))
            .sum();
        add(sync_hz, feedback_bits / 8);
        if !active {
            continue;
        }
        for (hz, len) in drive.streaming_frames(sync_hz, record_hz) {
            add(hz, len);
        }
    }
    (frames, bits, bits / 1e6)
}

/// E-stop latencies measured in wall-clock time on a simulated bus with simulated drives.
#[derive(Clone, Debug, PartialEq)]
pub struct EstopLatency {
    pub runs: usize,
    pub min: Duration,
    pub median: Duration,
    pub p99: Duration,
    pub max: Duration,
    /// Fault resets between runs that failed (a drive faulted meanwhile), with why.
    pub resets_failed: Vec<String>,
}

/// From `Rig::estop` to the sixth quick-stop controlword on the bus (the time the bus
/// stamped it, not when this task got round to it), `runs` times with a fault reset
/// between runs. Needs a tokio runtime with time enabled.
pub async fn estop_latency(profile: &Profile, runs: usize) -> Result<EstopLatency, RigError> {
    let bus = SimBus::new();
    let nodes: Vec<u8> = profile.axis.iter().map(|a| a.node_id).collect();
    // The drives alone (no mechanism): the figure is the rig's, not the plant's.
    let opts = SimOptions {
        mechanism: Mechanism::Detached,
        ..SimOptions::from_profile(profile)
    };
    let _sim = SimRig::spawn_with(profile, &bus, opts);
    let rig = connect(profile, UnlockSet::NONE, Box::new(bus.connect("console"))).await?;
    let rpdo1: Vec<u16> = nodes.iter().map(|&n| 0x200 + u16::from(n)).collect();
    let mut lat = Vec::with_capacity(runs);
    let mut resets_failed = Vec::new();
    for k in 0..runs.max(1) {
        let mut tap = bus.tap();
        let t0 = tokio::time::Instant::now();
        rig.estop(&format!("bench run {k}"));
        let mut seen = 0;
        let mut last = t0;
        while seen < rpdo1.len() {
            let Ok(t) = tap.recv().await else { break };
            let f = t.frame;
            if rpdo1.contains(&f.id()) && f.payload().get(1..3) == Some(&[0x02, 0x00][..]) {
                seen += 1;
                last = t.at;
            }
        }
        lat.push(last.saturating_duration_since(t0));
        // On a starved machine a drive may fault meanwhile (the console's heartbeat late
        // past the drives' consumer time): counted, and the stop path is measured on (the
        // stop thread writes whatever state the rig is in).
        if let Err(e) = rig.fault_reset().await {
            resets_failed.push(e.to_string());
        }
    }
    rig.disconnect().await;
    let (median, p99, max) = crate::bench::load::percentiles(&mut lat);
    Ok(EstopLatency {
        runs: lat.len(),
        min: lat[0],
        median,
        p99,
        max,
        resets_failed,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_bits_match_the_can_2a_formula() {
        // 8-byte frame: 47 + 64 = 111 bits, + (98 - 1) / 4 = 24 stuff bits worst case.
        assert_eq!(frame_bits(&Frame::data(0x301, &[0; 8])), 135);
        assert_eq!(frame_bits(&Frame::data(0x080, &[])), 47 + 8);
    }
}
