//! Fleet workers (`vistr watch --models DIR --feed kafka://...`) on librdkafka's mock
//! cluster (in this process, over real sockets): 8 cells on 4 partitions; a worker killed
//! mid-stream, then a third one joining, and every frame of every cell is reported exactly
//! as `vistr detect` reports it (re-reports identical); poison messages are refused and
//! skipped without stalling their partition; a cell handed over to another worker in the
//! middle of an alarm does not announce that alarm again.
#![cfg(feature = "kafka")]

mod common;

use std::collections::BTreeMap;
use std::process::Command;
use std::time::{Duration, Instant};

use common::{Running, fixture, run_messages};
use rdkafka::config::ClientConfig;
use rdkafka::consumer::{BaseConsumer, Consumer};
use rdkafka::message::{Header, Message, OwnedHeaders};
use rdkafka::mocking::MockCluster;
use rdkafka::producer::{BaseRecord, DefaultProducerContext, Producer, ThreadedProducer};
use rdkafka::topic_partition_list::{Offset, TopicPartitionList};
use serde_json::Value;

const CELLS: usize = 8;
const PARTITIONS: i32 = 4;

/// What `vistr detect` reported for RUN, as cell `cell`'s report messages would say it.
fn expected(cell: &str) -> BTreeMap<u64, Value> {
    let f = fixture();
    let header: Vec<String> = format!("cell,{}", f.header).split(',').map(String::from).collect();
    f.offline
        .iter()
        .map(|(&frame, row)| {
            let mut fields: Vec<String> = row.split(',').map(String::from).collect();
            fields[0] = cell.to_string(); // the run column: an MQTT or Kafka cell's id
            fields.insert(0, cell.to_string());
            (frame, vistr_live::outputs::row_json(&header, fields))
        })
        .collect()
}

struct Fleet {
    cluster: MockCluster<'static, DefaultProducerContext>,
    models: tempfile::TempDir,
}

impl Fleet {
    fn new() -> Self {
        let cluster = MockCluster::new(3).unwrap();
        for (topic, partitions) in [
            ("vistr.input", PARTITIONS),
            ("vistr.reports", PARTITIONS),
            ("vistr.state", PARTITIONS),
            ("vistr.alarms", 1),
            ("vistr.status", 1),
            ("vistr.refused", 1),
        ] {
            cluster.create_topic(topic, partitions, 1).unwrap();
        }
        let models = tempfile::tempdir().unwrap();
        for k in 0..CELLS {
            std::fs::copy(&fixture().model, models.path().join(format!("cell-{k}.vmodel"))).unwrap();
        }
        Self { cluster, models }
    }

    fn producer(&self) -> ThreadedProducer<DefaultProducerContext> {
        ClientConfig::new()
            .set("bootstrap.servers", self.cluster.bootstrap_servers())
            .set("message.max.bytes", "67108864")
            .set("linger.ms", "1")
            .create()
            .unwrap()
    }

    fn worker(&self) -> Running {
        Running::spawn(
            Command::new(env!("CARGO_BIN_EXE_vistr"))
                .args(["watch", "--models"])
                .arg(self.models.path())
                .arg("--feed")
                .arg(format!("kafka://{}", self.cluster.bootstrap_servers()))
                .args(["--session-timeout", "6"]),
        )
    }
}

