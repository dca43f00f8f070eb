//! The multivariate EWMA (Lowry et al., 1992): measured, not the default.
//!
//! It keeps `S_t = (1 − λ) S_{t−1} + λ u_t` of the standardized innovations
//! `u_t = (r_t − m̂_t) / √Ω̂_t` (covariance `Σ` under normal operation) and
//! tests `T²_t = (2 − λ)/λ · S_tᵀ Σ⁻¹ S_t`. For independent Gaussian
//! innovations `T²_t` is `χ²_J` at stationarity, so a threshold means a
//! per-frame false-alarm rate as for `g_t`; the calibrated threshold does not
//! rely on that. Selected by [`Accumulation::Mewma`](super::Accumulation::Mewma).

/// Takes the (clipped, by `clip`) innovation `e` into the smoothed `state`;
/// returns the factor of `state`'s Mahalanobis norm that is tested.
pub(super) fn update(state: &mut [f64], e: &[f64], lambda: f64, clip: f64) -> f64 {
    for (s, x) in state.iter_mut().zip(e) {
        *s = (1.0 - lambda) * *s + lambda * clip * x;
    }
    (2.0 - lambda) / lambda
}
