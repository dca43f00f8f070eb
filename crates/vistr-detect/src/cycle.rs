//! Where each cycle starts, from the vision estimate alone.
//!
//! A run holds back-to-back cycles of about `T` frames that end with the arm
//! returning to its home pose. The controller's stream cannot be trusted to
//! say where a cycle ends (the attacker controls it), so the boundary comes
//! from the camera: the *end template* is the mean vision estimate over the
//! last `L` frames of the nominal fit cycles, aligned at their ends (the
//! return-home move, whose deceleration pins the end to a frame or so).
//!
//! Online, with the current cycle started at `s`, every frame `c` in the
//! search window `s + T − 1 ± δ` is a candidate last frame, scored by the
//! weighted squared distance between the `L` estimates ending at `c` and the
//! template. At `s + T − 1` the next cycle starts *provisionally* (nominal
//! length); at `s + T − 1 + δ` the best candidate `c*` is known and the next
//! cycle is taken to start at `c* + 1`. If that differs from the provisional
//! start, the residual predictor is restarted there and re-fed the frames
//! since, so later frames are scored at the right phase; frames already
//! reported keep the phase they were reported with. The window is bounded, so
//! the tracker needs `O((L + δ) J)` memory whatever the stream's length.

use serde::{Deserialize, Serialize};
use vistr_data::Angles;

use crate::error::{FitDataError, Result};

/// The fitted boundary model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CycleModel {
    /// `T`: the mean length of the nominal fit cycles, in frames.
    pub nominal_length: usize,
    /// `δ`: how far from `T` a cycle may end, in frames.
    pub search: usize,
    /// `L x J`, row-major: the mean estimate over the last `L` frames of a cycle.
    pub template: Vec<f64>,
    /// Per joint, the inverse variance of the estimates around the template.
    pub weights: Vec<f64>,
}

impl CycleModel {
    /// Fits the template to per-run estimates, one nominal cycle per run.
    ///
    /// # Errors
    /// Fewer than two runs, runs of different numbers of joints, or runs too
    /// short for a template.
    pub fn fit(estimates: &[&Angles]) -> Result<Self> {
        if estimates.len() < 2 {
            let got = estimates.len();
            return Err(FitDataError::TooFew { what: "cycles for the cycle template", need: 2, got }.into());
        }
        let joints = estimates[0].joints();
        if estimates.iter().any(|e| e.joints() != joints) {
            return Err(FitDataError::Ragged { what: "the cycle template" }.into());
        }
        let lengths: Vec<usize> = estimates.iter().map(|e| e.frames()).collect();
        let (shortest, longest) = (*lengths.iter().min().unwrap_or(&0), *lengths.iter().max().unwrap_or(&0));
        if shortest < 12 {
            let what = "frames of the shortest fit cycle (to find cycle boundaries)";
            return Err(FitDataError::TooFew { what, need: 12, got: shortest }.into());
        }
        let nominal_length = (lengths.iter().sum::<usize>() as f64 / lengths.len() as f64).round() as usize;
        let template_length = (shortest / 5).clamp(3, shortest / 2);
        // Cycles vary by a few frames; search at least 2% of T either side,
        // and never so far that two boundaries could overlap.
        let search = ((0.02 * nominal_length as f64).round() as usize).max(2).max(longest - shortest).min(shortest / 4);
        let mut template = vec![0.0; template_length * joints];
        for (e, &n) in estimates.iter().zip(&lengths) {
            let tail = &e.as_slice()[(n - template_length) * joints..n * joints];
            for (t, x) in template.iter_mut().zip(tail) {
                *t += x / estimates.len() as f64;
            }
        }
        let mut variance = vec![0.0; joints];
        for (e, &n) in estimates.iter().zip(&lengths) {
            let tail = &e.as_slice()[(n - template_length) * joints..n * joints];
            for (k, (x, t)) in tail.iter().zip(&template).enumerate() {
                variance[k % joints] += (x - t).powi(2) / (estimates.len() * template_length) as f64;
            }
        }
        let floor = 1e-6 * variance.iter().sum::<f64>() / joints as f64 + 1e-18;
        let weights = variance.iter().map(|v| 1.0 / v.max(floor)).collect();
        Ok(Self { nominal_length, search, template, weights })
    }

    /// `L`, the template's length in frames.
    pub fn template_length(&self) -> usize {
        self.template.len() / self.weights.len()
    }

    /// How many recent frames a stream must keep.
    pub(crate) fn memory(&self) -> usize {
        self.template_length().max(2 * self.search + 2)
    }

    /// The mismatch of the template with `window` (the last `L` estimates,
    /// oldest first, `None` for a frame without one); `+∞` if fewer than
    /// half of them are there.
    pub(crate) fn cost<'a>(&self, window: impl Iterator<Item = Option<&'a [f64]>>) -> f64 {
        let joints = self.weights.len();
        let length = self.template_length();
        let (mut sum, mut valid, mut seen) = (0.0, 0usize, 0usize);
        for (row, estimate) in self.template.chunks_exact(joints).zip(window) {
            seen += 1;
            if let Some(e) = estimate {
                valid += 1;
                sum += row.iter().zip(e).zip(&self.weights).map(|((t, x), w)| w * (x - t).powi(2)).sum::<f64>();
            }
        }
        if seen < length || 2 * valid < length { f64::INFINITY } else { sum * length as f64 / valid as f64 }
    }
}

