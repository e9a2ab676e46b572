//! The daemon loops of `sensor-node` and `fusion-node`, as library functions
//! (the binaries only parse arguments). These are the only places besides
//! the CLI that read the clock: pacing and deadlines are wall-clock matters.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use tracing::{debug, info, warn};

use crate::eval::simulate_sensor_run;
use crate::fusion::{ConsensusLabels, SensorPosterior, gci_lsm};
use crate::ipc::{self, Inlet, IpcError, Outlet};
use crate::lmb::{LmbFilter, Track, extract_estimates};
use crate::network::Network;
use crate::sim::{ScanReports, Truth};
use crate::wire::{Payload, SenderKind};

/// Why a node stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    #[error("{0}")]
    Ipc(#[from] IpcError),
    #[error("unknown {kind} {id:?} in {file}")]
    Unknown {
        kind: &'static str,
        id: String,
        file: String,
    },
    #[error("{0}")]
    Data(String),
    #[error("scan {scan}: {message}")]
    Step { scan: u32, message: String },
    #[error("{file}: {cause}")]
    Output { file: String, cause: std::io::Error },
}

/// How a loop ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ending {
    /// Every scan was processed.
    Completed,
    /// SIGINT or SIGTERM arrived first.
    Interrupted,
}

fn unix_ms_now() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64)
}

/// The checks a receiver applies to the payload, run before sending: valid
/// values and a size within the network's bound.
fn publishable(payload: &Payload, max_len: u64) -> Result<(), crate::wire::DecodeError> {
    crate::wire::validate(payload)?;
    let len = crate::wire::encoded_len(payload) as u64;
    if len > max_len {
        return Err(crate::wire::DecodeError::TooLong { len, max: max_len });
    }
    Ok(())
}

/// Stays until every subscriber has gone (at most `bound`, or until a
/// signal): a sample lives in its publisher's shared memory, so a publisher
/// that exited at once could take its last messages with it.
fn linger(node: &ipc::IpcNode, outlet: &Outlet, bound: Duration) {
    let deadline = Instant::now() + bound;
    while outlet.subscribers() > 0 && Instant::now() < deadline {
        if !ipc::sleep(node, Duration::from_millis(5)) {
            break;
        }
    }
}

/// Options of a sensor node.
#[derive(Clone, Debug, Default)]
pub struct SensorOptions {
    /// Scans to run (default: the network's).
    pub scans: Option<u32>,
    /// Wall-clock time of scan 0 (ms since the Unix epoch), shared by all
    /// nodes of a launch so a restarted sensor knows which scan is due.
    pub epoch_ms: Option<u64>,
    /// Fault injection for tests: extra delay (ms) before publishing a scan.
    pub delays: Vec<(u32, u64)>,
    /// How long to wait for the fusion nodes to subscribe.
    pub connect_timeout: Option<Duration>,
}

/// What a sensor node did.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct SensorReport {
    pub published: u32,
    /// Scans computed but not sent because they were already overdue
    /// (catching up after a restart).
    pub skipped: u32,
    pub ending: Option<Ending>,
}

/// The sensor's reports per scan: simulated from its own seeded stream, or
/// read from the recording the network names.
fn sensor_reports(net: &Network, id: u32) -> Result<Vec<ScanReports>, NodeError> {
    let scenario = &net.scenario;
    let sensor = scenario.sensor(id).ok_or_else(|| NodeError::Unknown {
        kind: "sensor",
        id: id.to_string(),
        file: net.file.display().to_string(),
    })?;
    match net.recording(id) {
        Some(path) => {
            let file = std::fs::File::open(&path).map_err(|e| NodeError::Data(format!("{}: {e}", path.display())))?;
            let data = crate::recording::read_run(std::io::BufReader::new(file), &path)
                .map_err(|e| NodeError::Data(e.to_string()))?;
            data.sensors
                .into_iter()
                .find(|(s, _)| *s == id)
                .map(|(_, r)| r)
                .ok_or_else(|| NodeError::Data(format!("{}: no rows for sensor {id}", path.display())))
        }
        None => {
            let cfg = &scenario.config;
            let truth = Truth::generate(&cfg.targets, cfg.scans.max(net.scans()), &scenario.motion);
            Ok(simulate_sensor_run(scenario, sensor, &truth, net.config.run))
        }
    }
}

