//! Properties of the one-step predictors and the trait both models share.

mod common;

use faer::Mat;
use vistr_gp::gaussian::{IidGaussian, IidSettings};
use vistr_gp::{
    Centered, GpError, Hyperparameters, KernelFamily, Metrics, MvgpSettings, OneStepConfig, OneStepPredictor,
    ResidualModel, Window, profiled_log_likelihood, score_cycle,
};

fn hyper() -> Hyperparameters {
    Hyperparameters { length_scale: 8.0, noise_variance: 0.05 }
}

fn cfg(window: Window) -> OneStepConfig {
    OneStepConfig { window, ..Default::default() }
}

#[test]
fn a_window_as_long_as_the_cycle_is_the_full_conditional() {
    let model = common::truth(KernelFamily::SquaredExponential, hyper(), 120, 3);
    let cycle = common::sample(&model, 1, 4).remove(0);
    let mut all = model.one_step(&cfg(Window::All)).unwrap();
    let mut long = model.one_step(&cfg(Window::Last(500))).unwrap();
    let a = score_cycle(&mut all, cycle.as_ref()).unwrap();
    let b = score_cycle(&mut long, cycle.as_ref()).unwrap();
    for (x, y) in a.iter().zip(&b) {
        assert!((x.mahalanobis - y.mahalanobis).abs() < 1e-9 * x.mahalanobis.max(1.0));
    }
}

#[test]
fn a_window_of_several_length_scales_is_close_to_the_full_conditional() {
    let model = common::truth(KernelFamily::SquaredExponential, hyper(), 200, 3);
    let cycle = common::sample(&model, 1, 5).remove(0);
    let full = model.one_step(&cfg(Window::All)).unwrap();
    let w50 = model.one_step(&cfg(Window::Last(50))).unwrap();
    // Same variance factor once the window is full, to 6 digits.
    let (of, ow) = (full.table().omega(199), w50.table().omega(50));
    assert!((of - ow).abs() < 1e-5 * of, "{of} vs {ow}");
    let mut full = full;
    let mut w50 = w50;
    let a = Metrics::from_scores(&score_cycle(&mut full, cycle.as_ref()).unwrap()).unwrap();
    let b = Metrics::from_scores(&score_cycle(&mut w50, cycle.as_ref()).unwrap()).unwrap();
    assert!((a.nll - b.nll).abs() < 1e-3, "{a:?} vs {b:?}");
}

#[test]
fn conditioning_sharpens_the_prior_predictive() {
    let model = common::truth(KernelFamily::Matern52, hyper(), 100, 2);
    let prior = model.one_step(&cfg(Window::Last(0))).unwrap();
    let cond = model.one_step(&cfg(Window::Last(10))).unwrap();
    let k = model.kernel();
    assert!((prior.table().omega(0) - k.observation_variance()).abs() < 1e-14);
    // More frames conditioned on never increase the predictive variance.
    for order in 1..=10 {
        assert!(cond.table().omega(order) <= cond.table().omega(order - 1) + 1e-15);
    }
    assert!(cond.table().omega(10) < 0.5 * prior.table().omega(0));
}

#[test]
fn extra_frames_hold_the_last_mean_and_then_stop() {
    let model = common::truth(KernelFamily::SquaredExponential, hyper(), 30, 2);
    let mut p =
        model.one_step(&OneStepConfig { window: Window::Last(0), extra_frames: 3, ..Default::default() }).unwrap();
    let zero = [0.0, 0.0];
    for _ in 0..30 {
        p.step(&zero).unwrap();
    }
    for _ in 0..3 {
        let pred = p.predict().unwrap();
        assert_eq!(pred.mean.as_slice(), model.mean_at(29));
        p.step(&zero).unwrap();
    }
    assert_eq!(p.step(&zero).unwrap_err(), GpError::FrameOutOfRange { frame: 33, horizon: 33 });
    assert_eq!(p.step(&[0.0]).unwrap_err(), GpError::DimensionMismatch { expected: 2, got: 1 });
}

