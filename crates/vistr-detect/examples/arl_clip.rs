//! What vistr's Huber clip (innovations shortened to Mahalanobis length
//! `2√J` before they are accumulated) does to the average run length (ARL) of
//! its CUSUM and MEWMA, by Monte Carlo through the real accumulators
//! (`Accumulation::start` clips, `start_unclipped` does not).
//!
//! `J = 6`, CUSUM `k = 0.5`, MEWMA `λ = 0.1`, i.i.d. innovations, Gaussian or
//! multivariate Student t with 5 degrees of freedom scaled to unit covariance,
//! shifted by `δ` along one axis from the first frame (zero start; run length
//! = 1-based frame of the first statistic above the threshold).
//!
//! 1. The thresholds that give the *unclipped* scheme an in-control ARL of
//!    200 and 1000 on Gaussian innovations (bisection), then ARL0 and the ARL
//!    at δ = 0.5, 1, 2 for each scheme, law and clip at those thresholds.
//! 2. Each scheme, law and clip recalibrated to ARL0 = 200 (as vistr's
//!    empirical calibration would), and its ARL at δ = 0.5, 1, 2 there.
//!
//! `cargo run --release -p vistr-detect --example arl_clip` prints both as
//! markdown (docs/detector.md, "Checked against published ARL tables").

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{ChiSquared, Distribution, StandardNormal};
use rayon::prelude::*;
use vistr_detect::Accumulation;
use vistr_detect::accumulate::{Accumulator, Clip};

const J: usize = 6;
/// Runs per measured ARL: SE about 0.7 % of an in-control ARL.
const RUNS: usize = 20_000;
/// The runs are split into this many seeded chunks, simulated in parallel:
/// the result does not depend on the number of threads.
const CHUNKS: usize = 40;
const DELTAS: [f64; 3] = [0.5, 1.0, 2.0];

#[derive(Clone, Copy, PartialEq)]
enum Noise {
    Gaussian,
    /// Multivariate t_5, times √(3/5) for unit covariance.
    StudentT5,
}

impl Noise {
    fn name(self) -> &'static str {
        match self {
            Noise::Gaussian => "Gaussian",
            Noise::StudentT5 => "t5",
        }
    }
}

/// One run's record statistics: each time the statistic beat its running
/// maximum, the new maximum and the frame (1-based). The run length at any
/// threshold up to the last maximum is the frame of the first record above it,
/// so one set of runs gives the ARL at every threshold (common random numbers:
/// the ARL is then monotone in the threshold and bisection is exact).
type Records = Vec<(f64, u32)>;

/// `RUNS` runs of `rule` with `clip`, each until its statistic exceeds `top`.
fn simulate(rule: Accumulation, clip: Clip, noise: Noise, delta: f64, top: f64, seed: u64) -> Vec<Records> {
    let per_chunk = RUNS / CHUNKS;
    (0..CHUNKS)
        .into_par_iter()
        .flat_map_iter(|chunk| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_mul(1_000_003).wrapping_add(chunk as u64));
            let chi2 = ChiSquared::<f64>::new(5.0).expect("5 degrees of freedom");
            let (mut e, mut parts) = ([0.0; J], [0.0; J]);
            let sigma_inverse: Vec<f64> = (0..J * J).map(|i| if i / J == i % J { 1.0 } else { 0.0 }).collect();
            (0..per_chunk)
                .map(|_| {
                    let mut acc: Accumulator = rule.start_with(J, clip);
                    let mut records = Records::new();
                    let mut best = f64::NEG_INFINITY;
                    for t in 1u32.. {
                        let scale = match noise {
                            Noise::Gaussian => 1.0,
                            Noise::StudentT5 => (3.0 / chi2.sample(&mut rng)).sqrt(),
                        };
                        for x in e.iter_mut() {
                            let z: f64 = StandardNormal.sample(&mut rng);
                            *x = scale * z;
                        }
                        e[0] += delta;
                        let statistic = acc.update(&e, &sigma_inverse, &mut parts);
                        if statistic > best {
                            best = statistic;
                            records.push((statistic, t));
                            if statistic > top {
                                break;
                            }
                        }
                    }
                    records
                })
                .collect::<Vec<_>>()
        })
        .collect()
}

