//! The pure fold of a fusion node: a ready scan fused with GCI-LSM
//! (Algorithm 1, [`fuse_ready`]), or from what was folded in while the scan
//! came in ([`Prefold`]), with its persistent consensus labels. No I/O.

use std::sync::Arc;

use labelfuse::eval::Scenario;
use labelfuse::eval::instants::{Latest, at_instant};
use labelfuse::fusion::{ConsensusLabels, Fold, FusionError, FusionParams, SensorPosterior, gci_lsm};
use labelfuse::types::FusedTrack;

use crate::instants::ReadyInstant;
use crate::node::NodeError;
use crate::scheduler::{ReadyScan, Scheduler};

use super::inputs::{Arrival, Consensus, FusionInput};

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

/// Fuses a ready fusion instant with GCI-LSM (docs/math.md section 18):
/// each input's latest posterior predicted to the instant, those older than
/// `fusion.max_age` left out, the weights renormalised over the rest
/// ([`at_instant`], as the in-process run at instants does); the consensus
/// labels as for a scan, with the instant's index for a scan. Returns the
/// consensus and how many inputs were left out for their age.
pub fn fuse_instant(
    ready: &ReadyInstant<Arc<Arrival>>,
    inputs: &[FusionInput],
    scenario: &Scenario,
    labels: &mut ConsensusLabels,
) -> Result<(Consensus, usize), NodeError> {
    let latest = ready
        .latest
        .iter()
        .map(|(i, tau, a)| Latest {
            key: *i,
            weight: inputs[*i].weight,
            time: *tau,
            posterior: a.tracks.as_slice(),
        })
        .collect();
    let (kept, aged) = at_instant(scenario, ready.time, latest);
    let posteriors: Vec<SensorPosterior> = kept
        .iter()
        .map(|(i, w, tracks)| SensorPosterior::new(inputs[*i].source, *w, tracks).seeing(inputs[*i].coverage))
        .collect();
    let mut tracks = gci_lsm(&posteriors, &scenario.fusion).map_err(|cause| NodeError::Fusion {
        scan: ready.index,
        cause,
    })?;
    if !kept.is_empty() {
        labels.assign(ready.index, &mut tracks);
    }
    let taken = |i: usize| ready.latest.iter().find(|(j, _, _)| *j == i);
    let sent = |i: usize| taken(i).map_or(0, |(_, _, a)| a.sent_ns);
    let age = |i: usize| taken(i).map_or(0.0, |(_, tau, _)| ready.time - tau);
    let consensus = Consensus {
        scan: ready.index,
        tracks,
        contributors: kept.iter().map(|(i, _, _)| inputs[*i].name.clone()).collect(),
        complete: ready.complete,
        last_sent_ns: kept.iter().map(|(i, _, _)| sent(*i)).max().unwrap_or(0),
        ages: kept.iter().map(|(i, _, _)| age(*i)).collect(),
        time: Some(ready.time),
    };
    Ok((consensus, aged))
}

/// An arrival as the fusion's input: its weight out of `total`.
fn posterior<'a>(input: &FusionInput, total: f64, a: &'a Arrival) -> SensorPosterior<'a> {
    SensorPosterior::new(input.source, input.weight / total, &a.tracks).seeing(input.coverage)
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
        ages: Vec::new(),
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
