//! Joint-angle streams: `encoder.csv` (what the controller reports) and
//! `truth.csv` (what was executed), parsed with line and column in every error.

use std::io::Read;
use std::path::Path;

use crate::error::{DataError, Result};

/// A frames x joints table of angles in radians, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Angles {
    joints: usize,
    data: Vec<f64>,
}

impl Angles {
    /// A table from row-major data.
    ///
    /// # Panics
    /// If `joints == 0` or `data.len()` is not a multiple of `joints`.
    #[track_caller]
    pub fn from_rows(joints: usize, data: Vec<f64>) -> Self {
        assert!(
            joints > 0 && data.len().is_multiple_of(joints),
            "{} values do not make rows of {joints} joints",
            data.len()
        );
        Self { joints, data }
    }

    /// A table from frames of `joints` angles each, in order.
    ///
    /// # Panics
    /// If `joints == 0` or a frame does not have `joints` angles.
    #[track_caller]
    pub fn from_frames<'a>(joints: usize, frames: impl IntoIterator<Item = &'a [f64]>) -> Self {
        let mut angles = Self::from_rows(joints, Vec::new());
        for frame in frames {
            angles.push_frame(frame);
        }
        angles
    }

    /// Appends one frame.
    ///
    /// # Panics
    /// If `frame.len() != joints()`.
    #[track_caller]
    pub fn push_frame(&mut self, frame: &[f64]) {
        assert_eq!(frame.len(), self.joints, "a frame of {} angles in a table of {} joints", frame.len(), self.joints);
        self.data.extend_from_slice(frame);
    }

    /// Appends the frames of `other`, in order.
    ///
    /// # Panics
    /// If `other` has another number of joints.
    #[track_caller]
    pub fn append(&mut self, other: &Angles) {
        assert_eq!(other.joints, self.joints, "a table of {} joints appended to one of {}", other.joints, self.joints);
        self.data.extend_from_slice(&other.data);
    }

    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.data.len() / self.joints
    }

    /// Whether the table has no frames.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// Number of joints `J`.
    pub fn joints(&self) -> usize {
        self.joints
    }

    /// The angles of frame `k`.
    ///
    /// # Panics
    /// If `k >= frames()`.
    #[track_caller]
    pub fn frame(&self, k: usize) -> &[f64] {
        &self.data[k * self.joints..(k + 1) * self.joints]
    }

    /// The frames in order, each a slice of `joints()` angles.
    pub fn rows(&self) -> std::slice::ChunksExact<'_, f64> {
        self.data.chunks_exact(self.joints)
    }

    /// All angles, frame after frame.
    pub fn as_slice(&self) -> &[f64] {
        &self.data
    }

    /// All angles, frame after frame, as an owned vector.
    pub fn into_vec(self) -> Vec<f64> {
        self.data
    }

    /// The angle of one joint across all frames.
    pub fn joint(&self, j: usize) -> impl Iterator<Item = f64> + '_ {
        assert!(j < self.joints, "joint {j} of {}", self.joints);
        self.data.iter().skip(j).step_by(self.joints).copied()
    }
}

/// A parsed angle file: timestamps and angles (radians).
#[derive(Debug, Clone, PartialEq)]
pub struct AngleStream {
    /// `time_s` of each frame.
    pub times: Vec<f64>,
    /// The angles, converted to radians.
    pub angles: Angles,
}

/// Errors past this many per file are summarised in one line.
const MAX_ERRORS_PER_FILE: usize = 20;

/// Parses an angle CSV (`frame,time_s,<joints...>`), converting with
/// `to_radians`. Returns every error found, up to a cap per file.
pub fn read_angle_csv(path: &Path, joints: &[String], to_radians: f64) -> Result<AngleStream, Vec<DataError>> {
    let file = std::fs::File::open(path).map_err(|e| vec![DataError::io(path, e)])?;
    parse_angle_csv(path, std::io::BufReader::new(file), joints, to_radians)
}

