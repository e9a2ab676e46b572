//! `labelfuse-bridge`: one host's end of the services that cross a host
//! boundary ([`labelfuse_daemon::network::Network::crossings`]), over one
//! Zenoh session. The only crate that touches Zenoh; it uses
//! `labelfuse-daemon` (the services, their checks) and `labelfuse` (types).
//!
//! - **Out**: for a service published on this host and read elsewhere, the
//!   bridge subscribes locally only while Zenoh reports a matching remote
//!   subscriber, and puts each message (header and payload, unchanged) on
//!   the Zenoh key of the same name. A local publisher therefore waits for
//!   (and lingers for) a remote reader exactly as for a local one.
//! - **In**: for a service read on this host and published elsewhere, the
//!   bridge declares its Zenoh subscriber only while a local node
//!   subscribes, checks every message on arrival as a node would (format,
//!   length bound, checksum, and the MAC on an authenticated network), and
//!   publishes it on the local service, then raises the event itself, so a
//!   wake-up never precedes its sample.
//!
//! What no fusion node reads elsewhere (a consensus that crosses only for
//! unpaced sensors following its progress, and every node's statistics,
//! for `status`) is read from the start instead, by a reader that holds no
//! publisher up: missing its last messages costs nothing.
//!
//! Zenoh puts with congestion control Block (nothing is dropped under
//! load) and express (no batching delay). Within a host nothing goes
//! through Zenoh. A dead remote node raises no event here: the fusion
//! nodes' deadlines fuse the scans without it, as for a dead local one.
//! Each bridge holds a liveliness token, so the others log a host that
//! becomes unreachable (once Zenoh's lease runs out) and its return.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, mpsc};
use std::time::{Duration, Instant};

use tracing::{info, warn};
use zenoh::Wait;
use zenoh::qos::CongestionControl;

use labelfuse_daemon::network::HostConfig;
use labelfuse_daemon::network::Network;
use labelfuse_daemon::network::hosts::{Carries, Crossing};
use labelfuse_daemon::node::NodeError;
use labelfuse_daemon::stats::Histogram;
use labelfuse_daemon::transport::{self as ipc, Inlet, MessageHeader, Outlet, PublishError, Waiter};
use labelfuse_daemon::wire::NodeStats;
use labelfuse_daemon::wire::{self, SenderKind};

/// How often the bridge looks at who subscribes, on either side.
const PRESENCE_PERIOD: Duration = Duration::from_millis(20);

/// How long the bridge waits for its Zenoh session to close on the way out.
const CLOSE_TIMEOUT: Duration = Duration::from_secs(2);

/// Messages from other hosts waiting to be checked and published, however
/// hard a peer floods (a full queue drops, counted in
/// [`BridgeReport::dropped`]); a network's own traffic is a few messages
/// per scan, checked in microseconds each.
pub const RECEIVE_QUEUE: usize = 1024;

/// Why the bridge could not run.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    #[error("{0}")]
    Config(String),
    #[error("zenoh: {0}")]
    Zenoh(String),
    #[error(transparent)]
    Host(#[from] labelfuse_daemon::network::HostError),
    #[error(transparent)]
    Node(#[from] NodeError),
    #[error(transparent)]
    Ipc(#[from] ipc::IpcError),
}

fn zerr(context: &str, e: impl std::fmt::Display) -> BridgeError {
    BridgeError::Zenoh(format!("{context}: {e}"))
}

/// What a bridge did, for its exit line.
#[derive(Debug, Default)]
pub struct BridgeReport {
    pub sent: u64,
    pub received: u64,
    /// The largest message received (bytes, header included).
    pub largest: usize,
    pub refused: u64,
    /// Messages from other hosts dropped because the receive queue
    /// ([`RECEIVE_QUEUE`]) was full.
    pub dropped: u64,
    /// One-way latency of the received messages (send on the other host to
    /// published here), p50 and p99 in µs (meaningful when the hosts'
    /// clocks agree).
    pub latency_us: Option<(f64, f64)>,
    /// Send on this host to put on Zenoh, p50 and p99 in µs.
    pub pickup_us: Option<(f64, f64)>,
}

/// The bridge's exit line: what it carried, its largest message, what it
/// refused, and its latencies where it has them.
impl std::fmt::Display for BridgeReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} messages sent, {} received (largest {:.1} KiB), {} refused, {} dropped (queue full)",
            self.sent,
            self.received,
            self.largest as f64 / 1024.0,
            self.refused,
            self.dropped
        )?;
        for (what, q) in [("send to put", self.pickup_us), ("send to arrival", self.latency_us)] {
            if let Some((p50, p99)) = q {
                write!(f, "; {what} p50 {p50:.0} µs, p99 {p99:.0} µs")?;
            }
        }
        Ok(())
    }
}

