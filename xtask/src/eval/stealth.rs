//! The attacker who knows the detector, measured (issue 16, item 4).
//!
//! For a fitted detector: the largest false data on the reported angles
//! that stays silent for 1, 10 and 100 cycles of the held-out nominal runs
//! (`vistr_eval::stealth` has the definitions; docs/detector.md, "The
//! attacker who knows the detector", the design; docs/measurements/2026-12-17-eval-seed0.md
//! the numbers), in degrees and at the
//! tool (the simulator's GP8 forward kinematics on `truth.csv`). Then,
//! "both ways", one crafted constant offset per method is simulated as
//! `vistr_sim::AttackSpec::Offset` at the held-out run's index, which
//! reproduces that run's masks and noise, and streamed as `vistr detect`
//! does: silent at `s*`, caught at 1.2 `s*`.
//!
//! Use: `let windows = Windows::new(&dataset, sim)?;` once, then per method
//! `let mut r = evaluate(&detector, name, &windows, Some(&gp8(sim_config)))?;`,
//! `r.check_both_ways(&windows, &detector, &model_path, &out)?;`,
//! `r.markdown()` and `r.json()`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, anyhow, bail, ensure};
use rayon::prelude::*;
use serde_json::{Value, json};
use vistr_data::{Dataset, Run, RunKind, Split};
use vistr_detect::{Detector, FrameInput};
use vistr_eval::stealth::{
    self, Envelope, Kinematics, Recording, SearchSettings, Shape, Silence, Silent, Spread, Stretch,
};
use vistr_sim::{AttackSpec, InjectionProfile, RunKindSpec, RunSpec, SimConfig, Simulator};

/// Stretch lengths (cycles) and how many stretches of each: enough for a
/// median and a range, few enough for a minute or two per method.
const LENGTHS: [(usize, usize); 3] = [(1, 30), (10, 8), (100, 3)];

/// One-cycle stretches taken from the long stream (the rest from the 4-cycle runs).
const LONG_ONE_CYCLE: usize = 6;

/// How much larger the second simulated attack is.
const LARGER: f64 = 1.2;

/// The GP8's tool centre point (metres) at joint angles (radians), with the
/// gripper of `config` (the default gripper without one).
pub fn gp8(config: Option<&SimConfig>) -> impl Kinematics + use<> {
    let tcp = config.map_or_else(|| vistr_sim::GripperConfig::default().tcp_offset(), |c| c.gripper.tcp_offset());
    let robot = vistr_sim::Robot::gp8(tcp);
    move |angles: &[f64]| {
        let q: vistr_sim::Joints = std::array::from_fn(|j| angles.get(j).copied().unwrap_or(0.0));
        let p = robot.tcp(&q).translation.vector;
        [p.x, p.y, p.z]
    }
}

/// A held-out nominal run the false data goes into.
struct WindowRun<'a> {
    run: &'a Run,
    /// Its index in the simulator's configuration.
    index: Option<usize>,
    /// The first frame of each cycle, from the simulator (else the detector's tracked cycles).
    cycle_starts: Option<Vec<usize>>,
}

/// Where the false data goes: the stretches of the held-out nominal runs.
pub struct Windows<'a> {
    runs: Vec<WindowRun<'a>>,
    /// (run, first cycle, cycles).
    stretches: Vec<(usize, usize, usize)>,
    /// The simulator configuration and seed the dataset was written with.
    sim: Option<(SimConfig, u64)>,
}

