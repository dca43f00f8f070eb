//! A phase-indexed Gaussian residual model: every frame of the cycle has its
//! own mean and per-joint spread, and the predictive never conditions on the
//! current cycle's residuals.
//!
//! For replications `r^i` (`T_i × J`, one cycle each), at phase `p`:
//!
//! - `m(p)` is the mean over the replications that reach `p`;
//! - `v_j(p)` is the pooled within-phase variance over the phases
//!   `p − w ..= p + w` (each around its own mean, `n_q − 1` degrees of
//!   freedom each): heteroscedastic where the motion is fast, smooth over
//!   phase;
//! - the phase of a live frame is itself uncertain by about `σ_φ` frames
//!   (it is tracked, not known), so `v_j(p)` gains `(∂m_j/∂p)² σ_φ²`, the
//!   mean's slope over phase (from `m` smoothed over `p ± 2`) times that
//!   uncertainty: where the mean changes fast, a phase a frame off is a large
//!   residual, more than a handful of fit cycles can show;
//! - a floor keeps joints the camera does not resolve (spread far below the
//!   others') from dominating the test with their slow drifts:
//!   `v_j(p) ≥ (f · s̄)²`, `s̄` the root-mean-square spread over joints and
//!   phases;
//! - the predictive is `N(m(p), D_p C D_p)`, `D_p = diag(√(v(p)(1 + 1/n_p)))`
//!   (the `1/n_p` for the estimated mean), `C` the correlation matrix of the
//!   standardized residuals pooled over all frames.
//!
//! Unlike the MVGP's one-step predictive, a smooth persistent deviation does
//! not move this predictive: it is visible for as long as it lasts.

use std::sync::Arc;

use faer::Mat;

use crate::dense::RowMajor;
use crate::error::{GpError, Result};
use crate::predictive::{
    FrameScore, OneStepConfig, OneStepPredictor, Prediction, PredictorState, ResidualModel, SigmaFactor,
};

/// What [`GpError::NotPositiveDefinite`] calls `C`.
const CORRELATION: &str = "the standardized residuals' correlation C";

/// How a [`PhaseIndexed`] model is fitted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhaseSettings {
    /// `w`: the variance at phase `p` is pooled over `p − w ..= p + w`.
    pub smoothing: usize,
    /// `f`: no joint's spread is taken below `f` times the root-mean-square spread.
    pub floor_fraction: f64,
    /// `σ_φ`: the uncertainty of a live frame's phase, in frames.
    pub phase_sd: f64,
}

impl Default for PhaseSettings {
    /// `w = 5` frames, `f = 0.1`, `σ_φ = 2` frames.
    fn default() -> Self {
        Self { smoothing: 5, floor_fraction: 0.1, phase_sd: 2.0 }
    }
}

/// Settings that passed [`PhaseSettings::check`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CheckedPhaseSettings(PhaseSettings);

/// The fitted phase-indexed model.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct PhaseIndexed {
    /// `P × J` row-major: `m(p)`.
    mean: Vec<f64>,
    /// `P × J` row-major: the predictive sd `√(v(p)(1 + 1/n_p))`.
    sd: Vec<f64>,
    /// `C`, the correlation of the standardized residuals.
    correlation: RowMajor,
    /// Replications per phase.
    counts: Vec<usize>,
    /// The sd floor applied, per joint the same.
    floor: f64,
    joints: usize,
}

impl PhaseSettings {
    /// Checks every field.
    ///
    /// # Errors
    /// [`GpError::InvalidSetting`] naming the first bad field: a negative or
    /// non-finite `floor_fraction` or `phase_sd`.
    pub fn check(&self) -> Result<CheckedPhaseSettings> {
        for (name, value) in [("floor_fraction", self.floor_fraction), ("phase_sd", self.phase_sd)] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(GpError::InvalidSetting { name, value, reason: "must be finite and non-negative" });
            }
        }
        Ok(CheckedPhaseSettings(*self))
    }
}

impl CheckedPhaseSettings {
    /// The settings.
    pub fn settings(&self) -> &PhaseSettings {
        &self.0
    }

