//! A fixed-size ring of the stream's most recent frames (estimate and the
//! residual fed to the predictor), so memory does not grow with the stream.

use serde::{Deserialize, Serialize};

/// The last `capacity` frames, oldest first; frame indices are consecutive.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct Recent {
    joints: usize,
    capacity: usize,
    /// Number of frames held.
    len: usize,
    /// Slot of the oldest frame.
    head: usize,
    index: Vec<u64>,
    estimate: Vec<f64>,
    has_estimate: Vec<bool>,
    residual: Vec<f64>,
    has_residual: Vec<bool>,
}

/// One remembered frame.
pub(crate) struct RecentFrame<'a> {
    pub index: u64,
    pub estimate: Option<&'a [f64]>,
    pub residual: Option<&'a [f64]>,
}

impl Recent {
    pub fn new(capacity: usize, joints: usize) -> Self {
        let capacity = capacity.max(1);
        Self {
            joints,
            capacity,
            len: 0,
            head: 0,
            index: vec![0; capacity],
            estimate: vec![0.0; capacity * joints],
            has_estimate: vec![false; capacity],
            residual: vec![0.0; capacity * joints],
            has_residual: vec![false; capacity],
        }
    }

    /// Appends a frame, dropping the oldest when full.
    pub fn push(&mut self, index: u64, estimate: Option<&[f64]>, residual: Option<&[f64]>) {
        let slot = if self.len < self.capacity {
            self.len += 1;
            (self.head + self.len - 1) % self.capacity
        } else {
            let slot = self.head;
            self.head = (self.head + 1) % self.capacity;
            slot
        };
        let j = self.joints;
        self.index[slot] = index;
        self.has_estimate[slot] = estimate.is_some();
        if let Some(e) = estimate {
            self.estimate[slot * j..(slot + 1) * j].copy_from_slice(e);
        }
        self.has_residual[slot] = residual.is_some();
        if let Some(r) = residual {
            self.residual[slot * j..(slot + 1) * j].copy_from_slice(r);
        }
    }

    pub fn len(&self) -> usize {
        self.len
    }

    /// The `k`-th frame held, oldest first.
    pub fn get(&self, k: usize) -> RecentFrame<'_> {
        let slot = (self.head + k) % self.capacity;
        let j = self.joints;
        RecentFrame {
            index: self.index[slot],
            estimate: self.has_estimate[slot].then(|| &self.estimate[slot * j..(slot + 1) * j]),
            residual: self.has_residual[slot].then(|| &self.residual[slot * j..(slot + 1) * j]),
        }
    }

    /// The estimates of the newest `n` frames, oldest first (fewer if fewer are held).
    pub fn last_estimates(&self, n: usize) -> impl Iterator<Item = Option<&[f64]>> + '_ {
        let from = self.len.saturating_sub(n);
        (from..self.len).map(move |k| self.get(k).estimate)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_the_newest_frames_in_order() {
        let mut r = Recent::new(3, 2);
        for i in 0..5u64 {
            let v = [i as f64, -(i as f64)];
            r.push(i, Some(&v), (i % 2 == 0).then_some(&v[..]));
        }
        assert_eq!(r.len(), 3);
        let held: Vec<u64> = (0..3).map(|k| r.get(k).index).collect();
        assert_eq!(held, vec![2, 3, 4]);
        assert!(r.get(1).residual.is_none());
        assert_eq!(r.get(2).residual, Some(&[4.0, -4.0][..]));
        let last: Vec<f64> = r.last_estimates(2).map(|e| e.unwrap()[0]).collect();
        assert_eq!(last, vec![3.0, 4.0]);
    }
}
