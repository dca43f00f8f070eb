//! A generative model of nominal residual cycles, for the bootstrap threshold.
//!
//! The threshold of a test depends on the tail of its statistic on *new*
//! cycles, scored by a residual model estimated from a handful of fit
//! cycles. The empirical quantile of a few leave-one-out cycles rests on a
//! few excursions; [`crate::bootstrap`] draws as many fit sets and new
//! cycles as it needs from this model, which keeps what that tail depends
//! on:
//!
//! - the **mean** `m(t)` of the cycles, frame by frame (the phase-locked
//!   pattern every cycle shares), and their **spread** `s_j(t)` around it,
//!   pooled over `t ± spread_window` (wide where the arm moves fast);
//! - the **cross-joint correlation at each phase**, `C(t)`, pooled over
//!   `t ± correlation_window` and shrunk towards the correlation of all
//!   frames (the joints' errors decorrelate where a move starts, which one
//!   matrix for the whole cycle cannot show);
//! - **serial dependence at each phase**: per joint an AR(1) whose
//!   coefficient `ρ_j(t)` gives the deviations around `t` their long-run
//!   variance over `max_lag` frames (what a CUSUM adds up): deviations are
//!   smooth where a move starts after a hold of random length, white
//!   elsewhere;
//! - the **tails**, outliers included (a chunk cut out of a mask moves the
//!   estimate by tens of spreads; at `α = 0.005` a per-frame threshold lies
//!   among such frames): each joint's standardized deviation has the
//!   empirical distribution of all the fit cycles' (a Gaussian copula with
//!   empirical marginals).
//!
//! Outliers (robust score above `outlier_z`) are left out of the mean, the
//! spread, the correlations and the serial dependence, and kept in the
//! marginals. A draw is fresh, not a resampled fit cycle: with five fit
//! cycles a resampling bootstrap refits on duplicated cycles, underestimates
//! the spread and is far too pessimistic (docs/detector.md).
//!
//! A simulated cycle is `m(t) + s(t) ⊙ F⁻¹(Φ(L(t) w_t))`: `w` independent
//! unit AR(1) processes, `L(t)` the Cholesky factor of `C(t)`, `F` the
//! marginals. The model is fitted on the cycles the residual model is fitted
//! on, so the spread it draws includes the estimator's error on unseen runs.

use faer::Mat;
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::error::{FitDataError, Result, SettingsError};

/// How a [`CycleGenerator`] is fitted.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GeneratorSettings {
    /// The spread at frame `t` is pooled over `t ± spread_window` (the phase
    /// model's own window).
    pub spread_window: usize,
    /// The correlation and the serial dependence at frame `t` are pooled over
    /// `t ± correlation_window`.
    pub correlation_window: usize,
    /// The weight of the all-frames correlation in each local one, in [0, 1].
    pub shrinkage: f64,
    /// A frame is an outlier when a joint's deviation from the median cycle
    /// exceeds this many robust spreads.
    pub outlier_z: f64,
    /// The robust spread is the median absolute deviation over the cycles and
    /// `t ± scale_window` frames.
    pub scale_window: usize,
    /// The serial dependence matches the deviations' autocorrelations up to this lag.
    pub max_lag: usize,
}

impl Default for GeneratorSettings {
    /// Spread over ±5 frames (as the phase model), correlation and serial
    /// dependence over ±30 frames, the correlation shrunk by 0.2, outliers
    /// past 6 robust spreads (a median absolute deviation over ±10 frames),
    /// autocorrelation up to 10 frames.
    fn default() -> Self {
        Self { spread_window: 5, correlation_window: 30, shrinkage: 0.2, outlier_z: 6.0, scale_window: 10, max_lag: 10 }
    }
}

