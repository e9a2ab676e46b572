//! The iceoryx2 transport: the only module that touches iceoryx2.
//!
//! Every posterior or consensus goes over a publish-subscribe service of byte
//! slices with a fixed `#[repr(C)]` user header ([`MessageHeader`]); the
//! payload's records ([`crate::wire`]) are written once, straight into the
//! loaned shared-memory sample, and the receiver checks and reads them there.
//! Beside each pub-sub service an event service of the same name lets
//! subscribers block on a WaitSet instead of polling; it also reports
//! notifiers created, dropped and dead, so a fusion node hears peers come and go.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, LazyLock};
use std::time::Duration;

use iceoryx2::node::{NodeView, NodeWaitFailure};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::publisher::PublisherCreateError;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use iceoryx2::waitset::WaitSetRunResult;

use crate::wire::{self, AuthKey, DecodeError, Encode, Header, NAME_LEN, Name, PayloadView, SenderKind};

static TERMINATION: LazyLock<Arc<AtomicBool>> = LazyLock::new(|| Arc::new(AtomicBool::new(false)));

/// The process's termination request: every wait of this module ends once it
/// is set. The node binaries set it from SIGINT, SIGTERM and SIGHUP (after
/// [`prepare_signal_handling`]); the library installs no handler itself.
///
/// iceoryx2 keeps only the *last* signal it caught and clears it when it
/// creates shared memory, so a SIGTERM followed by a SIGCONT, or one that
/// arrives while a service is being created, would be lost without a flag
/// of our own.
pub fn termination_flag() -> Arc<AtomicBool> {
    Arc::clone(&TERMINATION)
}

pub fn terminated() -> bool {
    TERMINATION.load(Ordering::SeqCst)
}

/// Makes iceoryx2 install its signal capture now. It does so lazily, at the
/// first wait or shared-memory creation, and then replaces whatever handler
/// was there; once it is installed, handlers registered after it chain to it
/// (a signal then both sets our flag and interrupts iceoryx2's waits).
pub fn prepare_signal_handling() {
    iceoryx2_bb_posix::signal::SignalHandler::call_and_fetch(|| {});
}

/// iceoryx2's own log level from `IOX2_LOG_LEVEL` (default: errors only).
pub fn set_log_level_from_env() {
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
}

/// The service type: inter-process shared memory.
pub type Ipc = ipc::Service;

/// A node of this transport.
pub type IpcNode = Node<Ipc>;

/// Samples a subscriber can hold: enough for a whole run sent at full speed.
pub const SUBSCRIBER_BUFFER: usize = 256;

/// Subscribers a service can have: the network's own readers and readers
/// from outside (`listen`, `view`, `record`) together.
pub const MAX_SUBSCRIBERS: usize = 16;

/// The events of the event services.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(usize)]
pub enum Event {
    /// A sample was sent.
    Sample = 0,
    NotifierCreated = 1,
    NotifierDropped = 2,
    /// A notifier's process died without removing it.
    NotifierDead = 3,
}

impl Event {
    fn id(self) -> EventId {
        EventId::new(self as usize)
    }
}

/// The fixed header of every message, in shared memory.
#[derive(Debug, Default, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("labelfuse::MessageHeader")]
pub struct MessageHeader {
    pub version: u32,
    pub kind: u32,
    pub network: [u8; NAME_LEN],
    pub sender: [u8; NAME_LEN],
    pub scan: u32,
    pub checksum: u32,
    pub scan_time: f64,
    pub payload_len: u64,
    pub sent_ns: u64,
    pub nonce: u64,
    pub sequence: u64,
    pub mac: [u8; 32],
}

/// Wall-clock time in ns since the Unix epoch (shared by all processes).
pub fn unix_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

impl MessageHeader {
    /// Bytes of [`MessageHeader::to_le_bytes`].
    pub const WIRE_LEN: usize = 152;

