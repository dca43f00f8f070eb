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

    let mut reader =
        csv::ReaderBuilder::new().has_headers(false).flexible(true).trim(csv::Trim::All).from_reader(input);
    let mut records = reader.records();
    match records.next() {
        None => return Err(vec![csv_error(path, 1, None, "empty file: expected the header row".into())]),
        Some(Err(e)) => return Err(vec![csv_error(path, 1, None, e.to_string())]),
        Some(Ok(header)) => {
            let found: Vec<&str> = header.iter().collect();
            check_angle_header(path, &found, joints).map_err(|e| vec![e])?;
        }
    }

    let mut times = Vec::new();
    let mut data = Vec::new();
    for record in records {
        let record = match record {
            Ok(record) => record,
            Err(e) => {
                let line = e.position().map_or(0, |p| p.line());
                push(&mut errors, csv_error(path, line, None, e.to_string()));
                continue;
            }
        };
        let line = record.position().map_or(0, |p| p.line());
        let fields: Vec<&str> = record.iter().collect();
        match parse_angle_row(path, line, &fields, joints, times.len() as u64, to_radians) {
            Ok(row) => {
                times.push(row.time_s);
                data.extend(row.angles);
            }
            Err(AngleRowError::Fields(error)) => push(&mut errors, error),
            Err(AngleRowError::Frame(error)) => {
                push(&mut errors, error);
                // Stop: every later row would repeat the same complaint.
                break;
            }
            Err(AngleRowError::Cells(cell_errors)) => {
                for error in cell_errors {
                    push(&mut errors, error);
                }
                // The row still counts, so the frames after it are numbered right.
                times.push(f64::NAN);
                data.extend(std::iter::repeat_n(f64::NAN, joints.len()));
            }
        }
    }
    if suppressed > 0 {
        errors.push(csv_error(path, 0, None, format!("... and {suppressed} more errors in this file")));
    }
    if !errors.is_empty() {
        return Err(errors);
    }
    if times.is_empty() {
        return Err(vec![csv_error(path, 2, None, "no frames: the file holds only its header".into())]);
    }
    Ok(AngleStream { times, angles: Angles::from_rows(joints.len(), data) })
}

/// A [`DataError::Csv`] at `line` (and `column`) of `path`.
fn csv_error(path: &Path, line: u64, column: Option<&str>, message: String) -> DataError {
    DataError::Csv { path: path.to_path_buf(), line, column: column.map(str::to_string), message }
}

/// Checks the header row (line 1) of an angle CSV: `frame,time_s,<joints...>`,
/// the fields already split and trimmed.
///
/// # Errors
/// A [`DataError::Csv`] at line 1 when the joint count or a name differs.
pub fn check_angle_header(path: &Path, fields: &[&str], joints: &[String]) -> Result<(), DataError> {
    let expected: Vec<&str> = ["frame", "time_s"].into_iter().chain(joints.iter().map(String::as_str)).collect();
    if fields.len() != expected.len() {
        return Err(csv_error(
            path,
            1,
            None,
            format!(
                "header has {} joint columns, the manifest lists {} joints ({}); header: {}",
                fields.len().saturating_sub(2),
                joints.len(),
                joints.join(","),
                fields.join(",")
            ),
        ));
    }
    if fields != expected {
        return Err(csv_error(
            path,
            1,
            None,
            format!("header must be `{}`, found `{}`", expected.join(","), fields.join(",")),
        ));
    }
    Ok(())
}

/// One data row of an angle CSV, parsed by [`parse_angle_row`].
#[derive(Debug, Clone, PartialEq)]
pub struct AngleRow {
    /// The `frame` column.
    pub frame: u64,
    /// The `time_s` column.
    pub time_s: f64,
    /// The joint columns, converted to radians.
    pub angles: Vec<f64>,
}

/// Why [`parse_angle_row`] refused a row; every error names the file and line.
#[derive(Debug)]
#[non_exhaustive]
pub enum AngleRowError {
    /// The row does not have `2 + J` fields.
    Fields(DataError),
    /// The `frame` column is not a number, or not the frame expected.
    Frame(DataError),
    /// The frame is the one expected, but these cells are not finite numbers.
    Cells(Vec<DataError>),
}

