//! The alarm threshold on the one-step statistic `g_t`.
//!
//! Two rules: the `1 − α` quantile of `χ²_J` (what the statistic follows if the
//! residual model is right), and a threshold calibrated on nominal data so
//! that the empirical false-alarm rate is `α` (the paper's protocol for
//! comparing methods at equal false-alarm rates; it absorbs heavy tails the
//! Gaussian model does not have). The calibration statistics must come from
//! runs the residual model was not fitted on: see [`crate::fit`].

use serde::{Deserialize, Serialize};

use crate::error::{DetectError, Result};

/// How the threshold is chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum ThresholdRule {
    /// The `χ²_J` quantile at `1 − α`.
    Chi2,
    /// The empirical `1 − α` quantile of leave-one-run-out nominal statistics.
    #[default]
    Calibrated,
}

impl ThresholdRule {
    /// As `--threshold` spells it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Chi2 => "chi2",
            Self::Calibrated => "calibrated",
        }
    }
}

/// The threshold in force, and where it came from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Threshold {
    /// The rule that chose `value`.
    pub rule: ThresholdRule,
    /// The target false-alarm rate per frame.
    pub alpha: f64,
    /// An alarm is raised when `g_t > value`.
    pub value: f64,
    /// The `χ²_J` quantile at `1 − α`, for reference whatever the rule.
    pub chi2: f64,
    /// The calibration statistics' summary (always computed).
    pub calibration: Calibration,
}

/// What the leave-one-run-out nominal statistics say.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    /// The number of statistics.
    pub frames: usize,
    /// Their empirical `1 − α` quantile.
    pub quantile: f64,
    /// The share of them above the `χ²_J` quantile (should be about `α`).
    pub rate_above_chi2: f64,
}

impl Threshold {
    /// Chooses the threshold for `joints` joints by `rule` from `statistics`
    /// (nominal, held out from the residual model).
    ///
    /// # Errors
    /// `α` outside (0, 1), no joints, or too few finite statistics to estimate
    /// the quantile (fewer than `1/α`).
    pub fn choose(rule: ThresholdRule, alpha: f64, joints: usize, statistics: &[f64]) -> Result<Self> {
        let chi2 = vistr_gp::chi2_threshold(alpha, joints)?;
        let mut finite: Vec<f64> = statistics.iter().copied().filter(|g| g.is_finite()).collect();
        if (finite.len() as f64) < 1.0 / alpha {
            return Err(DetectError::InvalidSetting {
                name: "alpha",
                value: alpha.to_string(),
                reason: "needs at least 1/alpha nominal calibration frames to estimate the quantile",
            });
        }
        let quantile = empirical_quantile(&mut finite, alpha);
        let above = finite.iter().filter(|&&g| g > chi2).count();
        let calibration =
            Calibration { frames: finite.len(), quantile, rate_above_chi2: above as f64 / finite.len() as f64 };
        let value = match rule {
            ThresholdRule::Chi2 => chi2,
            ThresholdRule::Calibrated => quantile,
        };
        Ok(Self { rule, alpha, value, chi2, calibration })
    }

    /// Whether `g` raises an alarm.
    #[inline]
    pub fn alarm(&self, g: f64) -> bool {
        g > self.value
    }
}

/// The smallest value `q` of the sample with at most `⌊α n⌋` values above it,
/// so that flagging `g > q` flags at most a share `α` of the sample.
fn empirical_quantile(values: &mut [f64], alpha: f64) -> f64 {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    let above = ((alpha * n as f64).floor() as usize).min(n - 1);
    values[n - 1 - above]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_quantile_flags_at_most_alpha() {
        let values: Vec<f64> = (0..1000).map(|i| i as f64).collect();
        let t = Threshold::choose(ThresholdRule::Calibrated, 0.01, 6, &values).unwrap();
        // Ten values (990..=999) lie above 989.
        assert!((t.value - 989.0).abs() < 1e-12);
        assert_eq!(values.iter().filter(|&&g| t.alarm(g)).count(), 10);
        assert_eq!(t.calibration.frames, 1000);
        // scipy.stats.chi2.isf(0.01, 6) = 16.811893829770927
        assert!((t.chi2 - 16.811893829770927).abs() < 1e-9);
        let c = Threshold::choose(ThresholdRule::Chi2, 0.01, 6, &values).unwrap();
        assert!((c.value - c.chi2).abs() < 1e-15);
    }

    #[test]
    fn too_few_statistics_are_refused() {
        assert!(Threshold::choose(ThresholdRule::Calibrated, 0.005, 6, &[1.0; 100]).is_err());
        assert!(Threshold::choose(ThresholdRule::Chi2, 1.5, 6, &[1.0; 100]).is_err());
    }
}
