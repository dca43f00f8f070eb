//! Streaming mode-h and mode-w Gram matrices of binary masks.
//!
//! For the training tensor `Y` (frames x H x W), the Gram matrices of its mode-h
//! and mode-w unfoldings are `G_h = sum_t X_t X_t^T` (H x H) and
//! `G_w = sum_t X_t^T X_t` (W x W). For a binary mask, `X X^T` adds one to every
//! entry of `R_a x R_b` for each pair of vertical runs `R_a, R_b` in the same
//! column, and `X^T X` likewise for horizontal runs in the same row. Each such
//! block is added in O(1) to a 2-D difference array, whose 2-D prefix sum is the
//! Gram matrix. The cost per frame is the number of run pairs, not of pixel
//! pairs: a blob-shaped 480 x 640 mask costs a few thousand updates.

use rayon::prelude::*;
use vistr_data::Mask;

use crate::TrError;
use crate::runs::for_each_run;

/// Accumulates `sum X X^T` and `sum X^T X` over masks of one size.
#[derive(Clone, Debug)]
pub struct GramAccumulator {
    height: usize,
    width: usize,
    frames: usize,
    ones: u64,
    /// Difference arrays, (H + 1)^2 and (W + 1)^2, row-major.
    diff_h: Vec<i64>,
    diff_w: Vec<i64>,
    /// Scratch: the open vertical run start of each column, and the closed runs.
    column_start: Vec<u32>,
    column_runs: Vec<Vec<(u32, u32)>>,
    row_runs: Vec<(usize, usize)>,
}

impl GramAccumulator {
    /// An empty accumulator for `height x width` masks.
    pub fn new(height: usize, width: usize) -> Self {
        Self {
            height,
            width,
            frames: 0,
            ones: 0,
            diff_h: vec![0; (height + 1) * (height + 1)],
            diff_w: vec![0; (width + 1) * (width + 1)],
            column_start: vec![0; width],
            column_runs: vec![Vec::new(); width],
            row_runs: Vec::new(),
        }
    }

    /// The number of masks added.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Adds one mask.
    ///
    /// # Errors
    /// [`TrError::MaskShape`] if the mask is not `height x width` (`index` labels it).
    pub fn add(&mut self, mask: &Mask, index: usize) -> Result<(), TrError> {
        check_shape(mask, self.height, self.width, index)?;
        self.frames += 1;
        self.ones += mask.count_ones() as u64;
        self.add_rows(mask);
        self.add_columns(mask);
        Ok(())
    }

    /// Horizontal runs: `X^T X` gains every block `R_a x R_b` of one row.
    fn add_rows(&mut self, mask: &Mask) {
        let n = self.width + 1;
        for row in 0..self.height {
            let words = mask.row_words(row);
            if words.iter().all(|&w| w == 0) {
                continue;
            }
            self.row_runs.clear();
            for_each_run(words, |s, e| self.row_runs.push((s, e)));
            for &(a0, a1) in &self.row_runs {
                for &(b0, b1) in &self.row_runs {
                    add_block(&mut self.diff_w, n, a0, a1, b0, b1);
                }
            }
        }
    }

    /// Vertical runs: `X X^T` gains every block `R_a x R_b` of one column. Runs
    /// are found from the XOR of consecutive rows; a run closing in column `c` is
    /// paired with itself and with the earlier runs of that column.
    fn add_columns(&mut self, mask: &Mask) {
        let n = self.height + 1;
        let words_per_row = mask.words_per_row();
        for runs in &mut self.column_runs {
            runs.clear();
        }
        let zero = vec![0u64; words_per_row];
        for row in 0..=self.height {
            let previous = if row == 0 { &zero[..] } else { mask.row_words(row - 1) };
            let current = if row == self.height { &zero[..] } else { mask.row_words(row) };
            for (k, (&p, &c)) in previous.iter().zip(current).enumerate() {
                let mut transitions = p ^ c;
                while transitions != 0 {
                    let bit = transitions.trailing_zeros() as usize;
                    let col = k * 64 + bit;
                    if (c >> bit) & 1 == 1 {
                        self.column_start[col] = row as u32;
                    } else {
                        let (s, e) = (self.column_start[col] as usize, row);
                        let runs = &mut self.column_runs[col];
                        add_block(&mut self.diff_h, n, s, e, s, e);
                        for &(s2, e2) in runs.iter() {
                            let (s2, e2) = (s2 as usize, e2 as usize);
                            add_block(&mut self.diff_h, n, s, e, s2, e2);
                            add_block(&mut self.diff_h, n, s2, e2, s, e);
                        }
                        runs.push((s as u32, e as u32));
                    }
                    transitions &= transitions - 1;
                }
            }
        }
    }

    /// Adds another accumulator's sums (for parallel accumulation).
    ///
    /// # Panics
    /// If the mask sizes differ.
    #[track_caller]
    pub fn merge(&mut self, other: &Self) {
        assert_eq!(
            (self.height, self.width),
            (other.height, other.width),
            "merging Gram accumulators of different sizes"
        );
        self.frames += other.frames;
        self.ones += other.ones;
        for (a, b) in self.diff_h.iter_mut().zip(&other.diff_h) {
            *a += b;
        }
        for (a, b) in self.diff_w.iter_mut().zip(&other.diff_w) {
            *a += b;
        }
    }

