//! The cycle phase from vision alone: online, causal alignment of the
//! vision estimate to a nominal template of the cycle.
//!
//! Counting frames since the cycle start misaligns a phase-indexed model by a
//! few frames wherever the holds before it ran long or short, and during fast
//! motion a few frames of misalignment is a large residual. The phase tracker
//! instead follows the arm along the *template* (the mean out-of-sample
//! vision estimate of the nominal fit cycles at each frame, `P x J`), by a
//! forward dynamic-time-warping recursion over the template's frames
//! (cyclic: after the last frame comes the first, so a new cycle starts when
//! the arm is back home):
//!
//! `D_t(p) = d_t(p) + min(D_{t−1}(p − 1), D_{t−1}(p) + c, D_{t−1}(p − 2) + c)`
//!
//! with `d_t(p)` the weighted squared distance of frame `t`'s estimate from
//! template frame `p` (per-joint inverse-variance weights) and `c` a penalty
//! for holding or skipping a template frame. The phase of frame `t` is
//! `argmin_p D_t(p)`: only frames up to `t` decide it, and the controller's
//! stream (which an attacker controls) never enters. A frame without an
//! estimate (a degraded mask) adds no evidence: `d_t = 0`; one frame's
//! distance counts at most `4J` (about the `χ²_J` 0.9995 quantile), so a
//! frame whose estimate the tracker noise threw far off cannot drag the
//! phase away.
//!
//! Once the phase is known, only template frames from 16 behind to 48 ahead
//! of the last phase are kept (the rest cannot catch up within a frame or
//! two): time per frame is `O(65 J)`, memory `O(P)`, whatever the stream's
//! length. At the start and after a long gap every template frame is kept.

use serde::{Deserialize, Serialize};
use vistr_data::Angles;

use crate::error::{FitDataError, Inconsistency, Result};

/// The template the phase is tracked along.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PhaseTemplate {
    /// `P x J`, row-major: the mean vision estimate at each phase.
    pub template: Vec<f64>,
    /// Per joint, the inverse variance of the estimates around the template.
    pub weights: Vec<f64>,
    /// `c`: the cost of holding or skipping a template frame, in units of
    /// `d_t` (whose nominal mean is about `J`).
    pub step_penalty: f64,
}

impl PhaseTemplate {
    /// The template of per-run estimates (one nominal cycle per run,
    /// starting at its first frame): their mean at each frame up to the
    /// shortest run.
    ///
    /// # Errors
    /// Fewer than two runs, runs of different numbers of joints, or a run
    /// shorter than 12 frames.
    pub fn fit(estimates: &[&Angles]) -> Result<Self> {
        let shortest = estimates.iter().map(|e| e.frames()).min().unwrap_or(0);
        if estimates.len() < 2 {
            let got = estimates.len();
            return Err(FitDataError::TooFew { what: "cycles for the phase template", need: 2, got }.into());
        }
        let joints = estimates[0].joints();
        if estimates.iter().any(|e| e.joints() != joints) {
            return Err(FitDataError::Ragged { what: "the phase template" }.into());
        }
        if shortest < 12 {
            let what = "frames of the shortest cycle for the phase template";
            return Err(FitDataError::TooFew { what, need: 12, got: shortest }.into());
        }
        let n = estimates.len() as f64;
        let mut template = vec![0.0; shortest * joints];
        for e in estimates {
            for (t, x) in template.iter_mut().zip(e.as_slice()) {
                *t += x / n;
            }
        }
        let mut variance = vec![0.0; joints];
        for e in estimates {
            for (k, (x, t)) in e.as_slice().iter().zip(&template).enumerate() {
                variance[k % joints] += (x - t).powi(2) / (n * shortest as f64);
            }
        }
        // Joints far steadier than the others would dominate the distance:
        // floor their variance at a hundredth of the mean.
        let floor = 1e-2 * variance.iter().sum::<f64>() / joints as f64 + 1e-18;
        let weights = variance.iter().map(|v| 1.0 / v.max(floor)).collect();
        Ok(Self { template, weights, step_penalty: 2.0 })
    }

    /// `P`, the template's length.
    pub fn phases(&self) -> usize {
        self.template.len() / self.weights.len()
    }

