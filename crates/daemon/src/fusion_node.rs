//! `fusion-node`: the shell around the [`Scheduler`]. It receives and checks
//! messages, hands them to the scheduler with the time, fuses every scan the
//! scheduler says is due ([`fuse_ready`]), publishes the consensus, and
//! reports it to a [`ConsensusObserver`] (the JSONL file of `--out`).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use tracing::{debug, info, warn};

use labelfuse::filter::lag::FixedLag;
use labelfuse::fusion::{ConsensusLabels, Fold, FusionError, FusionParams, SensorPosterior, gci_lsm};
use labelfuse::types::{FusedTrack, Source, Track};

use crate::network::Network;
use crate::node::{Ending, NodeError, StatsPublisher, claim, linger, unix_ms_now, wait_for_subscribers};
use crate::scheduler::{Accepted, ReadyScan, Scheduler};
use crate::stats::Histogram;
use crate::transport::{self as ipc, Inlet, IpcNode, Outlet, PublishError, Waiter};
use crate::wire::NodeStats;
use crate::wire::{self, SenderKind};
use labelfuse::io::consensus_log::{self, ConsensusLine};

/// Options of a fusion node.
#[derive(Clone, Debug, Default)]
pub struct FusionOptions {
    pub scans: Option<u32>,
    /// Write every consensus as a JSON line (the `estimates.jsonl` format,
    /// method `gci-lsm`, plus contributors and sources; see
    /// [`consensus_log`]).
    pub out: Option<PathBuf>,
    /// A restart: append to `out` and resume after its last scan, with its
    /// consensus labels (instead of truncating it and starting at scan 0).
    pub resume: bool,
    /// Wall-clock time of scan 0 (ms since the Unix epoch), shared with the
    /// sensors: a resuming node skips to the scan that is due.
    pub epoch_ms: Option<u64>,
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
    /// Authenticated messages whose sequence did not increase (replays).
    pub replayed: u32,
    /// Scans fused without every input (a deadline passed).
    pub deadline_misses: u32,
    /// Scans this node could not fuse (it was down, or no input sent them),
    /// marked as gaps.
    pub gaps: u32,
    /// Over the scans fused with every input: ns from the last input's
    /// publish to the consensus publish (the end-to-end latency).
    pub latency: Histogram,
    /// Messages taken in from the inputs (valid or not).
    pub received: u32,
    /// Inputs seen to restart: a message from a new incarnation of a sender.
    pub restarts_seen: u32,
    /// The last scan published, plus one.
    pub scans_done: u32,
    /// Contributors of the last consensus.
    pub contributors: u32,
    pub ending: Option<Ending>,
}

impl FusionReport {
    /// The statistics record of the report so far (`last`: the node ends).
    pub fn stats(&self, last: bool) -> NodeStats {
        NodeStats {
            messages_in: u64::from(self.received),
            published: u64::from(self.published),
            refused: u64::from(self.rejected),
            late: u64::from(self.late),
            not_forward: u64::from(self.not_forward),
            early: u64::from(self.out_of_window),
            replayed: u64::from(self.replayed),
            deadline_misses: u64::from(self.deadline_misses),
            gaps: u64::from(self.gaps),
            restarts_seen: u64::from(self.restarts_seen),
            scans_done: u64::from(self.scans_done),
            contributors: u64::from(self.contributors),
            latency_p50_ns: self.latency.quantile(0.5).unwrap_or(0.0),
            latency_p99_ns: self.latency.quantile(0.99).unwrap_or(0.0),
            last: u64::from(last),
            ..NodeStats::default()
        }
    }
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
    /// The scan's time as its sender gave it (s).
    pub scan_time: f64,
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
    /// The scan's time (s): that of its first input in input order (a
    /// recording's time when the sensors were fed one), None when no
    /// input arrived.
    pub time: Option<f64>,
}

