//! Training replications centred on the prior mean.

use faer::Mat;

use crate::error::{GpError, Result};

/// Where the prior mean `M` came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum MeanSource {
    /// The per-frame average of the same replications (the paper's choice,
    /// `m(t) = (1/N) Σ_i r_t^i`). It costs one replication's worth of degrees
    /// of freedom, see [`crate::SigmaEstimate`].
    Empirical,
    /// Given by the caller, not estimated from these replications.
    Given,
}

/// `N` replications `R_i` (`T × J`) and the prior mean `M`, stored centred and
/// side by side as the `T × NJ` matrix `[R_1 − M, …, R_N − M]`.
#[derive(Debug, Clone)]
pub struct Centered {
    pub(crate) stacked: Mat<f64>,
    pub(crate) mean: Mat<f64>,
    pub(crate) replications: usize,
    pub(crate) joints: usize,
    pub(crate) source: MeanSource,
}

fn check_shapes(replications: &[Mat<f64>]) -> Result<(usize, usize)> {
    let first = replications.first().ok_or_else(|| GpError::InvalidData("no replications given".into()))?;
    let (t, j) = (first.nrows(), first.ncols());
    if t < 2 || j == 0 {
        return Err(GpError::InvalidData(format!("replication 0 is {t}x{j}: need at least 2 frames and 1 joint")));
    }
    for (i, r) in replications.iter().enumerate() {
        if (r.nrows(), r.ncols()) != (t, j) {
            return Err(GpError::InvalidData(format!(
                "replication {i} is {}x{}, replication 0 is {t}x{j} (bring them onto one grid with unify_lengths)",
                r.nrows(),
                r.ncols()
            )));
        }
        for col in 0..j {
            for row in 0..t {
                let v = r[(row, col)];
                if !v.is_finite() {
                    return Err(GpError::InvalidData(format!(
                        "replication {i} has the non-finite value {v} at frame {row}, joint {col}"
                    )));
                }
            }
        }
    }
    Ok((t, j))
}

impl Centered {
    /// Centres on the per-frame empirical mean of the replications.
    ///
    /// # Errors
    /// [`GpError::InvalidData`] if there are fewer than two replications, they
    /// differ in shape, or hold a non-finite value (named by replication,
    /// frame and joint).
    pub fn empirical(replications: &[Mat<f64>]) -> Result<Self> {
        let (t, j) = check_shapes(replications)?;
        let n = replications.len();
        if n < 2 {
            return Err(GpError::InvalidData(format!("an empirical mean needs at least 2 replications, got {n}")));
        }
        let mut mean = Mat::<f64>::zeros(t, j);
        for r in replications {
            mean += r;
        }
        mean *= faer::Scale(1.0 / n as f64);
        Ok(Self::build(replications, mean, MeanSource::Empirical))
    }

    /// Centres on a given prior mean `mean` (`T × J`).
    ///
    /// # Errors
    /// As [`Centered::empirical`] (one replication is enough), and
    /// [`GpError::InvalidData`] if `mean` has another shape.
    pub fn with_mean(replications: &[Mat<f64>], mean: Mat<f64>) -> Result<Self> {
        let (t, j) = check_shapes(replications)?;
        if (mean.nrows(), mean.ncols()) != (t, j) {
            return Err(GpError::InvalidData(format!(
                "the prior mean is {}x{}, the replications are {t}x{j}",
                mean.nrows(),
                mean.ncols()
            )));
        }
        Ok(Self::build(replications, mean, MeanSource::Given))
    }

    fn build(replications: &[Mat<f64>], mean: Mat<f64>, source: MeanSource) -> Self {
        let (t, j) = (mean.nrows(), mean.ncols());
        let n = replications.len();
        let stacked = Mat::from_fn(t, n * j, |row, c| replications[c / j][(row, c % j)] - mean[(row, c % j)]);
        Self { stacked, mean, replications: n, joints: j, source }
    }

    /// Number of frames `T`.
    pub fn frames(&self) -> usize {
        self.mean.nrows()
    }

    /// Number of joints `J`.
    pub fn joints(&self) -> usize {
        self.joints
    }

    /// Number of replications `N`.
    pub fn replications(&self) -> usize {
        self.replications
    }

    /// The prior mean `M` (`T × J`).
    pub fn mean(&self) -> &Mat<f64> {
        &self.mean
    }

    /// Where the mean came from.
    pub fn source(&self) -> MeanSource {
        self.source
    }
}

/// The joint count `J` of replications (`T_i × J` each), after checking that
/// there is at least one, that they agree on `J` and that every value is
/// finite.
///
/// # Errors
/// [`GpError::InvalidData`] naming the replication, frame and joint.
pub(crate) fn checked_joints(replications: &[Mat<f64>]) -> Result<usize> {
    let j =
        replications.first().map(|r| r.ncols()).ok_or_else(|| GpError::InvalidData("no replications given".into()))?;
    for (i, r) in replications.iter().enumerate() {
        if r.ncols() != j {
            return Err(GpError::InvalidData(format!(
                "replication {i} has {} joints, replication 0 has {j}",
                r.ncols()
            )));
        }
        for t in 0..r.nrows() {
            for c in 0..j {
                let v = r[(t, c)];
                if !v.is_finite() {
                    return Err(GpError::InvalidData(format!(
                        "replication {i} has the non-finite value {v} at frame {t}, joint {c}"
                    )));
                }
            }
        }
    }
    Ok(j)
}