/// What the tracker decided after a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Boundary {
    /// The residual predictor must be restarted and re-fed the recent frames
    /// from the (new) cycle start.
    pub restart: bool,
}

/// A stream's position in its cycles.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct CycleTracker {
    /// The decided start of the cycle whose end is being searched for.
    origin: u64,
    /// The start that phases are counted from (provisional during the search).
    pub start: u64,
    /// The number of the cycle `start` begins.
    pub cycle: u64,
    /// `(frame, cost)` of the candidates seen so far.
    candidates: Vec<(u64, f64)>,
}

impl CycleTracker {
    pub fn new() -> Self {
        Self::starting_at(0, 0)
    }

    /// A tracker whose cycle number `cycle` starts at frame `index`.
    pub fn starting_at(index: u64, cycle: u64) -> Self {
        Self { origin: index, start: index, cycle, candidates: Vec::new() }
    }

    /// Records frame `index` (already scored) with `cost(index)` computed
    /// lazily, and moves the boundary if this frame decides it.
    pub fn observe(&mut self, model: &CycleModel, index: u64, cost: impl FnOnce() -> f64) -> Boundary {
        let end = self.origin + model.nominal_length as u64 - 1;
        let (low, high) = (end.saturating_sub(model.search as u64), end + model.search as u64);
        let mut restart = false;
        if (low..=high).contains(&index) {
            self.candidates.push((index, cost()));
        }
        if index == end {
            self.start = index + 1;
            self.cycle += 1;
            restart = true;
        }
        if index == high {
            // Lowest cost; among equals (e.g. all infinite), nearest the nominal end.
            let best = self
                .candidates
                .iter()
                .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.abs_diff(end).cmp(&b.0.abs_diff(end))))
                .map_or(end, |c| c.0);
            self.candidates.clear();
            self.origin = best + 1;
            if self.origin != self.start {
                self.start = self.origin;
                restart = true;
            }
        }
        Boundary { restart }
    }

    /// The phase of frame `index` in the current cycle.
    pub fn phase(&self, index: u64) -> u64 {
        index.saturating_sub(self.start)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 1-joint "estimate": still at 0, a ramp, still at 0, a ramp down to home.
    fn cycle(length: usize) -> Vec<f64> {
        (0..length)
            .map(|t| {
                let to_end = (length - 1 - t) as f64;
                if to_end < 20.0 { to_end / 20.0 } else { 1.0 }
            })
            .collect()
    }

    #[test]
    fn the_template_is_the_mean_end_of_the_cycles() {
        let (a, b) = (Angles::from_rows(1, cycle(100)), Angles::from_rows(1, cycle(104)));
        let m = CycleModel::fit(&[&a, &b]).unwrap();
        assert_eq!(m.nominal_length, 102);
        assert_eq!(m.template_length(), 20);
        assert!(m.search >= 4);
        assert!((m.template[19] - 0.0).abs() < 1e-12 && (m.template[0] - 19.0 / 20.0).abs() < 1e-12);
        assert!(CycleModel::fit(&[&a]).is_err());
        let two = Angles::from_rows(2, [cycle(100), cycle(100)].concat());
        assert!(CycleModel::fit(&[&a, &two]).is_err());
    }

    #[test]
    fn boundaries_follow_cycles_of_varying_length() {
        let mut lengths = vec![100, 104, 98, 103, 101];
        let fit: Vec<Angles> = lengths.iter().map(|&n| Angles::from_rows(1, cycle(n))).collect();
        let refs: Vec<&Angles> = fit.iter().collect();
        let mut m = CycleModel::fit(&refs).unwrap();
        m.weights = vec![1.0];
        lengths.extend([97, 105, 100]);
        let stream: Vec<f64> = lengths.iter().flat_map(|&n| cycle(n)).collect();
        let mut tracker = CycleTracker::new();
        let mut origins = Vec::new();
        let l = m.template_length();
        for index in 0..stream.len() as u64 {
            let i = index as usize;
            let cost = || if i + 1 < l { f64::INFINITY } else { m.cost(stream[i + 1 - l..=i].chunks(1).map(Some)) };
            tracker.observe(&m, index, cost);
            if origins.last() != Some(&tracker.origin) && tracker.origin > 0 {
                origins.push(tracker.origin);
            }
            assert!(tracker.phase(index) < m.nominal_length as u64 + m.search as u64);
        }
        // Every boundary inside the stream is found exactly; the last cycle's
        // end is not decided within the stream.
        let truth: Vec<u64> = lengths.iter().scan(0u64, |s, &n| Some(std::mem::replace(s, *s + n as u64))).collect();
        assert_eq!(origins, truth[1..].to_vec());
    }
}
