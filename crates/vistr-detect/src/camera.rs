//! Camera health from the mask alone: does the camera still see the robot as it did in the
//! fit runs?
//!
//! The controller's stream is the attacker's, so nothing here reads it: every verdict comes
//! from the frame's mask, the masks of the fit runs and the phase the stream tracked from
//! vision. What the fit runs' masks establish ([`CameraTemplate`]):
//!
//! - the **static region**: pixels foreground in nearly every fit frame (the base and the
//!   turret); a frame missing part of it is occluded;
//! - the **envelope**: pixels foreground in any fit frame, widened by a margin; a mask mostly
//!   outside it is not the robot (the tracker lost it and latched onto something else);
//! - the **foreground count by phase**: its range over the fit frames at each part of the
//!   cycle; a count far outside its phase's range means part of the robot is hidden (or
//!   something else is merged with it);
//! - a **registration template** around the static region: `+1` where the fit masks were
//!   foreground in most frames, `−1` where they almost never were. Its match with the frame's
//!   mask under integer shifts is sharply peaked at the shift the camera moved by, so a
//!   bumped camera is found to the pixel, and each detector stream shifts its masks back.
//!
//! docs/detector.md ("Camera faults") says why; docs/measurements/2026-12-17-eval-seed0.md
//! has the measurements behind the defaults.

use serde::{Deserialize, Serialize};
use vistr_data::Mask;

use crate::error::{FitDataError, Inconsistency, Result, SettingsError};
use crate::estimator::{StateEstimator, TrainingRun};
use crate::frame::Degradation;

/// For the phase-indexed model: the runs whose phases were tracked with each frame's
/// phase, the tracked cycles' frames, and the number of phases.
pub type PhasedRuns<'a> = (&'a [(&'a TrainingRun, &'a vistr_data::Angles)], &'a [Vec<usize>], usize);

/// How the camera's nominal view is fitted, and how far a frame may stray from it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CameraSettings {
    /// Pixels foreground in at least this share of the fit frames form the static region.
    pub static_share: f64,
    /// The registration template: pixels foreground in at least `.0` of the fit frames count
    /// for a shift, pixels foreground in at most `.1` of them against it.
    pub template_shares: (f64, f64),
    /// The envelope (pixels foreground in any fit frame) is widened by this many pixels.
    pub envelope_margin_px: usize,
    /// Camera shifts up to this many pixels along each axis are searched.
    pub max_shift_px: i32,
    /// Frames a new shift must be seen on before the masks are re-registered to it.
    pub settle_frames: usize,
    /// A move whose image rotation (measured along the static region's straight edges) is
    /// larger than this (degrees), or than what the edges resolve, is not re-registered by a
    /// shift: the model needs a refit.
    pub max_rotation_deg: f64,
    /// After a re-registration, the estimate is tested with the uncertainty of a
    /// registration error of this many pixels per pixel of shift added to its spread (the
    /// image of a turned camera does not move by the same shift everywhere).
    pub registration_sd: f64,
    /// The foreground count is compared with the fit frames' in this many bins of the cycle's phase.
    pub phase_bins: usize,
    /// A count more than this share below the lowest count of its phase bin (or above the
    /// highest) hides part of the robot.
    pub count_margin: f64,
    /// A frame with less than this share of the static region present (at its best shift) is occluded.
    pub static_present: f64,
    /// A frame with more than this share of its foreground outside the envelope is not the robot.
    pub lost_outside: f64,
    /// `vision_lost` is raised once the camera has vouched for no frame for longer than this (s).
    pub vision_lost_s: f64,
    /// Frames next to a camera fault that are suspect too: the evidence of this many frames
    /// before one is withdrawn, and this many frames after an occlusion are not tested (an
    /// occluder enters and leaves the view gradually).
    pub guard_frames: usize,
}

impl Default for CameraSettings {
    /// The settings measured on the paper preset (docs/detector.md, "Camera faults").
    fn default() -> Self {
        Self {
            static_share: 0.99,
            template_shares: (0.9, 0.1),
            envelope_margin_px: 2,
            max_shift_px: 8,
            settle_frames: 15,
            max_rotation_deg: 0.2,
            registration_sd: 0.15,
            phase_bins: 64,
            count_margin: 0.04,
            static_present: 0.95,
            lost_outside: 0.5,
            vision_lost_s: 2.0,
            guard_frames: 10,
        }
    }
}

impl CameraSettings {
    /// Checks the ranges.
    ///
    /// # Errors
    /// The first setting out of its range, with its value.
    pub fn check(&self) -> std::result::Result<(), SettingsError> {
        let share = |x: f64| x > 0.0 && x <= 1.0;
        let fraction = |x: f64| (0.0..1.0).contains(&x);
        let positive = |x: f64| x.is_finite() && x > 0.0;
        let (on, off) = self.template_shares;
        let ranges: [(&'static str, f64, bool, &'static str); 11] = [
            ("camera.static_share", self.static_share, share(self.static_share), "must lie in (0, 1]"),
            ("camera.template_shares.0", on, share(on), "must lie in (0, 1]"),
            ("camera.template_shares.1", off, (0.0..on).contains(&off), "must lie in [0, template_shares.0)"),
            ("camera.max_shift_px", self.max_shift_px as f64, (1..=32).contains(&self.max_shift_px), "must be 1 to 32"),
            ("camera.settle_frames", self.settle_frames as f64, self.settle_frames > 0, "must be at least 1"),
            ("camera.phase_bins", self.phase_bins as f64, self.phase_bins > 0, "must be at least 1"),
            ("camera.count_margin", self.count_margin, fraction(self.count_margin), "must lie in [0, 1)"),
            ("camera.static_present", self.static_present, share(self.static_present), "must lie in (0, 1]"),
            ("camera.lost_outside", self.lost_outside, share(self.lost_outside), "must lie in (0, 1]"),
            ("camera.max_rotation_deg", self.max_rotation_deg, positive(self.max_rotation_deg), "must be > 0"),
            ("camera.vision_lost_s", self.vision_lost_s, positive(self.vision_lost_s), "must be > 0"),
        ];
        if let Some(&(name, value, _, reason)) = ranges.iter().find(|r| !r.2) {
            return Err(SettingsError::out_of_range(name, value, reason));
        }
        if !(self.registration_sd.is_finite() && self.registration_sd >= 0.0) {
            return Err(SettingsError::out_of_range("camera.registration_sd", self.registration_sd, "must be >= 0"));
        }
        Ok(())
    }

