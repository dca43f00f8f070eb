//! How to fit a detector: the settings, the residual model's and the threshold
//! rule's choices as enums with the settings only each uses, and the check that
//! refuses bad settings before any data is read.
//!
//! The shape is settings → [`DetectorSettings::check`] →
//! [`CheckedDetectorSettings`] → `fit` (in [`crate::fit`]) → [`crate::Detector`].

use vistr_data::MaskCleanup;
use vistr_gp::gaussian::PhaseSettings;
use vistr_gp::{MeanUncertainty, MvgpSettings, OneStepConfig, UnifySettings, Window};

use crate::accumulate::Accumulation;
use crate::bootstrap::BootstrapSettings;
use crate::camera::CameraSettings;
use crate::error::SettingsError;
use crate::estimator::{EstimatorSettings, ResidualSource};
use crate::generator::GeneratorSettings;
use crate::image_channel::ImageChannelSettings;
use crate::threshold::ThresholdRule;

/// The bilinear terms of vistr's recommended tensor regression (the paper's model has 1).
pub const RECOMMENDED_TERMS: usize = 3;

/// How to fit a detector.
#[derive(Clone, Debug, PartialEq)]
pub struct DetectorSettings {
    /// The state estimator and its settings.
    pub estimator: EstimatorSettings,
    /// Where the residual model's estimates come from; `None`: the
    /// estimator's own choice ([`EstimatorSettings::default_source`]).
    pub residual_source: Option<ResidualSource>,
    /// The residual model and what only it uses.
    pub residuals: ResidualSettings,
    /// The tested statistic: each frame's `g_t` (the paper's), or evidence
    /// accumulated over frames.
    pub accumulation: Accumulation,
    /// The threshold rule, with the bootstrap's settings when it is the bootstrap.
    pub threshold: ThresholdSettings,
    /// The target false-alarm rate per frame (the paper's 0.005).
    pub alpha: f64,
    /// How runs of different lengths are brought onto one grid.
    pub unify: UnifySettings,
    /// Masks with fewer than `min` x the fewest, or more than `max` x the
    /// most foreground pixels seen in the fit runs are implausible.
    pub plausible_pixels: (f64, f64),
    /// What is done to every mask before the estimator sees it.
    pub cleanup: MaskCleanup,
    /// The camera's health checks and re-registration (`None`: none).
    pub camera: Option<CameraSettings>,
}

/// How the threshold is chosen, with the settings only the bootstrap uses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ThresholdSettings {
    /// The `χ²_J` quantile at `1 − α` (the paper's).
    Chi2,
    /// The empirical `1 − α` quantile of leave-one-run-out nominal statistics.
    Calibrated,
    /// The parametric bootstrap of the fit: at most `α` on new data with the bootstrap's
    /// confidence ([`crate::bootstrap`]).
    Bootstrap {
        /// How many refits, at what confidence.
        bootstrap: BootstrapSettings,
        /// The model of nominal residual cycles it draws from.
        generator: GeneratorSettings,
    },
}

impl ThresholdSettings {
    /// The bootstrap with its default settings: vistr's default rule.
    #[must_use]
    pub fn bootstrap() -> Self {
        Self::Bootstrap { bootstrap: BootstrapSettings::default(), generator: GeneratorSettings::default() }
    }

    /// The rule, as the model file records it.
    #[must_use]
    pub fn rule(&self) -> ThresholdRule {
        match self {
            Self::Chi2 => ThresholdRule::Chi2,
            Self::Calibrated => ThresholdRule::Calibrated,
            Self::Bootstrap { .. } => ThresholdRule::Bootstrap,
        }
    }
}

impl From<ThresholdRule> for ThresholdSettings {
    /// The rule with its default settings.
    fn from(rule: ThresholdRule) -> Self {
        match rule {
            ThresholdRule::Chi2 => Self::Chi2,
            ThresholdRule::Calibrated => Self::Calibrated,
            ThresholdRule::Bootstrap => Self::bootstrap(),
        }
    }
}