impl GeneratorSettings {
    /// Checks the settings.
    ///
    /// # Errors
    /// A shrinkage outside [0, 1] or a non-positive outlier score.
    pub fn check(&self) -> std::result::Result<(), SettingsError> {
        if !(0.0..=1.0).contains(&self.shrinkage) {
            return Err(SettingsError::out_of_range("generator.shrinkage", self.shrinkage, "must lie in [0, 1]"));
        }
        if !(self.outlier_z.is_finite() && self.outlier_z > 0.0) {
            return Err(SettingsError::out_of_range(
                "generator.outlier_z",
                self.outlier_z,
                "must be finite and positive",
            ));
        }
        Ok(())
    }

    /// Fits the model to `cycles` (`T_i × J` each; the first `T = min T_i`
    /// frames of each are used).
    ///
    /// # Errors
    /// Fewer than 3 cycles, no frames or joints, differing joint counts,
    /// non-finite values, or bad settings.
    pub fn fit(&self, cycles: &[Mat<f64>]) -> Result<CycleGenerator> {
        self.check()?;
        let n = cycles.len();
        if n < 3 {
            return Err(FitDataError::TooFew { what: "cycles for the cycle generator", need: 3, got: n }.into());
        }
        let j = cycles[0].ncols();
        let frames = cycles.iter().map(|c| c.nrows()).min().unwrap_or(0);
        if frames == 0 || j == 0 || cycles.iter().any(|c| c.ncols() != j) {
            return Err(FitDataError::Ragged { what: "the cycle generator" }.into());
        }
        if cycles.iter().any(|c| (0..frames).any(|t| (0..j).any(|q| !c[(t, q)].is_finite()))) {
            return Err(FitDataError::NonFinite { what: "a value of the cycle generator's cycles" }.into());
        }
        let raw = |i: usize, t: usize, q: usize| cycles[i][(t, q)];
        let index = |i: usize, t: usize| i * frames + t;

        // Outliers: robust scores against the median cycle.
        let median: Vec<f64> =
            (0..frames * j).map(|k| median_of(&mut (0..n).map(|i| raw(i, k / j, k % j)).collect::<Vec<_>>())).collect();
        let absolute = |i: usize, t: usize, q: usize| (raw(i, t, q) - median[t * j + q]).abs();
        let robust: Vec<f64> = (0..frames * j)
            .map(|k| {
                let (t, q) = (k / j, k % j);
                let window = t.saturating_sub(self.scale_window)..(t + self.scale_window + 1).min(frames);
                let mut values: Vec<f64> =
                    (0..n).flat_map(|i| window.clone().map(move |u| absolute(i, u, q))).collect();
                1.4826 * median_of(&mut values)
            })
            .collect();
        let outlier: Vec<bool> = (0..n * frames)
            .map(|k| {
                let (i, t) = (k / frames, k % frames);
                (0..j).any(|q| absolute(i, t, q) > self.outlier_z * robust[t * j + q].max(f64::MIN_POSITIVE))
            })
            .collect();
        // Outlier frames are replaced by the mean of the cycles clean there.
        let cleaned = |i: usize, t: usize, q: usize| -> f64 {
            if !outlier[index(i, t)] {
                return raw(i, t, q);
            }
            let clean: Vec<usize> = (0..n).filter(|&r| !outlier[index(r, t)]).collect();
            if clean.is_empty() {
                median[t * j + q]
            } else {
                clean.iter().map(|&r| raw(r, t, q)).sum::<f64>() / clean.len() as f64
            }
        };
        let clean: Vec<f64> = (0..n * frames * j).map(|k| cleaned(k / (frames * j), (k / j) % frames, k % j)).collect();
        let mean: Vec<f64> =
            (0..frames * j).map(|k| (0..n).map(|i| clean[i * frames * j + k]).sum::<f64>() / n as f64).collect();

        // Spread of the clean deviations, pooled over t ± w, n − 1 degrees of freedom per frame.
        let squares: Vec<f64> =
            (0..frames * j).map(|k| (0..n).map(|i| (clean[i * frames * j + k] - mean[k]).powi(2)).sum()).collect();
        let spread: Vec<f64> = (0..frames * j)
            .map(|k| {
                let (t, q) = (k / j, k % j);
                let window = t.saturating_sub(self.spread_window)..(t + self.spread_window + 1).min(frames);
                let dof = (window.len() * (n - 1)) as f64;
                (window.map(|u| squares[u * j + q]).sum::<f64>() / dof).sqrt()
            })
            .collect();
        // Standardized deviations of unit variance (n/(n − 1) undoes the
        // centring on the cycles' own mean); a joint that never deviates keeps 0.
        let inflate = (n as f64 / (n - 1) as f64).sqrt();
        let standardize = |x: f64, k: usize| if spread[k] > 0.0 { (x - mean[k]) / spread[k] * inflate } else { 0.0 };
        let z: Vec<f64> = (0..n * frames * j).map(|k| standardize(clean[k], k % (frames * j))).collect();
        // The marginals keep the outliers.
        let marginals: Vec<Vec<f64>> = (0..j)
            .map(|q| {
                let mut v: Vec<f64> = (0..n * frames)
                    .map(|k| standardize(raw(k / frames, k % frames, q), (k % frames) * j + q))
                    .collect();
                v.sort_by(f64::total_cmp);
                v
            })
            .collect();

        // Correlation: per frame the outer products, pooled locally, shrunk.
        let mut outer = vec![0.0; frames * j * j];
        for i in 0..n {
            for t in 0..frames {
                let row = &z[index(i, t) * j..(index(i, t) + 1) * j];
                for a in 0..j {
                    for b in 0..j {
                        outer[(t * j + a) * j + b] += row[a] * row[b];
                    }
                }
            }
        }
        let all: Vec<f64> = (0..j * j).map(|e| (0..frames).map(|t| outer[t * j * j + e]).sum()).collect();
        let global = normalized(&all, j);
        let window_of =
            |t: usize| t.saturating_sub(self.correlation_window)..(t + self.correlation_window + 1).min(frames);
        let mut cholesky = vec![0.0; frames * j * j];
        for t in 0..frames {
            let local: Vec<f64> = (0..j * j).map(|e| window_of(t).map(|u| outer[u * j * j + e]).sum()).collect();
            let shrunk: Vec<f64> = normalized(&local, j)
                .iter()
                .zip(&global)
                .map(|(l, g)| (1.0 - self.shrinkage) * l + self.shrinkage * g)
                .collect();
            cholesky[t * j * j..(t + 1) * j * j].copy_from_slice(&lower_cholesky(&shrunk, j));
        }

        // Serial dependence per joint and frame: an AR(1) with the local
        // long-run variance, (1 + ρ)/(1 − ρ) = 1 + 2 Σ_{lag ≤ L} acf(lag).
        let lags = self.max_lag.min(frames.saturating_sub(1));
        let mut autoregression = vec![0.0; frames * j];
        for q in 0..j {
            let at = |i: usize, t: usize| z[index(i, t) * j + q];
            // Per frame t: Σ_i z(t)², and per lag Σ_i z(t) z(t − lag).
            let energy: Vec<f64> = (0..frames).map(|t| (0..n).map(|i| at(i, t).powi(2)).sum()).collect();
            let products: Vec<Vec<f64>> = (1..=lags)
                .map(|lag| {
                    (0..frames)
                        .map(|t| if t < lag { 0.0 } else { (0..n).map(|i| at(i, t) * at(i, t - lag)).sum() })
                        .collect()
                })
                .collect();
            let prefix = |v: &[f64]| {
                std::iter::once(0.0)
                    .chain(v.iter().scan(0.0, |s, x| {
                        *s += x;
                        Some(*s)
                    }))
                    .collect::<Vec<f64>>()
            };
            let energy_prefix = prefix(&energy);
            let product_prefix: Vec<Vec<f64>> = products.iter().map(|p| prefix(p)).collect();
            for t in 0..frames {
                let w = window_of(t);
                let variance = energy_prefix[w.end] - energy_prefix[w.start];
                if variance <= 0.0 {
                    continue;
                }
                let long_run = 1.0 + 2.0 * product_prefix.iter().map(|p| p[w.end] - p[w.start]).sum::<f64>() / variance;
                let long_run = long_run.max(1.0);
                autoregression[t * j + q] = ((long_run - 1.0) / (long_run + 1.0)).min(0.95);
            }
        }

        let outliers = outlier.iter().filter(|o| **o).count();
        Ok(CycleGenerator {
            frames,
            joints: j,
            cycles: n,
            mean,
            spread,
            cholesky,
            autoregression,
            marginals,
            outlier_rate: outliers as f64 / (n * frames) as f64,
        })
    }
}