/// p50 and p99 of a histogram of ns, in µs.
fn p50_p99_us(h: &Histogram) -> Option<(f64, f64)> {
    h.quantile(0.5).zip(h.quantile(0.99)).map(|(a, b)| (a / 1e3, b / 1e3))
}

/// The Zenoh configuration of `host`: its file (if any), then the
/// endpoints, peer mode and scouting of the network file on top, then
/// labelfuse's defaults for what the file does not set ([`DEFAULTS`]).
pub fn zenoh_config(net: &Network, host: &HostConfig) -> Result<zenoh::Config, BridgeError> {
    let (mut config, file) = match &host.zenoh_config {
        Some(p) => {
            let path = net.file.parent().unwrap_or(std::path::Path::new(".")).join(p);
            let bad = |e: &dyn std::fmt::Display| BridgeError::Config(format!("{}: {e}", path.display()));
            // Read once: Zenoh's configuration, and which keys the file sets.
            let text = std::fs::read_to_string(&path).map_err(|e| bad(&e))?;
            let keys: serde_json::Value = json5::from_str(&text).map_err(|e| bad(&e))?;
            (zenoh::Config::from_json5(&text).map_err(|e| bad(&e))?, keys)
        }
        None => (zenoh::Config::default(), serde_json::Value::Null),
    };
    let json = |v: &[String]| serde_json::to_string(v).expect("strings serialise");
    let set = |config: &mut zenoh::Config, key: &str, value: &str| {
        config
            .insert_json5(key, value)
            .map_err(|e| zerr(&format!("config {key}"), e))
    };
    set(&mut config, "mode", "\"peer\"")?;
    set(&mut config, "listen/endpoints", &json(&host.listen))?;
    set(&mut config, "connect/endpoints", &json(&host.connect))?;
    set(
        &mut config,
        "scouting/multicast/enabled",
        if host.multicast_scouting { "true" } else { "false" },
    )?;
    let tls = uses_tls(host);
    for &(key, value, only_tls) in DEFAULTS {
        let given = key.split('/').try_fold(&file, |v, k| v.get(k)).is_some();
        if !given && (tls || !only_tls) {
            set(&mut config, key, value)?;
        }
    }
    Ok(config)
}

/// Whether any of the host's endpoints is a TLS link.
fn uses_tls(host: &HostConfig) -> bool {
    host.listen.iter().chain(&host.connect).any(|e| e.starts_with("tls/"))
}

/// labelfuse's Zenoh settings, each applied unless the host's Zenoh file
/// sets it: (key, value, for TLS links only).
///
/// - A peer that is not up yet is retried, not given up on, every
///   0.25–1 s until it is back.
/// - A lost host is noticed within 2 s (Zenoh's default lease is 10 s).
/// - On a TLS link, a keep-alive every 20 ms of silence: Zenoh 1.10 does not
///   flush its TLS stream after a write, so when the socket is full the end
///   of a message waits in the TLS buffer until the next write, which on a
///   quiet link is the next keep-alive (2.5 s apart by default).
pub const DEFAULTS: &[(&str, &str, bool)] = &[
    ("connect/timeout_ms", "-1", false),
    ("connect/exit_on_failure", "false", false),
    (
        "connect/retry",
        "{ period_init_ms: 250, period_max_ms: 1000, period_increase_factor: 2 }",
        false,
    ),
    ("transport/link/tx/lease", "2000", false),
    ("transport/link/tx/keep_alive", "100", true),
];

/// The crossings this host sends and receives.
fn split(net: &Network, host: &str) -> (Vec<Crossing>, Vec<Crossing>) {
    net.crossings()
        .into_iter()
        .filter(|c| c.from == host || c.to.contains(host))
        .partition(|c| c.from == host)
}

