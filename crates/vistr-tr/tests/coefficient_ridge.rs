//! The ridge on the coefficient tensor (`AlsSettings::coefficient_ridge`,
//! issue 16): numpy's ridge regression at R = Q, recovery of a rank-2 model
//! from collinear frames as the minimum-norm coefficients, a monotone
//! objective, and a penalty that is scale-free and grows with the data as
//! the loss does.

#![allow(clippy::needless_range_loop)] // Index loops mirror the formulas being checked.

mod common;

use common::{Rng, relative_error};
use faer::linalg::solvers::SolveLstsq;
use faer::{Mat, MatRef};
use vistr_tr::{AlsFit, AlsSettings, AlsStart, BilinearProblem, Intercept, ModeRank, SyntheticArm, TrSettings};

fn settings(coefficient_ridge: f64, moments_limit: usize) -> AlsSettings {
    AlsSettings { tol: 1e-12, max_iter: 20_000, ridge: 0.0, coefficient_ridge, start: AlsStart::Auto, moments_limit }
}

/// The closed-form problem of `tests/data/coefficient_ridge_golden.py`.
fn golden_problem() -> (Vec<f64>, Vec<f64>) {
    let (n, p, q, joints) = (40, 2, 3, 2);
    let mut frames = vec![0.0; n * p * q];
    for t in 0..n {
        let tf = t as f64;
        for i in 0..p {
            let fi = i as f64;
            for a in 0..q {
                let fa = a as f64;
                frames[(t * p + i) * q + a] =
                    (0.3 * tf + 0.7 * fi + 1.3 * fa).sin() + 0.1 * (1.7 * tf * (fi + 1.0) + fa).cos();
            }
        }
        frames[(t * p + 1) * q + 2] = frames[(t * p + 1) * q + 1] + 1e-3 * (5.1 * tf).sin();
    }
    let mut targets = vec![0.0; n * joints];
    for t in 0..n {
        let x = &frames[t * p * q..(t + 1) * p * q];
        for j in 0..joints {
            let jf = j as f64;
            targets[t * joints + j] =
                (x[0] + 0.5 * jf).tanh() + 0.3 * x[4] * (jf + 1.0) + 0.05 * (2.3 * t as f64 + jf).sin();
        }
    }
    (frames, targets)
}

#[test]
fn with_as_many_terms_as_q_the_fit_is_numpys_ridge_regression() {
    // W = T (S + lambda I)^-1, lambda = 0.01 mean(diag S), from numpy
    // (tests/data/coefficient_ridge_golden.py). OLS puts coefficients of
    // about +-37 on the two nearly collinear features; the ridge splits them.
    const RIDGE: [[f64; 6]; 2] = [
        [
            3.672664583625552e-01,
            2.109774008489045e-01,
            -2.064659486406265e-01,
            1.530123639598656e-01,
            4.616498039689929e-02,
            4.588057522902869e-02,
        ],
        [
            2.895628292834435e-01,
            1.377914090482686e-01,
            -1.888109849927568e-01,
            1.913544816666772e-01,
            1.962483485325873e-01,
            1.927641878902965e-01,
        ],
    ];
    let golden = Mat::from_fn(2, 6, |j, k| RIDGE[j][k]);
    let (frames, targets) = golden_problem();
    let problem = BilinearProblem { frames: &frames, targets: &targets, p: 2, q: 3, joints: 2 };
    for moments_limit in [1024, 0] {
        let fit = settings(0.01, moments_limit).solve_terms(&problem, 3).unwrap();
        assert!(fit.converged, "engine {moments_limit}: {} sweeps", fit.iterations);
        let error = relative_error(fit.coefficients().as_ref(), golden.as_ref());
        assert!(error < 1e-8, "engine {moments_limit}: W off numpy's ridge solve by {error}");
        // Without the ridge the same call is OLS, far from it.
        let plain = settings(0.0, moments_limit).solve_terms(&problem, 3).unwrap();
        assert!(relative_error(plain.coefficients().as_ref(), golden.as_ref()) > 10.0);
    }
}

