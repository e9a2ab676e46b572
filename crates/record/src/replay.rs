//! Publishing a recording into a running network again: the recorded
//! sensor posteriors to its fusion nodes (or the recorded measurements to
//! its fed sensor nodes), each message's payload unchanged and its header
//! as recorded but for the send time (now) and, on an authenticated
//! network, the MAC over it; paced as it was recorded. A fusion node given
//! the recorded posteriors publishes the recorded consensus, byte for byte.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use labelfuse_daemon::network::Network;
use labelfuse_daemon::node::{linger, network_subscribers, wait_for_subscribers};
use labelfuse_daemon::transport::{self as ipc, IpcError, Outlet, PublishError};
use labelfuse_daemon::wire::{self, Name, SenderKind};

use crate::mcap_file::Recording;
use crate::message::{self, Kind, ParseError};
use crate::recorder::topic_of;

/// What is replayed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Feed {
    /// Every sensor's posterior, to the fusion nodes.
    Posteriors,
    /// The producers' measurements, to the sensor nodes fed by their service.
    Measurements,
}

/// One message to send again.
#[derive(Clone, Debug)]
pub struct Planned {
    /// Into the outlet of this service.
    pub service: String,
    pub message: message::WireMessage,
    /// When it was recorded (ns since the Unix epoch).
    pub log_time: u64,
}

/// Why a recording cannot be replayed into a network.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error("message {index} on {topic}: {cause}")]
    Message {
        index: usize,
        topic: String,
        #[source]
        cause: ParseError,
    },
    #[error("the recording has no {what} of network `{network}` (topics {expected}); it holds {found}")]
    Nothing {
        what: &'static str,
        network: String,
        expected: String,
        found: String,
    },
    #[error("nobody subscribed to {services} within {seconds} s: start the network's {who} first")]
    NoSubscriber {
        services: String,
        seconds: u64,
        who: &'static str,
    },
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error("{service}: scan {scan} not published: {cause}")]
    Publish {
        service: String,
        scan: u32,
        #[source]
        cause: PublishError,
    },
}

/// The services `feed` replays into, each with its recorded topic and the
/// kind of sender that publishes it.
fn services(net: &Network, feed: Feed) -> Vec<(String, SenderKind)> {
    let name = &net.config.name;
    match feed {
        Feed::Posteriors => net
            .config
            .sensors
            .iter()
            .map(|s| (ipc::sensor_service(name, s.id), SenderKind::Sensor))
            .collect(),
        Feed::Measurements => labelfuse_daemon::producer::fed_sensors(net)
            .into_iter()
            .map(|id| (ipc::measurement_service(name, id), SenderKind::Producer))
            .collect(),
    }
}

/// The messages of `rec` to send into `net`, in the order they were
/// recorded: those on the topics of `feed`'s services.
pub fn plan(net: &Network, rec: &Recording, feed: Feed) -> Result<Vec<Planned>, ReplayError> {
    let by_topic: BTreeMap<String, String> = services(net, feed)
        .into_iter()
        .map(|(service, _)| (topic_of(&service), service))
        .collect();
    let mut out = Vec::new();
    for (index, m) in rec.messages.iter().enumerate() {
        let Some(service) = by_topic.get(&m.topic) else {
            continue;
        };
        if Kind::of_schema(&m.schema).is_none() {
            continue;
        }
        let message = message::parse(&m.data).map_err(|cause| ReplayError::Message {
            index,
            topic: m.topic.clone(),
            cause,
        })?;
        out.push(Planned {
            service: service.clone(),
            message,
            log_time: m.log_time,
        });
    }
    if out.is_empty() {
        let mut found: Vec<&str> = rec.messages.iter().map(|m| m.topic.as_str()).collect();
        found.dedup();
        found.sort_unstable();
        found.dedup();
        return Err(ReplayError::Nothing {
            what: match feed {
                Feed::Posteriors => "sensor posteriors",
                Feed::Measurements => "measurements",
            },
            network: net.config.name.clone(),
            expected: by_topic.keys().cloned().collect::<Vec<_>>().join(", "),
            found: if found.is_empty() {
                "no messages".into()
            } else {
                found.join(", ")
            },
        });
    }
    Ok(out)
}

/// How a replay went.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Replayed {
    pub messages: u64,
    pub interrupted: bool,
}