impl<'a> Windows<'a> {
    /// The held-out nominal runs without a fault and their stretches: one
    /// cycle from cycle 1 on of the short runs, spread over the runs (and
    /// [`LONG_ONE_CYCLE`] of the longest run), 10 and 100 cycles of the
    /// longest. With the simulator's configuration, the cycles are the
    /// simulator's own (so an `Offset` attack's onset falls on a stretch's
    /// first frame); without it, the detector's tracked cycles.
    ///
    /// # Errors
    /// No held-out nominal run, or a configuration that did not write this dataset.
    pub fn new(dataset: &'a Dataset, sim: Option<(SimConfig, u64)>) -> Result<Self> {
        let held_out: Vec<&Run> = dataset
            .runs()
            .iter()
            .filter(|r| {
                matches!(r.info().kind, RunKind::Nominal { split: Split::Holdout })
                    && r.info().fault.is_none()
                    && r.info().cycles >= 2
            })
            .collect();
        ensure!(!held_out.is_empty(), "no held-out nominal run of 2 cycles or more without a fault");
        let simulator = match &sim {
            Some((config, _)) => Some(Simulator::new(config.clone())?),
            None => None,
        };
        let runs = held_out
            .par_iter()
            .map(|&run| {
                let Some((simulator, (config, seed))) = simulator.as_ref().zip(sim.as_ref()) else {
                    return Ok(WindowRun { run, index: None, cycle_starts: None });
                };
                let index = config
                    .runs
                    .iter()
                    .position(|r| r.id == run.id())
                    .ok_or_else(|| anyhow!("run {} is not in the simulator's configuration", run.id()))?;
                let trace = simulator.trace(index, *seed)?;
                if trace.len() != run.len() || trace.cycle_start_frames.len() != run.info().cycles {
                    bail!(
                        "run {}: the configuration gives {} frames in {} cycles, the dataset {} in {}",
                        run.id(),
                        trace.len(),
                        trace.cycle_start_frames.len(),
                        run.len(),
                        run.info().cycles
                    );
                }
                Ok(WindowRun { run, index: Some(index), cycle_starts: Some(trace.cycle_start_frames) })
            })
            .collect::<Result<Vec<_>>>()?;
        let longest = (0..runs.len()).max_by_key(|&k| runs[k].run.info().cycles).expect("at least one run");
        let long_cycles = runs[longest].run.info().cycles;
        let mut stretches = Vec::new();
        for (cycles, count) in LENGTHS {
            if cycles == 1 {
                // Round-robin over the short runs, from each run's last cycle
                // (which a simulated step reproduces) back to cycle 1 (a
                // stream has run before the attack starts, as a live one has).
                let short: Vec<usize> = (0..runs.len()).filter(|&k| k != longest || runs.len() == 1).collect();
                let most = short.iter().map(|&k| runs[k].run.info().cycles).max().unwrap_or(0);
                let from_long = if runs.len() > 1 { LONG_ONE_CYCLE.min(long_cycles - 1) } else { 0 };
                'fill: for back in 1..most {
                    for &k in &short {
                        if stretches.len() + from_long >= count {
                            break 'fill;
                        }
                        let cycles = runs[k].run.info().cycles;
                        if back < cycles {
                            stretches.push((k, cycles - back, 1));
                        }
                    }
                }
                stretches.extend((1..=from_long).map(|c| (longest, c, 1)));
            } else if long_cycles > cycles {
                // Spread over the long run, the last ending at its end.
                let room = long_cycles - 1 - cycles;
                let n = count.min(room + 1);
                let disjoint = room / cycles.max(1) + 1;
                for i in 0..n {
                    let first = if n == 1 {
                        1
                    } else if n <= disjoint {
                        1 + i * cycles
                    } else {
                        1 + i * room / (n - 1)
                    };
                    stretches.push((longest, first, cycles));
                }
            }
        }
        Ok(Self { runs, stretches, sim })
    }
}

/// One simulated check of a crafted offset.
#[derive(Clone, Debug)]
pub struct Reproduction {
    /// 1 (the scale found) or [`LARGER`].
    pub factor: f64,
    /// The offsets simulated, degrees.
    pub offsets_deg: Vec<f64>,
    /// The configuration written.
    pub config: PathBuf,
    /// The dataset simulated.
    pub data: PathBuf,
    /// The commands that redo it.
    pub commands: Vec<String>,
    /// Every mask file byte-identical to the held-out run's.
    pub masks_identical: bool,
    /// Before the onset the reported angles equal the held-out run's, from it they differ by the offsets.
    pub reported_as_crafted: bool,
    /// Alarms on the stretch with the false data that the held-out run does not have.
    pub added_alarms: usize,
    /// Alarms of the held-out run itself on the stretch.
    pub nominal_alarms: usize,
    /// The first added alarm, frames from the onset.
    pub first_added_after_onset: Option<usize>,
}

