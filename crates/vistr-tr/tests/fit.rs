//! The fitting pipeline: recovery of a known model, agreement with a dense
//! Tucker, prediction, and input errors.

#![allow(clippy::needless_range_loop)] // Index loops mirror the formulas being checked.

mod common;

use common::{Rng, random_masks};
use faer::{Mat, MatRef};
use vistr_data::{Angles, Mask};
use vistr_tensor::{ModeRank, Tensor, Tucker, principal_angles};
use vistr_tr::{
    AlsSettings, AlsStart, CheckedTrSettings, GramAccumulator, Intercept, MaskBasis, TensorRegression, TrError,
    TrSettings,
};

fn dense(mask: &Mask) -> Mat<f64> {
    let x = mask.to_dense_f64();
    MatRef::from_row_major_slice(&x, mask.height(), mask.width()).to_owned()
}

/// `B_h X B_w + b` on the dense mask.
fn dense_prediction(b_h: MatRef<'_, f64>, b_w: &[f64], b: &[f64], mask: &Mask) -> Vec<f64> {
    let x = dense(mask);
    let xw = &x * MatRef::from_column_major_slice(b_w, b_w.len(), 1);
    let a = b_h * &xw;
    (0..b.len()).map(|j| a[(j, 0)] + b[j]).collect()
}

fn exact_settings(intercept: Intercept) -> TrSettings {
    exact_settings_with(intercept, 1024)
}

fn exact_settings_with(intercept: Intercept, moments_limit: usize) -> TrSettings {
    TrSettings {
        rank_h: ModeRank::Full,
        rank_w: ModeRank::Full,
        als: AlsSettings {
            tol: 1e-12,
            max_iter: 10_000,
            ridge: 0.0,
            coefficient_ridge: 0.0,
            start: AlsStart::Auto,
            moments_limit,
        },
        intercept,
        terms: 1,
    }
}

#[test]
fn a_known_bilinear_model_is_recovered_from_masks() {
    let (h, w, j, n) = (12, 16, 3, 400);
    let mut rng = Rng::new(11);
    let masks = random_masks(&mut rng, n, h, w);
    let b_h = Mat::from_fn(j, h, |_, _| rng.normal());
    let mut b_w: Vec<f64> = (0..w).map(|_| rng.normal()).collect();
    let norm = b_w.iter().map(|v| v * v).sum::<f64>().sqrt();
    b_w.iter_mut().for_each(|v| *v /= norm);
    let offset = [0.5, -1.0, 2.0];
    for (intercept, b, limit) in
        [(Intercept::None, [0.0; 3], 1024), (Intercept::Fitted, offset, 1024), (Intercept::Fitted, offset, 0)]
    {
        let angles =
            Angles::from_rows(j, masks.iter().flat_map(|m| dense_prediction(b_h.as_ref(), &b_w, &b, m)).collect());
        let model = exact_settings_with(intercept, limit).check().unwrap().fit(&masks, &angles).unwrap();
        assert!(model.report().converged, "{intercept:?}");
        assert_eq!((model.report().rank_h, model.report().rank_w), (h, w));
        // Unit-norm B_w with its largest entry positive: compare after fixing the sign.
        let largest = b_w.iter().copied().fold(0.0f64, |m, v| if v.abs() > m.abs() { v } else { m });
        let sign = largest.signum();
        for c in 0..w {
            assert!((model.b_w()[c] - sign * b_w[c]).abs() < 1e-7, "{intercept:?} B_w[{c}]");
        }
        let fitted = model.b_h();
        for a in 0..j {
            for r in 0..h {
                assert!((fitted[(a, r)] - sign * b_h[(a, r)]).abs() < 1e-6, "{intercept:?} B_h[{a},{r}]");
            }
            assert!((model.intercept()[a] - b[a]).abs() < 1e-6, "{intercept:?} b[{a}]");
        }
    }
}

#[test]
fn mask_basis_equals_the_dense_hosvd_factors_and_core() {
    let (h, w, n) = (10, 70, 30);
    let mut rng = Rng::new(5);
    let masks = random_masks(&mut rng, n, h, w);
    let grams = GramAccumulator::from_masks(h, w, &masks).unwrap().finish();
    let (p, q) = (4, 6);
    let basis = MaskBasis::from_grams(&grams, ModeRank::Fixed(p), ModeRank::Fixed(q)).unwrap();
    let data: Vec<f64> = masks.iter().flat_map(Mask::to_dense_f64).collect();
    let y = Tensor::new(&[n, h, w], data).unwrap();
    let tucker = Tucker::hosvd(&y, &[ModeRank::Full, ModeRank::Fixed(p), ModeRank::Fixed(q)]).unwrap();
    for (mode, u) in [(1, basis.u_h()), (2, basis.u_w())] {
        let largest = principal_angles(u, tucker.factor(mode)).into_iter().fold(0.0, f64::max);
        assert!(largest < 1e-8, "mode {mode}: {largest}");
    }
    // With the frame mode untruncated, the projected frames are the slices of
    // Y x_2 U_h^T x_3 U_w^T (the paper's V for N = 1).
    let projected = y.mode_product_transposed(1, basis.u_h()).mode_product_transposed(2, basis.u_w());
    let frames = vistr_tr::project_all(&basis, &masks).unwrap();
    let diff = frames.iter().zip(projected.data()).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(diff < 1e-10, "{diff}");
    // The energy rule on the Gram eigenvalues matches the one on the unfolding.
    let by_energy = MaskBasis::from_grams(&grams, ModeRank::Energy(0.9), ModeRank::Energy(0.9)).unwrap();
    let dense = Tucker::hosvd(&y, &[ModeRank::Full, ModeRank::Energy(0.9), ModeRank::Energy(0.9)]).unwrap();
    assert_eq!(vec![n, by_energy.rank_h(), by_energy.rank_w()], dense.ranks());
    let (kh, kw) = by_energy.kept_shares();
    assert!(kh >= 0.9 && kw >= 0.9);
}

