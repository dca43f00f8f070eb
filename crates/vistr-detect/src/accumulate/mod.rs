//! Accumulating evidence over frames before the threshold.
//!
//! The paper tests each frame's one-step statistic `g_t` on its own. A
//! persistent shift of a fraction of the residual's spread is invisible
//! frame by frame and obvious in sum. vistr's default accumulates the
//! standardized innovations `u_t = (r_t − m̂_t) / √Ω̂_t` (covariance `Σ` under
//! normal operation) in a multivariate CUSUM.
//!
//! The multivariate CUSUM (Crosier, 1988) keeps `S_t = 0` when
//! `C_t = ‖S_{t−1} + u_t‖_Σ ≤ k` and `S_t = (S_{t−1} + u_t)(1 − k/C_t)`
//! otherwise, and tests `‖S_t‖²_Σ = S_tᵀ Σ⁻¹ S_t`: innovations smaller than
//! the reference `k` (in units of the innovation's spread) drain it, larger
//! ones in a steady direction build it up.
//!
//! Two more accumulations were measured against it and are not the default
//! (`docs/measurements/`): the multivariate EWMA ([`mewma`]) and the windowed
//! GLR of a mean shift ([`glr`]), each in a module of its own.
//!
//! **Heavy tails.** Before either accumulates it, an innovation longer than
//! `2√J` (Mahalanobis norm; `g_t > 4J`, a `χ²_J` probability of 5e-4 for
//! `J = 6`) is shortened to that length (Huber). One frame of tracker
//! failure (a hole cut out of the mask moves the vision estimate by tens of
//! spreads) would otherwise fill a CUSUM that then takes hundreds of frames
//! to drain; a real deviation still adds up to `2√J` per frame. The clip is
//! a choice of the accumulator, not of the stored [`Accumulation`]:
//! [`Accumulation::start`] clips, [`Accumulation::start_unclipped`] (or
//! [`Accumulation::start_with`] and [`Clip::Off`]) gives the textbook form.
//!
//! **Checked against published ARL tables** (`tests/arl.rs`; the tables are
//! in `docs/measurements/2026-12-17-arl-tables.md`): by Monte Carlo through this accumulator, unclipped,
//! the MEWMA's average run lengths agree within 3 Monte Carlo standard errors
//! with Rigdon's integral equations and with the tables of Runger & Prabhu
//! (1996), Molnau et al. (2001) and Prabhu & Runger (1997), up to those
//! tables' own Markov-chain error (at most 2 % at p = 20); the CUSUM's
//! in-control ARL matches Crosier's (1988) "about 200". The MEWMA is the
//! steady-state form the tables use, not the one with the time-varying
//! covariance. `examples/arl_clip.rs` measures what the clip changes: next
//! to nothing on Gaussian innovations, a longer in-control ARL on heavy-tailed
//! ones.

pub mod glr;
pub mod mewma;

use serde::{Deserialize, Serialize};

use crate::error::SettingsError;

/// How the tested statistic is formed from the one-step innovations.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Accumulation {
    /// The paper's test: each frame's `g_t` alone.
    PerFrame,
    /// The MEWMA `T²` with smoothing `lambda` in (0, 1] (1 is `g_t` again;
    /// about `2/λ` frames of memory).
    Mewma {
        /// The smoothing weight of the newest innovation.
        lambda: f64,
    },
    /// Crosier's multivariate CUSUM with reference value `k` (Mahalanobis
    /// units; about half the shift it is tuned to).
    Cusum {
        /// The reference value, `k ≥ 0`.
        k: f64,
    },
    /// The windowed GLR of a mean shift begun within the last `window` frames.
    Glr {
        /// `W ≥ 1`, in frames.
        window: usize,
    },
}

impl Accumulation {
    /// Short name, for summaries.
    pub fn describe(&self) -> String {
        match self {
            Self::PerFrame => "per-frame g_t (the paper's test)".into(),
            Self::Mewma { lambda } => format!("MEWMA T² of the standardized innovations, lambda {lambda}"),
            Self::Cusum { k } => format!("multivariate CUSUM (Crosier) of the standardized innovations, k {k}"),
            Self::Glr { window } => {
                format!("windowed GLR of a mean shift in the standardized innovations, {window} frames")
            }
        }
    }