/// Runs host `host`'s bridge until SIGINT/SIGTERM.
pub fn run(net: &Network, host: &str) -> Result<BridgeReport, BridgeError> {
    net.check_host(Some(host))?;
    let cfg = net.config.hosts.iter().find(|h| h.name == host).expect("checked above");
    let (outgoing, incoming) = split(net, host);
    let session = zenoh::open(zenoh_config(net, cfg)?)
        .wait()
        .map_err(|e| zerr("open", e))?;
    info!(
        host,
        out = outgoing.len(),
        r#in = incoming.len(),
        "bridge up: {}",
        outgoing
            .iter()
            .map(|c| format!(
                "{} -> {}",
                c.service,
                c.to.iter().cloned().collect::<Vec<_>>().join(",")
            ))
            .chain(incoming.iter().map(|c| format!("{} <- {}", c.service, c.from)))
            .collect::<Vec<_>>()
            .join("; ")
    );
    if uses_tls(cfg) {
        warn!(
            host,
            "a tls/ endpoint: Zenoh 1.10's TLS link reads and writes its stream from two threads \
             without a lock (eclipse-zenoh/zenoh#2557), so a link can fail and reconnect, losing \
             what was in flight; quic/ takes the same certificates without this fault"
        );
    }
    let _presence = announce(net, host, &session)?;
    let stop = Arc::new(AtomicBool::new(false));
    let out = {
        let (session, stop, net, host) = (session.clone(), stop.clone(), net.clone(), host.to_owned());
        std::thread::Builder::new()
            .name("bridge-out".into())
            .spawn(move || {
                let sent = send_loop(&net, &host, &session, &outgoing, &stop);
                // A send side that failed stops the receive side too.
                stop.store(true, Ordering::Relaxed);
                sent
            })
            .map_err(|e| BridgeError::Config(format!("cannot start a thread: {e}")))?
    };
    let result = receive_loop(net, host, &session, &incoming, &stop);
    stop.store(true, Ordering::Relaxed);
    // The session is closed before the send side is joined, so that a put
    // it is blocked in (congestion control Block, on a link whose peer has
    // gone) ends with it.
    close_within(&session, CLOSE_TIMEOUT);
    let sent = out
        .join()
        .unwrap_or_else(|_| Err(BridgeError::Config("the send thread panicked".into())));
    let mut report = result?;
    let (sent, pickup) = sent?;
    report.sent = sent;
    report.pickup_us = p50_p99_us(&pickup);
    Ok(report)
}

/// Closes the Zenoh session, waiting at most `bound`: with the peer host
/// gone, a close can wait for an answer that never comes (up to Zenoh's
/// own 10 s), past the 5 s a supervisor gives a node to stop before it
/// kills it. The process is about to exit; what is left is dropped then.
fn close_within(session: &zenoh::Session, bound: Duration) {
    let (done, closed) = mpsc::channel();
    let session = session.clone();
    let closing = std::thread::Builder::new().name("bridge-close".into()).spawn(move || {
        let _ = session.close().wait();
        let _ = done.send(());
    });
    if closing.is_ok() && closed.recv_timeout(bound).is_err() {
        warn!(
            seconds = bound.as_secs_f64(),
            "the Zenoh session did not close in time: leaving without"
        );
    }
}

/// Declares this host's liveliness token, `labelfuse/<net>/bridge/<host>`,
/// and logs every other host's bridge as it comes and goes: a partition is
/// reported as it happens (after Zenoh's lease), and so is its end.
fn announce(
    net: &Network,
    host: &str,
    session: &zenoh::Session,
) -> Result<(zenoh::liveliness::LivelinessToken, zenoh::pubsub::Subscriber<()>), BridgeError> {
    let prefix = format!("labelfuse/{}/bridge/", net.config.name);
    let token = session
        .liveliness()
        .declare_token(format!("{prefix}{host}"))
        .wait()
        .map_err(|e| zerr("liveliness token", e))?;
    let seen = std::sync::Mutex::new(std::collections::BTreeSet::<String>::new());
    let me = host.to_owned();
    let watch = session
        .liveliness()
        .declare_subscriber(format!("{prefix}*"))
        .history(true)
        .callback(move |sample| {
            let Some(other) = sample.key_expr().as_str().strip_prefix(&prefix) else {
                return;
            };
            if other == me {
                return;
            }
            let mut seen = seen.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
            match sample.kind() {
                zenoh::sample::SampleKind::Put if seen.insert(other.to_owned()) => {
                    info!(host = other, "host reachable");
                }
                zenoh::sample::SampleKind::Put => warn!(host = other, "host reachable again"),
                zenoh::sample::SampleKind::Delete => warn!(
                    host = other,
                    "host unreachable: what it publishes is fused without, until it is back"
                ),
            }
        })
        .wait()
        .map_err(|e| zerr("liveliness subscriber", e))?;
    Ok((token, watch))
}

