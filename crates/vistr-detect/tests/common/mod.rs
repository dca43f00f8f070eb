//! Shared by the integration tests.

use vistr_detect::ModelInfo;

/// A three-joint synthetic cell with masks of `height` x `width`, at 30 fps.
pub fn synthetic_cell(height: usize, width: usize) -> ModelInfo {
    ModelInfo { robot: "synthetic".into(), joints: vec!["a".into(), "b".into(), "c".into()], fps: 30.0, height, width }
}