    /// Fits the camera's nominal view on the fit runs' masks. `phased` gives, for the
    /// detector's phase-indexed model, the runs whose phases were tracked, each frame's phase
    /// and the number of phases; without it a frame's phase is its index in its run (each fit
    /// run is one cycle) and a cycle has `nominal_length` phases.
    ///
    /// # Errors
    /// No frames, masks of different sizes, a fit whose static region is empty, or bad settings.
    pub fn fit(
        &self,
        runs: &[TrainingRun],
        phased: Option<PhasedRuns<'_>>,
        nominal_length: usize,
    ) -> Result<CameraTemplate> {
        self.check()?;
        let Some(first) = runs.iter().find_map(|r| r.masks.first()) else {
            return Err(FitDataError::TooFew { what: "fit frames for the camera template", need: 1, got: 0 }.into());
        };
        let (height, width) = (first.height(), first.width());
        let mut hits = vec![0u32; height * width];
        let mut frames = 0u32;
        for run in runs {
            for (frame, mask) in run.masks.iter().enumerate() {
                if (mask.height(), mask.width()) != (height, width) {
                    let (got, cell) = ((mask.height(), mask.width()), (height, width));
                    return Err(FitDataError::MaskSize { run: run.id.clone(), frame, got, cell }.into());
                }
                for (row, col) in mask.iter_ones() {
                    hits[row * width + col] += 1;
                }
                frames += 1;
            }
        }
        let plane = |keep: &dyn Fn(u32) -> bool| Mask::from_fn(height, width, |r, c| keep(hits[r * width + c]));
        let at_least = |share: f64| move |h: u32| f64::from(h) >= share * f64::from(frames);
        let fixed = plane(&at_least(self.static_share));
        let on = plane(&at_least(self.template_shares.0));
        let off = plane(&|h| f64::from(h) <= self.template_shares.1 * f64::from(frames));
        let mut envelope = plane(&|h| h > 0);
        for _ in 0..self.envelope_margin_px {
            envelope = envelope.dilated();
        }
        let never = plane(&|h| f64::from(h) <= EDGE_NEVER * f64::from(frames));
        let edges = edge_samples(&fixed, &never);
        let Some(window) = Window::around(&fixed, self.max_shift_px) else {
            return Err(FitDataError::NoStaticRegion.into());
        };

        // The foreground count by phase bin, over the frames whose phase is known.
        let by_frame: Vec<Vec<usize>>;
        let (counted, phases, count): (Vec<&TrainingRun>, &[Vec<usize>], usize) = match phased {
            Some((modelled, phases, count)) => (modelled.iter().map(|(r, _)| *r).collect(), phases, count),
            None => {
                by_frame = runs.iter().map(|r| (0..r.frames()).collect()).collect();
                (runs.iter().collect(), &by_frame, nominal_length.max(1))
            }
        };
        // A bin spans at least a few frames: the phase is known to a frame or two only.
        let bins = self.phase_bins.min(count / MIN_BIN_FRAMES).max(1);
        let mut seen = vec![(u64::MAX, 0u64); bins];
        for (run, phases) in counted.iter().zip(phases) {
            for (mask, &p) in run.masks.iter().zip(phases) {
                let n = mask.count_ones() as u64;
                let b = &mut seen[bin_of(p, count, bins)];
                *b = (b.0.min(n), b.1.max(n));
            }
        }
        // A bin and its neighbours (cyclic: the arm ends a cycle where it starts the next),
        // so that a phase tracked a few frames off is still compared with its own range.
        let counts = (0..bins)
            .map(|b| {
                let near = [(b + bins - 1) % bins, b, (b + 1) % bins];
                let lo = near.iter().map(|&k| seen[k].0).min().unwrap_or(u64::MAX);
                let hi = near.iter().map(|&k| seen[k].1).max().unwrap_or(0);
                if lo > hi { (0, u64::MAX) } else { (lo, hi) }
            })
            .collect();
        let mut template = CameraTemplate {
            settings: *self,
            height,
            width,
            on: window.bits(&on),
            off: window.bits(&off),
            fixed: window.bits(&fixed),
            on_pixels: on.count_ones() as u64,
            static_pixels: fixed.count_ones() as u64,
            envelope: envelope.words().to_vec(),
            envelope_pixels: envelope.count_ones() as u64,
            window,
            score_floor: 0,
            move_gain: 0,
            registers: false,
            present_floor: 0.0,
            edges,
            rotation: 0.0,
            rotation_noise: 0.0,
            phases: count,
            counts,
        };
        // What a move looks like on the fit frames: a neighbouring shift's gain over the
        // frame's own registration (chance: the frame is where the fit saw it), and the gain a
        // camera that really moved by one pixel would show (the frame's own score over the
        // score a pixel off). A move is called halfway between the most chance gave and the
        // least a one-pixel move gives, on average over the fit frames.
        let frames: Vec<&Mask> = runs.iter().flat_map(|r| r.masks.iter().step_by(2)).collect();
        let (mut chance, mut one_pixel, mut scores) = (0i64, [0i64; 8], Vec::with_capacity(frames.len()));
        let mut fewest_present = u64::MAX;
        for m in &frames {
            let (own, present) = (template.score(m, (0, 0)), template.present(m, (0, 0)));
            fewest_present = fewest_present.min(present);
            for (k, &step) in NEIGHBOURS.iter().enumerate() {
                let off = template.score(m, step);
                chance = chance.max(off - own);
                one_pixel[k] += own - off;
            }
            scores.push(own);
        }
        let one_pixel = one_pixel.iter().min().copied().unwrap_or(0) / frames.len().max(1) as i64;
        template.move_gain = chance.max((chance + one_pixel) / 2).max(1);
        // A template whose one-pixel move is within chance, or too small a static region to
        // hold a shift by, cannot register the camera.
        template.registers = one_pixel > chance && template.static_pixels >= MIN_STATIC_PIXELS;
        // A small static region misses a larger share of itself by chance.
        let fewest = fewest_present as f64 / template.static_pixels as f64;
        template.present_floor = self.static_present.min(fewest - PRESENT_SLACK).max(0.0);
        // How well a fit frame matches at its own registration: the 1st percentile, less the
        // gain that counts as a move (a frame below it is not explained by its best shift).
        scores.sort_unstable();
        template.score_floor = scores[(scores.len() - 1) / 100] - template.move_gain;
        // Where the fit frames' outline crosses each rim sample.
        let mut crossed: Vec<Vec<isize>> = vec![Vec::new(); template.edges.len()];
        for m in frames.iter().step_by(2) {
            for (k, (_, d)) in template.crossings(m).enumerate() {
                crossed[k].extend(d);
            }
        }
        for (e, mut d) in template.edges.iter_mut().zip(crossed) {
            d.sort_unstable();
            e.nominal = d.get(d.len() / 2).copied().unwrap_or(0) as f32;
        }
        // The edges' own slope in the fit (the base need not sit square to the image), and
        // how much it varies from frame to frame (the median absolute deviation, as an sd).
        let mut slopes: Vec<f64> = frames.iter().step_by(2).filter_map(|m| template.rim(m).rotation).collect();
        slopes.sort_by(f64::total_cmp);
        template.rotation = slopes.get(slopes.len() / 2).copied().unwrap_or(0.0);
        let mut deviations: Vec<f64> = slopes.iter().map(|x| (x - template.rotation).abs()).collect();
        deviations.sort_by(f64::total_cmp);
        template.rotation_noise = 1.4826 * deviations.get(deviations.len() / 2).copied().unwrap_or(f64::INFINITY);
        Ok(template)
    }
}

