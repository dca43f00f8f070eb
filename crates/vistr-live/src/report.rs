//! The report CSV: one row per frame, the same for `vistr detect` (a recording) and
//! `vistr watch` (a live cell, with a `cell` column first).
//!
//! Values are written with 6 decimals, angles in degrees; a value the frame does not have
//! (a degraded frame's statistic, say) is an empty field. Fields are quoted by the `csv`
//! crate where they need it, so a run id with a comma stays one field.

use std::io::Write;

use vistr_detect::{Detector, FrameReport};

/// The columns of one detector's report, and how a frame's row is made.
#[derive(Clone, Debug, PartialEq)]
pub struct ReportColumns {
    joints: Vec<String>,
    image: bool,
    cell: bool,
}

/// Where a row's frame comes from: the cell (live only), the run and the frame's number in it.
#[derive(Clone, Copy, Debug)]
pub struct RowOrigin<'a> {
    /// The cell's id; `Some` exactly when the columns have a `cell` column.
    pub cell: Option<&'a str>,
    /// The run (a recording's run id, or a live feed's run).
    pub run: &'a str,
    /// The frame's number in the run.
    pub frame: u64,
    /// Its timestamp, seconds.
    pub time_s: f64,
}

impl ReportColumns {
    /// The columns for `detector`'s reports; `with_cell` puts a `cell` column first.
    pub fn of(detector: &Detector, with_cell: bool) -> Self {
        Self { joints: detector.info().joints.clone(), image: detector.parts().image.is_some(), cell: with_cell }
    }

    /// The header row.
    pub fn header(&self) -> Vec<String> {
        let mut h: Vec<String> = Vec::new();
        if self.cell {
            h.push("cell".into());
        }
        h.extend(
            [
                "run",
                "frame",
                "time_s",
                "cycle",
                "phase",
                "statistic",
                "threshold",
                "alarm",
                "degraded",
                "degraded_reason",
                "top_joint",
                "camera_dx",
                "camera_dy",
                "vision_lost",
            ]
            .map(String::from),
        );
        if self.image {
            h.extend(["image_statistic".to_string(), "image_threshold".to_string()]);
        }
        for prefix in ["residual_deg", "estimate_deg", "predicted_deg", "predictive_sd_deg"] {
            h.extend(self.joints.iter().map(|name| format!("{prefix}_{name}")));
        }
        h
    }

    /// Fills `record` with the row of `report`.
    ///
    /// # Panics
    /// If `origin.cell` is given exactly when the columns have no `cell` column.
    pub fn record(&self, origin: RowOrigin<'_>, report: &FrameReport, record: &mut Vec<String>) {
        assert_eq!(origin.cell.is_some(), self.cell, "a cell id exactly when the report has a cell column");
        let opt = |v: Option<f64>| v.map_or(String::new(), |x| format!("{x:.6}"));
        record.clear();
        record.extend(origin.cell.map(str::to_string));
        record.extend([
            origin.run.to_string(),
            origin.frame.to_string(),
            format!("{:.6}", origin.time_s),
            report.cycle.to_string(),
            report.phase.to_string(),
            opt(report.statistic),
            format!("{:.6}", report.threshold),
            u8::from(report.alarm).to_string(),
            u8::from(report.degraded.is_some()).to_string(),
            report.degraded.as_ref().map_or("", |d| d.tag()).to_string(),
            report.top_joint().map_or("", |t| self.joints[t].as_str()).to_string(),
            report.camera_shift.0.to_string(),
            report.camera_shift.1.to_string(),
            u8::from(report.vision_lost).to_string(),
        ]);
        if self.image {
            record.extend([opt(report.image_statistic), opt(report.image_threshold)]);
        }
        for values in [&report.residual, &report.estimate, &report.predictive_mean, &report.predictive_sd] {
            match values {
                Some(v) => record.extend(v.iter().map(|x| format!("{:.6}", x.to_degrees()))),
                None => record.extend(std::iter::repeat_n(String::new(), self.joints.len())),
            }
        }
    }
}

/// Writes report rows to a CSV, flushing each: a row is on disk as soon as its frame is
/// decided.
pub struct ReportWriter<W: Write> {
    out: csv::Writer<W>,
    record: Vec<String>,
}

impl<W: Write> ReportWriter<W> {
    /// A writer on `out`; `header` writes the header row first (not when appending to a
    /// file that has it).
    ///
    /// # Errors
    /// Writing the header.
    pub fn new(out: W, columns: &ReportColumns, header: bool) -> std::io::Result<Self> {
        let mut out = csv::WriterBuilder::new().flexible(true).from_writer(out);
        if header {
            out.write_record(columns.header())?;
            out.flush()?;
        }
        Ok(Self { out, record: Vec::new() })
    }

    /// Writes and flushes the row of `report`.
    ///
    /// # Errors
    /// Writing.
    pub fn write(
        &mut self,
        columns: &ReportColumns,
        origin: RowOrigin<'_>,
        report: &FrameReport,
    ) -> std::io::Result<()> {
        let mut record = std::mem::take(&mut self.record);
        columns.record(origin, report, &mut record);
        let written = self.out.write_record(&record);
        self.record = record;
        written?;
        self.out.flush()
    }
}
