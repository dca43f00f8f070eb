//! The windowed GLR of a mean shift (generalized likelihood ratio, Lai 1995):
//! measured, not the default.
//!
//! It tests a mean shift that began at most `W` frames ago:
//! `G_t = max_{1≤k≤W} k ū_kᵀ Σ⁻¹ ū_k`, `ū_k` the mean of the last `k`
//! innovations. Each term is `χ²_J` in control; the maximum picks the onset
//! that fits best. `O(W J²)` a frame. Selected by
//! [`Accumulation::Glr`](super::Accumulation::Glr).

use super::quadratic;

/// The last `window` innovations, a ring (`W x J`), and how many were taken.
pub(super) struct Ring<'a> {
    pub history: &'a mut [f64],
    pub seen: &'a mut usize,
    pub window: usize,
}

/// Takes the (clipped, by `clip`) innovation `e` into the ring; leaves in `best_sum`
/// the sum of the last `k` innovations for the best onset `k`, and
/// returns `1/k`, the factor of its Mahalanobis norm that is tested.
pub(super) fn update(ring: Ring<'_>, best_sum: &mut [f64], e: &[f64], clip: f64, sigma_inverse: &[f64]) -> f64 {
    let Ring { history, seen, window } = ring;
    let j = e.len();
    let slot = *seen % window;
    for (h, x) in history[slot * j..(slot + 1) * j].iter_mut().zip(e) {
        *h = clip * x;
    }
    *seen += 1;
    // Sums of the last k innovations, newest first; keep the best k.
    let mut sum = vec![0.0; j];
    let (mut best, mut best_k) = (f64::NEG_INFINITY, 1);
    for k in 1..=(*seen).min(window) {
        let slot = (*seen - k) % window;
        for (s, h) in sum.iter_mut().zip(&history[slot * j..(slot + 1) * j]) {
            *s += h;
        }
        // k ūᵀ Σ⁻¹ ū = (Σu)ᵀ Σ⁻¹ (Σu) / k.
        let g = quadratic(&sum, sigma_inverse) / k as f64;
        if g > best {
            (best, best_k) = (g, k);
            best_sum.copy_from_slice(&sum);
        }
    }
    1.0 / best_k as f64
}
