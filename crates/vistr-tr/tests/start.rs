//! The ALS start (`AlsSettings::start`, issue 16): `AlsStart::Leading`
//! (`c^r = e_r`) recovers a rank-2 model as the least-squares start does,
//! for one term it is the paper's start, so it changes nothing there, and
//! for three terms it starts elsewhere and still descends.

mod common;

use common::{Rng, relative_error};
use faer::{Mat, MatRef};
use vistr_tr::{AlsSettings, AlsStart, BilinearProblem, Intercept, ModeRank, SyntheticArm, TrSettings};

#[test]
fn both_starts_recover_a_rank_two_coefficient_tensor() {
    let (n, p, q, j) = (300, 4, 5, 3);
    let mut rng = Rng::new(31);
    let frames: Vec<f64> = (0..n * p * q).map(|_| rng.normal()).collect();
    let c_h: Vec<Mat<f64>> = (0..2).map(|_| Mat::from_fn(j, p, |_, _| rng.normal())).collect();
    let c: Vec<Vec<f64>> = (0..2).map(|_| (0..q).map(|_| rng.normal()).collect()).collect();
    let truth = Mat::from_fn(j, p * q, |k, ia| (0..2).map(|r| c_h[r][(k, ia / q)] * c[r][ia % q]).sum::<f64>());
    let clean = MatRef::from_row_major_slice(&frames, n, p * q) * truth.transpose();
    let targets: Vec<f64> = (0..n * j).map(|k| clean[(k / j, k % j)] + 0.01 * rng.normal()).collect();
    let problem = BilinearProblem { frames: &frames, targets: &targets, p, q, joints: j };
    for start in [AlsStart::Auto, AlsStart::Leading] {
        for moments_limit in [1024, 0] {
            let settings =
                AlsSettings { tol: 1e-10, max_iter: 100_000, start, moments_limit, ..AlsSettings::default() };
            let fit = settings.solve_terms(&problem, 2).unwrap();
            assert!(fit.converged, "{start:?}, engine {moments_limit}");
            let error = relative_error(fit.coefficients().as_ref(), truth.as_ref());
            assert!(error < 2e-3, "{start:?}, engine {moments_limit}: W off the truth by {error}");
        }
    }
}

#[test]
fn with_one_term_the_leading_start_is_the_papers_and_changes_nothing() {
    let arm = SyntheticArm { height: 40, width: 56, joints: 3, cycle_length: 150, seed: 9 };
    let (masks, angles) = arm.run(0);
    let fit = |start| {
        let settings = TrSettings {
            rank_h: ModeRank::Energy(0.99),
            rank_w: ModeRank::Energy(0.99),
            als: AlsSettings { start, ..AlsSettings::default() },
            intercept: Intercept::Fitted,
            terms: 1,
        };
        settings.check().unwrap().fit(&masks, &angles).unwrap()
    };
    let (auto, leading) = (fit(AlsStart::Auto), fit(AlsStart::Leading));
    assert_eq!(auto.report().objective, leading.report().objective);
    assert_eq!(auto.c_w(), leading.c_w());
}

#[test]
fn with_three_terms_the_two_starts_begin_apart() {
    // The least-squares start is the unconstrained fit's leading subspace,
    // e_r is not: on the synthetic arm the first sweeps differ (so the
    // setting reaches the loop) and the objective still never increases.
    // (Here the two also end in different local minima, 0.120 and 0.110:
    // the landscape issue 16 is about.)
    let arm = SyntheticArm { height: 40, width: 56, joints: 3, cycle_length: 150, seed: 9 };
    let (masks, angles) = arm.run(0);
    let fit = |start| {
        let settings = TrSettings {
            rank_h: ModeRank::Energy(0.99),
            rank_w: ModeRank::Energy(0.99),
            als: AlsSettings { start, max_iter: 20_000, ..AlsSettings::default() },
            intercept: Intercept::Fitted,
            terms: 3,
        };
        settings.check().unwrap().fit(&masks, &angles).unwrap()
    };
    let (auto, leading) = (fit(AlsStart::Auto), fit(AlsStart::Leading));
    let (a, l) = (&auto.report().objective, &leading.report().objective);
    assert!((a[0] - l[0]).abs() > 1e-6 * a[0].abs(), "first sweeps {} and {}", a[0], l[0]);
    common::assert_never_increases(l, "leading start, R = 3");
    assert!(leading.report().converged);
}
