//! What `vistr watch` runs: per cell, its id, model file, feed and checkpoint file, from
//! command-line flags for one cell or from a TOML or JSON file for many.
//!
//! ```toml
//! out = "reports.csv"          # every cell's rows, with a `cell` column
//! client_id = "vistr-watch"    # MQTT: the persistent session's id (one watch per id)
//!
//! [[cell]]
//! id = "press-3"
//! model = "models/press-3.vmodel"
//! feed = "dir:/srv/tracker/press-3/run-0042"
//! checkpoint = "state/press-3.ckpt"
//! angle_unit = "deg"           # of the feed's readings: deg (default) or rad
//! max_skew_s = 0.0333          # default: one frame period of the model
//!
//! [[cell]]
//! id = "weld-1"
//! model = "models/weld-1.vmodel"
//! feed = "mqtt://127.0.0.1:1883"   # topics vistr/weld-1/...; mqtt://HOST:PORT/PREFIX for another prefix
//! checkpoint = "state/weld-1.ckpt" # its journal is the folder state/weld-1.ckpt.journal
//!
//! [mqtt]                           # optional: how the watch and its broker trust each other
//! ca_file = "certs/plant-ca.pem"   # mqtts:// feeds: the CA of the broker's certificate (default: the system's)
//! client_cert = "certs/vistr.pem"  # optional, with client_key: for brokers that require a client certificate
//! client_key = "certs/vistr.key"
//! username = "vistr"
//! password_file = "secrets/mqtt"   # its first line is the password
//! ```
//!
//! Relative paths are relative to the file's folder. Unknown keys are refused, so a
//! misspelt setting is not silently ignored.

use std::path::{Path, PathBuf};

use serde::Deserialize;
use vistr_data::AngleUnit;

use crate::pairing::PairingSettings;

/// Where a cell's frames come from.
#[derive(Clone, Debug, PartialEq)]
pub enum FeedSpec {
    /// `dir:RUN_DIR`: a run folder a tracker writes, frame by frame.
    Dir(PathBuf),
    /// `mqtt://HOST:PORT[/PREFIX]` (or `mqtts://`, over TLS): the cell's topics on a broker
    /// ([`crate::protocol`]).
    Mqtt(BrokerSpec),
}

/// A broker and the prefix of vistr's topics on it.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct BrokerSpec {
    /// Its host name or address (the name its TLS certificate must carry, over TLS).
    pub host: String,
    /// Its port (1883 when not given; 8883 over TLS).
    pub port: u16,
    /// The topics' first levels (`vistr` when not given).
    pub prefix: String,
    /// Whether the connection is over TLS (`mqtts://`).
    pub tls: bool,
}

impl BrokerSpec {
    /// Parses what follows `mqtt://` (`tls` false) or `mqtts://` (`tls` true):
    /// `HOST[:PORT][/PREFIX]`.
    ///
    /// # Errors
    /// An empty host, a port that is not a number, or a prefix with wildcards.
    pub fn parse(text: &str, tls: bool) -> Result<Self, String> {
        let scheme = if tls { "mqtts" } else { "mqtt" };
        let (address, prefix) = match text.split_once('/') {
            Some((address, prefix)) => (address, prefix.trim_end_matches('/')),
            None => (text, crate::protocol::DEFAULT_PREFIX),
        };
        let (host, port) = match address.rsplit_once(':') {
            Some((host, port)) => (
                host,
                port.parse::<u16>()
                    .map_err(|_| format!("{scheme}://{text}: the port `{port}` is not a port number"))?,
            ),
            None => (address, if tls { 8883 } else { 1883 }),
        };
        if host.is_empty() {
            return Err(format!("{scheme}://{text}: no host, as in {scheme}://127.0.0.1"));
        }
        if prefix.is_empty() || prefix.contains(['+', '#']) {
            return Err(format!("{scheme}://{text}: the topic prefix `{prefix}` must be non-empty, without + or #"));
        }
        Ok(Self { host: host.to_string(), port, prefix: prefix.to_string(), tls })
    }
}

impl std::fmt::Display for BrokerSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let scheme = if self.tls { "mqtts" } else { "mqtt" };
        write!(f, "{scheme}://{}:{}/{}", self.host, self.port, self.prefix)
    }
}

