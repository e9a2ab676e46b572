//! A running network as events: a thread subscribes to every fusion node's
//! consensus, every sensor's posterior and every node's statistics, and
//! hands frames and node health to a [`Hub`], which keeps each source's
//! last [`HISTORY_SCANS`] frames and the latest health (for a page that
//! connects late, to scrub back) and passes them on to every connected
//! page.
//!
//! The viewer's iceoryx2 node is not one of the network's (see
//! [`labelfuse_daemon::node::is_network_node`]), so the nodes never wait for
//! it to leave. When it is slow, its subscriber buffers fill and the
//! publishers overwrite the oldest samples: a viewer can never hold up a
//! network.

use std::collections::{BTreeMap, VecDeque};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use tokio::sync::broadcast;
use tracing::warn;

use labelfuse::types::extract_estimates;
use labelfuse_daemon::NodeError;
use labelfuse_daemon::network::{MeasurementSource, Network};
use labelfuse_daemon::sensor_node::sensor_reports;
use labelfuse_daemon::status::Watcher;
use labelfuse_daemon::transport::{self as ipc, Inlet, Waiter};
use labelfuse_record::scene::{Geometry, scene_update};

use crate::scene::{DrawnTrack, Frame, NodeHealth, Scene, SceneReports};

/// How often node health is looked at: a node killed is shown dead within
/// this plus the page's drawing.
pub const HEALTH_PERIOD: Duration = Duration::from_millis(200);
/// Health is sent at least this often even when nothing changed, so that
/// the rates and counters on the page move.
const HEALTH_REFRESH: Duration = Duration::from_secs(1);
/// Events a page may fall behind by before it misses some (it is then told
/// how many, and catches up from the next ones).
const PAGE_BACKLOG: usize = 1024;

/// An event for the page: its SSE event name and JSON data.
#[derive(Debug)]
pub struct Event {
    pub kind: &'static str,
    pub json: String,
}

impl Event {
    fn new(kind: &'static str, value: &impl serde::Serialize) -> Arc<Self> {
        // The values hold only finite numbers and strings: serialising them
        // cannot fail.
        let json = serde_json::to_string(value).unwrap_or_else(|_| "null".into());
        Arc::new(Self { kind, json })
    }
}

/// Scenes a Foxglove client may fall behind by before it skips some.
const SCENE_BACKLOG: usize = 256;

/// One Foxglove scene to pass on (`view --foxglove`): its channel, when
/// the view read it, the JSON.
#[derive(Debug)]
pub struct SceneMessage {
    pub channel: u32,
    pub log_ns: u64,
    pub json: Vec<u8>,
}

/// The latest scene of every channel, and the channel to every client.
pub struct SceneHub {
    latest: Mutex<BTreeMap<u32, Arc<SceneMessage>>>,
    tx: broadcast::Sender<Arc<SceneMessage>>,
}

impl Default for SceneHub {
    fn default() -> Self {
        Self {
            latest: Mutex::default(),
            tx: broadcast::channel(SCENE_BACKLOG).0,
        }
    }
}

impl SceneHub {
    /// A receiver of every later scene.
    pub fn receiver(&self) -> broadcast::Receiver<Arc<SceneMessage>> {
        self.tx.subscribe()
    }

    pub fn send(&self, m: SceneMessage) {
        let m = Arc::new(m);
        let mut latest = self.latest.lock().unwrap_or_else(|e| e.into_inner());
        latest.insert(m.channel, Arc::clone(&m));
        let _ = self.tx.send(m);
    }

    /// The latest scene of `channel`, for a client that subscribes late.
    pub fn latest(&self, channel: u32) -> Option<Arc<SceneMessage>> {
        let latest = self.latest.lock().unwrap_or_else(|e| e.into_inner());
        latest.get(&channel).cloned()
    }
}

/// Scans of each source a live view keeps, so that a page opened late can
/// scrub back (and then follow again).
pub const HISTORY_SCANS: usize = 600;
/// Bytes of frames kept over every source: past it, the oldest frames of
/// the source just added to go first (1000-track frames of 17 sources
/// keep about 100 scans).
pub const HISTORY_BYTES: usize = 256 << 20;

