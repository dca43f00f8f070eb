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
