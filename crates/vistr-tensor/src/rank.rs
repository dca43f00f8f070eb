//! Choosing Tucker ranks: fixed, full, or by the energy rule.

use crate::TensorError;

/// How many components to keep in one mode.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ModeRank {
    /// Exactly this many (must be in `[1, I_n]`).
    Fixed(usize),
    /// The smallest rank whose components keep at least this share, in (0, 1],
    /// of the squared Frobenius norm (the energy) of the mode-n unfolding:
    /// the smallest `R` with `sum(s_i^2, i < R) >= share * sum(s_i^2)`. The
    /// paper keeps more than 95% (`Energy(0.95)`).
    Energy(f64),
    /// Every component (`R = I_n`, no truncation).
    Full,
}

impl ModeRank {
    /// Resolves the rule against the mode size and the mode's energies (squared
    /// singular values, or eigenvalues of the mode Gram matrix, any order).
    ///
    /// # Errors
    /// [`TensorError::RankOutOfRange`] for a fixed rank outside `[1, size]`,
    /// [`TensorError::EnergyShare`] for a share outside (0, 1].
    pub fn resolve(self, mode: usize, size: usize, energies: &[f64]) -> Result<usize, TensorError> {
        match self {
            ModeRank::Fixed(rank) if rank == 0 || rank > size => Err(TensorError::RankOutOfRange { mode, size, rank }),
            ModeRank::Fixed(rank) => Ok(rank),
            ModeRank::Full => Ok(size),
            ModeRank::Energy(share) => energy_rank(energies, share).map(|rank| rank.min(size)),
        }
    }
}

/// The smallest number of leading energies (sorted in decreasing order first)
/// whose sum is at least `share` of the total. Negative values (round-off in an
/// eigendecomposition of a Gram matrix) count as zero. An all-zero spectrum
/// gives rank 1.
///
/// # Errors
/// [`TensorError::EnergyShare`] if `share` is not in (0, 1].
pub fn energy_rank(energies: &[f64], share: f64) -> Result<usize, TensorError> {
    if !(share > 0.0 && share <= 1.0) {
        return Err(TensorError::EnergyShare(share));
    }
    let mut sorted: Vec<f64> = energies.iter().map(|e| e.max(0.0)).collect();
    sorted.sort_by(|a, b| b.total_cmp(a));
    let total: f64 = sorted.iter().sum();
    if total <= 0.0 {
        return Ok(1);
    }
    // A relative slack of a few ulps so that share = 1 is reached despite round-off.
    let target = share * total * (1.0 - 8.0 * f64::EPSILON);
    let mut kept = 0.0;
    for (i, e) in sorted.iter().enumerate() {
        kept += e;
        if kept >= target {
            return Ok(i + 1);
        }
    }
    Ok(sorted.len())
}

/// The rank rules for every mode, checked against the tensor's order.
pub(crate) fn check_count(ranks: &[ModeRank], order: usize) -> Result<(), TensorError> {
    if ranks.len() == order { Ok(()) } else { Err(TensorError::RankCount { order, got: ranks.len() }) }
}
