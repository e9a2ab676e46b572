//! The transport side of a fusion node: its iceoryx2 node, an inlet per
//! input, the consensus outlet and the statistics, and the checks every
//! received message passes before the scheduler sees it.

use std::sync::Arc;
use std::time::{Duration, Instant};

use tracing::{debug, info, warn};

use crate::instants::{InstantScheduler, Taken};
use crate::network::Network;
use crate::node::{NodeError, StatsPublisher};
use crate::scheduler::{Accepted, Scheduler};
use crate::transport::{self as ipc, Inlet, IpcNode, Outlet, PublishError};
use crate::wire::{self, SenderKind};

use super::inputs::{Arrival, Consensus, FusionInput};
use super::report::FusionReport;
use super::sinks::ConsensusObserver;

/// What keeps a fusion node's arrivals until they are fused: the scan
/// scheduler, or the one at fusion instants.
pub(super) trait Store {
    /// Takes what `input` sent for `scan`, received at `now`.
    fn store(&mut self, input: usize, scan: u32, arrival: Arrival, now: Duration) -> Accepted;
    /// The next scan or instant to fuse (for the logs).
    fn next(&self) -> u32;
}

impl Store for Scheduler<Arrival> {
    fn store(&mut self, input: usize, scan: u32, arrival: Arrival, now: Duration) -> Accepted {
        self.accept(input, scan, arrival, now)
    }
    fn next(&self) -> u32 {
        self.next_scan()
    }
}

/// At instants an input is told by its posteriors' times, not their scans.
impl Store for InstantScheduler<Arc<Arrival>> {
    fn store(&mut self, input: usize, _scan: u32, arrival: Arrival, now: Duration) -> Accepted {
        match self.accept(input, arrival.scan_time, Arc::new(arrival), now) {
            Taken::Stored => Accepted::Stored,
            Taken::NotForward => Accepted::NotForward,
            Taken::OutOfWindow => Accepted::OutOfWindow,
        }
    }
    fn next(&self) -> u32 {
        self.next_instant().map_or(u32::MAX, |(i, _)| i)
    }
}

/// Removes what dead peers left behind, logging how many.
pub(super) fn clean_up(node: &IpcNode, id: &str) {
    let cleaned = ipc::cleanup_dead_nodes(node);
    if cleaned > 0 {
        info!(node = id, cleaned, "removed resources of dead nodes");
    }
}

/// The transport side of a fusion node.
pub(super) struct Ports {
    pub(super) node: IpcNode,
    pub(super) inlets: Vec<Inlet>,
    pub(super) outlet: Outlet,
    /// The node's statistics, once a second (`labelfuse status`).
    pub(super) stats: std::cell::RefCell<StatsPublisher>,
}

impl Ports {
    pub(super) fn open(net: &Network, id: &str, inputs: &[FusionInput]) -> Result<Self, NodeError> {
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
    pub(super) fn publish_stats(&self, report: &FusionReport, last: bool) {
        let mut stats = self.stats.borrow_mut();
        if last || stats.due() {
            stats.publish(report.stats(last));
        }
    }

    /// Drains every inlet into the scheduler; returns whether a peer died.
    /// On an authenticated network `sequences` holds every input's last
    /// `(nonce, sequence)`: within one incarnation the sequence must grow.
    pub(super) fn receive(
        &self,
        net: &Network,
        inputs: &[FusionInput],
        scheduler: &mut impl Store,
        now: Duration,
        sequences: &mut [Option<(u64, u64)>],
        report: &mut FusionReport,
    ) -> Result<bool, NodeError> {
        let mut peer_died = false;
        let bounds = crate::wire::Bounds::around(&net.scenario.region);
        for (idx, (input, inlet)) in inputs.iter().zip(&self.inlets).enumerate() {
            let max_len = net.config.max_message_bytes;
            peer_died |= inlet.receive(max_len, net.auth_key.as_ref(), |header, checked| {
                report.received += 1;
                let checked = checked.and_then(|p| bounds.check(&p).map(|()| p));
                let wrong_sender = header.network != net.config.name
                    || header.sender != input.sender
                    || header.kind != Some(input.kind);
                let payload = match checked {
                    Err(e @ crate::wire::DecodeError::Stale { .. }) => {
                        report.replayed += 1;
                        if crate::process::worth_logging(report.replayed) {
                            warn!(input = %input.name, scan = header.scan, error = %e, total = report.replayed, "replayed message rejected");
                        }
                        return;
                    }
                    Err(e) => {
                        report.rejected += 1;
                        if crate::process::worth_logging(report.rejected) {
                            warn!(input = %input.name, scan = header.scan, error = %e, total = report.rejected, "message rejected");
                        }
                        return;
                    }
                    Ok(_) if wrong_sender => {
                        report.rejected += 1;
                        if crate::process::worth_logging(report.rejected) {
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
                        if crate::process::worth_logging(report.replayed) {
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
                match scheduler.store(idx, header.scan, arrival, now) {
                    Accepted::Stored => {}
                    Accepted::Late => {
                        report.late += 1;
                        debug!(input = %input.name, scan = header.scan, "late message dropped");
                    }
                    Accepted::NotForward => {
                        report.not_forward += 1;
                        if crate::process::worth_logging(report.not_forward) {
                            warn!(input = %input.name, scan = header.scan, total = report.not_forward, "message for a scan this input already passed rejected");
                        }
                    }
                    Accepted::OutOfWindow => {
                        report.out_of_window += 1;
                        if crate::process::worth_logging(report.out_of_window) {
                            warn!(input = %input.name, scan = header.scan, next = scheduler.next(), total = report.out_of_window, "message for a scan outside the window rejected");
                        }
                    }
                }
            })?;
        }
        Ok(peer_died)
    }

    /// Polls the inlets for a sample for at most `bound`; true once one is
    /// waiting.
    pub(super) fn poll(&self, bound: Duration) -> Result<bool, NodeError> {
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

    /// Hands a fused scan or instant on: published, timed when complete,
    /// given to the observers and counted. Returns whether it was fused
    /// without every input.
    pub(super) fn deliver(
        &self,
        net: &Network,
        c: &Consensus,
        observers: &mut [Box<dyn ConsensusObserver>],
        report: &mut FusionReport,
    ) -> Result<bool, NodeError> {
        if c.contributors.is_empty() {
            report.gaps += 1;
        }
        if !c.complete {
            report.deadline_misses += 1;
        }
        self.publish(net, c)?;
        if c.complete {
            report.latency.record(ipc::unix_ns().saturating_sub(c.last_sent_ns));
        }
        for o in observers.iter_mut() {
            o.on_consensus(c)?;
        }
        report.published += 1;
        report.scans_done = c.scan + 1;
        report.contributors = c.contributors.len() as u32;
        Ok(!c.complete)
    }

    /// Publishes a consensus, unless it is not publishable (then logs why).
    pub(super) fn publish(&self, net: &Network, c: &Consensus) -> Result<(), NodeError> {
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