/// Parses angle CSV text from any reader; `path` names it in errors.
pub fn parse_angle_csv(
    path: &Path,
    input: impl Read,
    joints: &[String],
    to_radians: f64,
) -> Result<AngleStream, Vec<DataError>> {
    let mut errors = Vec::new();
    let mut suppressed = 0usize;
    let mut push = |errors: &mut Vec<DataError>, error: DataError| {
        if errors.len() < MAX_ERRORS_PER_FILE {
            errors.push(error);
        } else {
            suppressed += 1;
        }
    };
    let csv_error = |line: u64, column: Option<&str>, message: String| DataError::Csv {
        path: path.to_path_buf(),
        line,
        column: column.map(str::to_string),
        message,
    };

    let mut reader =
        csv::ReaderBuilder::new().has_headers(false).flexible(true).trim(csv::Trim::All).from_reader(input);
    let mut records = reader.records();
    let expected_header: Vec<String> =
        ["frame", "time_s"].iter().map(|s| s.to_string()).chain(joints.iter().cloned()).collect();
    match records.next() {
        None => return Err(vec![csv_error(1, None, "empty file: expected the header row".into())]),
        Some(Err(e)) => return Err(vec![csv_error(1, None, e.to_string())]),
        Some(Ok(header)) => {
            let found: Vec<&str> = header.iter().collect();
            if found.len() != expected_header.len() {
                return Err(vec![csv_error(
                    1,
                    None,
                    format!(
                        "header has {} joint columns, the manifest lists {} joints ({}); header: {}",
                        found.len().saturating_sub(2),
                        joints.len(),
                        joints.join(","),
                        found.join(",")
                    ),
                )]);
            }
            if found != expected_header {
                return Err(vec![csv_error(
                    1,
                    None,
                    format!("header must be `{}`, found `{}`", expected_header.join(","), found.join(",")),
                )]);
            }
        }
    }

    let mut times = Vec::new();
    let mut data = Vec::new();
    for record in records {
        let record = match record {
            Ok(record) => record,
            Err(e) => {
                let line = e.position().map_or(0, |p| p.line());
                push(&mut errors, csv_error(line, None, e.to_string()));
                continue;
            }
        };
        let line = record.position().map_or(0, |p| p.line());
        if record.len() != expected_header.len() {
            push(
                &mut errors,
                csv_error(
                    line,
                    None,
                    format!(
                        "{} fields, expected {} (frame, time_s and {} joints)",
                        record.len(),
                        expected_header.len(),
                        joints.len()
                    ),
                ),
            );
            continue;
        }
        let expected_frame = times.len();
        match record[0].parse::<u64>() {
            Ok(frame) if frame == expected_frame as u64 => {}
            Ok(frame) => {
                push(
                    &mut errors,
                    csv_error(
                        line,
                        Some("frame"),
                        format!(
                            "frame {frame} where frame {expected_frame} was expected (frames count from 0 without gaps)"
                        ),
                    ),
                );
                // Stop: every later row would repeat the same complaint.
                break;
            }
            Err(_) => {
                push(&mut errors, csv_error(line, Some("frame"), format!("`{}` is not a frame number", &record[0])));
                break;
            }
        }
        let mut parse_cell = |index: usize, errors: &mut Vec<DataError>| -> f64 {
            let column = &expected_header[index];
            match record[index].parse::<f64>() {
                Ok(x) if x.is_finite() => x,
                Ok(x) => {
                    push(errors, csv_error(line, Some(column), format!("{x} is not a finite number")));
                    f64::NAN
                }
                Err(_) => {
                    push(errors, csv_error(line, Some(column), format!("`{}` is not a number", &record[index])));
                    f64::NAN
                }
            }
        };
        times.push(parse_cell(1, &mut errors));
        for index in 2..expected_header.len() {
            let value = parse_cell(index, &mut errors);
            data.push(value * to_radians);
        }
    }
    if suppressed > 0 {
        errors.push(csv_error(0, None, format!("... and {suppressed} more errors in this file")));
    }
    if !errors.is_empty() {
        return Err(errors);
    }
    if times.is_empty() {
        return Err(vec![csv_error(2, None, "no frames: the file holds only its header".into())]);
    }
    Ok(AngleStream { times, angles: Angles::from_rows(joints.len(), data) })
}

/// Formats one CSV row; angles are given in radians and written in `unit`.
pub(crate) fn format_angle_row(out: &mut String, frame: usize, time_s: f64, angles: &[f64], from_radians: f64) {
    use std::fmt::Write;
    write!(out, "{frame},{time_s}").expect("writing to a String cannot fail");
    for &angle in angles {
        write!(out, ",{}", angle * from_radians).expect("writing to a String cannot fail");
    }
    out.push('\n');
}

