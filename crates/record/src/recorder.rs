//! Recording a running network: subscribe to every service it has (each
//! sensor's posterior, statistics and, when fed, measurements; each fusion
//! node's consensus, lagged consensus and statistics), copy every message
//! out of shared memory as it comes, and write it to the MCAP file on a
//! second thread, with a Foxglove scene beside each consensus.
//!
//! The recorder is a reader, never a member: no node waits for it to
//! subscribe ([`labelfuse_daemon::node::is_outside_reader`]) and a node
//! that is done stays at most a fraction of a second for it
//! (`node::linger`). If it falls behind, its own subscriber buffers
//! overflow: iceoryx2 then drops the recorder's oldest samples, never
//! blocks a publisher, and the gap shows in the senders' sequence numbers,
//! which the recorder counts as missed messages.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use labelfuse_daemon::network::Network;
use labelfuse_daemon::node::recorder_node_name;
use labelfuse_daemon::producer::fed_sensors;
use labelfuse_daemon::transport::{self as ipc, IpcError, MessageHeader};
use labelfuse_daemon::wire;

use crate::mcap_file::{RecordingError, RecordingWriter};
use crate::message::{self, Kind};
use crate::scene::{self, Geometry};

/// One service the recorder reads, and where it writes it.
#[derive(Clone, Debug, PartialEq)]
pub struct Stream {
    pub service: String,
    /// Subscribers the network's own nodes need on it: the recorder never
    /// takes the last of a service's slots from them.
    pub members: usize,
    /// `/` + the service.
    pub topic: String,
    pub kind: Kind,
    /// The topic of the Foxglove scene drawn from it (a fusion node's live
    /// consensus).
    pub scene_topic: Option<String>,
}

/// The topic of a service: its name with a leading `/`, as ROS and
/// Foxglove write topics.
pub fn topic_of(service: &str) -> String {
    format!("/{service}")
}

/// The topic of the Foxglove scene drawn from a fusion node's consensus
/// service: its topic plus `/scene` (in a recording and over `view
/// --foxglove` alike).
pub fn scene_topic(consensus_service: &str) -> String {
    format!("{}/scene", topic_of(consensus_service))
}

/// Every service of `net`, in a fixed order: sensors by id (posterior,
/// measurements if fed, statistics), then fusion nodes in file order
/// (consensus, lagged consensus if the scenario lags, statistics).
pub fn streams(net: &Network) -> Vec<Stream> {
    let name = &net.config.name;
    let fed = fed_sensors(net);
    let plain = |service: String, kind, members| Stream {
        topic: topic_of(&service),
        service,
        members,
        kind,
        scene_topic: None,
    };
    let mut out = Vec::new();
    for s in &net.config.sensors {
        let id = s.id.to_string();
        out.push(plain(
            ipc::sensor_service(name, s.id),
            Kind::Tracks,
            net.listeners_of_sensor(s.id),
        ));
        if fed.contains(&s.id) {
            out.push(plain(ipc::measurement_service(name, s.id), Kind::Measurements, 1));
        }
        out.push(plain(ipc::stats_service(name, "sensor", &id), Kind::Stats, 0));
    }
    for o in net.outputs() {
        out.push(Stream {
            scene_topic: Some(scene_topic(&o.service)),
            ..plain(o.service, Kind::Tracks, o.members)
        });
        // A consensus node's statistics are its sensor's.
        if !o.fusion_node {
            continue;
        }
        if net.scenario.estimate.lag > 0 {
            out.push(plain(ipc::fusion_lag_service(name, &o.id), Kind::Tracks, 0));
        }
        out.push(plain(ipc::stats_service(name, "fusion", &o.id), Kind::Stats, 0));
    }
    out
}

/// What was recorded on one topic.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct TopicCount {
    pub messages: u64,
    /// Recorded, but failing a receiver's checks.
    pub refused: u64,
    /// Sent but never read: gaps in a sender's sequence numbers within one
    /// incarnation, after the first message the recorder read of it.
    pub missed: u64,
    /// Read, but not written: the writer was [`BACKLOG`] messages behind.
    pub behind: u64,
}