/// The bin of phase `p` among `bins` bins of `count` phases (phases past the cycle's end
/// wrap around).
fn bin_of(p: usize, count: usize, bins: usize) -> usize {
    ((p % count) * bins / count).min(bins - 1)
}

/// The smallest static region the camera is registered by.
const MIN_STATIC_PIXELS: u64 = 200;

/// How far below the fewest static pixels of any fit frame a frame may fall by chance.
const PRESENT_SLACK: f64 = 0.02;

/// The fewest phases a count bin spans.
const MIN_BIN_FRAMES: usize = 8;

/// Pixels foreground in at most this share of the fit frames are background for an edge sample.
const EDGE_NEVER: f64 = 0.01;
/// Edge samples need this many background pixels beyond the ring the tracker's outline
/// flickers over (2 pixels).
const EDGE_CLEAR: usize = 4;
/// At least this many edge samples must answer to measure a rotation.
const EDGE_MIN: usize = 20;

/// A point of the static region's rim where the background is clear of the arm (the base
/// against the floor): where the mask's outline crosses the line through it shows how the
/// image moved across the edge.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EdgeSample {
    /// Whether the edge runs along a row (the outline moves up or down across it); else
    /// along a column.
    pub horizontal: bool,
    /// The column (horizontal edge) or row (vertical edge) of the sample.
    pub along: u32,
    /// The row (horizontal) or column (vertical) of the static region's last pixel.
    pub at: u32,
    /// Whether the background lies towards larger rows or columns.
    pub outward_positive: bool,
    /// Where the fit masks' outline crosses the sample's line, relative to `at` (pixels
    /// outwards; the median over the fit frames).
    pub nominal: f32,
}

/// What the base's rim says about a frame ([`CameraTemplate::rim`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
struct Rim {
    dx: Option<f64>,
    dy: Option<f64>,
    rotation: Option<f64>,
}

/// The static region's rim pixels whose outward side is background in (almost) every fit
/// frame, past the outline's flicker.
fn edge_samples(fixed: &Mask, never: &Mask) -> Vec<EdgeSample> {
    let (h, w) = (fixed.height() as isize, fixed.width() as isize);
    let mut out = Vec::new();
    let clear = |r: isize, c: isize, dr: isize, dc: isize| {
        (3..3 + EDGE_CLEAR as isize).all(|k| {
            let (rr, cc) = (r + k * dr, c + k * dc);
            rr >= 0 && rr < h && cc >= 0 && cc < w && never.get(rr as usize, cc as usize)
        })
    };
    for (r, c) in fixed.iter_ones() {
        let (ri, ci) = (r as isize, c as isize);
        for (dr, dc) in [(1isize, 0isize), (-1, 0), (0, 1), (0, -1)] {
            let (nr, nc) = (ri + dr, ci + dc);
            let rim = nr < 0 || nr >= h || nc < 0 || nc >= w || !fixed.get(nr as usize, nc as usize);
            if rim && clear(ri, ci, dr, dc) {
                let horizontal = dc == 0;
                let (along, at) = if horizontal { (c, r) } else { (r, c) };
                out.push(EdgeSample {
                    horizontal,
                    along: along as u32,
                    at: at as u32,
                    outward_positive: dr + dc > 0,
                    nominal: 0.0,
                });
            }
        }
    }
    out
}

