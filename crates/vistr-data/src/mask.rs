//! The bit-packed binary mask: one bit per pixel, each row in 64-bit words.

use std::fmt;

use serde::{Deserialize, Serialize};

/// A binary foreground mask of `height` x `width` pixels, bit-packed.
///
/// Row `r` occupies `words_per_row = ceil(width / 64)` consecutive `u64` words;
/// column `c` of that row is bit `c % 64` (least significant first) of word
/// `c / 64`. Padding bits past `width` in a row's last word are always zero, so
/// popcounts and comparisons can work on whole words.
///
/// A 480 x 640 mask takes 38,400 bytes, against 2.4 MB as dense `f64`.
/// Serialized as its size and packed words; a deserialized mask is checked
/// like [`Mask::from_words`] (a wrong word count or a set padding bit is an
/// error, not a panic).
#[derive(Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(try_from = "PackedMask", into = "PackedMask")]
pub struct Mask {
    height: usize,
    width: usize,
    words_per_row: usize,
    words: Vec<u64>,
}

impl Mask {
    /// An all-background mask.
    pub fn new(height: usize, width: usize) -> Self {
        let words_per_row = width.div_ceil(64);
        Self { height, width, words_per_row, words: vec![0; height * words_per_row] }
    }

    /// A mask whose pixel `(row, col)` is `foreground(row, col)`.
    pub fn from_fn(height: usize, width: usize, mut foreground: impl FnMut(usize, usize) -> bool) -> Self {
        let mut mask = Self::new(height, width);
        for row in 0..height {
            let words = mask.row_words_mut(row);
            for col in 0..width {
                if foreground(row, col) {
                    words[col / 64] |= 1 << (col % 64);
                }
            }
        }
        mask
    }

    /// A mask from a row-major buffer of `height * width` values, non-zero meaning foreground.
    ///
    /// # Panics
    /// If `pixels.len() != height * width`.
    #[track_caller]
    pub fn from_pixels<T: Copy + Default + PartialEq>(height: usize, width: usize, pixels: &[T]) -> Self {
        assert_eq!(
            pixels.len(),
            height * width,
            "pixel buffer of {} values for a {height} x {width} mask",
            pixels.len()
        );
        let zero = T::default();
        Self::from_fn(height, width, |row, col| pixels[row * width + col] != zero)
    }

    /// A mask from its packed words (the layout described on [`Mask`]).
    ///
    /// # Panics
    /// If `words` has the wrong length or sets a padding bit past `width`
    /// ([`Mask::try_from_words`] returns those as errors).
    #[track_caller]
    pub fn from_words(height: usize, width: usize, words: Vec<u64>) -> Self {
        Self::try_from_words(height, width, words).unwrap_or_else(|error| panic!("{error}"))
    }

    /// A mask from its packed words, checked.
    ///
    /// # Errors
    /// [`MaskWordsError::SizeOverflow`] when `height x ceil(width / 64)` words
    /// overflow `usize`, [`MaskWordsError::WordCount`] for another number of
    /// words, [`MaskWordsError::PaddingBits`] naming the first row that sets
    /// a bit past `width`.
    pub fn try_from_words(height: usize, width: usize, words: Vec<u64>) -> Result<Self, MaskWordsError> {
        let words_per_row = width.div_ceil(64);
        let expected = height.checked_mul(words_per_row).ok_or(MaskWordsError::SizeOverflow { height, width })?;
        if words.len() != expected {
            return Err(MaskWordsError::WordCount { height, width, words: words.len(), expected });
        }
        let mask = Self { height, width, words_per_row, words };
        let padding = mask.padding_mask();
        if padding != 0
            && let Some(row) = (0..height).find(|&row| mask.row_words(row)[words_per_row - 1] & padding != 0)
        {
            return Err(MaskWordsError::PaddingBits { width, row });
        }
        Ok(mask)
    }

    /// Bits of a row's last word that lie past `width`.
    fn padding_mask(&self) -> u64 {
        match self.width % 64 {
            0 => 0,
            used => !0u64 << used,
        }
    }

    /// Number of rows.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Number of columns.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Number of `u64` words per row.
    pub fn words_per_row(&self) -> usize {
        self.words_per_row
    }

    /// All packed words, row after row.
    pub fn words(&self) -> &[u64] {
        &self.words
    }

    /// The packed words of one row.
    ///
    /// # Panics
    /// If `row >= height`.
    #[track_caller]
    pub fn row_words(&self, row: usize) -> &[u64] {
        assert!(row < self.height, "row {row} of a mask with {} rows", self.height);
        &self.words[row * self.words_per_row..(row + 1) * self.words_per_row]
    }