/// How a recording went.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Summary {
    /// Per topic, scenes included.
    pub topics: BTreeMap<String, TopicCount>,
    /// Payload bytes read from shared memory.
    pub bytes_read: u64,
    /// Messages waiting for the writer, at most, over the run.
    pub max_backlog: u64,
    pub wall_s: f64,
    /// Why it stopped: `signal`, `network ended` or `stopped`.
    pub ended: &'static str,
    /// Services not recorded, each with the reason.
    pub unrecorded: Vec<(String, String)>,
}

impl Summary {
    pub fn messages(&self) -> u64 {
        self.topics.values().map(|t| t.messages).sum()
    }
    pub fn missed(&self) -> u64 {
        self.topics.values().map(|t| t.missed).sum()
    }
    pub fn behind(&self) -> u64 {
        self.topics.values().map(|t| t.behind).sum()
    }
    pub fn refused(&self) -> u64 {
        self.topics.values().map(|t| t.refused).sum()
    }
}

/// A failure of the recorder.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error(transparent)]
    Recording(#[from] RecordingError),
    #[error("the recorder's writer thread stopped: {0}")]
    Writer(String),
}

/// When [`record`] stops by itself.
#[derive(Clone, Copy, Debug)]
pub struct Stopping {
    /// Once it has read a message and then no service has had a
    /// publisher for this long: the network has ended.
    pub after_network: Option<Duration>,
}

/// Progress, about once a second.
#[derive(Clone, Copy, Debug)]
pub struct Progress {
    pub messages: u64,
    pub bytes_read: u64,
    pub publishers: usize,
    pub elapsed: Duration,
}

/// How often the recorder takes what has come. Waking at every message
/// put its work beside the fusion node's on the fusion's critical path
/// (scenario 2 at 10 Hz on two cores: consensus latency p50 178 → 285 µs);
/// polling takes them in batches between scans. The subscriber buffers
/// hold 256 messages per service, so that even 16 sensors at 10 Hz leave
/// room to spare.
const POLL: Duration = Duration::from_millis(20);

/// Messages read but not yet written, at most: past this the writer is too
/// slow for the network (16 sensors of 1000 tracks at 10 Hz is 160
/// messages of 420 kB a second), and what it cannot take is counted, not
/// held in memory without bound.
pub const BACKLOG: usize = 512;

/// What the reader took.
#[derive(Default)]
struct ReadCounts {
    messages: u64,
    bytes: u64,
    /// Per stream, messages the writer had no room for.
    behind: Vec<u64>,
}

/// A message copied out of shared memory, for the writer.
struct Taken {
    stream: usize,
    header: MessageHeader,
    payload: Vec<u8>,
    log_ns: u64,
}

