//! Which labels of a labelled mask are the robot: the manifest's optional `object_ids`.
//!
//! A segmentation tool such as SAM-Track writes one label per object (the palette index of an
//! indexed PNG, or the gray level of a grayscale one): robot, workpiece, gripper. With object
//! ids set, a pixel is the robot's when its label is one of them; without, any non-zero pixel
//! is (the format's rule).

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// The labels that are the robot: sorted, distinct, non-empty, each in `1..=65535` (0 is the
/// background; 16 bits is the deepest a PNG sample goes).
///
/// ```
/// use vistr_data::ObjectIds;
///
/// let ids: ObjectIds = "3,1".parse().unwrap();
/// assert_eq!(ids.as_slice(), &[1, 3]);
/// assert!(ids.contains(3) && !ids.contains(2));
/// assert_eq!(ids.to_string(), "1,3");
/// assert!("0,1".parse::<ObjectIds>().is_err());
/// ```
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(try_from = "Vec<u16>", into = "Vec<u16>")]
pub struct ObjectIds(Vec<u16>);

/// Why a list of object ids was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum ObjectIdsError {
    /// No id at all.
    #[error("no object id given: list the robot's labels, such as 1,3")]
    Empty,
    /// An entry that is not a non-negative integer.
    #[error("`{0}` is not an object id (a whole number from 1 to 65535)")]
    NotANumber(String),
    /// Label 0, the background.
    #[error("object id 0 is the background, not an object")]
    Background,
    /// An id past the deepest PNG sample.
    #[error("object id {0} is larger than 65535, the largest label a 16-bit PNG holds")]
    TooLarge(u64),
}

impl ObjectIds {
    /// The ids, sorted and made distinct.
    ///
    /// # Errors
    /// An empty list, or an id of 0 or above 65535.
    pub fn new(ids: impl IntoIterator<Item = u64>) -> Result<Self, ObjectIdsError> {
        let mut out = Vec::new();
        for id in ids {
            match id {
                0 => return Err(ObjectIdsError::Background),
                1..=65535 => out.push(id as u16),
                _ => return Err(ObjectIdsError::TooLarge(id)),
            }
        }
        if out.is_empty() {
            return Err(ObjectIdsError::Empty);
        }
        out.sort_unstable();
        out.dedup();
        Ok(Self(out))
    }

    /// The ids, ascending.
    pub fn as_slice(&self) -> &[u16] {
        &self.0
    }

    /// The largest id.
    pub fn max(&self) -> u16 {
        *self.0.last().expect("object ids are never empty")
    }

    /// Whether `label` is one of the ids.
    pub fn contains(&self, label: u16) -> bool {
        self.0.binary_search(&label).is_ok()
    }
}

impl FromStr for ObjectIds {
    type Err = ObjectIdsError;

    /// Comma-separated ids, spaces allowed: `1,3` or `1, 3`.
    fn from_str(text: &str) -> Result<Self, ObjectIdsError> {
        let mut ids = Vec::new();
        for part in text.split(',').map(str::trim) {
            if part.is_empty() && text.trim().is_empty() {
                return Err(ObjectIdsError::Empty);
            }
            ids.push(part.parse::<u64>().map_err(|_| ObjectIdsError::NotANumber(part.to_string()))?);
        }
        Self::new(ids)
    }
}

impl fmt::Display for ObjectIds {
    /// The ids as `FromStr` reads them: `1,3`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (k, id) in self.0.iter().enumerate() {
            if k > 0 {
                f.write_str(",")?;
            }
            write!(f, "{id}")?;
        }
        Ok(())
    }
}

impl TryFrom<Vec<u16>> for ObjectIds {
    type Error = ObjectIdsError;

    fn try_from(ids: Vec<u16>) -> Result<Self, ObjectIdsError> {
        Self::new(ids.into_iter().map(u64::from))
    }
}

impl From<ObjectIds> for Vec<u16> {
    fn from(ids: ObjectIds) -> Self {
        ids.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parsing_sorts_dedupes_and_names_what_is_wrong() {
        assert_eq!("3, 1,3".parse::<ObjectIds>().unwrap().as_slice(), &[1, 3]);
        assert_eq!("".parse::<ObjectIds>(), Err(ObjectIdsError::Empty));
        assert_eq!("1,,3".parse::<ObjectIds>(), Err(ObjectIdsError::NotANumber(String::new())));
        assert_eq!("1,x".parse::<ObjectIds>(), Err(ObjectIdsError::NotANumber("x".into())));
        assert_eq!("-1".parse::<ObjectIds>(), Err(ObjectIdsError::NotANumber("-1".into())));
        assert_eq!("0".parse::<ObjectIds>(), Err(ObjectIdsError::Background));
        assert_eq!("65536".parse::<ObjectIds>(), Err(ObjectIdsError::TooLarge(65536)));
        assert_eq!(
            "1,x".parse::<ObjectIds>().unwrap_err().to_string(),
            "`x` is not an object id (a whole number from 1 to 65535)"
        );
        let ids: ObjectIds = "65535,2".parse().unwrap();
        assert_eq!((ids.max(), ids.to_string()), (65535, "2,65535".to_string()));
    }
}
