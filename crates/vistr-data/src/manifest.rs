//! Parsing and writing `dataset.json`, with errors that name the field.

use std::collections::HashSet;
use std::path::Path;

use serde_json::{Map, Value, json};

use crate::error::{DataError, Result};
use crate::info::{
    AngleUnit, Attack, AttackKind, DatasetInfo, Fault, FaultKind, FrameGap, RunInfo, RunKind, Split, TrackerLossMode,
};
use crate::object_ids::ObjectIds;

/// The `format` value of every manifest.
pub const FORMAT_NAME: &str = "vistr-dataset";
/// The format version this crate reads and writes.
pub const FORMAT_VERSION: u64 = 1;

/// A parsed manifest: the dataset facts and the runs, in manifest order.
#[derive(Debug, Clone, PartialEq)]
pub struct Manifest {
    /// Dataset-wide facts.
    pub info: DatasetInfo,
    /// The runs, in the order the manifest lists them.
    pub runs: Vec<RunInfo>,
}

/// Collects field errors so that one pass reports all of them.
struct FieldReader<'a> {
    path: &'a Path,
    errors: Vec<DataError>,
}

impl FieldReader<'_> {
    fn fail(&mut self, field: &str, message: impl Into<String>) {
        self.errors.push(DataError::ManifestField {
            path: self.path.to_path_buf(),
            field: field.to_string(),
            message: message.into(),
        });
    }

    fn required<'v>(&mut self, object: &'v Map<String, Value>, prefix: &str, key: &str) -> Option<&'v Value> {
        let value = object.get(key);
        if value.is_none() {
            self.fail(&join(prefix, key), "required key is missing");
        }
        value
    }

    fn string(&mut self, object: &Map<String, Value>, prefix: &str, key: &str) -> Option<String> {
        match self.required(object, prefix, key)? {
            Value::String(s) => Some(s.clone()),
            other => {
                self.fail(&join(prefix, key), format!("expected a string, found {other}"));
                None
            }
        }
    }

    fn count(&mut self, object: &Map<String, Value>, prefix: &str, key: &str, min: u64) -> Option<usize> {
        let value = self.required(object, prefix, key)?;
        match value.as_u64() {
            Some(n) if n >= min => Some(n as usize),
            _ => {
                self.fail(&join(prefix, key), format!("expected an integer of at least {min}, found {value}"));
                None
            }
        }
    }

    fn positive_number(&mut self, object: &Map<String, Value>, prefix: &str, key: &str) -> Option<f64> {
        let value = self.required(object, prefix, key)?;
        match value.as_f64() {
            Some(x) if x.is_finite() && x > 0.0 => Some(x),
            _ => {
                self.fail(&join(prefix, key), format!("expected a positive number, found {value}"));
                None
            }
        }
    }
}

fn join(prefix: &str, key: &str) -> String {
    if prefix.is_empty() { key.to_string() } else { format!("{prefix}.{key}") }
}