/// The header row `frame,time_s,<joints...>`.
pub(crate) fn header_row(joints: &[String]) -> String {
    format!("frame,time_s,{}\n", joints.join(","))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn joints() -> Vec<String> {
        ["s", "l"].iter().map(|s| s.to_string()).collect()
    }

    fn parse(text: &str) -> Result<AngleStream, Vec<DataError>> {
        parse_angle_csv(Path::new("runs/r/encoder.csv"), text.as_bytes(), &joints(), 1.0)
    }

    fn first_message(text: &str) -> String {
        parse(text).unwrap_err()[0].to_string()
    }

    #[test]
    fn frames_build_and_read_back_a_table() {
        let mut angles = Angles::from_frames(2, [&[1.0, 2.0][..], &[3.0, 4.0]]);
        assert!(!angles.is_empty());
        angles.append(&Angles::from_rows(2, vec![5.0, 6.0]));
        assert_eq!((angles.frames(), angles.joints()), (3, 2));
        assert_eq!(angles.frame(1), &[3.0, 4.0]);
        assert_eq!(angles.rows().collect::<Vec<_>>(), vec![&[1.0, 2.0][..], &[3.0, 4.0], &[5.0, 6.0]]);
        assert_eq!(angles.joint(1).collect::<Vec<_>>(), vec![2.0, 4.0, 6.0]);
        assert_eq!(angles, Angles::from_rows(2, vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]));
        assert_eq!(angles.into_vec(), vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        let empty = Angles::from_frames(3, std::iter::empty());
        assert!(empty.is_empty());
        assert_eq!((empty.frames(), empty.rows().count()), (0, 0));
    }

    #[test]
    #[should_panic(expected = "a frame of 3 angles in a table of 2 joints")]
    fn a_frame_of_the_wrong_length_is_refused() {
        Angles::from_rows(2, vec![0.0; 4]).push_frame(&[0.0; 3]);
    }

    #[test]
    #[should_panic(expected = "a table of 3 joints appended to one of 2")]
    fn a_table_of_other_joints_is_not_appended() {
        Angles::from_rows(2, vec![0.0; 4]).append(&Angles::from_rows(3, vec![0.0; 3]));
    }

    #[test]
    fn parses_and_converts() {
        let stream = parse_angle_csv(
            Path::new("e.csv"),
            "frame,time_s,s,l\n0,0.0,90,180\n1,0.033,-90,0\n".as_bytes(),
            &joints(),
            std::f64::consts::PI / 180.0,
        )
        .unwrap();
        assert_eq!(stream.times, vec![0.0, 0.033]);
        assert!((stream.angles.frame(0)[1] - std::f64::consts::PI).abs() < 1e-15);
        assert_eq!(stream.angles.frames(), 2);
    }

    #[test]
    fn non_numeric_angle_names_line_and_column() {
        assert_eq!(
            first_message("frame,time_s,s,l\n0,0,1,2\n1,0.1,x,2\n"),
            "runs/r/encoder.csv:3: column `s`: `x` is not a number"
        );
    }

    #[test]
    fn nan_and_infinite_angles_are_refused() {
        assert_eq!(
            first_message("frame,time_s,s,l\n0,0,NaN,2\n"),
            "runs/r/encoder.csv:2: column `s`: NaN is not a finite number"
        );
        assert_eq!(
            first_message("frame,time_s,s,l\n0,0,1,inf\n"),
            "runs/r/encoder.csv:2: column `l`: inf is not a finite number"
        );
    }

    #[test]
    fn frame_gap_is_refused() {
        assert_eq!(
            first_message("frame,time_s,s,l\n0,0,1,2\n2,0.1,1,2\n"),
            "runs/r/encoder.csv:3: column `frame`: frame 2 where frame 1 was expected (frames count from 0 without gaps)"
        );
    }

    #[test]
    fn joint_count_mismatch_is_refused() {
        assert!(
            first_message("frame,time_s,s\n0,0,1\n")
                .starts_with("runs/r/encoder.csv:1: header has 1 joint columns, the manifest lists 2 joints")
        );
        assert_eq!(
            first_message("frame,time_s,s,l\n0,0,1\n"),
            "runs/r/encoder.csv:2: 3 fields, expected 4 (frame, time_s and 2 joints)"
        );
    }

    #[test]
    fn every_error_is_reported_not_only_the_first() {
        let errors = parse("frame,time_s,s,l\n0,0,x,2\n1,0,1,y\n").unwrap_err();
        assert_eq!(errors.len(), 2);
    }

    #[test]
    fn header_only_is_refused() {
        assert_eq!(
            first_message("frame,time_s,s,l\n"),
            "runs/r/encoder.csv:2: no frames: the file holds only its header"
        );
    }
}
