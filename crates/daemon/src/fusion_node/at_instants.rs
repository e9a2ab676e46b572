//! The loop of a fusion node whose sensors keep their own clocks: the pure
//! [`InstantScheduler`] decides when each fusion instant is due on the
//! network's clock, the fold fuses it ([`fuse_instant`]), and the ports and
//! sinks publish and report it as they do a scan, its index for a scan
//! number and its time for the scan's.

use std::sync::Arc;
use std::time::Duration;

use tracing::{info, warn};

use labelfuse::eval::Scenario;
use labelfuse::eval::instants::fusion_instants;
use labelfuse::fusion::ConsensusLabels;

use crate::instants::InstantScheduler;
use crate::network::Network;
use crate::node::{Ending, NodeError};
use crate::transport::{self as ipc, Inlet, Waiter};

use super::fold::fuse_instant;
use super::inputs::{Arrival, FusionInput};
use super::ports::{Ports, clean_up};
use super::report::FusionReport;
use super::sinks::ConsensusObserver;

/// Waits for no message longer than this.
const IDLE: Duration = Duration::from_millis(200);

/// The wall time since scan 0 (`epoch_ms`): the clock the sensors pace by,
/// so that an instant's deadline is where its scans are.
fn since(epoch_ms: u64) -> Duration {
    Duration::from_nanos(ipc::unix_ns().saturating_sub(epoch_ms.saturating_mul(1_000_000)))
}

/// The fusion instants within the first `scans` reference scans' span.
pub(super) fn instants_within(scenario: &Scenario, scans: u32) -> Vec<f64> {
    let end = f64::from(scans) * scenario.motion.period;
    fusion_instants(scenario).into_iter().take_while(|&t| t < end).collect()
}

/// Fuses instants `first..` of the first `scans` reference scans' span,
/// each at most `deadline_ms` after its own time on the network's clock
/// (unpaced: after two inputs passed it), carrying on `labels` (a resumed
/// node's).
pub(super) fn instants_loop(
    net: &Network,
    id: &str,
    (scans, first, epoch_ms): (u32, u32, u64),
    mut labels: ConsensusLabels,
    inputs: &[FusionInput],
    ports: &Ports,
    observers: &mut [Box<dyn ConsensusObserver>],
) -> Result<FusionReport, NodeError> {
    let scenario = &net.scenario;
    let instants = instants_within(scenario, scans);
    let per_second = Duration::from_secs_f64(net.config.scan_period_ms as f64 / 1000.0 / scenario.motion.period);
    let deadline = Duration::from_millis(net.config.deadline_ms);
    let window = net.config.scan_window as usize;
    let mut scheduler: InstantScheduler<Arc<Arrival>> =
        InstantScheduler::new(inputs.len(), instants, Duration::ZERO, per_second, deadline, window)
            .tolerant(scenario.fusion_tolerance());
    // Unpaced, the sensors' producers set the pace: no clock to anchor to.
    if net.config.scan_period_ms == 0 {
        scheduler = scheduler.unpaced();
    }
    scheduler.skip_to(first);
    let mut report = FusionReport::default();
    let waiter = Waiter::new()?;
    let inlets: Vec<&Inlet> = ports.inlets.iter().collect();
    let _guards = waiter.attach(&inlets)?;
    let mut sequences = vec![None; inputs.len()];
    while !scheduler.finished() {
        let timeout = scheduler.wait_time(since(epoch_ms)).min(IDLE);
        if !timeout.is_zero() && !waiter.wait(timeout)? {
            report.ending = Some(Ending::Interrupted);
            ports.publish_stats(&report, true);
            return Ok(report);
        }
        let peer_died = ports.receive(
            net,
            inputs,
            &mut scheduler,
            since(epoch_ms),
            &mut sequences,
            &mut report,
        )?;
        let mut missed = false;
        while let Some(ready) = scheduler.due(since(epoch_ms)) {
            let (c, aged) = fuse_instant(&ready, inputs, scenario, &mut labels)?;
            report.oldest_input_s = c.ages.iter().copied().fold(0.0, f64::max);
            if aged > 0 {
                report.too_old += aged as u32;
                if crate::process::worth_logging(report.too_old) {
                    warn!(
                        node = id,
                        instant = c.scan,
                        time = ready.time,
                        total = report.too_old,
                        "an input's latest posterior older than fusion.max_age left out"
                    );
                }
            }
            if ports.deliver(net, &c, observers, &mut report)? {
                missed = true;
                info!(node = id, instant = c.scan, time = ready.time, contributors = ?c.contributors, "deadline passed, fused the latest of each input");
            }
        }
        ports.publish_stats(&report, false);
        if peer_died || missed {
            clean_up(&ports.node, id);
        }
    }
    info!(
        node = id,
        published = report.published,
        too_old = report.too_old,
        "all fusion instants fused"
    );
    report.ending = Some(Ending::Completed);
    ports.publish_stats(&report, true);
    Ok(report)
}