    /// The number of joints.
    pub fn joints(&self) -> usize {
        self.weights.len()
    }

    /// Checks the shapes and the penalty.
    ///
    /// # Errors
    /// What is malformed.
    pub fn check(&self) -> std::result::Result<(), Inconsistency> {
        let j = self.weights.len();
        if j == 0 || self.template.len() < 3 * j || !self.template.len().is_multiple_of(j) {
            return Err(Inconsistency::Mismatch("the phase template's values are not 3 or more frames of its joints"));
        }
        if !(self.step_penalty.is_finite() && self.step_penalty >= 0.0)
            || self.weights.iter().chain(&self.template).any(|x| !x.is_finite())
        {
            return Err(Inconsistency::NonFinite { what: "a value or the step penalty of the phase template" });
        }
        Ok(())
    }

    /// A tracker at phase 0 of cycle 0 (a stream starts at a cycle's start).
    pub fn tracker(&self) -> PhaseTracker {
        let mut cost = vec![f64::INFINITY; self.phases()];
        cost[0] = 0.0;
        PhaseTracker { cost, next: vec![0.0; self.phases()], band: (0, self.phases()), phase: None, cycle: 0 }
    }

    fn distance(&self, p: usize, estimate: &[f64]) -> f64 {
        let j = self.joints();
        self.template[p * j..(p + 1) * j]
            .iter()
            .zip(estimate)
            .zip(&self.weights)
            .map(|((t, x), w)| w * (x - t).powi(2))
            .sum()
    }
}

/// Template frames kept behind and ahead of the last phase.
const BEHIND: usize = 16;
const AHEAD: usize = 48;

/// A stream's position along the template.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PhaseTracker {
    /// `D_{t−1}(p)`, shifted so that its minimum is 0.
    cost: Vec<f64>,
    /// Scratch for `D_t`, indexed from the band's start.
    next: Vec<f64>,
    /// `(start, length)` of the template frames `cost` holds (the others are `+∞`).
    band: (usize, usize),
    /// The last frame's phase (`None` before the first frame).
    phase: Option<usize>,
    /// The cycle the last frame was in.
    cycle: u64,
}

impl PhaseTracker {
    /// Takes frame `t`'s estimate (`None` if it has none) and returns its
    /// `(cycle, phase)`.
    pub fn observe(&mut self, template: &PhaseTemplate, estimate: Option<&[f64]>) -> (u64, usize) {
        let n = self.cost.len();
        let c = template.step_penalty;
        let cap = 4.0 * template.joints() as f64;
        let (start, length) = match self.phase {
            Some(previous) if n > BEHIND + AHEAD + 1 => ((previous + n - BEHIND) % n, BEHIND + AHEAD + 1),
            _ => (0, n),
        };
        let (mut phase, mut low) = (start, f64::INFINITY);
        for k in 0..length {
            let p = (start + k) % n;
            let back = |s: usize| self.cost[(p + n - s) % n];
            let d =
                back(1).min(back(0) + c).min(back(2) + c) + estimate.map_or(0.0, |e| template.distance(p, e).min(cap));
            self.next[k] = d;
            if d < low {
                (phase, low) = (p, d);
            }
        }
        // The old band is forgotten, the new one shifted to a minimum of 0.
        let (old_start, old_length) = self.band;
        for k in 0..old_length {
            self.cost[(old_start + k) % n] = f64::INFINITY;
        }
        for k in 0..length {
            self.cost[(start + k) % n] = self.next[k] - low;
        }
        self.band = (start, length);
        if let Some(previous) = self.phase
            && phase + n / 2 < previous
        {
            // Wrapped past the end of the template: back home, a new cycle.
            self.cycle += 1;
        }
        self.phase = Some(phase);
        (self.cycle, phase)
    }

    /// Forgets where the stream was (after a long gap): every phase is as
    /// likely; the next frame opens a new cycle.
    pub fn lose(&mut self) {
        self.cost.iter_mut().for_each(|d| *d = 0.0);
        self.band = (0, self.cost.len());
        if self.phase.take().is_some() {
            self.cycle += 1;
        }
    }

    /// The cycle the last frame was in.
    pub fn cycle(&self) -> u64 {
        self.cycle
    }
}

