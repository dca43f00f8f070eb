//! Mask morphology and the temporal median against scipy.ndimage
//! (`fixtures/morphology/make_golden.py`).

use serde_json::Value;
use vistr_data::{Mask, temporal_median};

const GOLDEN: &str = include_str!("../../../fixtures/morphology/golden.json");

fn mask(rows: &Value) -> Mask {
    let rows: Vec<&str> = rows.as_array().expect("rows").iter().map(|r| r.as_str().expect("a row string")).collect();
    Mask::from_fn(rows.len(), rows[0].len(), |r, c| rows[r].as_bytes()[c] == b'1')
}

#[test]
fn erosion_dilation_opening_and_closing_match_scipy() {
    let golden: Value = serde_json::from_str(GOLDEN).expect("golden.json parses");
    for (k, case) in golden["morphology"].as_array().expect("cases").iter().enumerate() {
        let input = mask(&case["mask"]);
        assert_eq!(input.eroded(), mask(&case["eroded"]), "case {k}: erosion");
        assert_eq!(input.dilated(), mask(&case["dilated"]), "case {k}: dilation");
        assert_eq!(input.opened(), mask(&case["opened"]), "case {k}: opening");
        assert_eq!(input.closed(), mask(&case["closed"]), "case {k}: closing");
        assert_ne!(input.opened(), input, "case {k} exercises the opening");
    }
}

#[test]
fn the_temporal_median_matches_numpy() {
    let golden: Value = serde_json::from_str(GOLDEN).expect("golden.json parses");
    let frames: Vec<Mask> = golden["median"]["frames"].as_array().expect("frames").iter().map(mask).collect();
    let refs: Vec<&Mask> = frames.iter().collect();
    assert_eq!(temporal_median(&refs), mask(&golden["median"]["median"]));
}
