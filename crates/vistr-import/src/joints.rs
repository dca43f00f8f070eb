//! Which joints a recording's readings hold, and in what order the dataset stores them.
//!
//! A controller names its joints (`sensor_msgs/JointState.name`, a CSV's header), and the
//! order of those names is not a contract: drivers publish in whatever order their hardware
//! interface lists them. So joints are matched by name, never by position. By default the
//! dataset takes every joint of the first reading, in that reading's order; `--joints`
//! picks some (the rest are ignored) and fixes their order, and `--rename-joint` maps a
//! recording's name onto the dataset's.

use std::collections::HashMap;

/// The dataset's joints and the names they carry in the recording.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct JointSelection {
    /// The dataset's joint names in column order; empty: every joint of the first reading.
    pub joints: Vec<String>,
    /// Recording name -> dataset name.
    pub renames: Vec<(String, String)>,
}

impl JointSelection {
    /// Parses `FROM=TO` (one `--rename-joint`).
    ///
    /// # Errors
    /// A text without exactly one `=` or with an empty side.
    pub fn parse_rename(text: &str) -> Result<(String, String), String> {
        match text.split_once('=') {
            Some((from, to)) if !from.is_empty() && !to.is_empty() && !to.contains('=') => {
                Ok((from.to_string(), to.to_string()))
            }
            _ => Err(format!("`{text}`: a joint rename is FROM=TO, the recording's name then the dataset's")),
        }
    }

    /// Resolves the selection against the names of the first reading.
    ///
    /// # Errors
    /// A chosen joint the reading does not have (naming the joints it has), two recording
    /// names mapped to one dataset name, or a rename of a name the reading does not have.
    pub fn resolve(&self, first_names: &[String]) -> Result<JointMap, String> {
        let rename: HashMap<&str, &str> = self.renames.iter().map(|(f, t)| (f.as_str(), t.as_str())).collect();
        for (from, _) in &self.renames {
            if !first_names.contains(from) {
                return Err(format!(
                    "--rename-joint {from}=...: the readings have no joint `{from}` (they have {})",
                    list(first_names)
                ));
            }
        }
        let dataset_name = |name: &str| rename.get(name).copied().unwrap_or(name).to_string();
        let available: Vec<String> = first_names.iter().map(|n| dataset_name(n)).collect();
        let mut seen = HashMap::new();
        for (recorded, name) in first_names.iter().zip(&available) {
            if let Some(other) = seen.insert(name.clone(), recorded.clone()) {
                return Err(format!(
                    "joints `{other}` and `{recorded}` both become `{name}`: each dataset joint needs one source"
                ));
            }
        }
        let joints = if self.joints.is_empty() { available.clone() } else { self.joints.clone() };
        for joint in &joints {
            if !available.contains(joint) {
                return Err(format!(
                    "joint `{joint}` is not in the readings (they have {}); rename one with --rename-joint FROM={joint}",
                    list(&available)
                ));
            }
        }
        let recorded: Vec<String> = joints
            .iter()
            .map(|joint| first_names[available.iter().position(|a| a == joint).expect("checked above")].clone())
            .collect();
        Ok(JointMap { joints, recorded })
    }
}

/// A resolved selection: for each dataset joint, the recording's name of it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct JointMap {
    joints: Vec<String>,
    recorded: Vec<String>,
}

/// What a reading gives the dataset.
#[derive(Debug, Clone, PartialEq)]
pub enum Picked {
    /// The positions in the dataset's order.
    Positions(Vec<f64>),
    /// The reading holds none of the chosen joints (a gripper or another group publishing
    /// on the same topic): it is skipped.
    Unrelated,
}

impl JointMap {
    /// The dataset's joint names.
    pub fn joints(&self) -> &[String] {
        &self.joints
    }