#[test]
fn both_models_serve_the_detector_through_one_trait() {
    let truth = common::truth(KernelFamily::SquaredExponential, hyper(), 150, 3);
    let train = common::sample(&truth, 6, 8);
    let mvgp = MvgpSettings::default().check().unwrap().fit(&train).unwrap();
    let iid = IidSettings::default().check().unwrap().fit(&train).unwrap();
    let models: Vec<Box<dyn ResidualModel>> = vec![Box::new(mvgp), Box::new(iid)];
    let cycle = common::sample(&truth, 1, 9).remove(0);
    let mut nll = Vec::new();
    for m in &models {
        let mut p = m.predictor(&cfg(Window::Last(40))).unwrap();
        assert_eq!(p.joints(), 3);
        let scores = score_cycle(p.as_mut(), cycle.as_ref()).unwrap();
        nll.push(Metrics::from_scores(&scores).unwrap());
    }
    // The temporal model predicts a smooth process far better than i.i.d.
    assert!(nll[0].nll < nll[1].nll - 1.0, "{nll:?}");
    assert!(nll[0].log_vol < nll[1].log_vol, "{nll:?}");
}

#[test]
fn predictors_are_send_and_models_send_sync() {
    fn send<T: Send>() {}
    fn send_sync<T: Send + Sync>() {}
    send::<vistr_gp::MvgpPredictor>();
    send::<vistr_gp::gaussian::IidPredictor>();
    send_sync::<vistr_gp::Mvgp>();
    send_sync::<vistr_gp::gaussian::IidGaussian>();
}

#[test]
fn near_singular_kernel_gets_reported_jitter() {
    // A length scale far beyond the grid with no noise to speak of: K' is
    // numerically of rank one or two, so the plain Cholesky fails.
    let reps: Vec<Mat<f64>> =
        (0..3).map(|i| Mat::from_fn(200, 2, |t, j| ((t + 7 * i + j) as f64 / 30.0).sin())).collect();
    let data = Centered::empirical(&reps).unwrap();
    let p = profiled_log_likelihood(
        &data,
        KernelFamily::SquaredExponential,
        1.0,
        Hyperparameters { length_scale: 1e4, noise_variance: 1e-300 },
        &Default::default(),
    )
    .unwrap();
    assert!(p.jitter > 0.0, "expected jitter, got {}", p.jitter);
}

#[test]
fn bad_settings_are_named() {
    let err = MvgpSettings { step: -1.0, ..Default::default() }.check().unwrap_err();
    assert_eq!(err, GpError::InvalidSetting { name: "step", value: -1.0, reason: "must be finite and positive" });
    assert_eq!(err.to_string(), "invalid setting `step`: must be finite and positive (got -1)");
    let err =
        MvgpSettings::default().check().unwrap().fit(&[Mat::<f64>::zeros(10, 2), Mat::<f64>::zeros(9, 2)]).unwrap_err();
    assert_eq!(err, GpError::ReplicationShape { replication: 1, expected: (10, 2), got: (9, 2) });
    assert!(err.to_string().starts_with("replication 1 is 9x2, replication 0 is 10x2"), "{err}");
    let err = MvgpSettings::default().check().unwrap().fit(&[Mat::<f64>::zeros(10, 2)]).unwrap_err();
    assert_eq!(err, GpError::TooFewReplications { got: 1, need: 2 });
}