/// The fitted model; [`CycleGenerator::sample`] draws a cycle.
#[derive(Clone, Debug, PartialEq)]
pub struct CycleGenerator {
    frames: usize,
    joints: usize,
    cycles: usize,
    /// `T × J` row-major: `m(t)`.
    mean: Vec<f64>,
    /// `T × J` row-major: `s(t)`.
    spread: Vec<f64>,
    /// `T × J × J`: the lower Cholesky factor of `C(t)`, row-major per frame.
    cholesky: Vec<f64>,
    /// `T × J`: the AR(1) coefficients `ρ_j(t)`.
    autoregression: Vec<f64>,
    /// Per joint, the sorted standardized deviations of every fit frame.
    marginals: Vec<Vec<f64>>,
    /// The share of fit frames that were outliers.
    outlier_rate: f64,
}

impl CycleGenerator {
    /// `T`, the frames of a simulated cycle.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// `J`.
    pub fn joints(&self) -> usize {
        self.joints
    }

    /// The fit cycles it was fitted on.
    pub fn cycles(&self) -> usize {
        self.cycles
    }

    /// The share of fit frames that were outliers (left out of all but the marginals).
    pub fn outlier_rate(&self) -> f64 {
        self.outlier_rate
    }

    /// The largest AR(1) coefficient, over frames and joints.
    pub fn largest_autoregression(&self) -> f64 {
        self.autoregression.iter().copied().fold(0.0, f64::max)
    }