/// Sends `plan` into `net`: waits (at most `connect`) for the network's
/// readers of every service to subscribe, then sends each message at its
/// recorded time offset divided by `speed`, and stays until the readers
/// have gone (at most 10 s) so that the last messages are read.
pub fn replay(
    net: &Network,
    plan: &[Planned],
    feed: Feed,
    speed: f64,
    connect: Duration,
    stop: &AtomicBool,
    mut progress: impl FnMut(u64),
) -> Result<Replayed, ReplayError> {
    let cfg = &net.config;
    let node = ipc::create_node(&cfg.domain, &format!("replay-{}", std::process::id()))?;
    ipc::cleanup_dead_nodes(&node);
    let outlets = open_outlets(net, &node, plan, feed)?;
    let stand_ins = stand_ins(net, &node, &outlets, feed)?;
    if !wait_for_readers(&node, &outlets, feed, connect)? {
        return Ok(Replayed {
            messages: 0,
            interrupted: true,
        });
    }
    let start = Instant::now();
    let t0 = plan.first().map_or(0, |p| p.log_time);
    let network = Name::from(cfg.name.as_str()).to_bytes();
    let mut sent = 0u64;
    for p in plan {
        let offset = Duration::from_nanos(p.log_time.saturating_sub(t0)).div_f64(speed);
        let wait = (start + offset).saturating_duration_since(Instant::now());
        if stop.load(Ordering::Relaxed) || !ipc::sleep(&node, wait) {
            return Ok(Replayed {
                messages: sent,
                interrupted: true,
            });
        }
        let (outlet, _) = &outlets[&p.service];
        let mut header = p.message.header;
        header.network = network;
        header.sent_ns = ipc::unix_ns();
        if let Some(key) = &net.auth_key {
            header.mac = wire::mac(key, &header.to_header(), &p.message.payload);
        }
        outlet
            .publish_raw(header, &p.message.payload)
            .map_err(|cause| ReplayError::Publish {
                service: p.service.clone(),
                scan: header.scan,
                cause,
            })?;
        sent += 1;
        progress(sent);
    }
    let deadline = Instant::now() + Duration::from_secs(10);
    for (outlet, _) in outlets.values() {
        linger(&node, outlet, deadline.saturating_duration_since(Instant::now()));
    }
    // Only now: a fusion node still waiting for its followers when the
    // last message went must find them, or it would start after this
    // process, and the messages in its memory, had gone. (They do not hold
    // the fusion node up as it ends: it lingers for network nodes only.)
    drop(stand_ins);
    Ok(Replayed {
        messages: sent,
        interrupted: false,
    })
}

/// A publisher for every service of `feed` that `plan` sends on, under the
/// recorded sender's name, with the number of the network's readers it
/// waits for.
fn open_outlets(
    net: &Network,
    node: &ipc::IpcNode,
    plan: &[Planned],
    feed: Feed,
) -> Result<BTreeMap<String, (Outlet, usize)>, ReplayError> {
    let cfg = &net.config;
    let mut outlets = BTreeMap::new();
    for (service, kind) in services(net, feed) {
        let Some(first) = plan.iter().find(|p| p.service == service) else {
            continue;
        };
        let sender = first.message.header.to_header().sender;
        let expected = match feed {
            Feed::Posteriors => sender.as_str().parse().map_or(1, |id| net.listeners_of_sensor(id)),
            Feed::Measurements => 1,
        };
        let outlet = Outlet::new(
            node,
            &service,
            &cfg.name,
            kind,
            sender.as_str(),
            cfg.initial_message_bytes(),
            net.auth_key,
        )?;
        outlets.insert(service, (outlet, expected.max(1)));
    }
    Ok(outlets)
}

/// On an unpaced network the sensors follow their fusion nodes' progress,
/// and a fusion node waits for them to subscribe to its consensus before
/// it starts: the replay stands in for the sensors it replays.
fn stand_ins(
    net: &Network,
    node: &ipc::IpcNode,
    outlets: &BTreeMap<String, (Outlet, usize)>,
    feed: Feed,
) -> Result<Vec<ipc::Inlet>, ReplayError> {
    let cfg = &net.config;
    let mut inlets = Vec::new();
    if feed != Feed::Posteriors {
        return Ok(inlets);
    }
    for s in cfg.sensors.iter().filter(|s| cfg.follows_progress(s)) {
        if outlets.contains_key(&ipc::sensor_service(&cfg.name, s.id)) {
            for f in cfg.downstream_of_sensor(s.id) {
                inlets.push(ipc::Inlet::new(node, &ipc::fusion_service(&cfg.name, &f.id))?);
            }
        }
    }
    Ok(inlets)
}

/// Waits for every outlet's readers; Ok(false) on a termination request,
/// an error naming the services still without them after `connect`.
fn wait_for_readers(
    node: &ipc::IpcNode,
    outlets: &BTreeMap<String, (Outlet, usize)>,
    feed: Feed,
    connect: Duration,
) -> Result<bool, ReplayError> {
    let deadline = Instant::now() + connect;
    for (outlet, expected) in outlets.values() {
        if !wait_for_subscribers(
            node,
            outlet,
            *expected,
            deadline.saturating_duration_since(Instant::now()),
        ) {
            return Ok(false);
        }
    }
    let missing: Vec<&str> = outlets
        .iter()
        .filter(|(_, (o, n))| network_subscribers(node, o) < *n)
        .map(|(s, _)| s.as_str())
        .collect();
    if missing.is_empty() {
        return Ok(true);
    }
    Err(ReplayError::NoSubscriber {
        services: missing.join(", "),
        seconds: connect.as_secs(),
        who: match feed {
            Feed::Posteriors => "fusion nodes (fusion-node --config … --id …)",
            Feed::Measurements => "sensor nodes (launch)",
        },
    })
}
