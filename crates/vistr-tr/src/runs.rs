//! Runs of set pixels in a bit-packed mask row, found from bit transitions.
//!
//! A row of a mask is a sequence of runs `[start, end)` of foreground pixels.
//! XOR-ing a word with itself shifted by one column marks every transition
//! between background and foreground, so a row is scanned in one pass over its
//! words, touching only transitions rather than pixels.

/// Calls `f(start, end)` for every run of set bits `[start, end)` of a row.
///
/// `words` is one mask row (bit `c % 64` of word `c / 64` is column `c`, padding
/// bits zero).
#[inline]
pub(crate) fn for_each_run(words: &[u64], mut f: impl FnMut(usize, usize)) {
    let mut carry = 0u64;
    let mut start = 0;
    for (k, &x) in words.iter().enumerate() {
        let mut transitions = x ^ ((x << 1) | carry);
        while transitions != 0 {
            let bit = transitions.trailing_zeros() as usize;
            let col = k * 64 + bit;
            if (x >> bit) & 1 == 1 {
                start = col;
            } else {
                f(start, col);
            }
            transitions &= transitions - 1;
        }
        carry = x >> 63;
    }
    if carry == 1 {
        f(start, words.len() * 64);
    }
}

/// `sum(weights[c] for set columns c)` of a row, given the prefix sums
/// `cumulative[c] = sum(weights[..c])` (length `width + 1`): each run
/// `[s, e)` adds `cumulative[e] - cumulative[s]`. `None` for an empty row.
#[inline]
pub(crate) fn row_dot(words: &[u64], cumulative: &[f64]) -> Option<f64> {
    let mut carry = 0u64;
    let mut any = 0u64;
    let mut sum = 0.0;
    for (k, &x) in words.iter().enumerate() {
        any |= x;
        let mut transitions = x ^ ((x << 1) | carry);
        while transitions != 0 {
            let bit = transitions.trailing_zeros() as usize;
            // A transition onto a set bit starts a run (minus), onto a clear bit
            // ends one (plus); branch-free, as transitions are unpredictable.
            let starts = ((x >> bit) & 1) as f64;
            sum += (1.0 - 2.0 * starts) * cumulative[k * 64 + bit];
            transitions &= transitions - 1;
        }
        carry = x >> 63;
    }
    if carry == 1 {
        sum += cumulative[words.len() * 64];
    }
    (any != 0).then_some(sum)
}

/// Prefix sums of `values` with a leading zero: `out[c] = sum(values[..c])`.
pub(crate) fn prefix_sums(values: impl IntoIterator<Item = f64>) -> Vec<f64> {
    let mut out = vec![0.0];
    let mut acc = 0.0;
    for v in values {
        acc += v;
        out.push(acc);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use vistr_data::Mask;

    fn runs_naive(mask: &Mask, row: usize) -> Vec<(usize, usize)> {
        let mut runs = Vec::new();
        let mut start = None;
        for c in 0..=mask.width() {
            let on = c < mask.width() && mask.get(row, c);
            match (on, start) {
                (true, None) => start = Some(c),
                (false, Some(s)) => {
                    runs.push((s, c));
                    start = None;
                }
                _ => {}
            }
        }
        runs
    }

    #[test]
    fn runs_match_a_pixel_scan_across_word_boundaries() {
        for width in [1, 63, 64, 65, 128, 130] {
            let mask = Mask::from_fn(7, width, |r, c| (c * 7 + r * 3) % 5 < 2 || c == width - 1 || c % 64 == 63);
            for row in 0..7 {
                let mut runs = Vec::new();
                for_each_run(mask.row_words(row), |s, e| runs.push((s, e)));
                assert_eq!(runs, runs_naive(&mask, row), "width {width}, row {row}");
                let weights: Vec<f64> = (0..width).map(|c| (c as f64).sin()).collect();
                let cumulative = prefix_sums(weights.iter().copied());
                let direct: f64 = mask.row_ones(row).map(|c| weights[c]).sum();
                let dot = row_dot(mask.row_words(row), &cumulative);
                assert_eq!(dot.is_some(), mask.row_count_ones(row) > 0);
                assert!((dot.unwrap_or(0.0) - direct).abs() < 1e-12);
            }
        }
    }
}
