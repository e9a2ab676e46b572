//! `sensor-node`: one sensor's LMB filter, publishing its posterior every
//! scan, paced by the network's scan period, or by the producer that feeds
//! it measurements on its measurement service (`source = "service"`).

use std::collections::BTreeMap;
use std::time::Duration;

use tracing::{debug, info, warn};

use labelfuse::eval::sim::simulate_sensor_on_its_clock;
use labelfuse::eval::{generate_truth, simulate_sensor_run};
use labelfuse::filter::{Filter, FilterError, LmbFilter};
use labelfuse::types::{Measurement, ScanReports};

use crate::consensus_node::{ConsensusPorts, RoundCounts};
use crate::network::{MeasurementSource, Network};
use crate::node::{Claim, Ending, NodeError, StatsPublisher, claim, linger, unix_ms_now, wait_for_subscribers};
use crate::transport::{self as ipc, Inlet, Outlet, PublishError, Waiter};
use crate::wire::NodeStats;
use crate::wire::{Posterior, SenderKind};

/// A test's hook into a sensor node's loop, called with the scan and the
/// node's iceoryx2 node just before scan k is published (after the
/// pacing): a test delays or disturbs a scan with it (`sensor-node
/// --delay`). It returns false to end the node as interrupted. A production
/// node has none.
pub type BeforePublish = Box<dyn FnMut(u32, &ipc::IpcNode) -> bool + Send>;

/// Options of a sensor node.
#[derive(Default)]
pub struct SensorOptions {
    /// Scans to run (default: the network's).
    pub scans: Option<u32>,
    /// Wall-clock time of scan 0 (ms since the Unix epoch), shared by all
    /// nodes of a launch so a restarted sensor knows which scan is due.
    pub epoch_ms: Option<u64>,
    /// How long to wait for the fusion nodes to subscribe.
    pub connect_timeout: Option<Duration>,
    /// Fault injection, for tests only.
    pub before_publish: Option<BeforePublish>,
    /// A consensus node's consensus file (`<id>.jsonl`).
    pub out: Option<std::path::PathBuf>,
}

/// When a sensor node's scans are due, from the network's period and the
/// launch's scan-0 time; pure, the clock passed in. Scans fed by a
/// producer, and every scan of an unpaced network, are never waited for
/// nor late.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pacing<'a> {
    /// Scan 0's time (ms since the Unix epoch).
    pub epoch_ms: u64,
    /// The network's scan period (ms); 0 is unpaced.
    pub period_ms: u64,
    /// Whether the scans are the node's own (simulated or recorded), due on
    /// the network's clock, rather than fed by a producer that sets the pace.
    pub scheduled: bool,
    /// A sensor on its own clock, in wall ms: its scan k is due
    /// `offset + k · period` after the epoch (None: `k · period_ms`).
    pub own: Option<OwnClock<'a>>,
}

/// A sensor's clock (`models::Clock`) on the network's wall clock: its
/// offset and period in ms, `per_second` ms a second
/// (`scan_period_ms / motion.period`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OwnClock<'a> {
    pub offset_ms: f64,
    pub period_ms: f64,
    pub per_second: f64,
    /// A recording's scan times (s): scan k is due at its recorded time
    /// rather than the clock's nominal one (a recording need not keep the
    /// clock the scenario states; the clock then only says when a scan is
    /// late).
    pub recorded: Option<&'a [f64]>,
}

impl OwnClock<'_> {
    /// Sensor `id`'s clock on a network paced at `scan_period_ms`, when the
    /// scenario keeps its sensors on their own clocks.
    pub fn of(net: &Network, id: u32) -> Option<Self> {
        let scenario = &net.scenario;
        let clock = scenario.sensor(id).filter(|_| !scenario.synchronous())?.clock;
        let per_second = net.config.scan_period_ms as f64 / scenario.motion.period;
        Some(Self {
            offset_ms: clock.offset * per_second,
            period_ms: clock.period * per_second,
            per_second,
            recorded: None,
        })
    }

    /// The clock with scans due at `times` (s), a recording's.
    #[must_use]
    pub fn recorded(self, times: &[f64]) -> OwnClock<'_> {
        OwnClock {
            recorded: Some(times),
            ..self
        }
    }
}