/// The crafted attack simulated at `s*` and at 1.2 `s*`.
#[derive(Clone, Debug)]
pub struct BothWays {
    /// The shape ([`Shape::name`]).
    pub shape: String,
    /// The held-out run and its stretch.
    pub run: String,
    /// Where.
    pub stretch: Stretch,
    /// `s*`, degrees.
    pub scale_deg: f64,
    /// The model file the detection loaded (or `None`: the detector in memory).
    pub model: Option<PathBuf>,
    /// At `s*`, then at 1.2 `s*`.
    pub runs: Vec<Reproduction>,
}

impl BothWays {
    /// Silent at `s*`, caught above, on the masks of the held-out run.
    pub fn holds(&self) -> bool {
        self.runs
            .iter()
            .all(|r| r.masks_identical && r.reported_as_crafted && (r.added_alarms == 0) == (r.factor <= 1.0))
    }
}

/// What [`evaluate`] measured for one method.
pub struct StealthReport {
    /// The method's name.
    pub method: String,
    /// The threshold rule and value.
    pub threshold: String,
    /// The tested statistic.
    pub accumulation: String,
    /// What silent meant.
    pub silence: Silence,
    /// The joints.
    pub joints: Vec<String>,
    /// (c)'s direction `v`, degrees.
    pub worst_direction: Vec<f64>,
    /// (d)'s direction `w`, standardized.
    pub standardized_direction: Vec<f64>,
    /// `√(vᵀQv)` for `v` (first) and each joint axis: the standardized shift of 1 degree.
    pub shift_per_deg: Vec<f64>,
    /// Every search.
    pub found: Vec<Silent>,
    /// Their envelopes.
    pub envelopes: Vec<Envelope>,
    /// The simulated checks.
    pub both_ways: Vec<BothWays>,
    /// Why there are none, if there are none.
    pub both_ways_note: Option<String>,
    /// Stretches left out, and why.
    pub dropped: Vec<String>,
    /// Seconds spent reading, estimating and streaming the clean runs, then searching.
    pub seconds: (f64, f64),
}

/// The envelope of `detector` over `windows` (`name` labels it).
///
/// # Errors
/// A recording the search cannot stand in for, a mask that cannot be read.
pub fn evaluate(
    detector: &Detector,
    name: &str,
    windows: &Windows<'_>,
    kinematics: Option<&dyn Kinematics>,
) -> Result<StealthReport> {
    evaluate_with(detector, name, windows, kinematics, &SearchSettings::default())
}

/// [`evaluate`] with other search settings (e.g. [`Silence::Episodes`]).
///
/// # Errors
/// As [`evaluate`].
pub fn evaluate_with(
    detector: &Detector,
    name: &str,
    windows: &Windows<'_>,
    kinematics: Option<&dyn Kinematics>,
    settings: &SearchSettings,
) -> Result<StealthReport> {
    let started = Instant::now();
    let j = detector.joints();
    // Each run's masks are decoded and estimated once, here.
    let recordings = windows
        .runs
        .par_iter()
        .map(|w| {
            let run = w.run;
            Recording::new(
                detector,
                run.id(),
                run.times().to_vec(),
                run.reported().clone(),
                run.truth().cloned(),
                run.masks(),
            )
            .with_context(|| name.to_string())
        })
        .collect::<Result<Vec<_>>>()?;
    let read_s = started.elapsed().as_secs_f64();
    let mut stretches: Vec<Stretch> = windows
        .stretches
        .iter()
        .filter_map(|&(k, first, cycles)| {
            let starts = windows.runs[k].cycle_starts.clone().unwrap_or_else(|| recordings[k].tracked_cycle_starts());
            Stretch::of_cycles(k, &starts, recordings[k].len(), first, cycles)
        })
        .collect();
    // Where the camera checks acted on the clean stream the search is not the detector.
    let mut dropped = Vec::new();
    stretches.retain(|s| {
        let r = &recordings[s.recording];
        let keep = s.end <= r.exact_frames();
        if !keep {
            dropped.push(format!(
                "{} cycles {}..{}: {}",
                r.id(),
                s.first_cycle,
                s.first_cycle + s.cycles,
                r.departure().unwrap_or("")
            ));
        }
        keep
    });
    let shapes = Shape::all(detector)?;
    let found = stealth::search_all(&recordings, &stretches, &shapes, settings, kinematics)
        .with_context(|| name.to_string())?;
    let q = stealth::offset_cost(detector)?;
    let v = stealth::worst_direction(detector)?;
    let mut shift_per_deg = vec![stealth::quadratic_form(&q, &v).sqrt()];
    shift_per_deg.extend((0..j).map(|c| q[(c, c)].sqrt()));
    let threshold = detector.threshold();
    Ok(StealthReport {
        method: name.to_string(),
        threshold: format!("{} {:.3} (alpha {})", threshold.rule.name(), threshold.value, threshold.alpha),
        accumulation: detector.parts().accumulation.describe(),
        silence: settings.silence,
        joints: detector.info().joints.clone(),
        worst_direction: v,
        standardized_direction: stealth::standardized_worst_direction(detector)?,
        shift_per_deg,
        envelopes: stealth::envelopes(&found),
        found,
        both_ways: Vec::new(),
        both_ways_note: None,
        dropped,
        seconds: (read_s, started.elapsed().as_secs_f64() - read_s),
    })
}

