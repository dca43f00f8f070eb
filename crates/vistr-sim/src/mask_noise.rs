//! Tracker-like mask noise: flipped boundary pixels, rare speckles, a rare missing chunk.

use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};
use vistr_data::Mask;

use crate::error::{Result, SimError};

/// How a segmentation tracker (SAM-Track) corrupts a perfect silhouette. Pixel sizes are given
/// for a 640-pixel-wide image and scale with the width.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MaskNoiseConfig {
    /// Probability that a pixel on the silhouette's boundary (either side) is flipped.
    pub boundary_flip_prob: f64,
    /// Probability per frame of spurious foreground speckles (1 to 3 small blobs).
    pub speckle_prob: f64,
    /// Largest speckle radius (pixels at 640 wide).
    pub speckle_max_radius_px: f64,
    /// Probability per frame that a chunk of the robot is missing.
    pub chunk_prob: f64,
    /// Radius range of the missing chunk (pixels at 640 wide).
    pub chunk_radius_px: [f64; 2],
}

impl Default for MaskNoiseConfig {
    fn default() -> Self {
        Self {
            boundary_flip_prob: 0.1,
            speckle_prob: 0.02,
            speckle_max_radius_px: 2.5,
            chunk_prob: 0.005,
            chunk_radius_px: [6.0, 14.0],
        }
    }
}

impl MaskNoiseConfig {
    /// No mask noise.
    pub fn none() -> Self {
        Self {
            boundary_flip_prob: 0.0,
            speckle_prob: 0.0,
            speckle_max_radius_px: 0.0,
            chunk_prob: 0.0,
            chunk_radius_px: [0.0, 0.0],
        }
    }

    /// Checks the settings.
    ///
    /// # Errors
    /// [`SimError::InvalidConfig`] for probabilities outside [0, 1] or negative radii.
    pub fn check(&self) -> Result<()> {
        for (name, p) in [
            ("boundary_flip_prob", self.boundary_flip_prob),
            ("speckle_prob", self.speckle_prob),
            ("chunk_prob", self.chunk_prob),
        ] {
            if !(0.0..=1.0).contains(&p) {
                return Err(SimError::InvalidConfig {
                    field: format!("noise.mask.{name}"),
                    reason: format!("must be in [0, 1], got {p}"),
                });
            }
        }
        let [lo, hi] = self.chunk_radius_px;
        if !(self.speckle_max_radius_px >= 0.0 && lo >= 0.0 && hi >= lo) {
            return Err(SimError::InvalidConfig {
                field: "noise.mask".into(),
                reason: format!(
                    "radii must be >= 0 with chunk_radius_px[0] <= [1], got speckle {} chunk {:?}",
                    self.speckle_max_radius_px, self.chunk_radius_px
                ),
            });
        }
        Ok(())
    }

    /// Applies the noise to `mask` using `rng` (the simulator gives every frame its own
    /// generator).
    pub fn apply(&self, mask: &mut Mask, rng: &mut impl Rng) {
        let scale = mask.width() as f64 / 640.0;
        if self.boundary_flip_prob > 0.0 {
            let boundary = boundary(mask);
            for (r, c) in boundary.iter_ones() {
                if rng.random_bool(self.boundary_flip_prob) {
                    let v = mask.get(r, c);
                    mask.set(r, c, !v);
                }
            }
        }
        if rng.random_bool(self.speckle_prob) {
            let n = rng.random_range(1..=3);
            for _ in 0..n {
                let r = rng.random_range(0.0..mask.height() as f64);
                let c = rng.random_range(0.0..mask.width() as f64);
                let radius = rng.random_range(0.5..=(self.speckle_max_radius_px * scale).max(0.5));
                paint_disk(mask, r, c, radius, true);
            }
        }
        if rng.random_bool(self.chunk_prob) {
            let count = mask.count_ones();
            if count > 0 {
                let k = rng.random_range(0..count);
                let (r, c) = mask.iter_ones().nth(k).expect("k < count_ones");
                let [lo, hi] = self.chunk_radius_px;
                let radius = rng.random_range(lo * scale..=hi * scale);
                paint_disk(mask, r as f64 + 0.5, c as f64 + 0.5, radius, false);
            }
        }
    }
}

/// Pixels whose centre lies within `radius` of (`r`, `c`) (image coordinates) set to `value`.
fn paint_disk(mask: &mut Mask, r: f64, c: f64, radius: f64, value: bool) {
    let (h, w) = (mask.height() as f64, mask.width() as f64);
    let r0 = (r - radius - 0.5).ceil().max(0.0) as usize;
    let r1 = (r + radius - 0.5).floor().min(h - 1.0);
    let c0 = (c - radius - 0.5).ceil().max(0.0) as usize;
    let c1 = (c + radius - 0.5).floor().min(w - 1.0);
    if r1 < 0.0 || c1 < 0.0 {
        return;
    }
    for row in r0..=r1 as usize {
        for col in c0..=c1 as usize {
            let (dr, dc) = (row as f64 + 0.5 - r, col as f64 + 0.5 - c);
            if dr * dr + dc * dc <= radius * radius {
                mask.set(row, col, value);
            }
        }
    }
}

/// Pixels that differ from at least one of their four neighbours (outside the image counts as
/// background): the one-pixel bands on both sides of the silhouette's outline.
pub fn boundary(mask: &Mask) -> Mask {
    let (h, w) = (mask.height(), mask.width());
    let wpr = mask.words_per_row();
    let pad = if w % 64 == 0 { u64::MAX } else { (1u64 << (w % 64)) - 1 };
    let zero = vec![0u64; wpr];
    let mut out = Vec::with_capacity(h * wpr);
    for r in 0..h {
        let cur = mask.row_words(r);
        let up = if r > 0 { mask.row_words(r - 1) } else { &zero };
        let down = if r + 1 < h { mask.row_words(r + 1) } else { &zero };
        for i in 0..wpr {
            let left = (cur[i] << 1) | if i > 0 { cur[i - 1] >> 63 } else { 0 };
            let right = (cur[i] >> 1) | if i + 1 < wpr { cur[i + 1] << 63 } else { 0 };
            let all = up[i] & down[i] & left & right;
            let any = up[i] | down[i] | left | right;
            let mut b = (cur[i] & !all) | (!cur[i] & any);
            if i + 1 == wpr {
                b &= pad;
            }
            out.push(b);
        }
    }
    Mask::from_words(h, w, out)
}
