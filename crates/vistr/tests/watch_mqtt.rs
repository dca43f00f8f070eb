//! `vistr watch` on an MQTT feed, against a real broker (Debian's mosquitto, started here on a
//! loopback port; `cargo xtask test` installs it when absent). A run published as a camera
//! and a controller would gives the rows of `vistr detect`; so it does when `vistr watch` is
//! killed mid-run, when the broker is restarted mid-run, and when every message is
//! delivered twice and masks out of order. Bad messages on one cell are refused, with their
//! reasons, while the cell beside it reports every frame.

mod common;

use std::collections::BTreeMap;
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::{RUN, Running, fixture, frame_of, term, vistr};
use rumqttc::{Client, Connection, Event, MqttOptions, Packet, QoS};
use vistr_live::protocol::{encode_mask, encode_reading};

/// A mosquitto of the test's own, persistent, on a free loopback port; with `secured`, a
/// second listener that takes TLS connections with a password only.
struct Broker {
    folder: tempfile::TempDir,
    port: u16,
    secured: Option<Secured>,
    child: Option<Child>,
}

/// A broker's TLS listener: its port, its CA's certificate, and the one user it knows.
struct Secured {
    port: u16,
    ca: PathBuf,
    password_file: PathBuf,
}

/// The user of the secured listener, and the password in its password file.
const USER: (&str, &str) = ("vistr", "s3cret password");

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// The broker's binary: on PATH, or where Debian puts it.
fn mosquitto() -> PathBuf {
    mosquitto_tool("mosquitto")
}

/// A binary of Debian's mosquitto package (`mosquitto`, `mosquitto_passwd`): where Debian
/// puts it, or on PATH.
fn mosquitto_tool(name: &str) -> PathBuf {
    for folder in ["/usr/sbin", "/usr/bin", "/usr/local/sbin", "/usr/local/bin"] {
        let candidate = Path::new(folder).join(name);
        if candidate.exists() {
            return candidate;
        }
    }
    let found = Command::new("sh").args(["-c", &format!("command -v {name}")]).output().expect("sh runs");
    let path = String::from_utf8(found.stdout).unwrap().trim().to_string();
    assert!(!path.is_empty(), "{name} is not installed: `cargo xtask test` installs it (apt-get install -y mosquitto)");
    PathBuf::from(path)
}

impl Broker {
    fn start() -> Self {
        let mut broker = Self { folder: tempfile::tempdir().unwrap(), port: free_port(), secured: None, child: None };
        broker.restart();
        broker
    }

    /// A broker with a TLS listener too: the test CA's certificate for 127.0.0.1 (written
    /// by `fixtures/tls/make_certs.sh` with openssl), and a password file made by
    /// mosquitto's own `mosquitto_passwd`.
    fn start_secured() -> Self {
        let folder = tempfile::tempdir().unwrap();
        let write = |name: &str, text: String| {
            let path = folder.path().join(name);
            std::fs::write(&path, text).unwrap();
            path
        };
        let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/tls");
        for name in ["ca.pem", "server.pem", "server.key"] {
            std::fs::copy(fixtures.join(name), folder.path().join(name)).unwrap();
        }
        let ca = folder.path().join("ca.pem");
        let password_file = write("password", format!("{}\n", USER.1));
        let made = Command::new(mosquitto_tool("mosquitto_passwd"))
            .arg("-c")
            .arg("-b")
            .arg(folder.path().join("passwd"))
            .args([USER.0, USER.1])
            .status()
            .expect("mosquitto_passwd runs");
        assert!(made.success());
        let secured = Secured { port: free_port(), ca, password_file };
        let mut broker = Self { folder, port: free_port(), secured: Some(secured), child: None };
        broker.restart();
        broker
    }