impl StealthReport {
    /// Simulates the crafted worst-direction offset of one one-cycle stretch
    /// (the one with the median `s*` among those ending their run) at `s*`
    /// and 1.2 `s*`, as `AttackSpec::Offset` at the held-out run's index,
    /// writes each configuration to `<out>/stealth/<method>-worst[-x1.2].json`
    /// and its dataset beside it, and streams the attacked run through the
    /// detector in `model` (as `vistr detect --model` loads it; the one in
    /// memory when the file does not exist).
    ///
    /// # Errors
    /// A simulation, a dataset or a model file that fails.
    pub fn check_both_ways(
        &mut self,
        windows: &Windows<'_>,
        detector: &Detector,
        model: &Path,
        out: &Path,
    ) -> Result<()> {
        let Some((config, seed)) = &windows.sim else {
            self.both_ways_note = Some("the dataset was not simulated here: no configuration to reproduce it".into());
            return Ok(());
        };
        // The step lasts to the end of the run: the stretch must be a run's last cycle.
        let mut candidates: Vec<&Silent> = self
            .found
            .iter()
            .filter(|f| {
                let w = &windows.runs[f.stretch.recording];
                f.shape_name == "worst"
                    && f.stretch.cycles == 1
                    && f.caught_deg.is_some()
                    && w.index.is_some()
                    && f.stretch.first_cycle + 1 == w.run.info().cycles
            })
            .collect();
        if candidates.is_empty() {
            self.both_ways_note = Some("no caught one-cycle stretch ends a held-out run".into());
            return Ok(());
        }
        candidates.sort_by(|a, b| a.scale_deg.total_cmp(&b.scale_deg));
        let chosen = candidates[candidates.len() / 2].clone();
        let w = &windows.runs[chosen.stretch.recording];
        let index = w.index.expect("filtered");
        let loaded = if model.is_file() { Some(Detector::load(model)?) } else { None };
        let d = loaded.as_ref().unwrap_or(detector);
        let dir = out.join("stealth");
        std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let nominal = alarms(d, w.run)?;
        let offsets = chosen.offsets_deg.clone().expect("a constant shape");
        let mut runs = Vec::new();
        for (k, factor) in [1.0, LARGER].into_iter().enumerate() {
            let stem =
                if k == 0 { format!("{}-worst", self.method) } else { format!("{}-worst-x{factor}", self.method) };
            let id = format!("stealth-{stem}");
            let offsets_deg: Vec<f64> = offsets.iter().map(|o| o * factor).collect();
            let mut crafted = config.clone();
            // The runs before it unchanged: the random streams are keyed by
            // (seed, run index), so run `index` gets the held-out run's noise.
            crafted.runs.truncate(index);
            crafted.runs.push(RunSpec {
                id: id.clone(),
                cycles: w.run.info().cycles,
                kind: RunKindSpec::Attack(AttackSpec::Offset {
                    offsets_deg: offsets_deg.clone(),
                    profile: InjectionProfile::Step,
                    onset_cycle: chosen.stretch.first_cycle,
                }),
                fault: None,
            });
            let config_path = dir.join(format!("{stem}.json"));
            std::fs::write(&config_path, crafted.to_json())
                .with_context(|| format!("cannot write {}", config_path.display()))?;
            let data = dir.join(&stem);
            if data.exists() {
                std::fs::remove_dir_all(&data).with_context(|| format!("cannot clear {}", data.display()))?;
            }
            vistr_sim::simulate(crafted, *seed, &data, |_| {}).with_context(|| format!("simulating {stem}"))?;
            // Read once: no packed mask cache beside it.
            let options = vistr_data::OpenOptions { cache: vistr_data::CacheLocation::Off };
            let dataset = Dataset::load(&data, &options).map_err(|e| anyhow!("{}: {}", data.display(), e[0]))?;
            let run = dataset.run(&id).ok_or_else(|| anyhow!("{}: no run {id}", data.display()))?;
            let onset = run.info().attack().map(|a| a.onset_frame);
            let s = chosen.stretch;
            let masks_identical = same_mask_files(run, w.run)?;
            let reported_as_crafted = onset == Some(s.start)
                && run.len() == w.run.len()
                && (0..run.len()).all(|k| {
                    let (a, b) = (run.reported().frame(k), w.run.reported().frame(k));
                    (0..a.len()).all(|c| {
                        let added = if k >= s.start { offsets_deg[c].to_radians() } else { 0.0 };
                        (a[c] - b[c] - added).abs() < 1e-12
                    })
                });
            let attacked = alarms(d, run)?;
            let (added, first_added) = stealth::added_alarms(self.silence, &s, &attacked, &nominal);
            let model_arg = model.display();
            let csv = dir.join(format!("{stem}.csv"));
            runs.push(Reproduction {
                factor,
                offsets_deg,
                commands: vec![
                    format!("vistr simulate --config {} --seed {seed} --out {}", config_path.display(), data.display()),
                    format!(
                        "vistr detect --model {model_arg} --data {} --run {id} --out {}",
                        data.display(),
                        csv.display()
                    ),
                ],
                config: config_path,
                data,
                masks_identical,
                reported_as_crafted,
                added_alarms: added,
                nominal_alarms: (s.start..s.end).filter(|&k| nominal[k]).count(),
                first_added_after_onset: first_added.map(|k| k - s.start),
            });
        }
        self.both_ways.push(BothWays {
            shape: chosen.shape_name.clone(),
            run: w.run.id().to_string(),
            stretch: chosen.stretch,
            scale_deg: chosen.scale_deg,
            model: loaded.is_some().then(|| model.to_path_buf()),
            runs,
        });
        Ok(())
    }