impl AngleRowError {
    /// The errors, in column order.
    pub fn into_errors(self) -> Vec<DataError> {
        match self {
            Self::Fields(error) | Self::Frame(error) => vec![error],
            Self::Cells(errors) => errors,
        }
    }
}

/// Parses one data row of an angle CSV (`frame,time_s,<joints...>`, the
/// fields already split and trimmed) at `line` of `path`, expecting frame
/// `expected_frame` and converting angles with `to_radians`: the checks of
/// [`parse_angle_csv`], one row at a time, for readers that follow a file as
/// it grows.
///
/// # Errors
/// The field count, then the frame number, then every cell that is not a
/// finite number, as [`AngleRowError`] says.
pub fn parse_angle_row(
    path: &Path,
    line: u64,
    fields: &[&str],
    joints: &[String],
    expected_frame: u64,
    to_radians: f64,
) -> Result<AngleRow, AngleRowError> {
    if fields.len() != joints.len() + 2 {
        return Err(AngleRowError::Fields(csv_error(
            path,
            line,
            None,
            format!(
                "{} fields, expected {} (frame, time_s and {} joints)",
                fields.len(),
                joints.len() + 2,
                joints.len()
            ),
        )));
    }
    let frame = match fields[0].parse::<u64>() {
        Ok(frame) if frame == expected_frame => frame,
        Ok(frame) => {
            return Err(AngleRowError::Frame(csv_error(
                path,
                line,
                Some("frame"),
                format!("frame {frame} where frame {expected_frame} was expected (frames count from 0 without gaps)"),
            )));
        }
        Err(_) => {
            return Err(AngleRowError::Frame(csv_error(
                path,
                line,
                Some("frame"),
                format!("`{}` is not a frame number", fields[0]),
            )));
        }
    };
    let mut errors = Vec::new();
    let mut cell = |index: usize| -> f64 {
        let column = if index == 1 { "time_s" } else { joints[index - 2].as_str() };
        match fields[index].parse::<f64>() {
            Ok(x) if x.is_finite() => x,
            Ok(x) => {
                errors.push(csv_error(path, line, Some(column), format!("{x} is not a finite number")));
                f64::NAN
            }
            Err(_) => {
                errors.push(csv_error(path, line, Some(column), format!("`{}` is not a number", fields[index])));
                f64::NAN
            }
        }
    };
    let time_s = cell(1);
    let angles: Vec<f64> = (2..fields.len()).map(|index| cell(index) * to_radians).collect();
    if !errors.is_empty() {
        return Err(AngleRowError::Cells(errors));
    }
    Ok(AngleRow { frame, time_s, angles })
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
    fn one_row_at_a_time_says_which_check_failed() {
        let path = Path::new("e.csv");
        let row = |fields: &[&str], expected| parse_angle_row(path, 7, fields, &joints(), expected, 2.0);
        assert_eq!(
            row(&["3", "0.1", "1", "-2"], 3).unwrap(),
            AngleRow { frame: 3, time_s: 0.1, angles: vec![2.0, -4.0] }
        );
        assert!(matches!(row(&["3", "0.1", "1"], 3), Err(AngleRowError::Fields(_))));
        assert!(matches!(row(&["4", "0.1", "1", "2"], 3), Err(AngleRowError::Frame(_))));
        let Err(AngleRowError::Cells(errors)) = row(&["3", "t", "1", "NaN"], 3) else { panic!() };
        let messages: Vec<String> = errors.iter().map(ToString::to_string).collect();
        assert_eq!(
            messages,
            ["e.csv:7: column `time_s`: `t` is not a number", "e.csv:7: column `l`: NaN is not a finite number"]
        );
        assert!(check_angle_header(path, &["frame", "time_s", "s", "l"], &joints()).is_ok());
    }

    #[test]
    fn header_only_is_refused() {
        assert_eq!(
            first_message("frame,time_s,s,l\n"),
            "runs/r/encoder.csv:2: no frames: the file holds only its header"
        );
    }
}
