//! The fit runs (and the first five holdout runs) of the presets are what they were before the
//! run list grew: their random streams are keyed by run index, and new runs are appended after
//! them. The hashes below were taken from the simulator before issue 16's changes; a change to
//! any of them changes the data every earlier measurement was made on.

use vistr_sim::{Preset, SimConfig, Simulator};

/// FNV-1a, 64 bits: enough to notice any change, no dependency.
#[derive(Clone, Copy)]
struct Fnv(u64);

impl Fnv {
    fn new() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
    fn bytes(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    fn f64s(&mut self, xs: &[f64]) {
        for x in xs {
            self.bytes(&x.to_bits().to_le_bytes());
        }
    }
}

/// Hash of the run's trace (times, reported, truth, grip) and of every `mask_step`-th mask.
fn run_hash(sim: &Simulator, id: &str, seed: u64, mask_step: usize) -> u64 {
    let run = sim.config().runs.iter().position(|r| r.id == id).unwrap_or_else(|| panic!("no run {id}"));
    let trace = sim.trace(run, seed).unwrap();
    let mut h = Fnv::new();
    h.f64s(&trace.times_s);
    for k in 0..trace.len() {
        h.f64s(trace.reported.frame(k));
        h.f64s(trace.truth.frame(k));
    }
    h.f64s(&trace.grip);
    for k in (0..trace.len()).step_by(mask_step) {
        let mask = sim.frame_mask(&trace, run, k, seed).unwrap();
        for w in mask.words() {
            h.bytes(&w.to_le_bytes());
        }
    }
    h.0
}

fn hashes(preset: Preset, ids: &[&str], seed: u64, mask_step: usize) -> Vec<(String, u64)> {
    let sim = Simulator::new(SimConfig::preset(preset)).unwrap();
    ids.iter().map(|id| (id.to_string(), run_hash(&sim, id, seed, mask_step))).collect()
}

/// Prints every hash (to update the table after a deliberate change), then compares.
fn check(got: &[(String, u64)], expected: &[u64]) {
    for (id, h) in got {
        println!("{id} {h:#018x}");
    }
    let differing: Vec<&str> =
        got.iter().zip(expected).filter(|((_, h), want)| h != *want).map(|((id, _), _)| id.as_str()).collect();
    assert!(differing.is_empty() && got.len() == expected.len(), "changed runs: {differing:?}");
}

fn fit_ids() -> Vec<String> {
    (0..10).map(|i| format!("nominal-{i:02}")).collect()
}

#[test]
fn small_preset_fit_and_first_holdout_runs_are_unchanged() {
    let mut ids = fit_ids();
    ids.extend((0..5).map(|i| format!("holdout-{i}")));
    let ids: Vec<&str> = ids.iter().map(String::as_str).collect();
    let got = hashes(Preset::Small, &ids, 0, 1);
    let expected: [u64; 15] = [
        0x6774ffb36fcaf1ef,
        0xc5374bc7f308b2b4,
        0x1959e0923c5c793b,
        0x46bcdb6571f4a8cf,
        0x2048b540f499aadb,
        0x271b2a3f826085b1,
        0x0ff3e7665ef1965e,
        0x7dedbec313a33ad5,
        0x99e0a05618531743,
        0xd2ddf0ef0da683fa,
        0xc8064b6f35a272f3,
        0xc807cf2274ce9343,
        0x12fd87f2b86aa4d6,
        0xd05e2b007eb784ad,
        0x706cf611c05bbc1d,
    ];
    check(&got, &expected);
}

#[test]
fn paper_preset_fit_runs_are_unchanged() {
    let ids = fit_ids();
    let ids: Vec<&str> = ids.iter().map(String::as_str).collect();
    // Every 40th mask: the traces are hashed whole, and a mask differs only if its frame's
    // random stream or the renderer does, which would show on any frame.
    let got = hashes(Preset::Paper, &ids, 0, 40);
    let expected: [u64; 10] = [
        0xb486855ced255955,
        0x86aecd595aec395f,
        0x65977830dece640e,
        0x2b239e0b05e15482,
        0x9c482192de23ab93,
        0xd9747cd50a6b0c73,
        0x9f8248b713398736,
        0xfe759cc5ae590201,
        0x0e5446e554ecd5bb,
        0xf71c93ba663fd9e8,
    ];
    check(&got, &expected);
}

#[test]
fn paper_preset_first_holdout_runs_are_unchanged() {
    let ids = ["holdout-0", "holdout-1", "holdout-2", "holdout-3", "holdout-4"];
    let got = hashes(Preset::Paper, &ids, 0, 160);
    let expected: [u64; 5] =
        [0xaa041381d5e14010, 0x8b5fe12900541b79, 0x2c190ed73f5ce776, 0xe99a9725d9a37468, 0x6330cfdfb35ed5ec];
    check(&got, &expected);
}