/// Parses the manifest text; `path` is only used in error messages.
///
/// # Errors
/// Every problem found, in manifest order: invalid JSON, a wrong `format`, an
/// unknown `version`, missing keys, values of the wrong type, duplicate run ids.
pub fn parse_manifest(path: &Path, text: &str) -> Result<Manifest, Vec<DataError>> {
    let root: Value = serde_json::from_str(text).map_err(|e| {
        vec![DataError::ManifestSyntax {
            path: path.to_path_buf(),
            line: e.line(),
            column: e.column(),
            message: e.to_string(),
        }]
    })?;
    let mut reader = FieldReader { path, errors: Vec::new() };
    let Some(root) = root.as_object() else {
        reader.fail("(root)", "expected a JSON object");
        return Err(reader.errors);
    };

    if let Some(format) = reader.string(root, "", "format")
        && format != FORMAT_NAME
    {
        reader.fail("format", format!("expected \"{FORMAT_NAME}\", found \"{format}\""));
    }
    if let Some(version) = reader.required(root, "", "version")
        && version.as_u64() != Some(FORMAT_VERSION)
    {
        reader.fail("version", format!("unknown version {version}: this reader knows version {FORMAT_VERSION}"));
    }
    let robot = reader.string(root, "", "robot");
    let joints = match reader.required(root, "", "joints") {
        Some(Value::Array(items)) if !items.is_empty() => {
            let names: Option<Vec<String>> = items.iter().map(|v| v.as_str().map(str::to_string)).collect();
            match names {
                Some(names) => {
                    let unique: HashSet<&String> = names.iter().collect();
                    if unique.len() != names.len() {
                        reader.fail("joints", "joint names must be distinct");
                    }
                    Some(names)
                }
                None => {
                    reader.fail("joints", "expected an array of strings");
                    None
                }
            }
        }
        Some(other) => {
            reader.fail("joints", format!("expected a non-empty array of joint names, found {other}"));
            None
        }
        None => None,
    };
    let angle_unit = match reader.string(root, "", "angle_unit").as_deref() {
        Some(text) => {
            let unit = AngleUnit::parse(text);
            if unit.is_none() {
                reader.fail("angle_unit", format!("expected \"deg\" or \"rad\", found \"{text}\""));
            }
            unit
        }
        None => None,
    };
    let fps = reader.positive_number(root, "", "fps");
    let height = reader.count(root, "", "height", 1);
    let width = reader.count(root, "", "width", 1);
    let cycle_length = reader.count(root, "", "cycle_length", 1);
    let object_ids = parse_object_ids(&mut reader, root.get("object_ids"));

    let mut runs = Vec::new();
    match reader.required(root, "", "runs") {
        Some(Value::Array(items)) => {
            let mut seen = HashSet::new();
            for (index, item) in items.iter().enumerate() {
                let prefix = format!("runs[{index}]");
                if let Some(run) = parse_run(&mut reader, &prefix, item) {
                    if !seen.insert(run.id.clone()) {
                        reader.fail(&format!("{prefix}.id"), format!("duplicate run id \"{}\"", run.id));
                    }
                    runs.push(run);
                }
            }
        }
        Some(other) => reader.fail("runs", format!("expected an array, found {other}")),
        None => {}
    }

    match (robot, joints, angle_unit, fps, height, width, cycle_length, object_ids) {
        (
            Some(robot),
            Some(joints),
            Some(angle_unit),
            Some(fps),
            Some(height),
            Some(width),
            Some(cycle_length),
            Some(object_ids),
        ) if reader.errors.is_empty() => Ok(Manifest {
            info: DatasetInfo { robot, joints, angle_unit, fps, height, width, cycle_length, object_ids },
            runs,
        }),
        _ => Err(reader.errors),
    }
}

/// The optional `object_ids`: absent or null is the non-zero rule; otherwise a non-empty array
/// of labels from 1 to 65535.
fn parse_object_ids(reader: &mut FieldReader<'_>, value: Option<&Value>) -> Option<Option<ObjectIds>> {
    let items = match value {
        None | Some(Value::Null) => return Some(None),
        Some(Value::Array(items)) => items,
        Some(other) => {
            reader.fail("object_ids", format!("expected an array of object ids such as [1, 3], found {other}"));
            return None;
        }
    };
    let mut ids = Vec::with_capacity(items.len());
    for (k, item) in items.iter().enumerate() {
        match item.as_u64() {
            Some(id) => ids.push(id),
            None => {
                reader.fail(
                    &format!("object_ids[{k}]"),
                    format!("expected a whole number from 1 to 65535, found {item}"),
                );
                return None;
            }
        }
    }
    match ObjectIds::new(ids) {
        Ok(ids) => Some(Some(ids)),
        Err(e) => {
            reader.fail("object_ids", e.to_string());
            None
        }
    }
}

fn parse_run(reader: &mut FieldReader<'_>, prefix: &str, item: &Value) -> Option<RunInfo> {
    let Some(object) = item.as_object() else {
        reader.fail(prefix, format!("expected an object, found {item}"));
        return None;
    };
    let id = reader.string(object, prefix, "id");
    if let Some(id) = &id
        && !is_valid_run_id(id)
    {
        reader.fail(
            &join(prefix, "id"),
            format!("\"{id}\" is not a usable folder name (letters, digits, '.', '-', '_')"),
        );
    }
    let cycles = reader.count(object, prefix, "cycles", 1);
    let kind = match reader.string(object, prefix, "kind").as_deref() {
        Some("nominal") => {
            let split = match object.get("split") {
                None => Some(Split::Fit),
                Some(Value::String(s)) if s == "fit" => Some(Split::Fit),
                Some(Value::String(s)) if s == "holdout" => Some(Split::Holdout),
                Some(other) => {
                    reader.fail(&join(prefix, "split"), format!("expected \"fit\" or \"holdout\", found {other}"));
                    None
                }
            };
            split.map(|split| RunKind::Nominal { split })
        }
        Some("attack") => parse_attack(reader, &join(prefix, "attack"), object.get("attack")).map(RunKind::Attack),
        Some(other) => {
            reader.fail(&join(prefix, "kind"), format!("expected \"nominal\" or \"attack\", found \"{other}\""));
            None
        }
        None => None,
    };
    // An absent or null `fault` is a clean recording; a present one must parse.
    let fault = match object.get("fault") {
        None | Some(Value::Null) => Some(None),
        Some(value) => parse_fault(reader, &join(prefix, "fault"), value).map(Some),
    };
    Some(RunInfo { id: id?, kind: kind?, cycles: cycles?, fault: fault? })
}