/// The part of the image the registration template covers: rows `row .. row + rows`, the
/// `64 * words` columns from `col` (bits past `col + cols` are zero).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Window {
    /// First row.
    pub row: usize,
    /// Rows.
    pub rows: usize,
    /// First column.
    pub col: usize,
    /// Columns.
    pub cols: usize,
    /// Words per window row.
    pub words: usize,
}

impl Window {
    /// The bounding box of `region`'s foreground, widened by `margin` (kept in the image);
    /// `None` if `region` is empty.
    fn around(region: &Mask, margin: i32) -> Option<Self> {
        let (mut r0, mut r1, mut c0, mut c1) = (usize::MAX, 0, usize::MAX, 0);
        for (r, c) in region.iter_ones() {
            (r0, r1, c0, c1) = (r0.min(r), r1.max(r), c0.min(c), c1.max(c));
        }
        if r0 > r1 {
            return None;
        }
        let m = margin as usize;
        let (row, col) = (r0.saturating_sub(m), c0.saturating_sub(m));
        let rows = (r1 + m + 1).min(region.height()) - row;
        let cols = (c1 + m + 1).min(region.width()) - col;
        Some(Self { row, rows, col, cols, words: cols.div_ceil(64) })
    }

    /// `plane`'s bits inside the window, `rows x words`.
    fn bits(&self, plane: &Mask) -> Vec<u64> {
        let mut out = vec![0u64; self.rows * self.words];
        let tail = match self.cols % 64 {
            0 => !0u64,
            used => !(!0u64 << used),
        };
        for (i, chunk) in out.chunks_exact_mut(self.words).enumerate() {
            row_bits(plane, (self.row + i) as isize, self.col as isize, chunk);
            chunk[self.words - 1] &= tail;
        }
        out
    }
}

/// Bits `col .. col + 64 * out.len()` of row `row` of `mask` into `out`, least significant
/// first; pixels outside the image read as background.
fn row_bits(mask: &Mask, row: isize, col: isize, out: &mut [u64]) {
    if row < 0 || row as usize >= mask.height() {
        out.fill(0);
        return;
    }
    let words = mask.row_words(row as usize);
    let word = |i: isize| if i >= 0 && (i as usize) < words.len() { words[i as usize] } else { 0 };
    let (q, o) = (col.div_euclid(64), col.rem_euclid(64) as u32);
    for (k, slot) in out.iter_mut().enumerate() {
        let i = q + k as isize;
        *slot = if o == 0 { word(i) } else { (word(i) >> o) | (word(i + 1) << (64 - o)) };
    }
}

/// `mask` with its content moved back by `shift` = (columns, rows): pixel `(r, c)` of the
/// result is pixel `(r + dy, c + dx)` of `mask` (background where that is outside the image).
pub(crate) fn shifted_back(mask: &Mask, (dx, dy): (i32, i32)) -> Mask {
    let (h, w, per_row) = (mask.height(), mask.width(), mask.words_per_row());
    let mut words = vec![0u64; h * per_row];
    let tail = match w % 64 {
        0 => !0u64,
        used => !(!0u64 << used),
    };
    for (r, chunk) in words.chunks_exact_mut(per_row).enumerate() {
        row_bits(mask, r as isize + dy as isize, dx as isize, chunk);
        chunk[per_row - 1] &= tail;
    }
    Mask::from_words(h, w, words)
}

/// Per joint, the spread (radians) a registration error adds to the estimate `estimate` of
/// the re-registered `mask`: a registration `shift` is taken to be off by
/// `registration_sd · |shift|` pixels along each axis, and the estimate's response to one
/// pixel is measured on the mask itself (moved back by one more pixel along each axis).
pub(crate) fn registration_spread(
    estimator: &impl StateEstimator,
    mask: &Mask,
    estimate: &[f64],
    (dx, dy): (i32, i32),
    camera: &CameraTemplate,
) -> Vec<f64> {
    let rho = camera.settings.registration_sd;
    let mut extra = vec![0.0f64; estimate.len()];
    let mut moved = vec![0.0f64; estimate.len()];
    for (step, sigma) in [((1, 0), rho * f64::from(dx.abs())), ((0, 1), rho * f64::from(dy.abs()))] {
        if sigma == 0.0 || estimator.estimate_into(&shifted_back(mask, step), &mut moved).is_err() {
            continue;
        }
        for ((x, m), e) in extra.iter_mut().zip(&moved).zip(estimate) {
            *x = x.hypot(sigma * (m - e));
        }
    }
    extra
}

/// What the fit runs' masks establish about the camera's view (in the model file).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CameraTemplate {
    /// The settings it was fitted with (its thresholds apply live).
    pub settings: CameraSettings,
    /// Mask height.
    pub height: usize,
    /// Mask width.
    pub width: usize,
    /// Where the registration template lies.
    pub window: Window,
    /// The template's `+1` pixels (foreground in most fit frames), in window rows.
    pub on: Vec<u64>,
    /// Its `−1` pixels (foreground in almost no fit frame), in window rows.
    pub off: Vec<u64>,
    /// The static region (foreground in nearly every fit frame), in window rows.
    pub fixed: Vec<u64>,
    /// The `+1` pixels' number.
    pub on_pixels: u64,
    /// The static region's number of pixels.
    pub static_pixels: u64,
    /// The widened envelope, the image's packed words.
    pub envelope: Vec<u64>,
    /// Its number of pixels.
    pub envelope_pixels: u64,
    /// A frame whose best registration score is below this is not explained by a shift.
    pub score_floor: i64,
    /// A shift is seen on a frame when it matches better than the registered shift by more
    /// than this (template pixels; from the fit frames).
    pub move_gain: i64,
    /// Whether the template resolves a one-pixel move at all (else the camera is never
    /// re-registered).
    pub registers: bool,
    /// A frame with less of the static region present is occluded: the setting, or less if
    /// a fit frame had less.
    pub present_floor: f64,
    /// Where the static region's rim borders clear background.
    pub edges: Vec<EdgeSample>,
    /// The rim's slope in the fit frames (radians; the median over them).
    pub rotation: f64,
    /// Its frame-to-frame spread (radians, as an sd).
    pub rotation_noise: f64,
    /// The number of phases of a cycle the count bins divide.
    pub phases: usize,
    /// Per phase bin, the lowest and highest foreground count of the fit frames in it and its
    /// neighbours.
    pub counts: Vec<(u64, u64)>,
}