impl Consensus {
    /// The scan's time: its inputs', or k·Δ when none arrived.
    pub fn time_or(&self, period: f64) -> f64 {
        self.time.unwrap_or(self.scan as f64 * period)
    }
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
        .map(|(i, a)| posterior(&inputs[*i], total, a))
        .collect();
    let tracks = gci_lsm(&posteriors, params).map_err(|cause| NodeError::Fusion {
        scan: ready.scan,
        cause,
    })?;
    Ok(labelled(ready, tracks, inputs, labels))
}

/// An arrival as the fusion's input: its weight out of `total`.
fn posterior<'a>(input: &FusionInput, total: f64, a: &'a Arrival) -> SensorPosterior<'a> {
    SensorPosterior {
        source: input.source,
        weight: input.weight / total,
        tracks: &a.tracks,
    }
}

/// The consensus of a fused scan: its tracks with their consensus labels.
fn labelled(
    ready: ReadyScan<Arrival>,
    mut tracks: Vec<FusedTrack>,
    inputs: &[FusionInput],
    labels: &mut ConsensusLabels,
) -> Consensus {
    // A scan no input sent says nothing about the tracks: the labels carry
    // over it rather than being forgotten.
    if !ready.arrived.is_empty() {
        labels.assign(ready.scan, &mut tracks);
    }
    Consensus {
        scan: ready.scan,
        tracks,
        contributors: ready.arrived.iter().map(|(i, _)| inputs[*i].name.clone()).collect(),
        complete: ready.complete,
        last_sent_ns: ready.arrived.iter().map(|(_, a)| a.sent_ns).max().unwrap_or(0),
        time: ready.arrived.first().map(|(_, a)| a.scan_time),
    }
}

/// Algorithm 1 begun before the scan is in: the inputs of the next scan
/// that have arrived are folded in ([`Fold`]), in order, as far as the first
/// one still missing, with the weights of a complete scan. When the scan
/// comes in whole, only the inputs after those are left to fuse, and the
/// result is the one [`fuse_ready`] computes, to the bit (the same steps on
/// the same values). A scan that ends at its deadline is fused from the
/// start instead, with its weights renormalised.
#[derive(Debug, Default)]
pub struct Prefold {
    scan: u32,
    /// Inputs `0..folded` are in `fold`.
    folded: usize,
    fold: Option<Fold>,
    /// A step failed: the scan is fused from the start, which reports it.
    failed: bool,
}

impl Prefold {
    /// Folds in what has arrived of `scheduler`'s next scan.
    pub fn advance(&mut self, scheduler: &Scheduler<Arrival>, inputs: &[FusionInput], params: &FusionParams) {
        let scan = scheduler.next_scan();
        if scan != self.scan {
            *self = Self {
                scan,
                ..Self::default()
            };
        }
        let total: f64 = inputs.iter().map(|i| i.weight).sum();
        while !self.failed
            && let Some(a) = scheduler.message(scan, self.folded)
        {
            self.failed = self.push(posterior(&inputs[self.folded], total, a), params).is_err();
            self.folded += 1;
        }
    }

    fn push(&mut self, next: SensorPosterior, params: &FusionParams) -> Result<(), FusionError> {
        match &mut self.fold {
            None => self.fold = Some(Fold::start(&next)?),
            Some(fold) => fold.push_lsm(&next, params)?,
        }
        Ok(())
    }

    /// The fused tracks of `ready` from the fold so far, the rest folded in
    /// now; None when there is none for this scan (it is fused from the
    /// start).
    fn finish(
        &mut self,
        ready: &ReadyScan<Arrival>,
        inputs: &[FusionInput],
        params: &FusionParams,
    ) -> Option<Result<Vec<FusedTrack>, FusionError>> {
        let done = std::mem::take(self);
        let usable = ready.complete && ready.scan == done.scan && !done.failed;
        let mut fold = done.fold.filter(|_| usable)?;
        let total: f64 = inputs.iter().map(|i| i.weight).sum();
        for (i, a) in &ready.arrived[done.folded..] {
            if let Err(e) = fold.push_lsm(&posterior(&inputs[*i], total, a), params) {
                return Some(Err(e));
            }
        }
        Some(Ok(fold.into_tracks()))
    }
}

