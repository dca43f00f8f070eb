//! End to end: the written dataset is valid, deterministic, and its attacks are what they
//! claim to be.

use std::collections::BTreeMap;
use std::path::Path;

use vistr_data::{CacheLocation, Dataset, OpenOptions, RunKind};
use vistr_sim::{AttackSpec, InjectionProfile, Preset, RunKindSpec, RunSpec, SimConfig, Simulator, Split, simulate};

fn test_config() -> SimConfig {
    let mut cfg = SimConfig::preset(Preset::Small);
    let nominal = RunSpec::nominal;
    let attack = RunSpec::attack;
    cfg.runs = vec![
        nominal("nominal-00", 1, Split::Fit),
        nominal("nominal-01", 1, Split::Fit),
        nominal("holdout-0", 2, Split::Holdout),
        attack("replay-5cm-r1", 3, AttackSpec::Replay { severity_cm: 5.0, ramp: false, onset_cycle: 1 }),
        attack(
            "injection-step-r1",
            2,
            AttackSpec::Injection {
                joints: vec![1],
                magnitude_deg: 0.5,
                profile: InjectionProfile::Step,
                onset_cycle: 1,
            },
        ),
        attack("stealthy-1cm-r1", 3, AttackSpec::Replay { severity_cm: 1.0, ramp: true, onset_cycle: 1 }),
    ];
    cfg
}

fn run_with_threads(threads: usize, seed: u64, out: &Path) {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    let mut calls = 0;
    let summary = pool.install(|| simulate(test_config(), seed, out, |_| calls += 1)).unwrap();
    assert!(calls > 0 && summary.frames > 1500, "{summary:?}");
}

fn read_tree(root: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else {
                out.insert(path.strip_prefix(root).unwrap().display().to_string(), std::fs::read(&path).unwrap());
            }
        }
    }
    out
}

#[test]
fn same_seed_gives_identical_bytes_whatever_the_thread_count() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b, c) = (tmp.path().join("a"), tmp.path().join("b"), tmp.path().join("c"));
    run_with_threads(1, 42, &a);
    run_with_threads(3, 42, &b);
    run_with_threads(2, 43, &c);
    let (ta, tb, tc) = (read_tree(&a), read_tree(&b), read_tree(&c));
    assert!(ta.len() > 1500);
    assert!(ta == tb, "same seed, different bytes");
    assert!(ta != tc, "a different seed must change the data");

    // The dataset passes the reader's validation (what `vistr check` runs).
    let ds = Dataset::load(&a, &OpenOptions { cache: CacheLocation::Off }).unwrap();
    assert_eq!(ds.runs().len(), 6);
    assert_eq!(ds.info().joints, ["s", "l", "u", "r", "b", "t"]);
    assert_eq!(ds.info().cycle_length, 150);
    for run in ds.runs() {
        for mask in run.masks() {
            mask.unwrap();
        }
        let expected = 150 * run.info().cycles;
        assert!(run.len().abs_diff(expected) <= 4 * run.info().cycles, "{}: {} frames", run.id(), run.len());
    }
    let attack = ds.run("stealthy-1cm-r1").unwrap().info().attack().unwrap();
    assert_eq!(attack.extra["profile"], "ramp");
    assert_eq!(attack.severity_cm, Some(1.0));
    assert!(matches!(ds.run("holdout-0").unwrap().info().kind, RunKind::Nominal { split: vistr_data::Split::Holdout }));
}

#[test]
fn replay_reports_the_clean_cycle_while_the_arm_goes_lower() {
    let cfg = test_config();
    let sim = Simulator::new(cfg.clone()).unwrap();
    let run = 3;
    let trace = sim.trace(run, 5).unwrap();
    let onset = trace.onset_frame.unwrap();
    assert_eq!(onset, trace.cycle_start_frames[1]);
    // Every attacked frame reports exactly a frame of the clean cycle.
    for k in 0..trace.len() {
        match trace.replayed_from[k] {
            Some(src) => {
                assert!(k >= onset && src < onset, "frame {k} replays {src}");
                // Bit-for-bit the same numbers: the attacker replays recorded samples.
                let bits = |t: usize| trace.reported.frame(t).iter().map(|a| a.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(k), bits(src));
            }
            None => assert!(k < onset),
        }
    }
    // Before the onset the report is the truth up to encoder noise: white noise of 0.002 deg
    // and a timestamp offset of 1 ms (sd) times the joint's speed.
    for k in 1..onset {
        for j in 0..6 {
            let speed = (trace.truth.frame(k + 1)[j] - trace.truth.frame(k - 1)[j]).abs() * cfg.fps / 2.0;
            let bound = 5e-3 * speed + 5.0 * 0.002f64.to_radians();
            assert!((trace.reported.frame(k)[j] - trace.truth.frame(k)[j]).abs() < bound, "frame {k} joint {j}");
        }
    }
    // At the attacked picks the arm sits at the lowered pose while the report shows the taught one.
    let lowered = cfg.job.key_poses(sim.body().robot(), 0.05, 0.05).unwrap();
    let nominal = sim.key_poses();
    let expected: Vec<f64> = (0..6).map(|j| lowered.pick.1[j] - nominal.pick.1[j]).collect();
    assert!(expected.iter().map(|d| d.abs()).fold(0.0, f64::max) > 2f64.to_radians(), "{expected:?}");
    for c in 1..3 {
        let (first, last) =
            (trace.cycle_start_frames[c], trace.cycle_start_frames.get(c + 1).copied().unwrap_or(trace.len()));
        let dist = |k: usize| (0..6).map(|j| (trace.truth.frame(k)[j] - lowered.pick.1[j]).powi(2)).sum::<f64>();
        let k = (first..last).min_by(|&a, &b| dist(a).total_cmp(&dist(b))).unwrap();
        for (j, want) in expected.iter().enumerate() {
            let got = trace.truth.frame(k)[j] - trace.reported.frame(k)[j];
            assert!((got - want).abs() < 3e-4, "cycle {c} frame {k} joint {j}: {got} vs {want}");
        }
        // And the camera sees it.
        let seen = sim.render_clean(trace.truth.frame(k), trace.grip[k]);
        let claimed = sim.render_clean(trace.reported.frame(k), trace.grip[k]);
        assert!(seen.count_differing(&claimed) > 30);
    }
}