/// One outgoing service: its Zenoh publisher, and the local subscriber
/// held while a remote one matches.
struct Out {
    service: String,
    publisher: zenoh::pubsub::Publisher<'static>,
    inlet: Option<Inlet>,
    /// Subscribed locally only while a remote reader matches.
    gated: bool,
}

/// Local messages to Zenoh: waits on the held subscribers' events and puts
/// every waiting message as `header (MessageHeader::to_le_bytes) ‖ payload`.
fn send_loop(
    net: &Network,
    host: &str,
    session: &zenoh::Session,
    crossings: &[Crossing],
    stop: &AtomicBool,
) -> Result<(u64, Histogram), BridgeError> {
    let node = ipc::create_node(&net.config.domain, &format!("bridge-{host}-out"))?;
    // Not a network node (see `node::is_network_node`): it holds no
    // publisher up at exit.
    let progress_node = ipc::create_node(&net.config.domain, &format!("progress-{host}-out"))?;
    let mut outs = crossings
        .iter()
        .map(|c| {
            let publisher = session
                .declare_publisher(c.service.clone())
                .congestion_control(CongestionControl::Block)
                .express(true)
                .wait()
                .map_err(|e| zerr(&format!("publisher {}", c.service), e))?;
            let inlet = (!c.to_fusion)
                .then(|| Inlet::new(&progress_node, &c.service))
                .transpose()?;
            Ok(Out {
                service: c.service.clone(),
                publisher,
                inlet,
                gated: c.to_fusion,
            })
        })
        .collect::<Result<Vec<_>, BridgeError>>()?;
    let waiter = Waiter::new()?;
    let mut message = Vec::new();
    let (mut sent, mut pickup) = (0u64, Histogram::default());
    let mut next_presence = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        if Instant::now() >= next_presence {
            next_presence = Instant::now() + PRESENCE_PERIOD;
            for o in outs.iter_mut().filter(|o| o.gated) {
                let remote = o.publisher.matching_status().wait().is_ok_and(|m| m.matching());
                if remote && o.inlet.is_none() {
                    o.inlet = Some(Inlet::new(&node, &o.service)?);
                    info!(service = o.service, "a remote reader: forwarding");
                } else if !remote && o.inlet.is_some() {
                    o.inlet = None;
                    info!(service = o.service, "no remote reader: stopped forwarding");
                }
            }
        }
        let wait = next_presence.saturating_duration_since(Instant::now());
        let active: Vec<&Inlet> = outs.iter().filter_map(|o| o.inlet.as_ref()).collect();
        let go_on = if active.is_empty() {
            ipc::sleep(&node, wait)
        } else {
            let _guards = waiter.attach(&active)?;
            waiter.wait(wait)?
        };
        if !go_on {
            break;
        }
        for o in &outs {
            let Some(inlet) = &o.inlet else { continue };
            let mut failed = None;
            inlet.drain_raw(|header, payload| {
                message.clear();
                message.extend_from_slice(&header.to_le_bytes());
                message.extend_from_slice(payload);
                match o.publisher.put(message.as_slice()).wait() {
                    Ok(()) => {
                        sent += 1;
                        pickup.record(ipc::unix_ns().saturating_sub(header.sent_ns));
                    }
                    Err(e) => failed = Some(zerr(&format!("put {}", o.service), e)),
                }
            })?;
            // A put cut short by the session closing on the way out is
            // the end, not a failure.
            if let Some(e) = failed {
                return if stop.load(Ordering::Relaxed) {
                    Ok((sent, pickup))
                } else {
                    Err(e)
                };
            }
        }
    }
    Ok((sent, pickup))
}

