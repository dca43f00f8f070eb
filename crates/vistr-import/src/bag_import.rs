//! `vistr import bag`: rosbag2 recordings made a dataset.
//!
//! Each bag is read twice. The first pass decodes every joint reading and only the
//! timestamps of the masks, so that the readings are complete before any frame is paired and
//! a run's frames, rate and length are known before anything is written. The second pass
//! decodes the masks of one run at a time, in batches, in parallel, and writes them: memory
//! holds the readings and a batch of masks, never a recording's images.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use vistr_data::{AngleUnit, DatasetWriter, LabelMask, Mask, ObjectIds, RunWriter};

use crate::assemble::{Pairing, RunAssembly, RunReport, camera_rate, pair};
use crate::bag::{Bag, BagMessage};
use crate::error::{ImportError, Result};
use crate::joints::{JointMap, JointSelection, Picked};
use crate::mask_image::{check_png, image_labels, message_name};
use crate::png_mask::png_size;
use crate::readings::Readings;
use crate::recorded::RecordedMask;
use crate::ros::{self, COMPRESSED_IMAGE, CompressedImage, IMAGE, Image, JOINT_STATE, JointState};
use crate::runs::{RunList, Source};
use crate::{ImportReport, dataset_info, io_error, write_report};

/// Masks decoded per parallel batch in the second pass.
const DECODE_BATCH: usize = 64;

/// Where a bag's masks are.
#[derive(Debug, Clone, PartialEq)]
pub enum MaskSource {
    /// A topic of `sensor_msgs/msg/Image` (mono8, 8UC1, mono16, 16UC1 label images) or
    /// `sensor_msgs/msg/CompressedImage` (PNG).
    Topic(String),
    /// A tracker's folder of `NNNNN.png` masks, mask `k` being the tracker's output for the
    /// `k`-th message of the camera topic (how SAM-Track is run on frames exported from a bag).
    Folder {
        /// The masks folder.
        masks: PathBuf,
        /// The camera topic whose messages' stamps the masks take, in order.
        camera_topic: String,
    },
}

/// Which clock a message's time comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Clock {
    /// The message's `header.stamp`: when the sensor took it (the default: the camera and
    /// the controller stamp their own data, and the recorder's receive time adds each
    /// stream's own transport delay).
    #[default]
    Header,
    /// The time the recorder received it (for drivers that leave `header.stamp` zero).
    Receive,
}

/// How to read the bags; the run list says which bags and what each run is.
#[derive(Debug, Clone)]
pub struct BagImport {
    /// The `sensor_msgs/msg/JointState` topic.
    pub joint_topic: String,
    /// Where the masks are.
    pub masks: MaskSource,
    /// Which joints, in what order, under which names.
    pub joints: JointSelection,
    /// The palette indices (label values) that are the robot; `None`: every non-zero one.
    pub object_ids: Option<ObjectIds>,
    /// The farthest a frame may be from the readings it is interpolated between.
    pub max_skew_ns: i64,
    /// Which clock times messages.
    pub clock: Clock,
    /// The camera rate; `None`: measured from the first run's masks.
    pub fps: Option<f64>,
}

/// What the first pass learns of a bag.
struct Scanned {
    bag: Bag,
    readings: Readings,
    map: JointMap,
    unrelated: usize,
    /// The masks' times, in recording order.
    stamps_ns: Vec<i64>,
    /// The topic whose messages are (or time) the masks.
    mask_topic: String,
    /// The storage file and sequence of each mask message (empty for a mask folder).
    mask_messages: Vec<(PathBuf, u64)>,
    /// The mask files of a mask folder.
    mask_files: Vec<PathBuf>,
    height: usize,
    width: usize,
}

