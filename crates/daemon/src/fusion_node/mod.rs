//! `fusion-node`: the loop around the pure [`Scheduler`]. Its ports
//! (`ports.rs`) receive and check messages, the loop hands them to the
//! scheduler with the time, the fold (`fold.rs`) fuses every scan the
//! scheduler says is due ([`fuse_ready`]), the ports publish the
//! consensus, and the sinks (`sinks.rs`: [`JsonlWriter`],
//! [`LaggedConsensus`]) report it.

mod at_instants;
mod fold;
mod inputs;
mod ports;
mod report;
mod sinks;

pub use fold::{Prefold, fuse_instant, fuse_prefolded, fuse_ready};
pub use inputs::{Arrival, Consensus, FusionInput, fusion_inputs};
pub use report::{FusionOptions, FusionReport};
pub use sinks::{ConsensusObserver, JsonlWriter, LaggedConsensus};

use std::time::{Duration, Instant};

use tracing::info;

use labelfuse::fusion::ConsensusLabels;
use labelfuse::io::consensus_log;

use crate::network::Network;
use crate::node::{Ending, NodeError, claim, linger, unix_ms_now, wait_for_subscribers};
use crate::scheduler::Scheduler;
use crate::transport::{Inlet, Waiter};

use ports::{Ports, clean_up};

/// Where a (re)started node begins: the first scan to fuse and the
/// consensus labels to carry on.
struct Start {
    scan: u32,
    labels: ConsensusLabels,
    /// The scans between the last one published and `scan`, never fused.
    gaps: std::ops::Range<u32>,
    /// Scan 0's wall-clock time (ms since the Unix epoch), when given.
    epoch_ms: Option<u64>,
}

/// A fresh node starts at scan 0. A resuming one starts after the last scan
/// of its output, with the labels of that scan, or at the scan that is due
/// now if that is later (the scans it was down for are gaps). On own clocks
/// the steps are the fusion instants, `fusion.period` apart.
fn start_point(net: &Network, opts: &FusionOptions, scans: u32) -> Result<Start, NodeError> {
    let fresh = Start {
        scan: 0,
        labels: ConsensusLabels::new(),
        gaps: 0..0,
        epoch_ms: opts.epoch_ms,
    };
    let Some(path) = opts.out.as_ref().filter(|p| opts.resume && p.exists()) else {
        return Ok(fresh);
    };
    let lines = consensus_log::read(path)?;
    let (after, labels) = match lines.last() {
        Some(last) => (last.scan + 1, consensus_log::labels_after(last)),
        None => (0, ConsensusLabels::new()),
    };
    let sc = &net.scenario;
    let (steps, step_ms) = if sc.synchronous() {
        (scans as usize, net.config.scan_period_ms as f64)
    } else {
        let instants = at_instants::instants_within(sc, scans).len();
        let per_second = net.config.scan_period_ms as f64 / sc.motion.period;
        (instants, sc.fusion_period() * per_second)
    };
    let due = match opts.epoch_ms {
        Some(epoch) if step_ms > 0.0 => {
            let elapsed = unix_ms_now().saturating_sub(epoch) as f64;
            ((elapsed / step_ms).floor() as usize).min(steps) as u32
        }
        _ => 0,
    };
    let scan = after.max(due);
    Ok(Start {
        scan,
        labels,
        gaps: after..scan,
        epoch_ms: opts.epoch_ms,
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
        // A gap's time: its scan's, or its fusion instant's.
        let period = net.scenario.fusion_period();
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
    let report = if net.scenario.synchronous() {
        fusion_loop(net, id, scans, start, &inputs, &ports, &mut observers)?
    } else {
        // Sensors on their own clocks: fusion instants on the network's
        // clock (scan 0's time, this node's start when not given).
        let epoch = start.epoch_ms.unwrap_or_else(unix_ms_now);
        for scan in start.gaps.clone() {
            observers.iter_mut().try_for_each(|o| o.on_gap(scan))?;
        }
        let first = (scans, start.scan, epoch);
        at_instants::instants_loop(net, id, first, start.labels, &inputs, &ports, &mut observers)?
    };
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
    // Paced with a known scan-0 time: no message can move the schedule
    // ahead of the network's clock.
    let period = net.config.scan_period_ms;
    if let Some(epoch) = start.epoch_ms.filter(|_| period > 0) {
        let scan0 = i64::try_from(epoch).unwrap_or(i64::MAX) - i64::try_from(unix_ms_now()).unwrap_or(i64::MAX);
        scheduler = scheduler.paced(scan0, period);
    }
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
        if period == 0 {
            for (i, inlet) in ports.inlets.iter().enumerate() {
                scheduler.set_alive(i, inlet.publishers() > 0);
            }
        }
        prefold.advance(&scheduler, inputs, &net.scenario.fusion);
        let mut missed = false;
        while let Some(ready) = scheduler.due(now()) {
            let c = fuse_prefolded(ready, &mut prefold, inputs, &net.scenario.fusion, &mut labels)?;
            if ports.deliver(net, &c, observers, &mut report)? {
                missed = true;
                info!(node = id, scan = c.scan, contributors = ?c.contributors, "deadline passed, fused what arrived");
            }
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
