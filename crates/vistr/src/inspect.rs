//! `vistr inspect`: what a model file holds, in words.

use std::fmt::Write;
use std::path::Path;

use vistr_detect::{Detector, Residuals};

/// Runs the command.
pub fn run(model: &Path) -> anyhow::Result<()> {
    let detector = Detector::load(model)?;
    println!("model {}", model.display());
    print!("{}", describe(&detector));
    Ok(())
}

/// A human-readable description of everything the detector holds.
pub fn describe(detector: &Detector) -> String {
    let p = detector.parts();
    let s = &p.summary;
    let names = &p.info.joints;
    let mut out = String::new();
    let joined = |v: &[f64]| v.iter().map(|x| format!("{x:.3}")).collect::<Vec<_>>().join(" ");
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let _ = writeln!(
        out,
        "cell: {} with joints {} at {} fps, {} x {} masks{}",
        p.info.robot,
        names.join(", "),
        p.info.fps,
        p.info.height,
        p.info.width,
        p.info.object_ids.as_ref().map_or(String::new(), |ids| format!(" (robot labels {ids})"))
    );
    let _ = writeln!(out, "fitted on {} runs ({} frames): {}", s.fit_runs.len(), s.frames, s.fit_runs.join(", "));
    let _ = writeln!(out, "estimator: {}", s.estimator);
    let _ = writeln!(out, "  residuals from: {}", s.residual_source);
    let _ = writeln!(out, "  per joint ({}), degrees:", names.join(" "));
    let _ = writeln!(
        out,
        "  out-of-fold RMSE {} (mean {:.3}), MAE {} (mean {:.3})",
        joined(&s.out_of_fold_rmse_deg),
        mean(&s.out_of_fold_rmse_deg),
        joined(&s.out_of_fold_mae_deg),
        mean(&s.out_of_fold_mae_deg)
    );
    let _ = writeln!(
        out,
        "  in-sample   RMSE {} (mean {:.3}), MAE {} (mean {:.3})",
        joined(&s.in_sample_rmse_deg),
        mean(&s.in_sample_rmse_deg),
        joined(&s.in_sample_mae_deg),
        mean(&s.in_sample_mae_deg)
    );
    let _ = writeln!(out, "residual model: {}", s.residuals);
    if let Residuals::Mvgp { model, config } = &p.residuals {
        let _ = writeln!(
            out,
            "  grid of {} frames (+{} allowed past it), mean uncertainty {:?}",
            model.frames(),
            config.extra_frames,
            config.mean_uncertainty
        );
        if let Some(r) = model.report() {
            let _ = writeln!(
                out,
                "  L-BFGS: {} iterations, {} evaluations, {}{}",
                r.iterations,
                r.evaluations,
                r.termination,
                if r.jitter > 0.0 { format!(", jitter {:.1e} added", r.jitter) } else { String::new() }
            );
        }
    }
    let phased = matches!(p.residuals, Residuals::Phase { .. });
    let _ =
        writeln!(out, "  Sigma (deg^2){}:", if phased { ", with each joint's spread the RMS over phases" } else { "" });
    for (name, row) in names.iter().zip(&s.sigma_deg2) {
        let _ = writeln!(out, "    {name:>6} {}", row.iter().map(|x| format!("{x:>10.4}")).collect::<String>());
    }
    let t = &p.threshold;
    let _ = writeln!(out, "tested statistic: {}", p.accumulation.describe());
    let tested = tested_name(p.accumulation);
    let _ = writeln!(
        out,
        "threshold: {tested} > {:.3} ({} at alpha = {}; the chi2_{} quantile is {:.3})",
        t.value,
        t.rule.name(),
        t.alpha,
        names.len(),
        t.chi2
    );
    if let Some(b) = &t.bootstrap {
        let _ = writeln!(
            out,
            "  bootstrap: {} refits of the residual model on simulated fit cycles, {} simulated frames each; \
             {:.3} holds {:.0} % of them at or below alpha (their exact-alpha thresholds: 10/50/90 % at {:.3} / {:.3} / {:.3})",
            b.draws,
            b.frames_per_draw,
            b.model_threshold,
            100.0 * b.confidence,
            b.draw_thresholds[0],
            b.draw_thresholds[1],
            b.draw_thresholds[2]
        );
        let _ = writeln!(
            out,
            "  the leave-run-out streams' own quantile is {:.3}: the threshold is {}",
            b.leave_one_out_threshold,
            if b.leave_one_out_threshold > b.model_threshold {
                "raised to it (the left-out data alarm more than the bootstrap's model)"
            } else {
                "the bootstrap's (the left-out data do not contradict it)"
            }
        );
        let _ = writeln!(
            out,
            "  false-alarm rate to expect on new data: {:.4} (90 % interval {:.4} to {:.4}; mean {:.4})",
            b.expected_rate, b.rate_interval.0, b.rate_interval.1, b.mean_rate
        );
        let _ = writeln!(
            out,
            "  simulated cycles: the fit cycles' per-phase mean, spread, joint correlation and AR(1) (up to {:.2}), their deviations' distribution ({:.4} of frames outliers)",
            b.autoregression, b.outlier_rate
        );
    }
    let _ = writeln!(
        out,
        "  calibration: {} leave-run-out nominal frames, empirical quantile {:.3}, {:.4} of them above the chi2 quantile, {:.4} above the threshold",
        t.calibration.frames, t.calibration.quantile, t.calibration.rate_above_chi2, t.calibration.rate_above_threshold
    );
    match &p.phase {
        vistr_detect::PhaseSource::Vision { template, .. } => {
            let _ = writeln!(
                out,
                "phase: tracked from vision along a {}-frame template of the mean out-of-sample estimate (step penalty {})",
                template.phases(),
                template.step_penalty
            );
        }
        vistr_detect::PhaseSource::FrameCount(cycle) => {
            let _ = writeln!(
                out,
                "cycles: nominal length {} frames, boundary searched within +-{} frames with a {}-frame end template",
                cycle.nominal_length,
                cycle.search,
                cycle.template_length()
            );
        }
    }
    if let Some(image) = &p.image {
        let _ = writeln!(out, "{} (alarm when either channel exceeds its threshold)", image.describe());
    }
    let _ = writeln!(out, "mask clean-up: {}", p.cleanup.describe());
    let _ = writeln!(out, "plausible masks: {}..={} foreground pixels", p.plausible_pixels.0, p.plausible_pixels.1);
    match &p.camera {
        Some(camera) => {
            let _ = writeln!(out, "{}", camera.describe());
        }
        None => {
            let _ = writeln!(out, "camera template: none (no camera health checks, no re-registration)");
        }
    }
    let _ = writeln!(
        out,
        "fit time: estimator {:.1} s, residual model {:.1} s, calibration and threshold {:.1} s",
        s.seconds[0], s.seconds[1], s.seconds[2]
    );
    out
}

/// The tested statistic's symbol.
pub(crate) fn tested_name(accumulation: vistr_detect::Accumulation) -> &'static str {
    match accumulation {
        vistr_detect::Accumulation::PerFrame => "g_t",
        vistr_detect::Accumulation::Mewma { .. } => "T2",
        vistr_detect::Accumulation::Cusum { .. } => "|S|^2",
        vistr_detect::Accumulation::Glr { .. } => "G_t",
    }
}
