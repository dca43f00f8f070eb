//! The alarm threshold on the tested statistic.
//!
//! Three rules: the `1 − α` quantile of `χ²_J` (what the per-frame statistic
//! follows if the residual model is right); the empirical `1 − α` quantile of
//! leave-one-run-out nominal statistics (the paper's protocol for comparing
//! methods at equal false-alarm rates; it absorbs heavy tails the Gaussian
//! model does not have, but rests on a few fit cycles); and vistr's default,
//! a parametric bootstrap of the whole fit ([`crate::bootstrap`]) that holds
//! the false-alarm rate on new data at or below `α` with a stated confidence.
//! The leave-one-run-out statistics are always computed, and the share of
//! them above the threshold in force is kept as a check.

use serde::{Deserialize, Serialize};

use crate::bootstrap::BootstrapSummary;
use crate::error::{FitDataError, Result, SettingsError};
use crate::quantile::empirical_quantile;

/// How the threshold is chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum ThresholdRule {
    /// The `χ²_J` quantile at `1 − α`.
    Chi2,
    /// The empirical `1 − α` quantile of leave-one-run-out nominal statistics.
    Calibrated,
    /// The parametric bootstrap of the fit: at most `α` on new data with the
    /// bootstrap's confidence ([`crate::bootstrap`]).
    #[default]
    Bootstrap,
}

impl ThresholdRule {
    /// As `--threshold` spells it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Chi2 => "chi2",
            Self::Calibrated => "calibrated",
            Self::Bootstrap => "bootstrap",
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
    /// What the bootstrap found, under [`ThresholdRule::Bootstrap`].
    pub bootstrap: Option<BootstrapSummary>,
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
    /// The share of them above the threshold in force.
    pub rate_above_threshold: f64,
}

impl Threshold {
    /// Chooses the threshold for `joints` joints by `rule` from `statistics`
    /// (nominal, held out from the residual model).
    ///
    /// # Errors
    /// `α` outside (0, 1), no joints, too few finite statistics to estimate
    /// the quantile (fewer than `1/α`), or [`ThresholdRule::Bootstrap`],
    /// which needs the fit ([`Threshold::bootstrapped`]).
    pub fn choose(rule: ThresholdRule, alpha: f64, joints: usize, statistics: &[f64]) -> Result<Self> {
        let (chi2, calibration, finite) = Self::calibrate(alpha, joints, statistics)?;
        let value = match rule {
            ThresholdRule::Chi2 => chi2,
            ThresholdRule::Calibrated => calibration.quantile,
            ThresholdRule::Bootstrap => {
                return Err(SettingsError::BootstrapOutsideFit.into());
            }
        };
        let calibration = Calibration { rate_above_threshold: share_above(&finite, value), ..calibration };
        Ok(Self { rule, alpha, value, chi2, calibration, bootstrap: None })
    }

    /// The bootstrap's threshold `value` and summary, with the
    /// leave-one-run-out `statistics` kept as a check.
    ///
    /// # Errors
    /// As [`Threshold::choose`], and a non-finite `value`.
    pub fn bootstrapped(
        alpha: f64,
        joints: usize,
        statistics: &[f64],
        value: f64,
        summary: BootstrapSummary,
    ) -> Result<Self> {
        if !value.is_finite() {
            return Err(FitDataError::NonFinite { what: "the bootstrap threshold" }.into());
        }
        let (chi2, calibration, finite) = Self::calibrate(alpha, joints, statistics)?;
        let calibration = Calibration { rate_above_threshold: share_above(&finite, value), ..calibration };
        Ok(Self { rule: ThresholdRule::Bootstrap, alpha, value, chi2, calibration, bootstrap: Some(summary) })
    }

    /// The `χ²` quantile, the calibration summary and the finite statistics.
    fn calibrate(alpha: f64, joints: usize, statistics: &[f64]) -> Result<(f64, Calibration, Vec<f64>)> {
        let chi2 = vistr_gp::chi2_threshold(alpha, joints)?;
        let mut finite: Vec<f64> = statistics.iter().copied().filter(|g| g.is_finite()).collect();
        if (finite.len() as f64) < 1.0 / alpha {
            return Err(FitDataError::TooFew {
                what: "nominal calibration frames (1/alpha) to estimate the quantile",
                need: (1.0 / alpha).ceil() as usize,
                got: finite.len(),
            }
            .into());
        }
        let quantile = empirical_quantile(&mut finite, alpha);
        let rate_above_chi2 = share_above(&finite, chi2);
        let calibration =
            Calibration { frames: finite.len(), quantile, rate_above_chi2, rate_above_threshold: f64::NAN };
        Ok((chi2, calibration, finite))
    }

    /// Whether `g` raises an alarm.
    #[inline]
    pub fn alarm(&self, g: f64) -> bool {
        g > self.value
    }
}

/// The share of `values` above `h`.
fn share_above(values: &[f64], h: f64) -> f64 {
    values.iter().filter(|&&g| g > h).count() as f64 / values.len().max(1) as f64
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
        // The bootstrap needs the fit.
        assert!(Threshold::choose(ThresholdRule::Bootstrap, 0.01, 6, &[1.0; 1000]).is_err());
    }
}