    /// Fits to replications (`T_i × J`, lengths may differ; phase `p` is row `p`).
    ///
    /// Phases reached by fewer than two replications are dropped; past the
    /// last phase the predictive holds its last value.
    ///
    /// # Errors
    /// [`GpError::TooFewReplications`] for fewer than 2 replications,
    /// [`GpError::ReplicationJoints`] for differing joint counts,
    /// [`GpError::NonFiniteReplication`] for a non-finite value,
    /// [`GpError::NoJoints`], [`GpError::TooFewFrames`] if no frame is reached
    /// by two replications, [`GpError::NotPositiveDefinite`] for a singular
    /// correlation.
    pub fn fit(&self, replications: &[Mat<f64>]) -> Result<PhaseIndexed> {
        let settings = &self.0;
        if replications.len() < 2 {
            return Err(GpError::TooFewReplications { got: replications.len(), need: 2 });
        }
        let j = crate::data::checked_joints(replications)?;
        // Phases reached by at least two replications.
        let mut lengths: Vec<usize> = replications.iter().map(|r| r.nrows()).collect();
        lengths.sort_unstable();
        let phases = lengths[lengths.len() - 2];
        if j == 0 {
            return Err(GpError::NoJoints);
        }
        if phases == 0 {
            return Err(GpError::TooFewFrames { got: 0, need: 1 });
        }
        let counts: Vec<usize> = (0..phases).map(|p| replications.iter().filter(|r| r.nrows() > p).count()).collect();

        let mut mean = vec![0.0; phases * j];
        let mut squares = vec![0.0; phases * j];
        for r in replications {
            for p in 0..phases.min(r.nrows()) {
                for c in 0..j {
                    mean[p * j + c] += r[(p, c)] / counts[p] as f64;
                }
            }
        }
        for r in replications {
            for p in 0..phases.min(r.nrows()) {
                for c in 0..j {
                    squares[p * j + c] += (r[(p, c)] - mean[p * j + c]).powi(2);
                }
            }
        }
        let w = settings.smoothing;
        let mut variance = vec![0.0; phases * j];
        for p in 0..phases {
            let window = p.saturating_sub(w)..(p + w + 1).min(phases);
            let dof: usize = window.clone().map(|q| counts[q] - 1).sum();
            for c in 0..j {
                let sum: f64 = window.clone().map(|q| squares[q * j + c]).sum();
                variance[p * j + c] = sum / dof as f64;
            }
        }
        // The mean's slope over phase, from the mean smoothed over p ± 2.
        let smoothed: Vec<f64> = (0..phases * j)
            .map(|k| {
                let (p, c) = (k / j, k % j);
                let window = p.saturating_sub(2)..(p + 3).min(phases);
                let n = window.len() as f64;
                window.map(|q| mean[q * j + c]).sum::<f64>() / n
            })
            .collect();
        for p in 0..phases {
            let (before, after) = (p.saturating_sub(1), (p + 1).min(phases - 1));
            if after == before {
                continue;
            }
            for c in 0..j {
                let slope = (smoothed[after * j + c] - smoothed[before * j + c]) / (after - before) as f64;
                variance[p * j + c] += (slope * settings.phase_sd).powi(2);
            }
        }
        let typical = (variance.iter().sum::<f64>() / variance.len() as f64).sqrt();
        let floor = settings.floor_fraction * typical;
        let floored: Vec<f64> = variance.iter().map(|v| v.max(floor * floor).max(f64::MIN_POSITIVE)).collect();

        // Correlation of the standardized residuals, pooled over every frame.
        let mut cov = Mat::<f64>::zeros(j, j);
        let mut z = vec![0.0; j];
        for r in replications {
            for p in 0..phases.min(r.nrows()) {
                for c in 0..j {
                    z[c] = (r[(p, c)] - mean[p * j + c]) / floored[p * j + c].sqrt();
                }
                for a in 0..j {
                    for b in 0..=a {
                        cov[(a, b)] += z[a] * z[b];
                    }
                }
            }
        }
        let diag: Vec<f64> = (0..j).map(|a| cov[(a, a)].max(f64::MIN_POSITIVE).sqrt()).collect();
        let correlation = Mat::from_fn(j, j, |a, b| {
            if a == b {
                1.0
            } else {
                let (hi, lo) = if a > b { (a, b) } else { (b, a) };
                cov[(hi, lo)] / (diag[a] * diag[b])
            }
        });
        SigmaFactor::new(&correlation, CORRELATION)?;

        let sd = floored.iter().enumerate().map(|(k, v)| (v * (1.0 + 1.0 / counts[k / j] as f64)).sqrt()).collect();
        Ok(PhaseIndexed { mean, sd, correlation: RowMajor::from_mat(correlation.as_ref()), counts, floor, joints: j })
    }
}