    /// The header as bytes for another host (little-endian, field by field
    /// in declaration order), so that it crosses unchanged, MAC included.
    pub fn to_le_bytes(&self) -> [u8; Self::WIRE_LEN] {
        let mut out = [0u8; Self::WIRE_LEN];
        let mut at = 0;
        let mut put = |b: &[u8]| {
            out[at..at + b.len()].copy_from_slice(b);
            at += b.len();
        };
        put(&self.version.to_le_bytes());
        put(&self.kind.to_le_bytes());
        put(&self.network);
        put(&self.sender);
        put(&self.scan.to_le_bytes());
        put(&self.checksum.to_le_bytes());
        put(&self.scan_time.to_bits().to_le_bytes());
        put(&self.payload_len.to_le_bytes());
        put(&self.sent_ns.to_le_bytes());
        put(&self.nonce.to_le_bytes());
        put(&self.sequence.to_le_bytes());
        put(&self.mac);
        out
    }

    /// The header of [`MessageHeader::to_le_bytes`], or None when `bytes`
    /// is shorter.
    pub fn from_le_bytes(bytes: &[u8]) -> Option<Self> {
        let bytes: &[u8; Self::WIRE_LEN] = bytes.get(..Self::WIRE_LEN)?.try_into().ok()?;
        let mut at = 0;
        let mut take = |n: usize| {
            let b = &bytes[at..at + n];
            at += n;
            b
        };
        let u32_ = |b: &[u8]| u32::from_le_bytes(b.try_into().expect("4 bytes"));
        let u64_ = |b: &[u8]| u64::from_le_bytes(b.try_into().expect("8 bytes"));
        Some(Self {
            version: u32_(take(4)),
            kind: u32_(take(4)),
            network: take(NAME_LEN).try_into().expect("a name"),
            sender: take(NAME_LEN).try_into().expect("a name"),
            scan: u32_(take(4)),
            checksum: u32_(take(4)),
            scan_time: f64::from_bits(u64_(take(8))),
            payload_len: u64_(take(8)),
            sent_ns: u64_(take(8)),
            nonce: u64_(take(8)),
            sequence: u64_(take(8)),
            mac: take(32).try_into().expect("a MAC"),
        })
    }

    /// The header as the codec sees it.
    pub fn to_header(&self) -> Header {
        Header {
            version: self.version,
            network: Name::from_bytes(self.network),
            kind: SenderKind::from_wire(self.kind),
            sender: Name::from_bytes(self.sender),
            scan: self.scan,
            scan_time: self.scan_time,
            payload_len: self.payload_len,
            checksum: self.checksum,
            sent_ns: self.sent_ns,
            nonce: self.nonce,
            sequence: self.sequence,
            mac: self.mac,
        }
    }
}

/// A transport failure (creating nodes, services or ports, sending), with
/// what was being done and iceoryx2's (or the codec's) error as its cause.
#[derive(Debug, thiserror::Error)]
#[error("iceoryx2: {context}")]
pub struct IpcError {
    pub context: String,
    #[source]
    pub cause: Box<dyn std::error::Error + Send + Sync>,
}

fn err(context: &str, e: impl std::error::Error + Send + Sync + 'static) -> IpcError {
    IpcError {
        context: context.to_string(),
        cause: Box::new(e),
    }
}

/// Service name of a sensor's posterior.
pub fn sensor_service(network: &str, sensor: u32) -> String {
    format!("labelfuse/{network}/sensor/{sensor}/posterior")
}

/// Service name of the measurements a producer sends sensor `sensor`.
pub fn measurement_service(network: &str, sensor: u32) -> String {
    format!("labelfuse/{network}/sensor/{sensor}/measurements")
}

/// Service name of consensus node `sensor`'s density after round `round`
/// (1 to L; round 0 is its posterior, round L its consensus).
pub fn round_service(network: &str, sensor: u32, round: usize) -> String {
    format!("labelfuse/{network}/sensor/{sensor}/round/{round}")
}

/// Service name of a node's statistics (`role`: `sensor` or `fusion`).
pub fn stats_service(network: &str, role: &str, id: &str) -> String {
    format!("labelfuse/{network}/{role}/{id}/stats")
}

/// Service name of a fusion node's consensus.
pub fn fusion_service(network: &str, node: &str) -> String {
    format!("labelfuse/{network}/fusion/{node}/consensus")
}

