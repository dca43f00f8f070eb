//! The tracker-noise model: its boundary against the definition, its rates against the settings.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use vistr_data::Mask;
use vistr_sim::{MaskNoiseConfig, boundary};

fn blob(h: usize, w: usize) -> Mask {
    Mask::from_fn(h, w, |r, c| {
        let (y, x) = (r as f64 - h as f64 / 2.0, c as f64 - w as f64 / 2.5);
        x * x / 900.0 + y * y / 400.0 < 1.0 || (r > 5 && r < 9 && c > 120)
    })
}

#[test]
fn boundary_matches_its_definition() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for (h, w) in [(60, 130), (40, 64), (33, 200)] {
        let random = Mask::from_fn(h, w, |_, _| rng.random_bool(0.3));
        for m in [blob(h, w), random] {
            let b = boundary(&m);
            let at = |r: isize, c: isize| {
                r >= 0 && c >= 0 && (r as usize) < h && (c as usize) < w && m.get(r as usize, c as usize)
            };
            for r in 0..h as isize {
                for c in 0..w as isize {
                    let v = at(r, c);
                    let differs =
                        [(r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)].iter().any(|&(rr, cc)| at(rr, cc) != v);
                    assert_eq!(b.get(r as usize, c as usize), differs, "({r}, {c}) of {h}x{w}");
                }
            }
        }
    }
}

#[test]
fn boundary_flips_happen_at_the_configured_rate_and_only_on_the_boundary() {
    let clean = blob(480, 640);
    let band = boundary(&clean);
    let cfg = MaskNoiseConfig { boundary_flip_prob: 0.1, ..MaskNoiseConfig::none() };
    let (mut flipped, mut candidates) = (0usize, 0usize);
    for seed in 0..20 {
        let mut noisy = clean.clone();
        cfg.apply(&mut noisy, &mut ChaCha8Rng::seed_from_u64(seed));
        for (r, c) in noisy.iter_ones().chain(clean.iter_ones()) {
            if noisy.get(r, c) != clean.get(r, c) {
                assert!(band.get(r, c), "flip off the boundary at ({r}, {c})");
            }
        }
        flipped += noisy.count_differing(&clean);
        candidates += band.count_ones();
    }
    let rate = flipped as f64 / candidates as f64;
    // Binomial with about 20 x 2000 trials: sd ~ 0.0015.
    assert!((rate - 0.1).abs() < 0.01, "rate {rate}");
}

#[test]
fn chunks_remove_and_speckles_add_pixels() {
    let clean = blob(480, 640);
    let chunk = MaskNoiseConfig { chunk_prob: 1.0, ..MaskNoiseConfig::none() };
    let speckle = MaskNoiseConfig { speckle_prob: 1.0, speckle_max_radius_px: 2.5, ..MaskNoiseConfig::none() };
    for seed in 0..10 {
        let mut m = clean.clone();
        chunk.apply(&mut m, &mut ChaCha8Rng::seed_from_u64(seed));
        let removed = clean.count_ones() - m.count_ones();
        // A disk of radius 6 to 14 px, at least partly inside the blob.
        assert!(removed > 0 && removed <= 700, "removed {removed}");
        let mut m = clean.clone();
        speckle.apply(&mut m, &mut ChaCha8Rng::seed_from_u64(seed));
        let added = m.count_ones() - clean.count_ones();
        assert!(added <= 3 * 25, "added {added}");
    }
}

/// Jaccard overlap of the pixels where two noisy masks differ from the clean one.
fn error_overlap(clean: &Mask, a: &Mask, b: &Mask) -> f64 {
    let err = |m: &Mask| -> std::collections::HashSet<(usize, usize)> {
        m.iter_ones().chain(clean.iter_ones()).filter(|&(r, c)| m.get(r, c) != clean.get(r, c)).collect()
    };
    let (ea, eb) = (err(a), err(b));
    let union = ea.union(&eb).count();
    if union == 0 { 1.0 } else { ea.intersection(&eb).count() as f64 / union as f64 }
}

