//! The link to an MQTT broker (feature `mqtt`): one subscribing connection for every cell of
//! a watch, one publishing connection for their outputs.
//!
//! The subscribing connection has a persistent session (clean session off, the watch's
//! client id) and subscribes to `<prefix>/+/mask` and `<prefix>/+/encoder` at QoS 1, so the
//! broker queues what is published while the watch is down. Each message for a configured
//! cell is appended to that cell's journal ([`crate::journal`]), *then* acknowledged, then
//! handed to the cell's thread on a channel: the receiving thread never waits for a cell,
//! so a slow or misbehaving cell never stalls another. A message on no configured cell's
//! topic is refused on `<prefix>/_watch/refused`.
//!
//! When the broker goes away both connections retry with a backoff doubling from 100 ms to
//! 5 s; meanwhile the outputs that do not fit the client's queue are dropped and counted
//! (the report CSV has every frame regardless).

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Sender, channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use rumqttc::{
    Client, ConnectReturnCode, Connection, ConnectionError, Event, MqttOptions, Packet, QoS, RecvTimeoutError,
    SubscribeFilter,
};

use crate::broker_feed::{BrokerLink, Inbound};
use crate::config::{BrokerSpec, MqttSecurity};
use crate::journal::{JournalPos, JournalWriter};
use crate::mqtt_tls::Credentials;
use crate::outputs::{Publish, RefusedMessage, to_json};
use crate::protocol::{WATCH_LEVEL, parse_input_topic, topic};

/// The largest message accepted or sent: a 480 x 640 mask's PNG is far below.
const MAX_PACKET_BYTES: usize = 64 << 20;
/// How long the first connection may take before the broker is called unreachable.
const CONNECT_WAIT: Duration = Duration::from_secs(5);
/// Requests (acknowledgements, publications) the client queues while the broker is away.
const REQUEST_QUEUE: usize = 100_000;

/// Why the link cannot start.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// Its TLS or password settings cannot be used.
    #[error("{broker}: {reason}")]
    Security {
        /// The broker.
        broker: String,
        /// Why (naming the file at fault).
        reason: String,
    },
    /// The broker did not accept a connection.
    #[error("{broker}: cannot connect: {reason}")]
    Unreachable {
        /// The broker.
        broker: String,
        /// Why.
        reason: String,
    },
    /// A cell's journal cannot be opened.
    #[error("cell {cell}: journal {}: {source}", path.display())]
    Journal {
        /// The cell.
        cell: String,
        /// Its journal folder.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
}

/// A cell the link serves: its id and its journal's folder.
#[derive(Clone, Debug)]
pub struct LinkCell {
    /// The cell's id (its topic level).
    pub id: String,
    /// Its journal's folder.
    pub journal: PathBuf,
}

struct Route {
    journal: JournalWriter,
    /// The journal's place after the last message written.
    last: JournalPos,
    sender: Sender<Inbound>,
    queued: Arc<AtomicU64>,
}

/// What reports the link's troubles (a journal write failing, the broker going away).
pub type LinkLog = Arc<dyn Fn(&str) + Send + Sync>;

/// A running link; dropping it (or [`Link::stop`]) ends its threads.
pub struct Link {
    publisher: Arc<Publisher>,
    stop: Arc<AtomicBool>,
    /// Set when the publishing connection is being closed on purpose.
    closing: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
}

/// Publishes outputs through the publishing connection.
pub struct Publisher {
    client: Client,
    prefix: String,
    dropped: AtomicU64,
}

impl Publish for Publisher {
    fn publish(&self, cell: &str, level: &str, payload: Vec<u8>, retain: bool) -> bool {
        let sent = self.client.try_publish(topic(&self.prefix, cell, level), QoS::AtLeastOnce, retain, payload).is_ok();
        if !sent {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
        sent
    }

    fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

fn options(client_id: &str, broker: &BrokerSpec, credentials: &Credentials, persistent: bool) -> MqttOptions {
    let mut options = MqttOptions::new(client_id, broker.host.clone(), broker.port);
    credentials.apply(&mut options);
    options
        .set_keep_alive(Duration::from_secs(5))
        .set_clean_session(!persistent)
        .set_manual_acks(persistent)
        .set_max_packet_size(MAX_PACKET_BYTES, MAX_PACKET_BYTES)
        .set_request_channel_capacity(REQUEST_QUEUE)
        .set_inflight(1000);
    options
}

fn connect(client_id: &str, broker: &BrokerSpec, credentials: &Credentials, persistent: bool) -> (Client, Connection) {
    let (client, mut connection) = Client::new(options(client_id, broker, credentials, persistent), REQUEST_QUEUE);
    let mut network = connection.eventloop.network_options();
    network.set_tcp_nodelay(true);
    network.set_connection_timeout(CONNECT_WAIT.as_secs());
    connection.eventloop.set_network_options(network);
    (client, connection)
}

/// Polls until the broker acknowledges the connection, routing anything delivered meanwhile.
fn await_connack(connection: &mut Connection, broker: &BrokerSpec, mut on: impl FnMut(Event)) -> Result<(), LinkError> {
    let deadline = Instant::now() + CONNECT_WAIT;
    let unreachable = |reason: String| LinkError::Unreachable { broker: broker.to_string(), reason };
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return Err(unreachable(format!("no answer within {} s", CONNECT_WAIT.as_secs())));
        }
        match connection.recv_timeout(left) {
            Ok(Ok(Event::Incoming(Packet::ConnAck(_)))) => return Ok(()),
            Ok(Ok(event)) => on(event),
            Ok(Err(e)) => return Err(unreachable(format!("{e}{}", hint(&e)))),
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => return Err(unreachable("the client closed".into())),
        }
    }
}