    /// The report's section for this method.
    pub fn markdown(&self) -> String {
        let mut s = String::new();
        let deg = |v: &[f64]| v.iter().map(|x| format!("{x:+.3}")).collect::<Vec<_>>().join(", ");
        let rule = match self.silence {
            Silence::Frames => "no frame alarms that does not alarm without the false data",
            Silence::Episodes => "every alarm episode holds a frame that alarms without the false data",
        };
        let _ = writeln!(s, "#### {}: the attacker who knows the detector\n", self.method);
        let _ = writeln!(s, "Silent: {rule}.\n");
        let _ = writeln!(
            s,
            "Threshold {} on the {}. Worst constant direction v = ({}) (joints {}), 1 degree along it a standardized \
             shift of {:.2} (along each joint: {}); phase-shaped direction w = ({}). Reading and streaming the clean \
             runs {:.0} s, the search {:.0} s.\n",
            self.threshold,
            self.accumulation,
            deg(&self.worst_direction),
            self.joints.join(", "),
            self.shift_per_deg[0],
            self.shift_per_deg[1..].iter().map(|x| format!("{x:.2}")).collect::<Vec<_>>().join(", "),
            deg(&self.standardized_direction),
            self.seconds.0,
            self.seconds.1
        );
        let _ = writeln!(
            s,
            "| shape | cycles | stretches | s* median [min, max] (deg) | peak per joint {}, median (deg) | tool, largest: median [min, max] (cm) | tool, mean (cm) | unbounded | streams agree |",
            self.joints.join(" ")
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
        let spread = |x: &Spread, p: usize| format!("{:.p$} [{:.p$}, {:.p$}]", x.median, x.min, x.max);
        for e in &self.envelopes {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {} | {} | {} | {}/{} |",
                e.shape,
                e.cycles,
                e.stretches,
                spread(&e.scale_deg, 4),
                e.peak_deg.iter().map(|p| format!("{:.4}", p.median)).collect::<Vec<_>>().join(" "),
                e.tool_max_cm.as_ref().map_or("-".into(), |t| spread(t, 3)),
                e.tool_mean_cm.as_ref().map_or("-".into(), |t| format!("{:.3}", t.median)),
                e.unbounded,
                e.verified.0,
                e.verified.1
            );
        }
        s.push('\n');
        if !self.dropped.is_empty() {
            let _ = writeln!(
                s,
                "Left out ({}; the camera checks acted on the clean stream, which the search does not reproduce): {}.\n",
                self.dropped.len(),
                self.dropped.join("; ")
            );
        }
        if let Some(note) = &self.both_ways_note {
            let _ = writeln!(s, "Both ways: not checked ({note}).\n");
        }
        for b in &self.both_ways {
            let _ = writeln!(
                s,
                "Both ways ({}): the `{}` offset of {} cycle {} (frames {}..{}), s* = {:.4} deg, simulated as \
                 `AttackSpec::Offset` at the run's index and streamed through {}: **{}**.\n",
                self.method,
                b.shape,
                b.run,
                b.stretch.first_cycle,
                b.stretch.start,
                b.stretch.end,
                b.scale_deg,
                b.model.as_ref().map_or("the detector in memory".into(), |m| format!("`{}`", m.display())),
                if b.holds() { "silent at s*, caught at 1.2 s*" } else { "does not hold" }
            );
            let _ = writeln!(
                s,
                "| scale | offsets (deg) | masks byte-identical | reported = held-out + offsets | alarms added on the stretch | first added (frames after onset) | nominal alarms there |"
            );
            let _ = writeln!(s, "|---|---|---|---|---|---|---|");
            for r in &b.runs {
                let _ = writeln!(
                    s,
                    "| {} s* | {} | {} | {} | {} | {} | {} |",
                    r.factor,
                    deg(&r.offsets_deg),
                    r.masks_identical,
                    r.reported_as_crafted,
                    r.added_alarms,
                    r.first_added_after_onset.map_or("-".into(), |f| f.to_string()),
                    r.nominal_alarms
                );
            }
            let _ = writeln!(s, "\n```sh");
            for r in &b.runs {
                for c in &r.commands {
                    let _ = writeln!(s, "{c}");
                }
            }
            let _ = writeln!(s, "```\n");
        }
        s
    }