/// The lagged consensus of fusion node `node` (`estimate.lag` > 0).
pub fn fusion_lag_service(network: &str, node: &str) -> String {
    format!("{}-lag", fusion_service(network, node))
}

/// A node in the iceoryx2 domain `domain` (the file prefix of every shared
/// resource, so tests and networks can be isolated). The configuration is
/// built in code: no config file is looked up.
pub fn create_node(domain: &str, name: &str) -> Result<Node<Ipc>, IpcError> {
    let config = domain_config(domain)?;
    NodeBuilder::new()
        .name(&NodeName::new(name).map_err(|e| err("node name", e))?)
        .config(&config)
        .create::<Ipc>()
        .map_err(|e| err("node", e))
}

/// Every domain this process has opened, so that it can leave nothing
/// behind in any of them ([`remove_leftovers`]).
static DOMAINS: std::sync::Mutex<Vec<String>> = std::sync::Mutex::new(Vec::new());

fn domain_config(domain: &str) -> Result<Config, IpcError> {
    let mut opened = DOMAINS.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    if !opened.iter().any(|d| d == domain) {
        opened.push(domain.to_string());
    }
    drop(opened);
    let mut config = Config::default();
    config.global.prefix = FileName::new(domain.as_bytes()).map_err(|e| err("domain", e))?;
    Ok(config)
}

/// `(alive, dead)` node counts of a domain: a dead node is one whose process
/// died without removing its resources.
pub fn node_counts(domain: &str) -> Result<(usize, usize), IpcError> {
    let (mut alive, mut dead) = (0, 0);
    Node::<Ipc>::list(&domain_config(domain)?, |state| {
        match state {
            NodeState::Alive(_) => alive += 1,
            NodeState::Dead(_) => dead += 1,
            _ => {}
        }
        CallbackProgression::Continue
    })
    .map_err(|e| err("node list", e))?;
    Ok((alive, dead))
}

/// Removes what iceoryx2 leaves in `/dev/shm` for a domain after its last
/// node has gone: the 16-byte, world-writable global management segment
/// (`<domain>…global_mgmt`). Does nothing while any node of the domain is
/// alive or dead-but-not-cleaned; returns the files removed. Called by the
/// binaries after their node has been dropped.
pub fn remove_domain_leftovers(domain: &str) -> usize {
    if node_counts(domain).map_or(true, |counts| counts != (0, 0)) {
        return 0;
    }
    let Ok(dir) = std::fs::read_dir("/dev/shm") else {
        return 0;
    };
    dir.flatten()
        .filter(|e| {
            let name = e.file_name();
            let name = name.to_string_lossy();
            name.starts_with(domain) && name.ends_with("global_mgmt")
        })
        .filter(|e| std::fs::remove_file(e.path()).is_ok())
        .count()
}

/// [`remove_domain_leftovers`] of every domain this process opened: for
/// every binary to call once its nodes are dropped (a reader such as `view`
/// or `status` may be the last of its domain, as a node may).
pub fn remove_leftovers() -> usize {
    let opened = DOMAINS
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
        .clone();
    opened.iter().map(|d| remove_domain_leftovers(d)).sum()
}

/// Removes what dead nodes of this domain left behind; returns how many
/// were cleaned.
pub fn cleanup_dead_nodes(node: &Node<Ipc>) -> usize {
    node.try_cleanup_dead_nodes().cleanups as usize
}

fn pubsub(node: &Node<Ipc>, name: &str) -> Result<PubSubFactory<Ipc, [u8], MessageHeader>, IpcError> {
    node.service_builder(&ServiceName::new(name).map_err(|e| err("service name", e))?)
        .publish_subscribe::<[u8]>()
        .user_header::<MessageHeader>()
        .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
        .max_subscribers(MAX_SUBSCRIBERS)
        .max_publishers(4)
        .max_nodes(32)
        .history_size(0)
        // The payload's records are read in place: they must be aligned.
        .payload_alignment(Alignment::new(8).expect("a power of two"))
        .open_or_create()
        .map_err(|e| err(name, e))
}