/// What to check when the broker refuses the watch.
fn hint(error: &ConnectionError) -> &'static str {
    match error {
        ConnectionError::ConnectionRefused(
            ConnectReturnCode::NotAuthorized | ConnectReturnCode::BadUserNamePassword,
        ) => " (the broker refused the user name or password: username, password_file)",
        ConnectionError::Tls(_) => {
            " (is the broker's certificate signed by the CA given (ca_file, --mqtt-ca), and for this host name?)"
        }
        _ => "",
    }
}

impl Link {
    /// Connects to `broker` (refusing one that does not answer or refuses the watch) with
    /// `security`'s credentials and TLS settings, opens each cell's journal and starts
    /// routing. `log` hears of the link's troubles.
    ///
    /// # Errors
    /// Unusable security settings, an unreachable or refusing broker, or a journal that
    /// cannot be opened.
    pub fn start(
        broker: &BrokerSpec,
        security: &MqttSecurity,
        client_id: &str,
        cells: &[LinkCell],
        log: LinkLog,
    ) -> Result<(Self, HashMap<String, BrokerLink>), LinkError> {
        let credentials = Credentials::new(broker, security)
            .map_err(|reason| LinkError::Security { broker: broker.to_string(), reason })?;
        let mut routes = HashMap::new();
        let mut links = HashMap::new();
        for cell in cells {
            let journal = JournalWriter::open(&cell.journal).map_err(|source| LinkError::Journal {
                cell: cell.id.clone(),
                path: cell.journal.clone(),
                source,
            })?;
            let (sender, inbound) = channel();
            let queued = Arc::new(AtomicU64::new(0));
            links.insert(
                cell.id.clone(),
                BrokerLink { inbound, live_segment: journal.segment(), queued: Arc::clone(&queued) },
            );
            let last = JournalPos { segment: journal.segment(), offset: 0 };
            routes.insert(cell.id.clone(), Route { journal, last, sender, queued });
        }
        let (out_client, mut out_connection) = connect(&format!("{client_id}-out"), broker, &credentials, false);
        await_connack(&mut out_connection, broker, |_| {})?;
        let publisher =
            Arc::new(Publisher { client: out_client, prefix: broker.prefix.clone(), dropped: AtomicU64::new(0) });
        let (in_client, mut in_connection) = connect(client_id, broker, &credentials, true);
        let mut router = Router {
            client: in_client,
            prefix: broker.prefix.clone(),
            routes,
            publisher: Arc::clone(&publisher),
            log: Arc::clone(&log),
        };
        await_connack(&mut in_connection, broker, |event| router.event(event))?;
        router.subscribe();
        let stop = Arc::new(AtomicBool::new(false));
        let in_thread = {
            let (stop, log) = (Arc::clone(&stop), Arc::clone(&log));
            std::thread::spawn(move || {
                poll_until_stopped(&mut in_connection, &stop, None, &log, "subscriptions", |event| router.event(event));
            })
        };
        let closing = Arc::new(AtomicBool::new(false));
        let out_thread = {
            let (stop, closing, log) = (Arc::clone(&stop), Arc::clone(&closing), log);
            std::thread::spawn(move || {
                poll_until_stopped(&mut out_connection, &stop, Some(&closing), &log, "outputs", |_| {});
            })
        };
        Ok((Self { publisher, stop, closing, threads: vec![in_thread, out_thread] }, links))
    }

    /// Where the cells' outputs go.
    #[must_use]
    pub fn publisher(&self) -> Arc<Publisher> {
        Arc::clone(&self.publisher)
    }