/// Runs sensor `id`: its LMB filter over its measurements, publishing the
/// posterior after every scan, paced by the network's scan period.
pub fn run_sensor(net: &Network, id: u32, opts: &SensorOptions) -> Result<SensorReport, NodeError> {
    let cfg = &net.config;
    let scenario = &net.scenario;
    let reports = sensor_reports(net, id)?;
    let sensor = scenario.sensor(id).expect("checked by sensor_reports");
    let sc = &scenario.config;
    let mut filter = LmbFilter::new(
        scenario.motion.clone(),
        sensor.model.clone(),
        sc.filter.clone(),
        sc.birth.clone(),
    );
    let scans = opts.scans.unwrap_or(net.scans()).min(reports.len() as u32);

    let node = ipc::create_node(&cfg.domain, &format!("sensor-{id}"))?;
    ipc::cleanup_dead_nodes(&node);
    let service = ipc::sensor_service(&cfg.name, id);
    let initial = (64 * 1024).min(cfg.max_message_bytes as usize);
    let outlet = Outlet::new(&node, &service, &cfg.name, SenderKind::Sensor, &id.to_string(), initial)?;
    let mut report = SensorReport::default();

    // Samples sent before a subscriber connects are lost (no history):
    // wait for every fusion node that listens to this sensor.
    let expected = net.listeners_of_sensor(id);
    let connect_deadline = Instant::now() + opts.connect_timeout.unwrap_or(Duration::from_secs(10));
    while outlet.subscribers() < expected && Instant::now() < connect_deadline {
        if !ipc::sleep(&node, Duration::from_millis(1)) {
            report.ending = Some(Ending::Interrupted);
            return Ok(report);
        }
    }
    if outlet.subscribers() < expected {
        warn!(
            sensor = id,
            connected = outlet.subscribers(),
            expected,
            "starting before every fusion node subscribed"
        );
    }

    let period = Duration::from_millis(cfg.scan_period_ms);
    let epoch_ms = opts.epoch_ms.unwrap_or_else(unix_ms_now);
    for k in 0..scans {
        let due_ms = epoch_ms + k as u64 * cfg.scan_period_ms;
        let now_ms = unix_ms_now();
        if now_ms < due_ms && !ipc::sleep(&node, Duration::from_millis(due_ms - now_ms)) {
            report.ending = Some(Ending::Interrupted);
            return Ok(report);
        }
        filter
            .step(k, &reports[k as usize].measurements)
            .map_err(|e| NodeError::Step {
                scan: k,
                message: e.to_string(),
            })?;
        // More than a period late: a restarted sensor catching up. The scan
        // is processed (the filter needs it) but not sent.
        if !period.is_zero() && unix_ms_now() > due_ms + 2 * cfg.scan_period_ms {
            report.skipped += 1;
            continue;
        }
        if let Some(&(_, ms)) = opts.delays.iter().find(|(s, _)| *s == k) {
            debug!(sensor = id, scan = k, ms, "injected delay");
            if !ipc::sleep(&node, Duration::from_millis(ms)) {
                report.ending = Some(Ending::Interrupted);
                return Ok(report);
            }
        }
        let payload = Payload::from_tracks(filter.posterior());
        if let Err(e) = publishable(&payload, cfg.max_message_bytes) {
            // Never publish what receivers must refuse; the next scan may be fine.
            warn!(sensor = id, scan = k, error = %e, "posterior not published");
            continue;
        }
        outlet.publish(k, k as f64 * sc.motion.period, &payload)?;
        report.published += 1;
    }
    info!(
        sensor = id,
        published = report.published,
        skipped = report.skipped,
        "all scans done"
    );
    linger(&node, &outlet, Duration::from_secs(60));
    report.ending = Some(Ending::Completed);
    Ok(report)
}

/// Options of a fusion node.
#[derive(Clone, Debug, Default)]
pub struct FusionOptions {
    pub scans: Option<u32>,
    /// Write every consensus as a JSON line (the `estimates.jsonl` format,
    /// method `gci-lsm`, plus `contributors`).
    pub out: Option<PathBuf>,
}

/// What a fusion node did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FusionReport {
    pub published: u32,
    /// Messages refused by the decoder (bad version, checksum, length, values).
    pub rejected: u32,
    /// Messages for scans already fused (arrived after the deadline).
    pub late: u32,
    /// Contributing inputs of every published scan.
    pub contributors: Vec<Vec<String>>,
    /// Scans fused without every input (a deadline passed).
    pub deadline_misses: u32,
    /// Per scan fused with every input: ns from the last input's publish to
    /// the consensus publish (the end-to-end latency).
    pub latencies_ns: Vec<u64>,
    pub ending: Option<Ending>,
}

struct Input {
    name: String,
    source: u32,
    weight: f64,
    inlet: Inlet,
    sender: String,
    kind: SenderKind,
}

