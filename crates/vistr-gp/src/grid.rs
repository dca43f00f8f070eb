//! The regular time grid an MVGP lives on.

/// `frames` equally spaced inputs `t_i = i · step`, `i = 0..frames`.
///
/// Frame `i` of every replication sits at `t_i`. With `step = 1` the length
/// scale is measured in frames; with `step = 1/30` in seconds of a 30 fps
/// video. Only differences of inputs matter (the kernels are stationary).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct TimeGrid {
    /// Number of frames `T`.
    pub frames: usize,
    /// Spacing between consecutive frames.
    pub step: f64,
}

impl TimeGrid {
    /// A grid of `frames` frames `step` apart.
    ///
    /// # Panics
    /// If `step` is not finite and positive.
    #[track_caller]
    pub fn new(frames: usize, step: f64) -> Self {
        assert!(step.is_finite() && step > 0.0, "grid step must be finite and positive, got {step}");
        Self { frames, step }
    }

    /// The inputs `t_i`.
    pub fn times(&self) -> Vec<f64> {
        (0..self.frames).map(|i| i as f64 * self.step).collect()
    }
}