/// The paper preset's first fit run with mask noise `mask`, over its first 14 frames (the arm
/// holds still at home): the noisy masks and the clean silhouette.
fn home_hold(mask: MaskNoiseConfig, seed: u64) -> (Mask, Vec<Mask>) {
    let mut cfg = vistr_sim::SimConfig::preset(vistr_sim::Preset::Paper);
    cfg.runs.truncate(1);
    cfg.noise = vistr_sim::NoiseConfig { mask, ..vistr_sim::NoiseConfig::none() };
    let sim = vistr_sim::Simulator::new(cfg).unwrap();
    let trace = sim.trace(0, seed).unwrap();
    let clean = sim.render_clean(trace.truth.frame(0), trace.grip[0]);
    let noisy = (0..14).map(|k| sim.frame_mask(&trace, 0, k, seed).unwrap()).collect();
    (clean, noisy)
}

#[test]
fn coherent_errors_persist_from_frame_to_frame_and_flips_do_not() {
    let events = MaskNoiseConfig {
        boundary_event_rate: 0.5,
        boundary_event_radius_px: [20.0, 60.0],
        boundary_event_depth_px: [3.0, 6.0],
        boundary_event_frames: [10, 20],
        chunk_event_rate: 0.1,
        chunk_event_radius_px: [15.0, 30.0],
        chunk_event_frames: [3, 6],
        ..MaskNoiseConfig::none()
    };
    let flips = MaskNoiseConfig { boundary_flip_prob: 0.2, ..MaskNoiseConfig::none() };
    let (mut coherent, mut independent, mut pairs) = (0.0, 0.0, 0);
    for seed in 0..4 {
        let (clean, a) = home_hold(events.clone(), seed);
        let (_, b) = home_hold(flips.clone(), seed);
        // The arm holds still: clean frames are equal, so differences are the noise's.
        for k in 1..a.len() {
            coherent += error_overlap(&clean, &a[k - 1], &a[k]);
            independent += error_overlap(&clean, &b[k - 1], &b[k]);
            pairs += 1;
        }
        assert!(a.iter().any(|m| m != &clean), "seed {seed}: no event in 14 frames");
    }
    let (coherent, independent) = (coherent / pairs as f64, independent / pairs as f64);
    // An event lives 10-20 frames (chunks 3-6): most of a frame's error is the previous
    // frame's. Independent flips of 20 % overlap by about 0.2 / (2 - 0.2) = 0.11.
    assert!(coherent > 0.6, "coherent errors overlap by {coherent}");
    assert!(independent < 0.2, "independent flips overlap by {independent}");
}

#[test]
fn flicker_grows_or_shrinks_the_whole_outline_at_its_rate() {
    let flicker = MaskNoiseConfig { flicker_prob: 0.5, flicker_px: 4.0, ..MaskNoiseConfig::none() };
    let (clean, noisy) = home_hold(flicker, 3);
    let area = clean.count_ones() as f64;
    let (mut grown, mut shrunk) = (0, 0);
    for m in &noisy {
        let changed = m.count_differing(&clean) as f64;
        // A whole outline of 4 px: thousands of pixels, all on one side.
        if m.count_ones() as f64 > area {
            assert!(clean.iter_ones().all(|(r, c)| m.get(r, c)), "growing keeps every pixel");
            grown += 1;
        } else if (m.count_ones() as f64) < area {
            assert!(m.iter_ones().all(|(r, c)| clean.get(r, c)), "shrinking adds none");
            shrunk += 1;
        } else {
            assert!(changed == 0.0);
        }
        assert!(changed == 0.0 || changed > 0.05 * area, "{changed} pixels of {area}");
    }
    assert!(
        grown > 0 && shrunk > 0 && grown + shrunk < noisy.len(),
        "{grown} grown, {shrunk} shrunk of {}",
        noisy.len()
    );
}

#[test]
fn the_sam_track_noise_is_byte_identical_whatever_the_thread_count() {
    let mut cfg = vistr_sim::SimConfig::preset(vistr_sim::Preset::Small);
    cfg.runs.truncate(3);
    cfg.noise.mask = MaskNoiseConfig::sam_track();
    let tmp = tempfile::tempdir().unwrap();
    let write = |threads: usize, name: &str| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        let out = tmp.path().join(name);
        pool.install(|| vistr_sim::simulate(cfg.clone(), 12, &out, |_| {})).unwrap();
        let ds = vistr_data::Dataset::load(&out, &vistr_data::OpenOptions { cache: vistr_data::CacheLocation::Off })
            .unwrap();
        ds.runs().iter().flat_map(|r| r.masks().map(Result::unwrap).collect::<Vec<_>>()).collect::<Vec<Mask>>()
    };
    let (a, b) = (write(1, "a"), write(3, "b"));
    assert!(a.len() > 400);
    assert!(a == b, "different masks on 1 and 3 threads");
}
