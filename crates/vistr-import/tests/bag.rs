//! The bag reader against the committed bags of `fixtures/bags/`, written by
//! `fixtures/bags/make_bags.py` with independent writers (the Python `rosbags` package and
//! Foxglove's `mcap` writer). Every expected value comes from `fixtures/bags/expected.json`,
//! which that script computes from the simulated dataset, not from the bags.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde_json::Value;
use vistr_import::bag::{Bag, BagError, BagMessage, Compression, Storage};
use vistr_import::ros::{self, CompressedImage, Image, JointState};

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/bags")
}

fn expected() -> Value {
    let path = fixtures().join("expected.json");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

fn bags() -> Vec<Value> {
    expected()["bags"].as_array().unwrap().clone()
}

fn bad(path: &str) -> Value {
    expected()["bad"]
        .as_array()
        .unwrap()
        .iter()
        .find(|b| b["path"] == path)
        .unwrap_or_else(|| panic!("expected.json lists no bad bag {path}"))
        .clone()
}

fn open(entry: &Value) -> Bag {
    let path = fixtures().join(entry["path"].as_str().unwrap());
    Bag::open(&path).unwrap_or_else(|e| panic!("{e}"))
}

fn u64_of(v: &Value) -> u64 {
    v.as_u64().unwrap_or_else(|| panic!("not a u64: {v}"))
}

fn all_messages(bag: &Bag) -> Vec<BagMessage> {
    bag.messages(&[]).unwrap().collect::<Result<Vec<_>, _>>().unwrap_or_else(|e| panic!("{e}"))
}

/// The joint states of a bag: (log time, stamp, names, positions).
fn joint_states(bag: &Bag) -> Vec<(u64, i64, Vec<String>, Vec<f64>)> {
    bag.messages(&["/joint_states"])
        .unwrap()
        .map(|m| {
            let m = m.unwrap_or_else(|e| panic!("{e}"));
            let s: JointState = m.decode().unwrap_or_else(|e| panic!("{e}"));
            (m.log_time_ns, s.header.stamp.as_ns(), s.name, s.position)
        })
        .collect()
}

#[test]
fn every_bag_opens_with_its_topics_types_and_counts() {
    let bags = bags();
    assert!(bags.len() >= 20, "expected.json lists {} bags", bags.len());
    for entry in &bags {
        let bag = open(entry);
        let name = entry["path"].as_str().unwrap();
        let storage = match entry["storage"].as_str().unwrap() {
            "mcap" => Storage::Mcap,
            "sqlite3" => Storage::Sqlite3,
            s => panic!("{s}"),
        };
        assert_eq!(bag.storage(), storage, "{name}");
        let compression = match entry["compression"]["mode"].as_str().unwrap() {
            "none" => Compression::None,
            "file" => Compression::File,
            "message" => Compression::Message,
            s => panic!("{s}"),
        };
        assert_eq!(bag.compression(), compression, "{name}");
        let files: Vec<PathBuf> =
            entry["files"].as_array().unwrap().iter().map(|f| fixtures().join(f.as_str().unwrap())).collect();
        assert_eq!(bag.files().map(Path::to_path_buf).collect::<Vec<_>>(), files, "{name}");

        let mut topics: Vec<_> = bag
            .topics()
            .iter()
            .map(|t| (t.name.clone(), t.type_name.clone(), t.serialization_format.clone(), t.message_count))
            .collect();
        topics.sort();
        let want: Vec<_> = entry["topics"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| {
                (
                    t["name"].as_str().unwrap().to_string(),
                    t["type"].as_str().unwrap().to_string(),
                    t["serialization_format"].as_str().unwrap().to_string(),
                    Some(u64_of(&t["count"])),
                )
            })
            .collect();
        assert_eq!(topics, want, "{name}");
    }
}

#[test]
fn messages_come_in_log_time_order_with_the_expected_values() {
    for entry in &bags() {
        let name = entry["path"].as_str().unwrap();
        let bag = open(entry);
        let messages = all_messages(&bag);
        assert!(
            messages.windows(2).all(|w| w[0].log_time_ns <= w[1].log_time_ns),
            "{name}: messages out of log-time order"
        );
        assert_eq!(messages[0].log_time_ns, u64_of(&entry["first_log_time_ns"]), "{name}");
        assert_eq!(messages.last().unwrap().log_time_ns, u64_of(&entry["last_log_time_ns"]), "{name}");
        // Per topic: the count, and each message's sequence is its position.
        let mut by_topic: BTreeMap<&str, Vec<&BagMessage>> = BTreeMap::new();
        for m in &messages {
            by_topic.entry(m.topic.as_str()).or_default().push(m);
        }
        for t in entry["topics"].as_array().unwrap() {
            let list = &by_topic[t["name"].as_str().unwrap()];
            assert_eq!(list.len() as u64, u64_of(&t["count"]), "{name}");
            assert!(list.iter().enumerate().all(|(i, m)| m.sequence == i as u64), "{name}");
        }
        let files: Vec<PathBuf> =
            entry["files"].as_array().unwrap().iter().map(|f| fixtures().join(f.as_str().unwrap())).collect();
        assert!(messages.iter().all(|m| files.contains(&m.file)), "{name}");

        let joints = &by_topic["/joint_states"];
        for sample in entry["joint_samples"].as_array().unwrap() {
            let m = joints[u64_of(&sample["index"]) as usize];
            assert_eq!(m.log_time_ns, u64_of(&sample["log_time_ns"]), "{name}");
            let state: JointState = m.decode().unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(state.header.stamp.as_ns(), sample["stamp_ns"].as_i64().unwrap(), "{name}");
            let names: Vec<&str> = sample["name"].as_array().unwrap().iter().map(|n| n.as_str().unwrap()).collect();
            assert_eq!(state.name, names, "{name}");
            let want: Vec<f64> = sample["position"].as_array().unwrap().iter().map(|p| p.as_f64().unwrap()).collect();
            assert_eq!(state.position.len(), want.len(), "{name}");
            for (got, want) in state.position.iter().zip(&want) {
                assert!((got - want).abs() <= 1e-12, "{name}: position {got} != {want}");
            }
        }

        let mask = &entry["mask"];
        let masks = &by_topic[mask["topic"].as_str().unwrap()];
        for sample in entry["mask_samples"].as_array().unwrap() {
            let m = masks[u64_of(&sample["index"]) as usize];
            assert_eq!(m.log_time_ns, u64_of(&sample["log_time_ns"]), "{name}");
            let (stamp, data) = match mask["type"].as_str().unwrap() {
                ros::COMPRESSED_IMAGE => {
                    let image: CompressedImage = m.decode().unwrap_or_else(|e| panic!("{e}"));
                    assert_eq!(image.format, "png", "{name}");
                    (image.header.stamp, image.data)
                }
                ros::IMAGE => {
                    let image: Image = m.decode().unwrap_or_else(|e| panic!("{e}"));
                    assert_eq!(image.encoding, "mono8", "{name}");
                    assert_eq!(u64::from(image.height), u64_of(&mask["height"]), "{name}");
                    assert_eq!(u64::from(image.width), u64_of(&mask["width"]), "{name}");
                    assert_eq!(image.step, image.width, "{name}");
                    let foreground = image.data.iter().filter(|&&b| b != 0).count() as u64;
                    assert_eq!(foreground, u64_of(&sample["foreground_pixels"]), "{name}");
                    let value = u64_of(&mask["foreground_value"]) as u8;
                    assert!(image.data.iter().all(|&b| b == 0 || b == value), "{name}");
                    (image.header.stamp, image.data)
                }
                t => panic!("{name}: mask type {t}"),
            };
            assert_eq!(stamp.as_ns(), sample["stamp_ns"].as_i64().unwrap(), "{name}");
            assert_eq!(data.len() as u64, u64_of(&sample["data_len"]), "{name}");
            assert_eq!(u64::from(crc32fast::hash(&data)), u64_of(&sample["data_crc32"]), "{name}");
        }
    }
}

#[test]
fn compressed_split_and_big_endian_bags_decode_to_the_plain_one() {
    let bags = bags();
    let plain = bags.iter().find(|b| b["path"] == "formats/mcap-none").unwrap();
    let reference = joint_states(&open(plain));
    assert!(reference.len() > 1000);
    let mut compared = Vec::new();
    for entry in bags.iter().filter(|b| b["run"] == plain["run"] && b["path"] != plain["path"]) {
        let name = entry["path"].as_str().unwrap();
        let states = joint_states(&open(entry));
        assert_eq!(states.len(), reference.len(), "{name}");
        for (a, b) in states.iter().zip(&reference) {
            // Bit for bit: the same doubles, whatever the byte order or compression.
            assert_eq!(a, b, "{name}");
        }
        compared.push(name.to_string());
    }
    for must in [
        "formats/mcap-be",
        "formats/sqlite3-file-zstd",
        "formats/sqlite3-message-zstd",
        "formats/mcap-file-zstd/mcap-file-zstd.mcap.zstd",
        "formats/foxglove-lz4.mcap",
        "formats/sqlite3-split",
    ] {
        assert!(compared.iter().any(|c| c == must), "{must} not compared: {compared:?}");
    }
}

#[test]
fn a_split_bag_reads_its_files_in_turn() {
    for name in ["formats/mcap-split", "formats/sqlite3-split"] {
        let entry = bags().into_iter().find(|b| b["path"] == name).unwrap();
        let bag = open(&entry);
        let files: Vec<PathBuf> = bag.files().map(Path::to_path_buf).collect();
        assert_eq!(files.len(), 3);
        let order: Vec<usize> =
            all_messages(&bag).iter().map(|m| files.iter().position(|f| *f == m.file).unwrap()).collect();
        assert!(order.windows(2).all(|w| w[0] <= w[1]), "{name}");
        assert_eq!((order[0], *order.last().unwrap()), (0, 2), "{name}");
    }
}

fn error_names(err: &BagError, entry: &Value) {
    let text = err.to_string();
    let file = fixtures().join(entry["file"].as_str().unwrap());
    assert!(text.starts_with(&file.display().to_string()), "{text:?} does not start with {}", file.display());
    for word in entry["message_contains"].as_array().unwrap() {
        assert!(text.contains(word.as_str().unwrap()), "{text:?} lacks {word}");
    }
}

#[test]
fn bad_bags_are_refused_naming_the_file_and_the_problem() {
    let expected = expected();
    let mut checked = 0;
    for entry in expected["bad"].as_array().unwrap() {
        let path = fixtures().join(entry["path"].as_str().unwrap());
        match entry["fails"].as_str().unwrap() {
            "open" => {
                let err = Bag::open(&path).expect_err(entry["path"].as_str().unwrap());
                error_names(&err, entry);
            }
            "messages" => {
                let bag = Bag::open(&path).unwrap_or_else(|e| panic!("{e}"));
                let topic = entry["topic"].as_str().unwrap();
                let err = bag.messages(&[topic]).err().expect("a json topic is refused");
                assert!(matches!(err, BagError::UnsupportedSerialization { .. }), "{err}");
                error_names(&err, entry);
                // The other topics still read.
                assert!(bag.messages(&["/joint_states"]).unwrap().all(|m| m.is_ok()));
            }
            "import" => continue,
            other => panic!("{other}"),
        }
        checked += 1;
    }
    assert!(checked >= 6, "{checked} bad bags checked");
}

#[test]
fn the_truncated_files_say_truncated() {
    let mcap = Bag::open(&fixtures().join("bad/truncated-mcap")).unwrap_err();
    assert!(matches!(mcap, BagError::Corrupt { storage: "mcap", .. }), "{mcap}");
    assert!(mcap.to_string().contains("cut short"), "{mcap}");
    let db3 = Bag::open(&fixtures().join("bad/truncated-db3")).unwrap_err();
    assert!(matches!(db3, BagError::Corrupt { storage: "sqlite3", .. }), "{db3}");
    assert!(db3.to_string().contains("truncated"), "{db3}");
}

#[test]
fn bags_an_importer_must_refuse_read_as_they_are() {
    let unknown = bad("bad/unknown-mask-type");
    let bag = open(&unknown);
    let mask = bag.topic(unknown["mask"]["topic"].as_str().unwrap()).unwrap();
    assert_eq!(mask.type_name, unknown["mask"]["type"].as_str().unwrap());
    assert!(mask.type_name != ros::IMAGE && mask.type_name != ros::COMPRESSED_IMAGE);

    for name in ["bad/renamed-joints", "bad/name-count-mismatch"] {
        let entry = bad(name);
        let states = joint_states(&open(&entry));
        let order: Vec<&str> = entry["joint_order"].as_array().unwrap().iter().map(|n| n.as_str().unwrap()).collect();
        assert!(states.iter().all(|s| s.2 == order), "{name}");
        let positions = entry["joint_samples"][0]["position"].as_array().unwrap().len();
        assert!(states.iter().all(|s| s.3.len() == positions), "{name}");
    }
    let mismatch = joint_states(&open(&bad("bad/name-count-mismatch")));
    assert!(mismatch.iter().all(|s| s.2.len() + 1 == s.3.len()));
}

#[test]
fn an_absent_topic_names_the_bag_and_the_topics_present() {
    let entry = bags().into_iter().find(|b| b["path"] == "formats/sqlite3").unwrap();
    let bag = open(&entry);
    let err = bag.topic("/camera/mask").unwrap_err();
    assert!(matches!(err, BagError::TopicMissing { .. }));
    let text = err.to_string();
    assert!(text.starts_with(&bag.path().display().to_string()), "{text}");
    assert!(text.contains("/camera/mask"), "{text}");
    for t in entry["topics"].as_array().unwrap() {
        let listed = format!("{} ({})", t["name"].as_str().unwrap(), t["type"].as_str().unwrap());
        assert!(text.contains(&listed), "{text} lacks {listed}");
    }
    let err = bag.messages(&["/joint_states", "/camera/mask"]).err().unwrap();
    assert!(matches!(err, BagError::TopicMissing { ref topic, .. } if topic == "/camera/mask"));
}

/// A copy of a fixture bag in a temporary folder, to damage.
fn copy_bag(rel: &str) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let src = fixtures().join(rel);
    let dst = dir.path().join(src.file_name().unwrap());
    std::fs::create_dir(&dst).unwrap();
    for f in std::fs::read_dir(&src).unwrap() {
        let f = f.unwrap().path();
        std::fs::copy(&f, dst.join(f.file_name().unwrap())).unwrap();
    }
    (dir, dst)
}