    /// (Re)starts it on its port, from its persistence file.
    fn restart(&mut self) {
        let conf = self.folder.path().join("mosquitto.conf");
        let dir = self.folder.path().display();
        let mut text = format!(
            "per_listener_settings true\npersistence true\npersistence_location {dir}/\n\
             max_queued_messages 0\nmax_inflight_messages 0\nset_tcp_nodelay true\nuser root\n\
             listener {port} 127.0.0.1\nallow_anonymous true\n",
            port = self.port,
        );
        if let Some(secured) = &self.secured {
            text += &format!(
                "listener {port} 127.0.0.1\nallow_anonymous false\npassword_file {dir}/passwd\n\
                 cafile {dir}/ca.pem\ncertfile {dir}/server.pem\nkeyfile {dir}/server.key\n",
                port = secured.port,
            );
        }
        std::fs::write(&conf, text).unwrap();
        let child = Command::new(mosquitto())
            .arg("-c")
            .arg(&conf)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("mosquitto starts");
        self.child = Some(child);
        let started = Instant::now();
        for port in std::iter::once(self.port).chain(self.secured.as_ref().map(|s| s.port)) {
            while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
                assert!(started.elapsed() < Duration::from_secs(10), "mosquitto did not listen on {port}");
                std::thread::sleep(Duration::from_millis(20));
            }
        }
    }

    /// Stops it gracefully (SIGTERM: it saves its sessions and queued messages).
    fn stop(&mut self) {
        if let Some(mut child) = self.child.take() {
            term(&child);
            child.wait().unwrap();
        }
    }

    fn feed(&self) -> String {
        format!("mqtt://127.0.0.1:{}", self.port)
    }
}

