//! Golden values from `fixtures/gp/make_golden.py` (numpy 2.4 / scipy 1.17:
//! dense inverses, the Kronecker form through `scipy.stats`, direct solves).
//! Relative tolerance 1e-8 throughout.

use faer::Mat;
use serde_json::Value;
use vistr_gp::gaussian::IidSettings;
use vistr_gp::{
    Centered, Hyperparameters, KernelFamily, LikelihoodMethod, MatrixNormal, Mvgp, MvgpParameters, OneStepConfig,
    OneStepPredictor, Window, chi2_threshold, profiled_log_likelihood_with,
};

fn golden() -> Value {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/gp/golden.json");
    let text = std::fs::read_to_string(path).expect("read fixtures/gp/golden.json");
    serde_json::from_str(&text).expect("parse golden.json")
}

fn mat(v: &Value) -> Mat<f64> {
    let rows = v.as_array().expect("matrix rows");
    let cols = rows[0].as_array().expect("matrix row").len();
    Mat::from_fn(rows.len(), cols, |i, j| rows[i][j].as_f64().expect("number"))
}

fn vec(v: &Value) -> Vec<f64> {
    v.as_array().expect("vector").iter().map(|x| x.as_f64().expect("number")).collect()
}

#[track_caller]
fn close(got: f64, want: f64, what: &str) {
    let tol = 1e-8 * want.abs().max(1e-3);
    assert!((got - want).abs() <= tol, "{what}: got {got:.15e}, want {want:.15e}");
}

fn family(name: &str) -> KernelFamily {
    match name {
        "se" => KernelFamily::SquaredExponential,
        "m32" => KernelFamily::Matern32,
        "m52" => KernelFamily::Matern52,
        other => panic!("unknown family {other}"),
    }
}

fn hyper(g: &Value) -> Hyperparameters {
    Hyperparameters {
        length_scale: g["hyper"]["length_scale"].as_f64().unwrap(),
        noise_variance: g["hyper"]["noise_variance"].as_f64().unwrap(),
    }
}

#[test]
fn profiled_likelihood_sigma_and_gradient_match_numpy() {
    let g = golden();
    let reps: Vec<Mat<f64>> = g["replications"].as_array().unwrap().iter().map(mat).collect();
    let data = Centered::empirical(&reps).unwrap();
    // Both the Levinson path (the default) and the dense reference.
    for (name, method) in ["se", "m32", "m52"]
        .into_iter()
        .flat_map(|name| [(name, LikelihoodMethod::Auto), (name, LikelihoodMethod::Dense)])
    {
        let want = &g["likelihood"][name];
        let got =
            profiled_log_likelihood_with(&data, family(name), 1.0, hyper(&g), &Default::default(), method).unwrap();
        assert!(got.jitter <= 0.0, "jitter {} added", got.jitter);
        if method == LikelihoodMethod::Auto {
            assert_eq!(got.method, LikelihoodMethod::Levinson);
        }
        close(got.log_likelihood, want["log_likelihood"].as_f64().unwrap(), name);
        let sigma = mat(&want["sigma"]);
        for i in 0..3 {
            for j in 0..3 {
                close(got.sigma[(i, j)], sigma[(i, j)], "Sigma-hat");
            }
        }
        let grad = vec(&want["gradient"]);
        close(got.gradient[0], grad[0], "dL/dlog l");
        close(got.gradient[1], grad[1], "dL/dlog s2");
    }
}

#[test]
fn one_step_predictive_matches_numpy() {
    let g = golden();
    let mean = mat(&g["model_mean"]);
    let sigma = mat(&g["model_sigma"]);
    let cycle = mat(&g["cycle"]);
    for name in ["se", "m52"] {
        let model = Mvgp::new(MvgpParameters {
            family: family(name),
            hyperparameters: hyper(&g),
            step: 1.0,
            mean: mean.clone(),
            sigma: sigma.clone(),
        })
        .unwrap();
        for (key, window) in [("all", Window::All), ("last5", Window::Last(5)), ("prior", Window::Last(0))] {
            let config = OneStepConfig { window, ..Default::default() };
            let mut p = model.one_step(&config).unwrap();
            for (t, want) in g["one_step"][name][key].as_array().unwrap().iter().enumerate() {
                let pred = p.predict().unwrap();
                let what = format!("{name}/{key} frame {t}");
                for (a, b) in pred.mean.iter().zip(vec(&want["mean"])) {
                    close(*a, b, &what);
                }
                close(pred.omega, want["omega"].as_f64().unwrap(), &what);
                let r: Vec<f64> = (0..3).map(|j| cycle[(t, j)]).collect();
                let s = p.step(&r).unwrap();
                close(s.mahalanobis, want["g"].as_f64().unwrap(), &what);
                close(s.half_log_det, want["half_log_det"].as_f64().unwrap(), &what);
                close(s.nll, want["nll"].as_f64().unwrap(), &what);
            }
            // One frame past the grid is refused without extra frames.
            assert!(p.step(&[0.0; 3]).is_err());
        }
    }
}

#[test]
fn matrix_normal_matches_scipy() {
    let g = golden();
    let m = &g["matrix_normal"];
    let mn = MatrixNormal::new(mat(&m["mean"]), mat(&m["row_cov"]).as_ref(), mat(&m["col_cov"]).as_ref()).unwrap();
    close(mn.log_density(mat(&m["x"]).as_ref()), m["log_density"].as_f64().unwrap(), "matrix normal");
}

#[test]
fn iid_baseline_matches_numpy() {
    let g = golden();
    let reps: Vec<Mat<f64>> = g["replications"].as_array().unwrap().iter().map(mat).collect();
    let iid = IidSettings::default().check().unwrap().fit(&reps).unwrap();
    for (a, b) in iid.mean().iter().zip(vec(&g["iid"]["mean"])) {
        close(*a, b, "m1");
    }
    let s1 = mat(&g["iid"]["sigma"]);
    let got = iid.sigma();
    for i in 0..3 {
        for j in 0..3 {
            close(got[(i, j)], s1[(i, j)], "Sigma1");
        }
    }
    let cycle = mat(&g["cycle"]);
    let mut p = iid.one_step(&OneStepConfig::default()).unwrap();
    let mut last = None;
    for t in 0..8 {
        let r: Vec<f64> = (0..3).map(|j| cycle[(t, j)]).collect();
        last = Some(p.step(&r).unwrap());
    }
    close(last.unwrap().mahalanobis, g["iid"]["g_frame7"].as_f64().unwrap(), "iid g_7");
    close(chi2_threshold(0.005, 6).unwrap(), g["chi2_isf_0.005_6"].as_f64().unwrap(), "chi2 quantile");
}
