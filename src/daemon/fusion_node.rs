//! `fusion-node`: the shell around the [`Scheduler`]. It receives and checks
//! messages, hands them to the scheduler with the time, fuses every scan the
//! scheduler says is due ([`fuse_ready`]), publishes the consensus, and
//! reports it to a [`ConsensusObserver`] (the JSONL file of `--out`).

use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use tracing::{debug, info, warn};

use crate::fusion::{ConsensusLabels, FusionParams, SensorPosterior, gci_lsm};
use crate::types::{FusedTrack, Source, Track, extract_estimates};

use super::network::Network;
use super::node::{Ending, NodeError, linger, publishable, wait_for_subscribers};
use super::scheduler::{Accepted, ReadyScan, Scheduler};
use super::stats::Histogram;
use super::transport::{self as ipc, Inlet, IpcNode, Outlet, Waiter};
use super::wire::{Payload, SenderKind};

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
    /// Messages refused by the decoder (bad version, checksum, length, values)
    /// or from an unexpected sender.
    pub rejected: u32,
    /// Messages for scans already fused (arrived after the deadline).
    pub late: u32,
    /// Messages for a scan not after the last one their input sent (a
    /// repeat, a replay, or a second publisher under the same name).
    pub not_forward: u32,
    /// Messages for a scan beyond the scan window or the last scan.
    pub out_of_window: u32,
    /// Scans fused without every input (a deadline passed).
    pub deadline_misses: u32,
    /// Over the scans fused with every input: ns from the last input's
    /// publish to the consensus publish (the end-to-end latency).
    pub latency: Histogram,
    pub ending: Option<Ending>,
}

/// One input of a fusion node, as the fusion sees it.
#[derive(Clone, Debug, PartialEq)]
pub struct FusionInput {
    /// `sensor/<id>` or `fusion/<id>`, as listed in the contributors.
    pub name: String,
    pub source: Source,
    /// Fusion weight among all inputs (renormalised over those that arrive).
    pub weight: f64,
    /// The sender id and kind its messages must carry.
    pub sender: String,
    pub kind: SenderKind,
}

/// What one input sent for one scan.
#[derive(Clone, Debug, PartialEq)]
pub struct Arrival {
    pub tracks: Vec<Track>,
    /// The sender's wall-clock send time (ns since the Unix epoch).
    pub sent_ns: u64,
}

/// The consensus of one scan.
#[derive(Clone, Debug, PartialEq)]
pub struct Consensus {
    pub scan: u32,
    pub tracks: Vec<FusedTrack>,
    /// Names of the inputs that contributed.
    pub contributors: Vec<String>,
    /// Whether every input contributed.
    pub complete: bool,
    /// The latest send time of the contributions.
    pub last_sent_ns: u64,
}

/// Fuses a ready scan with GCI-LSM (Algorithm 1), the inputs' weights
/// renormalised over those that arrived, and gives the fused tracks their
/// persistent consensus labels.
pub fn fuse_ready(
    ready: ReadyScan<Arrival>,
    inputs: &[FusionInput],
    params: &FusionParams,
    labels: &mut ConsensusLabels,
) -> Result<Consensus, NodeError> {
    let total: f64 = ready.arrived.iter().map(|(i, _)| inputs[*i].weight).sum();
    let posteriors: Vec<SensorPosterior> = ready
        .arrived
        .iter()
        .map(|(i, a)| SensorPosterior {
            source: inputs[*i].source,
            weight: inputs[*i].weight / total,
            tracks: &a.tracks,
        })
        .collect();
    let mut tracks = gci_lsm(&posteriors, params).map_err(|cause| NodeError::Fusion {
        scan: ready.scan,
        cause,
    })?;
    labels.assign(ready.scan, &mut tracks);
    Ok(Consensus {
        scan: ready.scan,
        tracks,
        contributors: ready.arrived.iter().map(|(i, _)| inputs[*i].name.clone()).collect(),
        complete: ready.complete,
        last_sent_ns: ready.arrived.iter().map(|(_, a)| a.sent_ns).max().unwrap_or(0),
    })
}

/// Receives every published consensus (after it was sent).
pub trait ConsensusObserver {
    fn on_consensus(&mut self, consensus: &Consensus) -> Result<(), NodeError>;
    /// Called once when the node stops.
    fn finish(&mut self) -> Result<(), NodeError> {
        Ok(())
    }
}

/// Writes every consensus as a line of `estimates.jsonl` (method `gci-lsm`)
/// with its contributors, flushed per line.
pub struct JsonlWriter {
    path: PathBuf,
    out: std::io::BufWriter<std::fs::File>,
    threshold: f64,
}

impl JsonlWriter {
    /// Creates (truncates) `path`; estimates are the tracks with `r ≥ threshold`.
    pub fn create(path: PathBuf, threshold: f64) -> Result<Self, NodeError> {
        let file = std::fs::File::create(&path).map_err(|cause| NodeError::Output {
            file: path.clone(),
            cause,
        })?;
        Ok(Self {
            path,
            out: std::io::BufWriter::new(file),
            threshold,
        })
    }