/// How a watch and its MQTT broker trust each other: TLS settings for `mqtts://` feeds, and
/// a user name and password (docs/live.md, "Security").
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct MqttSecurity {
    /// The CA certificates (PEM) the broker's certificate must chain to; `None` for the
    /// system's trusted roots.
    pub ca_file: Option<PathBuf>,
    /// The watch's own certificate chain (PEM), for a broker that requires one; with
    /// `client_key`.
    pub client_cert: Option<PathBuf>,
    /// The private key (PEM) of `client_cert`.
    pub client_key: Option<PathBuf>,
    /// The user name given to the broker.
    pub username: Option<String>,
    /// A file whose first line is the password (never on the command line, where other
    /// users of the machine see it).
    pub password_file: Option<PathBuf>,
}

impl MqttSecurity {
    /// Checks that the settings go together and with the broker: a certificate with its
    /// key, a password with a user name, and TLS settings only for a TLS broker.
    ///
    /// # Errors
    /// The setting at fault, and why.
    pub fn check(&self, broker: Option<&BrokerSpec>) -> Result<(), (&'static str, String)> {
        if self.client_cert.is_some() != self.client_key.is_some() {
            let missing = if self.client_cert.is_some() { "client_key" } else { "client_cert" };
            return Err((missing, "a client certificate goes with its key: give both or neither".into()));
        }
        if self.password_file.is_some() && self.username.is_none() {
            return Err(("username", "a password needs the user name it belongs to".into()));
        }
        let tls_setting = [("ca_file", &self.ca_file), ("client_cert", &self.client_cert)]
            .into_iter()
            .find_map(|(name, value)| value.as_ref().map(|_| name));
        if let Some(name) = tls_setting {
            match broker {
                Some(broker) if !broker.tls => {
                    return Err((name, format!("a TLS setting, and the broker {broker} is not TLS: use mqtts://")));
                }
                None => return Err((name, "a TLS setting, and no cell has an mqtts:// feed".into())),
                Some(_) => {}
            }
        }
        Ok(())
    }

    /// The password: the first line of `password_file`, if there is one.
    ///
    /// # Errors
    /// The file not being readable, or empty.
    pub fn password(&self) -> Result<Option<String>, String> {
        let Some(path) = &self.password_file else { return Ok(None) };
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: cannot be read: {e}", path.display()))?;
        match text.lines().next() {
            Some(line) if !line.is_empty() => Ok(Some(line.to_string())),
            _ => Err(format!("{}: its first line, the password, is empty", path.display())),
        }
    }
}

impl FeedSpec {
    /// Parses `dir:PATH` (a relative path is taken relative to `base`) or
    /// `mqtt://HOST[:PORT][/PREFIX]` or `mqtts://...`.
    ///
    /// # Errors
    /// A feed of another kind, an empty path, or a bad broker address.
    pub fn parse(text: &str, base: &Path) -> Result<Self, String> {
        if let Some(broker) = text.strip_prefix("mqtt://") {
            return BrokerSpec::parse(broker, false).map(Self::Mqtt);
        }
        if let Some(broker) = text.strip_prefix("mqtts://") {
            return BrokerSpec::parse(broker, true).map(Self::Mqtt);
        }
        match text.split_once(':') {
            Some(("dir", path)) if !path.is_empty() => Ok(Self::Dir(base.join(path))),
            Some(("dir", _)) => Err("`dir:` needs a folder, as in dir:/srv/tracker/run-0042".into()),
            _ => Err(format!(
                "`{text}` is not a feed this version reads; feeds are dir:RUN_DIR, mqtt://HOST:PORT and mqtts://HOST:PORT"
            )),
        }
    }
}

impl std::fmt::Display for FeedSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Dir(path) => write!(f, "dir:{}", path.display()),
            Self::Mqtt(broker) => broker.fmt(f),
        }
    }
}

/// One cell to watch.
#[derive(Clone, Debug, PartialEq)]
pub struct CellConfig {
    /// The cell's id, the report's `cell` column.
    pub id: String,
    /// Its fitted detector.
    pub model: PathBuf,
    /// Its frames.
    pub feed: FeedSpec,
    /// Where its stream's state is kept, so that a restart resumes it.
    pub checkpoint: PathBuf,
    /// The unit of the feed's angles.
    pub angle_unit: AngleUnit,
    /// The largest gap between a mask's time and a reading paired with it; `None` for one
    /// frame period of the model.
    pub max_skew_s: Option<f64>,
}