/// One incoming service: the local publisher, and the Zenoh subscriber
/// declared while a local node subscribes.
struct In {
    service: String,
    outlet: Outlet,
    subscriber: Option<zenoh::pubsub::Subscriber<()>>,
    /// When the Zenoh subscriber was declared (ns since the Unix epoch).
    subscribed_ns: u64,
    /// Subscribed on Zenoh only while a local node subscribes; otherwise
    /// (progress for unpaced sensors, statistics) from the start.
    gated: bool,
    carries: Carries,
}

/// The sending end of the bridge's receive queue, and its count of drops.
type Queue = (
    mpsc::SyncSender<(usize, zenoh::sample::Sample)>,
    std::sync::Arc<std::sync::atomic::AtomicU64>,
);

/// Receives a crossing on Zenoh while a local node reads it (always, for
/// an ungated one), and stops when none does.
fn follow_readers(session: &zenoh::Session, ins: &mut [In], queue: &Queue) -> Result<(), BridgeError> {
    for (i, x) in ins.iter_mut().enumerate() {
        let local = !x.gated || x.outlet.subscribers() > 0;
        if local && x.subscriber.is_none() {
            let (tx, dropped) = (queue.0.clone(), std::sync::Arc::clone(&queue.1));
            let sub = session
                .declare_subscriber(x.service.clone())
                .callback(move |sample| {
                    if let Err(mpsc::TrySendError::Full(_)) = tx.try_send((i, sample)) {
                        dropped.fetch_add(1, Ordering::Relaxed);
                    }
                })
                .wait()
                .map_err(|e| zerr(&format!("subscriber {}", x.service), e))?;
            x.subscriber = Some(sub);
            x.subscribed_ns = ipc::unix_ns();
            info!(service = x.service, "a local reader: receiving");
        } else if !local && let Some(sub) = x.subscriber.take() {
            let _ = sub.undeclare().wait();
            info!(service = x.service, "no local reader: stopped receiving");
        }
    }
    Ok(())
}

/// Zenoh to local messages: every message is checked as a node checks it,
/// then published with its header unchanged.
fn receive_loop(
    net: &Network,
    host: &str,
    session: &zenoh::Session,
    crossings: &[Crossing],
    stop: &AtomicBool,
) -> Result<BridgeReport, BridgeError> {
    let cfg = &net.config;
    let node = ipc::create_node(&cfg.domain, &format!("bridge-{host}-in"))?;
    let sender = format!("bridge-{host}");
    let mut ins = crossings
        .iter()
        .map(|c| {
            let outlet = Outlet::new(
                &node,
                &c.service,
                &cfg.name,
                SenderKind::Fusion,
                &sender,
                cfg.initial_message_bytes(),
                None,
            )?;
            Ok(In {
                service: c.service.clone(),
                outlet,
                subscriber: None,
                subscribed_ns: 0,
                gated: c.to_fusion,
                carries: c.carries,
            })
        })
        .collect::<Result<Vec<_>, BridgeError>>()?;
    // Bounded: a peer that floods cannot grow the bridge; what does not fit
    // is dropped and counted (Zenoh's callback must not block).
    let (tx, rx) = mpsc::sync_channel::<(usize, zenoh::sample::Sample)>(RECEIVE_QUEUE);
    let dropped = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let queue = (tx, std::sync::Arc::clone(&dropped));
    let mut report = BridgeReport::default();
    let mut latency = Histogram::default();
    let mut next_presence = Instant::now();
    loop {
        if Instant::now() >= next_presence {
            next_presence = Instant::now() + PRESENCE_PERIOD;
            follow_readers(session, &mut ins, &queue)?;
        }
        if ipc::terminated() || stop.load(Ordering::Relaxed) {
            break;
        }
        let wait = next_presence.saturating_duration_since(Instant::now());
        let Ok((i, sample)) = rx.recv_timeout(wait) else {
            continue;
        };
        let x = &ins[i];
        match forward(x, net.config.max_message_bytes, net.auth_key.as_ref(), sample.payload()) {
            Ok(sent_ns) => {
                report.received += 1;
                report.largest = report.largest.max(sample.payload().len());
                latency.record(ipc::unix_ns().saturating_sub(sent_ns));
            }
            Err(why) => {
                report.refused += 1;
                if labelfuse_daemon::process::worth_logging(report.refused) {
                    warn!(
                        service = x.service,
                        total = report.refused,
                        "refused a message from another host: {why}"
                    );
                }
            }
        }
    }
    report.dropped = dropped.load(Ordering::Relaxed);
    if report.dropped > 0 {
        warn!(
            dropped = report.dropped,
            "messages from other hosts dropped: the receive queue was full"
        );
    }
    report.latency_us = p50_p99_us(&latency);
    Ok(report)
}