    fn output_error(&self, cause: std::io::Error) -> NodeError {
        NodeError::Output {
            file: self.path.clone(),
            cause,
        }
    }
}

impl ConsensusObserver for JsonlWriter {
    fn on_consensus(&mut self, c: &Consensus) -> Result<(), NodeError> {
        let tracks: Vec<Track> = c.tracks.iter().map(|f| f.track.clone()).collect();
        let estimates = extract_estimates(&tracks, self.threshold);
        crate::io::report::write_estimate_line(
            &mut self.out,
            "gci-lsm",
            c.scan as usize,
            &estimates,
            Some(&c.contributors),
        )
        .and_then(|_| self.out.flush())
        .map_err(|e| self.output_error(e))
    }

    fn finish(&mut self) -> Result<(), NodeError> {
        self.out.flush().map_err(|e| self.output_error(e))
    }
}

/// The inputs of fusion node `id` in fusion order (sensors, then fusion
/// nodes), with their weights.
pub fn fusion_inputs(net: &Network, id: &str) -> Result<Vec<FusionInput>, NodeError> {
    let me = net.fusion_node(id).ok_or_else(|| NodeError::Unknown {
        kind: "fusion node",
        id: id.to_string(),
        file: net.file.clone(),
    })?;
    let weights = net.input_weights(id);
    let sensors = me.sensors.iter().map(|&s| FusionInput {
        name: format!("sensor/{s}"),
        source: Source::Sensor(s),
        weight: 0.0,
        sender: s.to_string(),
        kind: SenderKind::Sensor,
    });
    let fusion = me.fusion_inputs.iter().map(|g| FusionInput {
        name: format!("fusion/{g}"),
        source: net.fusion_source(g).expect("checked when the network was loaded"),
        weight: 0.0,
        sender: g.clone(),
        kind: SenderKind::Fusion,
    });
    Ok(sensors
        .chain(fusion)
        .zip(weights)
        .map(|(input, weight)| FusionInput { weight, ..input })
        .collect())
}

/// Removes what dead peers left behind, logging how many.
fn clean_up(node: &IpcNode, id: &str) {
    let cleaned = ipc::cleanup_dead_nodes(node);
    if cleaned > 0 {
        info!(node = id, cleaned, "removed resources of dead nodes");
    }
}

/// The transport side of a fusion node.
struct Ports {
    node: IpcNode,
    inlets: Vec<Inlet>,
    outlet: Outlet,
}

impl Ports {
    fn open(net: &Network, id: &str, inputs: &[FusionInput]) -> Result<Self, NodeError> {
        let cfg = &net.config;
        let node = ipc::create_node(&cfg.domain, &format!("fusion-{id}"))?;
        ipc::cleanup_dead_nodes(&node);
        let inlets = inputs
            .iter()
            .map(|input| {
                let service = match input.kind {
                    SenderKind::Sensor => ipc::sensor_service(&cfg.name, input.sender.parse().expect("a sensor id")),
                    SenderKind::Fusion => ipc::fusion_service(&cfg.name, &input.sender),
                };
                Inlet::new(&node, &service)
            })
            .collect::<Result<Vec<_>, _>>()?;
        let initial = (256 * 1024).min(cfg.max_message_bytes as usize);
        let outlet = Outlet::new(
            &node,
            &ipc::fusion_service(&cfg.name, id),
            &cfg.name,
            SenderKind::Fusion,
            id,
            initial,
        )?;
        Ok(Self { node, inlets, outlet })
    }

    /// Drains every inlet into the scheduler; returns whether a peer died.
    fn receive(
        &self,
        net: &Network,
        inputs: &[FusionInput],
        scheduler: &mut Scheduler<Arrival>,
        now: Duration,
        report: &mut FusionReport,
    ) -> Result<bool, NodeError> {
        let mut peer_died = false;
        for (idx, (input, inlet)) in inputs.iter().zip(&self.inlets).enumerate() {
            let (messages, died) = inlet.drain(net.config.max_message_bytes)?;
            peer_died |= died;
            for (header, decoded) in messages {
                let wrong_sender = header.network != net.config.name
                    || header.sender != input.sender
                    || header.kind != Some(input.kind);
                let payload = match decoded {
                    Err(e) => {
                        report.rejected += 1;
                        warn!(input = %input.name, scan = header.scan, error = %e, "message rejected");
                        continue;
                    }
                    Ok(_) if wrong_sender => {
                        report.rejected += 1;
                        warn!(input = %input.name, network = %header.network, sender = %header.sender, "message from an unexpected sender rejected");
                        continue;
                    }
                    Ok(p) => p,
                };
                let arrival = Arrival {
                    tracks: payload.tracks.iter().map(|t| t.to_track()).collect(),
                    sent_ns: header.sent_ns,
                };
                match scheduler.accept(idx, header.scan, arrival, now) {
                    Accepted::Stored => {}
                    Accepted::Late => {
                        report.late += 1;
                        debug!(input = %input.name, scan = header.scan, "late message dropped");
                    }
                    Accepted::NotForward => {
                        report.not_forward += 1;
                        warn!(input = %input.name, scan = header.scan, "message for a scan this input already passed rejected");
                    }
                    Accepted::OutOfWindow => {
                        report.out_of_window += 1;
                        warn!(input = %input.name, scan = header.scan, next = scheduler.next_scan(), "message for a scan outside the window rejected");
                    }
                }
            }
        }
        Ok(peer_died)
    }