impl Drop for Broker {
    fn drop(&mut self) {
        if let Some(mut child) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// One message of a run: a reading or a mask, on its cell's topic.
#[derive(Clone)]
struct Message {
    topic: String,
    payload: Vec<u8>,
}

/// RUN's messages on `cell`'s topics.
fn run_messages(cell: &str) -> Vec<Message> {
    common::run_messages()
        .into_iter()
        .map(|(kind, payload)| Message { topic: format!("vistr/{cell}/{kind}"), payload })
        .collect()
}

/// A publisher that waits for each message's acknowledgement, publishing it again after a
/// reconnection (a broker restart) until it is acknowledged.
struct Publisher {
    client: Client,
    connection: Connection,
}

impl Publisher {
    fn new(broker: &Broker, id: &str) -> Self {
        let mut options = MqttOptions::new(id, "127.0.0.1", broker.port);
        options.set_max_packet_size(1 << 24, 1 << 24).set_keep_alive(Duration::from_secs(5));
        let (client, connection) = Client::new(options, 100);
        Self { client, connection }
    }

    fn send(&mut self, message: &Message) {
        let started = Instant::now();
        'again: loop {
            assert!(started.elapsed() < Duration::from_secs(60), "{} never acknowledged", message.topic);
            if self.client.try_publish(&message.topic, QoS::AtLeastOnce, false, message.payload.clone()).is_err() {
                std::thread::sleep(Duration::from_millis(50));
                continue;
            }
            let deadline = Instant::now() + Duration::from_secs(2);
            while Instant::now() < deadline {
                match self.connection.recv_timeout(Duration::from_millis(100)) {
                    Ok(Ok(Event::Incoming(Packet::PubAck(_)))) => return,
                    Ok(Ok(_)) | Err(_) => {}
                    Ok(Err(_)) => {
                        std::thread::sleep(Duration::from_millis(100));
                        continue 'again;
                    }
                }
            }
        }
    }

    fn send_all(&mut self, messages: &[Message]) {
        for m in messages {
            self.send(m);
        }
    }
}

/// Messages heard: (topic, payload).
type Heard = Arc<Mutex<Vec<(String, Vec<u8>)>>>;

/// Collects what vistr publishes on `filter`.
fn listen(broker: &Broker, filter: &str) -> (Heard, std::thread::JoinHandle<()>) {
    let heard = Arc::new(Mutex::new(Vec::new()));
    let mut options = MqttOptions::new(format!("listener-{}", std::process::id()), "127.0.0.1", broker.port);
    options.set_max_packet_size(1 << 24, 1 << 24);
    let (client, mut connection) = Client::new(options, 100);
    client.subscribe(filter, QoS::AtLeastOnce).unwrap();
    let sink = Arc::clone(&heard);
    let (subscribed, acknowledged) = std::sync::mpsc::channel();
    let thread = std::thread::spawn(move || {
        let _client = client;
        let started = Instant::now();
        while started.elapsed() < Duration::from_secs(300) {
            match connection.recv_timeout(Duration::from_millis(200)) {
                Ok(Ok(Event::Incoming(Packet::Publish(p)))) => {
                    sink.lock().unwrap().push((p.topic.clone(), p.payload.to_vec()));
                }
                Ok(Ok(Event::Incoming(Packet::SubAck(_)))) => {
                    let _ = subscribed.send(());
                }
                Ok(Ok(_)) | Err(_) => {}
                Ok(Err(_)) => return,
            }
        }
    });
    // Subscribed before anything is published.
    acknowledged.recv_timeout(Duration::from_secs(30)).expect("the listener's subscription acknowledged");
    (heard, thread)
}

/// Waits until the report has `n` frames of `cell`.
fn wait_for_frames(watch: &Running, out: &Path, cell: &str, n: usize) {
    let started = Instant::now();
    loop {
        let got = rows_by_frame(out, cell).0.len();
        if got >= n {
            return;
        }
        assert!(started.elapsed() < Duration::from_secs(120), "{got} frames of {cell}, not {n}: {}", watch.said());
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Starts `vistr watch` and waits for its subscription: messages published before it
/// would not be queued for it.
fn subscribed(command: &mut Command) -> Running {
    let watch = Running::spawn(command);
    watch.wait_for("subscribed to");
    watch
}

fn watch(broker: &Broker, out: &Path, checkpoint: &Path, client_id: &str) -> Running {
    subscribed(
        Command::new(env!("CARGO_BIN_EXE_vistr"))
            .args(["watch", "--model", fixture().model.to_str().unwrap(), "--cell", RUN, "--client-id", client_id])
            .arg("--feed")
            .arg(broker.feed())
            .arg("--out")
            .arg(out)
            .arg("--checkpoint")
            .arg(checkpoint),
    )
}

/// The report's rows by frame, the `cell` column removed; a frame reported again must be
/// identical. Returns them and the number of re-reports.
fn rows_by_frame(out: &Path, cell: &str) -> (BTreeMap<u64, String>, usize) {
    let text = std::fs::read_to_string(out).unwrap_or_default();
    let mut lines = text.lines();
    if let Some(header) = lines.next() {
        assert_eq!(header, format!("cell,{}", fixture().header));
    }
    let mut rows = BTreeMap::new();
    let mut repeats = 0;
    for line in lines {
        let Some(row) = line.strip_prefix(&format!("{cell},")) else { continue };
        let frame = frame_of(row, 1);
        if let Some(earlier) = rows.insert(frame, row.to_string()) {
            assert_eq!(earlier, row, "frame {frame} re-reported differently");
            repeats += 1;
        }
    }
    (rows, repeats)
}

struct Setup {
    folder: tempfile::TempDir,
    broker: Broker,
}

impl Setup {
    fn new() -> Self {
        Self { folder: tempfile::tempdir().unwrap(), broker: Broker::start() }
    }

    fn out(&self) -> PathBuf {
        self.folder.path().join("live.csv")
    }

    fn checkpoint(&self) -> PathBuf {
        self.folder.path().join("state").join("cell.ckpt")
    }
}

#[test]
fn a_run_published_to_the_broker_gives_the_rows_of_vistr_detect_and_its_alarms() {
    let f = fixture();
    let setup = Setup::new();
    let (heard, _listener) = listen(&setup.broker, &format!("vistr/{RUN}/+"));
    let child = watch(&setup.broker, &setup.out(), &setup.checkpoint(), "watch-offline");
    let mut publisher = Publisher::new(&setup.broker, "camera");
    publisher.send_all(&run_messages(RUN));
    wait_for_frames(&child, &setup.out(), RUN, f.offline.len());
    std::thread::sleep(Duration::from_millis(2500)); // a status message
    let stderr = child.stop();
    let (rows, repeats) = rows_by_frame(&setup.out(), RUN);
    assert_eq!(rows, f.offline);
    assert_eq!(repeats, 0);
    assert!(stderr.contains("stopped, checkpointed"), "{stderr}");
    assert!(!stderr.contains("broker ("), "a graceful stop is no broker trouble: {stderr}");

    let heard = heard.lock().unwrap();
    let on = |level: &str| -> Vec<serde_json::Value> {
        heard
            .iter()
            .filter(|(t, _)| t == &format!("vistr/{RUN}/{level}"))
            .map(|(_, p)| serde_json::from_slice(p).unwrap())
            .collect()
    };
    let reports = on("report");
    assert_eq!(reports.len(), f.offline.len(), "one report message per frame");
    let offline_alarms = f.offline.values().filter(|r| r.split(',').nth(7) == Some("1")).count();
    assert!(offline_alarms > 0, "the run alarms");
    let alarm_frames = reports.iter().filter(|r| r["alarm"] == 1.0).count();
    assert_eq!(alarm_frames, offline_alarms);
    let alarms = on("alarm");
    assert!(!alarms.is_empty() && alarms[0]["event"] == "start", "{alarms:?}");
    let first_alarm = reports.iter().find(|r| r["alarm"] == 1.0).unwrap();
    assert_eq!(alarms[0]["frame"], first_alarm["frame"]);
    let status = on("status");
    assert!(!status.is_empty(), "a status every few seconds");
    assert_eq!(status.last().unwrap()["refused"], 0);
}

#[test]
fn killed_mid_run_and_restarted_it_loses_no_frame_and_re_reports_identically() {
    let f = fixture();
    let setup = Setup::new();
    let messages = run_messages(RUN);
    let mut publisher = Publisher::new(&setup.broker, "camera");
    let child = watch(&setup.broker, &setup.out(), &setup.checkpoint(), "watch-crash");
    let half = messages.len() / 2;
    publisher.send_all(&messages[..half]);
    wait_for_frames(&child, &setup.out(), RUN, 100);
    child.kill();
    // Published while the watch is down: the broker keeps them for its session.
    publisher.send_all(&messages[half..]);
    let child = watch(&setup.broker, &setup.out(), &setup.checkpoint(), "watch-crash");
    wait_for_frames(&child, &setup.out(), RUN, f.offline.len());
    child.stop();
    let (rows, repeats) = rows_by_frame(&setup.out(), RUN);
    assert_eq!(rows, f.offline, "every frame, as vistr detect reports it");
    assert!(repeats <= 60, "{repeats} frames re-reported");
}

/// The alarm messages (event, frame, frames) an uninterrupted run gives, from `vistr
/// detect`'s rows: an alarm starts on its first frame and ends on the first tested frame
/// out of alarm (a degraded frame does not end it).
fn offline_alarm_messages(offline: &BTreeMap<u64, String>) -> Vec<(String, u64, Option<u64>)> {
    let mut messages = Vec::new();
    let mut length = 0;
    for (&frame, row) in offline {
        let fields: Vec<&str> = row.split(',').collect();
        if fields[7] == "1" {
            if length == 0 {
                messages.push(("start".to_string(), frame, None));
            }
            length += 1;
        } else if length > 0 && fields[8] == "0" {
            messages.push(("end".to_string(), frame, Some(length)));
            length = 0;
        }
    }
    messages
}

#[test]
fn stopped_in_the_middle_of_an_alarm_and_restarted_it_announces_that_alarm_once() {
    let f = fixture();
    let setup = Setup::new();
    let (heard, _listener) = listen(&setup.broker, &format!("vistr/{RUN}/alarm"));
    let expected = offline_alarm_messages(&f.offline);
    // A frame s with s, s + 1 and s + 2 in alarm: the watch stops after s or s + 1.
    let in_alarm = |k: u64| f.offline.get(&k).is_some_and(|r| r.split(',').nth(7) == Some("1"));
    let s = (0..f.offline.len() as u64).find(|&k| (k..k + 3).all(in_alarm)).expect("an alarm of three frames");
    let messages = run_messages(RUN);
    let mut publisher = Publisher::new(&setup.broker, "camera");
    let child = watch(&setup.broker, &setup.out(), &setup.checkpoint(), "watch-episode");
    let through_next = 2 * (s as usize + 2); // two messages a frame: frames 0..=s + 1
    publisher.send_all(&messages[..through_next]);
    wait_for_frames(&child, &setup.out(), RUN, s as usize + 1);
    child.stop();
    let reported = rows_by_frame(&setup.out(), RUN).0;
    let last = *reported.keys().last().unwrap();
    assert!(in_alarm(last) && in_alarm(last + 1), "stopped at frame {last}, in the middle of an alarm");

    let child = watch(&setup.broker, &setup.out(), &setup.checkpoint(), "watch-episode");
    publisher.send_all(&messages[through_next..]);
    wait_for_frames(&child, &setup.out(), RUN, f.offline.len());
    child.stop();
    let (rows, repeats) = rows_by_frame(&setup.out(), RUN);
    assert_eq!(rows, f.offline);
    assert_eq!(repeats, 0);
    let started = Instant::now();
    while heard.lock().unwrap().len() < expected.len() && started.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(50));
    }
    let heard: Vec<(String, u64, Option<u64>)> = heard
        .lock()
        .unwrap()
        .iter()
        .map(|(_, payload)| {
            let m: serde_json::Value = serde_json::from_slice(payload).unwrap();
            (m["event"].as_str().unwrap().to_string(), m["frame"].as_u64().unwrap(), m["frames"].as_u64())
        })
        .collect();
    assert_eq!(heard, expected, "each alarm's start and end once, its length counted across the restart");
}

#[test]
fn the_broker_restarted_mid_run_loses_nothing() {
    let f = fixture();
    let mut setup = Setup::new();
    let messages = run_messages(RUN);
    let child = watch(&setup.broker, &setup.out(), &setup.checkpoint(), "watch-broker");
    let mut publisher = Publisher::new(&setup.broker, "camera");
    let third = messages.len() / 3;
    publisher.send_all(&messages[..third]);
    setup.broker.stop();
    std::thread::sleep(Duration::from_millis(500));
    setup.broker.restart();
    publisher.send_all(&messages[third..]);
    wait_for_frames(&child, &setup.out(), RUN, f.offline.len());
    let stderr = child.stop();
    assert!(stderr.contains("connected again"), "{stderr}");
    let (rows, repeats) = rows_by_frame(&setup.out(), RUN);
    assert_eq!(rows, f.offline);
    assert_eq!(repeats, 0);
}

#[test]
fn messages_delivered_twice_and_masks_out_of_order_give_the_same_rows() {
    let f = fixture();
    let setup = Setup::new();
    let mut messages = run_messages(RUN);
    // Every third frame's mask goes after the next frame's reading and mask.
    for k in (0..messages.len() / 2 - 1).step_by(3) {
        messages.swap(2 * k + 1, 2 * k + 3);
    }
    let doubled: Vec<Message> = messages.iter().flat_map(|m| [m.clone(), m.clone()]).collect();
    let child = watch(&setup.broker, &setup.out(), &setup.checkpoint(), "watch-twice");
    let mut publisher = Publisher::new(&setup.broker, "camera");
    publisher.send_all(&doubled);
    wait_for_frames(&child, &setup.out(), RUN, f.offline.len());
    let stderr = child.stop();
    let (rows, repeats) = rows_by_frame(&setup.out(), RUN);
    assert_eq!(rows, f.offline);
    assert_eq!(repeats, 0);
    let duplicates = format!("{} duplicates", messages.len());
    assert!(stderr.contains(&duplicates), "{duplicates} expected in: {stderr}");
}

#[test]
fn bad_messages_are_refused_with_their_reasons_while_the_cell_beside_reports_every_frame() {
    let f = fixture();
    let setup = Setup::new();
    let config = setup.folder.path().join("watch.toml");
    let text = format!(
        "out = \"live.csv\"\nclient_id = \"watch-bad\"\n\n[[cell]]\nid = \"{RUN}\"\nmodel = \"{model}\"\n\
         feed = \"{feed}\"\ncheckpoint = \"state/good.ckpt\"\n\n[[cell]]\nid = \"bad\"\nmodel = \"{model}\"\n\
         feed = \"{feed}\"\ncheckpoint = \"state/bad.ckpt\"\n",
        model = f.model.display(),
        feed = setup.broker.feed()
    );
    std::fs::write(&config, text).unwrap();
    let (heard, _listener) = listen(&setup.broker, "vistr/+/refused");
    let child =
        subscribed(Command::new(env!("CARGO_BIN_EXE_vistr")).args(["watch", "--config", config.to_str().unwrap()]));
    let good = run_messages(RUN);
    let bad_run = run_messages("bad");
    let small_png = vistr_data::encode_mask_png(&vistr_data::Mask::new(2, 3));
    let joints = f.header.split(',').filter(|c| c.starts_with("residual_deg_")).count();
    let msg = |level: &str, payload: Vec<u8>| Message { topic: format!("vistr/bad/{level}"), payload };
    let bad = vec![
        bad_run[0].clone(),
        bad_run[1].clone(),
        msg("mask", vec![1, 2, 3]),                                        // mask_malformed
        msg("mask", encode_mask(1, f64::NAN, &small_png)),                 // mask_non_finite_time
        msg("encoder", vec![0; 12]),                                       // reading_malformed
        msg("encoder", encode_reading(0.5, &vec![1.0; joints + 1])),       // reading_joint_count
        msg("encoder", encode_reading(f64::NAN, &vec![1.0; joints])),      // reading_non_finite
        msg("encoder", encode_reading(0.5, &vec![f64::INFINITY; joints])), // reading_non_finite
        msg("mask", encode_mask(1, -1.0, &small_png)),                     // mask_time_backwards
        bad_run[2].clone(),
        msg("mask", encode_mask(1, 1.0 / 30.0, &small_png)), // wrong size: mask_unreadable
        Message { topic: "vistr/nobody/mask".into(), payload: bad_run[1].payload.clone() }, // unknown_cell
    ];
    let mut publisher = Publisher::new(&setup.broker, "camera");
    // The bad cell's messages interleaved with the good cell's run.
    for (k, message) in good.iter().enumerate() {
        publisher.send(message);
        if k % 7 == 0
            && let Some(b) = bad.get(k / 7)
        {
            publisher.send(b);
        }
    }
    wait_for_frames(&child, &setup.folder.path().join("live.csv"), RUN, f.offline.len());
    std::thread::sleep(Duration::from_millis(500));
    let stderr = child.stop();
    let (rows, _) = rows_by_frame(&setup.folder.path().join("live.csv"), RUN);
    assert_eq!(rows, f.offline, "the healthy cell reports every frame");
    let tags = [
        "mask_malformed",
        "mask_non_finite_time",
        "reading_malformed",
        "reading_joint_count",
        "reading_non_finite",
        "mask_time_backwards",
        "mask_unreadable",
        "unknown_cell",
    ];
    let heard = heard.lock().unwrap();
    for tag in tags {
        assert!(stderr.contains(tag), "{tag} not said in: {stderr}");
        assert!(
            heard.iter().any(|(_, p)| serde_json::from_slice::<serde_json::Value>(p).unwrap()["tag"] == tag),
            "{tag} not published"
        );
    }
    assert!(!heard.iter().any(|(t, _)| t == &format!("vistr/{RUN}/refused")), "nothing refused of the good cell");
    let (bad_rows, _) = rows_by_frame(&setup.folder.path().join("live.csv"), "bad");
    assert_eq!(bad_rows.keys().copied().collect::<Vec<_>>(), [0, 1], "the bad cell's frames 0 and 1");
    assert!(bad_rows[&1].contains("mask_unreadable"), "{}", bad_rows[&1]);
}

#[test]
fn the_python_example_publisher_replays_a_run_that_vistr_reports_as_offline() {
    let f = fixture();
    let setup = Setup::new();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../vistr-live/examples/publish_run.py");
    let paho = Command::new("python3").args(["-c", "import paho.mqtt.client"]).status();
    assert!(
        paho.is_ok_and(|s| s.success()),
        "python3 with paho-mqtt is needed: `cargo xtask test` installs it (pip install paho-mqtt)"
    );
    let child = watch(&setup.broker, &setup.out(), &setup.checkpoint(), "watch-python");
    let published = Command::new("python3")
        .arg(&script)
        .arg(f.data.join("runs").join(RUN))
        .args(["--cell", RUN, "--port", &setup.broker.port.to_string()])
        .output()
        .unwrap();
    assert!(published.status.success(), "{}", String::from_utf8_lossy(&published.stderr));
    assert!(String::from_utf8_lossy(&published.stdout).contains(&format!("published {} frames", f.offline.len())));
    wait_for_frames(&child, &setup.out(), RUN, f.offline.len());
    child.stop();
    assert_eq!(rows_by_frame(&setup.out(), RUN), (f.offline.clone(), 0));
}

/// `vistr watch` of RUN on `feed` (the broker's TLS listener by default) as the secured
/// listener's user, with `extra` arguments.
fn secured_watch(broker: &Broker, out: &Path, checkpoint: &Path, feed: Option<&str>, extra: &[&str]) -> Command {
    let secured = broker.secured.as_ref().expect("a secured broker");
    let mut command = Command::new(env!("CARGO_BIN_EXE_vistr"));
    command
        .args(["watch", "--model", fixture().model.to_str().unwrap(), "--cell", RUN, "--client-id", "watch-tls"])
        .arg("--feed")
        .arg(feed.map_or_else(|| format!("mqtts://127.0.0.1:{}", secured.port), String::from))
        .arg("--out")
        .arg(out)
        .arg("--checkpoint")
        .arg(checkpoint)
        .args(["--mqtt-username", USER.0])
        .args(extra);
    command
}

#[test]
fn over_tls_with_a_password_a_run_gives_the_rows_of_vistr_detect() {
    let f = fixture();
    let setup = Setup { folder: tempfile::tempdir().unwrap(), broker: Broker::start_secured() };
    let secured = setup.broker.secured.as_ref().unwrap();
    let (ca, password) = (secured.ca.to_str().unwrap(), secured.password_file.to_str().unwrap());
    let child = subscribed(&mut secured_watch(
        &setup.broker,
        &setup.out(),
        &setup.checkpoint(),
        None,
        &["--mqtt-ca", ca, "--mqtt-password-file", password],
    ));
    // The camera and the controller publish on the plain listener: one broker, both ways in.
    let mut publisher = Publisher::new(&setup.broker, "camera");
    publisher.send_all(&run_messages(RUN));
    wait_for_frames(&child, &setup.out(), RUN, f.offline.len());
    child.stop();
    let (rows, repeats) = rows_by_frame(&setup.out(), RUN);
    assert_eq!(rows, f.offline);
    assert_eq!(repeats, 0);
}

#[test]
fn over_tls_a_wrong_password_an_unknown_ca_or_a_missing_file_is_refused_at_start() {
    let broker = Broker::start_secured();
    let secured = broker.secured.as_ref().unwrap();
    let folder = tempfile::tempdir().unwrap();
    let (out, ckpt) = (folder.path().join("o.csv"), folder.path().join("c.ckpt"));
    let wrong = folder.path().join("wrong");
    std::fs::write(&wrong, "not the password\n").unwrap();
    let (ca, password) = (secured.ca.to_str().unwrap(), secured.password_file.to_str().unwrap());
    let refused_on = |feed: Option<&str>, extra: &[&str]| {
        let output = secured_watch(&broker, &out, &ckpt, feed, extra).output().expect("vistr runs");
        (output.status.code(), String::from_utf8(output.stderr).unwrap())
    };
    let refused = |extra: &[&str]| refused_on(None, extra);
    let (code, stderr) = refused(&["--mqtt-ca", ca, "--mqtt-password-file", wrong.to_str().unwrap()]);
    assert_eq!(code, Some(1), "{stderr}");
    assert!(stderr.contains("cannot connect") && stderr.contains("NotAuthorized"), "{stderr}");
    // The system's roots do not know the test's CA.
    let (code, stderr) = refused(&["--mqtt-password-file", password]);
    assert_eq!(code, Some(1), "{stderr}");
    assert!(stderr.contains("cannot connect") && stderr.contains("UnknownIssuer"), "{stderr}");
    let absent = folder.path().join("absent.pem");
    let (code, stderr) = refused(&["--mqtt-ca", absent.to_str().unwrap(), "--mqtt-password-file", password]);
    assert_eq!(code, Some(1), "{stderr}");
    assert!(stderr.contains("absent.pem"), "{stderr}");
    // TLS settings for a plain broker are a mistake, not ignored.
    let plain = format!("mqtt://127.0.0.1:{}", broker.port);
    let (code, stderr) = refused_on(Some(&plain), &["--mqtt-ca", ca]);
    assert_eq!(code, Some(1), "{stderr}");
    assert!(stderr.contains("--mqtt-ca") && stderr.contains("mqtts://"), "{stderr}");
}

#[test]
fn a_broker_that_does_not_answer_is_refused_at_start() {
    let folder = tempfile::tempdir().unwrap();
    let port = TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let (out, ckpt) = (folder.path().join("o.csv"), folder.path().join("c.ckpt"));
    let feed = format!("mqtt://127.0.0.1:{port}");
    let model = fixture().model.to_str().unwrap();
    let (code, _, stderr) = vistr(&[
        "watch",
        "--model",
        model,
        "--feed",
        &feed,
        "--out",
        out.to_str().unwrap(),
        "--checkpoint",
        ckpt.to_str().unwrap(),
    ]);
    assert_eq!(code, 1);
    assert!(stderr.contains(&format!("127.0.0.1:{port}")) && stderr.contains("cannot connect"), "{stderr}");
}
