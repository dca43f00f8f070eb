//! The MVGP's one-step-ahead predictor.
//!
//! For frame `t` conditioned on the `k` frames before it (`k = min(t, w)`,
//! or `k = t` with [`Window::All`]):
//!
//! `m̂_t = m(t) + β_kᵀ (R_{t−k..t} − M_{t−k..t})`, `β_k = K'_k⁻¹ k'_*`,
//! `Ω̂_k = k'(0) − k'_*ᵀ K'_k⁻¹ k'_*`,
//!
//! where `K'_k` is the `k × k` covariance of `k` consecutive frames and
//! `k'_*` their covariance with the next one. On a regular grid and a
//! stationary kernel these depend on `k` only, never on `t`, and the
//! `(k + 1) × (k + 1)` covariance of frames `t−k..=t` is the leading block of
//! the `(w + 1) × (w + 1)` Toeplitz matrix `C`. So one Cholesky `C = L Lᵀ`
//! gives every order at once: row `k` of `L` is `y = L_k⁻¹ k'_*`, hence
//! `β_k = L_k⁻ᵀ y` and `Ω̂_k = L_kk²`. The `w + 1` weight vectors are
//! computed once per predictor; a frame then costs `O(k J + J²)`.

use std::sync::Arc;

use faer::Mat;

use crate::cholesky::{JitterPolicy, JitteredCholesky};
use crate::data::MeanSource;
use crate::error::{GpError, Result};
use crate::model::Mvgp;
use crate::predictive::{
    FrameScore, MeanUncertainty, OneStepConfig, OneStepPredictor, Prediction, PredictorState, ResidualModel,
    SigmaFactor, Window,
};
use crate::toeplitz::toeplitz;

/// Precomputed predictive weights `β_k` and variances `Ω̂_k`, `k = 0..=w`.
#[derive(Debug, Clone)]
pub struct WeightTable {
    /// Row `k` occupies `weights[k (k − 1) / 2 .. k (k + 1) / 2]`; entry `i`
    /// weighs frame `t − k + i` (oldest first).
    weights: Vec<f64>,
    omega: Vec<f64>,
    jitter: f64,
}

impl WeightTable {
    /// Weights for conditioning on up to `max_order` earlier frames.
    ///
    /// # Errors
    /// [`GpError::NotPositiveDefinite`] if the window covariance cannot be
    /// factorised within the default jitter policy.
    pub fn new(model: &Mvgp, max_order: usize) -> Result<Self> {
        let k = model.kernel();
        let step = model.grid().step;
        let col: Vec<f64> = (0..=max_order).map(|i| k.kernel.at_distance(i as f64 * step)).collect();
        let mut c = toeplitz(&col);
        for i in 0..=max_order {
            c[(i, i)] += k.noise_variance;
        }
        let ch = JitteredCholesky::factor(c.as_ref(), "window covariance", &JitterPolicy::default())?;
        let l = ch.l();
        let mut weights = Vec::with_capacity(max_order * (max_order + 1) / 2);
        let mut omega = Vec::with_capacity(max_order + 1);
        for order in 0..=max_order {
            let lkk = l[(order, order)];
            omega.push(lkk * lkk);
            if order == 0 {
                continue;
            }
            let mut y = Mat::from_fn(order, 1, |i, _| l[(order, i)]);
            faer::linalg::triangular_solve::solve_upper_triangular_in_place(
                l.submatrix(0, 0, order, order).transpose(),
                y.as_mut(),
                faer::Par::Seq,
            );
            weights.extend((0..order).map(|i| y[(i, 0)]));
        }
        Ok(Self { weights, omega, jitter: ch.jitter() })
    }

    /// The largest order `w`.
    pub fn max_order(&self) -> usize {
        self.omega.len() - 1
    }

    /// `β_k`, oldest frame first.
    ///
    /// # Panics
    /// If `k > w`.
    #[track_caller]
    pub fn weights(&self, k: usize) -> &[f64] {
        assert!(k <= self.max_order(), "order {k} above {}", self.max_order());
        &self.weights[k * (k.saturating_sub(1)) / 2..k * (k + 1) / 2]
    }

