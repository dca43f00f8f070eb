//! The threshold by a parametric bootstrap of the whole fit.
//!
//! A detector's false-alarm rate on new data depends on two draws: the new
//! cycles, and the few fit cycles its residual model was estimated from. The
//! second is fixed once the detector is fitted, and it is the larger one: a
//! per-phase mean estimated from five cycles is off by about `0.45` spreads
//! at every phase, the same in every later cycle, and an accumulating test
//! adds that error up. So the same cell and settings gave thresholds that
//! differ threefold between two recordings, and holdout false-alarm rates of
//! 0.002 to 0.011 at a calibrated `α = 0.005`.
//!
//! The bootstrap repeats the fit (after Gandy & Kvaløy, "Guaranteed
//! conditional performance of control charts via bootstrap methods", Scand.
//! J. Stat. 40, 2013): with the [`CycleGenerator`] fitted on the residual
//! cycles standing in for the cell, each of `draws` draws simulates as many
//! fit cycles as the detector had, refits the residual model on them exactly
//! as the detector's was fitted, scores `cycles` new simulated cycles back to
//! back with the detector's accumulation, and records the threshold `h_b`
//! that would give that draw's detector a false-alarm rate of exactly `α`.
//! The threshold is the `confidence` quantile of the `h_b`: in that share of
//! draws the detector's false-alarm rate on new data is at most `α`.
//!
//! The generator is a model, and the real leave-one-run-out streams hold
//! what it does not (rare coherent excursions, the phase tracker's slips,
//! docs/detector.md): the threshold is raised, if needed, to their own
//! `1 − α` quantile, so that it is accepted only where the left-out data do
//! not contradict it. The draws' rates at the chosen threshold are what to
//! expect on new data (their median and 5-95 % range are reported).
//!
//! Every draw has its own generator seeded from the settings' seed and the
//! draw's index, so a fit is reproducible whatever the number of threads.

use faer::Mat;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::accumulate::Accumulation;
use crate::error::{DetectError, Result, SettingsError};
use crate::generator::CycleGenerator;
use crate::quantile::empirical_quantile;

/// How the bootstrap threshold is computed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BootstrapSettings {
    /// Refits of the residual model on simulated fit cycles.
    pub draws: usize,
    /// New cycles scored per draw, back to back.
    pub cycles: usize,
    /// The share of draws whose false-alarm rate the threshold keeps at or below `α`.
    pub confidence: f64,
    /// The seed of the draws' generators.
    pub seed: u64,
}

impl Default for BootstrapSettings {
    /// 200 draws of 50 cycles, 90 % confidence.
    fn default() -> Self {
        Self { draws: 200, cycles: 50, confidence: 0.9, seed: 0x5eed_7e57 }
    }
}

impl BootstrapSettings {
    /// Checks the settings.
    ///
    /// # Errors
    /// Fewer than 10 draws, no cycles, or a confidence outside (0, 1).
    pub fn check(&self) -> std::result::Result<(), SettingsError> {
        if self.draws < 10 {
            return Err(SettingsError::out_of_range("bootstrap.draws", self.draws as f64, "needs at least 10 draws"));
        }
        if self.cycles == 0 {
            return Err(SettingsError::out_of_range(
                "bootstrap.cycles",
                0.0,
                "needs at least 1 simulated cycle per draw",
            ));
        }
        if !(self.confidence > 0.0 && self.confidence < 1.0) {
            return Err(SettingsError::out_of_range(
                "bootstrap.confidence",
                self.confidence,
                "must lie strictly between 0 and 1",
            ));
        }
        Ok(())
    }
}

/// A residual model refitted on simulated cycles, as the bootstrap scores with it.
pub(crate) trait CycleScorer {
    /// The standardized innovations of `cycle` (`T × J`), `T·J` values.
    fn innovations(&self, cycle: &Mat<f64>) -> Result<Vec<f64>>;
    /// The metric they are tested in (`J × J` row-major).
    fn metric(&self) -> &[f64];
}

/// What the bootstrap found, kept with the threshold.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BootstrapSummary {
    /// Refits of the residual model.
    pub draws: usize,
    /// Simulated frames scored per draw.
    pub frames_per_draw: usize,
    /// The share of draws held at or below `α`.
    pub confidence: f64,
    /// The bootstrap's own threshold, the `confidence` quantile of the draws'.
    pub model_threshold: f64,
    /// The leave-one-run-out streams' `1 − α` quantile, the least the threshold may be.
    pub leave_one_out_threshold: f64,
    /// The draws' exact-`α` thresholds: 10 %, 50 % and 90 % quantiles.
    pub draw_thresholds: [f64; 3],
    /// At the chosen threshold, the draws' false-alarm rates: median.
    pub expected_rate: f64,
    /// ... their 5 % and 95 % quantiles.
    pub rate_interval: (f64, f64),
    /// ... their mean.
    pub mean_rate: f64,
    /// The generator's share of outlier frames among the fit cycles'.
    pub outlier_rate: f64,
    /// The generator's largest AR(1) coefficient.
    pub autoregression: f64,
}

/// The residual model refitted on a draw's simulated fit cycles, as the detector's was.
pub(crate) type Refit<'a> = dyn Fn(&[Mat<f64>]) -> Result<Box<dyn CycleScorer>> + Sync + 'a;

/// What the bootstrap's threshold is for.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Target {
    /// The detector's accumulation of the innovations.
    pub accumulation: Accumulation,
    /// The false-alarm rate per frame.
    pub alpha: f64,
    /// The least threshold accepted (the leave-one-run-out quantile).
    pub floor: f64,
}