#[derive(Default)]
struct Latest {
    /// Each source's last frames with their scans, oldest first.
    frames: BTreeMap<String, VecDeque<(u32, Arc<Event>)>>,
    /// The JSON bytes of every frame in `frames`.
    bytes: usize,
    health: Option<Arc<Event>>,
}

/// The frames of every source over the last [`HISTORY_SCANS`] scans (within
/// [`HISTORY_BYTES`]) and the latest health, and the channel to every
/// connected page.
pub struct Hub {
    latest: Mutex<Latest>,
    tx: broadcast::Sender<Arc<Event>>,
    /// With `--foxglove`: where each consensus's Foxglove scene goes.
    scenes: Option<Arc<SceneHub>>,
    /// Bytes of frames kept at most ([`HISTORY_BYTES`]).
    budget: usize,
}

impl Default for Hub {
    fn default() -> Self {
        Self {
            latest: Mutex::default(),
            tx: broadcast::channel(PAGE_BACKLOG).0,
            scenes: None,
            budget: HISTORY_BYTES,
        }
    }
}

impl Hub {
    /// A hub that also passes each consensus on as a Foxglove scene.
    pub fn with_scenes(scenes: Arc<SceneHub>) -> Self {
        Self {
            scenes: Some(scenes),
            ..Self::default()
        }
    }

    /// A hub keeping at most `bytes` of frames (and always each source's
    /// latest).
    pub fn with_history_bytes(bytes: usize) -> Self {
        Self {
            budget: bytes,
            ..Self::default()
        }
    }

    /// Passes a frame on (its non-finite tracks dropped, and counted in the
    /// return value) and keeps it. A scan not after the source's last
    /// means the network was started again: the frames kept of its earlier
    /// run go (its labels are other targets even where they read the same).
    pub fn frame(&self, frame: Frame) -> usize {
        let (frame, dropped) = frame.finite_only();
        let event = Event::new("frame", &frame);
        let mut latest = self.latest.lock().unwrap_or_else(|e| e.into_inner());
        let Latest { frames, bytes, .. } = &mut *latest;
        let kept = frames.entry(frame.source).or_default();
        let size = |(_, e): &(u32, Arc<Event>)| e.json.len();
        if kept.back().is_some_and(|&(last, _)| last >= frame.scan) {
            *bytes -= kept.iter().map(size).sum::<usize>();
            kept.clear();
        }
        let new = (frame.scan, Arc::clone(&event));
        *bytes += size(&new);
        kept.push_back(new);
        while kept.len() > HISTORY_SCANS || (*bytes > self.budget && kept.len() > 1) {
            if let Some(old) = kept.pop_front() {
                *bytes -= size(&old);
            }
        }
        let _ = self.tx.send(event);
        dropped
    }

    pub fn health(&self, nodes: &[NodeHealth]) {
        let event = Event::new("health", &nodes);
        let mut latest = self.latest.lock().unwrap_or_else(|e| e.into_inner());
        latest.health = Some(Arc::clone(&event));
        let _ = self.tx.send(event);
    }

    /// The frames kept (each source's in scan order) and the latest
    /// health, then a receiver of every later event: taken under the lock
    /// the senders hold, so that no event is missed or repeated.
    pub fn subscribe(&self) -> (Vec<Arc<Event>>, broadcast::Receiver<Arc<Event>>) {
        let latest = self.latest.lock().unwrap_or_else(|e| e.into_inner());
        let rx = self.tx.subscribe();
        let mut now: Vec<_> = latest.frames.values().flatten().map(|(_, e)| Arc::clone(e)).collect();
        now.extend(latest.health.clone());
        (now, rx)
    }
}

