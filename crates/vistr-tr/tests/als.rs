//! ALS against a direct solve, and its monotonicity.

#![allow(clippy::needless_range_loop)] // Index loops mirror the formulas being checked.

mod common;

use common::Rng;
use faer::linalg::solvers::Solve;
use faer::{Mat, MatRef, Side};
use vistr_tr::{AlsSettings, AlsStart, BilinearProblem, Intercept, ModeRank, SyntheticArm, TrSettings};

/// The profiled loss of the bilinear problem at `c = (cos t, sin t)`: `C_h` in
/// closed form by least squares.
fn profile(frames: &[f64], targets: &[f64], n: usize, p: usize, j: usize, t: f64) -> (f64, Mat<f64>) {
    let c = [t.cos(), t.sin()];
    let u = Mat::from_fn(n, p, |i, k| frames[(i * p + k) * 2] * c[0] + frames[(i * p + k) * 2 + 1] * c[1]);
    let a = MatRef::from_row_major_slice(targets, n, j);
    let gram = u.transpose() * &u;
    let c_h_t = gram.llt(Side::Lower).unwrap().solve(u.transpose() * a);
    let fitted = &u * &c_h_t;
    let loss =
        (0..n).flat_map(|i| (0..j).map(move |k| (i, k))).map(|(i, k)| (a[(i, k)] - fitted[(i, k)]).powi(2)).sum();
    (loss, c_h_t.transpose().to_owned())
}

#[test]
fn als_equals_a_direct_least_squares_solve() {
    let (n, p, q, j) = (40, 3, 2, 2);
    let mut rng = Rng::new(3);
    let frames: Vec<f64> = (0..n * p * q).map(|_| rng.normal()).collect();
    let c_true = [0.6, 0.8];
    let c_h_true = Mat::from_fn(j, p, |_, _| rng.normal());
    let targets: Vec<f64> = (0..n)
        .flat_map(|t| (0..j).map(move |k| (t, k)))
        .map(|(t, k)| {
            let fit: f64 = (0..p)
                .map(|i| c_h_true[(k, i)] * (0..q).map(|l| frames[(t * p + i) * q + l] * c_true[l]).sum::<f64>())
                .sum();
            fit
        })
        .collect::<Vec<_>>()
        .into_iter()
        .map(|v| v + 0.3 * rng.normal())
        .collect();

    // Direct: the global minimum of the profiled loss over the half circle
    // (c and -c give the same fit), by a fine scan and golden-section refinement.
    let f = |t: f64| profile(&frames, &targets, n, p, j, t).0;
    let steps = 4_000;
    let best = (0..steps)
        .map(|i| std::f64::consts::PI * i as f64 / steps as f64)
        .min_by(|a, b| f(*a).total_cmp(&f(*b)))
        .unwrap();
    let h = std::f64::consts::PI / steps as f64;
    let (mut lo, mut hi) = (best - h, best + h);
    let g = (5f64.sqrt() - 1.0) / 2.0;
    for _ in 0..200 {
        let (x1, x2) = (hi - g * (hi - lo), lo + g * (hi - lo));
        if f(x1) < f(x2) { hi = x2 } else { lo = x1 }
    }
    let t = 0.5 * (lo + hi);
    let (direct_loss, direct_c_h) = profile(&frames, &targets, n, p, j, t);
    let mut direct_c = [t.cos(), t.sin()];
    let sign = if direct_c[0].abs() >= direct_c[1].abs() { direct_c[0].signum() } else { direct_c[1].signum() };
    direct_c.iter_mut().for_each(|v| *v *= sign);

    // Both ways of forming the normal equations: from moments and from frames.
    for moments_limit in [1024, 0] {
        let settings = AlsSettings {
            tol: 1e-12,
            max_iter: 100_000,
            ridge: 0.0,
            coefficient_ridge: 0.0,
            start: AlsStart::Auto,
            moments_limit,
        };
        let fit = settings.solve(&BilinearProblem { frames: &frames, targets: &targets, p, q, joints: j }).unwrap();
        assert!(fit.converged);
        let als_loss = 2.0 * fit.objective.last().unwrap();
        assert!((als_loss - direct_loss).abs() < 1e-9 * direct_loss, "ALS {als_loss} vs direct {direct_loss}");
        for k in 0..q {
            assert!((fit.c_w[k] - direct_c[k]).abs() < 1e-6, "C_w {:?} vs {direct_c:?}", fit.c_w);
        }
        for a in 0..j {
            for b in 0..p {
                let direct = direct_c_h[(a, b)] * sign;
                assert!((fit.c_h[(a, b)] - direct).abs() < 1e-6 * (1.0 + direct.abs()), "C_h[{a},{b}]");
            }
        }
    }
}

#[test]
fn objective_never_increases() {
    let arm = SyntheticArm { height: 40, width: 56, joints: 3, cycle_length: 150, seed: 5 };
    let (masks, angles) = arm.run(0);
    for (ridge, moments_limit) in [(0.0, 1024), (0.0, 0), (1e-2, 1024), (10.0, 0)] {
        for intercept in [Intercept::Fitted, Intercept::None] {
            let settings = TrSettings {
                rank_h: ModeRank::Energy(0.99),
                rank_w: ModeRank::Energy(0.99),
                als: AlsSettings {
                    tol: 1e-10,
                    max_iter: 100,
                    ridge,
                    coefficient_ridge: 0.0,
                    start: AlsStart::Auto,
                    moments_limit,
                },
                intercept,
                terms: 1,
            };
            let model = settings.check().unwrap().fit(&masks, &angles).unwrap();
            common::assert_never_increases(&model.report().objective, &format!("ridge {ridge}"));
        }
    }
}
