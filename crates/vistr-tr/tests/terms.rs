//! R bilinear terms (issue 9): recovery of a rank-2 coefficient tensor,
//! agreement with ordinary least squares at R = Q, monotone ALS, the two
//! engines, and the limits on R.

#![allow(clippy::needless_range_loop)] // Index loops mirror the formulas being checked.

mod common;

use common::{Rng, random_masks, relative_error};
use faer::linalg::solvers::SolveLstsq;
use faer::{Mat, MatRef};
use vistr_data::Angles;
use vistr_tr::{
    AlsSettings, AlsStart, BilinearProblem, GramAccumulator, Intercept, MaskBasis, ModeRank, SyntheticArm, TrError,
    TrSettings, project_all,
};

#[test]
fn two_terms_recover_a_rank_two_coefficient_tensor_that_one_term_cannot_fit() {
    let (n, p, q, j) = (300, 4, 5, 3);
    let mut rng = Rng::new(21);
    let frames: Vec<f64> = (0..n * p * q).map(|_| rng.normal()).collect();
    // W[j, (i, a)] = sum_r C_h^r[j, i] c^r[a] with two terms.
    let c_h: Vec<Mat<f64>> = (0..2).map(|_| Mat::from_fn(j, p, |_, _| rng.normal())).collect();
    let c: Vec<Vec<f64>> = (0..2).map(|_| (0..q).map(|_| rng.normal()).collect()).collect();
    let truth = Mat::from_fn(j, p * q, |k, ia| (0..2).map(|r| c_h[r][(k, ia / q)] * c[r][ia % q]).sum::<f64>());
    let v = MatRef::from_row_major_slice(&frames, n, p * q);
    let clean = v * truth.transpose();
    let sigma = 0.01;
    let targets: Vec<f64> =
        (0..n).flat_map(|t| (0..j).map(move |k| (t, k))).map(|(t, k)| clean[(t, k)] + sigma * rng.normal()).collect();
    let problem = BilinearProblem { frames: &frames, targets: &targets, p, q, joints: j };
    let settings = AlsSettings { tol: 1e-10, max_iter: 100_000, ..AlsSettings::default() };

    let two = settings.solve_terms(&problem, 2).unwrap();
    assert!(two.converged);
    assert_eq!(two.terms(), 2);
    assert_eq!((two.c_h.nrows(), two.c_h.ncols(), two.c_w.len()), (j, 2 * p, 2 * q));
    let error = relative_error(two.coefficients().as_ref(), truth.as_ref());
    assert!(error < 2e-3, "R = 2 recovers W to {error}");
    for r in 0..2 {
        let norm = two.c_w_term(r).iter().map(|x| x * x).sum::<f64>().sqrt();
        assert!((norm - 1.0).abs() < 1e-12, "term {r}: |c^r| = {norm}");
        assert_eq!(two.c_h_term(r).ncols(), p);
    }
    // The loss is at the noise level (n J sigma^2, less the fitted degrees of freedom).
    let noise = (n * j) as f64 * sigma * sigma;
    let loss_two = 2.0 * two.objective.last().unwrap();
    assert!(loss_two < 1.2 * noise, "R = 2 loss {loss_two}, noise {noise}");

    let one = settings.solve_terms(&problem, 1).unwrap();
    let loss_one = 2.0 * one.objective.last().unwrap();
    assert!(loss_one > 100.0 * loss_two, "R = 1 loss {loss_one} vs R = 2 {loss_two}");
    assert!(relative_error(one.coefficients().as_ref(), truth.as_ref()) > 0.1);
}

/// OLS of the angles on `[1, vec(V_t)]` (or `vec(V_t)` alone) by QR.
fn ols_fitted(frames: &[f64], angles: &[f64], n: usize, pq: usize, joints: usize, intercept: bool) -> Mat<f64> {
    let extra = usize::from(intercept);
    let design = Mat::from_fn(n, pq + extra, |t, k| if k < extra { 1.0 } else { frames[t * pq + k - extra] });
    let a = MatRef::from_row_major_slice(angles, n, joints);
    let coefficients = design.qr().solve_lstsq(a);
    &design * &coefficients
}