impl Pacing<'_> {
    /// Scan `k`'s due time (ms since the Unix epoch). A jittered scan is
    /// due at its clock's nominal time: the jitter is in its time stamp; a
    /// recorded one at its recorded time.
    pub fn due_ms(&self, k: u32) -> u64 {
        match self.own {
            Some(c) => {
                let after = match c.recorded.and_then(|t| t.get(k as usize)) {
                    Some(t) => t * c.per_second,
                    None => c.offset_ms + f64::from(k) * c.period_ms,
                };
                // In range: a run has at most 10⁶ scans of at most an hour;
                // a scan recorded before 0 s is due at the epoch.
                self.epoch_ms.saturating_add(after.max(0.0).round() as u64)
            }
            None => self
                .epoch_ms
                .saturating_add(u64::from(k).saturating_mul(self.period_ms)),
        }
    }

    /// The wall time between two of the node's scans (ms).
    fn own_period_ms(&self) -> u64 {
        self.own.map_or(self.period_ms, |c| c.period_ms.round() as u64)
    }

    /// How long to wait at `now_ms` before stepping scan `k` (zero: now).
    pub fn wait(&self, k: u32, now_ms: u64) -> Duration {
        if !self.scheduled {
            return Duration::ZERO;
        }
        Duration::from_millis(self.due_ms(k).saturating_sub(now_ms))
    }

    /// Whether scan `k`, stepped at `now_ms`, is more than two periods late:
    /// a restarted sensor catching up steps it (its filter needs it) but
    /// does not send it.
    pub fn overdue(&self, k: u32, now_ms: u64) -> bool {
        self.scheduled && self.period_ms > 0 && now_ms > self.due_ms(k).saturating_add(2 * self.own_period_ms())
    }
}

/// What a sensor node did.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct SensorReport {
    pub published: u32,
    /// Scans computed but not sent because they were already overdue
    /// (catching up after a restart).
    pub skipped: u32,
    /// Measurement messages refused by their checks (`source = "service"`).
    pub refused_measurements: u32,
    /// Measurement messages dropped as stale or repeated.
    pub stale_measurements: u32,
    /// Scans the producer skipped, stepped with no measurements.
    pub missing_scans: u32,
    /// The last scan stepped, plus one.
    pub scans_done: u32,
    /// In a consensus network: its rounds' messages, so far.
    pub rounds: Option<RoundCounts>,
    pub ending: Option<Ending>,
}

impl SensorReport {
    /// The statistics record of the report so far (`last`: the node ends).
    /// A consensus node's round messages go in as a fusion node's inputs
    /// do: taken (`messages_in`), published, refused, and the neighbours'
    /// densities missed at a round's deadline (`deadline_misses`).
    pub fn stats(&self, last: bool) -> NodeStats {
        let rounds = self.rounds.clone().unwrap_or_default();
        NodeStats {
            messages_in: rounds.received,
            published: u64::from(self.published) + rounds.published,
            refused: u64::from(self.refused_measurements) + rounds.refused,
            deadline_misses: rounds.missed,
            contributors: rounds.contributors,
            not_forward: u64::from(self.stale_measurements),
            gaps: u64::from(self.missing_scans + self.skipped),
            scans_done: u64::from(self.scans_done),
            last: u64::from(last),
            ..NodeStats::default()
        }
    }
}

/// A sensor's reports per scan, with the scan times when a recording gives
/// them or the sensor keeps its own clock (else scan k is at k·Δ).
pub struct SensorData {
    pub reports: Vec<ScanReports>,
    pub times: Option<Vec<f64>>,
    /// Whether they are a recording's (else simulated).
    pub recorded: bool,
}