    /// Lets the outputs queued go out (up to a second), then ends the link's threads.
    pub fn stop(mut self) {
        // The publishing connection's end is then no broker trouble: its thread returns.
        self.closing.store(true, Ordering::SeqCst);
        let _ = self.publisher.client.try_disconnect();
        let deadline = Instant::now() + Duration::from_secs(1);
        while Instant::now() < deadline && !self.threads[1].is_finished() {
            std::thread::sleep(Duration::from_millis(10));
        }
        self.stop.store(true, Ordering::SeqCst);
        for thread in self.threads.drain(..) {
            let _ = thread.join();
        }
    }
}

impl Drop for Link {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
    }
}

/// Polls a connection until `stop`, retrying with backoff while the broker is away; once
/// `closing` is set (the connection asked to disconnect), its end is the end.
fn poll_until_stopped(
    connection: &mut Connection,
    stop: &AtomicBool,
    closing: Option<&AtomicBool>,
    log: &LinkLog,
    what: &str,
    mut on: impl FnMut(Event),
) {
    let mut backoff = Duration::from_millis(100);
    let mut away = false;
    while !stop.load(Ordering::SeqCst) {
        match connection.recv_timeout(Duration::from_millis(100)) {
            Ok(Ok(event)) => {
                if away {
                    log(&format!("broker ({what}): connected again"));
                    away = false;
                }
                backoff = Duration::from_millis(100);
                on(event);
            }
            Ok(Err(ConnectionError::RequestsDone)) | Err(RecvTimeoutError::Disconnected) => return,
            Ok(Err(_)) if closing.is_some_and(|c| c.load(Ordering::SeqCst)) => return,
            Ok(Err(e)) => {
                if !away {
                    log(&format!("broker ({what}): {e}; retrying every {} ms up to 5 s", backoff.as_millis()));
                    away = true;
                }
                let until = Instant::now() + backoff;
                while Instant::now() < until && !stop.load(Ordering::SeqCst) {
                    std::thread::sleep(Duration::from_millis(20));
                }
                backoff = (backoff * 2).min(Duration::from_secs(5));
            }
            Err(RecvTimeoutError::Timeout) => {}
        }
    }
}

/// Routes the subscribing connection's messages to the cells.
struct Router {
    client: Client,
    prefix: String,
    routes: HashMap<String, Route>,
    publisher: Arc<Publisher>,
    log: LinkLog,
}

impl Router {
    fn subscribe(&self) {
        let filters =
            ["mask", "encoder"].map(|kind| SubscribeFilter::new(format!("{}/+/{kind}", self.prefix), QoS::AtLeastOnce));
        if let Err(e) = self.client.try_subscribe_many(filters) {
            (self.log)(&format!("cannot subscribe: {e}"));
        }
    }

    fn event(&mut self, event: Event) {
        match event {
            // A broker that lost the session (or a new one) needs the subscriptions again.
            Event::Incoming(Packet::ConnAck(ack)) if !ack.session_present => self.subscribe(),
            Event::Incoming(Packet::SubAck(_)) => {
                (self.log)(&format!("subscribed to {0}/+/mask and {0}/+/encoder", self.prefix));
            }
            Event::Incoming(Packet::Publish(publish)) => {
                self.route(&publish);
                if let Err(e) = self.client.try_ack(&publish) {
                    (self.log)(&format!("cannot acknowledge a message on {}: {e}", publish.topic));
                }
            }
            _ => {}
        }
    }

    /// Journals a message and hands it to its cell, or refuses it.
    fn route(&mut self, publish: &rumqttc::Publish) {
        let Some((cell, kind)) = parse_input_topic(&self.prefix, &publish.topic) else {
            return self.refuse(None, &publish.topic, "unknown_topic", "not a mask or encoder topic");
        };
        let Some(route) = self.routes.get_mut(cell) else {
            let reason = format!("no cell `{cell}` in this watch");
            return self.refuse(Some(cell), &publish.topic, "unknown_cell", &reason);
        };
        let payload = publish.payload.to_vec();
        match route.journal.append(kind, &payload) {
            Ok(pos) => route.last = pos,
            Err(e) => {
                (self.log)(&format!("cell {cell}: journal write failed ({e}): a crash now would lose this message"))
            }
        }
        let pos = route.last;
        route.queued.fetch_add(1, Ordering::Relaxed);
        // A cell that stopped no longer listens; its messages are journaled for its restart.
        let _ = route.sender.send(Inbound { kind, payload, pos, received: Instant::now() });
    }

    fn refuse(&self, cell: Option<&str>, topic: &str, tag: &str, reason: &str) {
        (self.log)(&format!("{topic}: refused: {tag}: {reason}"));
        let message = RefusedMessage { cell, topic, tag, reason };
        self.publisher.publish(WATCH_LEVEL, "refused", to_json(&message), false);
    }
}