#[test]
fn with_as_many_terms_as_q_the_fit_is_ordinary_least_squares() {
    let (n, h, w, joints, p, q) = (200, 10, 12, 2, 3, 4);
    let mut rng = Rng::new(8);
    let masks = random_masks(&mut rng, n, h, w);
    let angles = Angles::from_rows(joints, (0..n * joints).map(|_| rng.normal()).collect());
    // The reference: the same Tucker basis, then OLS on the projected frames.
    let grams = GramAccumulator::from_masks(h, w, &masks).unwrap().finish();
    let basis = MaskBasis::from_grams(&grams, ModeRank::Fixed(p), ModeRank::Fixed(q)).unwrap();
    let frames = project_all(&basis, &masks).unwrap();
    for (intercept, moments_limit) in [(Intercept::Fitted, 1024), (Intercept::Fitted, 0), (Intercept::None, 1024)] {
        let reference = ols_fitted(&frames, angles.as_slice(), n, p * q, joints, intercept == Intercept::Fitted);
        let settings = TrSettings {
            rank_h: ModeRank::Fixed(p),
            rank_w: ModeRank::Fixed(q),
            als: AlsSettings {
                tol: 1e-12,
                max_iter: 10_000,
                ridge: 0.0,
                coefficient_ridge: 0.0,
                start: AlsStart::Auto,
                moments_limit,
            },
            intercept,
            terms: q,
        };
        let model = settings.check().unwrap().fit(&masks, &angles).unwrap();
        assert!(model.report().converged, "{intercept:?}");
        assert_eq!((model.terms(), model.report().terms), (q, q));
        // Predictions from the masks (prefix sums of the R columns of B_w).
        let predicted = model.predict_batch(&masks).unwrap();
        let predicted = MatRef::from_row_major_slice(predicted.as_slice(), n, joints);
        let error = relative_error(predicted, reference.as_ref());
        assert!(error < 1e-9, "{intercept:?}, moments_limit {moments_limit}: {error}");
        // A restricted model (R = 1) fits worse in sample.
        let one = TrSettings { terms: 1, ..settings.clone() }.check().unwrap().fit(&masks, &angles).unwrap();
        let sse = |m: MatRef<'_, f64>| {
            (0..n)
                .flat_map(|t| (0..joints).map(move |k| (t, k)))
                .map(|(t, k)| (m[(t, k)] - angles.frame(t)[k]).powi(2))
                .sum::<f64>()
        };
        let one_predicted = one.predict_batch(&masks).unwrap();
        assert!(
            sse(MatRef::from_row_major_slice(one_predicted.as_slice(), n, joints))
                > sse(reference.as_ref()) * (1.0 + 1e-3)
        );
    }
}

fn arm_settings(ridge: f64, moments_limit: usize, max_iter: usize, terms: usize) -> TrSettings {
    TrSettings {
        rank_h: ModeRank::Energy(0.99),
        rank_w: ModeRank::Energy(0.99),
        als: AlsSettings { tol: 1e-10, max_iter, ridge, coefficient_ridge: 0.0, start: AlsStart::Auto, moments_limit },
        intercept: Intercept::Fitted,
        terms,
    }
}