/// The fault types this version knows, for error messages.
const FAULT_TYPES: &str = "\"bump\", \"occlusion\", \"tracker_loss\" or \"dropped_frames\"";

fn parse_fault(reader: &mut FieldReader<'_>, prefix: &str, value: &Value) -> Option<Fault> {
    let Some(object) = value.as_object() else {
        reader.fail(prefix, format!("expected an object, found {value}"));
        return None;
    };
    let onset_frame = reader.count(object, prefix, "onset_frame", 0);
    let end_frame = reader.count(object, prefix, "end_frame", 1);
    if let (Some(onset), Some(end)) = (onset_frame, end_frame)
        && end <= onset
    {
        reader.fail(
            &join(prefix, "end_frame"),
            format!("end frame {end} (exclusive) must come after the onset frame {onset}"),
        );
    }
    let kind = match reader.string(object, prefix, "type").as_deref() {
        Some("bump") => Some(FaultKind::Bump),
        Some("occlusion") => Some(FaultKind::Occlusion),
        Some("tracker_loss") => {
            let field = join(prefix, "mode");
            match reader.string(object, prefix, "mode").as_deref() {
                Some("empty") => Some(FaultKind::TrackerLoss { mode: TrackerLossMode::Empty }),
                Some("garbage") => Some(FaultKind::TrackerLoss { mode: TrackerLossMode::Garbage }),
                Some(other) => {
                    reader.fail(&field, format!("expected \"empty\" or \"garbage\", found \"{other}\""));
                    None
                }
                None => None,
            }
        }
        Some("dropped_frames") => {
            parse_gaps(reader, &join(prefix, "gaps"), object.get("gaps")).map(|gaps| FaultKind::DroppedFrames { gaps })
        }
        Some(other) => {
            reader.fail(&join(prefix, "type"), format!("unknown fault type \"{other}\": expected {FAULT_TYPES}"));
            None
        }
        None => None,
    };
    let extra: Map<String, Value> = object
        .iter()
        .filter(|(k, _)| !matches!(k.as_str(), "type" | "onset_frame" | "end_frame" | "mode" | "gaps"))
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect();
    Some(Fault { kind: kind?, onset_frame: onset_frame?, end_frame: end_frame?, extra })
}

/// `gaps`: a non-empty array of `[after_frame, missing]` pairs, `missing >= 1`, each gap after
/// the previous one's last frame.
fn parse_gaps(reader: &mut FieldReader<'_>, field: &str, value: Option<&Value>) -> Option<Vec<FrameGap>> {
    let items = match value {
        Some(Value::Array(items)) if !items.is_empty() => items,
        Some(other) => {
            reader.fail(field, format!("expected a non-empty array of [after_frame, missing] pairs, found {other}"));
            return None;
        }
        None => {
            reader.fail(field, "required key is missing for a dropped_frames fault");
            return None;
        }
    };
    let mut gaps = Vec::with_capacity(items.len());
    let mut ok = true;
    for (k, item) in items.iter().enumerate() {
        let pair = item.as_array().filter(|p| p.len() == 2).and_then(|p| Some((p[0].as_u64()?, p[1].as_u64()?)));
        match pair {
            Some((after, missing)) if missing >= 1 => {
                if let Some(previous) = gaps.last().map(|g: &FrameGap| g.after_frame)
                    && after as usize <= previous
                {
                    reader.fail(
                        &format!("{field}[{k}]"),
                        format!("gaps must be in increasing order: after_frame {after} follows {previous}"),
                    );
                    ok = false;
                }
                gaps.push(FrameGap { after_frame: after as usize, missing: missing as usize });
            }
            _ => {
                reader.fail(
                    &format!("{field}[{k}]"),
                    format!("expected [after_frame, missing] with integers and missing >= 1, found {item}"),
                );
                ok = false;
            }
        }
    }
    ok.then_some(gaps)
}