    /// The packed words of one row, mutable. Keep padding bits zero.
    ///
    /// # Panics
    /// If `row >= height`.
    #[track_caller]
    pub fn row_words_mut(&mut self, row: usize) -> &mut [u64] {
        assert!(row < self.height, "row {row} of a mask with {} rows", self.height);
        &mut self.words[row * self.words_per_row..(row + 1) * self.words_per_row]
    }

    /// Whether pixel `(row, col)` is foreground.
    ///
    /// # Panics
    /// If the pixel is outside the mask.
    #[track_caller]
    pub fn get(&self, row: usize, col: usize) -> bool {
        assert!(col < self.width, "column {col} of a mask with {} columns", self.width);
        self.row_words(row)[col / 64] >> (col % 64) & 1 == 1
    }

    /// Sets pixel `(row, col)` to foreground (`true`) or background.
    ///
    /// # Panics
    /// If the pixel is outside the mask.
    #[track_caller]
    pub fn set(&mut self, row: usize, col: usize, foreground: bool) {
        assert!(col < self.width, "column {col} of a mask with {} columns", self.width);
        let word = &mut self.row_words_mut(row)[col / 64];
        let bit = 1u64 << (col % 64);
        if foreground {
            *word |= bit;
        } else {
            *word &= !bit;
        }
    }

    /// Number of foreground pixels.
    pub fn count_ones(&self) -> usize {
        self.words.iter().map(|w| w.count_ones() as usize).sum()
    }

    /// Number of foreground pixels in one row.
    pub fn row_count_ones(&self, row: usize) -> usize {
        self.row_words(row).iter().map(|w| w.count_ones() as usize).sum()
    }

    /// Number of pixels where `self` and `other` differ.
    ///
    /// # Panics
    /// If the masks differ in size.
    #[track_caller]
    pub fn count_differing(&self, other: &Mask) -> usize {
        assert_eq!((self.height, self.width), (other.height, other.width), "masks of different sizes");
        self.words.iter().zip(&other.words).map(|(a, b)| (a ^ b).count_ones() as usize).sum()
    }

    /// The foreground pixels as `(row, col)`, row-major, skipping empty words.
    pub fn iter_ones(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        (0..self.height).flat_map(move |row| self.row_ones(row).map(move |col| (row, col)))
    }

    /// The columns of the foreground pixels of one row, increasing.
    pub fn row_ones(&self, row: usize) -> impl Iterator<Item = usize> + '_ {
        self.row_words(row).iter().enumerate().flat_map(|(index, &word)| SetBits { word, base: index * 64 })
    }

    /// The mask as a dense row-major `f64` buffer of zeros and ones.
    pub fn to_dense_f64(&self) -> Vec<f64> {
        let mut dense = vec![0.0; self.height * self.width];
        for (row, col) in self.iter_ones() {
            dense[row * self.width + col] = 1.0;
        }
        dense
    }

    /// The mask as a dense row-major `f32` buffer of zeros and ones.
    pub fn to_dense_f32(&self) -> Vec<f32> {
        let mut dense = vec![0.0; self.height * self.width];
        for (row, col) in self.iter_ones() {
            dense[row * self.width + col] = 1.0;
        }
        dense
    }
}

/// Packed words that do not make a mask of the size given with them
/// ([`Mask::try_from_words`], or a deserialized mask).
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum MaskWordsError {
    /// `height x ceil(width / 64)` does not fit in `usize`.
    #[error("mask size {height} x {width} overflows")]
    SizeOverflow {
        /// The height given.
        height: usize,
        /// The width given.
        width: usize,
    },
    /// Another number of words than the size takes.
    #[error("{words} words for a {height} x {width} mask, expected {expected}")]
    WordCount {
        /// The height given.
        height: usize,
        /// The width given.
        width: usize,
        /// The number of words given.
        words: usize,
        /// The number of words the size takes.
        expected: usize,
    },
    /// A row sets a bit past the last column.
    #[error("padding bits past column {width} must be zero (row {row} sets one)")]
    PaddingBits {
        /// The width given.
        width: usize,
        /// The first row that sets a padding bit.
        row: usize,
    },
}

/// A mask as stored: its size and packed words.
#[derive(Serialize, Deserialize)]
struct PackedMask {
    height: usize,
    width: usize,
    words: Vec<u64>,
}

impl From<Mask> for PackedMask {
    fn from(mask: Mask) -> Self {
        Self { height: mask.height, width: mask.width, words: mask.words }
    }
}

impl TryFrom<PackedMask> for Mask {
    type Error = MaskWordsError;

    fn try_from(packed: PackedMask) -> Result<Self, MaskWordsError> {
        Mask::try_from_words(packed.height, packed.width, packed.words)
    }
}

impl fmt::Debug for Mask {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Mask")
            .field("height", &self.height)
            .field("width", &self.width)
            .field("foreground", &self.count_ones())
            .finish()
    }
}

