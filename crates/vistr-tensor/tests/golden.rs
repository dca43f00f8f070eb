//! Golden tests against numpy + TensorLy (fixtures/tensor/make_golden.py).

use serde_json::Value;
use vistr_tensor::faer::{Mat, MatRef};
use vistr_tensor::{HooiSettings, ModeRank, Tensor, Tucker, principal_angles};

const GOLDEN: &str = include_str!("../../../fixtures/tensor/golden.json");

fn cases() -> Vec<Value> {
    let golden: Value = serde_json::from_str(GOLDEN).expect("golden.json parses");
    golden["cases"].as_array().expect("cases").clone()
}

fn numbers(v: &Value) -> Vec<f64> {
    v.as_array().expect("array").iter().map(|x| x.as_f64().expect("number")).collect()
}

fn tensor(v: &Value) -> Tensor {
    let shape: Vec<usize> = numbers(&v["shape"]).iter().map(|&s| s as usize).collect();
    Tensor::new(&shape, numbers(&v["data"])).expect("consistent golden tensor")
}

fn matrix(v: &Value) -> Mat<f64> {
    let t = tensor(v);
    assert_eq!(t.order(), 2);
    MatRef::from_row_major_slice(t.data(), t.shape()[0], t.shape()[1]).to_owned()
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

fn row_major(m: MatRef<'_, f64>) -> Vec<f64> {
    (0..m.nrows()).flat_map(|i| (0..m.ncols()).map(move |j| m[(i, j)])).collect()
}

#[test]
fn unfold_and_fold_match_tensorly() {
    let mut checked = 0;
    for case in cases() {
        let x = tensor(&case["x"]);
        for (mode, expected) in case["unfoldings"].as_array().unwrap().iter().enumerate() {
            let unfolded = x.unfold(mode);
            let expected = matrix(expected);
            assert_eq!((unfolded.nrows(), unfolded.ncols()), (expected.nrows(), expected.ncols()));
            assert!(max_abs_diff(&row_major(unfolded.as_ref()), &row_major(expected.as_ref())) == 0.0);
            let folded = Tensor::fold(unfolded.as_ref(), mode, x.shape());
            assert_eq!(folded, x);
            checked += 1;
        }
    }
    assert_eq!(checked, 4);
}

#[test]
fn mode_products_and_norms_match_tensorly() {
    for case in cases() {
        let x = tensor(&case["x"]);
        let u = matrix(&case["mode1_matrix"]);
        let product = x.mode_product(1, u.as_ref());
        let expected = tensor(&case["mode1_product"]);
        assert_eq!(product.shape(), expected.shape());
        assert!(max_abs_diff(product.data(), expected.data()) < 1e-12);

        let v = numbers(&case["mode2_vector"]);
        let contracted = x.mode_vector_product(2, &v);
        let expected = tensor(&case["mode2_vector_product"]);
        assert_eq!(contracted.shape(), expected.shape());
        assert!(max_abs_diff(contracted.data(), expected.data()) < 1e-12);

        let norm = case["norm"].as_f64().unwrap();
        assert!((x.frobenius_norm() - norm).abs() < 1e-12 * norm);
        let other = tensor(&case["other"]);
        let inner = case["inner_with_other"].as_f64().unwrap();
        assert!((x.inner(&other) - inner).abs() < 1e-11);

        // f32 storage gives the same products to single precision.
        let u32 = Mat::from_fn(u.nrows(), u.ncols(), |i, j| u[(i, j)] as f32);
        let single = x.to_f32().mode_product(1, u32.as_ref());
        assert!(max_abs_diff(single.to_f64().data(), product.data()) < 1e-4);
    }
}

#[test]
fn energy_ranks_match_numpy() {
    for case in cases() {
        let x = tensor(&case["x"]);
        for (share, key) in [(0.90, "energy_ranks_90"), (0.99, "energy_ranks_99")] {
            let expected: Vec<usize> = numbers(&case[key]).iter().map(|&r| r as usize).collect();
            let tucker = Tucker::hosvd(&x, &vec![ModeRank::Energy(share); x.order()]).unwrap();
            assert_eq!(tucker.ranks(), expected, "{} at {share}", case["name"]);
        }
    }
}

fn fixed(case: &Value) -> Vec<ModeRank> {
    numbers(&case["ranks"]).iter().map(|&r| ModeRank::Fixed(r as usize)).collect()
}

fn assert_same_subspaces(tucker: &Tucker, expected: &Value, tol: f64, name: &str) {
    for (mode, f) in expected.as_array().unwrap().iter().enumerate() {
        let angles = principal_angles(tucker.factor(mode), matrix(f).as_ref());
        let largest = angles.iter().copied().fold(0.0, f64::max);
        assert!(largest < tol, "{name}: mode {mode} largest principal angle {largest}");
    }
}

#[test]
fn hosvd_matches_tensorly() {
    for case in cases() {
        let x = tensor(&case["x"]);
        let name = case["name"].as_str().unwrap();
        let tucker = Tucker::hosvd(&x, &fixed(&case)).unwrap();
        let expected = case["hosvd_rel_error"].as_f64().unwrap();
        assert!((tucker.relative_error(&x) - expected).abs() < 1e-10, "{name}");
        assert_same_subspaces(&tucker, &case["hosvd_factors"], 1e-7, name);
    }
}

#[test]
fn hooi_matches_tensorly() {
    for case in cases() {
        let x = tensor(&case["x"]);
        let name = case["name"].as_str().unwrap();
        let tucker = Tucker::hooi(&x, &HooiSettings::new(fixed(&case))).unwrap();
        let expected = case["hooi_rel_error"].as_f64().unwrap();
        let got = tucker.relative_error(&x);
        assert!((got - expected).abs() < 1e-7, "{name}: {got} vs TensorLy {expected}");
        // HOOI never does worse than its HOSVD start.
        let hosvd = case["hosvd_rel_error"].as_f64().unwrap();
        assert!(got <= hosvd + 1e-12, "{name}");
        assert_same_subspaces(&tucker, &case["hooi_factors"], 1e-4, name);
    }
}
