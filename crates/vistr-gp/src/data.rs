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
    let first = replications.first().ok_or(GpError::TooFewReplications { got: 0, need: 1 })?;
    let (t, j) = (first.nrows(), first.ncols());
    if j == 0 {
        return Err(GpError::NoJoints);
    }
    if t < 2 {
        return Err(GpError::TooFewFrames { got: t, need: 2 });
    }
    for (i, r) in replications.iter().enumerate() {
        if (r.nrows(), r.ncols()) != (t, j) {
            return Err(GpError::ReplicationShape { replication: i, expected: (t, j), got: (r.nrows(), r.ncols()) });
        }
        check_finite(i, r)?;
    }
    Ok((t, j))
}

/// Refuses the first NaN or infinity of replication `index`, frame by frame.
fn check_finite(index: usize, replication: &Mat<f64>) -> Result<()> {
    for frame in 0..replication.nrows() {
        for joint in 0..replication.ncols() {
            let value = replication[(frame, joint)];
            if !value.is_finite() {
                return Err(GpError::NonFiniteReplication { replication: index, frame, joint, value });
            }
        }
    }
    Ok(())
}

impl Centered {
    /// Centres on the per-frame empirical mean of the replications.
    ///
    /// # Errors
    /// [`GpError::TooFewReplications`] for fewer than two replications,
    /// [`GpError::NoJoints`] or [`GpError::TooFewFrames`] if the first has no
    /// columns or fewer than two frames, [`GpError::ReplicationShape`] if they
    /// differ in shape, [`GpError::NonFiniteReplication`] for a non-finite
    /// value (named by replication, frame and joint).
    pub fn empirical(replications: &[Mat<f64>]) -> Result<Self> {
        let n = replications.len();
        if n < 2 {
            return Err(GpError::TooFewReplications { got: n, need: 2 });
        }
        let (t, j) = check_shapes(replications)?;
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
    /// [`GpError::ShapeMismatch`] if `mean` has another shape.
    pub fn with_mean(replications: &[Mat<f64>], mean: Mat<f64>) -> Result<Self> {
        let (t, j) = check_shapes(replications)?;
        if (mean.nrows(), mean.ncols()) != (t, j) {
            return Err(GpError::ShapeMismatch {
                what: "the prior mean",
                expected: (t, j),
                got: (mean.nrows(), mean.ncols()),
            });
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
/// [`GpError::TooFewReplications`] for none, [`GpError::ReplicationJoints`]
/// and [`GpError::NonFiniteReplication`] naming the replication (and the
/// frame and joint).
pub(crate) fn checked_joints(replications: &[Mat<f64>]) -> Result<usize> {
    let j = replications.first().map(|r| r.ncols()).ok_or(GpError::TooFewReplications { got: 0, need: 1 })?;
    for (i, r) in replications.iter().enumerate() {
        if r.ncols() != j {
            return Err(GpError::ReplicationJoints { replication: i, expected: j, got: r.ncols() });
        }
        check_finite(i, r)?;
    }
    Ok(j)
}