impl CameraTemplate {
    /// Checks that the parts agree with each other and with `height x width` masks.
    ///
    /// # Errors
    /// What is malformed.
    pub fn check(&self, height: usize, width: usize) -> std::result::Result<(), Inconsistency> {
        self.settings.check()?;
        if (self.height, self.width) != (height, width) {
            let (got, expected) = ((self.height, self.width), (height, width));
            return Err(Inconsistency::MaskSize { what: "the camera template", got, expected });
        }
        let w = &self.window;
        let planes = w.rows * w.words;
        if w.rows == 0
            || w.row + w.rows > height
            || w.col + w.cols > width
            || w.words != w.cols.div_ceil(64)
            || [&self.on, &self.off, &self.fixed].iter().any(|p| p.len() != planes)
        {
            return Err(Inconsistency::Mismatch("the camera template's window does not fit its masks"));
        }
        let envelope_words = height * width.div_ceil(64);
        if self.envelope.len() != envelope_words {
            let (got, expected) = (self.envelope.len(), envelope_words);
            return Err(Inconsistency::Count { what: "the camera template's envelope words", got, expected });
        }
        if self.phases == 0 || self.counts.is_empty() || self.counts.len() > self.phases || self.static_pixels == 0 {
            return Err(Inconsistency::Mismatch("the camera template has no phase bins or no static region"));
        }
        Ok(())
    }

    /// The template in words (for `vistr inspect`).
    pub fn describe(&self) -> String {
        let s = &self.settings;
        let lines = [
            format!(
                "camera template: static region {} px (foreground in >= {:.0} % of fit frames), envelope {} px \
                 (widened by {} px), {} rim samples",
                self.static_pixels,
                100.0 * s.static_share,
                self.envelope_pixels,
                s.envelope_margin_px,
                self.edges.len()
            ),
            if !self.registers {
                "  registration: none (a one-pixel move of the static region is within chance)".to_string()
            } else {
                format!(
                    "  registration: rows {}..{} x columns {}..{} ({} px for, {} against), shifts up to +-{} px; a move \
                 gains more than {} px; re-registered after {} frames unless the rim turned by more than {:.2} deg; \
                 then tested with {} px of registration error per px of shift",
                    self.window.row,
                    self.window.row + self.window.rows,
                    self.window.col,
                    self.window.col + self.window.cols,
                    self.on_pixels,
                    self.off.iter().map(|w| u64::from(w.count_ones())).sum::<u64>(),
                    s.max_shift_px,
                    self.move_gain,
                    s.settle_frames,
                    self.rotation_limit(s.settle_frames),
                    s.registration_sd
                )
            },
            format!(
                "  occluded: below {:.0} % of the static region, or a foreground count {:.0} % outside its range in {} \
                 phase bins; tracker lost: above {:.0} % outside the envelope; {} frames around a fault are suspect; \
                 vision lost after {} s",
                100.0 * self.present_floor,
                100.0 * s.count_margin,
                self.counts.len(),
                100.0 * s.lost_outside,
                s.guard_frames,
                s.vision_lost_s
            ),
        ];
        lines.join("\n")
    }

    /// The gain over the registered shift (in template pixels) that counts as a move.
    fn move_threshold(&self) -> i64 {
        self.move_gain
    }

    /// The rotation (degrees) above which a move is not re-registered: the setting, or four
    /// standard errors of the median of `frames` frames' rims, if the rim resolves less.
    fn rotation_limit(&self, frames: usize) -> f64 {
        let resolved = 4.0 * 1.2533 * self.rotation_noise / (frames.max(1) as f64).sqrt();
        self.settings.max_rotation_deg.max(resolved.to_degrees())
    }

    /// The registration score of `mask` under `shift`: `+1` pixels matched less `−1`
    /// pixels hit.
    fn score(&self, mask: &Mask, shift: (i32, i32)) -> i64 {
        self.count_in(mask, shift, |m, k| {
            i64::from((m & self.on[k]).count_ones()) - i64::from((m & self.off[k]).count_ones())
        })
    }

    /// The static region's pixels present in `mask` under `shift`.
    fn present(&self, mask: &Mask, shift: (i32, i32)) -> u64 {
        self.count_in(mask, shift, |m, k| i64::from((m & self.fixed[k]).count_ones())) as u64
    }

    /// The sum of `count(mask word, window word index)` over the window under `shift`,
    /// skipping background words (most of the window; popcounts are not cheap here).
    fn count_in(&self, mask: &Mask, (dx, dy): (i32, i32), count: impl Fn(u64, usize) -> i64) -> i64 {
        let w = &self.window;
        let mut buf = [0u64; 16];
        let mut long;
        let row = if w.words <= buf.len() {
            &mut buf[..w.words]
        } else {
            long = vec![0u64; w.words];
            &mut long[..]
        };
        let mut total = 0i64;
        for i in 0..w.rows {
            let r = (w.row + i) as isize + dy as isize;
            if r < 0 || r as usize >= mask.height() {
                continue;
            }
            row_bits(mask, r, w.col as isize + dx as isize, row);
            for (j, &m) in row.iter().enumerate() {
                if m != 0 {
                    total += count(m, i * w.words + j);
                }
            }
        }
        total
    }