/// Frames whose last column duplicates the one before it, targets from a
/// rank-2 coefficient tensor that uses only the first `q - 1` columns, with
/// noise: the plain problem is singular, and among the coefficient tensors
/// that give the same fit the ridge picks the one that splits the weight of
/// the duplicated column evenly (the minimum-norm one).
fn duplicated_column_problem(n: usize, p: usize, q: usize, joints: usize) -> (Vec<f64>, Vec<f64>, Mat<f64>) {
    let mut rng = Rng::new(7);
    let mut frames: Vec<f64> = (0..n * p * q).map(|_| rng.normal()).collect();
    for t in 0..n {
        for i in 0..p {
            frames[(t * p + i) * q + q - 1] = frames[(t * p + i) * q + q - 2];
        }
    }
    let c_h: Vec<Mat<f64>> = (0..2).map(|_| Mat::from_fn(joints, p, |_, _| rng.normal())).collect();
    let c: Vec<Vec<f64>> =
        (0..2).map(|_| (0..q).map(|a| if a == q - 1 { 0.0 } else { rng.normal() }).collect()).collect();
    let truth = Mat::from_fn(joints, p * q, |j, ia| (0..2).map(|r| c_h[r][(j, ia / q)] * c[r][ia % q]).sum::<f64>());
    let clean = MatRef::from_row_major_slice(&frames, n, p * q) * truth.transpose();
    let targets = (0..n * joints).map(|k| clean[(k / joints, k % joints)] + 0.01 * rng.normal()).collect();
    (frames, targets, truth)
}

#[test]
fn two_terms_recover_the_minimum_norm_model_from_collinear_frames() {
    let (n, p, q, joints) = (400, 3, 4, 3);
    let (frames, targets, truth) = duplicated_column_problem(n, p, q, joints);
    let problem = BilinearProblem { frames: &frames, targets: &targets, p, q, joints };
    // The truth's weight on the duplicated pair, split evenly.
    let split = Mat::from_fn(joints, p * q, |j, ia| {
        let (i, a) = (ia / q, ia % q);
        if a >= q - 2 { 0.5 * truth[(j, i * q + q - 2)] } else { truth[(j, ia)] }
    });
    for moments_limit in [1024, 0] {
        let fit = settings(1e-6, moments_limit).solve_terms(&problem, 2).unwrap();
        assert!(fit.converged, "engine {moments_limit}");
        let w = fit.coefficients();
        let error = relative_error(w.as_ref(), split.as_ref());
        assert!(error < 2e-3, "engine {moments_limit}: W off the even split of the truth by {error}");
        for j in 0..joints {
            for i in 0..p {
                let (left, right) = (w[(j, i * q + q - 2)], w[(j, i * q + q - 1)]);
                assert!((left - right).abs() < 1e-6 * (1.0 + left.abs()), "duplicated pair {left} vs {right}");
            }
        }
    }
}

#[test]
fn the_objective_with_a_coefficient_ridge_never_increases() {
    let arm = SyntheticArm { height: 40, width: 56, joints: 3, cycle_length: 150, seed: 5 };
    let (masks, angles) = arm.run(0);
    for (coefficient_ridge, moments_limit, terms) in [(1e-4, 1024, 1), (1e-4, 1024, 3), (1e-2, 0, 3), (1e-3, 0, 2)] {
        let settings = TrSettings {
            rank_h: ModeRank::Energy(0.99),
            rank_w: ModeRank::Energy(0.99),
            als: AlsSettings {
                tol: 1e-10,
                max_iter: 200,
                ridge: 0.0,
                coefficient_ridge,
                start: AlsStart::Auto,
                moments_limit,
            },
            intercept: Intercept::Fitted,
            terms,
        };
        let model = settings.check().unwrap().fit(&masks, &angles).unwrap();
        let label = format!("coefficient ridge {coefficient_ridge}, engine {moments_limit}, R = {terms}");
        common::assert_never_increases(&model.report().objective, &label);
    }
}

/// A random problem with a rank-3 truth plus noise, for the scaling tests.
fn random_problem(n: usize, p: usize, q: usize, joints: usize, seed: u64) -> (Vec<f64>, Vec<f64>) {
    let mut rng = Rng::new(seed);
    let frames: Vec<f64> = (0..n * p * q).map(|_| rng.normal()).collect();
    let truth = Mat::from_fn(joints, p * q, |_, _| rng.normal());
    let clean = MatRef::from_row_major_slice(&frames, n, p * q) * truth.transpose();
    let targets = (0..n * joints).map(|k| clean[(k / joints, k % joints)] + rng.normal()).collect();
    (frames, targets)
}