/// Per phase of `0..count`, the first frame tracked to it, or for a phase no
/// frame was tracked to, the nearest such phase's first frame.
pub(crate) fn first_frame_per_phase(phases: &[usize], count: usize) -> Vec<usize> {
    let mut first: Vec<Option<usize>> = vec![None; count];
    for (t, &p) in phases.iter().enumerate() {
        first[p].get_or_insert(t);
    }
    let seen: Vec<usize> = (0..count).filter(|&p| first[p].is_some()).collect();
    let frame_of = |p: usize| -> usize {
        if let Some(t) = first[p] {
            return t;
        }
        let k = seen.partition_point(|&q| q < p);
        let q = match (k.checked_sub(1).map(|i| seen[i]), seen.get(k)) {
            (Some(a), Some(&b)) => {
                if p - a <= b - p {
                    a
                } else {
                    b
                }
            }
            (Some(a), None) => a,
            (None, Some(&b)) => b,
            (None, None) => return 0,
        };
        first[q].unwrap_or(0)
    };
    (0..count).map(frame_of).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One joint: a hold of `hold` frames at 0, a ramp up over 30, a hold at
    /// 1 for 10, a ramp down over 30.
    fn cycle(hold: usize) -> Vec<f64> {
        let mut v = vec![0.0; hold];
        v.extend((0..30).map(|k| k as f64 / 30.0));
        v.extend(vec![1.0; 10]);
        v.extend((0..30).map(|k| 1.0 - k as f64 / 30.0));
        v
    }

    fn template() -> PhaseTemplate {
        let runs = [cycle(10), cycle(11), cycle(9)].map(|r| Angles::from_rows(1, r));
        let refs: Vec<&Angles> = runs.iter().collect();
        let mut t = PhaseTemplate::fit(&refs).unwrap();
        t.weights = vec![1e4];
        t
    }

    #[test]
    fn the_phase_follows_cycles_with_longer_holds() {
        let t = template();
        assert_eq!(t.phases(), 79);
        let mut tracker = t.tracker();
        // A cycle whose first hold is 6 frames longer: mid-ramp the frame
        // count is 6 ahead of the arm, the tracked phase is not.
        let stream: Vec<f64> = [cycle(16), cycle(10), cycle(12)].concat();
        let mut seen = Vec::new();
        for x in &stream {
            seen.push(tracker.observe(&t, Some(std::slice::from_ref(x))));
        }
        // Frame 16 + 15 is the middle of the first ramp, template phase 10 + 15 (about).
        let (cycle0, mid) = seen[31];
        assert_eq!(cycle0, 0);
        assert!(mid.abs_diff(25) <= 1, "phase {mid}");
        // Later cycles are counted and aligned.
        let (cycle1, mid1) = seen[86 + 10 + 15];
        assert_eq!(cycle1, 1);
        assert!(mid1.abs_diff(25) <= 1, "phase {mid1}");
        // The template's end is a blend of cycles ending a frame apart, so
        // the very last frame may already open the next cycle.
        assert_eq!(seen[seen.len() - 3].0, 2);
        assert!(seen.last().unwrap().0 <= 3);
    }

    #[test]
    fn frames_without_an_estimate_advance_the_phase() {
        let t = template();
        let mut tracker = t.tracker();
        let stream = cycle(10);
        let mut last = 0;
        for (k, x) in stream.iter().enumerate() {
            let e = (!(30..35).contains(&k)).then_some(std::slice::from_ref(x));
            last = tracker.observe(&t, e).1;
        }
        assert!(last.abs_diff(78) <= 2 || last <= 1, "phase {last}");
    }

    #[test]
    fn too_short_or_too_few_cycles_are_refused() {
        let a = Angles::from_rows(1, cycle(10));
        assert!(PhaseTemplate::fit(&[&a]).is_err());
        let short = Angles::from_rows(1, cycle(10)[..5].to_vec());
        assert!(PhaseTemplate::fit(&[&short, &short]).is_err());
        let two = Angles::from_rows(2, [cycle(10), cycle(10)].concat());
        assert!(PhaseTemplate::fit(&[&a, &two]).is_err());
        let mut bad = template();
        bad.step_penalty = f64::NAN;
        assert!(bad.check().is_err());
    }
}
