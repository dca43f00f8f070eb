//! The controller's readings at their own rate, and their value at a camera frame's time.
//!
//! An encoder is sampled at 50-1000 Hz on its own clock; a camera at 30 fps on another. A
//! frame's reported angles are the readings linearly interpolated to the frame's timestamp,
//! but only between two readings that are each within the maximum skew of it: a frame in a
//! logger's gap, or before the first or after the last reading, has no reported angles and is
//! left out of the run and reported, never extrapolated or held. (Interpolating across a
//! gap would invent a motion the controller never reported, which is what the detector is
//! there to catch.)

/// Timestamped readings in the dataset's joint order, radians.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Readings {
    joints: usize,
    times_ns: Vec<i64>,
    positions: Vec<f64>,
}

/// Why a frame has no reported angles.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Unpaired {
    /// Before the first reading (or no reading within the skew before it).
    BeforeFirst,
    /// After the last reading (or no reading within the skew after it).
    AfterLast,
    /// The nearest readings on either side are `before_ns` and `after_ns` away, one of them
    /// more than the skew.
    Gap {
        /// Nanoseconds from the reading before to the frame.
        before_ns: i64,
        /// Nanoseconds from the frame to the reading after.
        after_ns: i64,
    },
}

impl std::fmt::Display for Unpaired {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::BeforeFirst => write!(f, "before the first joint reading"),
            Self::AfterLast => write!(f, "after the last joint reading"),
            Self::Gap { before_ns, after_ns } => write!(
                f,
                "in a gap of the joint readings (the nearest are {:.1} ms before and {:.1} ms after)",
                *before_ns as f64 / 1e6,
                *after_ns as f64 / 1e6
            ),
        }
    }
}

impl Readings {
    /// An empty series of `joints` joints.
    pub fn new(joints: usize) -> Self {
        Self { joints, times_ns: Vec::new(), positions: Vec::new() }
    }

    /// Adds a reading; any order, sorted by [`Readings::finish`].
    ///
    /// # Panics
    /// If `positions` is not one value per joint.
    pub fn push(&mut self, time_ns: i64, positions: &[f64]) {
        assert_eq!(positions.len(), self.joints, "one position per joint");
        self.times_ns.push(time_ns);
        self.positions.extend_from_slice(positions);
    }

    /// Sorts the readings by time. Readings of the same timestamp must agree (a message
    /// recorded twice); the first is kept.
    ///
    /// # Errors
    /// Two readings of one timestamp with different positions, naming the time.
    pub fn finish(mut self) -> Result<Self, String> {
        let mut order: Vec<usize> = (0..self.times_ns.len()).collect();
        order.sort_by_key(|&k| self.times_ns[k]);
        let joints = self.joints;
        let mut times = Vec::with_capacity(order.len());
        let mut positions = Vec::with_capacity(self.positions.len());
        for k in order {
            let row = &self.positions[k * joints..(k + 1) * joints];
            if times.last() == Some(&self.times_ns[k]) {
                let kept = &positions[positions.len() - joints..];
                if kept != row {
                    return Err(format!(
                        "two joint readings stamped {:.9} s differ ({kept:?} and {row:?})",
                        self.times_ns[k] as f64 / 1e9
                    ));
                }
                continue;
            }
            times.push(self.times_ns[k]);
            positions.extend_from_slice(row);
        }
        self.times_ns = times;
        self.positions = positions;
        Ok(self)
    }

    /// How many readings there are.
    pub fn len(&self) -> usize {
        self.times_ns.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.times_ns.is_empty()
    }

    /// The first and last reading's times.
    pub fn span_ns(&self) -> Option<(i64, i64)> {
        Some((*self.times_ns.first()?, *self.times_ns.last()?))
    }

    /// The angles at `time_ns`: linear between the two readings around it when both are
    /// within `max_skew_ns` of it (or a reading exactly at it).
    ///
    /// # Errors
    /// Why there is no value: see [`Unpaired`].
    pub fn at(&self, time_ns: i64, max_skew_ns: i64) -> Result<Vec<f64>, Unpaired> {
        let j = self.joints;
        // The first reading after `time_ns`.
        let after = self.times_ns.partition_point(|&t| t <= time_ns);
        if after > 0 && self.times_ns[after - 1] == time_ns {
            return Ok(self.positions[(after - 1) * j..after * j].to_vec());
        }
        if after == 0 {
            return Err(Unpaired::BeforeFirst);
        }
        if after == self.times_ns.len() {
            return Err(Unpaired::AfterLast);
        }
        let (t0, t1) = (self.times_ns[after - 1], self.times_ns[after]);
        let (before_ns, after_ns) = (time_ns - t0, t1 - time_ns);
        if before_ns > max_skew_ns || after_ns > max_skew_ns {
            return Err(Unpaired::Gap { before_ns, after_ns });
        }
        let w = before_ns as f64 / (t1 - t0) as f64;
        let (p0, p1) = (&self.positions[(after - 1) * j..after * j], &self.positions[after * j..(after + 1) * j]);
        Ok(p0.iter().zip(p1).map(|(a, b)| a + w * (b - a)).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: i64 = 1_000_000;

    fn series(samples: &[(i64, f64)]) -> Readings {
        let mut readings = Readings::new(1);
        for &(t, v) in samples.iter().rev() {
            readings.push(t, &[v]);
        }
        readings.finish().unwrap()
    }

    #[test]
    fn a_frame_between_two_near_readings_is_interpolated_linearly() {
        let readings = series(&[(0, 0.0), (4 * MS, 1.0), (8 * MS, 3.0)]);
        assert_eq!(readings.at(MS, 5 * MS).unwrap(), vec![0.25]);
        assert_eq!(readings.at(6 * MS, 5 * MS).unwrap(), vec![2.0]);
        assert_eq!(readings.at(4 * MS, 0).unwrap(), vec![1.0], "a reading exactly at the frame needs no skew");
        assert_eq!(readings.at(8 * MS, 0).unwrap(), vec![3.0], "the last reading itself");
    }

    #[test]
    fn frames_outside_the_readings_or_in_a_gap_have_no_angles() {
        let readings = series(&[(0, 0.0), (4 * MS, 1.0), (100 * MS, 2.0)]);
        assert_eq!(readings.at(-1, 5 * MS), Err(Unpaired::BeforeFirst));
        assert_eq!(readings.at(101 * MS, 5 * MS), Err(Unpaired::AfterLast));
        assert_eq!(readings.at(10 * MS, 20 * MS), Err(Unpaired::Gap { before_ns: 6 * MS, after_ns: 90 * MS }));
        let text = Unpaired::Gap { before_ns: 6 * MS, after_ns: 90 * MS }.to_string();
        assert!(text.contains("6.0 ms before and 90.0 ms after"), "{text}");
    }

    #[test]
    fn a_reading_recorded_twice_is_kept_once_and_conflicting_twins_are_refused() {
        let readings = series(&[(0, 0.0), (0, 0.0), (4 * MS, 1.0)]);
        assert_eq!(readings.len(), 2);
        let mut conflicting = Readings::new(1);
        conflicting.push(0, &[0.0]);
        conflicting.push(0, &[1.0]);
        assert!(conflicting.finish().unwrap_err().contains("stamped 0.000000000 s differ"));
    }
}