/// Checks one message from Zenoh and publishes it locally; its send time.
/// The header is the first [`MessageHeader::WIRE_LEN`] bytes and the
/// payload the rest, however Zenoh split them into pieces (a large message
/// arrives in fragments): the pieces are copied once, into shared memory.
fn forward(x: &In, max: u64, key: Option<&wire::AuthKey>, bytes: &zenoh::bytes::ZBytes) -> Result<u64, String> {
    // The payload bound of what the service carries; a message over it is
    // refused before any shared memory is loaned.
    let bound = match x.carries {
        Carries::Tracks => max,
        Carries::Statistics => NodeStats::LEN,
    };
    let len = bytes.len().saturating_sub(MessageHeader::WIRE_LEN) as u64;
    if len > bound {
        return Err(wire::DecodeError::TooLong { len, max: bound }.to_string());
    }
    let mut head = [0u8; MessageHeader::WIRE_LEN];
    let mut filled = 0;
    let mut pieces = Vec::new();
    for slice in bytes.slices() {
        let take = (head.len() - filled).min(slice.len());
        head[filled..filled + take].copy_from_slice(&slice[..take]);
        filled += take;
        if take < slice.len() {
            pieces.push(&slice[take..]);
        }
    }
    let header = MessageHeader::from_le_bytes(&head[..filled]).ok_or("shorter than a header")?;
    let h = header.to_header();
    // Zenoh keeps no history either: a keyed message sent before this
    // bridge subscribed is a replay (a rogue peer's captured traffic). Its
    // MAC, checked below, vouches for the send time.
    let fresh = || match (key, x.carries) {
        (Some(_), Carries::Tracks) => ipc::fresh(header.sent_ns, x.subscribed_ns),
        _ => Ok(()),
    };
    let check = |b: &[u8]| match x.carries {
        Carries::Tracks => wire::view_authenticated(&h, b, bound, key)
            .map(|_| ())
            .and_then(|()| fresh()),
        Carries::Statistics => wire::view_stats(&h, b, bound, key).map(|_| ()),
    };
    x.outlet.forward(header, &pieces, check).map_err(|e| match e {
        PublishError::Refused(why) => why.to_string(),
        PublishError::Ipc(e) => e.to_string(),
    })?;
    Ok(header.sent_ns)
}

#[cfg(test)]
mod tests {
    use super::*;
    use labelfuse::numerics::gaussian::{Component, Mixture};
    use labelfuse::types::{Label, Track};
    use labelfuse_daemon::wire::Posterior;
    use nalgebra::{Matrix4, Vector4};

    /// A bridge's incoming service on a fresh domain, and a local reader.
    fn incoming(domain: &str) -> (ipc::IpcNode, In, Inlet) {
        let node = ipc::create_node(domain, "bridge-test").unwrap();
        let service = "labelfuse/t/sensor/1/posterior";
        let outlet = Outlet::new(&node, service, "t", SenderKind::Fusion, "bridge-t", 4096, None).unwrap();
        let inlet = Inlet::new(&node, service).unwrap();
        let x = In {
            service: service.into(),
            outlet,
            subscriber: None,
            subscribed_ns: ipc::unix_ns(),
            gated: true,
            carries: Carries::Tracks,
        };
        (node, x, inlet)
    }

    /// A sensor's message as it crosses: header bytes ‖ payload.
    fn message(domain: &str) -> (MessageHeader, Vec<u8>) {
        message_signed(domain, None)
    }

