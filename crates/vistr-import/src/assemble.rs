//! A run assembled from camera frames and controller readings: which frames have reported
//! angles, and writing them, in order, into the dataset.
//!
//! Every importer ends here, so that a bag and a mask folder follow one rule (see
//! [`crate::readings`]) and report the frames they leave out the same way.

use std::path::PathBuf;

use rayon::prelude::*;
use serde::Serialize;
use vistr_data::{Frame, ObjectIds, RunWriter};

use crate::recorded::RecordedMask;

use crate::readings::Readings;

/// Frames written to the dataset per batch (their PNGs are encoded in parallel).
const BATCH: usize = 64;

/// A frame that was left out, and why.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LeftOut {
    /// Where its mask is: a file, or a bag message as `file#topic[sequence]`.
    pub mask: String,
    /// Its time, seconds from the recording's first mask.
    pub time_s: f64,
    /// Why it has no reported angles.
    pub reason: String,
}

/// What became of one run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunReport {
    /// The run id.
    pub id: String,
    /// The recording it came from.
    pub source: String,
    /// Frames written.
    pub frames: usize,
    /// Joint readings in the recording.
    pub readings: usize,
    /// Readings skipped because they hold none of the dataset's joints.
    pub unrelated_readings: usize,
    /// Frames in the run's time range left out for want of reported angles.
    pub left_out: Vec<LeftOut>,
}

/// The frames of a recording chosen for one run: which of its masks are kept, with their
/// reported angles and times.
#[derive(Debug, Clone, PartialEq)]
pub struct Pairing {
    /// For each kept frame: the index of its mask in the recording, and its angles.
    pub kept: Vec<(usize, Vec<f64>)>,
    /// The kept frames' times, seconds from the run's first kept frame.
    pub times_s: Vec<f64>,
    /// The frames of the range without angles.
    pub left_out: Vec<LeftOut>,
}

impl Pairing {
    /// Refuses a run without a single frame that has reported angles.
    ///
    /// # Errors
    /// No frame kept, saying how many were left out and why the first was.
    pub fn check_frames(&self, run: &str, max_skew_ns: i64) -> Result<(), String> {
        if !self.kept.is_empty() {
            return Ok(());
        }
        Err(format!(
            "run `{run}` has no frame with joint readings within {:.1} ms ({} left out{})",
            max_skew_ns as f64 / 1e6,
            self.left_out.len(),
            self.left_out.first().map(|l| format!(", the first {}", l.reason)).unwrap_or_default()
        ))
    }
}

/// Chooses a run's frames: the masks stamped `stamps_ns` (the whole recording, in order)
/// whose time from `origin_ns` lies in `range_s`, paired with the readings.
pub fn pair(
    stamps_ns: &[i64],
    origin_ns: i64,
    range_s: Option<(f64, f64)>,
    readings: &Readings,
    max_skew_ns: i64,
    mask_name: impl Fn(usize) -> String,
) -> Pairing {
    let mut kept: Vec<(usize, Vec<f64>)> = Vec::new();
    let mut kept_ns = Vec::new();
    let mut left_out = Vec::new();
    for (index, &stamp) in stamps_ns.iter().enumerate() {
        let time_s = (stamp - origin_ns) as f64 / 1e9;
        if let Some((start, end)) = range_s
            && !(start <= time_s && time_s < end)
        {
            continue;
        }
        match readings.at(stamp, max_skew_ns) {
            Ok(angles) => {
                kept.push((index, angles));
                kept_ns.push(stamp);
            }
            Err(reason) => left_out.push(LeftOut { mask: mask_name(index), time_s, reason: reason.to_string() }),
        }
    }
    let first = kept_ns.first().copied().unwrap_or(0);
    let times_s = kept_ns.iter().map(|&t| (t - first) as f64 / 1e9).collect();
    Pairing { kept, times_s, left_out }
}

/// Writes a pairing's frames as their masks arrive in recording order.
pub struct RunAssembly<'w, 'd, M> {
    writer: &'w mut RunWriter<'d>,
    pairing: Pairing,
    next: usize,
    batch: Vec<Frame<M>>,
}

impl<'w, 'd, M: RecordedMask> RunAssembly<'w, 'd, M> {
    /// Starts writing `pairing` into `writer`.
    pub fn new(writer: &'w mut RunWriter<'d>, pairing: Pairing) -> Self {
        Self { writer, pairing, next: 0, batch: Vec::with_capacity(BATCH) }
    }

    /// The recording index of the next mask wanted, `None` once all are written.
    pub fn wanted(&self) -> Option<usize> {
        self.pairing.kept.get(self.next).map(|(index, _)| *index)
    }

    /// Whether the mask of recording index `index` is one of the run's frames still to come.
    pub fn wants(&self, index: usize) -> bool {
        self.pairing.kept[self.next..].binary_search_by_key(&index, |(k, _)| *k).is_ok()
    }

