//! The camera checks measured against the same detector without them
//! (docs/detector.md, "Camera faults"):
//!
//! `cargo run --release -p vistr-eval --example camera_faults -- MODEL DATA`
//!
//! MODEL is a model file from `vistr fit`, DATA the dataset it was fitted on. Every run the
//! model was not fitted on is streamed through the model as it is and through a copy without
//! its camera template; printed: the false-alarm rate on the nominal runs without a fault, each
//! fault run's flags and alarms, and each attack group's alarm frequency on false data.

use rayon::prelude::*;
use vistr_data::{Dataset, Run, RunKind};
use vistr_detect::{Detector, DetectorParts, FrameInput};
use vistr_eval::metrics::{self, AttackSummary};
use vistr_eval::{RunTally, attack_summaries, false_alarm_rate};

fn tally(detector: &Detector, run: &Run, limit: Option<f64>) -> RunTally {
    let mut t = RunTally::of_run(run);
    let mut stream = detector.stream();
    for (k, mask) in run.masks().enumerate() {
        let mask = mask.expect("a readable mask");
        let report = stream.push(FrameInput { mask: &mask, reported: run.reported().frame(k), time_s: run.times()[k] });
        t.add(k as u64, &report, metrics::is_false_data(run, k, limit));
    }
    t
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let [_, model, data] = args.as_slice() else {
        eprintln!("usage: camera_faults MODEL DATA");
        std::process::exit(2);
    };
    let with = Detector::load(model).expect("a model file");
    let without = Detector::from_parts(DetectorParts { camera: None, ..with.parts().clone() }).expect("the same parts");
    let dataset = Dataset::open(data).expect("a dataset");
    let fitted = &with.parts().summary.fit_runs;
    let runs: Vec<&Run> = dataset.runs().iter().filter(|r| !fitted.iter().any(|f| f == r.id())).collect();
    let limit = metrics::false_data_limit_deg(&runs);
    let tallies: Vec<[RunTally; 2]> =
        runs.par_iter().map(|run| [tally(&with, run, limit), tally(&without, run, limit)]).collect();
    let rate = |(n, k): (u64, u64)| format!("{k}/{n}");
    for (m, name) in ["with the camera checks", "without"].iter().enumerate() {
        let nominal = runs
            .iter()
            .zip(&tallies)
            .filter(|(r, t)| matches!(r.info().kind, RunKind::Nominal { .. }) && t[m].fault.is_none())
            .map(|(_, t)| &t[m]);
        let clean: (u64, u64) = nominal.clone().fold((0, 0), |a, t| (a.0 + t.clean.0, a.1 + t.clean.1));
        println!(
            "{name}: holdout false-alarm rate {} ({}) on the nominal runs without a fault",
            false_alarm_rate(nominal).map_or("-".into(), |r| format!("{r:.5}")),
            rate(clean)
        );
        // Runs without a fault whose camera was flagged anyway.
        for (run, t) in runs.iter().zip(&tallies).filter(|(_, t)| t[m].fault.is_none() && !t[m].camera.is_ok()) {
            println!("  {}: {}", run.id(), t[m].camera.status());
        }
    }
    println!(
        "| run | fault | flagged | delay | attack alarms on fault frames | elsewhere | without checks: on fault frames / elsewhere | camera status |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for t in tallies.iter().filter(|t| t[0].fault.is_some()) {
        let (f, g) = (t[0].fault.as_ref().unwrap(), t[1].fault.as_ref().unwrap());
        println!(
            "| {} | {} | {} | {} | {} | {} | {} / {} | {} |",
            t[0].run,
            f.kind,
            f.flagged_share().map_or("-".into(), |x| format!("{x:.3}")),
            f.flag_delay().map_or("-".into(), |d| d.to_string()),
            rate(f.on_fault),
            rate(f.elsewhere),
            rate(g.on_fault),
            rate(g.elsewhere),
            t[0].camera.status()
        );
    }
    let summaries = |m: usize| -> Vec<AttackSummary> {
        let refs: Vec<&RunTally> = tallies.iter().map(|t| &t[m]).collect();
        attack_summaries(&runs, &refs)
    };
    println!("| attack | with: alarm freq. on false data / delay from the deviation | without |");
    println!("|---|---|---|");
    for (a, b) in summaries(0).iter().zip(summaries(1)) {
        let f = |s: &AttackSummary| {
            format!(
                "{} / {}",
                s.deviating_alarm_frequency.map_or("-".into(), |x| format!("{x:.4}")),
                s.deviation_delay_frames.map_or("-".into(), |x| format!("{x:.1}"))
            )
        };
        println!(
            "| {} {} {} | {} | {} |",
            a.kind,
            a.profile,
            a.severity_cm.map_or(String::new(), |c| format!("{c} cm")),
            f(a),
            f(&b)
        );
    }
}
