//! The reference workload: a fixed mix of arithmetic and memory traffic,
//! timed in the same run as the benchmarks, so that a figure divided by it
//! compares across machines (and across noisy runs of one machine).
//!
//! vistr's hot paths are of both kinds: the tensor-regression prediction and
//! the mask decoding stream memory, the GP fit and the one-step prediction
//! are dense arithmetic. The workload has one part of each, of similar
//! duration on a typical machine.

use std::hint::black_box;
use std::time::Instant;

/// The workload's name in `bench.json`.
pub const NAME: &str = "matmul-192+sum-64MiB";

/// What it does, in words.
pub const WHAT: &str =
    "a 192 x 192 x 192 f64 matrix product (i-k-j loops) plus a sum over a 64 MiB u64 buffer, median of 31 repetitions";

/// One repetition, returning a value that depends on every operation.
fn once(a: &[f64], b: &[f64], c: &mut [f64], buffer: &[u64]) -> f64 {
    const N: usize = 192;
    c.fill(0.0);
    for i in 0..N {
        for k in 0..N {
            let aik = a[i * N + k];
            for (cij, bkj) in c[i * N..(i + 1) * N].iter_mut().zip(&b[k * N..(k + 1) * N]) {
                *cij += aik * bkj;
            }
        }
    }
    let sum = buffer.iter().fold(0u64, |s, &x| s.wrapping_add(x));
    c.iter().sum::<f64>() + sum as f64
}

/// The workload's median time in seconds.
pub fn measure() -> f64 {
    const N: usize = 192;
    let a: Vec<f64> = (0..N * N).map(|k| (k % 17) as f64 * 0.25).collect();
    let b: Vec<f64> = (0..N * N).map(|k| (k % 13) as f64 * 0.5).collect();
    let mut c = vec![0.0; N * N];
    let buffer: Vec<u64> = (0..(64 << 20) / 8).map(|k| k as u64).collect();
    black_box(once(&a, &b, &mut c, &buffer));
    let mut times: Vec<f64> = (0..31)
        .map(|_| {
            let started = Instant::now();
            black_box(once(black_box(&a), black_box(&b), &mut c, black_box(&buffer)));
            started.elapsed().as_secs_f64()
        })
        .collect();
    times.sort_by(f64::total_cmp);
    times[times.len() / 2]
}