/// [`fuse_ready`], from what `prefold` has already folded when it can.
pub fn fuse_prefolded(
    ready: ReadyScan<Arrival>,
    prefold: &mut Prefold,
    inputs: &[FusionInput],
    params: &FusionParams,
    labels: &mut ConsensusLabels,
) -> Result<Consensus, NodeError> {
    match prefold.finish(&ready, inputs, params) {
        None => fuse_ready(ready, inputs, params, labels),
        Some(fused) => {
            let tracks = fused.map_err(|cause| NodeError::Fusion {
                scan: ready.scan,
                cause,
            })?;
            Ok(labelled(ready, tracks, inputs, labels))
        }
    }
}

/// Receives every published consensus (after it was sent).
pub trait ConsensusObserver {
    fn on_consensus(&mut self, consensus: &Consensus) -> Result<(), NodeError>;
    /// A scan this node could not fuse.
    fn on_gap(&mut self, scan: u32) -> Result<(), NodeError>;
    /// Called once when the node stops.
    fn finish(&mut self) -> Result<(), NodeError> {
        Ok(())
    }
}

/// Writes every consensus as a [`ConsensusLine`], flushed per line.
pub struct JsonlWriter {
    path: PathBuf,
    out: std::io::BufWriter<std::fs::File>,
    threshold: f64,
    period: f64,
}

impl JsonlWriter {
    /// Opens `path`, truncated or (a restart) appended to; the lines report
    /// the tracks with `r ≥ threshold`, scan k at time k·`period`.
    pub fn open(path: PathBuf, threshold: f64, period: f64, append: bool) -> Result<Self, NodeError> {
        let file = std::fs::OpenOptions::new()
            .create(true)
            .write(true)
            .append(append)
            .truncate(!append)
            .open(&path)
            .map_err(|cause| NodeError::Output {
                file: path.clone(),
                cause,
            })?;
        Ok(Self {
            path,
            out: std::io::BufWriter::new(file),
            threshold,
            period,
        })
    }

    fn write(&mut self, line: &ConsensusLine) -> Result<(), NodeError> {
        line.write(&mut self.out)
            .and_then(|_| self.out.flush())
            .map_err(|cause| NodeError::Output {
                file: self.path.clone(),
                cause,
            })
    }
}

impl ConsensusObserver for JsonlWriter {
    /// A scan no input contributed to is written as a gap.
    fn on_consensus(&mut self, c: &Consensus) -> Result<(), NodeError> {
        if c.contributors.is_empty() {
            return self.on_gap(c.scan);
        }
        let time = c.time_or(self.period);
        let mut line = ConsensusLine::new(c.scan, time, &c.tracks, &c.contributors, self.threshold);
        line.latency_us = Some(ipc::unix_ns().saturating_sub(c.last_sent_ns) / 1000);
        self.write(&line)
    }

    fn on_gap(&mut self, scan: u32) -> Result<(), NodeError> {
        self.write(&ConsensusLine::gap(scan, scan as f64 * self.period))
    }

    fn finish(&mut self) -> Result<(), NodeError> {
        self.out.flush().map_err(|cause| NodeError::Output {
            file: self.path.clone(),
            cause,
        })
    }
}

/// With `estimate.lag` L > 0, the lagged consensus (docs/math.md section
/// 14): scan k reported after scan k + L from the consensus tracks' label
/// histories, published on `labelfuse/<net>/fusion/<id>/consensus-lag` and,
/// with `--out`, written beside the live file (`<stem>.lag.jsonl`). The
/// live consensus is unchanged. A gap ends the lag window: the scans held
/// are reported with the lag they have, and the window starts afresh. A
/// restarted node starts with an empty window, so the last L scans before
/// a crash are not reported lagged.
pub struct LaggedConsensus {
    lag: FixedLag,
    /// Scan, time and contributors of each scan the window holds.
    held: std::collections::VecDeque<(u32, f64, Vec<String>)>,
    outlet: Outlet,
    file: Option<JsonlWriter>,
    max_len: u64,
    period: f64,
}