/// The scene of a running network: its scenario's region, sensors and
/// truth over the scans it runs, and its fusion nodes, those no other one
/// takes as input (the top of a chain) first.
pub fn scene(net: &Network) -> Scene {
    let cfg = &net.config;
    let mut sources: Vec<(bool, String)> = net
        .outputs()
        .into_iter()
        .map(|o| (o.consumed, format!("fusion/{}", o.id)))
        .collect();
    sources.sort_by_key(|(consumed, _)| *consumed);
    let scans = cfg.scans.unwrap_or(net.scenario.scans);
    let (reports, note) = network_measurements(net);
    Scene::of_scenario(
        &cfg.name,
        "live",
        &net.scenario,
        scans,
        sources.into_iter().map(|(_, s)| s).collect(),
    )
    .with_measurements(reports, note)
}

/// The reports of every sensor node of `net` as the node has them: its
/// simulated ones (the same seeded streams) or its file's. A sensor fed
/// over its service has none ahead of time; the note names those, and any
/// whose data cannot be read.
pub fn network_measurements(net: &Network) -> (Vec<SceneReports>, Option<String>) {
    let (mut reports, mut missing) = (Vec::new(), Vec::new());
    for s in &net.config.sensors {
        if s.source == MeasurementSource::Service {
            missing.push(format!("sensor {} is fed over its service", s.id));
            continue;
        }
        match sensor_reports(net, s.id) {
            Ok(d) => reports.push(SceneReports::of(&net.scenario, s.id, &d.reports, d.times.as_deref())),
            Err(e) => missing.push(format!("sensor {}: {e}", s.id)),
        }
    }
    let note = (!missing.is_empty()).then(|| format!("measurements not shown: {}", missing.join("; ")));
    (reports, note)
}

/// The health rows of a watcher's nodes.
pub fn health_rows(watcher: &Watcher) -> Vec<NodeHealth> {
    watcher
        .nodes()
        .into_iter()
        .map(|(name, state, stats)| {
            let s = stats.unwrap_or_default();
            let fusion = name.starts_with("fusion/") && s.latency_p50_ns > 0.0;
            NodeHealth {
                state: state.as_str(),
                pid: stats.map(|s| s.pid),
                scans: s.scans_done,
                rate_hz: s.scan_rate_hz,
                p50_us: fusion.then_some(s.latency_p50_ns / 1e3),
                p99_us: fusion.then_some(s.latency_p99_ns / 1e3),
                refused: s.refused,
                late: s.late,
                early: s.early,
                deadline_misses: s.deadline_misses,
                gaps: s.gaps,
                restarts_seen: s.restarts_seen,
                name,
            }
        })
        .collect()
}

/// The recent message times of every source the view follows, so that a
/// fusion instant's frame can say how old each of its inputs was: the
/// latest time at or before the instant's (as the view saw them: a
/// message the view missed is not counted).
#[derive(Default)]
pub struct InputTimes {
    by_source: BTreeMap<String, VecDeque<f64>>,
}

impl InputTimes {
    /// Times kept per source: well over the messages of one instant.
    const KEPT: usize = 64;

    /// A message of `source` at `time` (s).
    pub fn saw(&mut self, source: &str, time: f64) {
        let times = self.by_source.entry(source.to_string()).or_default();
        if times.len() == Self::KEPT {
            times.pop_front();
        }
        times.push_back(time);
    }

    /// Each contributor's age at `t` (its latest message at or before
    /// `t + tolerance`, `fusion.tolerance`; negative when after `t`), or
    /// nothing when one is not known.
    pub fn ages(&self, contributors: &[String], t: f64, tolerance: f64) -> Vec<f64> {
        let age = |c: &String| {
            let latest = self.by_source.get(c)?.iter().rev().find(|&&tau| tau <= t + tolerance)?;
            Some(t - latest)
        };
        contributors
            .iter()
            .map(age)
            .collect::<Option<Vec<f64>>>()
            .unwrap_or_default()
    }
}