    /// `ρ_j(t)`, `J` values.
    pub fn autoregression(&self, t: usize) -> &[f64] {
        &self.autoregression[t * self.joints..(t + 1) * self.joints]
    }

    /// `m(t)`, `J` values.
    pub fn mean(&self, t: usize) -> &[f64] {
        &self.mean[t * self.joints..(t + 1) * self.joints]
    }

    /// `s(t)`, `J` values.
    pub fn spread(&self, t: usize) -> &[f64] {
        &self.spread[t * self.joints..(t + 1) * self.joints]
    }

    /// `C(t)`, `J × J` row-major.
    pub fn correlation(&self, t: usize) -> Vec<f64> {
        let j = self.joints;
        let l = &self.cholesky[t * j * j..(t + 1) * j * j];
        (0..j * j).map(|e| (0..j).map(|k| l[(e / j) * j + k] * l[(e % j) * j + k]).sum()).collect()
    }

    /// Draws one cycle, `T × J`.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> Mat<f64> {
        let (frames, j) = (self.frames, self.joints);
        let mut w: Vec<f64> = (0..j).map(|_| StandardNormal.sample(rng)).collect();
        let mut cycle = Mat::zeros(frames, j);
        for t in 0..frames {
            if t > 0 {
                for (q, w) in w.iter_mut().enumerate() {
                    let r = self.autoregression[t * j + q];
                    let e: f64 = StandardNormal.sample(rng);
                    *w = r * *w + (1.0 - r * r).sqrt() * e;
                }
            }
            let l = &self.cholesky[t * j * j..(t + 1) * j * j];
            for q in 0..j {
                let x: f64 = (0..=q).map(|k| l[q * j + k] * w[k]).sum();
                let z = quantile(&self.marginals[q], normal_cdf(x));
                cycle[(t, q)] = self.mean[t * j + q] + self.spread[t * j + q] * z;
            }
        }
        cycle
    }
}