fn event(node: &Node<Ipc>, name: &str) -> Result<iceoryx2::service::port_factory::event::PortFactory<Ipc>, IpcError> {
    node.service_builder(&ServiceName::new(name).map_err(|e| err("service name", e))?)
        .event()
        .max_notifiers(16)
        .max_listeners(16)
        .max_nodes(32)
        .notifier_created_event(Event::NotifierCreated.id())
        .notifier_dropped_event(Event::NotifierDropped.id())
        .notifier_dead_event(Event::NotifierDead.id())
        .open_or_create()
        .map_err(|e| err(name, e))
}

/// `(name, pid)` of every live node of the domain that `keep` selects by id.
fn live_nodes(node: &Node<Ipc>, keep: impl Fn(&iceoryx2::identifiers::UniqueNodeId) -> bool) -> Vec<(String, i32)> {
    let mut nodes = Vec::new();
    let _ = Node::<Ipc>::list(node.config(), |state| {
        if let NodeState::Alive(view) = &state
            && keep(view.id())
            && let Some(d) = view.details()
        {
            nodes.push((d.name().to_string(), d.process_id().value()));
        }
        CallbackProgression::Continue
    });
    nodes
}

/// The names of every live node of the domain.
pub fn live_node_names(node: &Node<Ipc>) -> Vec<String> {
    live_nodes(node, |_| true).into_iter().map(|(name, _)| name).collect()
}

/// The nodes (name and pid) that hold publishers of a service: who is in the
/// way when its slots are all taken.
fn publisher_holders(node: &Node<Ipc>, factory: &PubSubFactory<Ipc, [u8], MessageHeader>) -> Vec<String> {
    let mut ids = Vec::new();
    factory.dynamic_config().list_publishers(|d| {
        ids.push(d.node_id);
        CallbackProgression::Continue
    });
    let mut holders: Vec<String> = live_nodes(node, |id| ids.contains(id))
        .into_iter()
        .map(|(name, pid)| format!("node `{name}` (pid {pid})"))
        .collect();
    if holders.is_empty() {
        holders.push("nodes that could not be named".into());
    }
    holders
}

/// The sending side of a service: publisher plus notifier.
pub struct Outlet {
    service: PubSubFactory<Ipc, [u8], MessageHeader>,
    publisher: Publisher<Ipc, [u8], MessageHeader>,
    notifier: Notifier<Ipc>,
    network: [u8; NAME_LEN],
    sender: [u8; NAME_LEN],
    kind: SenderKind,
    auth: Option<AuthKey>,
    nonce: u64,
    sequence: std::cell::Cell<u64>,
    /// Whether [`Outlet::publish`] checks each message before sending it.
    check: bool,
}

impl Outlet {
    /// Opens (or creates) `service` and a publisher whose samples start at
    /// `max_len` bytes (sized for the largest expected message, since growing
    /// the segment can lose a message sent just before exiting). With `auth`,
    /// every message carries a MAC under that key.
    pub fn new(
        node: &Node<Ipc>,
        service: &str,
        network: &str,
        kind: SenderKind,
        sender: &str,
        max_len: usize,
        auth: Option<AuthKey>,
    ) -> Result<Self, IpcError> {
        let factory = pubsub(node, service)?;
        let publisher = factory
            .publisher_builder()
            .initial_max_slice_len(max_len)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(|e| {
                let context = match e {
                    PublisherCreateError::ExceedsMaxSupportedPublishers => format!(
                        "publisher: every publisher slot of {service} is taken, by {}",
                        publisher_holders(node, &factory).join(", ")
                    ),
                    _ => "publisher".to_string(),
                };
                err(&context, e)
            })?;
        let notifier = event(node, service)?
            .notifier_builder()
            .create()
            .map_err(|e| err("notifier", e))?;
        Ok(Self {
            service: factory,
            publisher,
            notifier,
            network: Name::from(network).to_bytes(),
            sender: Name::from(sender).to_bytes(),
            kind,
            auth,
            nonce: rand::random(),
            sequence: std::cell::Cell::new(0),
            check: true,
        })
    }

