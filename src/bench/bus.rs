//! Throughput figures for `pkmctl bench bus`: frames per second through the
//! slcan codec and through the simulated bus. Synchronous, runtime-free, and
//! printing-free: the caller formats the report.

use std::time::{Duration, Instant};

use crate::can::slcan::codec::{self, Command, Decoder, Event};
use crate::can::{Frame, SimBus};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BenchReport {
    pub frames: u64,
    /// slcan: encode each frame to a line and decode it back.
    pub slcan_codec_frames_per_s: f64,
    pub slcan_codec_elapsed: Duration,
    /// Frames that came back equal to what was encoded (should be `frames`).
    pub slcan_codec_round_trips: u64,
    /// Simulated bus: send on one port, receive on another.
    pub sim_bus_frames_per_s: f64,
    pub sim_bus_elapsed: Duration,
    /// Frames received on the other port (should be `frames`).
    pub sim_bus_received: u64,
}

/// Run both measurements over `frames` eight-byte frames.
pub fn run(frames: u64) -> BenchReport {
    let frames = frames.max(1);
    let (codec_elapsed, codec_ok) = slcan_codec(frames);
    let (bus_elapsed, bus_ok) = sim_bus(frames);
    // Counting the frames that arrived keeps the optimiser from removing the work
    // and makes a broken path visible as zero throughput.
    BenchReport {
        frames,
        slcan_codec_frames_per_s: rate(codec_ok, codec_elapsed),
        slcan_codec_elapsed: codec_elapsed,
        slcan_codec_round_trips: codec_ok,
        sim_bus_frames_per_s: rate(bus_ok, bus_elapsed),
        sim_bus_elapsed: bus_elapsed,
        sim_bus_received: bus_ok,
    }
}

fn rate(frames: u64, elapsed: Duration) -> f64 {
    frames as f64 / elapsed.as_secs_f64().max(1e-9)
}

fn test_frame(i: u64) -> Frame {
    Frame::data(0x180 + (i % 0x80) as u16, &i.to_le_bytes())
}

fn slcan_codec(frames: u64) -> (Duration, u64) {
    let mut decoder = Decoder::new();
    let mut ok = 0;
    let start = Instant::now();
    for i in 0..frames {
        let frame = test_frame(i);
        let Ok(line) = codec::encode(&Command::Transmit(frame)) else {
            continue;
        };
        for &b in line.as_bytes() {
            if let Some(Ok(Event::Frame(back))) = decoder.push(b) {
                ok += u64::from(back == frame);
            }
        }
    }
    (start.elapsed(), ok)
}

fn sim_bus(frames: u64) -> (Duration, u64) {
    let bus = SimBus::with_options(1, 1024);
    let tx = bus.connect("bench-tx");
    let rx = bus.connect("bench-rx");
    let mut ok = 0;
    let start = Instant::now();
    // Send in batches below the queue capacity so no frame is lost to an overrun.
    let mut i = 0;
    while i < frames {
        let batch = (frames - i).min(512);
        for k in 0..batch {
            let _ = tx.send_now(test_frame(i + k));
        }
        while rx.try_recv().is_some() {
            ok += 1;
        }
        i += batch;
    }
    (start.elapsed(), ok)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bench_moves_every_frame_through_both_paths() {
        let report = run(2000);
        assert_eq!(report.frames, 2000);
        assert_eq!(report.slcan_codec_round_trips, 2000, "{report:?}");
        assert_eq!(report.sim_bus_received, 2000, "{report:?}");
        assert!(report.slcan_codec_frames_per_s > 0.0 && report.sim_bus_frames_per_s > 0.0);
    }
}