#[cfg(feature = "serde")]
#[test]
fn fitted_models_round_trip_through_serde() {
    let truth = common::truth(KernelFamily::SquaredExponential, hyper(), 60, 2);
    let train = common::sample(&truth, 4, 3);
    let mvgp = MvgpSettings::default().check().unwrap().fit(&train).unwrap();
    // serde_json's default float parser may be one ulp off, hence tolerances.
    let back: vistr_gp::Mvgp = serde_json::from_str(&serde_json::to_string(&mvgp).unwrap()).unwrap();
    assert!((&back.sigma() - &mvgp.sigma()).norm_max() < 1e-14);
    assert!((&back.mean() - &mvgp.mean()).norm_max() < 1e-14);
    let (a, b) = (back.hyperparameters(), mvgp.hyperparameters());
    assert!((a.length_scale / b.length_scale - 1.0).abs() < 1e-14);
    assert!((a.noise_variance / b.noise_variance - 1.0).abs() < 1e-14);
    assert_eq!(back.report().unwrap().iterations, mvgp.report().unwrap().iterations);
    assert_eq!(back.family(), mvgp.family());
    let iid = IidSettings::default().check().unwrap().fit(&train).unwrap();
    let back: IidGaussian = serde_json::from_str(&serde_json::to_string(&iid).unwrap()).unwrap();
    assert!((&back.sigma() - &iid.sigma()).norm_max() < 1e-14);
    assert_eq!(back.samples(), iid.samples());
}

#[test]
fn a_skipped_frame_restarts_the_conditioning_set() {
    let model = common::truth(KernelFamily::SquaredExponential, hyper(), 120, 3);
    let cycle = common::sample(&model, 1, 6).remove(0);
    let row = |t: usize| (0..3).map(|c| cycle[(t, c)]).collect::<Vec<f64>>();
    let mut gapped = model.one_step(&cfg(Window::All)).unwrap();
    for t in 0..40 {
        gapped.step(&row(t)).unwrap();
    }
    gapped.skip().unwrap();
    // Right after the gap: the prior predictive of frame 41.
    let prior = model.one_step(&cfg(Window::Last(0))).unwrap();
    let first = gapped.predict().unwrap();
    assert_eq!(first.frame, 41);
    assert_eq!(first.mean.as_slice(), model.mean_at(41));
    assert!((first.omega - prior.table().omega(0) * prior.omega_scale()).abs() < 1e-12);
    // k frames after the gap: the same as a window of k on the same history.
    for k in 1..=12 {
        gapped.step(&row(40 + k)).unwrap();
        let mut window = model.one_step(&cfg(Window::Last(k))).unwrap();
        for t in 0..=(40 + k) {
            window.step(&row(t)).unwrap();
        }
        let (a, b) = (gapped.predict().unwrap(), window.predict().unwrap());
        assert_eq!(a.frame, b.frame);
        assert!((a.omega - b.omega).abs() < 1e-12, "k = {k}");
        for (x, y) in a.mean.iter().zip(&b.mean) {
            assert!((x - y).abs() < 1e-12, "k = {k}: {x} vs {y}");
        }
    }
    // The i.i.d. predictor only advances its frame counter.
    let iid = IidSettings::default().check().unwrap().fit(&common::sample(&model, 3, 7)).unwrap();
    let mut p = iid.one_step(&OneStepConfig::default()).unwrap();
    p.skip().unwrap();
    assert_eq!(p.next_frame(), 1);
}

#[test]
fn a_state_of_another_predictor_is_refused_with_its_sizes() {
    let model = common::truth(KernelFamily::SquaredExponential, hyper(), 30, 2);
    let mut mvgp = model.one_step(&cfg(Window::Last(4))).unwrap();
    let iid = IidSettings::default().check().unwrap().fit(&common::sample(&model, 3, 7)).unwrap();
    let mut p = iid.one_step(&OneStepConfig::default()).unwrap();
    let state = mvgp.state();
    let err = p.restore(state.clone()).unwrap_err();
    assert_eq!(err, GpError::StateMismatch { frame: 0, observed: 0, history: 16, horizon: None, expected_history: 0 });
    assert_eq!(
        err.to_string(),
        "a predictor state at frame 0 (0 observed) with 16 history values does not fit a predictor with 0 history values"
    );
    let err = mvgp.restore(p.state()).unwrap_err();
    assert_eq!(
        err.to_string(),
        "a predictor state at frame 0 (0 observed) with 0 history values does not fit a predictor of horizon 30 \
         with 16 history values"
    );
    assert!(mvgp.restore(state).is_ok());
}
