//! A mask clean-up pipeline for a stream of frames: a causal temporal
//! median, then an opening, then a closing (each optional).

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

use crate::Mask;
use crate::morphology::temporal_median;

/// Which clean-up steps run on every mask before an estimator sees it.
///
/// The median is causal: frame `t` is the per-pixel median of frames
/// `t − median_frames + 1 ..= t`, so a live stream and a recorded run get the
/// same masks (at a lag of about `median_frames / 2` frames during motion,
/// which an estimator fitted on cleaned masks learns).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct MaskCleanup {
    /// Frames in the temporal median, odd; 1 = none.
    pub median_frames: usize,
    /// A 3 x 3 opening (removes specks and spurs).
    pub open: bool,
    /// A 3 x 3 closing (fills holes and notches).
    pub close: bool,
}

impl Default for MaskCleanup {
    /// No clean-up.
    fn default() -> Self {
        Self::NONE
    }
}

impl MaskCleanup {
    /// No clean-up: masks pass unchanged.
    pub const NONE: Self = Self { median_frames: 1, open: false, close: false };

    /// Whether every mask passes unchanged.
    pub fn is_none(&self) -> bool {
        self.median_frames == 1 && !self.open && !self.close
    }

    /// Checks the settings.
    ///
    /// # Errors
    /// [`EvenMedianWindow`] when `median_frames` is even or zero.
    pub fn check(&self) -> Result<(), EvenMedianWindow> {
        if self.median_frames.is_multiple_of(2) {
            return Err(EvenMedianWindow { median_frames: self.median_frames });
        }
        Ok(())
    }

    /// The steps, in words (`"none"` when there are none).
    pub fn describe(&self) -> String {
        let mut steps = Vec::new();
        if self.median_frames > 1 {
            steps.push(format!("temporal median of {} frames", self.median_frames));
        }
        if self.open {
            steps.push("3 x 3 opening".to_string());
        }
        if self.close {
            steps.push("3 x 3 closing".to_string());
        }
        if steps.is_empty() { "none".to_string() } else { steps.join(", then ") }
    }

    /// A cleaner for one stream of frames.
    pub fn cleaner(&self) -> MaskCleaner {
        MaskCleaner { cleanup: *self, recent: VecDeque::with_capacity(self.median_frames) }
    }

    /// Every mask of one recorded run, cleaned as a stream would be.
    pub fn clean_run(&self, masks: &[Mask]) -> Vec<Mask> {
        if self.is_none() {
            return masks.to_vec();
        }
        let mut cleaner = self.cleaner();
        masks.iter().map(|m| cleaner.push(m)).collect()
    }
}

/// The refusal of [`MaskCleanup::check`]: a temporal median over an even
/// number of frames (or none) has no middle frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("median_frames = {median_frames}: the temporal median takes an odd number of frames")]
pub struct EvenMedianWindow {
    /// The refused `median_frames`.
    pub median_frames: usize,
}

/// The state of a [`MaskCleanup`] along one stream: the last raw frames
/// (serializable, so a stream's state can be checkpointed).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MaskCleaner {
    cleanup: MaskCleanup,
    recent: VecDeque<Mask>,
}

impl MaskCleaner {
    /// The next frame, cleaned. Until `median_frames` frames were seen, the
    /// median takes the largest odd number of the latest ones.
    pub fn push(&mut self, mask: &Mask) -> Mask {
        let mut out = if self.cleanup.median_frames > 1 {
            if self.recent.len() == self.cleanup.median_frames {
                self.recent.pop_front();
            }
            self.recent.push_back(mask.clone());
            let odd = self.recent.len() - (1 - self.recent.len() % 2);
            let latest: Vec<&Mask> = self.recent.iter().skip(self.recent.len() - odd).collect();
            temporal_median(&latest)
        } else {
            mask.clone()
        };
        if self.cleanup.open {
            out = out.opened();
        }
        if self.cleanup.close {
            out = out.closed();
        }
        out
    }

    /// Forgets the frames seen (after a gap, or a mask of another size).
    pub fn reset(&mut self) {
        self.recent.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(offset: usize) -> Mask {
        Mask::from_fn(20, 70, |r, c| (4..14).contains(&r) && (offset..offset + 12).contains(&c))
    }

    #[test]
    fn the_median_removes_a_one_frame_cut_out_and_lags_motion() {
        let cleanup = MaskCleanup { median_frames: 3, ..MaskCleanup::NONE };
        let mut cut = square(10);
        for c in 12..18 {
            cut.set(8, c, false);
        }
        let frames = [square(10), square(10), cut, square(10), square(11)];
        let cleaned = cleanup.clean_run(&frames);
        assert_eq!(cleaned[2], square(10), "the cut-out is outvoted");
        // The median of offsets 10, 10, 11: still 10 (a lag of one frame).
        assert_eq!(cleaned[4], square(10));
        assert_eq!(cleaned[0], square(10), "the first frame passes (a median of one)");
    }

    #[test]
    fn opening_then_closing_clean_specks_and_holes() {
        let cleanup = MaskCleanup { median_frames: 1, open: true, close: true };
        let mut noisy = square(20);
        noisy.set(1, 60, true);
        noisy.set(9, 25, false);
        assert_eq!(cleanup.clean_run(&[noisy]), vec![square(20)]);
    }

    #[test]
    fn none_passes_masks_unchanged_and_even_windows_are_refused() {
        let mut noisy = square(5);
        noisy.set(0, 0, true);
        assert_eq!(MaskCleanup::NONE.clean_run(std::slice::from_ref(&noisy)), vec![noisy]);
        assert!(MaskCleanup::NONE.is_none());
        let even = MaskCleanup { median_frames: 2, ..MaskCleanup::NONE };
        assert_eq!(even.check(), Err(EvenMedianWindow { median_frames: 2 }));
        assert!(even.check().unwrap_err().to_string().contains("median_frames = 2"));
        let zero = MaskCleanup { median_frames: 0, ..MaskCleanup::NONE };
        assert_eq!(zero.check(), Err(EvenMedianWindow { median_frames: 0 }));
        assert_eq!(
            MaskCleanup { median_frames: 3, open: true, close: false }.describe(),
            "temporal median of 3 frames, then 3 x 3 opening"
        );
    }
}