/// Runs fusion node `id`: for every scan k, waits for scan k from each input
/// until the deadline (counted from the first message of scan k, or from when
/// scan k − 1 was fused if that is later), fuses what arrived with GCI-LSM
/// (Algorithm 1) and publishes the consensus with
/// persistent labels and the list of contributors.
pub fn run_fusion(net: &Network, id: &str, opts: &FusionOptions) -> Result<FusionReport, NodeError> {
    let cfg = &net.config;
    let me = net.fusion_node(id).ok_or_else(|| NodeError::Unknown {
        kind: "fusion node",
        id: id.to_string(),
        file: net.file.display().to_string(),
    })?;
    let sc = &net.scenario.config;
    let node = ipc::create_node(&cfg.domain, &format!("fusion-{id}"))?;
    ipc::cleanup_dead_nodes(&node);
    let weights = net.input_weights(id);
    let mut inputs = Vec::new();
    for (k, &s) in me.sensors.iter().enumerate() {
        inputs.push(Input {
            name: format!("sensor/{s}"),
            source: s,
            weight: weights[k],
            inlet: Inlet::new(&node, &ipc::sensor_service(&cfg.name, s))?,
            sender: s.to_string(),
            kind: SenderKind::Sensor,
        });
    }
    for (k, g) in me.fusion_inputs.iter().enumerate() {
        inputs.push(Input {
            name: format!("fusion/{g}"),
            source: net.fusion_source(g).expect("checked"),
            weight: weights[me.sensors.len() + k],
            inlet: Inlet::new(&node, &ipc::fusion_service(&cfg.name, g))?,
            sender: g.clone(),
            kind: SenderKind::Fusion,
        });
    }
    let initial = (256 * 1024).min(cfg.max_message_bytes as usize);
    let outlet = Outlet::new(
        &node,
        &ipc::fusion_service(&cfg.name, id),
        &cfg.name,
        SenderKind::Fusion,
        id,
        initial,
    )?;
    let mut out = match &opts.out {
        Some(path) => {
            let f = std::fs::File::create(path).map_err(|cause| NodeError::Output {
                file: path.display().to_string(),
                cause,
            })?;
            Some((path.clone(), std::io::BufWriter::new(f)))
        }
        None => None,
    };

    // Downstream fusion nodes must be subscribed before the first consensus.
    let expected = net.listeners_of_fusion(id);
    let connect_deadline = Instant::now() + Duration::from_secs(10);
    while outlet.subscribers() < expected && Instant::now() < connect_deadline {
        if !ipc::sleep(&node, Duration::from_millis(1)) {
            break;
        }
    }

    let scans = opts.scans.unwrap_or(net.scans());
    let deadline = Duration::from_millis(cfg.deadline_ms);
    let idle = Duration::from_millis(200);
    let mut pending: BTreeMap<u32, BTreeMap<usize, Vec<Track>>> = BTreeMap::new();
    // Latest input send time per scan, for the end-to-end latency.
    let mut last_sent: BTreeMap<u32, u64> = BTreeMap::new();
    let mut first_arrival: BTreeMap<u32, Instant> = BTreeMap::new();
    let mut labels = ConsensusLabels::new();
    let mut report = FusionReport::default();
    let mut next = 0u32;
    let inlets: Vec<&Inlet> = inputs.iter().map(|i| &i.inlet).collect();
    let waiter = ipc::Waiter::new()?;
    let _guards = waiter.attach(&inlets)?;
    let mut last_cleanup = Instant::now();

    // When the node turned to scan `next` (the previous one was fused).
    let mut turned_at = Instant::now();
    // The wait for scan `next` starts at the first message of any scan at or
    // after it (so a scan nobody sent cannot stall the node), but never
    // before the node turned to it: a burst of early scans from one input
    // must not use up the deadlines of the scans behind it.
    let deadline_start = |first_arrival: &BTreeMap<u32, Instant>, next: u32, turned_at: Instant| {
        first_arrival
            .range(next..)
            .map(|(_, t)| *t)
            .min()
            .map(|t| t.max(turned_at))
    };

    while next < scans {
        let timeout = match deadline_start(&first_arrival, next, turned_at) {
            Some(t0) => deadline.saturating_sub(t0.elapsed()),
            None => idle,
        };
        if !timeout.is_zero() && !waiter.wait(timeout)? {
            report.ending = Some(Ending::Interrupted);
            return finish(report, out);
        }
        let mut peer_died = false;
        for (idx, input) in inputs.iter().enumerate() {
            let (messages, died) = input.inlet.drain(cfg.max_message_bytes)?;
            peer_died |= died;
            for (header, decoded) in messages {
                let wrong_sender =
                    header.network != cfg.name || header.sender != input.sender || header.kind != input.kind;
                match decoded {
                    Err(e) => {
                        report.rejected += 1;
                        warn!(node = id, input = %input.name, scan = header.scan, error = %e, "message rejected");
                    }
                    Ok(_) if wrong_sender => {
                        report.rejected += 1;
                        warn!(node = id, input = %input.name, network = %header.network, sender = %header.sender, "message from an unexpected sender rejected");
                    }
                    Ok(_) if header.scan < next => {
                        report.late += 1;
                        debug!(node = id, input = %input.name, scan = header.scan, "late message dropped");
                    }
                    Ok(payload) => {
                        let tracks = payload.tracks.iter().map(|t| t.to_track()).collect();
                        pending.entry(header.scan).or_default().insert(idx, tracks);
                        let sent = last_sent.entry(header.scan).or_default();
                        *sent = (*sent).max(header.sent_ns);
                        first_arrival.entry(header.scan).or_insert_with(Instant::now);
                    }
                }
            }
        }
        if peer_died || last_cleanup.elapsed() > Duration::from_secs(1) {
            let n = ipc::cleanup_dead_nodes(&node);
            if n > 0 {
                info!(node = id, cleaned = n, "removed resources of dead nodes");
            }
            last_cleanup = Instant::now();
        }
        // Fuse every scan that is complete or past its deadline.
        while next < scans {
            let complete = pending.get(&next).is_some_and(|m| m.len() == inputs.len());
            let expired = deadline_start(&first_arrival, next, turned_at).is_some_and(|t0| t0.elapsed() >= deadline);
            if !(complete || expired) {
                break;
            }
            let arrived = pending.remove(&next).unwrap_or_default();
            first_arrival.remove(&next);
            let total: f64 = arrived.keys().map(|&i| inputs[i].weight).sum();
            let posteriors: Vec<SensorPosterior> = arrived
                .iter()
                .map(|(&i, tracks)| SensorPosterior {
                    sensor: inputs[i].source,
                    weight: inputs[i].weight / total,
                    tracks,
                })
                .collect();
            let mut fused = gci_lsm(&posteriors, &sc.fusion).map_err(|e| NodeError::Step {
                scan: next,
                message: e.to_string(),
            })?;
            labels.assign(next, &mut fused);
            let contributors: Vec<String> = arrived.keys().map(|&i| inputs[i].name.clone()).collect();
            if !complete {
                // A missing input may be a dead process: clean up after it
                // now rather than at the next periodic sweep.
                let cleaned = ipc::cleanup_dead_nodes(&node);
                if cleaned > 0 {
                    info!(node = id, cleaned, "removed resources of dead nodes");
                }
                report.deadline_misses += 1;
                info!(node = id, scan = next, contributors = ?contributors, "deadline passed, fused what arrived");
            }
            let payload = Payload::from_fused(&fused, contributors.clone());
            match publishable(&payload, cfg.max_message_bytes) {
                Ok(()) => outlet.publish(next, next as f64 * sc.motion.period, &payload)?,
                Err(e) => warn!(node = id, scan = next, error = %e, "consensus not published"),
            }
            if let Some(sent) = last_sent.remove(&next)
                && complete
            {
                report.latencies_ns.push(ipc::unix_ns().saturating_sub(sent));
            }
            if let Some((path, w)) = out.as_mut() {
                let tracks: Vec<Track> = fused.iter().map(|f| f.track.clone()).collect();
                let estimates = extract_estimates(&tracks, sc.filter.estimate_threshold);
                crate::report::write_estimate_line(w, "gci-lsm", next as usize, &estimates, Some(&contributors))
                    .and_then(|_| w.flush())
                    .map_err(|cause| NodeError::Output {
                        file: path.display().to_string(),
                        cause,
                    })?;
            }
            report.published += 1;
            report.contributors.push(contributors);
            next += 1;
            turned_at = Instant::now();
        }
    }
    info!(
        node = id,
        published = report.published,
        rejected = report.rejected,
        late = report.late,
        "all scans fused"
    );
    // Downstream fusion nodes read the last consensus; a `listen` left open
    // must not hold the node (and `launch`) for long.
    linger(&node, &outlet, Duration::from_secs(10));
    report.ending = Some(Ending::Completed);
    finish(report, out)
}

fn finish(
    report: FusionReport,
    out: Option<(PathBuf, std::io::BufWriter<std::fs::File>)>,
) -> Result<FusionReport, NodeError> {
    if let Some((path, mut w)) = out {
        w.flush().map_err(|cause| NodeError::Output {
            file: path.display().to_string(),
            cause,
        })?;
    }
    Ok(report)
}
