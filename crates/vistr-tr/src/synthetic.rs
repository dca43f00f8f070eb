//! A synthetic workload: masks of a planar arm of capsules seen from above.
//!
//! This is not a simulator of the paper's testbed (that is `vistr-sim`); it
//! gives benchmarks, examples and tests masks with the structure of real ones
//! (a few smooth blobs moving over a cycle, repeated with small run-to-run
//! variation) and the joint angles that drew them.

use vistr_data::{Angles, Mask};

/// A planar chain of `joints` capsule links; joint `k` turns link `k` relative to
/// link `k - 1`, the base sits at the image centre.
#[derive(Clone, Debug, PartialEq)]
pub struct SyntheticArm {
    /// Mask height.
    pub height: usize,
    /// Mask width.
    pub width: usize,
    /// The number of joints (and links).
    pub joints: usize,
    /// Frames per cycle.
    pub cycle_length: usize,
    /// Seeds the run-to-run variation.
    pub seed: u64,
}

impl SyntheticArm {
    /// The paper's scale: 480 x 640 masks, 6 joints, 634 frames per cycle.
    pub fn paper_scale() -> Self {
        Self { height: 480, width: 640, joints: 6, cycle_length: 634, seed: 7 }
    }

    /// The joint angles (radians) of frame `t` of run `run`: smooth periodic
    /// trajectories whose amplitudes and phases vary slightly between runs.
    pub fn angles(&self, run: usize, t: usize) -> Vec<f64> {
        let mut rng = SplitMix(self.seed ^ (run as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let phase = 2.0 * std::f64::consts::PI * t as f64 / self.cycle_length as f64;
        (0..self.joints)
            .map(|j| {
                let amplitude = [1.2, 0.8, 0.9, 0.6, 0.7, 0.5][j % 6] * (1.0 + 0.05 * rng.symmetric());
                let shift = 0.1 * rng.symmetric();
                let offset = [0.3, -0.4, 0.5, -0.2, 0.3, 0.1][j % 6];
                offset + amplitude * ((j + 1) as f64 * 0.5 * phase + j as f64 + shift).sin()
            })
            .collect()
    }

    /// The mask of an arm pose.
    ///
    /// # Panics
    /// If `angles.len() != self.joints`.
    #[track_caller]
    pub fn render(&self, angles: &[f64]) -> Mask {
        assert_eq!(angles.len(), self.joints, "one angle per joint");
        let scale = self.height.min(self.width) as f64;
        let mut mask = Mask::new(self.height, self.width);
        let (mut x, mut y) = (self.width as f64 / 2.0, self.height as f64 / 2.0);
        let mut heading = 0.0;
        let mut radius = 0.06 * scale;
        let total: f64 = (0..self.joints).map(|k| 0.8f64.powi(k as i32)).sum();
        for (k, angle) in angles.iter().enumerate() {
            heading += angle;
            let length = 0.42 * scale * 0.8f64.powi(k as i32) / total;
            let (x1, y1) = (x + length * heading.cos(), y + length * heading.sin());
            fill_capsule(&mut mask, (x, y), (x1, y1), radius);
            (x, y) = (x1, y1);
            radius *= 0.85;
        }
        mask
    }

    /// One cycle of run `run`: its masks and their angles (radians).
    pub fn run(&self, run: usize) -> (Vec<Mask>, Angles) {
        let mut masks = Vec::with_capacity(self.cycle_length);
        let mut angles = Vec::with_capacity(self.cycle_length * self.joints);
        for t in 0..self.cycle_length {
            let a = self.angles(run, t);
            masks.push(self.render(&a));
            angles.extend(a);
        }
        (masks, Angles::from_rows(self.joints, angles))
    }
}

/// Sets the pixels whose centres lie within `radius` of the segment `a`-`b`.
fn fill_capsule(mask: &mut Mask, a: (f64, f64), b: (f64, f64), radius: f64) {
    let (h, w) = (mask.height(), mask.width());
    let top = (a.1.min(b.1) - radius).floor().max(0.0) as usize;
    let bottom = ((a.1.max(b.1) + radius).ceil().max(0.0) as usize).min(h);
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let len2 = dx * dx + dy * dy;
    for row in top..bottom {
        let yc = row as f64 + 0.5;
        // The capsule is convex, so its intersection with a row is one interval:
        // the hull of the row's intersections with the end disks and the slab.
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for (px, py) in [a, b] {
            let d2 = radius * radius - (yc - py).powi(2);
            if d2 >= 0.0 {
                lo = lo.min(px - d2.sqrt());
                hi = hi.max(px + d2.sqrt());
            }
        }
        if len2 > 0.0 {
            let len = len2.sqrt();
            let (ux, uy) = (dx / len, dy / len);
            // Along: 0 <= (x - ax) ux + (yc - ay) uy <= len; across: |(x - ax) uy - (yc - ay) ux| <= radius.
            let mut interval = (f64::NEG_INFINITY, f64::INFINITY);
            let mut constrain = |coef: f64, offset: f64, min: f64, max: f64| {
                // min <= coef x + offset <= max
                if coef.abs() < 1e-12 {
                    if offset < min || offset > max {
                        interval = (1.0, 0.0);
                    }
                } else {
                    let (l, r) = ((min - offset) / coef, (max - offset) / coef);
                    interval = (interval.0.max(l.min(r)), interval.1.min(l.max(r)));
                }
            };
            constrain(ux, -a.0 * ux + (yc - a.1) * uy, 0.0, len);
            constrain(uy, -a.0 * uy - (yc - a.1) * ux, -radius, radius);
            if interval.0 <= interval.1 {
                lo = lo.min(interval.0);
                hi = hi.max(interval.1);
            }
        }
        if lo > hi {
            continue;
        }
        // Pixel centres c + 0.5 in [lo, hi].
        let first = (lo - 0.5).ceil().max(0.0) as usize;
        let last = ((hi - 0.5).floor().min(w as f64 - 1.0)).max(-1.0);
        if last < 0.0 || first > last as usize {
            continue;
        }
        set_span(mask.row_words_mut(row), first, last as usize + 1);
    }
}

/// Sets the bits `[start, end)` of a row.
fn set_span(words: &mut [u64], start: usize, end: usize) {
    for (k, word) in words.iter_mut().enumerate() {
        let (lo, hi) = (k * 64, k * 64 + 64);
        let (s, e) = (start.max(lo), end.min(hi));
        if s < e {
            let bits = if e - s == 64 { !0u64 } else { ((1u64 << (e - s)) - 1) << (s - lo) };
            *word |= bits;
        }
    }
}

/// SplitMix64, for reproducible run-to-run variation without a dependency.
struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [-1, 1).
    fn symmetric(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn capsule_rows_match_a_distance_test() {
        let arm = SyntheticArm { height: 60, width: 90, joints: 3, cycle_length: 10, seed: 1 };
        let angles = [0.7, -1.1, 0.9];
        let mask = arm.render(&angles);
        let mut reference = Mask::new(60, 90);
        let scale = 60.0;
        let (mut x, mut y, mut heading, mut radius) = (45.0, 30.0, 0.0, 0.06 * scale);
        let total: f64 = (0..3).map(|k| 0.8f64.powi(k)).sum();
        for (k, angle) in angles.iter().enumerate() {
            heading += angle;
            let length = 0.42 * scale * 0.8f64.powi(k as i32) / total;
            let (x1, y1) = (x + length * f64::cos(heading), y + length * f64::sin(heading));
            for r in 0..60 {
                for c in 0..90 {
                    let (px, py) = (c as f64 + 0.5, r as f64 + 0.5);
                    let (dx, dy) = (x1 - x, y1 - y);
                    let s = (((px - x) * dx + (py - y) * dy) / (dx * dx + dy * dy)).clamp(0.0, 1.0);
                    if (px - x - s * dx).hypot(py - y - s * dy) <= radius {
                        reference.set(r, c, true);
                    }
                }
            }
            (x, y, radius) = (x1, y1, radius * 0.85);
        }
        // Boundary pixels may differ by round-off only.
        assert!(mask.count_differing(&reference) <= 2, "{} pixels differ", mask.count_differing(&reference));
        assert!(mask.count_ones() > 100);
    }
}