#[test]
fn three_terms_never_increase_the_objective_and_both_engines_agree() {
    let arm = SyntheticArm { height: 40, width: 56, joints: 3, cycle_length: 150, seed: 5 };
    let (masks, angles) = arm.run(0);
    for ridge in [0.0, 1e-2] {
        let moments = arm_settings(ridge, 1024, 200, 3).check().unwrap().fit(&masks, &angles).unwrap();
        let frames = arm_settings(ridge, 0, 200, 3).check().unwrap().fit(&masks, &angles).unwrap();
        for model in [&moments, &frames] {
            common::assert_never_increases(&model.report().objective, &format!("ridge {ridge}"));
        }
        assert_eq!(moments.report().iterations, frames.report().iterations, "ridge {ridge}");
        for (a, b) in moments.report().objective.iter().zip(&frames.report().objective) {
            assert!((a - b).abs() <= 1e-9 * b.abs(), "ridge {ridge}: objective {a} vs {b}");
        }
        let (pm, pf) = (moments.predict_batch(&masks).unwrap(), frames.predict_batch(&masks).unwrap());
        let pm = MatRef::from_row_major_slice(pm.as_slice(), masks.len(), 3);
        let pf = MatRef::from_row_major_slice(pf.as_slice(), masks.len(), 3);
        let error = relative_error(pm, pf);
        assert!(error < 1e-7, "ridge {ridge}: predictions differ by {error}");
        // Three terms fit at least as well as one.
        let one = arm_settings(ridge, 1024, 200, 1).check().unwrap().fit(&masks, &angles).unwrap();
        assert!(moments.report().objective.last() < one.report().objective.last(), "ridge {ridge}");
    }
}

#[test]
fn terms_outside_one_to_q_are_refused() {
    let mut rng = Rng::new(1);
    let masks = random_masks(&mut rng, 40, 6, 8);
    let angles = Angles::from_rows(2, (0..40 * 2).map(|_| rng.normal()).collect());
    let err = |r: Result<vistr_tr::TensorRegression, TrError>| r.unwrap_err().to_string();
    let base = TrSettings { rank_h: ModeRank::Fixed(2), rank_w: ModeRank::Fixed(3), ..TrSettings::default() };

    let zero = TrSettings { terms: 0, ..base.clone() };
    assert_eq!(zero.check().unwrap_err().to_string(), "setting terms = 0 is invalid: must be at least 1");
    // Above a fixed Q, before any data; above a Q the data decides, at the fit.
    let four = TrSettings { terms: 4, ..base.clone() };
    assert!(matches!(four.check(), Err(TrError::TermsAboveRankW { terms: 4, rank_w: 3 })));
    let five = TrSettings { rank_w: ModeRank::Full, terms: 5, ..base.clone() };
    assert_eq!(
        err(five.check().unwrap().fit(&masks, &angles)),
        "setting terms = 5 is invalid: must be at most min(Q, J x P) = 4 (Q = 8, J = 2, P = 2); \
         lower terms or raise rank_w"
    );
    // J P can be the tighter bound: one joint, P = 2.
    let three = TrSettings { terms: 3, ..base.clone() }.check().unwrap();
    assert!(matches!(
        three.fit(&masks, &Angles::from_rows(1, angles.as_slice()[..40].to_vec())),
        Err(TrError::TooManyTerms { terms: 3, limit: 2, .. })
    ));
    assert_eq!(TrSettings { terms: 3, ..base }.check().unwrap().fit(&masks, &angles).unwrap().terms(), 3);

    // The ALS on its own refuses them too.
    let frames = vec![1.0; 4 * 2 * 3];
    let targets = vec![0.0; 4 * 2];
    let problem = BilinearProblem { frames: &frames, targets: &targets, p: 2, q: 3, joints: 2 };
    let als = AlsSettings::default();
    assert_eq!(
        als.solve_terms(&problem, 0).unwrap_err().to_string(),
        "setting terms = 0 is invalid: must be at least 1"
    );
    assert!(matches!(als.solve_terms(&problem, 4), Err(TrError::TooManyTerms { terms: 4, limit: 3, .. })));

    // The frame count accounts for R: R (J P + Q - R) + J = 2 (12 + 8 - 2) + 2 = 38 parameters.
    let full = TrSettings { rank_h: ModeRank::Full, rank_w: ModeRank::Full, terms: 2, ..TrSettings::default() };
    assert_eq!(
        err(full.check().unwrap().fit(&masks[..5], &Angles::from_rows(2, angles.as_slice()[..10].to_vec()))),
        "5 frames are too few to fit 38 parameters; need at least 19"
    );
}