    /// Accumulates a slice of masks in parallel with rayon.
    ///
    /// # Errors
    /// [`TrError::MaskShape`] naming the first mask of the wrong size.
    pub fn from_masks(height: usize, width: usize, masks: &[Mask]) -> Result<Self, TrError> {
        let chunk = masks.len().div_ceil(rayon::current_num_threads().max(1) * 4).max(1);
        masks
            .par_chunks(chunk)
            .enumerate()
            .map(|(c, part)| {
                let mut acc = Self::new(height, width);
                for (i, mask) in part.iter().enumerate() {
                    acc.add(mask, c * chunk + i)?;
                }
                Ok(acc)
            })
            .try_reduce(
                || Self::new(height, width),
                |mut a, b| {
                    a.merge(&b);
                    Ok(a)
                },
            )
    }

    /// The Gram matrices.
    pub fn finish(&self) -> ModeGrams {
        ModeGrams {
            height: self.height,
            width: self.width,
            frames: self.frames,
            ones: self.ones,
            gram_h: integrate(&self.diff_h, self.height),
            gram_w: integrate(&self.diff_w, self.width),
        }
    }
}

/// The mode-h and mode-w Gram matrices of a set of masks.
#[derive(Clone, Debug, PartialEq)]
pub struct ModeGrams {
    height: usize,
    width: usize,
    frames: usize,
    ones: u64,
    gram_h: Vec<f64>,
    gram_w: Vec<f64>,
}

impl ModeGrams {
    /// `sum X X^T`, H x H row-major.
    pub fn gram_h(&self) -> &[f64] {
        &self.gram_h
    }

    /// `sum X^T X`, W x W row-major.
    pub fn gram_w(&self) -> &[f64] {
        &self.gram_w
    }

    /// The mask height.
    pub fn height(&self) -> usize {
        self.height
    }

    /// The mask width.
    pub fn width(&self) -> usize {
        self.width
    }

    /// The number of masks summed.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// The total number of set pixels, `||Y||_F^2` (the trace of either Gram).
    pub fn energy(&self) -> u64 {
        self.ones
    }
}

/// Adds one to the block `[a0, a1) x [b0, b1)` of the matrix a difference array encodes.
#[inline]
fn add_block(diff: &mut [i64], n: usize, a0: usize, a1: usize, b0: usize, b1: usize) {
    diff[a0 * n + b0] += 1;
    diff[a0 * n + b1] -= 1;
    diff[a1 * n + b0] -= 1;
    diff[a1 * n + b1] += 1;
}

/// The 2-D prefix sum of an (size + 1)^2 difference array, cropped to size x size.
fn integrate(diff: &[i64], size: usize) -> Vec<f64> {
    let n = size + 1;
    let mut acc = vec![0i64; size * size];
    for i in 0..size {
        let mut row_sum = 0i64;
        for j in 0..size {
            row_sum += diff[i * n + j];
            let above = if i > 0 { acc[(i - 1) * size + j] } else { 0 };
            acc[i * size + j] = above + row_sum;
        }
    }
    acc.into_iter().map(|v| v as f64).collect()
}

/// Checks a mask's size.
pub(crate) fn check_shape(mask: &Mask, height: usize, width: usize, index: usize) -> Result<(), TrError> {
    if mask.height() == height && mask.width() == width {
        Ok(())
    } else {
        Err(TrError::MaskShape { index, height, width, got_height: mask.height(), got_width: mask.width() })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dense_grams(masks: &[Mask]) -> (Vec<f64>, Vec<f64>) {
        let (h, w) = (masks[0].height(), masks[0].width());
        let mut gh = vec![0.0; h * h];
        let mut gw = vec![0.0; w * w];
        for m in masks {
            let x = m.to_dense_f64();
            for i in 0..h {
                for j in 0..h {
                    gh[i * h + j] += (0..w).map(|c| x[i * w + c] * x[j * w + c]).sum::<f64>();
                }
            }
            for a in 0..w {
                for b in 0..w {
                    gw[a * w + b] += (0..h).map(|r| x[r * w + a] * x[r * w + b]).sum::<f64>();
                }
            }
        }
        (gh, gw)
    }

    #[test]
    fn run_grams_equal_dense_products() {
        let mut state = 12345u64;
        let mut next = move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 33) as f64 / (1u64 << 31) as f64
        };
        for (h, w) in [(9, 70), (13, 64), (5, 129)] {
            let masks: Vec<Mask> = (0..6)
                .map(|k| {
                    let (cy, cx, r) = (next() * h as f64, next() * w as f64, 2.0 + next() * 4.0);
                    let noise: Vec<bool> = (0..h * w).map(|_| next() < 0.15).collect();
                    Mask::from_fn(h, w, |y, x| {
                        let d = ((y as f64 - cy).powi(2) + (x as f64 - cx).powi(2)).sqrt();
                        (d < r) ^ noise[y * w + x] || (k == 0 && x == w - 1)
                    })
                })
                .collect();
            let grams = GramAccumulator::from_masks(h, w, &masks).unwrap().finish();
            let (gh, gw) = dense_grams(&masks);
            assert_eq!(grams.gram_h(), &gh[..], "{h} x {w}");
            assert_eq!(grams.gram_w(), &gw[..], "{h} x {w}");
            let energy: usize = masks.iter().map(Mask::count_ones).sum();
            assert_eq!(grams.energy(), energy as u64);
            assert_eq!(grams.frames(), 6);
        }
    }

    #[test]
    fn wrong_mask_size_is_named() {
        let masks = vec![Mask::new(4, 5), Mask::new(4, 5), Mask::new(5, 4)];
        let err = GramAccumulator::from_masks(4, 5, &masks).unwrap_err();
        assert_eq!(err.to_string(), "mask 2 is 5 x 4, expected 4 x 5");
    }
}
