//! How cost grows with the cycle length T, the mask size H x W and the
//! number of fit runs N: each hot path timed at three or more sizes, with
//! the exponent of a least-squares fit of log time on log size.
//! `cargo xtask scaling` prints the Markdown table of `docs/performance.md`.

use std::time::Instant;

use faer::Mat;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use vistr_data::Angles;
use vistr_detect::{DetectorSettings, FrameInput, ModelInfo, TrainingRun};
use vistr_gp::{
    Hyperparameters, KernelFamily, Mvgp, MvgpParameters, MvgpSettings, OneStepConfig, OneStepPredictor as _, Window,
};
use vistr_tr::{SyntheticArm, TrSettings};

/// The median of `reps` timings of `f`, seconds.
fn time(reps: usize, mut f: impl FnMut()) -> f64 {
    f();
    let mut t: Vec<f64> = (0..reps)
        .map(|_| {
            let started = Instant::now();
            f();
            started.elapsed().as_secs_f64()
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

/// The slope of log `y` on log `x`.
fn exponent(points: &[(f64, f64)]) -> f64 {
    let n = points.len() as f64;
    let (lx, ly): (Vec<f64>, Vec<f64>) = points.iter().map(|&(x, y)| (x.ln(), y.ln())).unzip();
    let (mx, my) = (lx.iter().sum::<f64>() / n, ly.iter().sum::<f64>() / n);
    let sxy: f64 = lx.iter().zip(&ly).map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = lx.iter().map(|x| (x - mx).powi(2)).sum();
    sxy / sxx
}

fn residual_cycles(n: usize, t: usize, j: usize) -> Vec<Mat<f64>> {
    let sigma = Mat::from_fn(j, j, |r, c| if r == c { 1.0 } else { 0.2 });
    let mean = Mat::from_fn(t, j, |r, c| ((r as f64) / 40.0 + c as f64).sin());
    let hyper = Hyperparameters { length_scale: 15.0, noise_variance: 0.05 };
    let truth = Mvgp::new(MvgpParameters {
        family: KernelFamily::SquaredExponential,
        hyperparameters: hyper,
        step: 1.0,
        mean,
        sigma,
    })
    .expect("a valid model");
    let dist = truth.distribution().expect("its distribution");
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    (0..n).map(|_| dist.sample(&mut rng)).collect()
}

fn arm(height: usize, width: usize, cycle_length: usize) -> SyntheticArm {
    SyntheticArm { height, width, joints: 6, cycle_length, seed: 7 }
}

fn runs(arm: &SyntheticArm, n: usize) -> Vec<TrainingRun> {
    (0..n)
        .map(|k| {
            let (masks, reported) = arm.run(k);
            TrainingRun { id: format!("run-{k}"), masks, reported }
        })
        .collect()
}

struct Row {
    what: &'static str,
    varies: &'static str,
    points: Vec<(f64, f64)>,
    unit: &'static str,
    scale: f64,
    expected: &'static str,
}

/// Measures every row and prints the table.
pub fn run() -> Result<(), String> {
    let mut rows = Vec::new();
    let sizes = [(120, 160), (240, 320), (480, 640)];

    eprintln!("tensor regression: fit and prediction against H x W, fit against N");
    let mut fit_hw = Vec::new();
    let mut predict_hw = Vec::new();
    for (h, w) in sizes {
        let arm = arm(h, w, 200);
        let data = runs(&arm, 4);
        let masks: Vec<_> = data.iter().flat_map(|r| r.masks.iter().cloned()).collect();
        let angles = Angles::from_frames(6, data.iter().flat_map(|r| r.reported.rows()));
        let mut model = None;
        fit_hw.push((
            (h * w) as f64,
            time(3, || model = Some(TrSettings::default().check().unwrap().fit(&masks, &angles).unwrap())),
        ));
        let model = model.unwrap();
        let mut out = vec![0.0; 6];
        let t = time(7, || {
            for m in &masks {
                model.predict_into(m, &mut out).unwrap();
            }
        });
        predict_hw.push(((h * w) as f64, t / masks.len() as f64));
    }
    rows.push(Row {
        what: "TR fit (4 runs of 200 frames)",
        varies: "H x W",
        points: fit_hw,
        unit: "s",
        scale: 1.0,
        expected: "1 (one pass over the pixels per frame; the H x H and W x W eigenproblems are small at these sizes)",
    });
    rows.push(Row {
        what: "TR prediction",
        varies: "H x W",
        points: predict_hw,
        unit: "µs/frame",
        scale: 1e6,
        expected: "1 (a pass over the mask's set pixels)",
    });

    let arm_n = arm(480, 640, 634);
    let all = runs(&arm_n, 16);
    let mut fit_n = Vec::new();
    for n in [4, 8, 16] {
        let masks: Vec<_> = all[..n].iter().flat_map(|r| r.masks.iter().cloned()).collect();
        let angles = Angles::from_frames(6, all[..n].iter().flat_map(|r| r.reported.rows()));
        fit_n.push((n as f64, time(3, || drop(TrSettings::default().check().unwrap().fit(&masks, &angles).unwrap()))));
    }
    rows.push(Row {
        what: "TR fit (480 x 640, 634 frames a run)",
        varies: "N",
        points: fit_n,
        unit: "s",
        scale: 1.0,
        expected: "1 (Gram sums and projection are per frame)",
    });

    eprintln!("MVGP: fit against T and N, one-step prediction against T");
    let settings = MvgpSettings::default().check().map_err(|e| e.to_string())?;
    let mut fit_t = Vec::new();
    let mut step_t = Vec::new();
    for t in [160, 320, 640, 1280] {
        let cycles = residual_cycles(10, t, 6);
        fit_t.push((t as f64, time(3, || drop(settings.fit(&cycles).unwrap()))));
        let model = settings.fit(&cycles).unwrap();
        let mut predictor =
            model.one_step(&OneStepConfig { window: Window::All, ..Default::default() }).map_err(|e| e.to_string())?;
        let rows_t: Vec<Vec<f64>> = (0..t).map(|r| (0..6).map(|c| cycles[0][(r, c)]).collect()).collect();
        let per_cycle = time(3, || {
            predictor.reset();
            for row in &rows_t {
                predictor.step(row).unwrap();
            }
        });
        step_t.push((t as f64, per_cycle / t as f64));
    }
    rows.push(Row {
        what: "MVGP fit (N = 10, J = 6)",
        varies: "T",
        points: fit_t,
        unit: "s",
        scale: 1.0,
        expected: "2 (Levinson–Durbin; a dense Cholesky would be 3)",
    });
    rows.push(Row {
        what: "one-step prediction, window = the whole cycle",
        varies: "T",
        points: step_t,
        unit: "µs/frame",
        scale: 1e6,
        expected: "1 (a dot product with precomputed weights of length ≤ T)",
    });
    let mut fit_n = Vec::new();
    for n in [5, 10, 20, 40] {
        let cycles = residual_cycles(n, 634, 6);
        fit_n.push((n as f64, time(3, || drop(settings.fit(&cycles).unwrap()))));
    }
    rows.push(Row {
        what: "MVGP fit (T = 634, J = 6)",
        varies: "N",
        points: fit_n,
        unit: "s",
        scale: 1.0,
        expected: "≤ 1 (the data enter through sums over runs)",
    });

    eprintln!("detector: per-frame cost against H x W");
    let mut stream_hw = Vec::new();
    for (h, w) in sizes {
        let arm = arm(h, w, 200);
        let data = runs(&arm, 4);
        let info = ModelInfo {
            robot: "synthetic".into(),
            joints: (0..6).map(|k| format!("j{k}")).collect(),
            fps: 30.0,
            height: h,
            width: w,
            object_ids: None,
        };
        let detector = DetectorSettings::paper().fit(info, &data, &|_, _, _| {}).map_err(|e| e.to_string())?;
        let (masks, angles) = arm.run(9);
        let t = time(3, || {
            let mut stream = detector.stream();
            for (k, mask) in masks.iter().enumerate() {
                let input = FrameInput { mask, reported: angles.frame(k), time_s: k as f64 / 30.0 };
                stream.push(input);
            }
        });
        stream_hw.push(((h * w) as f64, t / masks.len() as f64));
    }
    rows.push(Row {
        what: "detector stream, per frame",
        varies: "H x W",
        points: stream_hw,
        unit: "µs/frame",
        scale: 1e6,
        expected: "1 (estimate and pixel count are passes over the mask)",
    });

    println!("| hot path | varies | sizes | medians | exponent | expected |\n|---|---|---|---|---|---|");
    for row in rows {
        let sizes: Vec<String> = row.points.iter().map(|p| format!("{}", p.0)).collect();
        let times: Vec<String> = row.points.iter().map(|p| format!("{:.3}", p.1 * row.scale)).collect();
        println!(
            "| {} | {} | {} | {} {} | **{:.2}** | {} |",
            row.what,
            row.varies,
            sizes.join(", "),
            times.join(", "),
            row.unit,
            exponent(&row.points),
            row.expected
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_exponent_of_a_power_law_is_its_power() {
        let points: Vec<(f64, f64)> = [10.0, 20.0, 40.0f64].iter().map(|&x| (x, 3.0 * x.powf(1.7))).collect();
        assert!((super::exponent(&points) - 1.7).abs() < 1e-12);
    }
}
