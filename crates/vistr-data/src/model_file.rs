//! The model-file container: the one place where a serde format (bincode 2)
//! is used, so switching formats is a change to this module alone.
//!
//! Layout (little-endian): magic `VISTRMDL`; container version `u32`; the
//! model kind as a `u16` length and UTF-8 bytes; the payload's own version
//! `u32`; the payload length `u64`; its CRC-32 `u32`; the payload. A file that
//! is truncated, damaged, of another kind or of another version is refused
//! with a message saying which, never half-read. Writes are atomic.

use std::io::Write;
use std::path::Path;

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::error::{DataError, Result};

const MAGIC: &[u8; 8] = b"VISTRMDL";
const CONTAINER_VERSION: u32 = 1;

fn config() -> bincode::config::Configuration {
    bincode::config::standard()
}

/// Saves `value` as a model of `kind` (e.g. `"vistr-tr"`) at payload `version`.
///
/// # Errors
/// If serialization or the write fails; the old file, if any, is then left as it was.
pub fn save<T: Serialize>(path: impl AsRef<Path>, kind: &str, version: u32, value: &T) -> Result<()> {
    let path = path.as_ref();
    let bytes = to_bytes(kind, version, value).map_err(|e| e.at(path))?;
    write_atomically(path, &bytes)
}

/// `value` as the bytes of a model file of `kind` at payload `version` (what [`save`]
/// writes), for state kept elsewhere than in a file (a checkpoint sent over a network, say).
///
/// # Errors
/// If `value` does not serialize or `kind` is longer than 65,535 bytes.
pub fn to_bytes<T: Serialize>(kind: &str, version: u32, value: &T) -> Result<Vec<u8>> {
    let payload = encode_payload(value)?;
    let kind_len = u16::try_from(kind.len()).map_err(|_| in_memory("model kind name too long".into()))?;
    let mut bytes = Vec::with_capacity(payload.len() + 64);
    bytes.extend_from_slice(MAGIC);
    bytes.extend_from_slice(&CONTAINER_VERSION.to_le_bytes());
    bytes.extend_from_slice(&kind_len.to_le_bytes());
    bytes.extend_from_slice(kind.as_bytes());
    bytes.extend_from_slice(&version.to_le_bytes());
    bytes.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    bytes.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
    bytes.extend_from_slice(&payload);
    Ok(bytes)
}

/// Decodes bytes made by [`to_bytes`]; errors name `origin` (a file, or a label such as
/// `"<checkpoint>"`).
///
/// # Errors
/// As [`load`].
pub fn from_bytes<T: DeserializeOwned>(origin: impl AsRef<Path>, bytes: &[u8], kind: &str, version: u32) -> Result<T> {
    decode(origin.as_ref(), bytes, kind, version)
}

/// The CRC-32 and length of `value`'s payload: what identifies a model's content (two
/// values with the same payload are the same model), e.g. to bind state to the model it
/// was computed with.
///
/// # Errors
/// If `value` does not serialize.
pub fn fingerprint<T: Serialize>(value: &T) -> Result<(u32, u64)> {
    let payload = encode_payload(value)?;
    Ok((crc32fast::hash(&payload), payload.len() as u64))
}

fn encode_payload<T: Serialize>(value: &T) -> Result<Vec<u8>> {
    bincode::serde::encode_to_vec(value, config()).map_err(|e| in_memory(format!("cannot encode the model: {e}")))
}

/// An error about bytes not (yet) tied to a file.
fn in_memory(message: String) -> DataError {
    DataError::ModelFile { path: "<in memory>".into(), message }
}

/// Loads a model of `kind` at payload `version` from `path`.
///
/// # Errors
/// A missing file, a file that is not a vistr model, truncated, damaged
/// (checksum), of another kind or version, or whose payload does not decode.
pub fn load<T: DeserializeOwned>(path: impl AsRef<Path>, kind: &str, version: u32) -> Result<T> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
    decode(path, &bytes, kind, version)
}

/// The kind and payload version recorded in a model file, without decoding it.
///
/// # Errors
/// As [`load`], except for the kind, version and payload checks.
pub fn peek(path: impl AsRef<Path>) -> Result<(String, u32)> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
    let header = parse_header(path, &bytes)?;
    Ok((header.kind.to_string(), header.version))
}

struct Header<'a> {
    kind: &'a str,
    version: u32,
    payload: &'a [u8],
}

