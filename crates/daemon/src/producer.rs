//! Feeding sensor nodes their measurements over their measurement services
//! (`source = "service"` in the network file): the library side of a
//! driver ([`MeasurementFeed`], see `examples/driver.rs`) and of
//! `labelfuse replay` ([`replay`]).
//!
//! A sensor node fed this way steps its filter when scan k's message
//! arrives, so the producer sets the pace. Messages go through the common
//! header (scan, scan time, MAC on an authenticated network) and the
//! checks of [`wire::measurements`](crate::wire::measurements): what a
//! sensor node would refuse is never sent.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use labelfuse::types::RunData;

use crate::network::{MeasurementSource, Network};
use crate::node::{NodeError, linger, wait_for_subscribers};
use crate::transport::{self as ipc, Outlet, PublishError};
use crate::wire::SenderKind;

/// Publishers on the measurement services of some sensor nodes.
pub struct MeasurementFeed {
    node: ipc::IpcNode,
    outlets: BTreeMap<u32, Outlet>,
    max_len: u64,
    services: BTreeMap<u32, String>,
}

/// Why a feed could not start or send.
#[derive(Debug, thiserror::Error)]
pub enum FeedError {
    #[error(transparent)]
    Node(#[from] NodeError),
    #[error("sensor {0} is not a sensor node of the network with source = \"service\"")]
    NotFed(u32),
    #[error("no sensor node subscribed to {services} within {seconds} s: start the network first (labelfuse launch)")]
    NoSubscriber { services: String, seconds: u64 },
    #[error("sensor {sensor}, scan {scan}: not published")]
    Publish {
        sensor: u32,
        scan: u32,
        #[source]
        cause: PublishError,
    },
    #[error("the recording {problem}")]
    Recording { problem: String },
}

impl MeasurementFeed {
    /// Opens a publisher named `name` on the measurement service of each of
    /// `sensors`, which must be sensor nodes of `net` fed by their service.
    pub fn open(net: &Network, sensors: &[u32], name: &str) -> Result<Self, FeedError> {
        let cfg = &net.config;
        for &id in sensors {
            if net
                .sensor_node(id)
                .is_none_or(|s| s.source != MeasurementSource::Service)
            {
                return Err(FeedError::NotFed(id));
            }
        }
        let node = ipc::create_node(&cfg.domain, &format!("producer-{name}")).map_err(NodeError::from)?;
        // A producer killed before this one may still hold a publisher slot.
        ipc::cleanup_dead_nodes(&node);
        let mut outlets = BTreeMap::new();
        let mut services = BTreeMap::new();
        for &id in sensors {
            let service = ipc::measurement_service(&cfg.name, id);
            let outlet = Outlet::new(
                &node,
                &service,
                &cfg.name,
                SenderKind::Producer,
                name,
                (16 * 1024).min(cfg.max_message_bytes as usize),
                net.auth_key,
            )
            .map_err(NodeError::from)?;
            outlets.insert(id, outlet);
            services.insert(id, service);
        }
        Ok(Self {
            node,
            outlets,
            max_len: cfg.max_message_bytes,
            services,
        })
    }

    /// Waits until every sensor node of the feed has subscribed (a message
    /// sent before would be lost: the services keep no history). Errs
    /// naming the services nobody listens to after `timeout`; Ok(false) on
    /// a termination request.
    pub fn wait_for_sensors(&self, timeout: Duration) -> Result<bool, FeedError> {
        let deadline = Instant::now() + timeout;
        for outlet in self.outlets.values() {
            let left = deadline.saturating_duration_since(Instant::now());
            if !wait_for_subscribers(&self.node, outlet, 1, left) {
                return Ok(false);
            }
        }
        let missing: Vec<&str> = self
            .outlets
            .iter()
            .filter(|(_, o)| o.subscribers() == 0)
            .map(|(id, _)| self.services[id].as_str())
            .collect();
        if missing.is_empty() {
            Ok(true)
        } else {
            Err(FeedError::NoSubscriber {
                services: missing.join(", "),
                seconds: timeout.as_secs(),
            })
        }
    }

    /// Sends sensor `sensor` its reports `(x, y)` (m) of scan `scan`, taken
    /// at `time` (s).
    pub fn publish(&self, sensor: u32, scan: u32, time: f64, reports: &[[f64; 2]]) -> Result<(), FeedError> {
        let outlet = self.outlets.get(&sensor).ok_or(FeedError::NotFed(sensor))?;
        outlet
            .publish_measurements(scan, time, reports, self.max_len)
            .map_err(|cause| FeedError::Publish { sensor, scan, cause })
    }

    /// Stays until the sensor nodes have gone (at most `bound`): the last
    /// messages live in this process's shared memory until they are read.
    pub fn finish(self, bound: Duration) {
        let deadline = Instant::now() + bound;
        for outlet in self.outlets.values() {
            linger(&self.node, outlet, deadline.saturating_duration_since(Instant::now()));
        }
    }

    /// Sleeps until `until`; false on a termination request.
    fn sleep_until(&self, until: Instant) -> bool {
        ipc::sleep(&self.node, until.saturating_duration_since(Instant::now()))
    }
}

/// How a replay went.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ReplayReport {
    /// Scans sent: each scan of the recording's one clock (to every fed
    /// sensor), or on own clocks each sensor's own scans.
    pub scans: u32,
    /// Messages sent.
    pub messages: u32,
    pub interrupted: bool,
}