    /// `Ω̂_k`.
    ///
    /// # Panics
    /// If `k > w`.
    #[track_caller]
    pub fn omega(&self, k: usize) -> f64 {
        self.omega[k]
    }

    /// Jitter the Cholesky of the window covariance added (zero if none).
    pub fn jitter(&self) -> f64 {
        self.jitter
    }
}

/// What every predictor of one model and configuration shares.
#[derive(Debug)]
struct Shared {
    table: Arc<WeightTable>,
    mean: Vec<f64>,
    frames: usize,
    sigma: Mat<f64>,
    factor: SigmaFactor,
    horizon: usize,
    omega_scale: f64,
}

/// One-step predictor of an [`Mvgp`] (see the module docs).
#[derive(Debug, Clone)]
pub struct MvgpPredictor {
    shared: Arc<Shared>,
    joints: usize,
    /// Ring buffer of centred residuals, each frame written twice (at slot
    /// `s mod w` and `s mod w + w`) so the last `k` frames are contiguous.
    buffer: Vec<f64>,
    capacity: usize,
    frame: usize,
    /// Consecutive frames observed right before `frame` (a skipped frame
    /// breaks the run): the predictor conditions on at most these.
    observed: usize,
    scratch: Vec<f64>,
}

impl MvgpPredictor {
    /// Precomputes the weights for `config`.
    ///
    /// # Errors
    /// As [`WeightTable::new`]; [`GpError::NotPositiveDefinite`] if `Σ` is not
    /// positive definite.
    pub fn new(model: &Mvgp, config: &OneStepConfig) -> Result<Self> {
        let horizon = model.frames() + config.extra_frames;
        let capacity = match config.window {
            Window::All => horizon.saturating_sub(1),
            Window::Last(w) => w.min(horizon.saturating_sub(1)),
        };
        let table = Arc::new(WeightTable::new(model, capacity)?);
        Self::with_table(model, config, table, capacity)
    }

    /// A predictor for `model` that shares this predictor's weight table,
    /// without recomputing it: `model` must have the same kernel, the same
    /// number of frames and joints (e.g. [`Mvgp::with_kernel_held`] of this
    /// predictor's model), and is used with the same configuration.
    ///
    /// # Errors
    /// [`GpError::ShapeMismatch`] for a model of another number of frames or
    /// joints, [`GpError::InvalidSetting`] for a `config` of other
    /// `extra_frames`, [`GpError::NotPositiveDefinite`] if its `Σ` is not
    /// positive definite.
    pub fn sharing_weights(&self, model: &Mvgp, config: &OneStepConfig) -> Result<Self> {
        if (model.frames(), model.joints()) != (self.shared.frames, self.joints) {
            return Err(GpError::ShapeMismatch {
                what: "the model sharing the weights (frames x joints)",
                expected: (self.shared.frames, self.joints),
                got: (model.frames(), model.joints()),
            });
        }
        // With the frames equal, the horizons differ by the extra frames.
        if model.frames() + config.extra_frames != self.shared.horizon {
            return Err(GpError::InvalidSetting {
                name: "extra_frames",
                value: config.extra_frames as f64,
                reason: "must be those of the predictor whose weights are shared",
            });
        }
        Self::with_table(model, config, Arc::clone(&self.shared.table), self.capacity)
    }

    fn with_table(model: &Mvgp, config: &OneStepConfig, table: Arc<WeightTable>, capacity: usize) -> Result<Self> {
        let horizon = model.frames() + config.extra_frames;
        let n = model.replications();
        let omega_scale = match (config.mean_uncertainty, model.mean_source()) {
            (MeanUncertainty::Include, MeanSource::Empirical) if n > 0 => 1.0 + 1.0 / n as f64,
            _ => 1.0,
        };
        let sigma = model.sigma();
        let factor = SigmaFactor::new(&sigma, "Sigma")?;
        let mean = model.mean();
        let j = model.joints();
        let flat_mean: Vec<f64> =
            (0..model.frames()).flat_map(|t| (0..j).map(move |c| (t, c))).map(|(t, c)| mean[(t, c)]).collect();
        Ok(Self {
            shared: Arc::new(Shared {
                table,
                mean: flat_mean,
                frames: model.frames(),
                sigma,
                factor,
                horizon,
                omega_scale,
            }),
            joints: j,
            buffer: vec![0.0; 2 * capacity * j],
            capacity,
            frame: 0,
            observed: 0,
            scratch: vec![0.0; j],
        })
    }

