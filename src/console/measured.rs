//! What the rig measured along an execution, kept for the views beside the prediction.

use std::sync::Arc;

/// What the rig measured along an execution of `plan`, in plan-time order. The Torque view
/// shows its torques beside the prediction after the run, the Workspace view the platform and
/// arms where its positions put them beside the planned pose.
#[derive(Debug, Clone, PartialEq)]
pub struct MeasuredRun {
    pub plan: Arc<crate::plan::Plan>,
    pub samples: RunSamples,
}

/// One feedback sample of the run, on the plan's time axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeasuredSample {
    pub t_plan_s: f64,
    /// Motor torques of theta1..3, delta1..3 (N.m).
    pub torque_nm: [f64; 6],
    /// theta1..3 (rad), delta1..3 (m).
    pub position: [f64; 6],
}

impl MeasuredRun {
    /// At most this many samples are kept (minutes of feedback at 100 Hz).
    pub const MAX_SAMPLES: usize = 60_000;

    /// The sample nearest plan time `t_s` (None before the first sample).
    pub fn at(&self, t_s: f64) -> Option<&MeasuredSample> {
        let i = self.samples.partition_point(|s| s.t_plan_s < t_s);
        let after = self.samples.get(i);
        let before = i.checked_sub(1).and_then(|b| self.samples.get(b));
        match (before, after) {
            (Some(b), Some(a)) => Some(if t_s - b.t_plan_s <= a.t_plan_s - t_s {
                b
            } else {
                a
            }),
            (Some(s), None) | (None, Some(s)) => Some(s),
            (None, None) => None,
        }
    }
}

/// Samples in this many per sealed block.
const BLOCK: usize = 256;

/// A run's samples in order, in sealed blocks shared between copies: the console publishes a
/// snapshot (a copy) at every event, so a copy costs a pointer a block and at most a block's
/// samples, not the whole run (60 000 samples are 6 MB).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunSamples {
    sealed: Vec<Arc<[MeasuredSample]>>,
    tail: Vec<MeasuredSample>,
}

impl RunSamples {
    pub fn len(&self) -> usize {
        self.sealed.len() * BLOCK + self.tail.len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn push(&mut self, s: MeasuredSample) {
        self.tail.push(s);
        if self.tail.len() == BLOCK {
            self.sealed.push(Arc::from(std::mem::take(&mut self.tail)));
        }
    }

    pub fn get(&self, i: usize) -> Option<&MeasuredSample> {
        let (b, o) = (i / BLOCK, i % BLOCK);
        match self.sealed.get(b) {
            Some(block) => block.get(o),
            None if b == self.sealed.len() => self.tail.get(o),
            None => None,
        }
    }

    pub fn last(&self) -> Option<&MeasuredSample> {
        self.len().checked_sub(1).and_then(|i| self.get(i))
    }

    pub fn iter(&self) -> impl Iterator<Item = &MeasuredSample> {
        self.sealed.iter().flat_map(|b| b.iter()).chain(&self.tail)
    }

    /// The index of the first sample for which `pred` is false (`pred` true then false along
    /// the run, as `slice::partition_point`).
    pub fn partition_point(&self, mut pred: impl FnMut(&MeasuredSample) -> bool) -> usize {
        let (mut lo, mut hi) = (0, self.len());
        while lo < hi {
            let mid = lo + (hi - lo) / 2;
            if self.get(mid).is_some_and(&mut pred) {
                lo = mid + 1;
            } else {
                hi = mid;
            }
        }
        lo
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(i: usize) -> MeasuredSample {
        MeasuredSample {
            t_plan_s: i as f64 * 0.01,
            torque_nm: [i as f64; 6],
            position: [0.0; 6],
        }
    }

    /// The blocks read as one sequence, and a copy shares the sealed ones.
    #[test]
    fn the_samples_read_as_one_sequence_and_a_copy_shares_its_sealed_blocks() {
        let mut run = RunSamples::default();
        let mut plain = Vec::new();
        for i in 0..(3 * BLOCK + 17) {
            run.push(sample(i));
            plain.push(sample(i));
            assert_eq!(run.len(), plain.len());
            assert_eq!(run.last(), plain.last());
        }
        assert!(run.iter().eq(plain.iter()));
        for i in [
            0,
            1,
            BLOCK - 1,
            BLOCK,
            2 * BLOCK + 5,
            plain.len() - 1,
            plain.len(),
        ] {
            assert_eq!(run.get(i), plain.get(i), "{i}");
        }
        for t in [-1.0, 0.0, 0.005, 2.555, 7.0, 100.0] {
            assert_eq!(
                run.partition_point(|s| s.t_plan_s < t),
                plain.partition_point(|s| s.t_plan_s < t),
                "{t}"
            );
        }
        let copy = run.clone();
        assert_eq!(copy.sealed.len(), 3);
        assert!(
            copy.sealed
                .iter()
                .zip(&run.sealed)
                .all(|(a, b)| Arc::ptr_eq(a, b))
        );
        assert_eq!(copy, run);
    }
}