#[test]
fn prediction_matches_the_dense_product_and_batches_agree() {
    let mut rng = Rng::new(9);
    let masks = random_masks(&mut rng, 200, 9, 130);
    let angles = Angles::from_rows(2, (0..200 * 2).map(|_| rng.normal()).collect());
    let settings = TrSettings { rank_h: ModeRank::Fixed(5), rank_w: ModeRank::Fixed(8), ..TrSettings::default() };
    let model = settings.check().unwrap().fit(&masks, &angles).unwrap();
    let batch = model.predict_batch(&masks).unwrap();
    for (i, mask) in masks.iter().enumerate() {
        let one = model.predict(mask).unwrap();
        let dense = dense_prediction(model.b_h().as_ref(), model.b_w(), model.intercept(), mask);
        for k in 0..2 {
            assert!((one[k] - dense[k]).abs() < 1e-10);
            assert!((one[k] - batch.frame(i)[k]).abs() < 1e-12);
        }
    }
    let wrong = model.predict(&Mask::new(9, 129)).unwrap_err();
    assert_eq!(wrong.to_string(), "mask 0 is 9 x 129, expected 9 x 130");
}

#[test]
fn bad_inputs_get_clear_errors() {
    let mut rng = Rng::new(1);
    let masks = random_masks(&mut rng, 20, 6, 8);
    let angles = Angles::from_rows(2, vec![0.1; 20 * 2]);
    let first = |frames: usize| Angles::from_rows(2, angles.as_slice()[..2 * frames].to_vec());
    let settings = TrSettings::default().check().unwrap();
    let err = |r: Result<TensorRegression, TrError>| r.unwrap_err().to_string();

    assert_eq!(err(settings.fit(&masks, &first(19))), "20 masks but 19 frames of angles");
    let mut nan = angles.clone().into_vec();
    nan[13] = f64::NAN;
    assert_eq!(
        err(settings.fit(&masks, &Angles::from_rows(2, nan))),
        "the joint angles has a non-finite value at frame 6, joint 1"
    );
    let mut mixed = masks.clone();
    mixed[4] = Mask::new(6, 9);
    assert_eq!(err(settings.fit(&mixed, &angles)), "mask 4 is 6 x 9, expected 6 x 8");
    assert_eq!(err(settings.fit(&masks[..1], &first(1))), "1 frames are too few to fit 0 parameters; need at least 2");
    let full = exact_settings(Intercept::Fitted);
    assert_eq!(
        err(full.check().unwrap().fit(&masks[..5], &first(5))),
        "5 frames are too few to fit 21 parameters; need at least 11"
    );
    let empty = vec![Mask::new(6, 8); 20];
    assert_eq!(err(settings.fit(&empty, &angles)), "all 20 masks are empty");
    let bad = TrSettings { als: AlsSettings { ridge: -1.0, ..AlsSettings::default() }, ..TrSettings::default() };
    let refused = bad.check().unwrap_err();
    assert!(matches!(refused, TrError::Setting { name: "ridge", value: -1.0, .. }), "{refused}");
    assert_eq!(refused.to_string(), "setting ridge = -1 is invalid: must be finite and >= 0");
}

/// `check` refuses, before any data, what no data can make legal, and says
/// which setting and value.
#[test]
fn check_refuses_bad_settings_before_any_data() {
    let refused = |settings: TrSettings| settings.check().unwrap_err();
    let terms = refused(TrSettings { terms: 0, ..TrSettings::default() });
    assert!(matches!(terms, TrError::Setting { name: "terms", value: 0.0, .. }), "{terms}");
    let fixed = refused(TrSettings { rank_h: ModeRank::Fixed(0), ..TrSettings::default() });
    assert!(matches!(fixed, TrError::Setting { name: "rank_h", value: 0.0, .. }), "{fixed}");
    assert_eq!(fixed.to_string(), "setting rank_h = 0 is invalid: a fixed rank must be at least 1");
    for share in [0.0, 1.5, f64::NAN] {
        let energy = refused(TrSettings { rank_w: ModeRank::Energy(share), ..TrSettings::default() });
        assert!(
            matches!(energy, TrError::Setting { name: "rank_w", value, .. } if value.to_bits() == share.to_bits()),
            "{energy}"
        );
    }
    let over = refused(TrSettings { rank_w: ModeRank::Fixed(2), terms: 3, ..TrSettings::default() });
    assert!(matches!(over, TrError::TermsAboveRankW { terms: 3, rank_w: 2 }), "{over}");
    assert_eq!(
        over.to_string(),
        "setting terms = 3 is invalid: must be at most the fixed mode-w rank Q = 2; lower terms or raise rank_w"
    );
    let tol = refused(TrSettings { als: AlsSettings { tol: 0.0, ..AlsSettings::default() }, ..TrSettings::default() });
    assert!(matches!(tol, TrError::Setting { name: "tol", value: 0.0, .. }), "{tol}");

    let good = TrSettings { rank_w: ModeRank::Fixed(2), terms: 2, ..TrSettings::default() };
    assert_eq!(good.check().unwrap().settings(), &good);
}

#[test]
fn public_types_are_send_and_sync() {
    fn check<T: Send + Sync>() {}
    check::<TensorRegression>();
    check::<MaskBasis>();
    check::<TrSettings>();
    check::<CheckedTrSettings>();
    check::<TrError>();
}