fn fitted(fit: &AlsFit, frames: &[f64], n: usize, pq: usize) -> Mat<f64> {
    MatRef::from_row_major_slice(frames, n, pq) * fit.coefficients().transpose()
}

#[test]
fn the_penalty_is_relative_to_the_frames_scale_and_grows_with_their_number() {
    let (n, p, q, joints) = (120, 3, 4, 2);
    let (frames, targets) = random_problem(n, p, q, joints, 11);
    let problem = BilinearProblem { frames: &frames, targets: &targets, p, q, joints };
    let rho = 0.05;
    for terms in [1, 3] {
        let base = settings(rho, 1024).solve_terms(&problem, terms).unwrap();
        let base_fit = fitted(&base, &frames, n, p * q);
        // Frames 1000 times larger: the same fit (W 1000 times smaller), as
        // lambda follows the frames' second moments.
        let scaled: Vec<f64> = frames.iter().map(|v| 1e3 * v).collect();
        let big = settings(rho, 1024)
            .solve_terms(&BilinearProblem { frames: &scaled, targets: &targets, p, q, joints }, terms)
            .unwrap();
        let error = relative_error(fitted(&big, &scaled, n, p * q).as_ref(), base_fit.as_ref());
        assert!(error < 1e-7, "R = {terms}: scaled frames change the fit by {error}");
        // Every frame twice: the loss doubles and so does lambda, so the
        // solution stays (an absolute penalty would halve its weight).
        let twice_frames = [frames.clone(), frames.clone()].concat();
        let twice_targets = [targets.clone(), targets.clone()].concat();
        let twice = settings(rho, 1024)
            .solve_terms(&BilinearProblem { frames: &twice_frames, targets: &twice_targets, p, q, joints }, terms)
            .unwrap();
        let error = relative_error(twice.coefficients().as_ref(), base.coefficients().as_ref());
        assert!(error < 1e-7, "R = {terms}: duplicated frames change W by {error}");
        // And the penalty does something here: W is smaller than without it.
        let plain = settings(0.0, 1024).solve_terms(&problem, terms).unwrap();
        assert!(base.coefficients().norm_l2() < 0.99 * plain.coefficients().norm_l2(), "R = {terms}");
    }
}

#[test]
fn the_unrestricted_fit_matches_a_ridge_solve_on_random_frames() {
    // The same identity as the golden test on a larger random problem,
    // against faer's QR solve of the augmented system [X; sqrt(lambda) I].
    let (n, p, q, joints) = (90, 2, 4, 3);
    let (frames, targets) = random_problem(n, p, q, joints, 5);
    let rho = 0.2;
    let pq = p * q;
    let lambda = rho * frames.iter().map(|v| v * v).sum::<f64>() / pq as f64;
    let design = Mat::from_fn(n + pq, pq, |t, k| {
        if t < n {
            frames[t * pq + k]
        } else if t - n == k {
            lambda.sqrt()
        } else {
            0.0
        }
    });
    let rhs = Mat::from_fn(n + pq, joints, |t, j| if t < n { targets[t * joints + j] } else { 0.0 });
    let direct = design.qr().solve_lstsq(rhs).transpose().to_owned();
    let problem = BilinearProblem { frames: &frames, targets: &targets, p, q, joints };
    for moments_limit in [1024, 0] {
        let fit = settings(rho, moments_limit).solve_terms(&problem, q).unwrap();
        let error = relative_error(fit.coefficients().as_ref(), direct.as_ref());
        assert!(error < 1e-9, "engine {moments_limit}: {error}");
    }
}

#[test]
fn a_bad_coefficient_ridge_is_refused_by_name() {
    for bad in [-1e-3, f64::NAN, f64::INFINITY] {
        let settings = AlsSettings { coefficient_ridge: bad, ..AlsSettings::default() };
        let message = settings.check().unwrap_err().to_string();
        assert!(message.contains("coefficient_ridge"), "{message}");
    }
}