/// The MQTT client id of a watch when none is configured.
pub const DEFAULT_CLIENT_ID: &str = "vistr-watch";

/// Everything `vistr watch` runs.
#[derive(Clone, Debug, PartialEq)]
pub struct WatchConfig {
    /// The report CSV (`-` for standard output).
    pub out: PathBuf,
    /// The MQTT client id of the watch's subscriptions: the broker keeps its session (and
    /// queues its messages) under this id while the watch is down. One watch per id.
    pub client_id: String,
    /// The cells.
    pub cells: Vec<CellConfig>,
    /// How the watch and its MQTT broker trust each other.
    pub mqtt: MqttSecurity,
}

/// A config file that cannot be used.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ConfigError {
    /// The file cannot be read.
    #[error("{path}: cannot be read: {message}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// It is not valid TOML or JSON of the expected shape.
    #[error("{path}: {message}")]
    Syntax {
        /// The file.
        path: PathBuf,
        /// The parser's message, with the line.
        message: String,
    },
    /// A field has a value that cannot be used.
    #[error("{path}: cell {cell}: {field}: {reason}")]
    Field {
        /// The file.
        path: PathBuf,
        /// The cell's id (or its position, when the id is the problem).
        cell: String,
        /// The field.
        field: &'static str,
        /// Why.
        reason: String,
    },
    /// A setting of the `[mqtt]` table cannot be used.
    #[error("{path}: [mqtt] {field}: {reason}")]
    Mqtt {
        /// The file.
        path: PathBuf,
        /// The setting.
        field: &'static str,
        /// Why.
        reason: String,
    },
    /// There is no cell.
    #[error("{path}: no [[cell]]: give at least one cell to watch")]
    NoCell {
        /// The file.
        path: PathBuf,
    },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileConfig {
    out: PathBuf,
    #[serde(default)]
    client_id: Option<String>,
    #[serde(rename = "cell")]
    cells: Vec<FileCell>,
    #[serde(default)]
    mqtt: Option<FileMqtt>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileMqtt {
    #[serde(default)]
    ca_file: Option<PathBuf>,
    #[serde(default)]
    client_cert: Option<PathBuf>,
    #[serde(default)]
    client_key: Option<PathBuf>,
    #[serde(default)]
    username: Option<String>,
    #[serde(default)]
    password_file: Option<PathBuf>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileCell {
    id: String,
    model: PathBuf,
    feed: String,
    checkpoint: PathBuf,
    #[serde(default)]
    angle_unit: Option<String>,
    #[serde(default)]
    max_skew_s: Option<f64>,
}

/// Parses `deg` or `rad`.
///
/// # Errors
/// Any other spelling.
pub fn parse_angle_unit(text: &str) -> Result<AngleUnit, String> {
    AngleUnit::parse(text).ok_or_else(|| format!("`{text}`: the angle unit is deg or rad"))
}

/// Checks a skew as the pairing does ([`PairingSettings::check`]).
///
/// # Errors
/// A skew the pairing refuses.
pub fn check_skew(max_skew_s: f64) -> Result<f64, String> {
    PairingSettings { max_skew_s, offset_s: 0.0 }.check().map(|()| max_skew_s).map_err(|e| e.to_string())
}

impl WatchConfig {
    /// Reads a config file: JSON when its name ends in `.json`, TOML otherwise.
    ///
    /// # Errors
    /// A file that cannot be read or parsed, an unknown key, a bad feed, unit or skew, two
    /// cells with one id or one checkpoint file, or no cell.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| ConfigError::Read { path: path.to_path_buf(), message: e.to_string() })?;
        let syntax = |message: String| ConfigError::Syntax { path: path.to_path_buf(), message };
        let file: FileConfig = if path.extension().is_some_and(|e| e == "json") {
            serde_json::from_str(&text).map_err(|e| syntax(e.to_string()))?
        } else {
            toml::from_str(&text).map_err(|e| syntax(e.to_string().trim_end().to_string()))?
        };
        let base = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
        if file.cells.is_empty() {
            return Err(ConfigError::NoCell { path: path.to_path_buf() });
        }
        let mut cells = Vec::with_capacity(file.cells.len());
        for (k, cell) in file.cells.into_iter().enumerate() {
            let field = |cell: &str, field, reason| ConfigError::Field {
                path: path.to_path_buf(),
                cell: cell.to_string(),
                field,
                reason,
            };
            if let Err(reason) = crate::protocol::check_cell_id(&cell.id) {
                return Err(field(&format!("#{}", k + 1), "id", reason));
            }
            let feed = FeedSpec::parse(&cell.feed, base).map_err(|r| field(&cell.id, "feed", r))?;
            let angle_unit = match &cell.angle_unit {
                Some(text) => parse_angle_unit(text).map_err(|r| field(&cell.id, "angle_unit", r))?,
                None => AngleUnit::Deg,
            };
            let max_skew_s =
                cell.max_skew_s.map(check_skew).transpose().map_err(|r| field(&cell.id, "max_skew_s", r))?;
            cells.push(CellConfig {
                id: cell.id,
                model: base.join(cell.model),
                feed,
                checkpoint: base.join(cell.checkpoint),
                angle_unit,
                max_skew_s,
            });
        }
        let mqtt = file.mqtt.map_or_else(MqttSecurity::default, |m| {
            let at = |p: Option<PathBuf>| p.map(|p| base.join(p));
            MqttSecurity {
                ca_file: at(m.ca_file),
                client_cert: at(m.client_cert),
                client_key: at(m.client_key),
                username: m.username,
                password_file: at(m.password_file),
            }
        });
        let config = Self {
            out: if file.out == Path::new("-") { file.out } else { base.join(file.out) },
            client_id: file.client_id.unwrap_or_else(|| DEFAULT_CLIENT_ID.to_string()),
            cells,
            mqtt,
        };
        config.check().map_err(|(cell, field, reason)| ConfigError::Field {
            path: path.to_path_buf(),
            cell,
            field,
            reason,
        })?;
        config.mqtt.check(config.broker()).map_err(|(field, reason)| ConfigError::Mqtt {
            path: path.to_path_buf(),
            field,
            reason,
        })?;
        Ok(config)
    }

    /// The broker of the MQTT cells, if any (the first's: [`Self::check`] refuses others).
    #[must_use]
    pub fn broker(&self) -> Option<&BrokerSpec> {
        self.cells.iter().find_map(|c| match &c.feed {
            FeedSpec::Mqtt(spec) => Some(spec),
            FeedSpec::Dir(_) => None,
        })
    }

    /// Checks what concerns several cells: ids and checkpoint files are each one cell's,
    /// and the MQTT cells share one broker.
    ///
    /// # Errors
    /// The second cell with a repeated id or checkpoint, or another broker: (its id, the
    /// field, why).
    pub fn check(&self) -> Result<(), (String, &'static str, String)> {
        let mut broker: Option<(&str, &BrokerSpec)> = None;
        for (k, cell) in self.cells.iter().enumerate() {
            if let FeedSpec::Mqtt(spec) = &cell.feed {
                match broker {
                    Some((first, b)) if b != spec => {
                        let reason = format!("{spec} is not cell {first}'s broker, {b}: one broker per watch");
                        return Err((cell.id.clone(), "feed", reason));
                    }
                    Some(_) => {}
                    None => broker = Some((&cell.id, spec)),
                }
            }
            for earlier in &self.cells[..k] {
                if earlier.id == cell.id {
                    return Err((cell.id.clone(), "id", "another cell has this id".into()));
                }
                if earlier.checkpoint == cell.checkpoint {
                    let reason = format!("{} is also cell {}'s checkpoint", cell.checkpoint.display(), earlier.id);
                    return Err((cell.id.clone(), "checkpoint", reason));
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        path
    }

    const TWO_CELLS: &str = r#"
out = "reports.csv"

[[cell]]
id = "a"
model = "models/a.vmodel"
feed = "dir:runs/a"
checkpoint = "state/a.ckpt"

[[cell]]
id = "b"
model = "/abs/b.vmodel"
feed = "dir:/srv/b"
checkpoint = "state/b.ckpt"
angle_unit = "rad"
max_skew_s = 0.01
"#;

    #[test]
    fn a_toml_file_gives_its_cells_with_paths_relative_to_it() {
        let dir = tempfile::tempdir().unwrap();
        let config = WatchConfig::load(&write(dir.path(), "watch.toml", TWO_CELLS)).unwrap();
        assert_eq!(config.out, dir.path().join("reports.csv"));
        let [a, b] = &config.cells[..] else { panic!("two cells") };
        assert_eq!(a.model, dir.path().join("models/a.vmodel"));
        assert_eq!(a.feed, FeedSpec::Dir(dir.path().join("runs/a")));
        assert_eq!((a.angle_unit, a.max_skew_s), (AngleUnit::Deg, None));
        assert_eq!(b.model, PathBuf::from("/abs/b.vmodel"));
        assert_eq!((b.angle_unit, b.max_skew_s), (AngleUnit::Rad, Some(0.01)));
    }

    #[test]
    fn broker_feeds_name_host_port_and_prefix() {
        let parse = |t: &str| FeedSpec::parse(t, Path::new("/base"));
        let spec = |host: &str, port, prefix: &str| {
            Ok(FeedSpec::Mqtt(BrokerSpec { host: host.into(), port, prefix: prefix.into(), tls: false }))
        };
        let tls = |host: &str, port, prefix: &str| {
            Ok(FeedSpec::Mqtt(BrokerSpec { host: host.into(), port, prefix: prefix.into(), tls: true }))
        };
        assert_eq!(parse("mqtts://broker"), tls("broker", 8883, "vistr"));
        assert_eq!(parse("mqtts://broker:8884/plant").unwrap().to_string(), "mqtts://broker:8884/plant");
        assert_eq!(parse("mqtts://10.0.0.2:1883"), tls("10.0.0.2", 1883, "vistr"));
        assert_eq!(parse("mqtt://127.0.0.1:1884"), spec("127.0.0.1", 1884, "vistr"));
        assert_eq!(parse("mqtt://broker"), spec("broker", 1883, "vistr"));
        assert_eq!(parse("mqtt://broker:1883/plant/vistr/"), spec("broker", 1883, "plant/vistr"));
        assert_eq!(parse("mqtt://broker:1883/plant/vistr").unwrap().to_string(), "mqtt://broker:1883/plant/vistr");
        for bad in ["mqtt://", "mqtt://:1883", "mqtt://h:x", "mqtt://h:1883/a/+", "mqtts://", "mqtts://h:x"] {
            assert!(parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn the_mqtt_table_gives_paths_relative_to_the_file_and_is_checked_against_the_broker() {
        let dir = tempfile::tempdir().unwrap();
        let tls_cells = TWO_CELLS.replace("dir:runs/a", "mqtts://broker").replace("dir:/srv/b", "mqtts://broker");
        let table =
            "\n[mqtt]\nca_file = \"certs/ca.pem\"\nusername = \"vistr\"\npassword_file = \"/run/secrets/mqtt\"\n";
        let config = WatchConfig::load(&write(dir.path(), "tls.toml", &(tls_cells.clone() + table))).unwrap();
        assert_eq!(
            config.mqtt,
            MqttSecurity {
                ca_file: Some(dir.path().join("certs/ca.pem")),
                client_cert: None,
                client_key: None,
                username: Some("vistr".into()),
                password_file: Some(PathBuf::from("/run/secrets/mqtt")),
            }
        );
        assert_eq!(
            WatchConfig::load(&write(dir.path(), "none.toml", &tls_cells)).unwrap().mqtt,
            MqttSecurity::default()
        );
        let refused = |name: &str, text: &str| WatchConfig::load(&write(dir.path(), name, text)).unwrap_err();
        let plain = refused("plain.toml", &(TWO_CELLS.replace("dir:runs/a", "mqtt://broker") + table));
        assert!(matches!(&plain, ConfigError::Mqtt { field: "ca_file", .. }), "{plain}");
        assert!(plain.to_string().contains("plain.toml") && plain.to_string().contains("mqtts://"), "{plain}");
        let no_broker = refused("nobroker.toml", &(TWO_CELLS.to_string() + table));
        assert!(matches!(&no_broker, ConfigError::Mqtt { field: "ca_file", .. }), "{no_broker}");
        let half = refused("half.toml", &(tls_cells.clone() + "\n[mqtt]\nclient_cert = \"me.pem\"\n"));
        assert!(matches!(&half, ConfigError::Mqtt { field: "client_key", .. }), "{half}");
        let nameless = refused("nameless.toml", &(tls_cells.clone() + "\n[mqtt]\npassword_file = \"p\"\n"));
        assert!(matches!(&nameless, ConfigError::Mqtt { field: "username", .. }), "{nameless}");
        let typo = refused("typo2.toml", &(tls_cells + "\n[mqtt]\npassword = \"in the clear\"\n"));
        assert!(matches!(&typo, ConfigError::Syntax { .. }) && typo.to_string().contains("password"), "{typo}");
    }

    #[test]
    fn a_password_is_the_first_line_of_its_file() {
        let dir = tempfile::tempdir().unwrap();
        let with = |text: &str| MqttSecurity {
            username: Some("u".into()),
            password_file: Some(write(dir.path(), "p", text)),
            ..MqttSecurity::default()
        };
        assert_eq!(with("s3cret word\nignored\n").password(), Ok(Some("s3cret word".into())));
        assert!(with("\n").password().unwrap_err().contains("empty"));
        let absent = MqttSecurity { password_file: Some(dir.path().join("absent")), ..MqttSecurity::default() };
        assert!(absent.password().unwrap_err().contains("absent"));
        assert_eq!(MqttSecurity::default().password(), Ok(None));
    }

    #[test]
    fn the_same_config_in_json_reads_the_same() {
        let dir = tempfile::tempdir().unwrap();
        let json = r#"{"out": "reports.csv", "cell": [
            {"id": "a", "model": "models/a.vmodel", "feed": "dir:runs/a", "checkpoint": "state/a.ckpt"},
            {"id": "b", "model": "/abs/b.vmodel", "feed": "dir:/srv/b", "checkpoint": "state/b.ckpt",
             "angle_unit": "rad", "max_skew_s": 0.01}]}"#;
        let from_json = WatchConfig::load(&write(dir.path(), "watch.json", json)).unwrap();
        assert_eq!(from_json, WatchConfig::load(&write(dir.path(), "watch.toml", TWO_CELLS)).unwrap());
    }

    #[test]
    fn bad_files_are_refused_naming_the_file_cell_and_field() {
        let dir = tempfile::tempdir().unwrap();
        let refused = |name: &str, text: &str| WatchConfig::load(&write(dir.path(), name, text)).unwrap_err();
        let message = refused("typo.toml", &TWO_CELLS.replace("max_skew_s", "max_skew")).to_string();
        assert!(message.contains("typo.toml") && message.contains("max_skew"), "{message}");
        let feed = refused("feed.toml", &TWO_CELLS.replace("dir:/srv/b", "kafka:b"));
        assert!(matches!(&feed, ConfigError::Field { cell, field: "feed", .. } if cell == "b"), "{feed}");
        let unit = refused("unit.toml", &TWO_CELLS.replace("\"rad\"", "\"grad\""));
        assert!(matches!(&unit, ConfigError::Field { field: "angle_unit", .. }), "{unit}");
        let skew = refused("skew.toml", &TWO_CELLS.replace("0.01", "-1.0"));
        assert!(matches!(&skew, ConfigError::Field { field: "max_skew_s", .. }), "{skew}");
        let twice = refused("twice.toml", &TWO_CELLS.replace("id = \"b\"", "id = \"a\""));
        assert!(matches!(&twice, ConfigError::Field { field: "id", .. }), "{twice}");
        let brokers =
            refused("brokers.toml", &TWO_CELLS.replace("dir:runs/a", "mqtt://h:1").replace("dir:/srv/b", "mqtt://h:2"));
        assert!(matches!(&brokers, ConfigError::Field { cell, field: "feed", .. } if cell == "b"), "{brokers}");
        let shared = refused("shared.toml", &TWO_CELLS.replace("state/b.ckpt", "state/a.ckpt"));
        assert!(matches!(&shared, ConfigError::Field { field: "checkpoint", .. }), "{shared}");
        let none = refused("none.toml", "out = \"r.csv\"\ncell = []\n");
        assert!(matches!(none, ConfigError::NoCell { .. }), "{none}");
        let missing = WatchConfig::load(&dir.path().join("absent.toml")).unwrap_err();
        assert!(matches!(missing, ConfigError::Read { .. }), "{missing}");
        let syntax = refused("syntax.toml", "out = \n");
        assert!(matches!(syntax, ConfigError::Syntax { .. }), "{syntax}");
    }
}
