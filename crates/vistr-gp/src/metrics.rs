//! The paper's goodness-of-fit metrics and the χ² decision threshold.
//!
//! Over the `T` frames of a cycle scored by a one-step predictor, with
//! predictive `N(m̂_t, Σ̂_t)` (Section 6 of the paper):
//!
//! - `NLL = (1/T) Σ_t [½ log|2π Σ̂_t| + ½ (r_t − m̂_t)ᵀ Σ̂_t⁻¹ (r_t − m̂_t)]`,
//! - `log-VOL = (1/T) Σ_t ½ log|Σ̂_t|`,
//! - `g_t = (r_t − m̂_t)ᵀ Σ⁻¹ (r_t − m̂_t) / Ω̂_t`, which is the same
//!   quadratic form as in the NLL since `Σ̂_t = Ω̂_t Σ`.

use faer::MatRef;
use statrs::distribution::{ChiSquared, ContinuousCDF};

use crate::error::{GpError, Result};
use crate::predictive::{FrameScore, OneStepPredictor};

/// NLL and log-VOL of a run of frames.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Metrics {
    /// Mean per-frame negative log-likelihood.
    pub nll: f64,
    /// Mean per-frame `½ log|Σ̂_t|`.
    pub log_vol: f64,
    /// Number of frames averaged.
    pub frames: usize,
}

impl Metrics {
    /// Averages frame scores; `None` for an empty slice.
    pub fn from_scores(scores: &[FrameScore]) -> Option<Self> {
        if scores.is_empty() {
            return None;
        }
        let n = scores.len() as f64;
        Some(Self {
            nll: scores.iter().map(|s| s.nll).sum::<f64>() / n,
            log_vol: scores.iter().map(|s| s.half_log_det).sum::<f64>() / n,
            frames: scores.len(),
        })
    }
}

/// Resets `predictor` and scores every row of `cycle` (`T × J`, one frame a
/// row) in order.
///
/// # Errors
/// The first error of [`OneStepPredictor::step`].
pub fn score_cycle(predictor: &mut dyn OneStepPredictor, cycle: MatRef<'_, f64>) -> Result<Vec<FrameScore>> {
    predictor.reset();
    let mut row = vec![0.0; cycle.ncols()];
    (0..cycle.nrows())
        .map(|t| {
            for (c, x) in row.iter_mut().enumerate() {
                *x = cycle[(t, c)];
            }
            predictor.step(&row)
        })
        .collect()
}

/// The per-frame alarm threshold `g̃_α`: the `1 − α` quantile of `χ²_J`
/// (inverse CDF, so no `1 − cdf` cancellation).
///
/// # Errors
/// [`GpError::InvalidSetting`] unless `0 < α < 1` and `J ≥ 1`.
pub fn chi2_threshold(alpha: f64, joints: usize) -> Result<f64> {
    if !(alpha > 0.0 && alpha < 1.0) {
        return Err(GpError::InvalidSetting {
            name: "alpha",
            value: alpha,
            reason: "must lie strictly between 0 and 1",
        });
    }
    let chi2 = ChiSquared::new(joints as f64).map_err(|_| GpError::InvalidSetting {
        name: "joints",
        value: joints as f64,
        reason: "must be at least 1",
    })?;
    Ok(chi2.inverse_cdf(1.0 - alpha))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn threshold_matches_scipy() {
        // scipy.stats.chi2.isf(0.005, 6) = 18.547584178511087
        let g = chi2_threshold(0.005, 6).unwrap();
        assert!((g - 18.547584178511087).abs() < 1e-8, "{g}");
        assert!(chi2_threshold(0.0, 6).is_err());
        assert!(chi2_threshold(0.005, 0).is_err());
    }

    #[test]
    fn metrics_average_the_terms() {
        let s = |nll, h| FrameScore { frame: 0, mahalanobis: 0.0, half_log_det: h, nll };
        let m = Metrics::from_scores(&[s(1.0, -2.0), s(3.0, -4.0)]).unwrap();
        assert_eq!((m.nll, m.log_vol, m.frames), (2.0, -3.0, 2));
        assert!(Metrics::from_scores(&[]).is_none());
    }
}