/// Records `net` into `out` until a signal, `stop`, or (with
/// `stopping.after_network`) the network's end; `ready()` is called once
/// every service is subscribed. Returns what was recorded.
pub fn record(
    net: &Network,
    out: &Path,
    stop: &AtomicBool,
    stopping: Stopping,
    ready: impl FnOnce(),
    mut progress: impl FnMut(&Progress),
) -> Result<Summary, RecordError> {
    let streams = streams(net);
    let (writer, channels) = open_file(net, out, &streams)?;
    let node = ipc::create_node(&net.config.domain, &recorder_node_name(std::process::id()))?;
    let (inlets, unrecorded) = subscribe(&node, &streams);

    let (tx, rx) = mpsc::sync_channel::<Taken>(BACKLOG);
    let backlog = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let writing = {
        let (streams, net, backlog) = (streams.clone(), net.clone(), backlog.clone());
        std::thread::Builder::new()
            .name("record-writer".into())
            .spawn(move || write_loop(writer, &streams, &channels, &net, rx, &backlog))
            .map_err(|e| RecordError::Writer(e.to_string()))?
    };
    ready();

    let start = Instant::now();
    let mut reader = Reader {
        read: ReadCounts {
            behind: vec![0; streams.len()],
            ..ReadCounts::default()
        },
        inlets,
        tx,
        backlog,
    };
    let mut max_backlog = 0u64;
    let mut last_progress = Instant::now();
    let mut quiet_since: Option<Instant> = None;
    let ended = loop {
        // Polled, not woken by each message: the recorder's work never
        // lands at the instant a fusion node fuses (see POLL).
        if !ipc::sleep(&node, POLL) {
            break "signal";
        }
        if stop.load(Ordering::Relaxed) {
            break "stopped";
        }
        reader.take_all()?;
        max_backlog = max_backlog.max(reader.backlog.load(Ordering::Relaxed));
        if let Some(after) = stopping.after_network {
            if reader.read.messages > 0 && reader.publishers() == 0 {
                if quiet_since.get_or_insert_with(Instant::now).elapsed() >= after {
                    break "network ended";
                }
            } else {
                quiet_since = None;
            }
        }
        if last_progress.elapsed() >= Duration::from_secs(1) {
            last_progress = Instant::now();
            progress(&Progress {
                messages: reader.read.messages,
                bytes_read: reader.read.bytes,
                publishers: reader.publishers(),
                elapsed: start.elapsed(),
            });
        }
    };
    // What came between the last wait and the end.
    reader.take_all()?;
    let Reader { read, tx, .. } = reader;
    drop(tx);
    let mut summary = writing
        .join()
        .map_err(|_| RecordError::Writer("it panicked".into()))??;
    summary.bytes_read = read.bytes;
    for (s, behind) in streams.iter().zip(&read.behind) {
        summary.topics.entry(s.topic.clone()).or_default().behind += behind;
    }
    summary.max_backlog = max_backlog;
    summary.wall_s = start.elapsed().as_secs_f64();
    summary.ended = ended;
    summary.unrecorded = unrecorded;
    Ok(summary)
}

/// The reading side: the inlets, and the queue to the writer.
struct Reader {
    inlets: Vec<Option<ipc::Inlet>>,
    tx: mpsc::SyncSender<Taken>,
    backlog: std::sync::Arc<std::sync::atomic::AtomicU64>,
    read: ReadCounts,
}

impl Reader {
    /// Copies every waiting message out of shared memory for the writer;
    /// one it has no room for is counted as behind.
    fn take_all(&mut self) -> Result<(), RecordError> {
        let Self {
            inlets,
            tx,
            backlog,
            read,
        } = self;
        for (i, inlet) in inlets.iter().enumerate() {
            let Some(inlet) = inlet else { continue };
            inlet.drain_raw(|header, payload| {
                read.messages += 1;
                read.bytes += payload.len() as u64;
                let taken = Taken {
                    stream: i,
                    header: *header,
                    payload: payload.to_vec(),
                    log_ns: ipc::unix_ns(),
                };
                match tx.try_send(taken) {
                    Ok(()) => {
                        backlog.fetch_add(1, Ordering::Relaxed);
                    }
                    Err(mpsc::TrySendError::Full(_)) => read.behind[i] += 1,
                    // The writer has stopped: its error is reported when
                    // it is joined.
                    Err(mpsc::TrySendError::Disconnected(_)) => {}
                }
            })?;
        }
        Ok(())
    }

    /// Publishers on the services read: 0 once the network has ended.
    fn publishers(&self) -> usize {
        self.inlets.iter().flatten().map(ipc::Inlet::publishers).sum()
    }
}

/// An inlet for every stream that can have one: none where the network's
/// own readers need every subscriber slot of the service (an unpaced
/// network's fusion node followed by 16 sensors), or where subscribing
/// fails (every slot taken already); those are listed with the reason.
fn subscribe(node: &ipc::IpcNode, streams: &[Stream]) -> (Vec<Option<ipc::Inlet>>, Vec<(String, String)>) {
    let mut unrecorded = Vec::new();
    let inlets = streams
        .iter()
        .map(|s| {
            if s.members >= ipc::MAX_SUBSCRIBERS {
                unrecorded.push((
                    s.service.clone(),
                    format!(
                        "the network's own {} readers need all of its {} subscriber slots",
                        s.members,
                        ipc::MAX_SUBSCRIBERS
                    ),
                ));
                return None;
            }
            ipc::Inlet::new(node, &s.service)
                .map_err(|e| unrecorded.push((s.service.clone(), format!("{e}: {}", e.cause))))
                .ok()
        })
        .collect();
    (inlets, unrecorded)
}