    fn message_signed(domain: &str, key: Option<wire::AuthKey>) -> (MessageHeader, Vec<u8>) {
        let node = ipc::create_node(domain, "sensor-test").unwrap();
        let service = "labelfuse/t/sensor/9/posterior";
        let out = Outlet::new(&node, service, "t", SenderKind::Sensor, "9", 4096, key).unwrap();
        let inlet = Inlet::new(&node, service).unwrap();
        let tracks: Vec<Track> = (0..3)
            .map(|i| Track {
                label: Label::new(1, i),
                existence: 0.7,
                density: Mixture::new(vec![Component::new(
                    1.0,
                    Vector4::new(f64::from(i), 1.0, 0.5, -0.5),
                    Matrix4::identity() * 2.0,
                )]),
            })
            .collect();
        out.publish(4, 0.4, &Posterior(&tracks), 1 << 20).unwrap();
        let mut got = None;
        inlet
            .drain_raw(|h, p| got = Some((*h, [&h.to_le_bytes()[..], p].concat())))
            .unwrap();
        got.expect("the message")
    }

    fn pieces(bytes: &[u8], cuts: &[usize]) -> zenoh::bytes::ZBytes {
        let mut w = zenoh::bytes::ZBytes::writer();
        let mut at = 0;
        for &c in cuts.iter().chain([&bytes.len()]) {
            w.append(zenoh::bytes::ZBytes::from(bytes[at..c].to_vec()));
            at = c;
        }
        w.finish()
    }

    #[test]
    fn a_message_in_pieces_is_published_whole_and_a_bad_one_not_at_all() {
        let domain = format!("lfbridge{}_", std::process::id());
        let (_node, x, inlet) = incoming(&domain);
        let (header, bytes) = message(&domain);
        let wire = MessageHeader::WIRE_LEN;
        // Cuts inside the header, at its end, and inside the payload.
        for cuts in [
            vec![],
            vec![7, 100],
            vec![wire],
            vec![wire + 1, wire + 40, bytes.len() - 1],
        ] {
            let z = pieces(&bytes, &cuts);
            assert_eq!(z.slices().count(), cuts.len() + 1);
            assert_eq!(forward(&x, 1 << 20, None, &z), Ok(header.sent_ns), "cuts {cuts:?}");
            let mut got = Vec::new();
            inlet
                .drain_raw(|h, p| got.push((h.to_le_bytes().to_vec(), p.to_vec())))
                .unwrap();
            assert_eq!(
                got,
                vec![(bytes[..wire].to_vec(), bytes[wire..].to_vec())],
                "cuts {cuts:?}"
            );
        }
        let payload = (bytes.len() - wire) as u64;
        let refused = [
            (bytes[..wire - 1].to_vec(), payload, "shorter than a header"),
            (bytes.clone(), payload - 1, "exceeds the maximum"),
            ([&bytes[..], &[0]].concat(), payload + 1, "header says"),
        ];
        for (b, max, why) in refused {
            let e = forward(&x, max, None, &pieces(&b, &[3])).unwrap_err();
            assert!(e.to_lowercase().contains(why), "{e:?} lacks {why:?}");
        }
        let mut n = 0;
        inlet.drain_raw(|_, _| n += 1).unwrap();
        assert_eq!(n, 0, "a refused message was published");
    }

    /// On a keyed network a message sent before the bridge subscribed is a
    /// replay (Zenoh keeps no history): refused. One sent within the clock
    /// skew of it, or on an unkeyed network, is forwarded.
    #[test]
    fn a_keyed_message_sent_before_the_bridge_subscribed_is_refused_as_a_replay() {
        let domain = format!("lfbridgefresh{}_", std::process::id());
        let key = [5u8; 32];
        let (_node, mut x, inlet) = incoming(&domain);
        let (header, bytes) = message_signed(&domain, Some(key));
        let z = pieces(&bytes, &[]);
        x.subscribed_ns = header.sent_ns + 5_000_000_000;
        let e = forward(&x, 1 << 20, Some(&key), &z).unwrap_err();
        assert!(e.contains("replayed"), "{e}");
        assert_eq!(
            forward(&x, 1 << 20, None, &z),
            Ok(header.sent_ns),
            "unkeyed: not checked"
        );
        x.subscribed_ns = header.sent_ns + 500_000_000;
        assert_eq!(
            forward(&x, 1 << 20, Some(&key), &z),
            Ok(header.sent_ns),
            "within the skew"
        );
        let mut n = 0;
        inlet.drain_raw(|_, _| n += 1).unwrap();
        assert_eq!(n, 2);
    }
}