/// The sensor's reports per scan: simulated from its own seeded stream, or
/// read from the recording the network names.
pub fn sensor_reports(net: &Network, id: u32) -> Result<SensorData, NodeError> {
    let scenario = &net.scenario;
    let sensor = scenario.sensor(id).ok_or_else(|| NodeError::Unknown {
        kind: "sensor",
        id: id.to_string(),
        file: net.file.clone(),
    })?;
    match net.recording(id) {
        Some(path) => {
            let file = std::fs::File::open(&path).map_err(|cause| NodeError::Open {
                file: path.clone(),
                cause,
            })?;
            let input = std::io::BufReader::new(file);
            let kind = |s| net.scenario.measurement_kind(s);
            // On own clocks each sensor's rows count and time its own scans.
            let mut data = if scenario.synchronous() {
                labelfuse::io::recording::read_run_for(input, &path, &kind)?
            } else {
                labelfuse::io::recording::read_run_on_own_clocks(input, &path, &kind)?
            };
            let at = data
                .sensors
                .iter()
                .position(|(s, _)| *s == id)
                .ok_or(NodeError::NoRows { file: path, sensor: id })?;
            let own = data.clocks.as_mut().map(|clocks| std::mem::take(&mut clocks[at]));
            Ok(SensorData {
                reports: data.sensors.swap_remove(at).1,
                times: own.or(data.times),
                recorded: true,
            })
        }
        None if !scenario.synchronous() => {
            let (reports, times) = simulate_sensor_on_its_clock(scenario, sensor, net.config.run);
            Ok(SensorData {
                reports,
                times: Some(times),
                recorded: false,
            })
        }
        None => {
            let truth = generate_truth(&scenario.targets, scenario.scans.max(net.scans()), &scenario.motion);
            Ok(SensorData {
                reports: simulate_sensor_run(scenario, sensor, &truth, net.config.run),
                times: None,
                recorded: false,
            })
        }
    }
}

/// How many of a sensor's scans fall in the first `requested` scans of the
/// run: on its own clock, those before `requested · Δ`.
fn scans_within(net: &Network, requested: u32, data: &SensorData) -> u32 {
    let n = data.reports.len() as u32;
    match &data.times {
        Some(times) if !net.scenario.synchronous() => {
            let end = f64::from(requested) * net.scenario.motion.period;
            times.iter().take_while(|&&t| t < end).count() as u32
        }
        _ => requested.min(n),
    }
}

/// Runs sensor `id`: its LMB filter over its measurements, publishing the
/// posterior after every scan. Scenario measurements are paced by the
/// network's scan period ([`Pacing`]); service measurements are processed
/// as they arrive (their producer sets the pace).
pub fn run_sensor(net: &Network, id: u32, mut opts: SensorOptions) -> Result<SensorReport, NodeError> {
    let mut node = SensorNode::open(net, id, &opts)?;
    if !connect(net, id, &node.node, &node.outlet, &opts) {
        return Ok(node.interrupted());
    }
    let bound = opts.connect_timeout.unwrap_or(Duration::from_secs(10));
    if node
        .consensus
        .as_ref()
        .is_some_and(|c| !c.connect(&node.node, net, bound))
    {
        return Ok(node.interrupted());
    }
    // A recording on its own clock is paced by its own times.
    let stamps = match &node.scans_from {
        Scans::Scheduled(data) if data.recorded => data.times.clone(),
        _ => None,
    };
    let clock = OwnClock::of(net, id);
    let pacing = Pacing {
        epoch_ms: opts.epoch_ms.unwrap_or_else(unix_ms_now),
        period_ms: net.config.scan_period_ms,
        scheduled: matches!(node.scans_from, Scans::Scheduled(_)),
        own: match &stamps {
            Some(times) => clock.map(|c| c.recorded(times)),
            None => clock,
        },
    };
    // Unpaced, a sensor would outrun its fusion nodes' scan windows
    // (`NetworkConfig::follows_progress`, for a sensor of `[[sensors]]`).
    let mut credit = (pacing.period_ms == 0 && pacing.scheduled)
        .then(|| Credit::new(net, id, &node.node))
        .transpose()?;
    for k in 0..node.scans {
        if !node.scan(k, &pacing, credit.as_mut(), opts.before_publish.as_mut())? {
            return Ok(node.interrupted());
        }
    }
    let r = &node.report;
    info!(
        sensor = id,
        published = r.published,
        skipped = r.skipped,
        refused = r.refused_measurements,
        missing = r.missing_scans,
        "all scans done"
    );
    // Stop listening first: a fusion node lingers until its subscribers go.
    drop(credit);
    Ok(node.completed())
}