/// A stream's channel, and its scene's.
type Channels = (u16, Option<u16>);

/// The file, with a channel for every stream (and its scene), so that a
/// service that stayed silent still shows as a channel with no messages.
fn open_file(net: &Network, out: &Path, streams: &[Stream]) -> Result<(RecordingWriter, Vec<Channels>), RecordError> {
    let network_toml = std::fs::read(&net.file).unwrap_or_default();
    let mut writer = RecordingWriter::create(out, metadata(net), &network_toml)?;
    let mut channels = Vec::with_capacity(streams.len());
    for s in streams {
        let scene = match &s.scene_topic {
            Some(t) => Some(writer.channel(t, scene::SCHEMA)?),
            None => None,
        };
        channels.push((writer.channel(&s.topic, s.kind.schema())?, scene));
    }
    Ok((writer, channels))
}

fn metadata(net: &Network) -> BTreeMap<String, String> {
    let cfg = &net.config;
    let ids = |v: Vec<String>| v.join(",");
    BTreeMap::from([
        ("network".to_string(), cfg.name.clone()),
        ("domain".to_string(), cfg.domain.clone()),
        ("network_file".to_string(), net.file.display().to_string()),
        (
            "sensors".to_string(),
            ids(cfg.sensors.iter().map(|s| s.id.to_string()).collect()),
        ),
        (
            "fusion".to_string(),
            ids(cfg.fusion.iter().map(|f| f.id.clone()).collect()),
        ),
        ("format_version".to_string(), wire::FORMAT_VERSION.to_string()),
        ("started_unix_ns".to_string(), ipc::unix_ns().to_string()),
    ])
}

/// The writer's side: every message to JSON on its channel, a scene beside
/// each consensus, and the counts.
fn write_loop(
    mut writer: RecordingWriter,
    streams: &[Stream],
    channels: &[Channels],
    net: &Network,
    rx: mpsc::Receiver<Taken>,
    backlog: &std::sync::atomic::AtomicU64,
) -> Result<Summary, RecordError> {
    let geometry = Geometry::of_scenario(&net.scenario);
    let (max_len, key) = (net.config.max_message_bytes, net.auth_key.as_ref());
    let mut summary = Summary::default();
    for s in streams {
        summary.topics.insert(s.topic.clone(), TopicCount::default());
        if let Some(t) = &s.scene_topic {
            summary.topics.insert(t.clone(), TopicCount::default());
        }
    }
    // The last sequence number read of each sender incarnation, per stream.
    let mut last_seq: HashMap<(usize, u64), u64> = HashMap::new();
    for m in rx {
        backlog.fetch_sub(1, Ordering::Relaxed);
        let stream = &streams[m.stream];
        let (channel, scene_channel) = channels[m.stream];
        let encoded = message::to_json(stream.kind, &stream.service, &m.header, &m.payload, max_len, key);
        writer.write(channel, m.log_ns, m.header.sent_ns, &encoded.json)?;
        let count = summary.topics.entry(stream.topic.clone()).or_default();
        count.messages += 1;
        count.refused += u64::from(encoded.refused);
        if let Some(prev) = last_seq.insert((m.stream, m.header.nonce), m.header.sequence) {
            count.missed += m.header.sequence.saturating_sub(prev + 1);
        }
        if let (Some(channel), Some(topic), Some(p)) = (scene_channel, &stream.scene_topic, &encoded.payload) {
            let update = scene::scene_update(&geometry, m.header.sent_ns, &p.tracks);
            writer.write(channel, m.log_ns, m.header.sent_ns, &update)?;
            summary.topics.entry(topic.clone()).or_default().messages += 1;
        }
    }
    writer.finish()?;
    Ok(summary)
}