impl LaggedConsensus {
    fn open(net: &Network, id: &str, node: &IpcNode, out: Option<&Path>, append: bool) -> Result<Self, NodeError> {
        let cfg = &net.config;
        let sc = &net.scenario;
        let outlet = Outlet::new(
            node,
            &ipc::fusion_lag_service(&cfg.name, id),
            &cfg.name,
            SenderKind::Fusion,
            id,
            cfg.initial_message_bytes(),
            net.auth_key,
        )?;
        let file = out
            .map(|p| JsonlWriter::open(p.with_extension("lag.jsonl"), 0.0, sc.motion.period, append))
            .transpose()?;
        Ok(Self {
            lag: sc.fixed_lag(),
            held: Default::default(),
            outlet,
            file,
            max_len: cfg.max_message_bytes,
            period: sc.motion.period,
        })
    }

    /// Publishes and writes the estimates of the oldest scan held.
    fn emit(&mut self, estimates: Vec<labelfuse::types::Estimate>) -> Result<(), NodeError> {
        let Some((scan, time, contributors)) = self.held.pop_front() else {
            return Ok(());
        };
        let tracks: Vec<FusedTrack> = estimates
            .into_iter()
            .filter_map(|e| {
                Some(FusedTrack {
                    track: Track {
                        label: e.label?,
                        existence: e.existence,
                        density: labelfuse::numerics::gaussian::Mixture::single(e.state, e.covariance),
                    },
                    sources: Vec::new(),
                })
            })
            .collect();
        let msg = wire::Consensus {
            tracks: &tracks,
            contributors: &contributors,
        };
        if let Err(e) = self.outlet.publish(scan, time, &msg, self.max_len) {
            warn!(scan, error = %e, "lagged consensus not published");
        }
        if let Some(f) = self.file.as_mut() {
            f.write(&ConsensusLine::new(scan, time, &tracks, &contributors, 0.0))?;
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<(), NodeError> {
        for estimates in self.lag.flush() {
            self.emit(estimates)?;
        }
        Ok(())
    }
}

impl ConsensusObserver for LaggedConsensus {
    fn on_consensus(&mut self, c: &Consensus) -> Result<(), NodeError> {
        if c.contributors.is_empty() {
            return self.on_gap(c.scan);
        }
        self.held
            .push_back((c.scan, c.time_or(self.period), c.contributors.clone()));
        match self.lag.push(c.tracks.iter().map(|f| f.track.clone()).collect()) {
            Some(estimates) => self.emit(estimates),
            None => Ok(()),
        }
    }

    fn on_gap(&mut self, scan: u32) -> Result<(), NodeError> {
        self.flush()?;
        match self.file.as_mut() {
            Some(f) => f.on_gap(scan),
            None => Ok(()),
        }
    }

    fn finish(&mut self) -> Result<(), NodeError> {
        self.flush()?;
        match self.file.as_mut() {
            Some(f) => f.finish(),
            None => Ok(()),
        }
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

/// Whether the n-th refusal of a kind is logged: the first ten, then every
/// power of two. A flood must not become a flood of log lines (a full
/// stderr pipe would block the node), and the totals are in the report.
fn worth_logging(n: u32) -> bool {
    n <= 10 || n.is_power_of_two()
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
    /// The node's statistics, once a second (`labelfuse status`).
    stats: std::cell::RefCell<StatsPublisher>,
}

impl Ports {
    fn open(net: &Network, id: &str, inputs: &[FusionInput]) -> Result<Self, NodeError> {
        let cfg = &net.config;
        let node = ipc::create_node(&cfg.domain, &format!("fusion-{id}"))?;
        ipc::cleanup_dead_nodes(&node);
        let inlets = inputs
            .iter()
            .map(|input| {
                // Inputs are sensors and fusion nodes (`fusion_inputs`).
                let service = if input.kind == SenderKind::Fusion {
                    ipc::fusion_service(&cfg.name, &input.sender)
                } else {
                    ipc::sensor_service(&cfg.name, input.sender.parse().expect("a sensor id"))
                };
                Inlet::new(&node, &service)
            })
            .collect::<Result<Vec<_>, _>>()?;
        let initial = cfg.initial_message_bytes();
        let outlet = Outlet::new(
            &node,
            &ipc::fusion_service(&cfg.name, id),
            &cfg.name,
            SenderKind::Fusion,
            id,
            initial,
            net.auth_key,
        )?;
        let stats = StatsPublisher::open(&node, net, "fusion", id, SenderKind::Fusion)?;
        Ok(Self {
            node,
            inlets,
            outlet,
            stats: std::cell::RefCell::new(stats),
        })
    }

    /// Publishes the node's statistics when they are due, or (`last`) as
    /// the node ends.
    fn publish_stats(&self, report: &FusionReport, last: bool) {
        let mut stats = self.stats.borrow_mut();
        if last || stats.due() {
            stats.publish(report.stats(last));
        }
    }

    /// Drains every inlet into the scheduler; returns whether a peer died.
    /// On an authenticated network `sequences` holds every input's last
    /// `(nonce, sequence)`: within one incarnation the sequence must grow.
    fn receive(
        &self,
        net: &Network,
        inputs: &[FusionInput],
        scheduler: &mut Scheduler<Arrival>,
        now: Duration,
        sequences: &mut [Option<(u64, u64)>],
        report: &mut FusionReport,
    ) -> Result<bool, NodeError> {
        let mut peer_died = false;
        for (idx, (input, inlet)) in inputs.iter().zip(&self.inlets).enumerate() {
            let max_len = net.config.max_message_bytes;
            peer_died |= inlet.receive(max_len, net.auth_key.as_ref(), |header, checked| {
                report.received += 1;
                let wrong_sender = header.network != net.config.name
                    || header.sender != input.sender
                    || header.kind != Some(input.kind);
                let payload = match checked {
                    Err(e) => {
                        report.rejected += 1;
                        if worth_logging(report.rejected) {
                            warn!(input = %input.name, scan = header.scan, error = %e, total = report.rejected, "message rejected");
                        }
                        return;
                    }
                    Ok(_) if wrong_sender => {
                        report.rejected += 1;
                        if worth_logging(report.rejected) {
                            warn!(input = %input.name, network = %header.network, sender = %header.sender, total = report.rejected, "message from an unexpected sender rejected");
                        }
                        return;
                    }
                    Ok(p) => p,
                };
                let last = &mut sequences[idx];
                if last.is_some_and(|(nonce, _)| nonce != header.nonce) {
                    report.restarts_seen += 1;
                }
                if net.auth_key.is_none() {
                    *last = Some((header.nonce, header.sequence));
                } else {
                    if last.is_some_and(|(nonce, seq)| nonce == header.nonce && header.sequence <= seq) {
                        report.replayed += 1;
                        if worth_logging(report.replayed) {
                            warn!(input = %input.name, scan = header.scan, sequence = header.sequence, total = report.replayed, "replayed message rejected");
                        }
                        return;
                    }
                    *last = Some((header.nonce, header.sequence));
                }
                // The one copy out of shared memory: the scan may wait for
                // its other inputs up to a deadline, and a sample held that
                // long would hold the sender's memory with it.
                let arrival = Arrival {
                    tracks: payload.to_tracks(),
                    sent_ns: header.sent_ns,
                    scan_time: header.scan_time,
                };
                match scheduler.accept(idx, header.scan, arrival, now) {
                    Accepted::Stored => {}
                    Accepted::Late => {
                        report.late += 1;
                        debug!(input = %input.name, scan = header.scan, "late message dropped");
                    }
                    Accepted::NotForward => {
                        report.not_forward += 1;
                        if worth_logging(report.not_forward) {
                            warn!(input = %input.name, scan = header.scan, total = report.not_forward, "message for a scan this input already passed rejected");
                        }
                    }
                    Accepted::OutOfWindow => {
                        report.out_of_window += 1;
                        if worth_logging(report.out_of_window) {
                            warn!(input = %input.name, scan = header.scan, next = scheduler.next_scan(), total = report.out_of_window, "message for a scan outside the window rejected");
                        }
                    }
                }
            })?;
        }
        Ok(peer_died)
    }

    /// Polls the inlets for a sample for at most `bound`; true once one is
    /// waiting.
    fn poll(&self, bound: Duration) -> Result<bool, NodeError> {
        let start = Instant::now();
        loop {
            for inlet in &self.inlets {
                if inlet.has_samples()? {
                    return Ok(true);
                }
            }
            if start.elapsed() >= bound {
                return Ok(false);
            }
            // Yield rather than spin: on a machine with fewer cores than nodes,
            // the input being waited for may need this core to finish.
            std::thread::yield_now();
        }
    }

    /// Publishes a consensus, unless it is not publishable (then logs why).
    fn publish(&self, net: &Network, c: &Consensus) -> Result<(), NodeError> {
        let msg = wire::Consensus {
            tracks: &c.tracks,
            contributors: &c.contributors,
        };
        let time = c.time_or(net.scenario.motion.period);
        match self.outlet.publish(c.scan, time, &msg, net.config.max_message_bytes) {
            Ok(()) => Ok(()),
            Err(PublishError::Refused(e)) => {
                warn!(scan = c.scan, error = %e, "consensus not published");
                Ok(())
            }
            Err(PublishError::Ipc(e)) => Err(e.into()),
        }
    }
}

/// Where a (re)started node begins: the first scan to fuse and the
/// consensus labels to carry on.
struct Start {
    scan: u32,
    labels: ConsensusLabels,
    /// The scans between the last one published and `scan`, never fused.
    gaps: std::ops::Range<u32>,
}

/// A fresh node starts at scan 0. A resuming one starts after the last scan
/// of its output, with the labels of that scan, or at the scan that is due
/// now if that is later (the scans it was down for are gaps).
fn start_point(net: &Network, opts: &FusionOptions, scans: u32) -> Result<Start, NodeError> {
    let fresh = Start {
        scan: 0,
        labels: ConsensusLabels::new(),
        gaps: 0..0,
    };
    let Some(path) = opts.out.as_ref().filter(|p| opts.resume && p.exists()) else {
        return Ok(fresh);
    };
    let lines = consensus_log::read(path)?;
    let (after, labels) = match lines.last() {
        Some(last) => (last.scan + 1, consensus_log::labels_after(last)),
        None => (0, ConsensusLabels::new()),
    };
    let period = net.config.scan_period_ms;
    let due = match opts.epoch_ms {
        Some(epoch) if period > 0 => (unix_ms_now().saturating_sub(epoch) / period).min(scans as u64) as u32,
        _ => 0,
    };
    let scan = after.max(due);
    Ok(Start {
        scan,
        labels,
        gaps: after..scan,
    })
}

/// Runs fusion node `id`: the [`Scheduler`] decides when each scan is due;
/// every due scan is fused with GCI-LSM ([`fuse_ready`]), published with
/// its contributors, and handed to the observers.
pub fn run_fusion(net: &Network, id: &str, opts: &FusionOptions) -> Result<FusionReport, NodeError> {
    let scans = net.scans_to_run(opts.scans)?;
    let inputs = fusion_inputs(net, id)?;
    crate::node::warn_if_unauthenticated(net);
    let _claim = claim(&net.config.domain, &net.config.name, &format!("fusion-{id}"))?;
    let ports = Ports::open(net, id, &inputs)?;
    let start = start_point(net, opts, scans)?;
    let mut observers: Vec<Box<dyn ConsensusObserver>> = Vec::new();
    if let Some(path) = &opts.out {
        let threshold = net.scenario.filter.estimate_threshold;
        let period = net.scenario.motion.period;
        observers.push(Box::new(JsonlWriter::open(
            path.clone(),
            threshold,
            period,
            opts.resume,
        )?));
    }
    if net.scenario.estimate.lag > 0 {
        let lagged = LaggedConsensus::open(net, id, &ports.node, opts.out.as_deref(), opts.resume)?;
        observers.push(Box::new(lagged));
    }
    // Downstream fusion nodes must be subscribed before the first consensus.
    wait_for_subscribers(
        &ports.node,
        &ports.outlet,
        net.listeners_of_fusion(id),
        Duration::from_secs(10),
    );
    if opts.resume {
        info!(node = id, scan = start.scan, gaps = ?start.gaps, "resuming");
    }
    let report = fusion_loop(net, id, scans, start, &inputs, &ports, &mut observers)?;
    for o in &mut observers {
        o.finish()?;
    }
    if report.ending == Some(Ending::Completed) {
        // Downstream fusion nodes (and sensors waiting for credit) read the
        // last consensus; a `listen` left open does not hold the node.
        linger(&ports.node, &ports.outlet, Duration::from_secs(10));
    }
    Ok(report)
}

/// Waits for no message longer than this when nothing is pending.
const IDLE: Duration = Duration::from_millis(200);

/// How long a node polls for the rest of a partly-in scan before it
/// blocks: at most this much CPU per scan (0.2 % of a core at 10 Hz).
const POLL: Duration = Duration::from_micros(200);

fn fusion_loop(
    net: &Network,
    id: &str,
    scans: u32,
    start: Start,
    inputs: &[FusionInput],
    ports: &Ports,
    observers: &mut [Box<dyn ConsensusObserver>],
) -> Result<FusionReport, NodeError> {
    let clock = Instant::now();
    let now = || clock.elapsed();
    let deadline = Duration::from_millis(net.config.deadline_ms);
    let mut scheduler = Scheduler::new(inputs.len(), scans, deadline, net.config.scan_window, now());
    scheduler.skip_to(start.scan, now());
    let mut labels = start.labels;
    let mut report = FusionReport::default();
    for scan in start.gaps {
        observers.iter_mut().try_for_each(|o| o.on_gap(scan))?;
        report.gaps += 1;
    }
    let waiter = Waiter::new()?;
    let inlets: Vec<&Inlet> = ports.inlets.iter().collect();
    let _guards = waiter.attach(&inlets)?;
    let mut last_cleanup = Instant::now();
    let mut sequences = vec![None; inputs.len()];
    let mut prefold = Prefold::default();
    while !scheduler.finished() {
        let timeout = scheduler.wait_time(now()).unwrap_or(IDLE);
        // The rest of a partly-in scan usually follows within microseconds:
        // polling for it a moment keeps the node on its core and its caches
        // warm, where blocking would cost a wake-up.
        let polled = !timeout.is_zero() && scheduler.partly_in() && ports.poll(POLL.min(timeout))?;
        if !timeout.is_zero() && !polled && !waiter.wait(timeout)? {
            report.ending = Some(Ending::Interrupted);
            ports.publish_stats(&report, true);
            return Ok(report);
        }
        let peer_died = ports.receive(net, inputs, &mut scheduler, now(), &mut sequences, &mut report)?;
        prefold.advance(&scheduler, inputs, &net.scenario.fusion);
        let mut missed = false;
        while let Some(ready) = scheduler.due(now()) {
            let c = fuse_prefolded(ready, &mut prefold, inputs, &net.scenario.fusion, &mut labels)?;
            if c.contributors.is_empty() {
                report.gaps += 1;
            }
            if !c.complete {
                missed = true;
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
            report.scans_done = c.scan + 1;
            report.contributors = c.contributors.len() as u32;
        }
        ports.publish_stats(&report, false);
        // A missing input may be a dead process: its resources are removed
        // now rather than at the next periodic sweep. Either comes after
        // publishing, off the path from input to consensus: the sweep lists
        // every node of the machine, which takes milliseconds when many are
        // left over.
        if peer_died || missed || last_cleanup.elapsed() > Duration::from_secs(1) {
            clean_up(&ports.node, id);
            last_cleanup = Instant::now();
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
    ports.publish_stats(&report, true);
    Ok(report)
}