fn parse_attack(reader: &mut FieldReader<'_>, prefix: &str, value: Option<&Value>) -> Option<Attack> {
    let Some(value) = value else {
        reader.fail(prefix, "required key is missing for an attack run");
        return None;
    };
    let Some(object) = value.as_object() else {
        reader.fail(prefix, format!("expected an object, found {value}"));
        return None;
    };
    let kind = reader.string(object, prefix, "type").map(|t| match t.as_str() {
        "replay" => AttackKind::Replay,
        "injection" => AttackKind::Injection,
        _ => AttackKind::Other(t),
    });
    let onset_frame = reader.count(object, prefix, "onset_frame", 0);
    let severity_cm = match object.get("severity_cm") {
        None | Some(Value::Null) => Some(None),
        Some(v) => match v.as_f64() {
            Some(x) if x.is_finite() && x >= 0.0 => Some(Some(x)),
            _ => {
                reader.fail(&join(prefix, "severity_cm"), format!("expected a non-negative number, found {v}"));
                None
            }
        },
    };
    let extra: Map<String, Value> = object
        .iter()
        .filter(|(k, _)| !matches!(k.as_str(), "type" | "onset_frame" | "severity_cm"))
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect();
    Some(Attack { kind: kind?, severity_cm: severity_cm?, onset_frame: onset_frame?, extra })
}

/// Run ids become folder names: keep them to a portable character set.
pub(crate) fn is_valid_run_id(id: &str) -> bool {
    !id.is_empty()
        && id != "."
        && id != ".."
        && id.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | '_'))
}

fn fault_json(fault: &Fault) -> Value {
    let mut object = Map::new();
    object.insert("type".into(), json!(fault.kind.as_str()));
    object.insert("onset_frame".into(), json!(fault.onset_frame));
    object.insert("end_frame".into(), json!(fault.end_frame));
    match &fault.kind {
        FaultKind::TrackerLoss { mode } => {
            object.insert("mode".into(), json!(mode.as_str()));
        }
        FaultKind::DroppedFrames { gaps } => {
            let pairs: Vec<Value> = gaps.iter().map(|g| json!([g.after_frame, g.missing])).collect();
            object.insert("gaps".into(), Value::Array(pairs));
        }
        FaultKind::Bump | FaultKind::Occlusion => {}
    }
    for (k, v) in &fault.extra {
        object.insert(k.clone(), v.clone());
    }
    Value::Object(object)
}

/// The manifest as pretty-printed JSON.
pub fn manifest_json(manifest: &Manifest) -> String {
    let info = &manifest.info;
    let runs: Vec<Value> = manifest
        .runs
        .iter()
        .map(|run| {
            let mut entry = Map::new();
            entry.insert("id".into(), json!(run.id));
            match &run.kind {
                RunKind::Nominal { split } => {
                    entry.insert("kind".into(), json!("nominal"));
                    entry.insert("split".into(), json!(split.as_str()));
                }
                RunKind::Attack(attack) => {
                    entry.insert("kind".into(), json!("attack"));
                    let mut object = Map::new();
                    object.insert("type".into(), json!(attack.kind.as_str()));
                    if let Some(severity) = attack.severity_cm {
                        object.insert("severity_cm".into(), json!(severity));
                    }
                    object.insert("onset_frame".into(), json!(attack.onset_frame));
                    for (k, v) in &attack.extra {
                        object.insert(k.clone(), v.clone());
                    }
                    entry.insert("attack".into(), Value::Object(object));
                }
            }
            if let Some(fault) = &run.fault {
                entry.insert("fault".into(), fault_json(fault));
            }
            entry.insert("cycles".into(), json!(run.cycles));
            Value::Object(entry)
        })
        .collect();
    let mut root = json!({
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "robot": info.robot,
        "joints": info.joints,
        "angle_unit": info.angle_unit.as_str(),
        "fps": info.fps,
        "height": info.height,
        "width": info.width,
        "cycle_length": info.cycle_length,
    });
    if let Some(ids) = &info.object_ids {
        root["object_ids"] = json!(ids.as_slice());
    }
    root["runs"] = Value::Array(runs);
    let mut text = serde_json::to_string_pretty(&root).expect("a JSON value always serializes");
    text.push('\n');
    text
}
