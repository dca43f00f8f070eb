//! Invariants of the tensor operations and Tucker fits.

use vistr_tensor::faer::Mat;
use vistr_tensor::{HooiSettings, ModeRank, Tensor, TensorError, Tucker, energy_rank};

fn pseudo_random(shape: &[usize], seed: u64) -> Tensor {
    let mut state = seed;
    Tensor::from_fn(shape, |_| {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    })
}

#[test]
fn tucker_factors_are_orthonormal_and_hooi_improves_on_hosvd() {
    let x = pseudo_random(&[7, 6, 5, 4], 1);
    let ranks = vec![ModeRank::Fixed(3), ModeRank::Fixed(2), ModeRank::Fixed(4), ModeRank::Fixed(2)];
    let hosvd = Tucker::hosvd(&x, &ranks).unwrap();
    let hooi = Tucker::hooi(&x, &HooiSettings::new(ranks)).unwrap();
    for model in [&hosvd, &hooi] {
        for u in model.factors() {
            let gram = u.transpose() * u;
            for i in 0..gram.nrows() {
                for j in 0..gram.ncols() {
                    let expected = if i == j { 1.0 } else { 0.0 };
                    assert!((gram[(i, j)] - expected).abs() < 1e-12);
                }
            }
        }
    }
    assert!(hooi.relative_error(&x) <= hosvd.relative_error(&x) + 1e-14);
    assert!(hooi.iterations() >= 1);
    // The HOOI error history is non-increasing and ends at the true error.
    for pair in hooi.error_history().windows(2) {
        assert!(pair[1] <= pair[0] + 1e-12);
    }
    let last = *hooi.error_history().last().unwrap();
    assert!((last - hooi.relative_error(&x)).abs() < 1e-10);
}

#[test]
fn an_exactly_low_rank_tensor_is_reconstructed() {
    let core = pseudo_random(&[2, 3, 2], 2);
    let factors: Vec<Mat<f64>> = [(5, 2), (6, 3), (4, 2)]
        .iter()
        .enumerate()
        .map(|(k, &(n, r))| {
            let f = pseudo_random(&[n, r], 10 + k as u64);
            Mat::from_fn(n, r, |i, j| f.get(&[i, j]))
        })
        .collect();
    let refs: Vec<_> = factors.iter().map(|f| f.as_ref()).collect();
    let x = core.multi_mode_product(&refs, None, false);
    let tucker = Tucker::hosvd(&x, &[ModeRank::Energy(1.0); 3]).unwrap();
    assert_eq!(tucker.ranks(), vec![2, 3, 2]);
    assert!(tucker.relative_error(&x) < 1e-12);
    let full = Tucker::hosvd(&x, &[ModeRank::Full; 3]).unwrap();
    assert_eq!(full.ranks(), vec![5, 6, 4]);
    assert!(full.relative_error(&x) < 1e-12);
}

#[test]
fn vector_product_is_a_matrix_product_with_one_row() {
    let x = pseudo_random(&[3, 4, 5], 3);
    let v: Vec<f64> = (0..4).map(|i| i as f64 - 1.5).collect();
    let as_matrix = x.mode_product(1, Mat::from_fn(1, 4, |_, j| v[j]).as_ref());
    let contracted = x.mode_vector_product(1, &v);
    assert_eq!(contracted.shape(), &[3, 5]);
    assert_eq!(as_matrix.shape(), &[3, 1, 5]);
    for (a, b) in contracted.data().iter().zip(as_matrix.data()) {
        assert!((a - b).abs() < 1e-14);
    }
    let scalar = Tensor::new(&[4], v.clone()).unwrap().mode_vector_product(0, &v);
    assert_eq!(scalar.shape(), &[] as &[usize]);
    assert!((scalar.data()[0] - v.iter().map(|a| a * a).sum::<f64>()).abs() < 1e-14);
}

#[test]
fn bad_inputs_get_clear_errors() {
    assert_eq!(
        Tensor::new(&[2, 3], vec![0.0; 5]).unwrap_err().to_string(),
        "tensor of shape [2, 3] needs 6 elements, got 5"
    );
    let x = pseudo_random(&[3, 4], 4);
    let err = Tucker::hosvd(&x, &[ModeRank::Fixed(2)]).unwrap_err();
    assert_eq!(err, TensorError::RankCount { order: 2, got: 1 });
    let err = Tucker::hosvd(&x, &[ModeRank::Fixed(2), ModeRank::Fixed(5)]).unwrap_err();
    assert_eq!(err.to_string(), "Tucker rank of mode 1 must be in [1, 4], got 5");
    let err = Tucker::hosvd(&x, &[ModeRank::Energy(1.5), ModeRank::Full]).unwrap_err();
    assert_eq!(err.to_string(), "energy share must be in (0, 1], got 1.5");
    let mut bad = x.clone();
    bad.data_mut()[7] = f64::INFINITY;
    assert_eq!(Tucker::hosvd(&bad, &[ModeRank::Full; 2]).unwrap_err(), TensorError::NonFinite { index: 7 });
}

#[test]
fn energy_rank_counts_the_leading_share() {
    assert_eq!(energy_rank(&[1.0, 4.0, 5.0], 0.5), Ok(1));
    assert_eq!(energy_rank(&[1.0, 4.0, 5.0], 0.9), Ok(2));
    assert_eq!(energy_rank(&[1.0, 4.0, 5.0], 0.91), Ok(3));
    assert_eq!(energy_rank(&[1.0, 4.0, 5.0], 1.0), Ok(3));
    assert_eq!(energy_rank(&[0.0, 0.0], 0.95), Ok(1));
    assert_eq!(energy_rank(&[1.0], 0.0), Err(TensorError::EnergyShare(0.0)));
}

#[test]
fn f32_storage_round_trips_and_reduces_in_f64() {
    let x = pseudo_random(&[4, 5], 6);
    let single = x.to_f32();
    assert!((single.frobenius_norm() - x.frobenius_norm()).abs() < 1e-6);
    let back = single.to_f64();
    assert!(back.distance(&x) < 1e-6);
    let unfolded = single.unfold(1);
    assert_eq!(Tensor::fold(unfolded.as_ref(), 1, single.shape()), single);
}

#[test]
fn principal_angles_resolve_small_rotations() {
    use vistr_tensor::principal_angles;
    // span(e1, e2) against the same plane rotated by 1e-9 out of e2 towards e3.
    let t = 1e-9f64;
    let a = Mat::from_fn(4, 2, |i, j| if i == j { 1.0 } else { 0.0 });
    let b = Mat::from_fn(4, 2, |i, j| match (i, j) {
        (0, 0) => 1.0,
        (1, 1) => t.cos(),
        (2, 1) => t.sin(),
        _ => 0.0,
    });
    let angles = principal_angles(a.as_ref(), b.as_ref());
    assert!(angles[0].abs() < 1e-15);
    assert!((angles[1] - t).abs() < 1e-15, "{angles:?}");
    let c = Mat::from_fn(4, 1, |i, _| if i == 3 { 2.0 } else { 0.0 });
    let angles = principal_angles(a.as_ref(), c.as_ref());
    assert!((angles[0] - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
}