/// Iterator over the set bits of one word, as absolute column indices.
struct SetBits {
    word: u64,
    base: usize,
}

impl Iterator for SetBits {
    type Item = usize;

    fn next(&mut self) -> Option<usize> {
        if self.word == 0 {
            return None;
        }
        let bit = self.word.trailing_zeros() as usize;
        self.word &= self.word - 1;
        Some(self.base + bit)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(height: usize, width: usize) -> Mask {
        Mask::from_fn(height, width, |r, c| (r * 7 + c * 3) % 5 == 0 || c == width - 1)
    }

    #[test]
    fn get_set_round_trip_across_word_boundaries() {
        let mut mask = Mask::new(3, 130);
        for col in [0, 63, 64, 127, 128, 129] {
            mask.set(1, col, true);
            assert!(mask.get(1, col));
        }
        assert_eq!(mask.count_ones(), 6);
        mask.set(1, 64, false);
        assert!(!mask.get(1, 64));
        assert_eq!(mask.row_ones(1).collect::<Vec<_>>(), vec![0, 63, 127, 128, 129]);
        assert_eq!(mask.row_count_ones(0), 0);
    }

    #[test]
    fn iteration_popcount_and_dense_agree() {
        for (h, w) in [(1, 1), (5, 64), (7, 65), (12, 200)] {
            let mask = sample(h, w);
            let dense = mask.to_dense_f64();
            let from_dense: Vec<(usize, usize)> =
                (0..h * w).filter(|&i| dense[i] > 0.5).map(|i| (i / w, i % w)).collect();
            assert_eq!(mask.iter_ones().collect::<Vec<_>>(), from_dense);
            assert_eq!(mask.count_ones(), from_dense.len());
            assert_eq!(Mask::from_pixels(h, w, &dense), mask);
            assert_eq!(mask.to_dense_f32().iter().filter(|&&v| v > 0.5).count(), from_dense.len());
        }
    }

    #[test]
    fn padding_bits_stay_zero() {
        let mask = Mask::from_fn(4, 70, |_, _| true);
        assert_eq!(mask.count_ones(), 4 * 70);
        assert_eq!(mask.row_words(2)[1], (1u64 << 6) - 1);
    }

    #[test]
    fn masks_round_trip_through_serde_and_bad_words_are_refused() {
        let mask = sample(5, 70);
        let config = bincode::config::standard();
        let bytes = bincode::serde::encode_to_vec(&mask, config).unwrap();
        let (back, _): (Mask, usize) = bincode::serde::decode_from_slice(&bytes, config).unwrap();
        assert_eq!(back, mask);
        let bad = PackedMask { height: 1, width: 70, words: vec![0, 1 << 63] };
        let bytes = bincode::serde::encode_to_vec(&bad, config).unwrap();
        let error = bincode::serde::decode_from_slice::<Mask, _>(&bytes, config).unwrap_err().to_string();
        assert!(error.contains("padding bits past column 70"), "{error}");
        let short = PackedMask { height: 2, width: 70, words: vec![0; 3] };
        let bytes = bincode::serde::encode_to_vec(&short, config).unwrap();
        let error = bincode::serde::decode_from_slice::<Mask, _>(&bytes, config).unwrap_err().to_string();
        assert!(error.contains("3 words for a 2 x 70 mask, expected 4"), "{error}");
    }

    #[test]
    fn try_from_words_names_what_is_wrong() {
        assert_eq!(
            Mask::try_from_words(2, 70, vec![0; 3]),
            Err(MaskWordsError::WordCount { height: 2, width: 70, words: 3, expected: 4 })
        );
        assert_eq!(
            Mask::try_from_words(3, 10, vec![0, 1 << 12, 1 << 11]),
            Err(MaskWordsError::PaddingBits { width: 10, row: 1 })
        );
        assert_eq!(
            Mask::try_from_words(usize::MAX, 65, Vec::new()),
            Err(MaskWordsError::SizeOverflow { height: usize::MAX, width: 65 })
        );
        assert_eq!(Mask::try_from_words(1, 10, vec![1 << 9]), Ok(Mask::from_fn(1, 10, |_, c| c == 9)));
    }

    #[test]
    #[should_panic(expected = "padding bits")]
    fn from_words_refuses_padding_bits() {
        Mask::from_words(1, 10, vec![1 << 12]);
    }

    #[test]
    fn count_differing_is_xor_popcount() {
        let a = sample(9, 100);
        let mut b = a.clone();
        b.set(0, 0, !b.get(0, 0));
        b.set(8, 99, !b.get(8, 99));
        assert_eq!(a.count_differing(&b), 2);
        assert_eq!(a.count_differing(&a), 0);
    }
}