impl PhaseIndexed {
    /// `P`, the number of fitted phases.
    pub fn phases(&self) -> usize {
        self.counts.len()
    }

    /// `m(p)` (the last phase's past the end).
    pub fn mean(&self, phase: usize) -> &[f64] {
        let p = phase.min(self.phases() - 1);
        &self.mean[p * self.joints..(p + 1) * self.joints]
    }

    /// The predictive sd per joint at `phase` (the last phase's past the end).
    pub fn sd(&self, phase: usize) -> &[f64] {
        let p = phase.min(self.phases() - 1);
        &self.sd[p * self.joints..(p + 1) * self.joints]
    }

    /// `C`, the correlation of the standardized residuals.
    pub fn correlation(&self) -> Mat<f64> {
        self.correlation.to_mat()
    }

    /// The sd floor that was applied.
    pub fn floor(&self) -> f64 {
        self.floor
    }

    /// Replications that reach `phase`.
    pub fn count(&self, phase: usize) -> usize {
        self.counts[phase.min(self.phases() - 1)]
    }

    /// The most replications at any phase.
    pub fn replications(&self) -> usize {
        self.counts.first().copied().unwrap_or(0)
    }

    /// A predictor for a new cycle, scoring up to `config.extra_frames` frames
    /// past the last phase (the rest of `config` is not used: the model does
    /// not condition on the cycle, and its spread already includes the
    /// uncertainty of each phase's mean).
    ///
    /// # Errors
    /// [`GpError::NotPositiveDefinite`] if `C` is not positive definite (only
    /// possible for a value deserialised from elsewhere).
    pub fn one_step(&self, config: &OneStepConfig) -> Result<PhasePredictor> {
        let factor = SigmaFactor::new(&self.correlation(), CORRELATION)?;
        Ok(PhasePredictor {
            model: Arc::new(self.clone()),
            factor: Arc::new(factor),
            horizon: self.phases() + config.extra_frames,
            frame: 0,
            scratch: vec![0.0; self.joints],
        })
    }
}

/// One-step predictor of the phase-indexed model: frame `t` of the cycle is
/// predicted by phase `t`, whatever came before.
#[derive(Debug, Clone)]
pub struct PhasePredictor {
    model: Arc<PhaseIndexed>,
    factor: Arc<SigmaFactor>,
    horizon: usize,
    frame: usize,
    scratch: Vec<f64>,
}

impl PhasePredictor {
    fn check_horizon(&self) -> Result<()> {
        if self.frame >= self.horizon {
            return Err(GpError::FrameOutOfRange { frame: self.frame, horizon: self.horizon });
        }
        Ok(())
    }
}

impl OneStepPredictor for PhasePredictor {
    fn joints(&self) -> usize {
        self.model.joints
    }

    fn next_frame(&self) -> usize {
        self.frame
    }

    fn reset(&mut self) {
        self.frame = 0;
    }

    fn predict(&self) -> Result<Prediction> {
        self.check_horizon()?;
        let (mean, sd) = (self.model.mean(self.frame), self.model.sd(self.frame));
        let c = &self.model.correlation;
        let j = self.model.joints;
        let sigma = Mat::from_fn(j, j, |a, b| sd[a] * sd[b] * c.row(a)[b]);
        Ok(Prediction { frame: self.frame, mean: mean.to_vec(), omega: 1.0, sigma })
    }