    /// The precomputed weights.
    pub fn table(&self) -> &WeightTable {
        &self.shared.table
    }

    /// Number of frames this predictor covers (`T` plus the extra frames).
    pub fn horizon(&self) -> usize {
        self.shared.horizon
    }

    fn mean_row(&self, t: usize) -> &[f64] {
        let t = t.min(self.shared.frames - 1);
        &self.shared.mean[t * self.joints..(t + 1) * self.joints]
    }

    /// Writes `m̂_t` into `out` and returns `Ω̂_t`.
    #[inline]
    fn predictive_mean(&self, t: usize, out: &mut [f64]) -> f64 {
        let j = self.joints;
        // The last `filled` frames sit contiguously from slot `start`; the
        // predictor uses the newest `k` of them.
        let filled = t.min(self.capacity);
        let k = filled.min(self.observed);
        let start = if self.capacity > 0 && t > self.capacity { t % self.capacity } else { 0 };
        out.copy_from_slice(self.mean_row(t));
        let beta = self.shared.table.weights(k);
        let window = &self.buffer[(start + filled - k) * j..(start + filled) * j];
        match j {
            1 => add_weighted::<1>(beta, window, out),
            2 => add_weighted::<2>(beta, window, out),
            3 => add_weighted::<3>(beta, window, out),
            4 => add_weighted::<4>(beta, window, out),
            5 => add_weighted::<5>(beta, window, out),
            6 => add_weighted::<6>(beta, window, out),
            7 => add_weighted::<7>(beta, window, out),
            8 => add_weighted::<8>(beta, window, out),
            _ => {
                for (b, d) in beta.iter().zip(window.chunks_exact(j)) {
                    for (o, x) in out.iter_mut().zip(d) {
                        *o += b * x;
                    }
                }
            }
        }
        self.shared.table.omega(k) * self.shared.omega_scale
    }

    /// The factor `Ω̂` is scaled by (`1 + 1/N` or 1, see [`MeanUncertainty`]).
    pub fn omega_scale(&self) -> f64 {
        self.shared.omega_scale
    }

    fn check_frame(&self) -> Result<()> {
        if self.frame >= self.shared.horizon {
            return Err(GpError::FrameOutOfRange { frame: self.frame, horizon: self.shared.horizon });
        }
        Ok(())
    }
}

/// `out += Σ_k beta[k] · window[k]` for rows of `J` joints: with `J` known
/// at compile time the row is held in registers, and two accumulators over
/// alternate frames halve the chain of dependent additions (4x faster than
/// the generic loop at `J = 6`, T = 634).
fn add_weighted<const J: usize>(beta: &[f64], window: &[f64], out: &mut [f64]) {
    let mut even = [0.0; J];
    let mut odd = [0.0; J];
    let mut pairs = window.chunks_exact(2 * J);
    let mut weights = beta.chunks_exact(2);
    for (w, rows) in (&mut weights).zip(&mut pairs) {
        for c in 0..J {
            even[c] += w[0] * rows[c];
            odd[c] += w[1] * rows[J + c];
        }
    }
    if let ([b], rest) = (weights.remainder(), pairs.remainder()) {
        for c in 0..J {
            even[c] += b * rest[c];
        }
    }
    for c in 0..J {
        out[c] += even[c] + odd[c];
    }
}

impl OneStepPredictor for MvgpPredictor {
    fn joints(&self) -> usize {
        self.joints
    }

    fn next_frame(&self) -> usize {
        self.frame
    }

    fn reset(&mut self) {
        self.frame = 0;
        self.observed = 0;
    }