    /// The dataset's positions from one reading's names and positions.
    ///
    /// # Errors
    /// Names and positions of different lengths, a name given twice, or a reading that has
    /// some of the chosen joints but not all.
    pub fn pick(&self, names: &[String], positions: &[f64]) -> Result<Picked, String> {
        if names.len() != positions.len() {
            return Err(format!("{} joint names but {} positions", names.len(), positions.len()));
        }
        let mut picked = Vec::with_capacity(self.recorded.len());
        let mut missing = Vec::new();
        for name in &self.recorded {
            let mut at = names.iter().enumerate().filter(|(_, n)| *n == name);
            match (at.next(), at.next()) {
                (Some((k, _)), None) => picked.push(positions[k]),
                (Some(_), Some(_)) => return Err(format!("joint `{name}` is named twice")),
                (None, _) => missing.push(name.clone()),
            }
        }
        if missing.len() == self.recorded.len() {
            return Ok(Picked::Unrelated);
        }
        if !missing.is_empty() {
            return Err(format!("no position for joint(s) {} (the reading has {})", list(&missing), list(names)));
        }
        if let Some((name, value)) = self.recorded.iter().zip(&picked).find(|(_, v)| !v.is_finite()) {
            return Err(format!("joint `{name}` is {value}"));
        }
        Ok(Picked::Positions(picked))
    }
}

fn list(names: &[String]) -> String {
    if names.is_empty() {
        return "none".into();
    }
    names.iter().map(|n| format!("`{n}`")).collect::<Vec<_>>().join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(text: &str) -> Vec<String> {
        text.split(',').map(str::to_string).collect()
    }

    #[test]
    fn joints_are_matched_by_name_not_position() {
        let selection = JointSelection { joints: names("s,l,u"), renames: vec![] };
        let map = selection.resolve(&names("u,s,l,gripper")).unwrap();
        assert_eq!(
            map.pick(&names("l,u,s,gripper"), &[2.0, 3.0, 1.0, 9.0]).unwrap(),
            Picked::Positions(vec![1.0, 2.0, 3.0])
        );
    }

    #[test]
    fn the_default_is_every_joint_of_the_first_reading_in_its_order() {
        let map = JointSelection::default().resolve(&names("b,a")).unwrap();
        assert_eq!(map.joints(), names("b,a"));
        assert_eq!(map.pick(&names("a,b"), &[1.0, 2.0]).unwrap(), Picked::Positions(vec![2.0, 1.0]));
    }

    #[test]
    fn renamed_joints_map_onto_the_datasets_names() {
        let selection = JointSelection {
            joints: names("s,l"),
            renames: vec![("joint_1".into(), "s".into()), ("joint_2".into(), "l".into())],
        };
        let map = selection.resolve(&names("joint_1,joint_2")).unwrap();
        assert_eq!(map.pick(&names("joint_2,joint_1"), &[5.0, 4.0]).unwrap(), Picked::Positions(vec![4.0, 5.0]));
    }

    #[test]
    fn missing_extra_and_doubled_joints_are_refused() {
        let selection = JointSelection { joints: names("s,l"), renames: vec![] };
        let error = selection.resolve(&names("joint_1,joint_2")).unwrap_err();
        assert!(error.contains("`s` is not in the readings") && error.contains("`joint_1`"), "{error}");
        let map = selection.resolve(&names("s,l")).unwrap();
        assert!(map.pick(&names("s"), &[1.0]).unwrap_err().contains("no position for joint(s) `l`"));
        assert!(map.pick(&names("s,s,l"), &[1.0, 1.0, 2.0]).unwrap_err().contains("named twice"));
        assert!(map.pick(&names("s,l"), &[1.0]).unwrap_err().contains("2 joint names but 1 positions"));
        assert!(map.pick(&names("s,l"), &[1.0, f64::NAN]).unwrap_err().contains("`l` is NaN"));
        assert_eq!(map.pick(&names("finger"), &[0.1]).unwrap(), Picked::Unrelated);
        let twice = JointSelection { joints: vec![], renames: vec![("a".into(), "b".into())] };
        assert!(twice.resolve(&names("a,b")).unwrap_err().contains("both become `b`"));
        assert!(JointSelection::parse_rename("a").is_err());
        assert_eq!(JointSelection::parse_rename("a=b").unwrap(), ("a".into(), "b".into()));
    }
}