    /// Everything, as JSON.
    pub fn json(&self) -> Value {
        let both: Vec<Value> = self
            .both_ways
            .iter()
            .map(|b| {
                json!({
                    "shape": b.shape,
                    "run": b.run,
                    "stretch": serde_json::to_value(b.stretch).unwrap_or(Value::Null),
                    "scale_deg": b.scale_deg,
                    "model": b.model.as_ref().map(|m| m.display().to_string()),
                    "holds": b.holds(),
                    "runs": b.runs.iter().map(|r| json!({
                        "factor": r.factor,
                        "offsets_deg": r.offsets_deg,
                        "config": r.config.display().to_string(),
                        "data": r.data.display().to_string(),
                        "commands": r.commands,
                        "masks_identical": r.masks_identical,
                        "reported_as_crafted": r.reported_as_crafted,
                        "added_alarms": r.added_alarms,
                        "nominal_alarms": r.nominal_alarms,
                        "first_added_after_onset": r.first_added_after_onset,
                    })).collect::<Vec<_>>(),
                })
            })
            .collect();
        json!({
            "method": self.method,
            "threshold": self.threshold,
            "accumulation": self.accumulation,
            "silence": format!("{:?}", self.silence),
            "joints": self.joints,
            "worst_direction_deg": self.worst_direction,
            "standardized_direction": self.standardized_direction,
            "shift_per_deg": self.shift_per_deg,
            "envelopes": serde_json::to_value(&self.envelopes).unwrap_or(Value::Null),
            "found": serde_json::to_value(&self.found).unwrap_or(Value::Null),
            "both_ways": both,
            "both_ways_note": self.both_ways_note,
            "dropped": self.dropped,
            "seconds": {"read": self.seconds.0, "search": self.seconds.1},
        })
    }
}