/// A running sensor node: its filter, its ports and what it did so far.
struct SensorNode<'a> {
    net: &'a Network,
    id: u32,
    filter: LmbFilter,
    /// Scans to run.
    scans: u32,
    report: SensorReport,
    // Dropped in this order: the ports, then their node, then the claim.
    stats: StatsPublisher,
    outlet: Outlet,
    /// In a consensus network: the rounds with the neighbours.
    consensus: Option<ConsensusPorts>,
    scans_from: Scans,
    node: ipc::IpcNode,
    _claim: Claim,
}

impl<'a> SensorNode<'a> {
    /// The filter, the claim of the node's name, its iceoryx2 node and ports.
    fn open(net: &'a Network, id: u32, opts: &SensorOptions) -> Result<Self, NodeError> {
        let cfg = &net.config;
        let requested = net.scans_to_run(opts.scans)?;
        let source = net.sensor_node(id).map(|s| s.source).unwrap_or_default();
        let reports = match source {
            MeasurementSource::Scenario => Some(sensor_reports(net, id)?),
            MeasurementSource::Service => None,
        };
        let filter = net.scenario.lmb_filter(id).ok_or_else(|| NodeError::Unknown {
            kind: "sensor",
            id: id.to_string(),
            file: net.file.clone(),
        })?;
        let scans = match &reports {
            Some(r) => scans_within(net, requested, r),
            // Fed on its own clock: the scans its clock has in the run.
            None if !net.scenario.synchronous() => {
                let end = f64::from(requested) * net.scenario.motion.period;
                let clock = net.scenario.sensor(id).map(|s| s.clock);
                clock.map_or(requested, |c| c.scans_before(end) as u32)
            }
            None => requested,
        };
        crate::node::warn_if_unauthenticated(net);
        let claim = claim(&cfg.domain, &cfg.name, &format!("sensor-{id}"))?;
        let node = ipc::create_node(&cfg.domain, &format!("sensor-{id}"))?;
        ipc::cleanup_dead_nodes(&node);
        // Subscribed before anything else, so that a producer waiting for
        // this node can start as soon as it sees it.
        let scans_from = match reports {
            Some(data) => Scans::Scheduled(data),
            None => Scans::Fed(Box::new(Feed::new(net, id, &node)?)),
        };
        let service = ipc::sensor_service(&cfg.name, id);
        let initial = (64 * 1024).min(cfg.max_message_bytes as usize);
        let outlet = Outlet::new(
            &node,
            &service,
            &cfg.name,
            SenderKind::Sensor,
            &id.to_string(),
            initial,
            net.auth_key,
        )?;
        let stats = StatsPublisher::open(&node, net, "sensor", &id.to_string(), SenderKind::Sensor)?;
        let consensus = ConsensusPorts::open(net, id, &node, opts.out.clone())?;
        Ok(Self {
            consensus,
            net,
            id,
            filter,
            scans,
            report: SensorReport::default(),
            stats,
            outlet,
            scans_from,
            node,
            _claim: claim,
        })
    }