    fn step(&mut self, residual: &[f64]) -> Result<FrameScore> {
        let j = self.model.joints;
        if residual.len() != j {
            return Err(GpError::DimensionMismatch { expected: j, got: residual.len() });
        }
        self.check_horizon()?;
        let (mean, sd) = (self.model.mean(self.frame), self.model.sd(self.frame));
        for (((u, r), m), s) in self.scratch.iter_mut().zip(residual).zip(mean).zip(sd) {
            *u = (r - m) / s;
        }
        let g = self.factor.quadratic_in_place(&mut self.scratch);
        let mut score = self.factor.score(self.frame, g, 1.0);
        // |D C D| = |C| Π s_j².
        let log_sd: f64 = sd.iter().map(|s| s.ln()).sum();
        score.half_log_det += log_sd;
        score.nll += log_sd;
        self.frame += 1;
        Ok(score)
    }

    fn skip(&mut self) -> Result<()> {
        self.check_horizon()?;
        self.frame += 1;
        Ok(())
    }

    fn state(&self) -> PredictorState {
        PredictorState { frame: self.frame, observed: 0, history: Vec::new() }
    }

    fn restore(&mut self, state: PredictorState) -> Result<()> {
        if !state.history.is_empty() || state.frame > self.horizon {
            return Err(state.mismatch(Some(self.horizon), 0));
        }
        self.frame = state.frame;
        Ok(())
    }
}

impl ResidualModel for PhaseIndexed {
    fn joints(&self) -> usize {
        self.joints
    }

    /// Uses `config.extra_frames` only (there is no conditioning set).
    fn predictor(&self, config: &OneStepConfig) -> Result<Box<dyn OneStepPredictor>> {
        Ok(Box::new(self.one_step(config)?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};

    /// Replications with mean `sin`, sd growing with phase, joints 0 and 1
    /// correlated 0.6, joint 2 independent and nearly constant.
    fn sample(n: usize, t: usize, rng: &mut ChaCha8Rng) -> Vec<Mat<f64>> {
        (0..n)
            .map(|i| {
                let mut m = Mat::zeros(t + i % 3, 3);
                for p in 0..m.nrows() {
                    let (a, b, c): (f64, f64, f64) =
                        (StandardNormal.sample(rng), StandardNormal.sample(rng), StandardNormal.sample(rng));
                    let sd = 0.5 + p as f64 / t as f64;
                    m[(p, 0)] = (p as f64 * 0.1).sin() + sd * a;
                    m[(p, 1)] = -1.0 + sd * (0.6 * a + 0.8 * b);
                    m[(p, 2)] = 1e-6 * c;
                }
                m
            })
            .collect()
    }

    #[test]
    fn recovers_mean_spread_and_correlation() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let reps = sample(400, 60, &mut rng);
        let model = PhaseSettings { phase_sd: 0.0, ..PhaseSettings::default() }.check().unwrap().fit(&reps).unwrap();
        // Lengths 60, 61, 62: phase 61 is reached by a third of them.
        assert_eq!(model.phases(), 62);
        for p in [0, 30, 59] {
            let sd = 0.5 + p as f64 / 60.0;
            assert!((model.mean(p)[0] - (p as f64 * 0.1).sin()).abs() < 4.0 * sd / 20.0, "phase {p}");
            assert!((model.mean(p)[1] + 1.0).abs() < 4.0 * sd / 20.0);
            // Pooled over 11 phases of 400: a few percent; the smoothing window
            // spans a sd change of at most 10/60.
            assert!((model.sd(p)[0] / sd - 1.0).abs() < 0.12, "phase {p}: {}", model.sd(p)[0]);
        }
        let c = model.correlation();
        assert!((c[(0, 1)] - 0.6).abs() < 0.03, "{:?}", c[(0, 1)]);
        // Joint 2's spread is floored at a tenth of the typical one.
        assert!(model.sd(30)[2] >= model.floor() && model.floor() > 0.05);
        assert!(c[(0, 2)].abs() < 0.01);
    }

    #[test]
    fn fresh_cycles_score_chi_square() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let reps = sample(30, 200, &mut rng);
        let model = PhaseSettings { floor_fraction: 0.0, phase_sd: 0.0, ..PhaseSettings::default() }
            .check()
            .unwrap()
            .fit(&reps)
            .unwrap();
        let fresh = sample(30, 200, &mut rng);
        let mut predictor = model.one_step(&OneStepConfig::default()).unwrap();
        let (mut sum, mut above, mut count) = (0.0, 0usize, 0usize);
        // chi^2_3 95% quantile.
        let q95 = 7.814727903251178;
        for r in &fresh {
            predictor.reset();
            for p in 0..model.phases().min(r.nrows()) {
                let row: Vec<f64> = (0..3).map(|c| r[(p, c)]).collect();
                let g = predictor.step(&row).unwrap().mahalanobis;
                sum += g;
                above += usize::from(g > q95);
                count += 1;
            }
        }
        // Joint 2 is nearly noiseless: 2 informative joints plus a third of
        // unit variance after standardization.
        let mean = sum / count as f64;
        assert!((mean - 3.0).abs() < 0.25, "mean {mean}");
        let share = above as f64 / count as f64;
        assert!((share - 0.05).abs() < 0.015, "share {share}");
    }