/// Runs the bootstrap: per draw, `fit_cycles` simulated cycles refitted by
/// `refit`, then `settings.cycles` new ones scored back to back through
/// `accumulation`; returns the threshold at `alpha` (at least `floor`) and
/// its summary. `progress(done, draws)` is called after each draw.
///
/// # Errors
/// Bad settings, or a refit that fails on every draw.
pub(crate) fn threshold(
    generator: &CycleGenerator,
    fit_cycles: usize,
    settings: &BootstrapSettings,
    target: Target,
    refit: &Refit<'_>,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<(f64, BootstrapSummary)> {
    let Target { accumulation, alpha, floor } = target;
    settings.check()?;
    let j = generator.joints();
    let frames = generator.frames() * settings.cycles;
    if (frames as f64) * alpha < 5.0 {
        return Err(SettingsError::out_of_range(
            "bootstrap.cycles",
            settings.cycles as f64,
            "each draw must score enough frames to see at least 5 false alarms at alpha",
        )
        .into());
    }
    let done = std::sync::atomic::AtomicUsize::new(0);
    let per_draw: Vec<Result<Vec<f64>>> = (0..settings.draws)
        .into_par_iter()
        .map(|draw| {
            let mut rng = ChaCha8Rng::seed_from_u64(mix(settings.seed, draw as u64));
            let fit: Vec<Mat<f64>> = (0..fit_cycles).map(|_| generator.sample(&mut rng)).collect();
            let scorer = refit(&fit)?;
            let mut accumulator = accumulation.start(j);
            let mut parts = vec![0.0; j];
            let mut statistics = Vec::with_capacity(frames);
            for _ in 0..settings.cycles {
                let cycle = generator.sample(&mut rng);
                for u in scorer.innovations(&cycle)?.chunks_exact(j) {
                    statistics.push(accumulator.update(u, scorer.metric(), &mut parts));
                }
            }
            statistics.sort_by(f64::total_cmp);
            progress(done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1, settings.draws);
            Ok(statistics)
        })
        .collect();
    // A refit can fail on an unlucky draw (a singular correlation); those
    // draws are dropped, but most must succeed.
    let failures = per_draw.iter().filter(|r| r.is_err()).count();
    let mut draws: Vec<Vec<f64>> = Vec::with_capacity(per_draw.len());
    let mut first_error = None;
    for result in per_draw {
        match result {
            Ok(s) => draws.push(s),
            Err(e) => {
                first_error.get_or_insert(e);
            }
        }
    }
    if failures * 10 > settings.draws {
        return Err(DetectError::Bootstrap { failures, draws: settings.draws, first: first_error.map(Box::new) });
    }
    let mut thresholds: Vec<f64> = draws.iter_mut().map(|s| empirical_quantile(s, alpha)).collect();
    thresholds.sort_by(f64::total_cmp);
    let model_threshold = quantile_sorted(&thresholds, settings.confidence);
    let value = model_threshold.max(floor);
    let mut rates: Vec<f64> = draws.iter().map(|s| rate_above(s, value)).collect();
    rates.sort_by(f64::total_cmp);
    let summary = BootstrapSummary {
        draws: draws.len(),
        frames_per_draw: frames,
        confidence: settings.confidence,
        model_threshold,
        leave_one_out_threshold: floor,
        draw_thresholds: [0.1, 0.5, 0.9].map(|p| quantile_sorted(&thresholds, p)),
        expected_rate: quantile_sorted(&rates, 0.5),
        rate_interval: (quantile_sorted(&rates, 0.05), quantile_sorted(&rates, 0.95)),
        mean_rate: rates.iter().sum::<f64>() / rates.len() as f64,
        outlier_rate: generator.outlier_rate(),
        autoregression: generator.largest_autoregression(),
    };
    Ok((value, summary))
}

/// The share of the sorted `values` above `h`.
fn rate_above(sorted: &[f64], h: f64) -> f64 {
    let at_or_below = sorted.partition_point(|&v| v <= h);
    (sorted.len() - at_or_below) as f64 / sorted.len() as f64
}

/// The `p` quantile of sorted values, interpolating linearly between order statistics.
fn quantile_sorted(sorted: &[f64], p: f64) -> f64 {
    let n = sorted.len();
    if n == 0 {
        return f64::NAN;
    }
    let x = p.clamp(0.0, 1.0) * (n - 1) as f64;
    let (lo, hi) = (x.floor() as usize, x.ceil() as usize);
    sorted[lo] + (x - lo as f64) * (sorted[hi] - sorted[lo])
}

/// SplitMix64 of the seed and the draw: independent streams per draw.
fn mix(seed: u64, draw: u64) -> u64 {
    let mut z = seed ^ draw.wrapping_mul(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_and_rates_of_sorted_values() {
        let v: Vec<f64> = (0..11).map(f64::from).collect();
        assert!((quantile_sorted(&v, 0.5) - 5.0).abs() < 1e-12);
        assert!((quantile_sorted(&v, 0.95) - 9.5).abs() < 1e-12);
        assert!((rate_above(&v, 7.0) - 3.0 / 11.0).abs() < 1e-12);
        assert!((rate_above(&v, 7.5) - 3.0 / 11.0).abs() < 1e-12);
        assert!(rate_above(&v, 10.0).abs() < 1e-12);
    }

    #[test]
    fn bad_settings_are_refused() {
        assert!(BootstrapSettings { draws: 5, ..BootstrapSettings::default() }.check().is_err());
        assert!(BootstrapSettings { cycles: 0, ..BootstrapSettings::default() }.check().is_err());
        assert!(BootstrapSettings { confidence: 1.0, ..BootstrapSettings::default() }.check().is_err());
        assert!(BootstrapSettings::default().check().is_ok());
    }
}