/// Imports the runs of `list` (each a bag, or a time range of one) into a new dataset at `out`.
///
/// # Errors
/// A bag that cannot be read, a topic it lacks, a message that does not decode, masks of
/// differing sizes, bags with different joints, a run without frames, or a failed write;
/// each names its file, topic and message.
pub fn import_bags(
    list: &RunList,
    options: &BagImport,
    out: &Path,
    mut progress: impl FnMut(&str),
) -> Result<ImportReport> {
    let mut scanned: HashMap<PathBuf, Scanned> = HashMap::new();
    for run in &list.runs {
        let Source::Bag(path) = &run.source else {
            return Err(ImportError::runs(path_of(&run.source), format!("run `{}` names no bag", run.id)));
        };
        if !scanned.contains_key(path) {
            progress(&format!("reading {}", path.display()));
            scanned.insert(path.clone(), scan(path, options)?);
        }
    }
    let first = &scanned[bag_of(&list.runs[0].source)];
    for run in &list.runs[1..] {
        let other = &scanned[bag_of(&run.source)];
        if other.map.joints() != first.map.joints() {
            return Err(ImportError::input(
                other.bag.path(),
                None,
                format!(
                    "its joints {:?} differ from {}'s {:?}",
                    other.map.joints(),
                    first.bag.path().display(),
                    first.map.joints()
                ),
            ));
        }
        if (other.height, other.width) != (first.height, first.width) {
            return Err(ImportError::input(
                other.bag.path(),
                None,
                format!(
                    "its masks are {} x {}, {}'s are {} x {}",
                    other.height,
                    other.width,
                    first.bag.path().display(),
                    first.height,
                    first.width
                ),
            ));
        }
    }

    let pairings: Vec<Pairing> = list
        .runs
        .iter()
        .map(|run| {
            let scan = &scanned[bag_of(&run.source)];
            let origin = scan.stamps_ns.first().copied().unwrap_or(0);
            pair(&scan.stamps_ns, origin, run.range, &scan.readings, options.max_skew_ns, |k| mask_label(scan, k))
        })
        .collect();
    for (run, pairing) in list.runs.iter().zip(&pairings) {
        pairing
            .check_frames(&run.id, options.max_skew_ns)
            .map_err(|m| ImportError::input(bag_of(&run.source), None, m))?;
    }
    let fps = camera_rate(options.fps, &first.stamps_ns).map_err(|m| ImportError::input(first.bag.path(), None, m))?;
    let info = dataset_info(
        list,
        first.map.joints(),
        AngleUnit::Rad,
        fps,
        (first.height, first.width),
        &pairings,
        options.object_ids.clone(),
    );
    let mut writer = DatasetWriter::create(out, info)?;
    let mut reports = Vec::with_capacity(list.runs.len());
    for (run, pairing) in list.runs.iter().zip(pairings) {
        let scan = &scanned[bag_of(&run.source)];
        progress(&format!("writing run {} ({} frames)", run.id, pairing.kept.len()));
        let run_info = run
            .run_info(&pairing.times_s)
            .map_err(|m| ImportError::runs(bag_of(&run.source), format!("run `{}`: {m}", run.id)))?;
        let left_out = pairing.left_out.clone();
        let mut run_writer = writer.run(run_info)?;
        // With object ids the dataset keeps the tracker's labels (crate::recorded).
        let written = match options.object_ids {
            None => write_run::<Mask>(scan, options, &mut run_writer, pairing)?,
            Some(_) => write_run::<LabelMask>(scan, options, &mut run_writer, pairing)?,
        };
        run_writer.finish()?;
        reports.push(RunReport {
            id: run.id.clone(),
            source: scan.bag.path().display().to_string(),
            frames: written,
            readings: scan.readings.len(),
            unrelated_readings: scan.unrelated,
            left_out,
        });
    }
    let root = writer.finish()?;
    let report = ImportReport { dataset: root, fps, measured_fps: options.fps.is_none(), runs: reports };
    write_report(&report)?;
    Ok(report)
}

fn bag_of(source: &Source) -> &Path {
    match source {
        Source::Bag(path) => path,
        Source::Frames { masks, .. } => masks,
    }
}

fn path_of(source: &Source) -> PathBuf {
    bag_of(source).to_path_buf()
}

fn mask_label(scan: &Scanned, index: usize) -> String {
    match scan.mask_files.get(index) {
        Some(file) => file.display().to_string(),
        None => {
            let (file, sequence) = &scan.mask_messages[index];
            message_name(file, &scan.mask_topic, *sequence).display().to_string()
        }
    }
}