/// The `p` quantile of sorted values, interpolating between order statistics.
fn quantile(sorted: &[f64], p: f64) -> f64 {
    let x = p.clamp(0.0, 1.0) * (sorted.len() - 1) as f64;
    let lo = x.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    sorted[lo] + (x - lo as f64) * (sorted[hi] - sorted[lo])
}

/// `Φ(x)`, the standard normal distribution function.
fn normal_cdf(x: f64) -> f64 {
    0.5 * statrs::function::erf::erfc(-x / std::f64::consts::SQRT_2)
}

/// The median (sorts `values`); 0 for none.
fn median_of(values: &mut [f64]) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n % 2 == 1 { values[n / 2] } else { 0.5 * (values[n / 2 - 1] + values[n / 2]) }
}

/// A second-moment matrix scaled to unit diagonal (a zero diagonal entry stays uncorrelated).
fn normalized(moments: &[f64], j: usize) -> Vec<f64> {
    let d: Vec<f64> = (0..j).map(|a| moments[a * j + a].max(0.0).sqrt()).collect();
    (0..j * j)
        .map(|e| {
            let (a, b) = (e / j, e % j);
            if a == b {
                1.0
            } else if d[a] > 0.0 && d[b] > 0.0 {
                (moments[e] / (d[a] * d[b])).clamp(-1.0, 1.0)
            } else {
                0.0
            }
        })
        .collect()
}

/// The lower Cholesky factor of a correlation matrix, with a diagonal
/// jitter grown until it factors (a pooled correlation can be singular
/// when a joint barely moves), rows renormalised to unit length.
fn lower_cholesky(c: &[f64], j: usize) -> Vec<f64> {
    let mut jitter = 0.0;
    loop {
        if let Some(l) = try_cholesky(c, j, jitter) {
            return l;
        }
        jitter = if jitter == 0.0 { 1e-10 } else { jitter * 10.0 };
    }
}