/// The residual model to fit, with the settings only it uses.
#[derive(Clone, Debug, PartialEq)]
pub enum ResidualSettings {
    /// The matrix-variate Gaussian process (ViSTR-GP), indexed by frame.
    Mvgp {
        /// Its maximum-likelihood fit.
        fit: MvgpSettings,
        /// Its one-step predictive's conditioning set (the paper's: every
        /// earlier frame of the cycle).
        window: Window,
        /// Whether `Ω̂` includes the uncertainty of the estimated prior mean.
        mean_uncertainty: MeanUncertainty,
    },
    /// One Gaussian for every frame (the paper's baselines).
    Iid,
    /// A Gaussian per phase of the cycle tracked from vision, not conditioned
    /// on the cycle's earlier residuals (so it does not follow a persistent
    /// deviation).
    Phase {
        /// Its fit.
        fit: PhaseSettings,
        /// The image-space channel, fused with the joint-space test (each
        /// calibrated at `α/2`); it is indexed by the same phase.
        image: Option<ImageChannelSettings>,
    },
}

impl ResidualSettings {
    /// The paper's MVGP with its defaults.
    pub fn mvgp() -> Self {
        Self::Mvgp { fit: MvgpSettings::default(), window: Window::All, mean_uncertainty: MeanUncertainty::Include }
    }

    /// The phase-indexed model with its defaults and no image channel.
    pub fn phase() -> Self {
        Self::phase_with(None)
    }

    /// The phase-indexed model with its defaults and `image` (`None`: no image channel).
    pub fn phase_with(image: Option<ImageChannelSettings>) -> Self {
        Self::Phase { fit: PhaseSettings::default(), image }
    }

    /// As `vistr fit --residuals` spells it.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Mvgp { .. } => "mvgp",
            Self::Iid => "iid",
            Self::Phase { .. } => "phase",
        }
    }

    /// The image channel's settings, if one is fitted.
    pub fn image(&self) -> Option<&ImageChannelSettings> {
        match self {
            Self::Phase { image, .. } => image.as_ref(),
            _ => None,
        }
    }

    /// The one-step configuration the fitted model is used with, scoring up
    /// to `extra_frames` past the fit grid.
    pub(crate) fn one_step(&self, extra_frames: usize) -> OneStepConfig {
        match *self {
            Self::Mvgp { window, mean_uncertainty, .. } => OneStepConfig { window, mean_uncertainty, extra_frames },
            _ => OneStepConfig { extra_frames, ..OneStepConfig::default() },
        }
    }
}

impl Default for DetectorSettings {
    /// vistr's recommended detector: the tensor regression with
    /// [`RECOMMENDED_TERMS`] bilinear terms, the phase-indexed residual model
    /// with the phase tracked from vision, and the multivariate CUSUM of its
    /// standardized innovations (`k = 0.5`), calibrated at `α = 0.005`
    /// (docs/detector.md says why).
    fn default() -> Self {
        Self {
            estimator: EstimatorSettings::tensor_regression(RECOMMENDED_TERMS),
            residuals: ResidualSettings::phase(),
            accumulation: Accumulation::Cusum { k: 0.5 },
            ..Self::paper()
        }
    }
}

impl DetectorSettings {
    /// The paper's method (ViSTR-GP): the tensor regression, the MVGP's
    /// one-step predictive conditioned on every earlier frame of the cycle,
    /// and each frame's `g_t` tested on its own, with vistr's honest
    /// residuals and leave-one-run-out calibration at `α = 0.005`.
    pub fn paper() -> Self {
        Self {
            estimator: EstimatorSettings::default(),
            residual_source: None,
            residuals: ResidualSettings::mvgp(),
            accumulation: Accumulation::PerFrame,
            threshold: ThresholdSettings::bootstrap(),
            alpha: 0.005,
            unify: UnifySettings::default(),
            plausible_pixels: (0.5, 1.5),
            cleanup: MaskCleanup::NONE,
            camera: Some(CameraSettings::default()),
        }
    }

    /// Checks every setting that needs no data; what depends on the fit runs
    /// (their number, the masks' size) is checked by the fit.
    ///
    /// # Errors
    /// The first setting out of its range, with its value.
    pub fn check(&self) -> Result<CheckedDetectorSettings, SettingsError> {
        if !(self.alpha > 0.0 && self.alpha < 1.0) {
            return Err(SettingsError::out_of_range("alpha", self.alpha, "must lie strictly between 0 and 1"));
        }
        self.accumulation.check()?;
        let (lo, hi) = self.plausible_pixels;
        if !(0.0..=1.0).contains(&lo) {
            return Err(SettingsError::out_of_range("plausible_pixels.0", lo, "must lie in [0, 1]"));
        }
        if !(hi >= 1.0 && hi.is_finite()) {
            return Err(SettingsError::out_of_range("plausible_pixels.1", hi, "must be finite and at least 1"));
        }
        self.cleanup.check()?;
        match &self.residuals {
            ResidualSettings::Mvgp { fit, .. } => {
                fit.check().map_err(SettingsError::Residuals)?;
            }
            ResidualSettings::Iid => {}
            ResidualSettings::Phase { fit, image } => {
                fit.check().map_err(SettingsError::Residuals)?;
                if let Some(image) = image {
                    image.check()?;
                }
            }
        }
        if let ThresholdSettings::Bootstrap { bootstrap, generator } = &self.threshold {
            bootstrap.check()?;
            generator.check()?;
        }
        if let Some(camera) = &self.camera {
            camera.check()?;
        }
        Ok(CheckedDetectorSettings(self.clone()))
    }