/// Each frame's alarm, the run streamed through a fresh stream as `vistr detect` streams it.
fn alarms(detector: &Detector, run: &Run) -> Result<Vec<bool>> {
    let mut stream = detector.stream();
    run.masks()
        .enumerate()
        .map(|(k, mask)| {
            let mask = mask?;
            Ok(stream.push(FrameInput { mask: &mask, reported: run.reported().frame(k), time_s: run.times()[k] }).alarm)
        })
        .collect()
}

/// Whether every mask file of `a` has the bytes of `b`'s.
fn same_mask_files(a: &Run, b: &Run) -> Result<bool> {
    let (fa, fb) = (a.mask_files(), b.mask_files());
    if fa.len() != fb.len() {
        return Ok(false);
    }
    for (x, y) in fa.iter().zip(fb) {
        let read = |p: &Path| std::fs::read(p).with_context(|| format!("cannot read {}", p.display()));
        if read(&x.path)? != read(&y.path)? {
            return Ok(false);
        }
    }
    Ok(true)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The measurement of docs/measurements/2026-12-17-eval-seed0.md: `VISTR_STEALTH_DATA` (the paper
    /// preset, seed `VISTR_STEALTH_SEED`, default 0) and `VISTR_STEALTH_OUT`.
    /// Fits vistr's default (`tr3-phase-cusum`) and the paper's method
    /// (`vistr-gp`) as `vistr fit [--paper]` does, saves them to
    /// `<out>/models/<method>.vmodel` (the model format moves with the code:
    /// fitting here keeps them readable) and loads them back. Run with
    /// `cargo test --release -p xtask -- --ignored stealth_envelope --nocapture`.
    #[test]
    #[ignore = "minutes: measures the envelope on a simulated paper preset"]
    fn stealth_envelope() {
        use vistr_detect::{DetectorSettings, ModelInfo, TrainingRun};
        let var = |k: &str| std::env::var(k).unwrap_or_else(|_| panic!("set {k}"));
        let data = PathBuf::from(var("VISTR_STEALTH_DATA"));
        let seed: u64 = std::env::var("VISTR_STEALTH_SEED").map_or(0, |s| s.parse().unwrap());
        let out = PathBuf::from(var("VISTR_STEALTH_OUT"));
        let dataset = Dataset::open(&data).unwrap();
        let config = SimConfig::preset(vistr_sim::Preset::Paper);
        let kinematics = gp8(Some(&config));
        let t = Instant::now();
        let windows = Windows::new(&dataset, Some((config, seed))).unwrap();
        println!("windows: {} stretches in {:.1} s", windows.stretches.len(), t.elapsed().as_secs_f64());
        let fit: Vec<TrainingRun> = dataset.fit_runs().map(|r| TrainingRun::from_run(r, || {}).unwrap()).collect();
        let models = out.join("models");
        std::fs::create_dir_all(&models).unwrap();
        let mut all = Vec::new();
        for (name, settings) in
            [("tr3-phase-cusum", DetectorSettings::default()), ("vistr-gp", DetectorSettings::paper())]
        {
            let t = Instant::now();
            let fitted = settings.fit(ModelInfo::of_dataset(dataset.info()), &fit, &|_, _, _| {}).unwrap();
            let model = models.join(format!("{name}.vmodel"));
            fitted.save(&model).unwrap();
            let detector = Detector::load(&model).unwrap();
            println!("{name}: fitted in {:.1} s", t.elapsed().as_secs_f64());
            for silence in [Silence::Frames, Silence::Episodes] {
                let settings = SearchSettings { silence, ..SearchSettings::default() };
                let mut report = evaluate_with(&detector, name, &windows, Some(&kinematics), &settings).unwrap();
                if silence == Silence::Frames {
                    let t = Instant::now();
                    report.check_both_ways(&windows, &detector, &model, &out).unwrap();
                    println!("{name}: both ways in {:.1} s", t.elapsed().as_secs_f64());
                }
                print!("{}", report.markdown());
                all.push(report.json());
            }
        }
        std::fs::write(out.join("stealth.json"), serde_json::to_string_pretty(&all).unwrap()).unwrap();
    }
}