    /// The registration scores of `mask` at `center` and its 4 neighbours along the axes
    /// (in [`CROSS`] order): each column offset's mask rows are extracted once and compared
    /// at its row offsets. This is the per-frame search, the camera checks' hot path.
    fn scores_around(&self, mask: &Mask, center: (i32, i32)) -> [i64; 5] {
        let w = &self.window;
        let (n, h) = (w.words, mask.height() as isize);
        let mut band = vec![0u64; (w.rows + 2) * n];
        let mut out = [0i64; 5];
        for dx in -1..=1 {
            let col = w.col as isize + (center.0 + dx) as isize;
            for (i, chunk) in band.chunks_exact_mut(n).enumerate() {
                // Band row i is template row i − 1 at the centre's row offset.
                row_bits(mask, (w.row + i) as isize - 1 + center.1 as isize, col, chunk);
            }
            for (k, &(cx, dy)) in CROSS.iter().enumerate() {
                if cx != dx {
                    continue;
                }
                let mut score = 0i64;
                for i in 0..w.rows {
                    let r = (w.row + i) as isize + (center.1 + dy) as isize;
                    if r < 0 || r >= h {
                        continue;
                    }
                    let b = (i as isize + 1 + dy as isize) as usize * n;
                    for j in 0..n {
                        let m = band[b + j];
                        // Most of the window is background, and popcounts are not cheap here.
                        if m != 0 {
                            score += i64::from((m & self.on[i * n + j]).count_ones())
                                - i64::from((m & self.off[i * n + j]).count_ones());
                        }
                    }
                }
                out[k] = score;
            }
        }
        out
    }

    /// Where `mask`'s outline crosses each rim sample's line, from the background side
    /// inwards, relative to the rim (`None` where it does not within the search).
    fn crossings<'a>(&'a self, mask: &'a Mask) -> impl Iterator<Item = (&'a EdgeSample, Option<isize>)> + 'a {
        let reach = self.settings.max_shift_px as isize + 3;
        let (h, w) = (mask.height() as isize, mask.width() as isize);
        self.edges.iter().map(move |e| {
            let step = if e.outward_positive { 1 } else { -1 };
            let (along, at) = (e.along as isize, e.at as isize);
            let d = (-reach..=reach).rev().map(|k| k * step).find(|&k| {
                let p = at + k;
                let (r, c) = if e.horizontal { (p, along) } else { (along, p) };
                r >= 0 && r < h && c >= 0 && c < w && mask.get(r as usize, c as usize)
            });
            (e, d)
        })
    }

    /// What the base's rim says about how the image moved since the fit: the shift across
    /// the vertical edges (columns) and the horizontal ones (rows), each the median over its
    /// samples of the outline's crossing against the fit's, and the rotation (radians, from
    /// +columns towards +rows) by least squares on `d = t + θ x` across horizontal edges and
    /// `d = t' − θ y` across vertical ones, trimming samples off by more than 1.5 pixels
    /// twice. Each is `None` with too few samples (an occluded base).
    fn rim(&self, mask: &Mask) -> Rim {
        let mut points: Vec<([f64; 3], f64)> = Vec::with_capacity(self.edges.len());
        let (mut across_columns, mut across_rows) = (Vec::new(), Vec::new());
        for (e, d) in self.crossings(mask) {
            let Some(d) = d else { continue };
            let d = d as f64 - f64::from(e.nominal);
            let x = f64::from(e.along);
            if e.horizontal {
                points.push(([0.0, 1.0, x], d));
                across_rows.push(d);
            } else {
                points.push(([1.0, 0.0, -x], d));
                across_columns.push(d);
            }
        }
        let median = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            (v.len() >= EDGE_MIN / 2).then(|| v[v.len() / 2])
        };
        let mut rotation = None;
        for _ in 0..3 {
            if points.len() < EDGE_MIN {
                rotation = None;
                break;
            }
            let Some(theta) = least_squares(&points) else { break };
            rotation = Some(theta[2]);
            points.retain(|(a, d)| (d - (a[0] * theta[0] + a[1] * theta[1] + a[2] * theta[2])).abs() <= 1.5);
        }
        Rim { dx: median(&mut across_columns), dy: median(&mut across_rows), rotation }
    }

    /// The foreground count of a mask outside the envelope.
    fn outside(&self, mask: &Mask) -> u64 {
        mask.words().iter().zip(&self.envelope).map(|(&m, &e)| u64::from((m & !e).count_ones())).sum()
    }

    /// The plausible foreground counts at phase `phase`.
    fn count_range(&self, phase: usize) -> (u64, u64) {
        let (lo, hi) = self.counts[bin_of(phase, self.phases, self.counts.len())];
        let m = self.settings.count_margin;
        ((lo as f64 * (1.0 - m)).floor() as u64, (hi as f64 * (1.0 + m)).ceil().min(u64::MAX as f64) as u64)
    }
}

/// What the camera said about one frame.
#[derive(Clone, Debug)]
pub(crate) struct CameraCheck {
    /// Why the frame's mask cannot be used, if it cannot.
    pub verdict: Option<Degradation>,
    /// The shift the mask was moved back by (the registration in force for this frame).
    pub shift: (i32, i32),
    /// The mask moved back by `shift`, when that is not zero.
    pub corrected: Option<Mask>,
    /// Whether the mask passed the count check by phase (so the plausible range need not be
    /// checked again).
    pub plausible: bool,
}