#[test]
fn injection_adds_the_signal_to_the_report_only() {
    let sim = Simulator::new(test_config()).unwrap();
    let trace = sim.trace(4, 9).unwrap();
    let onset = trace.onset_frame.unwrap();
    let mean_diff = |j: usize, range: std::ops::Range<usize>| {
        let n = range.len() as f64;
        range.map(|k| trace.reported.frame(k)[j] - trace.truth.frame(k)[j]).sum::<f64>() / n
    };
    assert!(mean_diff(1, 0..onset).abs() < 1e-4);
    assert!((mean_diff(1, onset..trace.len()) - 0.5f64.to_radians()).abs() < 1e-4);
    for j in [0, 2, 3, 4, 5] {
        assert!(mean_diff(j, onset..trace.len()).abs() < 1e-4, "joint {j}");
    }
    // The physical motion is nominal: it matches the nominal run's key poses at the pick.
    let pick = sim.key_poses().pick.1;
    let closest = (onset..trace.len())
        .map(|k| (0..6).map(|j| (trace.truth.frame(k)[j] - pick[j]).powi(2)).sum::<f64>().sqrt())
        .fold(f64::INFINITY, f64::min);
    assert!(closest < 1e-4, "{closest}");
}

#[test]
fn stealthy_ramp_grows_over_the_attacked_cycles() {
    let cfg = test_config();
    let sim = Simulator::new(cfg.clone()).unwrap();
    let a = AttackSpec::Replay { severity_cm: 1.0, ramp: true, onset_cycle: 1 };
    // Run of 3 cycles: 2 attacked cycles, 4 displaced poses at 1/4, 2/4, 3/4 and 4/4 cm.
    assert_eq!(a.drops_m(0, 3), (0.0, 0.0));
    assert_eq!(a.drops_m(1, 3), (0.0025, 0.005));
    assert_eq!(a.drops_m(2, 3), (0.0075, 0.01));
    let trace = sim.trace(5, 1).unwrap();
    let robot = sim.body().robot();
    let depth = |c: usize| {
        let (first, last) =
            (trace.cycle_start_frames[c], trace.cycle_start_frames.get(c + 1).copied().unwrap_or(trace.len()));
        (first..last)
            .map(|k| robot.tcp(trace.truth.frame(k).try_into().unwrap()).translation.z)
            .fold(f64::INFINITY, f64::min)
    };
    let pick_z = cfg.job.pick_m[2];
    assert!((depth(0) - pick_z).abs() < 1e-4);
    // The lowest point of a cycle is its pick (the place is 2 cm higher).
    assert!((depth(1) - (pick_z - 0.0025)).abs() < 1e-4, "{}", depth(1));
    assert!((depth(2) - (pick_z - 0.0075)).abs() < 1e-4, "{}", depth(2));
}

#[test]
fn preview_shows_both_rows_and_the_attack() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("sheet.png");
    let columns = vistr_sim::preview(SimConfig::preset(Preset::Small), &path).unwrap();
    assert_eq!(columns.len(), vistr_sim::PREVIEW_PHASES.len());
    // The attack shows at the pick and place dwells, not at home.
    let at = |p: vistr_sim::Phase| columns.iter().find(|c| c.phase == p).unwrap().differing_pixels;
    assert_eq!(at(vistr_sim::Phase::HomeHold), 0);
    assert!(at(vistr_sim::Phase::DwellPick) > 20 && at(vistr_sim::Phase::DwellPlace) > 20);
    let img = image::open(&path).unwrap();
    assert_eq!((img.width(), img.height()), (8 * 160 + 9 * 4, 2 * 120 + 3 * 4));
}

#[test]
fn bad_settings_and_a_camera_too_close_are_reported() {
    let mut cfg = test_config();
    cfg.runs[3].kind = RunKindSpec::Attack(AttackSpec::Replay { severity_cm: 1.0, ramp: false, onset_cycle: 0 });
    let err = Simulator::new(cfg).unwrap_err();
    assert_eq!(
        err.to_string(),
        "invalid simulator setting `runs[3].attack`: onset_cycle must be in [1, 2] (a clean cycle first), got 0"
    );

    let mut cfg = test_config();
    cfg.runs.truncate(1);
    cfg.camera.intrinsics.fx *= 3.0;
    cfg.camera.intrinsics.fy *= 3.0;
    let tmp = tempfile::tempdir().unwrap();
    let err = simulate(cfg, 1, &tmp.path().join("x"), |_| {}).unwrap_err();
    assert!(matches!(err, vistr_sim::SimError::OutOfView { .. }), "{err}");
    // Nothing half-written is left where the dataset would be.
    assert!(!tmp.path().join("x").exists());
}