    /// Publishes a consensus, unless it is not publishable (then logs why).
    fn publish(&self, net: &Network, c: &Consensus) -> Result<(), NodeError> {
        let payload = Payload::from_fused(&c.tracks, c.contributors.clone());
        match publishable(&payload, net.config.max_message_bytes) {
            Ok(()) => self
                .outlet
                .publish(c.scan, c.scan as f64 * net.scenario.motion.period, &payload)?,
            Err(e) => warn!(scan = c.scan, error = %e, "consensus not published"),
        }
        Ok(())
    }
}

/// Runs fusion node `id`: the [`Scheduler`] decides when each scan is due;
/// every due scan is fused with GCI-LSM ([`fuse_ready`]), published with
/// its contributors, and handed to the observers.
pub fn run_fusion(net: &Network, id: &str, opts: &FusionOptions) -> Result<FusionReport, NodeError> {
    let scans = net.scans_to_run(opts.scans)?;
    let inputs = fusion_inputs(net, id)?;
    let ports = Ports::open(net, id, &inputs)?;
    let mut observers: Vec<Box<dyn ConsensusObserver>> = Vec::new();
    if let Some(path) = &opts.out {
        let threshold = net.scenario.filter.estimate_threshold;
        observers.push(Box::new(JsonlWriter::create(path.clone(), threshold)?));
    }
    // Downstream fusion nodes must be subscribed before the first consensus.
    wait_for_subscribers(
        &ports.node,
        &ports.outlet,
        net.listeners_of_fusion(id),
        Duration::from_secs(10),
    );
    let report = fusion_loop(net, id, scans, &inputs, &ports, &mut observers)?;
    for o in &mut observers {
        o.finish()?;
    }
    if report.ending == Some(Ending::Completed) {
        // Downstream fusion nodes read the last consensus; a `listen` left
        // open must not hold the node (and `launch`) for long.
        linger(&ports.node, &ports.outlet, Duration::from_secs(10));
    }
    Ok(report)
}

/// Waits for no message longer than this when nothing is pending.
const IDLE: Duration = Duration::from_millis(200);

fn fusion_loop(
    net: &Network,
    id: &str,
    scans: u32,
    inputs: &[FusionInput],
    ports: &Ports,
    observers: &mut [Box<dyn ConsensusObserver>],
) -> Result<FusionReport, NodeError> {
    let clock = Instant::now();
    let now = || clock.elapsed();
    let deadline = Duration::from_millis(net.config.deadline_ms);
    let mut scheduler = Scheduler::new(inputs.len(), scans, deadline, net.config.scan_window, now());
    let mut labels = ConsensusLabels::new();
    let mut report = FusionReport::default();
    let waiter = Waiter::new()?;
    let inlets: Vec<&Inlet> = ports.inlets.iter().collect();
    let _guards = waiter.attach(&inlets)?;
    let mut last_cleanup = Instant::now();
    while !scheduler.finished() {
        let timeout = scheduler.wait_time(now()).unwrap_or(IDLE);
        if !timeout.is_zero() && !waiter.wait(timeout)? {
            report.ending = Some(Ending::Interrupted);
            return Ok(report);
        }
        let peer_died = ports.receive(net, inputs, &mut scheduler, now(), &mut report)?;
        if peer_died || last_cleanup.elapsed() > Duration::from_secs(1) {
            clean_up(&ports.node, id);
            last_cleanup = Instant::now();
        }
        while let Some(ready) = scheduler.due(now()) {
            let c = fuse_ready(ready, inputs, &net.scenario.fusion, &mut labels)?;
            if !c.complete {
                // A missing input may be a dead process: clean up after it
                // now rather than at the next periodic sweep.
                clean_up(&ports.node, id);
                report.deadline_misses += 1;
                info!(node = id, scan = c.scan, contributors = ?c.contributors, "deadline passed, fused what arrived");
            }
            ports.publish(net, &c)?;
            if c.complete {
                report.latency.record(ipc::unix_ns().saturating_sub(c.last_sent_ns));
            }
            for o in observers.iter_mut() {
                o.on_consensus(&c)?;
            }
            report.published += 1;
        }
    }
    info!(
        node = id,
        published = report.published,
        rejected = report.rejected,
        late = report.late,
        "all scans fused"
    );
    report.ending = Some(Ending::Completed);
    Ok(report)
}
