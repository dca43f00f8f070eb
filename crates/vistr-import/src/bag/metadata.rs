//! rosbag2's `metadata.yaml`: which storage plugin, which files, which compression, which topics.
//!
//! The same YAML is also embedded in the storage files themselves (the MCAP metadata record
//! `rosbag2` / `serialized_metadata`, the sqlite3 table `metadata`), with or without the top-level
//! `rosbag2_bagfile_information` key; [`BagInfo::parse`] reads all three forms. Unknown keys are
//! ignored, so every metadata version from Foxy's 4 to Jazzy's 9 reads alike.

use serde::Deserialize;

/// The top-level document of `metadata.yaml`.
#[derive(Debug, Deserialize)]
struct Document {
    rosbag2_bagfile_information: BagInfo,
}

/// `rosbag2_bagfile_information`: the fields a reader needs.
#[derive(Debug, Clone, Deserialize)]
pub(crate) struct BagInfo {
    #[serde(default)]
    pub storage_identifier: String,
    #[serde(default)]
    pub relative_file_paths: Vec<String>,
    #[serde(default)]
    pub compression_format: String,
    #[serde(default)]
    pub compression_mode: String,
    #[serde(default)]
    pub topics_with_message_count: Vec<TopicWithCount>,
    #[serde(default)]
    pub files: Vec<FileInfo>,
}

#[derive(Debug, Clone, Deserialize)]
pub(crate) struct TopicWithCount {
    pub topic_metadata: TopicMetadata,
    #[serde(default)]
    pub message_count: Option<u64>,
}

#[derive(Debug, Clone, Deserialize)]
pub(crate) struct TopicMetadata {
    pub name: String,
    #[serde(rename = "type")]
    pub type_name: String,
    #[serde(default)]
    pub serialization_format: String,
}

/// One entry of `files` (rosbag2 metadata version 5 and later).
#[derive(Debug, Clone, Deserialize)]
pub(crate) struct FileInfo {
    pub path: String,
    #[serde(default)]
    pub starting_time: Option<StartingTime>,
}

#[derive(Debug, Clone, Deserialize)]
pub(crate) struct StartingTime {
    pub nanoseconds_since_epoch: i64,
}

impl BagInfo {
    /// Parses either a whole `metadata.yaml` or the bare `rosbag2_bagfile_information` mapping.
    pub(crate) fn parse(text: &str) -> Result<BagInfo, serde_yaml_ng::Error> {
        match serde_yaml_ng::from_str::<Document>(text) {
            Ok(doc) => Ok(doc.rosbag2_bagfile_information),
            Err(wrapped) => serde_yaml_ng::from_str::<BagInfo>(text).map_err(|_| wrapped),
        }
    }

    /// The starting time the metadata gives for the storage file `path`, if it gives one.
    pub(crate) fn file_start_ns(&self, path: &str) -> Option<u64> {
        self.files
            .iter()
            .find(|f| f.path == path)
            .and_then(|f| f.starting_time.as_ref())
            .and_then(|t| u64::try_from(t.nanoseconds_since_epoch).ok())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const JAZZY: &str = "rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 1000
  starting_time:
    nanoseconds_since_epoch: 1765000000000000000
  message_count: 3
  topics_with_message_count:
    - topic_metadata:
        name: /joint_states
        type: sensor_msgs/msg/JointState
        serialization_format: cdr
        offered_qos_profiles:
          - history: keep_last
        type_description_hash: RIHS01_abc
      message_count: 3
  compression_format: zstd
  compression_mode: FILE
  relative_file_paths:
    - bag_0.mcap.zstd
  files:
    - path: bag_0.mcap.zstd
      starting_time:
        nanoseconds_since_epoch: 1765000000000000000
      duration:
        nanoseconds: 1000
      message_count: 3
  custom_data: ~
  ros_distro: jazzy
";

    #[test]
    fn reads_a_jazzy_metadata_file() {
        let info = BagInfo::parse(JAZZY).unwrap();
        assert_eq!(info.storage_identifier, "mcap");
        assert_eq!(info.relative_file_paths, ["bag_0.mcap.zstd"]);
        assert_eq!(info.compression_mode, "FILE");
        assert_eq!(info.compression_format, "zstd");
        let topic = &info.topics_with_message_count[0];
        assert_eq!(topic.topic_metadata.name, "/joint_states");
        assert_eq!(topic.topic_metadata.type_name, "sensor_msgs/msg/JointState");
        assert_eq!(topic.message_count, Some(3));
        assert_eq!(info.file_start_ns("bag_0.mcap.zstd"), Some(1_765_000_000_000_000_000));
        assert_eq!(info.file_start_ns("other.mcap"), None);
    }

    #[test]
    fn reads_the_bare_mapping_embedded_in_storage_files() {
        let bare: String = JAZZY.lines().skip(1).map(|l| format!("{}\n", l.strip_prefix("  ").unwrap_or(l))).collect();
        let info = BagInfo::parse(&bare).unwrap();
        assert_eq!(info.storage_identifier, "mcap");
        assert_eq!(info.topics_with_message_count.len(), 1);
    }

    #[test]
    fn a_malformed_file_is_an_error() {
        assert!(BagInfo::parse("rosbag2_bagfile_information: [1, 2").is_err());
    }
}