    /// Sends messages without checking them first (the benchmark's way of
    /// timing the check apart; a node always checks: what its receivers
    /// would refuse is never sent).
    pub fn without_checks(mut self) -> Self {
        self.check = false;
        self
    }

    /// Subscribers currently connected to the service.
    pub fn subscribers(&self) -> usize {
        self.service.dynamic_config().number_of_subscribers()
    }

    /// The names of the live nodes that subscribe to the service
    /// (`fusion-center`, `sensor-2`, `listen-4711`, …).
    pub fn subscriber_nodes(&self, node: &Node<Ipc>) -> Vec<String> {
        let mut ids = Vec::new();
        self.service.dynamic_config().list_subscribers(|d| {
            ids.push(d.node_id);
            CallbackProgression::Continue
        });
        live_nodes(node, |id| ids.contains(id))
            .into_iter()
            .map(|(name, _)| name)
            .collect()
    }

    /// Subscribers whose live node's name `keep` accepts, each counted (a
    /// node may hold several).
    pub fn subscribers_of_nodes(&self, node: &Node<Ipc>, keep: impl Fn(&str) -> bool) -> usize {
        let mut ids = Vec::new();
        self.service.dynamic_config().list_subscribers(|d| {
            ids.push(d.node_id);
            CallbackProgression::Continue
        });
        let mut n = 0;
        let _ = Node::<Ipc>::list(node.config(), |state| {
            if let NodeState::Alive(view) = &state
                && let Some(d) = view.details()
                && keep(d.name().as_str())
            {
                n += ids.iter().filter(|id| *id == view.id()).count();
            }
            CallbackProgression::Continue
        });
        n
    }

    /// Writes `msg` into a loaned sample, checks it there with the
    /// receivers' own checks ([`wire::check_payload`]), and only then sends
    /// it and notifies: no invalid value and no payload over `max_len` is
    /// ever published (such a message is dropped unsent, with the reason).
    pub fn publish(&self, scan: u32, scan_time: f64, msg: &impl Encode, max_len: u64) -> Result<(), PublishError> {
        let write = |buf: &mut [std::mem::MaybeUninit<u8>]| wire::encode_into(msg, buf);
        let check = |bytes: &[u8]| wire::check_payload(bytes).map(|_| ());
        self.send(scan, scan_time, wire::encoded_len(msg), write, check, max_len)
    }

    /// [`Outlet::publish`] for a measurement message: one scan's reports
    /// `(x, y)` for a sensor node that takes them from its service.
    pub fn publish_measurements(
        &self,
        scan: u32,
        scan_time: f64,
        reports: &[[f64; 2]],
        max_len: u64,
    ) -> Result<(), PublishError> {
        let write = |buf: &mut [std::mem::MaybeUninit<u8>]| wire::encode_measurements(reports, buf);
        let check = |bytes: &[u8]| wire::check_measurements(bytes).map(|_| ());
        let len = wire::measurements_len(reports.len());
        self.send(scan, scan_time, len, write, check, max_len)
    }

    /// Sends a node's statistics record (scan: the scans done so far).
    pub fn publish_stats(&self, stats: &crate::wire::NodeStats) -> Result<(), PublishError> {
        let bytes = stats.as_bytes();
        let write = |buf: &mut [std::mem::MaybeUninit<u8>]| {
            for (dst, &b) in buf.iter_mut().zip(bytes) {
                dst.write(b);
            }
            Ok(crc32fast::hash(bytes))
        };
        let check = |b: &[u8]| crate::wire::NodeStats::from_bytes(b).map(|_| ());
        let scan = u32::try_from(stats.scans_done).unwrap_or(u32::MAX);
        self.send(scan, 0.0, bytes.len(), write, check, bytes.len() as u64)
    }