    /// Checks the setting.
    ///
    /// # Errors
    /// A MEWMA `lambda` outside (0, 1], a negative or non-finite CUSUM `k`,
    /// or a GLR window of 0 frames.
    pub fn check(&self) -> Result<(), SettingsError> {
        match *self {
            Self::Mewma { lambda } if !(lambda > 0.0 && lambda <= 1.0) => {
                Err(SettingsError::out_of_range("accumulation.lambda", lambda, "a MEWMA's lambda must lie in (0, 1]"))
            }
            Self::Cusum { k } if !(k >= 0.0 && k.is_finite()) => {
                Err(SettingsError::out_of_range("accumulation.k", k, "a CUSUM's k must be finite and >= 0"))
            }
            Self::Glr { window: 0 } => {
                Err(SettingsError::out_of_range("accumulation.window", 0.0, "a GLR's window must be at least 1 frame"))
            }
            _ => Ok(()),
        }
    }

    /// A fresh accumulator for `joints` joints, with vistr's Huber clip
    /// (module docs): what the detector and its calibration use.
    pub fn start(&self, joints: usize) -> Accumulator {
        self.start_with(joints, Clip::Huber)
    }

    /// A fresh accumulator without the clip: the textbook MEWMA and MCUSUM,
    /// the form the published ARL tables are for (`tests/arl.rs`).
    pub fn start_unclipped(&self, joints: usize) -> Accumulator {
        self.start_with(joints, Clip::Off)
    }

    /// A fresh accumulator for `joints` joints with the given clip.
    pub fn start_with(&self, joints: usize, clip: Clip) -> Accumulator {
        let window = if let Self::Glr { window } = *self { window } else { 0 };
        Accumulator { rule: *self, clip, state: vec![0.0; joints], history: vec![0.0; window * joints], seen: 0 }
    }
}

/// Whether innovations are shortened before they are accumulated.
///
/// Kept out of [`Accumulation`] on purpose: the model file stores the
/// `Accumulation`, and the detector always clips; the unclipped form is for
/// checking the accumulators against the literature and measuring the clip.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Clip {
    /// Huber: an innovation longer than `2√J` (Mahalanobis norm, `J` the
    /// dimension) is shortened to that length before it is accumulated
    /// (module docs). The per-frame statistic is never clipped.
    Huber,
    /// Every innovation is accumulated as it is.
    Off,
}

/// The running state of an [`Accumulation`] (fixed size).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Accumulator {
    rule: Accumulation,
    clip: Clip,
    state: Vec<f64>,
    /// The GLR's last `W` innovations, a ring (`W x J`).
    history: Vec<f64>,
    /// Innovations taken since the start or the last reset.
    seen: usize,
}

impl Accumulator {
    /// Takes frame `t`'s standardized innovation `u` (covariance `Σ` under the model:
    /// the stream divides `r_t − m̂_t` by the predictive sd), and returns the tested
    /// statistic; `contributions` receives its additive per-joint parts. `sigma_inverse`
    /// is `Σ⁻¹`, `J x J` row-major.
    pub fn update(&mut self, e: &[f64], sigma_inverse: &[f64], contributions: &mut [f64]) -> f64 {
        let j = e.len();
        // Huber: accumulated innovations are at most 2√J long (module docs).
        let clip = match (self.rule, self.clip) {
            (Accumulation::PerFrame, _) | (_, Clip::Off) => 1.0,
            (_, Clip::Huber) => {
                let length = quadratic(e, sigma_inverse).max(0.0).sqrt();
                let limit = 2.0 * (j as f64).sqrt();
                if length > limit { limit / length } else { 1.0 }
            }
        };
        let (vector, scale) = match self.rule {
            Accumulation::PerFrame => {
                for (s, x) in self.state.iter_mut().zip(e) {
                    *s = *x;
                }
                (&self.state, 1.0)
            }
            Accumulation::Mewma { lambda } => {
                let scale = mewma::update(&mut self.state, e, lambda, clip);
                (&self.state, scale)
            }
            Accumulation::Cusum { k } => {
                for (s, x) in self.state.iter_mut().zip(e) {
                    *s += clip * x;
                }
                let c = quadratic(&self.state, sigma_inverse).max(0.0).sqrt();
                let keep = if c <= k { 0.0 } else { 1.0 - k / c };
                self.state.iter_mut().for_each(|s| *s *= keep);
                (&self.state, 1.0)
            }
            Accumulation::Glr { window } => {
                let ring = glr::Ring { history: &mut self.history, seen: &mut self.seen, window };
                let scale = glr::update(ring, &mut self.state, e, clip, sigma_inverse);
                (&self.state, scale)
            }
        };
        for (a, c) in contributions.iter_mut().enumerate().take(j) {
            let row = &sigma_inverse[a * j..(a + 1) * j];
            *c = scale * vector[a] * row.iter().zip(vector).map(|(s, x)| s * x).sum::<f64>();
        }
        contributions.iter().sum()
    }

    /// Forgets the accumulated evidence (e.g. after a long gap).
    pub fn reset(&mut self) {
        self.state.iter_mut().for_each(|s| *s = 0.0);
        self.seen = 0;
    }
}