    /// The false-alarm budget of each channel: `α`, or `α/2` each when the
    /// image channel shares it.
    pub fn channel_alpha(&self) -> f64 {
        if self.residuals.image().is_some() { self.alpha / 2.0 } else { self.alpha }
    }
}

/// Settings that passed [`DetectorSettings::check`]: what `fit` takes.
#[derive(Clone, Debug, PartialEq)]
pub struct CheckedDetectorSettings(DetectorSettings);

impl CheckedDetectorSettings {
    /// The settings.
    pub fn settings(&self) -> &DetectorSettings {
        &self.0
    }
}

impl std::ops::Deref for CheckedDetectorSettings {
    type Target = DetectorSettings;

    fn deref(&self) -> &DetectorSettings {
        &self.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_pass_and_each_range_is_refused_with_its_value() {
        assert!(DetectorSettings::default().check().is_ok());
        assert!(DetectorSettings::paper().check().is_ok());
        let refused = |s: DetectorSettings| s.check().unwrap_err();
        assert_eq!(
            refused(DetectorSettings { alpha: 1.5, ..DetectorSettings::default() }),
            SettingsError::OutOfRange { name: "alpha", value: 1.5, reason: "must lie strictly between 0 and 1" }
        );
        assert!(matches!(
            refused(DetectorSettings { plausible_pixels: (0.5, 0.9), ..DetectorSettings::default() }),
            SettingsError::OutOfRange { name: "plausible_pixels.1", value: 0.9, .. }
        ));
        assert!(matches!(
            refused(DetectorSettings { accumulation: Accumulation::Cusum { k: -1.0 }, ..DetectorSettings::default() }),
            SettingsError::OutOfRange { name: "accumulation.k", value: -1.0, .. }
        ));
        let even = MaskCleanup { median_frames: 4, ..MaskCleanup::NONE };
        assert_eq!(
            refused(DetectorSettings { cleanup: even, ..DetectorSettings::default() }),
            SettingsError::Cleanup(vistr_data::EvenMedianWindow { median_frames: 4 })
        );
        let image = ImageChannelSettings { energy: 0.0, ..ImageChannelSettings::default() };
        let residuals = ResidualSettings::Phase { fit: PhaseSettings::default(), image: Some(image) };
        assert!(matches!(
            refused(DetectorSettings { residuals, ..DetectorSettings::default() }),
            SettingsError::OutOfRange { name: "image.energy", value: 0.0, .. }
        ));
        let fit = MvgpSettings { max_iters: 0, ..MvgpSettings::default() };
        let residuals = ResidualSettings::Mvgp { fit, window: Window::All, mean_uncertainty: MeanUncertainty::Include };
        assert!(matches!(
            refused(DetectorSettings { residuals, ..DetectorSettings::paper() }),
            SettingsError::Residuals(_)
        ));
    }

    #[test]
    fn the_bootstrap_settings_are_checked_only_for_the_bootstrap_rule() {
        let bootstrap = BootstrapSettings { draws: 5, ..BootstrapSettings::default() };
        let threshold = ThresholdSettings::Bootstrap { bootstrap, generator: GeneratorSettings::default() };
        let settings = DetectorSettings { threshold, ..DetectorSettings::default() };
        assert!(matches!(settings.check(), Err(SettingsError::OutOfRange { name: "bootstrap.draws", value: 5.0, .. })));
        assert!(DetectorSettings { threshold: ThresholdSettings::Calibrated, ..settings }.check().is_ok());
        assert_eq!(ThresholdSettings::from(ThresholdRule::Bootstrap), ThresholdSettings::bootstrap());
        assert_eq!(ThresholdSettings::bootstrap().rule(), ThresholdRule::Bootstrap);
    }
}