    /// Scan `k`: its measurements, the filter's step, and the posterior
    /// published unless it is overdue; false on a termination request.
    fn scan(
        &mut self,
        k: u32,
        pacing: &Pacing,
        credit: Option<&mut Credit>,
        before_publish: Option<&mut BeforePublish>,
    ) -> Result<bool, NodeError> {
        let Some((time, measurements)) = self.measurements(k, pacing)? else {
            return Ok(false);
        };
        let sensor = self.id;
        self.filter
            .step(k, time, &measurements)
            .map_err(|cause: FilterError| NodeError::Filter { sensor, cause })?;
        self.report.scans_done = k + 1;
        if self.stats.due() {
            self.stats.publish(self.report.stats(false));
        }
        if pacing.overdue(k, unix_ms_now()) {
            self.report.skipped += 1;
            return Ok(true);
        }
        if let Some(hook) = before_publish
            && !hook(k, &self.node)
        {
            return Ok(false);
        }
        if let Some(c) = credit
            && !c.wait_for(k, self.net)?
        {
            return Ok(false);
        }
        let max = self.net.config.max_message_bytes;
        match self.outlet.publish(k, time, &Posterior(self.filter.posterior()), max) {
            Ok(()) => self.report.published += 1,
            // Never published: what receivers would refuse. The next scan may be fine.
            Err(PublishError::Refused(e)) => warn!(sensor, scan = k, error = %e, "posterior not published"),
            Err(PublishError::Ipc(e)) => return Err(e.into()),
        }
        if let Some(c) = self.consensus.as_mut() {
            let done = c.rounds(k, time, self.filter.posterior(), self.net);
            self.report.rounds = Some(c.counts.clone());
            if let Some(prior) = c.take_feedback() {
                self.filter.set_posterior(prior);
            }
            return done;
        }
        Ok(true)
    }

    /// Scan `k`'s time and measurements: at its due time for the node's own
    /// scans, as its producer sends them for a fed node; None on a
    /// termination request.
    fn measurements(&mut self, k: u32, pacing: &Pacing) -> Result<Option<(f64, Vec<Measurement>)>, NodeError> {
        match &mut self.scans_from {
            Scans::Fed(feed) => feed.next((k, self.scans), self.net, &mut self.report),
            Scans::Scheduled(data) => {
                let wait = pacing.wait(k, unix_ms_now());
                if !wait.is_zero() && !ipc::sleep(&self.node, wait) {
                    return Ok(None);
                }
                let recorded = data.times.as_ref().and_then(|t| t.get(k as usize).copied());
                let time = recorded.unwrap_or(k as f64 * self.net.scenario.motion.period);
                Ok(Some((time, data.reports[k as usize].measurements.clone())))
            }
        }
    }

    /// The report of a node stopped by a termination request.
    fn interrupted(mut self) -> SensorReport {
        self.report.ending = Some(Ending::Interrupted);
        self.stats.publish(self.report.stats(true));
        self.report.clone()
    }

    /// The report of a node that ran every scan, once its subscribers are
    /// gone (at most a minute).
    fn completed(self) -> SensorReport {
        // Bound in this order, dropped in the reverse: the ports, then
        // their node, then the claim.
        let Self {
            _claim,
            node,
            scans_from,
            outlet,
            consensus,
            mut stats,
            mut report,
            ..
        } = self;
        drop(scans_from);
        if let Some(c) = consensus
            && let Err(e) = c.finish(&node, Duration::from_secs(60))
        {
            warn!(error = %e, "consensus file not finished");
        }
        linger(&node, &outlet, Duration::from_secs(60));
        report.ending = Some(Ending::Completed);
        stats.publish(report.stats(true));
        report
    }
}

/// Where a sensor node's scans come from.
enum Scans {
    /// Simulated or recorded, each due at the epoch plus k periods.
    Scheduled(SensorData),
    /// From the measurement service, as the producer sends them (boxed:
    /// its ports are large, and there is one per node).
    Fed(Box<Feed>),
}

/// The measurements of a sensor with `source = "service"`, taken from its
/// measurement service in scan order.
///
/// What the producer does, and what the node does about it:
/// - refused messages (bad values, wrong kind or network, forged, too long)
///   are counted and logged, and the scan waits for a valid one;
/// - a scan that arrives after a later one, or twice (a restarted or
///   duplicated producer), is stale and dropped, counted;
/// - a scan the producer skipped (a later scan arrived first) is stepped
///   with no measurements, counted and logged: the filter still predicts;
/// - a scan more than `scan_window` ahead is refused (it would be stored
///   unboundedly);
/// - a dead or paused producer leaves the node waiting (its fusion nodes
///   fuse without it at their deadline) until it resumes or the node is
///   stopped.
struct Feed {
    inlet: Inlet,
    waiter: Waiter,
    /// Scans received ahead of the one being waited for.
    pending: BTreeMap<u32, (f64, Vec<Measurement>)>,
    /// The scan and time last handed to the filter.
    last: Option<(u32, f64)>,
    sensor: u32,
}