/// An inlet on every sensor's posterior and every fusion node's consensus,
/// sensors first (a fusion instant's inputs are read before it); a service
/// the view cannot or must not subscribe to is left out, with a warning.
fn subscribe_all(net: &Network, node: &ipc::IpcNode) -> Vec<(String, Inlet)> {
    let cfg = &net.config;
    let wanted = cfg
        .sensors
        .iter()
        .map(|s| {
            (
                format!("sensor/{}", s.id),
                ipc::sensor_service(&cfg.name, s.id),
                net.listeners_of_sensor(s.id),
            )
        })
        .chain(
            net.outputs()
                .into_iter()
                .map(|o| (format!("fusion/{}", o.id), o.service, o.members)),
        );
    let mut inlets = Vec::new();
    for (source, service, members) in wanted {
        // Never a slot the network's own nodes need (an unpaced network's
        // 16 sensors following their fusion node need all of its 16).
        if members >= ipc::MAX_SUBSCRIBERS {
            warn!(%source, members, "not shown: the network's own readers need every subscriber slot");
            continue;
        }
        match Inlet::new(node, &service) {
            Ok(inlet) => inlets.push((source, inlet)),
            Err(e) => warn!(%source, error = %e, "not shown: cannot subscribe"),
        }
    }
    inlets
}

/// Follows `net` until a termination request, passing everything to `hub`;
/// on a split network, from `host` (what reaches it, and the other hosts'
/// health from the statistics their bridges carry).
pub fn follow(net: &Network, hub: &Hub, host: Option<&str>) -> Result<(), NodeError> {
    let cfg = &net.config;
    let node = ipc::create_node(&cfg.domain, &format!("view-{}", std::process::id()))?;
    let inlets = subscribe_all(net, &node);
    let mut seen = (!net.scenario.synchronous()).then(InputTimes::default);
    let scenes = hub.scenes.as_ref().map(|h| (h, Geometry::of_scenario(&net.scenario)));
    let outputs = net.outputs();
    let channel_of = |source: &str| {
        outputs
            .iter()
            .position(|o| source.strip_prefix("fusion/") == Some(o.id.as_str()))
    };
    let waiter = Waiter::new()?;
    let _guards = waiter.attach(&inlets.iter().map(|(_, i)| i).collect::<Vec<_>>())?;
    let mut watcher = Watcher::open(net, host)?;
    let threshold = net.scenario.filter.estimate_threshold;
    let (mut last_health, mut sent_health) = (Vec::new(), None::<Instant>);
    let mut next_health = Instant::now();
    loop {
        if !waiter.wait(next_health.saturating_duration_since(Instant::now()))? {
            return Ok(());
        }
        for (source, inlet) in &inlets {
            inlet.receive(
                cfg.max_message_bytes,
                net.auth_key.as_ref(),
                |header, checked| match checked {
                    Ok(p) => {
                        let payload = p.to_payload();
                        if let (Some((hub, geometry)), Some(i)) = (&scenes, channel_of(source)) {
                            hub.send(SceneMessage {
                                channel: i as u32 + 1,
                                log_ns: ipc::unix_ns(),
                                json: scene_update(geometry, header.sent_ns, &payload.tracks),
                            });
                        }
                        let estimates = extract_estimates(&p.to_tracks(), threshold);
                        let contributors = p.contributor_names();
                        let ages = seen.as_mut().map_or_else(Vec::new, |s| {
                            s.saw(source, header.scan_time);
                            s.ages(&contributors, header.scan_time, net.scenario.fusion_tolerance())
                        });
                        let dropped = hub.frame(Frame {
                            source: source.clone(),
                            scan: header.scan,
                            time: header.scan_time,
                            tracks: DrawnTrack::all_with_sources(&estimates, &payload.tracks),
                            contributors,
                            ages,
                            gap: false,
                            sent_ns: header.sent_ns,
                        });
                        if dropped > 0 {
                            warn!(%source, scan = header.scan, dropped, "tracks with non-finite numbers not drawn");
                        }
                    }
                    Err(e) => warn!(%source, scan = header.scan, error = %e, "message refused"),
                },
            )?;
        }
        if Instant::now() >= next_health {
            watcher.poll()?;
            let rows = health_rows(&watcher);
            if rows != last_health || sent_health.is_none_or(|t| t.elapsed() >= HEALTH_REFRESH) {
                hub.health(&rows);
                (last_health, sent_health) = (rows, Some(Instant::now()));
            }
            next_health = Instant::now() + HEALTH_PERIOD;
        }
    }
}