/// One stream's camera state: the registration in force and a move being established.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct CameraStream {
    /// The camera's image moved by this since the fit: masks are moved back by it.
    registered: (i32, i32),
    /// Where the last frame's search ended (the next one starts there).
    search: (i32, i32),
    /// Since the camera seemed to move, what each moved frame's base rim showed.
    pending: Vec<Rim>,
    /// Where the move was first seen, and the registration scores of the moved frames
    /// summed over the `GRID x GRID` shifts around it.
    center: (i32, i32),
    sums: [i64; GRID * GRID],
    /// Consecutive frames that matched best at the registered shift.
    aligned: usize,
    /// A move that was established but is not a shift (it rotated the image): frames are
    /// not tested until the camera is clearly back.
    unexplained: Option<(i32, i32)>,
    /// Frames still to hold back after an occluded frame.
    trail: usize,
    /// Frames checked.
    frames: u64,
}

/// The side of the grid of shifts a move is judged on.
const GRID: usize = 5;

/// Consecutive frames aligned at the registered shift that clear a move being established
/// (a frame or two may match a neighbouring shift as well by chance).
const CLEARED_AFTER: usize = 3;

impl CameraStream {
    /// A stream whose camera is where it was in the fit.
    pub fn new() -> Self {
        Self {
            registered: (0, 0),
            search: (0, 0),
            pending: Vec::new(),
            center: (0, 0),
            sums: [0; GRID * GRID],
            aligned: 0,
            unexplained: None,
            trail: 0,
            frames: 0,
        }
    }

    /// The registration in force.
    pub fn registered(&self) -> (i32, i32) {
        self.registered
    }

    /// Checks one frame's (raw) mask; `phase` is the phase the stream expects the frame at
    /// (from vision: the previous frame's phase, one frame on), `None` while the stream has
    /// not seen the arm long enough to know it (the count is then not checked).
    pub fn observe(&mut self, t: &CameraTemplate, mask: &Mask, phase: Option<usize>) -> CameraCheck {
        let shift = self.registered;
        let corrected = (shift != (0, 0)).then(|| shifted_back(mask, shift));
        let seen = corrected.as_ref().unwrap_or(mask);
        let verdict = self.verdict(t, mask, seen, phase);
        // Within the phase's count range, the mask is within the plausible range too.
        let plausible = verdict.is_none() && phase.is_some();
        CameraCheck { verdict, shift, corrected, plausible }
    }

    /// The checks in order: nothing there, not the robot, part of the base hidden, the
    /// count off for the phase, the camera moved.
    fn verdict(&mut self, t: &CameraTemplate, raw: &Mask, seen: &Mask, phase: Option<usize>) -> Option<Degradation> {
        let s = &t.settings;
        let pixels = seen.count_ones() as u64;
        if pixels == 0 {
            self.search = self.registered;
            return Some(Degradation::EmptyMask);
        }
        let range = phase.map(|p| t.count_range(p));
        let counted = range.is_some_and(|(lo, hi)| (lo..=hi).contains(&pixels));
        if !counted {
            // Not the robot: most of the foreground lies where the robot never is. (Counted
            // only for a mask the count already makes suspect: the popcounts are not cheap.)
            let outside = t.outside(seen);
            if outside as f64 > s.lost_outside * pixels as f64 {
                self.search = self.registered;
                return Some(Degradation::TrackerLost { pixels, outside });
            }
        }
        let registered = self.registered;
        // Every other frame is searched while nothing is going on: a frame missed is tested
        // misaligned, and its evidence withdrawn once the next one sees the move (the
        // guard frames).
        self.frames += 1;
        let quiet = self.pending.is_empty() && self.unexplained.is_none() && self.search == registered;
        let best = if quiet && self.frames % 2 == 1 { registered } else { self.climb(t, raw) };
        // A shift that matches better by chance only is not a move.
        let moved = best != registered && t.score(raw, best) - t.score(raw, registered) > t.move_threshold();
        let present = t.present(raw, if moved { best } else { registered });
        let present_share = present as f64 / t.static_pixels as f64;
        if present_share < t.present_floor {
            // Part of the base is hidden: the match says nothing about where the camera is.
            self.search = self.registered;
            self.trail = s.guard_frames;
            return Some(Degradation::Occluded { static_present: present_share, pixels, range: None, trailing: false });
        }
        // A moved camera does not change the count (a shift keeps the robot in view).
        if let Some(range) = range.filter(|_| !counted) {
            self.trail = s.guard_frames;
            return Some(Degradation::Occluded {
                static_present: present_share,
                pixels,
                range: Some(range),
                trailing: false,
            });
        }
        if let Some(turned) = self.unexplained {
            // The camera stays where no shift explains it, unless it is clearly back.
            if best == registered && t.score(raw, registered) - t.score(raw, turned) > t.move_threshold() {
                self.unexplained = None;
            } else {
                return Some(Degradation::CameraMoved { registered, seen: None });
            }
        }
        if !moved {
            self.aligned += 1;
            if self.pending.is_empty() {
                if self.trail > 0 {
                    self.trail -= 1;
                    return Some(Degradation::Occluded {
                        static_present: present_share,
                        pixels,
                        range: None,
                        trailing: true,
                    });
                }
                return None;
            }
            if self.aligned >= CLEARED_AFTER {
                self.pending.clear();
            }
            // A move is being established: this frame may match the old place by chance.
            return Some(Degradation::CameraMoved { registered, seen: Some(best) });
        }
        self.aligned = 0;
        let edge = best.0.abs() >= s.max_shift_px || best.1.abs() >= s.max_shift_px;
        if edge || t.score(raw, best) < t.score_floor {
            // Beyond the search, or no shift makes the base match as in the fit.
            return Some(Degradation::CameraMoved { registered, seen: None });
        }
        // The move is judged on the sum of the frames' scores over a grid around where it
        // was first seen: one frame's best shift may be a pixel off where the base's rim
        // runs along the arm.
        if self.pending.is_empty() {
            self.center = best;
            self.sums = [0; GRID * GRID];
        }
        let half = (GRID / 2) as i32;
        for (k, sum) in self.sums.iter_mut().enumerate() {
            let shift = (self.center.0 + k as i32 % GRID as i32 - half, self.center.1 + k as i32 / GRID as i32 - half);
            *sum += if shift.0.abs() > s.max_shift_px || shift.1.abs() > s.max_shift_px {
                i64::MIN / (8 * s.settle_frames as i64).max(1)
            } else {
                t.score(raw, shift)
            };
        }
        self.pending.push(t.rim(raw));
        if self.pending.len() < s.settle_frames {
            return Some(Degradation::CameraMoved { registered, seen: Some(best) });
        }
        let k = (0..self.sums.len()).max_by_key(|&k| self.sums[k]).unwrap_or(GRID * GRID / 2);
        let (gx, gy) = (k % GRID, k / GRID);
        let mut found = (self.center.0 + gx as i32 - half, self.center.1 + gy as i32 - half);
        let rims = std::mem::take(&mut self.pending);
        if gx == 0 || gy == 0 || gx == GRID - 1 || gy == GRID - 1 {
            // The move lies further than it first seemed: judge it again around there.
            self.search = found;
            return Some(Degradation::CameraMoved { registered, seen: Some(found) });
        }
        // Where the rim is clear of the arm, it reads the shift directly, unbiased by an arm
        // near the base (the area score above is not): it decides the axes it measures.
        let median = |v: Vec<f64>| {
            let mut v = v;
            v.sort_by(f64::total_cmp);
            v.get(v.len() / 2).copied()
        };
        let rim_dx = median(rims.iter().filter_map(|r| r.dx).collect());
        let rim_dy = median(rims.iter().filter_map(|r| r.dy).collect());
        if let Some(dx) = rim_dx.filter(|dx| (dx.round() as i32 - found.0).abs() <= 1) {
            found.0 = dx.round() as i32;
        }
        if let Some(dy) = rim_dy.filter(|dy| (dy.round() as i32 - found.1).abs() <= 1) {
            found.1 = dy.round() as i32;
        }
        // Held long enough: a shift, unless the rim says the image turned.
        let turns: Vec<f64> = rims.iter().filter_map(|r| r.rotation.map(|x| x - t.rotation)).collect();
        let limit = t.rotation_limit(turns.len());
        if median(turns).is_some_and(|r| r.abs().to_degrees() > limit) {
            self.unexplained = Some(found);
            return Some(Degradation::CameraMoved { registered, seen: None });
        }
        self.registered = found;
        self.search = found;
        // A frame that looked occluded as the move began was the move, seen before the
        // search caught up: its guard frames are not owed.
        self.trail = 0;
        Some(Degradation::CameraMoved { registered, seen: Some(found) })
    }