    /// Loans `len` bytes, has `write` fill them, checks them with `check`
    /// where they lie (unless checks are off), then sends and notifies.
    fn send(
        &self,
        scan: u32,
        scan_time: f64,
        len: usize,
        write: impl FnOnce(&mut [std::mem::MaybeUninit<u8>]) -> Result<u32, wire::EncodeError>,
        check: impl FnOnce(&[u8]) -> Result<(), DecodeError>,
        max_len: u64,
    ) -> Result<(), PublishError> {
        if len as u64 > max_len {
            return Err(PublishError::Refused(DecodeError::TooLong {
                len: len as u64,
                max: max_len,
            }));
        }
        if !scan_time.is_finite() {
            return Err(PublishError::Refused(DecodeError::BadScanTime(scan_time)));
        }
        let mut sample = self.publisher.loan_slice_uninit(len).map_err(|e| err("loan", e))?;
        let checksum = write(sample.payload_mut()).map_err(|e| err("encode", e))?;
        // SAFETY: `write` succeeded, so it initialised every byte.
        let mut sample = unsafe { sample.assume_init() };
        if self.check {
            check(sample.payload()).map_err(PublishError::Refused)?;
        }
        self.sequence.set(self.sequence.get() + 1);
        let header = MessageHeader {
            scan,
            checksum,
            scan_time,
            payload_len: len as u64,
            sent_ns: unix_ns(),
            ..self.header_template()
        };
        *sample.user_header_mut() = header;
        if let Some(key) = &self.auth {
            let mac = wire::mac(key, &header.to_header(), sample.payload());
            sample.user_header_mut().mac = mac;
        }
        sample.send().map_err(|e| err("send", e))?;
        self.notifier
            .notify_with_custom_event_id(Event::Sample.id())
            .map_err(|e| err("notify", e))?;
        Ok(())
    }

    /// Sends raw bytes under a header made elsewhere: a message from another
    /// host that a bridge forwards unchanged (its MAC intact), or a fault
    /// injected by a test (a node always uses [`Outlet::publish`]).
    pub fn publish_raw(&self, header: MessageHeader, bytes: &[u8]) -> Result<(), PublishError> {
        self.forward(header, &[bytes], |_| Ok(()))
    }

    /// [`Outlet::publish_raw`] of a payload that arrived in `pieces` (as a
    /// large Zenoh message does), copied once into the loaned sample, and
    /// sent only after `check` accepts it there (aligned, as a node reads
    /// it): a bridge's check of a message from another host costs no copy.
    pub fn forward(
        &self,
        header: MessageHeader,
        pieces: &[&[u8]],
        check: impl FnOnce(&[u8]) -> Result<(), DecodeError>,
    ) -> Result<(), PublishError> {
        let len = pieces.iter().map(|p| p.len()).sum();
        let mut sample = self.publisher.loan_slice_uninit(len).map_err(|e| err("loan", e))?;
        let mut at = 0;
        for piece in pieces {
            let dst = &mut sample.payload_mut()[at..at + piece.len()];
            for (d, &b) in dst.iter_mut().zip(*piece) {
                d.write(b);
            }
            at += piece.len();
        }
        // SAFETY: the pieces cover all `len` bytes, so every byte is written.
        let mut sample = unsafe { sample.assume_init() };
        check(sample.payload()).map_err(PublishError::Refused)?;
        *sample.user_header_mut() = header;
        sample.send().map_err(|e| err("send", e))?;
        self.notifier
            .notify_with_custom_event_id(Event::Sample.id())
            .map_err(|e| err("notify", e))?;
        Ok(())
    }

    /// The header of this publisher's next message, before its scan,
    /// payload fields and MAC are filled in.
    pub fn header_template(&self) -> MessageHeader {
        MessageHeader {
            version: wire::FORMAT_VERSION,
            kind: self.kind as u32,
            network: self.network,
            sender: self.sender,
            nonce: self.nonce,
            sequence: self.sequence.get(),
            ..MessageHeader::default()
        }
    }
}