    fn predict(&self) -> Result<Prediction> {
        self.check_frame()?;
        let mut mean = vec![0.0; self.joints];
        let omega = self.predictive_mean(self.frame, &mut mean);
        Ok(Prediction { frame: self.frame, mean, omega, sigma: self.shared.sigma.clone() })
    }

    fn step(&mut self, residual: &[f64]) -> Result<FrameScore> {
        if residual.len() != self.joints {
            return Err(GpError::DimensionMismatch { expected: self.joints, got: residual.len() });
        }
        self.check_frame()?;
        let t = self.frame;
        let j = self.joints;
        let mut e = std::mem::take(&mut self.scratch);
        let omega = self.predictive_mean(t, &mut e);
        for (x, r) in e.iter_mut().zip(residual) {
            *x = r - *x;
        }
        let g = self.shared.factor.quadratic_in_place(&mut e) / omega;
        self.scratch = e;
        if self.capacity > 0 {
            let slot = t % self.capacity;
            let tt = t.min(self.shared.frames - 1);
            let m = &self.shared.mean[tt * j..(tt + 1) * j];
            for (c, (r, mu)) in residual.iter().zip(m).enumerate() {
                let d = r - mu;
                self.buffer[slot * j + c] = d;
                self.buffer[(slot + self.capacity) * j + c] = d;
            }
        }
        self.frame += 1;
        self.observed += 1;
        Ok(self.shared.factor.score(t, g, omega))
    }

    fn skip(&mut self) -> Result<()> {
        self.check_frame()?;
        self.frame += 1;
        self.observed = 0;
        Ok(())
    }

    fn state(&self) -> PredictorState {
        PredictorState { frame: self.frame, observed: self.observed, history: self.buffer.clone() }
    }

    fn restore(&mut self, state: PredictorState) -> Result<()> {
        if state.history.len() != self.buffer.len() || state.frame > self.shared.horizon || state.observed > state.frame
        {
            return Err(state.mismatch(Some(self.shared.horizon), self.buffer.len()));
        }
        self.frame = state.frame;
        self.observed = state.observed;
        self.buffer = state.history;
        Ok(())
    }
}

impl Mvgp {
    /// A one-step predictor for a new cycle (see [`MvgpPredictor`]).
    ///
    /// # Errors
    /// As [`MvgpPredictor::new`].
    pub fn one_step(&self, config: &OneStepConfig) -> Result<MvgpPredictor> {
        MvgpPredictor::new(self, config)
    }
}

impl ResidualModel for Mvgp {
    fn joints(&self) -> usize {
        Mvgp::joints(self)
    }

    fn predictor(&self, config: &OneStepConfig) -> Result<Box<dyn OneStepPredictor>> {
        Ok(Box::new(MvgpPredictor::new(self, config)?))
    }
}

#[cfg(test)]
mod tests {
    use super::add_weighted;

    /// The generic loop `add_weighted` replaces.
    fn plain(beta: &[f64], window: &[f64], j: usize) -> Vec<f64> {
        let mut out = vec![0.5; j];
        for (b, d) in beta.iter().zip(window.chunks_exact(j)) {
            for (o, x) in out.iter_mut().zip(d) {
                *o += b * x;
            }
        }
        out
    }

    #[test]
    fn the_unrolled_weighted_sum_matches_the_plain_loop_for_odd_and_even_windows() {
        fn check<const J: usize>() {
            for frames in [0, 1, 2, 7, 50] {
                let beta: Vec<f64> = (0..frames).map(|k| 1.0 / (k as f64 + 1.5)).collect();
                let window: Vec<f64> = (0..frames * J).map(|k| ((k * 37) % 11) as f64 - 5.0).collect();
                let mut out = vec![0.5; J];
                add_weighted::<J>(&beta, &window, &mut out);
                let expected = plain(&beta, &window, J);
                for (a, b) in out.iter().zip(&expected) {
                    assert!((a - b).abs() <= 1e-12 * b.abs().max(1.0), "J = {J}, {frames} frames: {a} vs {b}");
                }
            }
        }
        check::<1>();
        check::<2>();
        check::<3>();
        check::<6>();
        check::<8>();
    }
}