fn send(producer: &ThreadedProducer<DefaultProducerContext>, cell: &str, kind: Option<&str>, payload: &[u8]) {
    let mut record = BaseRecord::to("vistr.input").key(cell).payload(payload);
    if let Some(kind) = kind {
        record = record.headers(OwnedHeaders::new().insert(Header { key: "vistr-kind", value: Some(kind) }));
    }
    let mut record = Some(record);
    while let Some(r) = record.take() {
        if let Err((_, back)) = producer.send(r) {
            record = Some(back);
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

/// Reads every report published so far, checking that a frame reported again is identical.
struct Reports {
    consumer: BaseConsumer,
    by_cell: BTreeMap<String, BTreeMap<u64, Value>>,
    repeats: usize,
}

impl Reports {
    fn new(fleet: &Fleet) -> Self {
        let consumer: BaseConsumer = ClientConfig::new()
            .set("bootstrap.servers", fleet.cluster.bootstrap_servers())
            .set("group.id", "test-reports")
            .set("enable.auto.commit", "false")
            .create()
            .unwrap();
        let mut list = TopicPartitionList::new();
        for p in 0..PARTITIONS {
            list.add_partition_offset("vistr.reports", p, Offset::Beginning).unwrap();
        }
        consumer.assign(&list).unwrap();
        Self { consumer, by_cell: BTreeMap::new(), repeats: 0 }
    }

    fn poll(&mut self, wait: Duration) {
        let until = Instant::now() + wait;
        while Instant::now() < until {
            let Some(message) = self.consumer.poll(Duration::from_millis(50)) else { continue };
            let message = message.unwrap();
            let cell = String::from_utf8(message.key().unwrap().to_vec()).unwrap();
            let report: Value = serde_json::from_slice(message.payload().unwrap()).unwrap();
            let frame = report["frame"].as_u64().unwrap();
            if let Some(earlier) = self.by_cell.entry(cell.clone()).or_default().insert(frame, report.clone()) {
                assert_eq!(earlier, report, "cell {cell} frame {frame} re-reported differently");
                self.repeats += 1;
            }
        }
    }

    fn count(&self) -> usize {
        self.by_cell.values().map(BTreeMap::len).sum()
    }

    /// Polls until `n` distinct (cell, frame) reports are in.
    fn wait_for(&mut self, n: usize, workers: &[&Running]) {
        let started = Instant::now();
        while self.count() < n {
            let said: Vec<String> = workers.iter().map(|w| w.said()).collect();
            assert!(started.elapsed() < Duration::from_secs(180), "{} reports, not {n}: {said:#?}", self.count());
            self.poll(Duration::from_millis(200));
        }
    }
}

#[test]
fn a_worker_killed_mid_stream_and_another_joining_lose_no_frame_and_report_as_offline() {
    let fleet = Fleet::new();
    let messages = run_messages();
    let frames = messages.len() / 2;
    let producer = fleet.producer();
    let mut reports = Reports::new(&fleet);
    let (a, b) = (fleet.worker(), fleet.worker());
    a.wait_for("assigned");
    b.wait_for("assigned");
    let publish = |range: std::ops::Range<usize>| {
        for m in range {
            for k in 0..CELLS {
                let (kind, payload) = &messages[m];
                send(&producer, &format!("cell-{k}"), Some(kind), payload);
            }
        }
        producer.flush(Duration::from_secs(30)).unwrap();
    };
    let third = messages.len() / 3;
    publish(0..third);
    reports.wait_for(CELLS * frames / 6, &[&a, &b]);
    a.kill(); // SIGKILL mid-stream: no revocation, no last checkpoint
    publish(third..2 * third);
    let c = fleet.worker(); // a third worker joins: another rebalance
    publish(2 * third..messages.len());
    reports.wait_for(CELLS * frames, &[&b, &c]);
    let (said_b, said_c) = (b.stop(), c.stop());
    let took_partitions = |said: &str| {
        said.lines()
            .any(|l| l.starts_with("partitions [") && !l.starts_with("partitions []") && l.ends_with("assigned"))
    };
    assert!(took_partitions(&said_c), "the third worker took partitions: {said_c}");
    // The killed worker's cells moved with their states.
    let resumed: usize = [&said_b, &said_c]
        .iter()
        .flat_map(|said| said.lines())
        .filter_map(|l| l.split_once(" cell state(s) to resume").and_then(|(n, _)| n.parse::<usize>().ok()))
        .sum();
    assert!(resumed > 0, "no state resumed:\n{said_b}\n{said_c}");
    for k in 0..CELLS {
        let cell = format!("cell-{k}");
        assert_eq!(reports.by_cell[&cell], expected(&cell), "cell {cell}\n{said_b}\n{said_c}");
    }
    // Frames after the killed worker's last checkpoints were decided again.
    assert!(reports.repeats > 0, "the killed worker's successor re-reported what it had not checkpointed");
}

#[test]
fn poison_messages_are_refused_and_skipped_without_stalling_their_partition() {
    let fleet = Fleet::new();
    let messages = run_messages();
    let producer = fleet.producer();
    let mut refused = topic_reader(&fleet, "vistr.refused", "test-refused");
    let mut reports = Reports::new(&fleet);
    let worker = fleet.worker();
    worker.wait_for("assigned");
    for (m, (kind, payload)) in messages.iter().enumerate() {
        send(&producer, "cell-1", Some(kind), payload);
        match m {
            10 => send(&producer, "cell-1", Some("mask"), &[1, 2, 3]),
            20 => send(&producer, "cell-1", None, payload),
            30 => send(&producer, "cell-1", Some("video"), payload),
            40 => send(&producer, "no-such-cell", Some(kind), payload),
            _ => {}
        }
    }
    producer.flush(Duration::from_secs(30)).unwrap();
    reports.wait_for(messages.len() / 2, &[&worker]);
    worker.stop();
    assert_eq!(reports.by_cell["cell-1"], expected("cell-1"));
    let mut tags = Vec::new();
    let until = Instant::now() + Duration::from_secs(10);
    while tags.len() < 4 && Instant::now() < until {
        if let Some(message) = poll_json(&mut refused) {
            tags.push(message["tag"].as_str().unwrap().to_string());
        }
    }
    tags.sort();
    assert_eq!(tags, ["mask_malformed", "unknown_cell", "unknown_kind", "unknown_kind"]);
}

#[test]
fn a_cell_handed_over_in_the_middle_of_an_alarm_announces_that_alarm_once() {
    let fleet = Fleet::new();
    let messages = run_messages();
    let producer = fleet.producer();
    let mut reports = Reports::new(&fleet);
    let mut alarms = topic_reader(&fleet, "vistr.alarms", "test-alarms");
    // A frame s with s, s + 1 and s + 2 in alarm: the first worker stops after s or s + 1.
    let offline = &fixture().offline;
    let in_alarm = |k: u64| offline.get(&k).is_some_and(|r| r.split(',').nth(7) == Some("1"));
    let s = (0..offline.len() as u64).find(|&k| (k..k + 3).all(in_alarm)).expect("an alarm of three frames");
    let first_alarm = (0..offline.len() as u64).find(|&k| in_alarm(k)).unwrap();
    let through_next = 2 * (s as usize + 2); // two messages a frame: frames 0..=s + 1
    let publish = |range: std::ops::Range<usize>| {
        for (kind, payload) in &messages[range] {
            send(&producer, "cell-0", Some(kind), payload);
        }
        producer.flush(Duration::from_secs(30)).unwrap();
    };
    let a = fleet.worker();
    a.wait_for("assigned");
    publish(0..through_next);
    reports.wait_for(s as usize + 1, &[&a]);
    let said_a = a.stop(); // revoked on its way out: the cell's state written at its last frame
    let last = *reports.by_cell["cell-0"].keys().last().unwrap();
    assert!(in_alarm(last) && in_alarm(last + 1), "stopped at frame {last}, in the middle of an alarm");
    let b = fleet.worker();
    b.wait_for("assigned");
    publish(through_next..messages.len());
    reports.wait_for(messages.len() / 2, &[&b]);
    let said_b = b.stop();
    assert_eq!(reports.by_cell["cell-0"], expected("cell-0"), "{said_a}\n{said_b}");
    assert_eq!(reports.repeats, 0, "a graceful handover re-reports nothing");
    let mut starts = Vec::new();
    let until = Instant::now() + Duration::from_secs(5);
    while Instant::now() < until {
        if let Some(message) = poll_json(&mut alarms) {
            starts.extend((message["event"] == "start").then(|| message["frame"].as_u64().unwrap()));
        }
    }
    assert_eq!(starts, [first_alarm], "the alarm in progress at the handover announced once\n{said_a}\n{said_b}");
}

/// A consumer of `topic`'s partition 0 from its beginning.
fn topic_reader(fleet: &Fleet, topic: &str, group: &str) -> BaseConsumer {
    let consumer: BaseConsumer = ClientConfig::new()
        .set("bootstrap.servers", fleet.cluster.bootstrap_servers())
        .set("group.id", group)
        .create()
        .unwrap();
    let mut list = TopicPartitionList::new();
    list.add_partition_offset(topic, 0, Offset::Beginning).unwrap();
    consumer.assign(&list).unwrap();
    consumer
}

fn poll_json(consumer: &mut BaseConsumer) -> Option<Value> {
    let message = consumer.poll(Duration::from_millis(100))?.unwrap();
    Some(serde_json::from_slice(message.payload().unwrap()).unwrap())
}