fn parse_header<'a>(path: &Path, bytes: &'a [u8]) -> Result<Header<'a>> {
    let fail = |message: String| DataError::ModelFile { path: path.to_path_buf(), message };
    let truncated = || fail(format!("truncated model file ({} bytes): the header is incomplete", bytes.len()));
    let mut at = 0usize;
    let mut take = |n: usize| -> Result<&'a [u8]> {
        let slice = bytes.get(at..at + n).ok_or_else(truncated)?;
        at += n;
        Ok(slice)
    };
    if take(MAGIC.len()).ok() != Some(MAGIC.as_slice()) {
        return Err(fail("not a vistr model file (bad magic bytes)".into()));
    }
    let container = u32::from_le_bytes(take(4)?.try_into().expect("4 bytes"));
    if container != CONTAINER_VERSION {
        return Err(fail(format!("model container version {container}; this build reads version {CONTAINER_VERSION}")));
    }
    let kind_len = u16::from_le_bytes(take(2)?.try_into().expect("2 bytes")) as usize;
    let kind = std::str::from_utf8(take(kind_len)?).map_err(|_| fail("model kind is not UTF-8".into()))?;
    let version = u32::from_le_bytes(take(4)?.try_into().expect("4 bytes"));
    let len = u64::from_le_bytes(take(8)?.try_into().expect("8 bytes"));
    let crc = u32::from_le_bytes(take(4)?.try_into().expect("4 bytes"));
    let payload = &bytes[at..];
    if (payload.len() as u64) < len {
        return Err(fail(format!("truncated model file: payload of {len} bytes, only {} present", payload.len())));
    }
    if payload.len() as u64 > len {
        return Err(fail(format!("{} unexpected bytes after the payload", payload.len() as u64 - len)));
    }
    if crc32fast::hash(payload) != crc {
        return Err(fail("corrupt model file: payload checksum mismatch".into()));
    }
    Ok(Header { kind, version, payload })
}

fn decode<T: DeserializeOwned>(path: &Path, bytes: &[u8], kind: &str, version: u32) -> Result<T> {
    let fail = |message: String| DataError::ModelFile { path: path.to_path_buf(), message };
    let header = parse_header(path, bytes)?;
    if header.kind != kind {
        return Err(fail(format!("holds a \"{}\" model, expected \"{kind}\"", header.kind)));
    }
    if header.version != version {
        return Err(fail(format!(
            "\"{kind}\" model of version {}; this build reads version {version}",
            header.version
        )));
    }
    let (value, used) = bincode::serde::decode_from_slice(header.payload, config())
        .map_err(|e| fail(format!("payload does not decode as a \"{kind}\" model: {e}")))?;
    if used != header.payload.len() {
        return Err(fail(format!("payload has {} bytes left over after decoding", header.payload.len() - used)));
    }
    Ok(value)
}

/// Writes `bytes` to a temporary file beside `path`, then renames it over `path`.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    let folder = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let mut temp = tempfile::Builder::new()
        .prefix(".vistr-")
        .suffix(".tmp")
        .tempfile_in(folder)
        .map_err(|e| DataError::io(folder, e))?;
    temp.write_all(bytes).map_err(|e| DataError::io(temp.path(), e))?;
    temp.as_file().sync_data().map_err(|e| DataError::io(temp.path(), e))?;
    temp.persist(path).map_err(|e| DataError::io(path, e.error))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::StoredMatrix;

    #[derive(Debug, PartialEq, serde::Serialize, serde::Deserialize)]
    struct Model {
        name: String,
        weights: StoredMatrix,
    }

    fn model() -> Model {
        Model { name: "tr".into(), weights: StoredMatrix::new(2, 3, vec![1.0, -2.0, 3.5, 0.0, 1e-300, f64::MAX]) }
    }

    fn saved() -> (tempfile::TempDir, std::path::PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.vistr");
        save(&path, "test-model", 3, &model()).unwrap();
        (dir, path)
    }

    fn message(path: &Path) -> String {
        load::<Model>(path, "test-model", 3).unwrap_err().to_string()
    }

    #[test]
    fn round_trip() {
        let (_dir, path) = saved();
        assert_eq!(load::<Model>(&path, "test-model", 3).unwrap(), model());
        assert_eq!(peek(&path).unwrap(), ("test-model".to_string(), 3));
    }

    #[test]
    fn every_truncation_is_refused() {
        let (_dir, path) = saved();
        let bytes = std::fs::read(&path).unwrap();
        for len in 0..bytes.len() {
            std::fs::write(&path, &bytes[..len]).unwrap();
            let error = message(&path);
            assert!(error.contains("truncated") || error.contains("bad magic"), "{len}: {error}");
        }
    }

    #[test]
    fn corruption_is_refused() {
        let (_dir, path) = saved();
        let mut bytes = std::fs::read(&path).unwrap();
        let last = bytes.len() - 1;
        bytes[last] ^= 0x40;
        std::fs::write(&path, &bytes).unwrap();
        assert!(message(&path).ends_with("corrupt model file: payload checksum mismatch"));
    }

    #[test]
    fn wrong_kind_and_version_are_refused() {
        let (_dir, path) = saved();
        let kind = load::<Model>(&path, "other", 3).unwrap_err().to_string();
        assert!(kind.ends_with("holds a \"test-model\" model, expected \"other\""), "{kind}");
        let version = load::<Model>(&path, "test-model", 4).unwrap_err().to_string();
        assert!(version.ends_with("\"test-model\" model of version 3; this build reads version 4"), "{version}");
    }

    #[test]
    fn a_failed_save_leaves_the_old_file() {
        let (dir, path) = saved();
        let missing_folder = dir.path().join("no/such/folder/m.vistr");
        assert!(save(&missing_folder, "test-model", 3, &model()).is_err());
        assert_eq!(load::<Model>(&path, "test-model", 3).unwrap(), model());
    }
}