/// The ARL at threshold `h` (at most each run's top) and its standard error.
fn arl(runs: &[Records], h: f64) -> (f64, f64) {
    let lengths: Vec<f64> = runs
        .iter()
        .map(|r| r.iter().find(|(s, _)| *s > h).map(|(_, t)| f64::from(*t)).expect("h above the simulated top"))
        .collect();
    let n = lengths.len() as f64;
    let mean = lengths.iter().sum::<f64>() / n;
    let variance = lengths.iter().map(|l| (l - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, (variance / n).sqrt())
}

/// The threshold with in-control ARL `target`, by bisection on one set of
/// runs (raising the top until it brackets the target).
fn calibrate(rule: Accumulation, clip: Clip, noise: Noise, target: f64, seed: u64) -> f64 {
    let mut top = 10.0;
    let runs = loop {
        let runs = simulate(rule, clip, noise, 0.0, top, seed);
        if arl(&runs, top).0 >= target {
            break runs;
        }
        top *= 1.1;
    };
    let (mut low, mut high) = (0.0, top);
    for _ in 0..60 {
        let mid = 0.5 * (low + high);
        if arl(&runs, mid).0 < target { low = mid } else { high = mid }
    }
    high
}

fn cell((mean, se): (f64, f64)) -> String {
    format!("{mean:.2} ± {se:.2}")
}

/// ARL0 and the ARL at each of [`DELTAS`] at thresholds `hs`: one row per threshold.
fn rows(rule: Accumulation, clip: Clip, noise: Noise, hs: &[f64], seed: u64) -> Vec<Vec<String>> {
    let top = hs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let shifted: Vec<Vec<Records>> = std::iter::once(0.0)
        .chain(DELTAS)
        .enumerate()
        .map(|(i, delta)| simulate(rule, clip, noise, delta, top, seed + i as u64))
        .collect();
    hs.iter().map(|&h| shifted.iter().map(|runs| cell(arl(runs, h))).collect()).collect()
}

fn main() {
    let schemes =
        [("CUSUM k 0.5", Accumulation::Cusum { k: 0.5 }), ("MEWMA lambda 0.1", Accumulation::Mewma { lambda: 0.1 })];
    let combos = [
        (Noise::Gaussian, Clip::Off),
        (Noise::Gaussian, Clip::Huber),
        (Noise::StudentT5, Clip::Off),
        (Noise::StudentT5, Clip::Huber),
    ];
    let clip_name = |c: Clip| if c == Clip::Huber { "clipped" } else { "unclipped" };
    println!("J = {J}, {RUNS} runs per ARL (mean ± Monte Carlo SE), zero start, shift from frame 1.\n");
    println!("Thresholds for an unclipped Gaussian ARL0 of 200 and 1000:\n");
    println!("| scheme | threshold (statistic) | innovations | clip | ARL0 | δ = 0.5 | δ = 1 | δ = 2 |");
    println!("|---|---|---|---|---|---|---|---|");
    for (s, (name, rule)) in schemes.iter().enumerate() {
        let seed = 1_000 * (s as u64 + 1);
        let hs =
            [200.0, 1000.0].map(|target| calibrate(*rule, Clip::Off, Noise::Gaussian, target, seed + target as u64));
        for (noise, clip) in combos {
            // The same runs with and without the clip: the difference is the clip's.
            let seed = seed + if noise == Noise::Gaussian { 10 } else { 20 };
            for (h, row) in hs.iter().zip(rows(*rule, clip, noise, &hs, seed)) {
                println!("| {name} | {h:.3} | {} | {} | {} |", noise.name(), clip_name(clip), row.join(" | "));
            }
        }
    }
    println!("\nEach scheme, law and clip recalibrated to ARL0 = 200:\n");
    println!("| scheme | innovations | clip | threshold | ARL0 | δ = 0.5 | δ = 1 | δ = 2 |");
    println!("|---|---|---|---|---|---|---|---|");
    for (s, (name, rule)) in schemes.iter().enumerate() {
        for (noise, clip) in combos {
            let seed = 100_000 + 1_000 * (s as u64) + if noise == Noise::Gaussian { 0 } else { 100 };
            let h = calibrate(*rule, clip, noise, 200.0, seed);
            let row = rows(*rule, clip, noise, &[h], seed + 50).remove(0);
            println!("| {name} | {} | {} | {h:.3} | {} |", noise.name(), clip_name(clip), row.join(" | "));
        }
    }
}