/// The sensors of `net` fed by their service, which the recording must cover.
pub fn fed_sensors(net: &Network) -> Vec<u32> {
    net.config
        .sensors
        .iter()
        .filter(|s| s.source == MeasurementSource::Service)
        .map(|s| s.id)
        .collect()
}

/// One message of a replay: sensor `sensor`'s scan `scan`, taken at `time`
/// (s), with its reports `(x, y)` (m).
#[derive(Clone, Debug, PartialEq)]
pub struct Sending {
    pub time: f64,
    pub sensor: u32,
    pub scan: u32,
    pub reports: Vec<[f64; 2]>,
}

/// What a replay of `data` to `net` sends, in the order it sends it: scan
/// by scan to every fed sensor, or, when the scenario keeps its sensors on
/// their own clocks, every fed sensor's own scans that its clock has within
/// the run's span (`scans · Δ`), in time order (a sensor's own scans in order; at one time,
/// in the network's sensor order). Errs if the recording cannot cover the
/// network's fed sensors.
pub fn replay_plan(net: &Network, data: &RunData) -> Result<Vec<Sending>, FeedError> {
    let sensors = fed_sensors(net);
    if sensors.is_empty() {
        return Err(FeedError::Recording {
            problem: format!(
                "has no sensor to go to: no sensor node of {} has source = \"service\"",
                net.file.display()
            ),
        });
    }
    let mut fed = Vec::with_capacity(sensors.len());
    for &id in &sensors {
        let scans = data.reports(id).ok_or_else(|| FeedError::Recording {
            problem: format!("has no rows for sensor {id}"),
        })?;
        fed.push((id, scans));
    }
    let scans = net.scans();
    let period = net.scenario.motion.period;
    let sending = |id: u32, k: usize, time: f64, scans: &[labelfuse::types::ScanReports]| Sending {
        time,
        sensor: id,
        scan: k as u32,
        reports: scans[k].measurements.iter().map(|z| [z.x, z.y]).collect(),
    };
    if net.scenario.synchronous() {
        if data.scans < scans as usize {
            return Err(FeedError::Recording {
                problem: format!(
                    "has {} scans, fewer than the network's {scans} (set `scans` in the network file)",
                    data.scans
                ),
            });
        }
        return Ok((0..scans as usize)
            .flat_map(|k| fed.iter().map(move |&(id, r)| sending(id, k, data.time(k, period), r)))
            .collect());
    }
    if data.clocks.is_none() {
        return Err(FeedError::Recording {
            problem: "has one clock for every sensor, but the scenario keeps them on their own".into(),
        });
    }
    // As many scans as a fed sensor node steps: its clock's within the run
    // (fewer would leave it waiting for the rest).
    let end = f64::from(scans) * period;
    let mut plan = Vec::new();
    for &(id, r) in &fed {
        let n = net.scenario.sensor(id).map_or(0, |s| s.clock.scans_before(end));
        if r.len() < n {
            return Err(FeedError::Recording {
                problem: format!(
                    "has {} scans of sensor {id}, fewer than the {n} its clock has in the network's {scans} scans of {period} s",
                    r.len()
                ),
            });
        }
        plan.extend((0..n).map(|j| sending(id, j, data.sensor_time(id, j, period), r)));
    }
    // Stable: at one time, the network's sensor order.
    plan.sort_by(|a, b| a.time.total_cmp(&b.time));
    Ok(plan)
}

/// Publishes `plan` ([`replay_plan`]) to the measurement services of the
/// network's sensor nodes with `source = "service"`, each message at
/// `(t − t_0) / speed` after the first, waiting first for the sensor nodes
/// to subscribe (at most `connect_timeout`). Stops early when `stop` is
/// set; `on_sent(i)` is called after message i is sent.
pub fn replay(
    net: &Network,
    plan: &[Sending],
    speed: f64,
    connect_timeout: Duration,
    stop: &AtomicBool,
    mut on_sent: impl FnMut(usize),
) -> Result<ReplayReport, FeedError> {
    if !(speed.is_finite() && speed > 0.0) {
        return Err(FeedError::Recording {
            problem: format!("cannot be replayed at speed {speed}: expected a positive factor"),
        });
    }
    let feed = MeasurementFeed::open(net, &fed_sensors(net), "replay")?;
    let mut report = ReplayReport::default();
    if !feed.wait_for_sensors(connect_timeout)? {
        report.interrupted = true;
        return Ok(report);
    }
    let start = Instant::now();
    let t0 = plan.first().map_or(0.0, |m| m.time);
    let own_clocks = !net.scenario.synchronous();
    for (i, m) in plan.iter().enumerate() {
        let offset = (m.time - t0) / speed;
        if stop.load(Ordering::Relaxed) || !feed.sleep_until(start + Duration::from_secs_f64(offset.max(0.0))) {
            report.interrupted = true;
            return Ok(report);
        }
        feed.publish(m.sensor, m.scan, m.time, &m.reports)?;
        report.messages += 1;
        // On one clock a scan is sent once every fed sensor has it.
        if own_clocks || plan.get(i + 1).is_none_or(|next| next.scan != m.scan) {
            report.scans += 1;
        }
        on_sent(i);
    }
    feed.finish(Duration::from_secs(60));
    Ok(report)
}
