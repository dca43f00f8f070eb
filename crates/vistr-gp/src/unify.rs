//! Bringing replications of slightly different lengths onto one grid.
//!
//! Real cycles differ by a few frames. Every cycle starts at the same
//! physical event (frame 0 is the start of the job), and a live detector sees
//! frame `t` of the current cycle without knowing how long the cycle will be.
//! So frame `t` of one replication is compared with frame `t` of the others:
//! replications are aligned at their first frame and **truncated to the
//! shortest one**. Resampling each cycle onto a common length would need the
//! length of the cycle being tested, which a live detector does not have.
//!
//! Truncation is refused when it would drop more than
//! [`UnifySettings::max_dropped_fraction`] of any replication: that is not a
//! "slightly different" length but a different job or a broken recording.

use faer::Mat;

use crate::error::{GpError, Result};

/// How much truncation is tolerated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UnifySettings {
    /// Largest fraction of a replication's frames that may be cut off.
    pub max_dropped_fraction: f64,
}

impl Default for UnifySettings {
    /// At most 5 % (about 30 frames of a 634-frame cycle).
    fn default() -> Self {
        Self { max_dropped_fraction: 0.05 }
    }
}

/// What [`unify_lengths`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct Unified {
    /// The replications, each `frames × J`.
    pub replications: Vec<Mat<f64>>,
    /// The common length `T` (the shortest input).
    pub frames: usize,
    /// Frames dropped from the end of each input, in input order.
    pub dropped: Vec<usize>,
}

/// Truncates every replication (`T_i × J`, frames in rows) to the shortest.
///
/// # Errors
/// [`GpError::TooFewReplications`] if there are none,
/// [`GpError::ReplicationJoints`] if they disagree on the number of joints
/// (columns), [`GpError::EmptyReplication`] if one has no frames, and
/// [`GpError::TooMuchTruncation`] if truncation would drop more than
/// `settings.max_dropped_fraction` of one of them (naming the replication
/// and both lengths).
pub fn unify_lengths(replications: &[Mat<f64>], settings: &UnifySettings) -> Result<Unified> {
    let first = replications.first().ok_or(GpError::TooFewReplications { got: 0, need: 1 })?;
    let joints = first.ncols();
    for (i, r) in replications.iter().enumerate() {
        if r.ncols() != joints {
            return Err(GpError::ReplicationJoints { replication: i, expected: joints, got: r.ncols() });
        }
        if r.nrows() == 0 {
            return Err(GpError::EmptyReplication { replication: i });
        }
    }
    let frames = replications.iter().map(|r| r.nrows()).min().unwrap_or(0);
    let mut dropped = Vec::with_capacity(replications.len());
    for (i, r) in replications.iter().enumerate() {
        let cut = r.nrows() - frames;
        if cut as f64 > settings.max_dropped_fraction * r.nrows() as f64 {
            return Err(GpError::TooMuchTruncation {
                replication: i,
                frames: r.nrows(),
                shortest: frames,
                max_dropped_fraction: settings.max_dropped_fraction,
            });
        }
        dropped.push(cut);
    }
    Ok(Unified {
        replications: replications.iter().map(|r| r.subrows(0, frames).to_owned()).collect(),
        frames,
        dropped,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn truncates_to_the_shortest_keeping_the_start() {
        let a = Mat::from_fn(100, 2, |i, j| (i * 10 + j) as f64);
        let b = Mat::from_fn(98, 2, |i, j| -((i * 10 + j) as f64));
        let u = unify_lengths(&[a.clone(), b], &UnifySettings::default()).unwrap();
        assert_eq!(u.frames, 98);
        assert_eq!(u.dropped, vec![2, 0]);
        assert_eq!(u.replications[0], a.subrows(0, 98).to_owned());
    }

    #[test]
    fn refuses_a_much_shorter_replication() {
        let a = Mat::<f64>::zeros(100, 2);
        let b = Mat::<f64>::zeros(50, 2);
        let err = unify_lengths(&[a, b], &UnifySettings::default()).unwrap_err();
        assert_eq!(
            err,
            GpError::TooMuchTruncation { replication: 0, frames: 100, shortest: 50, max_dropped_fraction: 0.05 }
        );
        assert_eq!(
            err.to_string(),
            "replication 0 has 100 frames but the shortest has 50: truncating would drop 50 frames, more than 0.05 of it"
        );
    }

    #[test]
    fn refuses_mismatched_joints() {
        let err =
            unify_lengths(&[Mat::<f64>::zeros(5, 2), Mat::<f64>::zeros(5, 3)], &UnifySettings::default()).unwrap_err();
        assert_eq!(err, GpError::ReplicationJoints { replication: 1, expected: 2, got: 3 });
        assert_eq!(err.to_string(), "replication 1 has 3 joints, replication 0 has 2");
    }
}