fn try_cholesky(c: &[f64], j: usize, jitter: f64) -> Option<Vec<f64>> {
    let mut l = vec![0.0; j * j];
    for a in 0..j {
        for b in 0..=a {
            let mut s = c[a * j + b] + if a == b { jitter } else { 0.0 };
            for k in 0..b {
                s -= l[a * j + k] * l[b * j + k];
            }
            if a == b {
                if s <= 0.0 || !s.is_finite() {
                    return None;
                }
                l[a * j + a] = s.sqrt();
            } else {
                l[a * j + b] = s / l[b * j + b];
            }
        }
    }
    for a in 0..j {
        let norm = (0..=a).map(|k| l[a * j + k].powi(2)).sum::<f64>().sqrt();
        (0..=a).for_each(|k| l[a * j + k] /= norm);
    }
    Some(l)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// Cycles from a known model: mean sin(t/10), spread 1 then 3, correlation 0.8 then −0.5.
    fn known(n: usize, rng: &mut ChaCha8Rng) -> Vec<Mat<f64>> {
        (0..n)
            .map(|_| {
                let mut c = Mat::zeros(400, 2);
                for t in 0..400 {
                    let (s, r) = if t < 200 { (1.0, 0.8) } else { (3.0, -0.5) };
                    let a: f64 = StandardNormal.sample(rng);
                    let b: f64 = StandardNormal.sample(rng);
                    c[(t, 0)] = (t as f64 / 10.0).sin() + s * a;
                    c[(t, 1)] = s * (r * a + (1.0f64 - r * r).sqrt() * b);
                }
                c
            })
            .collect()
    }

    #[test]
    fn recovers_the_mean_the_spread_and_the_local_correlation() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let g = GeneratorSettings::default().fit(&known(40, &mut rng)).unwrap();
        assert_eq!((g.frames(), g.joints(), g.cycles()), (400, 2, 40));
        for (t, s, r) in [(100, 1.0, 0.8), (300, 3.0, -0.5)] {
            assert!((g.mean(t)[0] - (t as f64 / 10.0).sin()).abs() < 0.5 * s, "mean at {t}");
            for q in 0..2 {
                assert!((g.spread(t)[q] / s - 1.0).abs() < 0.15, "spread at {t}: {:?}", g.spread(t));
            }
            // Shrunk by 0.2 towards the all-frames correlation (about 0.15).
            let expected = 0.8 * r + 0.2 * 0.15;
            assert!((g.correlation(t)[1] - expected).abs() < 0.1, "correlation at {t}: {}", g.correlation(t)[1]);
            assert!(g.autoregression(t).iter().all(|&r| r < 0.15), "white: {:?}", g.autoregression(t));
        }
        assert!(g.outlier_rate() < 1e-3, "no outliers: {}", g.outlier_rate());
    }

    #[test]
    fn draws_keep_the_spread_the_local_serial_dependence_and_the_outliers() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        // AR(1) deviations with coefficient 0.6 in the first half, white in
        // the second, and one frame in a hundred 50 spreads off.
        let cycles: Vec<Mat<f64>> = (0..20)
            .map(|i| {
                let mut c = Mat::zeros(600, 1);
                let mut w: f64 = StandardNormal.sample(&mut rng);
                for t in 0..600 {
                    let e: f64 = StandardNormal.sample(&mut rng);
                    w = if t < 300 { 0.6 * w + 0.8 * e } else { e };
                    c[(t, 0)] = 2.0 * w + if (t + i) % 100 == 0 { 100.0 } else { 0.0 };
                }
                c
            })
            .collect();
        let g = GeneratorSettings { max_lag: 20, ..GeneratorSettings::default() }.fit(&cycles).unwrap();
        assert!((g.outlier_rate() - 0.01).abs() < 0.003, "outliers {}", g.outlier_rate());
        assert!((g.spread(150)[0] / 2.0 - 1.0).abs() < 0.2, "spread without the outliers: {:?}", g.spread(150));
        assert!((g.autoregression(150)[0] - 0.6).abs() < 0.12, "AR where it is: {:?}", g.autoregression(150));
        assert!(g.autoregression(450)[0] < 0.15, "white where it is: {:?}", g.autoregression(450));
        let drawn: Vec<Mat<f64>> = (0..200).map(|_| g.sample(&mut rng)).collect();
        let lag1 = |range: std::ops::Range<usize>| {
            let (mut p, mut s) = (0.0, 0.0);
            for c in &drawn {
                for t in range.clone() {
                    let (a, b) = (c[(t, 0)], c[(t - 1, 0)]);
                    // The serial dependence of the bulk: pairs with an outlier
                    // would weigh the estimate towards zero.
                    if a.abs() > 20.0 || b.abs() > 20.0 {
                        continue;
                    }
                    p += a * b;
                    s += b * b;
                }
            }
            p / s
        };
        assert!((lag1(50..250) - 0.6).abs() < 0.1, "drawn lag-1, first half {}", lag1(50..250));
        assert!(lag1(350..550).abs() < 0.1, "drawn lag-1, second half {}", lag1(350..550));
        let far = drawn.iter().map(|c| (0..600).filter(|&t| c[(t, 0)] > 50.0).count()).sum::<usize>();
        let share = far as f64 / (200.0 * 600.0);
        assert!((share - 0.01).abs() < 0.003, "drawn outlier share {share}");
    }

    #[test]
    fn too_few_cycles_and_bad_settings_are_refused() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        assert!(GeneratorSettings::default().fit(&known(2, &mut rng)).is_err());
        let cycles = known(3, &mut rng);
        assert!(GeneratorSettings { shrinkage: 1.5, ..GeneratorSettings::default() }.fit(&cycles).is_err());
        assert!(GeneratorSettings { outlier_z: 0.0, ..GeneratorSettings::default() }.fit(&cycles).is_err());
        assert!(GeneratorSettings::default().fit(&cycles).is_ok());
    }
}