    /// The recording index of the run's last frame, `None` once all are written.
    pub fn last_wanted(&self) -> Option<usize> {
        self.pairing.kept[self.next..].last().map(|(index, _)| *index)
    }

    /// The recording indices of the frames still to come, in order.
    pub fn remaining(&self) -> impl Iterator<Item = usize> + '_ {
        self.pairing.kept[self.next..].iter().map(|(index, _)| *index)
    }

    /// Hands over the mask of recording index `index`; masks not wanted are ignored.
    ///
    /// # Errors
    /// A frame the dataset writer refuses (a mask of another size), or a failed write.
    pub fn offer(&mut self, index: usize, mask: M) -> vistr_data::Result<()> {
        if self.wanted() != Some(index) {
            return Ok(());
        }
        let reported = std::mem::take(&mut self.pairing.kept[self.next].1);
        self.batch.push(Frame { time_s: self.pairing.times_s[self.next], reported, truth: None, mask });
        self.next += 1;
        if self.batch.len() == BATCH {
            self.flush()?;
        }
        Ok(())
    }

    /// Reads and hands over the wanted masks of a mask folder (`files` in recording order),
    /// decoded in parallel batches.
    ///
    /// # Errors
    /// A mask that does not decode or is not `height` x `width`, or a failed write.
    pub fn offer_files(
        &mut self,
        files: &[PathBuf],
        height: usize,
        width: usize,
        ids: Option<&ObjectIds>,
    ) -> vistr_data::Result<()> {
        let wanted: Vec<usize> = self.remaining().collect();
        for chunk in wanted.chunks(BATCH) {
            let masks: Vec<M> =
                chunk.par_iter().map(|&k| M::read(&files[k], height, width, ids)).collect::<vistr_data::Result<_>>()?;
            for (&k, mask) in chunk.iter().zip(masks) {
                self.offer(k, mask)?;
            }
        }
        Ok(())
    }

    /// Writes what is buffered; returns how many frames were written in all.
    ///
    /// # Errors
    /// A failed write.
    pub fn finish(mut self) -> vistr_data::Result<usize> {
        self.flush()?;
        Ok(self.next)
    }

    fn flush(&mut self) -> vistr_data::Result<()> {
        if !self.batch.is_empty() {
            self.writer.write_frames(&self.batch)?;
            self.batch.clear();
        }
        Ok(())
    }
}

/// The camera rate: the one given, or the one measured from the masks' times.
///
/// # Errors
/// None given and fewer than two masks.
pub fn camera_rate(given: Option<f64>, stamps_ns: &[i64]) -> Result<f64, String> {
    match given {
        Some(fps) => Ok(fps),
        None => measured_fps(stamps_ns).ok_or_else(|| "fewer than two masks: give the camera rate with --fps".into()),
    }
}

/// The camera rate of a recording: the median interval between consecutive masks.
pub fn measured_fps(stamps_ns: &[i64]) -> Option<f64> {
    let mut intervals: Vec<i64> = stamps_ns.windows(2).map(|w| w[1] - w[0]).filter(|&d| d > 0).collect();
    if intervals.is_empty() {
        return None;
    }
    let middle = intervals.len() / 2;
    let (_, median, _) = intervals.select_nth_unstable(middle);
    Some(1e9 / *median as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_keeps_the_frames_of_its_range_that_have_angles_and_reports_the_others() {
        let ms = 1_000_000;
        let mut readings = Readings::new(1);
        for k in 0..=10 {
            readings.push(1_000 * ms + k * 10 * ms, &[k as f64]);
        }
        let readings = readings.finish().unwrap();
        // Masks every 33 ms from 1000 ms; the readings end at 1100 ms.
        let stamps: Vec<i64> = (0..6).map(|k| 1_000 * ms + k * 33 * ms).collect();
        let pairing = pair(&stamps, stamps[0], Some((0.030, 1.0)), &readings, 15 * ms, |k| format!("m{k}"));
        assert_eq!(pairing.kept.iter().map(|(k, _)| *k).collect::<Vec<_>>(), vec![1, 2, 3]);
        assert!((pairing.kept[0].1[0] - 3.3).abs() < 1e-9);
        assert_eq!(pairing.times_s, vec![0.0, 0.033, 0.066]);
        assert_eq!(pairing.left_out.len(), 2);
        assert_eq!(pairing.left_out[0].mask, "m4");
        assert!(pairing.left_out[0].reason.contains("after the last joint reading"));
    }

    #[test]
    fn the_camera_rate_is_the_median_interval() {
        let stamps = [0, 33_333_333, 66_666_666, 200_000_000, 233_333_333];
        assert!((measured_fps(&stamps).unwrap() - 30.0).abs() < 1e-3);
        assert_eq!(measured_fps(&[5]), None);
    }
}