/// The first pass: every joint reading, and the masks' stamps and size.
fn scan(path: &Path, options: &BagImport) -> Result<Scanned> {
    let bag = Bag::open(path)?;
    let joint_topic = bag.topic(&options.joint_topic)?;
    if joint_topic.type_name != JOINT_STATE {
        return Err(ImportError::input(
            path,
            None,
            format!("topic {} is {}, not {JOINT_STATE}", joint_topic.name, joint_topic.type_name),
        ));
    }
    let (mask_topic, mask_type) = match &options.masks {
        MaskSource::Topic(name) => {
            let topic = bag.topic(name)?;
            if topic.type_name != IMAGE && topic.type_name != COMPRESSED_IMAGE {
                return Err(ImportError::input(
                    path,
                    None,
                    format!("mask topic {name} is {}: masks are {IMAGE} or {COMPRESSED_IMAGE}", topic.type_name),
                ));
            }
            (name.clone(), Some(topic.type_name.clone()))
        }
        MaskSource::Folder { camera_topic, .. } => (bag.topic(camera_topic)?.name.clone(), None),
    };

    let mut readings: Option<(JointMap, Readings)> = None;
    let mut unrelated = 0;
    let mut stamps_ns = Vec::new();
    let mut mask_messages = Vec::new();
    let mut size = None;
    let topics = [options.joint_topic.as_str(), mask_topic.as_str()];
    for message in bag.messages(&topics)? {
        let message = message?;
        if message.topic == options.joint_topic {
            let state: JointState = decode(&message)?;
            let refuse = |m: String| ImportError::message(&message.file, &message.topic, message.sequence, m);
            let time_ns = time_of(&message, &state.header, options.clock).map_err(refuse)?;
            if state.name.len() != state.position.len() {
                return Err(refuse(format!("{} joint names but {} positions", state.name.len(), state.position.len())));
            }
            let (map, series) = match &mut readings {
                Some(pair) => pair,
                None => {
                    let map = options.joints.resolve(&state.name).map_err(refuse)?;
                    let series = Readings::new(map.joints().len());
                    readings.insert((map, series))
                }
            };
            match map.pick(&state.name, &state.position).map_err(refuse)? {
                Picked::Positions(positions) => series.push(time_ns, &positions),
                Picked::Unrelated => unrelated += 1,
            }
        } else {
            let refuse = |m: String| ImportError::message(&message.file, &message.topic, message.sequence, m);
            let header = header_of(&message.data).map_err(refuse)?;
            let time_ns = time_of(&message, &header, options.clock).map_err(refuse)?;
            if let Some(&last) = stamps_ns.last()
                && time_ns <= last
            {
                return Err(refuse(format!(
                    "stamped {:.6} s, not after the previous mask's {:.6} s: masks must come in time order, once each",
                    time_ns as f64 / 1e9,
                    last as f64 / 1e9
                )));
            }
            if size.is_none()
                && let Some(kind) = &mask_type
            {
                size = Some(size_of_message(&message, kind)?);
            }
            stamps_ns.push(time_ns);
            mask_messages.push((message.file.clone(), message.sequence));
        }
    }
    let Some((map, series)) = readings else {
        return Err(ImportError::input(path, None, format!("topic {} has no messages", options.joint_topic)));
    };
    let readings =
        series.finish().map_err(|m| ImportError::input(path, None, format!("topic {}: {m}", options.joint_topic)))?;
    if stamps_ns.is_empty() {
        return Err(ImportError::input(path, None, format!("topic {mask_topic} has no messages")));
    }
    let mut mask_files = Vec::new();
    if let MaskSource::Folder { masks, camera_topic } = &options.masks {
        mask_files = crate::frames::tracker_masks(masks)?;
        if mask_files.len() != stamps_ns.len() {
            let (culprit, message) = if mask_files.len() > stamps_ns.len() {
                (
                    mask_files[stamps_ns.len()].clone(),
                    format!(
                        "no {camera_topic} message for this mask: the bag has {} on that topic, the folder {} masks",
                        stamps_ns.len(),
                        mask_files.len()
                    ),
                )
            } else {
                let (file, sequence) = &mask_messages[mask_files.len()];
                (
                    message_name(file, camera_topic, *sequence),
                    format!(
                        "no mask for this camera message: the folder has {} masks, the bag {} messages",
                        mask_files.len(),
                        stamps_ns.len()
                    ),
                )
            };
            return Err(ImportError::input(culprit, None, message));
        }
        size =
            Some(png_size(&mask_files[0], &std::fs::read(&mask_files[0]).map_err(|e| io_error(&mask_files[0], e))?)?);
        mask_messages.clear();
    }
    let (height, width) = size.expect("a mask was decoded");
    Ok(Scanned { bag, readings, map, unrelated, stamps_ns, mask_topic, mask_messages, mask_files, height, width })
}

/// The second pass over one run: its masks, decoded in parallel batches, in order; returns
/// how many frames were written.
fn write_run<M: RecordedMask>(
    scan: &Scanned,
    options: &BagImport,
    writer: &mut RunWriter<'_>,
    pairing: Pairing,
) -> Result<usize> {
    let mut assembly = RunAssembly::<M>::new(writer, pairing);
    write_masks(scan, options, &mut assembly)?;
    Ok(assembly.finish()?)
}

