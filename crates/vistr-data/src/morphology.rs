//! Mask clean-up against tracker noise: 3 x 3 binary morphology and a
//! per-pixel temporal median, both on the packed words (64 pixels per step).
//!
//! Pixels outside the mask count as background, as `scipy.ndimage`'s
//! `binary_erosion` / `binary_dilation` with `border_value = 0` and a 3 x 3
//! square structuring element (the golden values in
//! `fixtures/morphology/` come from scipy).

use crate::Mask;

impl Mask {
    /// The 3 x 3 dilation: a pixel is foreground when any pixel of its 3 x 3
    /// neighbourhood is.
    pub fn dilated(&self) -> Mask {
        self.neighbourhood(|a, b| a | b)
    }

    /// The 3 x 3 erosion: a pixel stays foreground when its whole 3 x 3
    /// neighbourhood is (pixels outside the mask count as background).
    pub fn eroded(&self) -> Mask {
        self.neighbourhood(|a, b| a & b)
    }

    /// The opening, erosion then dilation: removes foreground specks and
    /// spurs narrower than 3 pixels.
    pub fn opened(&self) -> Mask {
        self.eroded().dilated()
    }

    /// The closing, dilation then erosion: fills background holes and notches
    /// narrower than 3 pixels.
    pub fn closed(&self) -> Mask {
        self.dilated().eroded()
    }

    /// Combines each pixel's 3 x 3 neighbourhood with `op` (`|` or `&`),
    /// separably: along the row, then across rows.
    fn neighbourhood(&self, op: impl Fn(u64, u64) -> u64 + Copy) -> Mask {
        let (height, width, per_row) = (self.height(), self.width(), self.words_per_row());
        let padding = match width % 64 {
            0 => !0u64,
            used => !(!0u64 << used),
        };
        // Along the row: each pixel with its left and right neighbour.
        let mut along = vec![0u64; self.words().len()];
        for row in 0..height {
            let words = self.row_words(row);
            let out = &mut along[row * per_row..(row + 1) * per_row];
            for i in 0..per_row {
                let before = if i > 0 { words[i - 1] >> 63 } else { 0 };
                let after = if i + 1 < per_row { words[i + 1] << 63 } else { 0 };
                // Bit c of `left` is pixel c - 1, of `right` pixel c + 1.
                let left = (words[i] << 1) | before;
                let right = (words[i] >> 1) | after;
                out[i] = op(op(words[i], left), right);
            }
            out[per_row - 1] &= padding;
        }
        // Across rows: outside rows are background.
        let mut words = vec![0u64; along.len()];
        for row in 0..height {
            for i in 0..per_row {
                let above = if row > 0 { along[(row - 1) * per_row + i] } else { 0 };
                let below = if row + 1 < height { along[(row + 1) * per_row + i] } else { 0 };
                words[row * per_row + i] = op(op(along[row * per_row + i], above), below);
            }
        }
        Mask::from_words(height, width, words)
    }
}

/// The per-pixel median of an odd number of equally sized masks: a pixel is
/// foreground when more than half of the masks have it.
///
/// Counted with bit-sliced adders, 64 pixels at a time.
///
/// # Panics
/// If `masks` is empty or even in length, or the masks differ in size.
#[track_caller]
pub fn temporal_median(masks: &[&Mask]) -> Mask {
    assert!(masks.len() % 2 == 1, "the median of {} masks: it takes an odd number", masks.len());
    let (height, width) = (masks[0].height(), masks[0].width());
    assert!(
        masks.iter().all(|m| (m.height(), m.width()) == (height, width)),
        "the temporal median takes masks of one size"
    );
    let needed = masks.len() / 2 + 1;
    let planes = usize::BITS as usize - masks.len().leading_zeros() as usize;
    let mut count = vec![0u64; planes];
    let words = (0..masks[0].words().len())
        .map(|i| {
            count.fill(0);
            for mask in masks {
                // count += bit, plane by plane, with carry.
                let mut carry = mask.words()[i];
                for plane in count.iter_mut() {
                    let sum = *plane ^ carry;
                    carry &= *plane;
                    *plane = sum;
                }
            }
            at_least(&count, needed)
        })
        .collect();
    Mask::from_words(height, width, words)
}

/// The bits whose bit-sliced count (`planes[k]` holds bit k of every count)
/// is at least `needed`.
fn at_least(planes: &[u64], needed: usize) -> u64 {
    // Compare from the most significant plane: `greater` and `equal` so far.
    let mut greater = 0u64;
    let mut equal = !0u64;
    for (k, &plane) in planes.iter().enumerate().rev() {
        if needed >> k & 1 == 1 {
            equal &= plane;
        } else {
            greater |= equal & plane;
            equal &= !plane;
        }
    }
    greater | equal
}

#[cfg(test)]
mod tests {
    use super::*;

    fn random_mask(height: usize, width: usize, seed: u64, density: u64) -> Mask {
        let mut state = seed;
        Mask::from_fn(height, width, |_, _| {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 33) % 100 < density
        })
    }

    /// The definition, pixel by pixel.
    fn naive(mask: &Mask, all: bool) -> Mask {
        let (h, w) = (mask.height() as isize, mask.width() as isize);
        Mask::from_fn(mask.height(), mask.width(), |r, c| {
            let mut hits = 0;
            for dr in -1..=1 {
                for dc in -1..=1 {
                    let (rr, cc) = (r as isize + dr, c as isize + dc);
                    if rr >= 0 && rr < h && cc >= 0 && cc < w && mask.get(rr as usize, cc as usize) {
                        hits += 1;
                    }
                }
            }
            if all { hits == 9 } else { hits > 0 }
        })
    }

    #[test]
    fn erosion_and_dilation_match_the_definition_across_word_boundaries() {
        for (width, density) in [(64, 50), (70, 70), (130, 85), (5, 60)] {
            let mask = random_mask(9, width, width as u64, density);
            assert_eq!(mask.dilated(), naive(&mask, false), "dilation, width {width}");
            assert_eq!(mask.eroded(), naive(&mask, true), "erosion, width {width}");
        }
    }

    #[test]
    fn opening_removes_a_speck_and_closing_fills_a_hole() {
        let block = |r: usize, c: usize| (3..12).contains(&r) && (3..20).contains(&c);
        let speck = Mask::from_fn(16, 80, |r, c| block(r, c) || (r, c) == (14, 70));
        let clean = Mask::from_fn(16, 80, block);
        assert_eq!(speck.opened(), clean);
        let hole = Mask::from_fn(16, 80, |r, c| block(r, c) && (r, c) != (7, 10));
        assert_eq!(hole.closed(), clean);
    }

    #[test]
    fn the_temporal_median_is_the_majority_per_pixel() {
        for n in [1, 3, 5, 7] {
            let masks: Vec<Mask> = (0..n).map(|k| random_mask(5, 100, 17 + k as u64, 50)).collect();
            let refs: Vec<&Mask> = masks.iter().collect();
            let median = temporal_median(&refs);
            let expected = Mask::from_fn(5, 100, |r, c| 2 * masks.iter().filter(|m| m.get(r, c)).count() > n);
            assert_eq!(median, expected, "{n} masks");
        }
    }

    #[test]
    #[should_panic(expected = "odd number")]
    fn the_temporal_median_refuses_an_even_count() {
        let mask = Mask::new(2, 2);
        temporal_median(&[&mask, &mask]);
    }
}
