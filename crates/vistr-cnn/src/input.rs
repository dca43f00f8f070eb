//! From bit-packed masks to the network's input: block-averaged occupancy.

use vistr_data::Mask;

/// Shrinks a mask by `factor` in both directions: each output cell is the
/// share of foreground pixels in its `factor` x `factor` block (partial blocks
/// at the right and bottom edges are averaged over the pixels they hold).
///
/// Works on set pixels only, so its cost follows the foreground area.
pub fn downsample(mask: &Mask, factor: usize, out: &mut Vec<f32>) {
    let (height, width) = input_size(mask.height(), mask.width(), factor);
    out.clear();
    out.resize(height * width, 0.0);
    for row in 0..mask.height() {
        let cells = &mut out[(row / factor) * width..(row / factor + 1) * width];
        for col in mask.row_ones(row) {
            cells[col / factor] += 1.0;
        }
    }
    for (index, value) in out.iter_mut().enumerate() {
        let rows = block_len(index / width, factor, mask.height());
        let cols = block_len(index % width, factor, mask.width());
        *value /= (rows * cols) as f32;
    }
}

/// The input size for masks of `height` x `width` shrunk by `factor`.
pub fn input_size(height: usize, width: usize, factor: usize) -> (usize, usize) {
    (height.div_ceil(factor), width.div_ceil(factor))
}

fn block_len(block: usize, factor: usize, len: usize) -> usize {
    (len - block * factor).min(factor)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn block_average_matches_a_dense_computation() {
        let mask = Mask::from_fn(10, 13, |r, c| (r * 5 + c * 3) % 4 == 1);
        let mut out = Vec::new();
        downsample(&mask, 4, &mut out);
        let (h, w) = input_size(10, 13, 4);
        assert_eq!((h, w), (3, 4));
        for i in 0..h {
            for j in 0..w {
                let (mut set, mut all) = (0, 0);
                for r in i * 4..((i + 1) * 4).min(10) {
                    for c in j * 4..((j + 1) * 4).min(13) {
                        all += 1;
                        set += usize::from(mask.get(r, c));
                    }
                }
                assert!((out[i * w + j] - set as f32 / all as f32).abs() < 1e-6, "cell ({i}, {j})");
            }
        }
    }

    #[test]
    fn factor_one_is_the_dense_mask() {
        let mask = Mask::from_fn(5, 7, |r, c| r == c);
        let mut out = Vec::new();
        downsample(&mask, 1, &mut out);
        assert_eq!(out, mask.to_dense_f32());
    }
}