fn write_masks<M: RecordedMask>(
    scan: &Scanned,
    options: &BagImport,
    assembly: &mut RunAssembly<'_, '_, M>,
) -> Result<()> {
    if !scan.mask_files.is_empty() {
        assembly.offer_files(&scan.mask_files, scan.height, scan.width, options.object_ids.as_ref())?;
        return Ok(());
    }
    let MaskSource::Topic(topic) = &options.masks else { unreachable!("a mask folder has mask files") };
    let kind = scan.bag.topic(topic)?.type_name.clone();
    let mut batch: Vec<(usize, BagMessage)> = Vec::with_capacity(DECODE_BATCH);
    let Some(last) = assembly.last_wanted() else { return Ok(()) };
    for (index, message) in scan.bag.messages(&[topic.as_str()])?.enumerate() {
        if index > last {
            break;
        }
        if !assembly.wants(index) {
            continue;
        }
        batch.push((index, message?));
        if batch.len() == DECODE_BATCH {
            decode_batch(&mut batch, &kind, options, scan, assembly)?;
        }
    }
    decode_batch(&mut batch, &kind, options, scan, assembly)
}

fn decode_batch<M: RecordedMask>(
    batch: &mut Vec<(usize, BagMessage)>,
    kind: &str,
    options: &BagImport,
    scan: &Scanned,
    assembly: &mut RunAssembly<'_, '_, M>,
) -> Result<()> {
    let masks: Vec<M> =
        batch.par_iter().map(|(_, message)| mask_of_message(message, kind, options)).collect::<Result<_>>()?;
    for ((index, message), mask) in batch.drain(..).zip(masks) {
        let (height, width) = mask.size();
        if (height, width) != (scan.height, scan.width) {
            return Err(ImportError::message(
                &message.file,
                &message.topic,
                message.sequence,
                format!("mask is {height} x {width}, the recording's first is {} x {}", scan.height, scan.width),
            ));
        }
        assembly.offer(index, mask)?;
    }
    Ok(())
}

fn decode<T: serde::de::DeserializeOwned>(message: &BagMessage) -> Result<T> {
    ros::decode(&message.data)
        .map_err(|e| ImportError::message(&message.file, &message.topic, message.sequence, e.to_string()))
}

/// The mask of one image message.
fn mask_of_message<M: RecordedMask>(message: &BagMessage, kind: &str, options: &BagImport) -> Result<M> {
    let refuse = |m: String| ImportError::message(&message.file, &message.topic, message.sequence, m);
    let ids = options.object_ids.as_ref();
    if kind == IMAGE {
        let image: Image = decode(message)?;
        let labels = image_labels(&image).map_err(refuse)?;
        M::from_labels(image.height as usize, image.width as usize, &labels, ids).map_err(refuse)
    } else {
        let image: CompressedImage = decode(message)?;
        check_png(&image).map_err(refuse)?;
        let name = message_name(&message.file, &message.topic, message.sequence);
        Ok(M::from_png(&name, &image.data, None, ids)?)
    }
}

/// The size of one image message's mask, without decoding its pixels.
fn size_of_message(message: &BagMessage, kind: &str) -> Result<(usize, usize)> {
    if kind == IMAGE {
        let image: Image = decode(message)?;
        Ok((image.height as usize, image.width as usize))
    } else {
        let image: CompressedImage = decode(message)?;
        check_png(&image).map_err(|m| ImportError::message(&message.file, &message.topic, message.sequence, m))?;
        Ok(png_size(&message_name(&message.file, &message.topic, message.sequence), &image.data)?)
    }
}

/// A message's time on the chosen clock.
fn time_of(message: &BagMessage, header: &ros::Header, clock: Clock) -> std::result::Result<i64, String> {
    match clock {
        Clock::Receive => i64::try_from(message.log_time_ns).map_err(|_| "receive time out of range".to_string()),
        Clock::Header => {
            let stamp = header.stamp.as_ns();
            if stamp == 0 {
                return Err("header.stamp is zero (the publisher did not stamp it): import with --clock receive".into());
            }
            Ok(stamp)
        }
    }
}

/// The header of an image message without decoding its pixels: every `sensor_msgs` image
/// type starts with `std_msgs/Header`, whose stamp is the first 8 bytes after the CDR
/// encapsulation.
fn header_of(data: &[u8]) -> std::result::Result<ros::Header, String> {
    let stamp = data.get(4..12).ok_or_else(|| format!("{} bytes: too short for a header", data.len()))?;
    let (sec, nanosec) = match data[..2] {
        [0, 0] => (
            i32::from_be_bytes(stamp[..4].try_into().expect("4")),
            u32::from_be_bytes(stamp[4..].try_into().expect("4")),
        ),
        [0, 1] => (
            i32::from_le_bytes(stamp[..4].try_into().expect("4")),
            u32::from_le_bytes(stamp[4..].try_into().expect("4")),
        ),
        [a, b] => return Err(format!("CDR encapsulation {a:#04x} {b:#04x} is neither CDR_BE nor CDR_LE")),
        _ => unreachable!("two bytes"),
    };
    Ok(ros::Header { stamp: ros::Time { sec, nanosec }, frame_id: String::new() })
}