impl Feed {
    fn new(net: &Network, id: u32, node: &ipc::IpcNode) -> Result<Self, NodeError> {
        let inlet = Inlet::new(node, &ipc::measurement_service(&net.config.name, id))?;
        Ok(Self {
            inlet,
            waiter: Waiter::new()?,
            pending: BTreeMap::new(),
            last: None,
            sensor: id,
        })
    }

    /// Scan `k`'s time and measurements; None on a termination request.
    fn next(
        &mut self,
        (k, scans): (u32, u32),
        net: &Network,
        report: &mut SensorReport,
    ) -> Result<Option<(f64, Vec<Measurement>)>, NodeError> {
        let _guards = self.waiter.attach(&[&self.inlet])?;
        let window = net.config.scan_window;
        let sensor = self.sensor;
        loop {
            let pending = &mut self.pending;
            self.inlet.receive_measurements(
                net.config.max_message_bytes,
                net.auth_key.as_ref(),
                |header, checked| match checked {
                    Err(e) => {
                        report.refused_measurements += 1;
                        warn!(sensor, scan = header.scan, from = %header.sender, error = %e, "measurements refused");
                    }
                    Ok(_) if header.network != net.config.name => {
                        report.refused_measurements += 1;
                        warn!(sensor, scan = header.scan, network = %header.network, "measurements of another network refused");
                    }
                    Ok(_) if header.scan < k || pending.contains_key(&header.scan) => {
                        report.stale_measurements += 1;
                        debug!(sensor, scan = header.scan, expected = k, "stale or repeated measurements dropped");
                    }
                    Ok(_) if header.scan >= k.saturating_add(window) => {
                        report.refused_measurements += 1;
                        warn!(sensor, scan = header.scan, expected = k, window, "measurements too far ahead refused");
                    }
                    // Taken, it would read as a producer that skipped every
                    // scan up to it: the node would step through the rest of
                    // the run with no reports.
                    Ok(_) if header.scan >= scans => {
                        report.refused_measurements += 1;
                        warn!(sensor, scan = header.scan, scans, "measurements for a scan past the run refused");
                    }
                    Ok(reports) => {
                        let z = reports.iter().map(|r| Measurement::new(r.x, r.y)).collect();
                        pending.insert(header.scan, (header.scan_time, z));
                    }
                },
            )?;
            // A skipped scan's time comes from the sensor's own period.
            let period = net
                .scenario
                .sensor(sensor)
                .map_or(net.scenario.motion.period, |s| s.clock.period);
            if let Some(next) = take_pending(&mut self.pending, self.last, sensor, (k, period), report) {
                self.last = Some((k, next.0));
                return Ok(Some(next));
            }
            if !self.waiter.wait(Duration::from_millis(500))? {
                return Ok(None);
            }
        }
    }
}

/// Scan `k` from a feed's `pending` scans, if it can be taken: its own
/// message, or (when a later scan came first: the producer skipped k) no
/// measurements at a time between the `last` scan's and the next's. A
/// message whose time is not after the last scan's is refused: the filter
/// cannot go back in time.
fn take_pending(
    pending: &mut BTreeMap<u32, (f64, Vec<Measurement>)>,
    last: Option<(u32, f64)>,
    sensor: u32,
    (k, period): (u32, f64),
    report: &mut SensorReport,
) -> Option<(f64, Vec<Measurement>)> {
    loop {
        let entry = pending.first_entry()?;
        let (scan, time) = (*entry.key(), entry.get().0);
        if let Some((_, previous)) = last
            && time.partial_cmp(&previous) != Some(std::cmp::Ordering::Greater)
        {
            entry.remove();
            report.refused_measurements += 1;
            warn!(
                sensor,
                scan, time, previous, "measurements not after the previous scan's time refused"
            );
            continue;
        }
        if scan == k {
            return Some(entry.remove());
        }
        report.missing_scans += 1;
        warn!(
            sensor,
            scan = k,
            next = scan,
            "the producer skipped this scan: stepped with no measurements"
        );
        let at = match last {
            Some((last_scan, previous)) => {
                previous + (time - previous) * f64::from(k - last_scan) / f64::from(scan - last_scan)
            }
            None => time - f64::from(scan - k) * period,
        };
        return Some((at, Vec::new()));
    }
}