/// Why a message was not published.
#[derive(Debug, thiserror::Error)]
pub enum PublishError {
    /// The message fails the receivers' checks: it was not sent.
    #[error("not published")]
    Refused(#[source] DecodeError),
    #[error(transparent)]
    Ipc(#[from] IpcError),
}

/// A message that passed its checks, unless the network is keyed and it
/// was sent before its reader subscribed at `since` ([`fresh`]).
fn fresh_if_keyed<T>(
    checked: Result<T, DecodeError>,
    key: Option<&AuthKey>,
    header: &Header,
    since: u64,
) -> Result<T, DecodeError> {
    match checked {
        Ok(v) if key.is_some() => fresh(header.sent_ns, since).map(|()| v),
        other => other,
    }
}

/// The receiving side of a service: subscriber plus listener.
pub struct Inlet {
    service: PubSubFactory<Ipc, [u8], MessageHeader>,
    subscriber: Subscriber<Ipc, [u8], MessageHeader>,
    pub listener: Listener<Ipc>,
    /// When it subscribed (ns since the Unix epoch): no message sent
    /// before can reach it (services keep no history).
    subscribed_ns: u64,
}

/// How far a sender's clock may be behind a receiver's (across hosts) for
/// a message sent after the receiver subscribed still to read as sent
/// after it ([`fresh`]).
pub const CLOCK_SKEW: Duration = Duration::from_secs(1);

/// On an authenticated network, whether a message sent at `sent_ns` (its
/// MAC covers it) can be a live one for a reader that subscribed at
/// `subscribed_ns`: services keep no history, so a message sent before the
/// reader subscribed (less [`CLOCK_SKEW`]) is a replay, such as an earlier
/// run's messages published again.
pub fn fresh(sent_ns: u64, subscribed_ns: u64) -> Result<(), DecodeError> {
    let skew = CLOCK_SKEW.as_nanos() as u64;
    if sent_ns.saturating_add(skew) < subscribed_ns {
        return Err(DecodeError::Stale {
            age_s: (subscribed_ns - sent_ns) as f64 / 1e9,
        });
    }
    Ok(())
}

impl Inlet {
    pub fn new(node: &Node<Ipc>, service: &str) -> Result<Self, IpcError> {
        let factory = pubsub(node, service)?;
        let subscriber = factory
            .subscriber_builder()
            .buffer_size(SUBSCRIBER_BUFFER)
            .create()
            .map_err(|e| err("subscriber", e))?;
        let listener = event(node, service)?
            .listener_builder()
            .create()
            .map_err(|e| err("listener", e))?;
        Ok(Self {
            service: factory,
            subscriber,
            listener,
            subscribed_ns: unix_ns(),
        })
    }

    /// Publishers on the service: a sender's process holds one while it
    /// lives (a killed one's stays until dead nodes are cleaned up).
    pub fn publishers(&self) -> usize {
        self.service.dynamic_config().number_of_publishers()
    }

    /// Whether a sample is waiting (a check of shared memory, no system call).
    pub fn has_samples(&self) -> Result<bool, IpcError> {
        self.subscriber.has_samples().map_err(|e| err("receive", e))
    }

    /// Calls `f(header, checked payload)` for every message waiting: the
    /// payload is authenticated when a key is given, checked where it lies
    /// in shared memory and handed over as typed slices (payloads over
    /// `max_len` are refused before they are read), or as the reason it was
    /// refused. Returns whether a notifier died.
    pub fn receive(
        &self,
        max_len: u64,
        key: Option<&AuthKey>,
        mut f: impl FnMut(&Header, Result<PayloadView<'_>, DecodeError>),
    ) -> Result<bool, IpcError> {
        let since = self.subscribed_ns;
        self.drain_with(|header, bytes| {
            let checked = wire::view_authenticated(&header, bytes, max_len, key);
            f(&header, fresh_if_keyed(checked, key, &header, since));
        })
    }

    /// [`Inlet::receive`] for a measurement service: `f(header, the scan's
    /// reports or the reason they were refused)` for every message waiting.
    pub fn receive_measurements(
        &self,
        max_len: u64,
        key: Option<&AuthKey>,
        mut f: impl FnMut(&Header, Result<&[wire::MeasurementRecord], DecodeError>),
    ) -> Result<bool, IpcError> {
        let since = self.subscribed_ns;
        self.drain_with(|header, bytes| {
            let checked = wire::view_measurements(&header, bytes, max_len, key);
            f(&header, fresh_if_keyed(checked, key, &header, since));
        })
    }

    /// Every statistics record waiting: `f(header, the record or why it was
    /// refused)`.
    pub fn receive_stats(
        &self,
        key: Option<&AuthKey>,
        mut f: impl FnMut(&Header, Result<crate::wire::NodeStats, DecodeError>),
    ) -> Result<bool, IpcError> {
        let len = crate::wire::NodeStats::LEN;
        self.drain_with(|header, bytes| f(&header, wire::view_stats(&header, bytes, len, key)))
    }

    /// Calls `f(header, payload bytes)` for every message waiting, with the
    /// payload read in place from shared memory; returns whether a notifier
    /// died.
    ///
    /// Samples are taken before the listener's events are drained, so that
    /// a sample is in hand one read of the event socket sooner; a sample
    /// sent between the two is taken by the second pass, so its event can
    /// never be consumed while the sample is left waiting.
    pub fn drain_with(&self, mut f: impl FnMut(Header, &[u8])) -> Result<bool, IpcError> {
        self.drain_raw(|header, bytes| f(header.to_header(), bytes))
    }

    /// [`Inlet::drain_with`] with the header as it lies in shared memory
    /// (what a bridge forwards).
    pub fn drain_raw(&self, mut f: impl FnMut(&MessageHeader, &[u8])) -> Result<bool, IpcError> {
        let mut take = || -> Result<(), IpcError> {
            while let Some(sample) = self.subscriber.receive().map_err(|e| err("receive", e))? {
                f(sample.user_header(), sample.payload());
            }
            Ok(())
        };
        take()?;
        let mut peer_died = false;
        self.listener
            .try_wait(|e| peer_died |= e.id == Event::NotifierDead.id())
            .map_err(|e| err("listener", e))?;
        take()?;
        Ok(peer_died)
    }
}

/// A WaitSet over inlets' listeners, built once and reused: blocks until
/// one is notified or a timeout passes.
pub struct Waiter {
    waitset: WaitSet<Ipc>,
}

impl Waiter {
    pub fn new() -> Result<Self, IpcError> {
        Ok(Self {
            waitset: WaitSetBuilder::new().create::<Ipc>().map_err(|e| err("waitset", e))?,
        })
    }

    /// Attaches the inlets; the guards must live as long as the waiting.
    pub fn attach<'w, 'i>(&'w self, inlets: &[&'i Inlet]) -> Result<Vec<WaitSetGuard<'w, 'i, Ipc>>, IpcError> {
        inlets
            .iter()
            .map(|i| self.waitset.attach_notification(&i.listener))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| err("attach", e))
    }

    /// Waits for a notification or `timeout`; false on a termination request
    /// (iceoryx2's, or the [`termination_flag`]).
    /// Any other signal (SIGCONT after SIGSTOP, for one) only ends the wait
    /// early: the caller's loop recomputes its timeout and waits again, and
    /// the next wait sees a termination request that came meanwhile.
    pub fn wait(&self, timeout: Duration) -> Result<bool, IpcError> {
        if terminated() {
            return Ok(false);
        }
        let result = self
            .waitset
            .wait_and_process_once_with_timeout(|_| CallbackProgression::Stop, timeout)
            .map_err(|e| err("wait", e))?;
        Ok(result != WaitSetRunResult::TerminationRequest && !terminated())
    }
}

/// Sleeps for `d`, returning false on a termination request. Other signals
/// interrupt the underlying sleep (a stopped and continued process gets
/// EINTR); the sleep then resumes for the time that is left.
pub fn sleep(node: &Node<Ipc>, d: Duration) -> bool {
    let end = std::time::Instant::now() + d;
    loop {
        if terminated() {
            return false;
        }
        match node.wait(end.saturating_duration_since(std::time::Instant::now())) {
            Ok(()) => return true,
            Err(NodeWaitFailure::TerminationRequest) => return false,
            Err(NodeWaitFailure::Interrupt) if std::time::Instant::now() >= end => return true,
            Err(NodeWaitFailure::Interrupt) => {}
        }
    }
}