    /// Hill-climbs the registration score from the last frame's best shift along the axes,
    /// within the search range: the best shift. (The score falls off steadily away from the true shift: the template
    /// is one solid region and its rim.)
    fn climb(&mut self, t: &CameraTemplate, raw: &Mask) -> (i32, i32) {
        if !t.registers {
            return self.registered;
        }
        let r = t.settings.max_shift_px;
        let mut at = self.search;
        for _ in 0..(4 * r) {
            let scores = t.scores_around(raw, at);
            let mut best = (0, scores[0]);
            for (k, &s) in scores.iter().enumerate() {
                let next = (at.0 + CROSS[k].0, at.1 + CROSS[k].1);
                if s > best.1 && next.0.abs() <= r && next.1.abs() <= r {
                    best = (k, s);
                }
            }
            if best.0 == 0 {
                break;
            }
            at = (at.0 + CROSS[best.0].0, at.1 + CROSS[best.0].1);
        }
        self.search = at;
        at
    }
}

const NEIGHBOURS: [(i32, i32); 8] = [(-1, -1), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)];

/// The search's steps: staying, then one pixel along each axis (a diagonal move is two
/// steps: the score rises along both axes towards it).
const CROSS: [(i32, i32); 5] = [(0, 0), (-1, 0), (1, 0), (0, -1), (0, 1)];

/// The least-squares `(t, t', θ)` of `d = a · (t, t', θ)`; a translation no sample
/// measures is held at 0 (a tiny ridge).
fn least_squares(points: &[([f64; 3], f64)]) -> Option<[f64; 3]> {
    let mut m = [[0.0f64; 3]; 3];
    let mut v = [0.0f64; 3];
    for (a, d) in points {
        for i in 0..3 {
            v[i] += a[i] * d;
            for j in 0..3 {
                m[i][j] += a[i] * a[j];
            }
        }
    }
    for (i, row) in m.iter_mut().enumerate() {
        row[i] += 1e-9;
    }
    solve3(m, v)
}

/// `m x = v` by Gaussian elimination with partial pivoting; `None` if singular.
fn solve3(mut m: [[f64; 3]; 3], mut v: [f64; 3]) -> Option<[f64; 3]> {
    for k in 0..3 {
        let p = (k..3).max_by(|&a, &b| m[a][k].abs().total_cmp(&m[b][k].abs()))?;
        if m[p][k].abs() < 1e-12 {
            return None;
        }
        m.swap(k, p);
        v.swap(k, p);
        for i in k + 1..3 {
            let f = m[i][k] / m[k][k];
            let pivot = m[k];
            for (x, p) in m[i][k..].iter_mut().zip(&pivot[k..]) {
                *x -= f * p;
            }
            v[i] -= f * v[k];
        }
    }
    let mut x = [0.0; 3];
    for k in (0..3).rev() {
        x[k] = (v[k] - (k + 1..3).map(|j| m[k][j] * x[j]).sum::<f64>()) / m[k][k];
    }
    Some(x)
}