    #[test]
    fn the_predictive_ignores_the_cycle_so_far() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let model = PhaseSettings::default().check().unwrap().fit(&sample(10, 50, &mut rng)).unwrap();
        let mut p = model.one_step(&OneStepConfig { extra_frames: 2, ..OneStepConfig::default() }).unwrap();
        let before = p.predict().unwrap();
        for _ in 0..5 {
            p.step(&[10.0, 10.0, 10.0]).unwrap();
        }
        p.reset();
        assert_eq!(p.predict().unwrap().mean, before.mean);
        for _ in 0..5 {
            p.step(&[10.0, 10.0, 10.0]).unwrap();
        }
        assert_eq!(p.predict().unwrap().mean, model.mean(5).to_vec());
        // Past the last phase it holds; past the horizon it refuses.
        p.reset();
        for _ in 0..model.phases() + 2 {
            p.skip().unwrap();
        }
        assert!(p.predict().is_err() && p.skip().is_err());
    }

    #[test]
    fn bad_input_is_refused() {
        let fit = PhaseSettings::default().check().unwrap();
        let one = vec![Mat::<f64>::zeros(5, 2)];
        assert_eq!(fit.fit(&one).unwrap_err(), GpError::TooFewReplications { got: 1, need: 2 });
        let mixed = vec![Mat::<f64>::zeros(5, 2), Mat::<f64>::zeros(5, 3)];
        assert_eq!(fit.fit(&mixed).unwrap_err(), GpError::ReplicationJoints { replication: 1, expected: 2, got: 3 });
        let mut nan = vec![Mat::<f64>::zeros(5, 2), Mat::<f64>::zeros(5, 2)];
        nan[1][(3, 1)] = f64::NAN;
        assert!(matches!(
            fit.fit(&nan).unwrap_err(),
            GpError::NonFiniteReplication { replication: 1, frame: 3, joint: 1, value } if value.is_nan()
        ));
        let bad = PhaseSettings { floor_fraction: -1.0, ..PhaseSettings::default() };
        assert_eq!(
            bad.check().unwrap_err(),
            GpError::InvalidSetting { name: "floor_fraction", value: -1.0, reason: "must be finite and non-negative" }
        );
    }

    #[test]
    fn the_spread_grows_with_the_slope_of_the_mean_times_the_phase_uncertainty() {
        // A noiseless ramp of slope 0.1 per frame in joint 0 and a constant in
        // joint 1, with a little noise in both.
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let reps: Vec<Mat<f64>> = (0..50)
            .map(|_| {
                Mat::from_fn(40, 2, |p, c| {
                    let e: f64 = StandardNormal.sample(&mut rng);
                    0.01 * e + if c == 0 { 0.1 * p as f64 } else { 0.0 }
                })
            })
            .collect();
        let settings = PhaseSettings { floor_fraction: 0.0, phase_sd: 2.0, ..PhaseSettings::default() };
        let model = settings.check().unwrap().fit(&reps).unwrap();
        // sd ≈ √(0.01² + (0.1 · 2)²) ≈ 0.2 on the ramp, 0.01 on the constant.
        assert!((model.sd(20)[0] - 0.2).abs() < 0.01, "{}", model.sd(20)[0]);
        assert!((model.sd(20)[1] - 0.01).abs() < 0.002, "{}", model.sd(20)[1]);
        assert!(PhaseSettings { phase_sd: f64::NAN, ..settings }.check().is_err());
    }
}
