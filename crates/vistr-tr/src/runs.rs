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

/// Calls `f(column, sign)` for every run boundary of a row, in order: `sign`
/// is `-1` where a run of set bits starts at `column` and `+1` where one ends
/// (`column` one past its last pixel), branch-free, as transitions are
/// unpredictable. Returns whether the row has a set bit.
#[inline(always)]
fn for_each_boundary(words: &[u64], mut f: impl FnMut(usize, f64)) -> bool {
    let mut carry = 0u64;
    let mut any = 0u64;
    for (k, &x) in words.iter().enumerate() {
        any |= x;
        let mut transitions = x ^ ((x << 1) | carry);
        while transitions != 0 {
            let bit = transitions.trailing_zeros() as usize;
            let starts = ((x >> bit) & 1) as f64;
            f(k * 64 + bit, 1.0 - 2.0 * starts);
            transitions &= transitions - 1;
        }
        carry = x >> 63;
    }
    if carry == 1 {
        f(words.len() * 64, 1.0);
    }
    any != 0
}

/// `sum(weights[c] for set columns c)` of a row, given the prefix sums
/// `cumulative[c] = sum(weights[..c])` (length `width + 1`): each run
/// `[s, e)` adds `cumulative[e] - cumulative[s]`. `None` for an empty row.
#[inline]
pub(crate) fn row_dot(words: &[u64], cumulative: &[f64]) -> Option<f64> {
    let mut sum = 0.0;
    let any = for_each_boundary(words, |column, sign| sum += sign * cumulative[column]);
    any.then_some(sum)
}

/// `out[r] = sum(weights[c, r] for set columns c)` of a row for R = `out.len()`
/// weight columns at once, given their prefix sums `cumulative` ((width + 1) x R
/// row-major, `cumulative[c * R + r] = sum(weights[..c, r])`). `false` (and
/// zeros) for an empty row. R = 2, 3, 4 have fixed-size inner loops.
#[inline]
pub(crate) fn row_dots(words: &[u64], cumulative: &[f64], out: &mut [f64]) -> bool {
    match out.len() {
        2 => row_dots_fixed::<2>(words, cumulative, out.try_into().expect("length 2")),
        3 => row_dots_fixed::<3>(words, cumulative, out.try_into().expect("length 3")),
        4 => row_dots_fixed::<4>(words, cumulative, out.try_into().expect("length 4")),
        _ => row_dots_any(words, cumulative, out),
    }
}

#[inline]
fn row_dots_fixed<const R: usize>(words: &[u64], cumulative: &[f64], out: &mut [f64; R]) -> bool {
    let mut sum = [0.0; R];
    let any = for_each_boundary(words, |column, sign| {
        let values: &[f64; R] = cumulative[column * R..(column + 1) * R].try_into().expect("R values");
        for (s, c) in sum.iter_mut().zip(values) {
            *s += sign * c;
        }
    });
    *out = sum;
    any
}

fn row_dots_any(words: &[u64], cumulative: &[f64], out: &mut [f64]) -> bool {
    let terms = out.len();
    out.fill(0.0);
    for_each_boundary(words, |column, sign| {
        for (o, c) in out.iter_mut().zip(&cumulative[column * terms..(column + 1) * terms]) {
            *o += sign * c;
        }
    })
}

/// Prefix sums of `values` with a leading zero: `out[c] = sum(values[..c])`.
#[cfg(test)]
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
                // R weight columns at once, (width + 1) x R row-major; R = 2..=4
                // take the fixed-size loops, 1 and 5 the general one.
                for terms in 1..=5 {
                    let columns: Vec<Vec<f64>> =
                        (0..terms).map(|r| (0..width).map(|c| (c as f64 * (r + 1) as f64).cos()).collect()).collect();
                    let sums: Vec<Vec<f64>> = columns.iter().map(|w| prefix_sums(w.iter().copied())).collect();
                    let interleaved: Vec<f64> = (0..=width).flat_map(|c| sums.iter().map(move |s| s[c])).collect();
                    let mut out = vec![f64::NAN; terms];
                    let nonempty = row_dots(mask.row_words(row), &interleaved, &mut out);
                    assert_eq!(nonempty, mask.row_count_ones(row) > 0);
                    for (r, w) in columns.iter().enumerate() {
                        let direct: f64 = mask.row_ones(row).map(|c| w[c]).sum();
                        assert!((out[r] - direct).abs() < 1e-12, "width {width}, row {row}, R {terms}, column {r}");
                    }
                }
            }
        }
    }
}