/// `xᵀ A x` for `A` row-major.
pub(crate) fn quadratic(x: &[f64], a: &[f64]) -> f64 {
    let j = x.len();
    (0..j).map(|r| x[r] * a[r * j..(r + 1) * j].iter().zip(x).map(|(s, y)| s * y).sum::<f64>()).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Deterministic standard normals (Box–Muller on a xorshift).
    fn normals(seed: u64) -> impl FnMut() -> f64 {
        let mut state = seed | 1;
        let mut uniform = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        move || (-2.0 * uniform().ln()).sqrt() * (2.0 * std::f64::consts::PI * uniform()).cos()
    }

    #[test]
    fn per_frame_is_the_mahalanobis_statistic_split_by_joint() {
        let sigma_inverse = [2.0, 0.5, 0.5, 1.0];
        let mut acc = Accumulation::PerFrame.start(2);
        let mut parts = [0.0; 2];
        let g = acc.update(&[1.0, -2.0], &sigma_inverse, &mut parts);
        // uᵀ Σ⁻¹ u = 2·1 − 2·0.5·2 + 1·4
        assert!((g - 4.0).abs() < 1e-12);
        assert!((parts[0] + parts[1] - g).abs() < 1e-12);
    }

    #[test]
    fn mewma_is_chi2_j_at_stationarity_for_independent_innovations() {
        // Σ = diag(1, 4).
        let sigma_inverse = [1.0, 0.0, 0.0, 0.25];
        let mut next = normals(7);
        for lambda in [0.05, 0.2] {
            let mut acc = Accumulation::Mewma { lambda }.start(2);
            let mut parts = [0.0; 2];
            let (mut sum, mut above, mut n) = (0.0, 0usize, 0usize);
            for t in 0..200_000 {
                let e = [next(), 2.0 * next()];
                let t2 = acc.update(&e, &sigma_inverse, &mut parts);
                if t > 1_000 {
                    sum += t2;
                    above += usize::from(t2 > 5.991); // the 0.95 quantile of χ²_2
                    n += 1;
                }
            }
            let (mean, share) = (sum / n as f64, above as f64 / n as f64);
            assert!((mean - 2.0).abs() < 0.1, "lambda {lambda}: mean {mean}, χ²_2 has 2");
            assert!((share - 0.05).abs() < 0.01, "lambda {lambda}: {share} above the 0.95 quantile");
        }
    }

    #[test]
    fn mewma_accumulates_a_small_persistent_shift() {
        let sigma_inverse = [1.0];
        let mut next = normals(3);
        let mut per_frame = Accumulation::PerFrame.start(1);
        let mut mewma = Accumulation::Mewma { lambda: 0.05 }.start(1);
        let mut parts = [0.0];
        let (mut g_mean, mut t2_mean) = (0.0, 0.0);
        // A shift of half a standard deviation, for 2,000 frames.
        for _ in 0..2_000 {
            let e = [0.5 + next()];
            g_mean += per_frame.update(&e, &sigma_inverse, &mut parts) / 2_000.0;
            t2_mean += mewma.update(&e, &sigma_inverse, &mut parts) / 2_000.0;
        }
        // In control both have mean 1 (χ²_1); the shift adds 0.25 to g_t and
        // (2 − λ)/λ · 0.25 ≈ 9.75 to T².
        assert!((g_mean - 1.25).abs() < 0.15, "{g_mean}");
        assert!(t2_mean > 7.0, "{t2_mean}");
    }

    #[test]
    fn cusum_drains_small_innovations_and_builds_on_a_steady_shift() {
        let sigma_inverse = [1.0, 0.0, 0.0, 1.0];
        let mut cusum = Accumulation::Cusum { k: 0.5 }.start(2);
        let mut parts = [0.0; 2];
        // Innovations below k leave nothing.
        for _ in 0..10 {
            assert!(cusum.update(&[0.3, -0.2], &sigma_inverse, &mut parts).abs() < 1e-15);
        }
        // A steady shift of 1 along the first joint: ‖S‖ grows by 1 − k = 0.5 a frame.
        let mut norms = Vec::new();
        for _ in 0..6 {
            norms.push(cusum.update(&[1.0, 0.0], &sigma_inverse, &mut parts).sqrt());
        }
        for (t, n) in norms.iter().enumerate() {
            assert!((n - 0.5 * (t + 1) as f64).abs() < 1e-12, "frame {t}: {n}");
        }
        assert!(parts[1].abs() < 1e-12 && parts[0] > 0.0, "the shifted joint carries it: {parts:?}");
        // Without the shift it drains by k a frame: from 3 to 0 in 6 frames.
        for t in 0..6 {
            let n = cusum.update(&[0.0, 0.0], &sigma_inverse, &mut parts).sqrt();
            assert!((n - (2.5 - 0.5 * t as f64)).abs() < 1e-12, "draining frame {t}: {n}");
        }
    }

    #[test]
    fn start_clips_at_two_root_j_and_start_unclipped_does_not() {
        // One innovation 10 spreads long along joint 0 (J = 2, so 2√J ≈ 2.83):
        // clipped, the CUSUM holds 2√J − k; unclipped, 10 − k.
        let sigma_inverse = [1.0, 0.0, 0.0, 1.0];
        let (k, limit) = (0.5, 2.0 * 2f64.sqrt());
        let mut parts = [0.0; 2];
        let rule = Accumulation::Cusum { k };
        let clipped = rule.start(2).update(&[10.0, 0.0], &sigma_inverse, &mut parts).sqrt();
        assert!((clipped - (limit - k)).abs() < 1e-12, "{clipped}");
        assert_eq!(rule.start(2), rule.start_with(2, Clip::Huber));
        let unclipped = rule.start_unclipped(2).update(&[10.0, 0.0], &sigma_inverse, &mut parts).sqrt();
        assert!((unclipped - (10.0 - k)).abs() < 1e-12, "{unclipped}");
        // The same for the MEWMA: T² = (2 − λ)/λ · λ² u² = λ (2 − λ) u².
        let lambda = 0.1;
        let rule = Accumulation::Mewma { lambda };
        let clipped = rule.start(2).update(&[10.0, 0.0], &sigma_inverse, &mut parts);
        assert!((clipped - lambda * (2.0 - lambda) * limit * limit).abs() < 1e-12, "{clipped}");
        let unclipped = rule.start_unclipped(2).update(&[10.0, 0.0], &sigma_inverse, &mut parts);
        assert!((unclipped - lambda * (2.0 - lambda) * 100.0).abs() < 1e-12, "{unclipped}");
        // Innovations inside the limit are untouched either way.
        let (a, b) = (
            rule.start(2).update(&[1.0, -2.0], &sigma_inverse, &mut parts),
            rule.start_unclipped(2).update(&[1.0, -2.0], &sigma_inverse, &mut parts),
        );
        assert!((a - b).abs() < 1e-15, "{a} vs {b}");
    }

    #[test]
    fn lambda_outside_the_unit_interval_is_refused() {
        assert!(Accumulation::Mewma { lambda: 0.0 }.check().is_err());
        assert!(Accumulation::Mewma { lambda: 1.5 }.check().is_err());
        assert!(Accumulation::Mewma { lambda: 0.1 }.check().is_ok());
        assert!(Accumulation::Cusum { k: -1.0 }.check().is_err());
        assert!(Accumulation::Cusum { k: f64::NAN }.check().is_err());
        assert!(Accumulation::Cusum { k: 0.5 }.check().is_ok());
        assert!(Accumulation::Glr { window: 0 }.check().is_err());
        assert!(Accumulation::Glr { window: 50 }.check().is_ok());
    }

    #[test]
    fn glr_finds_the_onset_of_a_shift_and_is_chi2_for_a_fixed_onset() {
        let sigma_inverse = [1.0, 0.0, 0.0, 1.0];
        let mut glr = Accumulation::Glr { window: 20 }.start(2);
        let mut parts = [0.0; 2];
        // Ten zero innovations, then five of (1, 0): the best onset is five
        // frames back, k ū² = 5 · 1 = 5, all of it on joint 0.
        for _ in 0..10 {
            assert!(glr.update(&[0.0, 0.0], &sigma_inverse, &mut parts).abs() < 1e-15);
        }
        let mut g = 0.0;
        for _ in 0..5 {
            g = glr.update(&[1.0, 0.0], &sigma_inverse, &mut parts);
        }
        assert!((g - 5.0).abs() < 1e-12, "{g}");
        assert!((parts[0] - 5.0).abs() < 1e-12 && parts[1].abs() < 1e-12, "{parts:?}");
        // With a window of 1 it is each frame's g_t, χ²_2 in control.
        let mut one = Accumulation::Glr { window: 1 }.start(2);
        let mut next = normals(11);
        let (mut sum, n) = (0.0, 50_000);
        for _ in 0..n {
            sum += one.update(&[next(), next()], &sigma_inverse, &mut parts);
        }
        assert!((sum / n as f64 - 2.0).abs() < 0.05, "{}", sum / n as f64);
        // It forgets a shift older than its window.
        for _ in 0..20 {
            g = glr.update(&[0.0, 0.0], &sigma_inverse, &mut parts);
        }
        assert!(g.abs() < 1e-12, "{g}");
    }
}
