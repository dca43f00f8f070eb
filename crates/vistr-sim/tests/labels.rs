//! SAM-Track's labelled masks (`masks.labels = "palette"`): the robot read by the manifest's
//! object ids is the binary simulation's mask, the workpiece shows only when the ids are
//! ignored, and a tracker that lost the robot leaves the workpiece.

use vistr_data::{CacheLocation, Dataset, OpenOptions, decode_mask_png};
use vistr_sim::{
    FaultSpec, LossMode, MaskLabels, Preset, RunSpec, SimConfig, Simulator, Split, render, simulate, workpiece,
};

fn config(labels: MaskLabels) -> SimConfig {
    let mut cfg = SimConfig::preset(Preset::Small);
    cfg.masks.labels = labels;
    cfg.runs = vec![
        RunSpec::nominal("nominal-00", 1, Split::Fit),
        RunSpec::nominal("lost", 1, Split::Holdout).with_fault(FaultSpec::TrackerLoss {
            onset_s: 1.0,
            duration_s: 0.5,
            mode: LossMode::Empty,
        }),
    ];
    cfg
}

#[test]
fn palette_masks_read_by_ids_are_the_binary_masks() {
    let tmp = tempfile::tempdir().unwrap();
    let (binary, palette) = (tmp.path().join("binary"), tmp.path().join("palette"));
    simulate(config(MaskLabels::Binary), 7, &binary, |_| {}).unwrap();
    simulate(config(MaskLabels::Palette), 7, &palette, |_| {}).unwrap();
    let off = OpenOptions { cache: CacheLocation::Off };
    let (binary, palette) = (Dataset::load(&binary, &off).unwrap(), Dataset::load(&palette, &off).unwrap());
    assert_eq!(binary.info().object_ids, None);
    assert_eq!(palette.info().object_ids.as_ref().map(|ids| ids.as_slice().to_vec()), Some(vec![1, 3]));
    let (h, w) = (palette.info().height, palette.info().width);
    let sim = Simulator::new(config(MaskLabels::Palette)).unwrap();
    let whole = render(&[workpiece(sim.config().job.pick_m)], sim.camera()).count_ones();
    assert!(whole > 10, "the workpiece is in view: {whole} px");

    let (mut hidden, mut seen, mut lost) = (0, 0, 0);
    for (run_b, run_p) in binary.runs().iter().zip(palette.runs()) {
        assert_eq!(run_b.reported(), run_p.reported());
        let fault = run_p.info().fault().cloned();
        for (k, (mb, mp)) in run_b.masks().zip(run_p.masks()).enumerate() {
            let (mb, mp) = (mb.unwrap(), mp.unwrap());
            assert_eq!(mb, mp, "run {} frame {k}: the robot by its ids is the binary mask", run_p.id());
            // Ignoring the ids adds the workpiece, which the arm sometimes hides.
            let file = &run_p.mask_files()[k].path;
            let all = decode_mask_png(file, &std::fs::read(file).unwrap(), h, w).unwrap();
            let extra = all.count_ones() - mp.count_ones();
            assert!(extra <= whole, "run {} frame {k}", run_p.id());
            seen += usize::from(extra == whole);
            hidden += usize::from(extra < whole);
            if fault.as_ref().is_some_and(|f| f.contains(k)) {
                assert_eq!(mp.count_ones(), 0, "the tracker lost the robot");
                lost += 1;
            }
        }
    }
    assert!(lost > 0);
    // Most of the time it is in full view; at the pick the gripper covers it.
    assert!(seen > hidden && hidden > 0, "seen {seen}, partly hidden {hidden}");
}