#[test]
fn a_damaged_per_file_compressed_bag_fails_naming_the_file() {
    let (_dir, bag_dir) = copy_bag("formats/sqlite3-file-zstd");
    let file = bag_dir.join("sqlite3-file-zstd.db3.zstd");
    let data = std::fs::read(&file).unwrap();
    std::fs::write(&file, &data[..data.len() / 2]).unwrap();
    // The folder opens from its metadata; decompressing the file when read fails.
    let bag = Bag::open(&bag_dir).unwrap();
    let err = bag.messages(&["/joint_states"]).unwrap().find_map(Result::err).unwrap();
    assert!(matches!(err, BagError::Corrupt { storage: "zstd", .. }), "{err}");
    assert!(err.to_string().starts_with(&file.display().to_string()), "{err}");
    // Opened alone, it fails at once.
    let err = Bag::open(&file).unwrap_err();
    assert!(err.to_string().starts_with(&file.display().to_string()), "{err}");
}

#[test]
fn a_damaged_compressed_message_fails_naming_its_topic_and_position() {
    let (_dir, bag_dir) = copy_bag("formats/sqlite3-message-zstd");
    let file = bag_dir.join("sqlite3-message-zstd.db3");
    {
        let conn = rusqlite::Connection::open(&file).unwrap();
        // The 11th joint state: zstd's magic, then garbage.
        conn.execute(
            "UPDATE messages SET data = X'28B52FFD00DEADBEEF' WHERE id = (
               SELECT m.id FROM messages m JOIN topics t ON m.topic_id = t.id
               WHERE t.name = '/joint_states' ORDER BY m.timestamp, m.id LIMIT 1 OFFSET 10)",
            [],
        )
        .unwrap();
    }
    let bag = Bag::open(&bag_dir).unwrap();
    let results: Vec<_> = bag.messages(&["/joint_states"]).unwrap().collect();
    assert_eq!(results.len(), 11, "ten good messages, then the error, then nothing");
    let err = results[10].as_ref().unwrap_err();
    assert!(matches!(err, BagError::Message { topic, sequence: 10, .. } if topic == "/joint_states"), "{err}");
    let text = err.to_string();
    assert!(text.starts_with(&file.display().to_string()), "{text}");
    assert!(text.contains("zstd"), "{text}");
}

#[test]
fn a_message_of_another_type_fails_to_decode_naming_it() {
    let entry = bags().into_iter().find(|b| b["path"] == "formats/mcap-none").unwrap();
    let bag = open(&entry);
    let m = bag.messages(&["/tracker/mask/compressed"]).unwrap().nth(3).unwrap().unwrap();
    let err = m.decode::<JointState>().unwrap_err();
    assert!(matches!(err, BagError::Decode { sequence: 3, .. }), "{err}");
    let text = err.to_string();
    assert!(text.contains("/tracker/mask/compressed") && text.contains("JointState"), "{text}");
}

#[test]
fn the_public_types_can_cross_threads() {
    fn send_sync<T: Send + Sync>() {}
    send_sync::<Bag>();
    send_sync::<BagMessage>();
    send_sync::<BagError>();
    fn send<T: Send>(_: &T) {}
    let entry = bags().into_iter().find(|b| b["path"] == "formats/sqlite3").unwrap();
    let bag = open(&entry);
    send(&bag.messages(&[]).unwrap());
}