/// Waits for every fusion node that listens to this sensor to subscribe (at
/// most the connect timeout; starting earlier only warns); false on
/// termination.
fn connect(net: &Network, id: u32, node: &ipc::IpcNode, outlet: &Outlet, opts: &SensorOptions) -> bool {
    let expected = net.listeners_of_sensor(id);
    let bound = opts.connect_timeout.unwrap_or(Duration::from_secs(10));
    if !wait_for_subscribers(node, outlet, expected, bound) {
        return false;
    }
    if outlet.subscribers() < expected {
        warn!(
            sensor = id,
            connected = outlet.subscribers(),
            expected,
            "starting before every fusion node subscribed"
        );
    }
    true
}

/// Flow control of an unpaced network (`scan_period_ms = 0`): a sensor
/// publishes scan k only once every fusion node that fuses it has published
/// its consensus of scan `k − scan_window / 2`, and so has every fusion
/// node downstream of those, so that no scan it sends (or a node of the
/// chain sends on) falls outside a window or a subscriber's buffer. It
/// hears their progress on their consensus services. A fusion node that
/// keeps the sensor waiting for `CREDIT_WAIT` (dead, or restarting) no
/// longer holds it back until it speaks again.
struct Credit {
    inlets: Vec<Inlet>,
    waiter: Waiter,
    /// The last consensus scan heard from each fusion node.
    progress: Vec<Option<u32>>,
    /// Fusion nodes given up on: silent past `CREDIT_WAIT`.
    silent: Vec<bool>,
}

/// How long a sensor waits for a silent fusion node before going on.
const CREDIT_WAIT: Duration = Duration::from_secs(10);

impl Credit {
    fn new(net: &Network, id: u32, node: &ipc::IpcNode) -> Result<Self, NodeError> {
        let inlets = net
            .config
            .downstream_of_sensor(id)
            .into_iter()
            .map(|f| Inlet::new(node, &ipc::fusion_service(&net.config.name, &f.id)))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            progress: vec![None; inlets.len()],
            silent: vec![false; inlets.len()],
            inlets,
            waiter: Waiter::new()?,
        })
    }

    /// Waits until scan `k` may be published; false on termination.
    fn wait_for(&mut self, k: u32, net: &Network) -> Result<bool, NodeError> {
        let ahead = (net.config.scan_window / 2).max(1);
        let Some(needed) = k.checked_sub(ahead) else {
            return Ok(true);
        };
        let inlets: Vec<&Inlet> = self.inlets.iter().collect();
        let _guards = self.waiter.attach(&inlets)?;
        let give_up = std::time::Instant::now() + CREDIT_WAIT;
        loop {
            for (f, inlet) in self.inlets.iter().enumerate() {
                let (progress, silent) = (&mut self.progress[f], &mut self.silent[f]);
                inlet.receive(
                    net.config.max_message_bytes,
                    net.auth_key.as_ref(),
                    |header, checked| {
                        if checked.is_ok() && header.sender_is_fusion() {
                            *progress = Some(progress.map_or(header.scan, |p| p.max(header.scan)));
                            *silent = false;
                        }
                    },
                )?;
            }
            let behind: Vec<usize> = (0..self.inlets.len())
                .filter(|&f| !self.silent[f] && self.progress[f].is_none_or(|p| p < needed))
                .collect();
            if behind.is_empty() {
                return Ok(true);
            }
            if std::time::Instant::now() >= give_up {
                warn!(scan = k, "a fusion node is silent: publishing without its credit");
                behind.iter().for_each(|&f| self.silent[f] = true);
                return Ok(true);
            }
            if !self.waiter.wait(Duration::from_millis(100))? {
                return Ok(false);
            }
        }
    }
}
