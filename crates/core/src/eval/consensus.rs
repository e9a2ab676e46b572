//! The centre-less consensus in process (`--methods consensus`, or
//! `consensus:N` for node N alone): every sensor is a node that runs its
//! local filter and then L rounds with its graph neighbours
//! ([`crate::fusion::network`]), keeping its own consensus labels; and the
//! disagreement of each round, the mean OSPA between every two nodes'
//! estimates.

use crate::filter::{Filter, FilterError, LmbFilter};
use crate::fusion::consensus::as_local;
use crate::fusion::network::{ConsensusParams, Graph, GraphError, graph_of, rounds};
use crate::fusion::{ConsensusLabels, Coverage, FusionError};
use crate::types::{FusedTrack, RunData, Source, Track};

use super::metrics::{Position, ospa};
use super::scenario::Scenario;

/// Why a consensus network could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConsensusError {
    #[error("method consensus: the scenario has no [consensus] table (docs/formats.md)")]
    NoTable,
    #[error(transparent)]
    Graph(#[from] GraphError),
    #[error("sensor {0} of the data is not in the scenario")]
    UnknownSensor(u32),
    #[error("run {run}, node {sensor}: its local filter")]
    Filter {
        run: u64,
        sensor: u32,
        #[source]
        cause: FilterError,
    },
    #[error("run {run}, scan {scan}: a consensus round")]
    Fusion {
        run: u64,
        scan: u32,
        #[source]
        cause: FusionError,
    },
}

/// One run's consensus network, scan by scan.
pub struct ConsensusRun {
    graph: Graph,
    params: ConsensusParams,
    ids: Vec<u32>,
    sources: Vec<Source>,
    coverage: Vec<Coverage>,
    /// With `feedback`: each node's own filter, its prior the round-L
    /// result; else the shared local filters are read.
    own: Option<Vec<LmbFilter>>,
    fresh: Vec<u32>,
    labels: Vec<ConsensusLabels>,
    /// Each node's round-L tracks at the scan, under its consensus labels.
    tracks: Vec<Vec<Track>>,
    /// At the scan, round by round: the mean OSPA between every two nodes'
    /// estimates.
    pub disagreement: Vec<f64>,
}

impl ConsensusRun {
    /// The network of `scenario`'s `[consensus]` over the sensors `ids`.
    pub fn new(scenario: &Scenario, ids: &[u32]) -> Result<Self, ConsensusError> {
        let params = scenario.consensus.clone().ok_or(ConsensusError::NoTable)?;
        let sensors: Vec<_> = ids
            .iter()
            .map(|&id| scenario.sensor(id).ok_or(ConsensusError::UnknownSensor(id)))
            .collect::<Result<_, _>>()?;
        let positions: Vec<_> = sensors.iter().map(|s| s.position).collect();
        let graph = graph_of(&params, ids, &positions)?;
        let own = params
            .feedback
            .then(|| {
                ids.iter()
                    .map(|&id| scenario.lmb_filter(id).ok_or(ConsensusError::UnknownSensor(id)))
                    .collect::<Result<Vec<_>, _>>()
            })
            .transpose()?;
        Ok(Self {
            graph,
            ids: ids.to_vec(),
            sources: ids.iter().map(|&id| Source::Sensor(id)).collect(),
            coverage: sensors.iter().map(|s| Coverage::of(&s.model)).collect(),
            own,
            fresh: vec![0; ids.len()],
            labels: vec![ConsensusLabels::new(); ids.len()],
            tracks: vec![Vec::new(); ids.len()],
            disagreement: Vec::new(),
            params,
        })
    }

    /// Whether it reads the shared local filters (no feedback).
    pub fn reads_shared(&self) -> bool {
        self.own.is_none()
    }

    /// Node `id`'s round-L tracks at the scan.
    pub fn node(&self, id: u32) -> &[Track] {
        self.ids
            .iter()
            .position(|&s| s == id)
            .map_or(&[][..], |i| self.tracks[i].as_slice())
    }

    /// Scan `k`: each node's local posterior (its own filter stepped, or
    /// `shared`'s), L rounds, each node's consensus labels, and the
    /// disagreement of each round.
    pub fn step<'a>(
        &mut self,
        scenario: &Scenario,
        shared: impl Fn(u32) -> Option<&'a [Track]>,
        data: &RunData,
        (k, run): (usize, u64),
    ) -> Result<(), ConsensusError> {
        let local: Vec<Vec<Track>> = match self.own.as_mut() {
            Some(filters) => {
                let time = data.time(k, scenario.motion.period);
                filters
                    .iter_mut()
                    .zip(&self.ids)
                    .map(|(f, &id)| {
                        let reports = data.reports(id).ok_or(ConsensusError::UnknownSensor(id))?;
                        f.step(k as u32, time, &reports[k].measurements)
                            .map(<[Track]>::to_vec)
                            .map_err(|cause| ConsensusError::Filter { run, sensor: id, cause })
                    })
                    .collect::<Result<_, _>>()?
            }
            None => self
                .ids
                .iter()
                .map(|&id| {
                    shared(id)
                        .map(<[Track]>::to_vec)
                        .ok_or(ConsensusError::UnknownSensor(id))
                })
                .collect::<Result<_, _>>()?,
        };
        let live: Vec<bool> = self
            .ids
            .iter()
            .map(|id| !self.params.down.iter().any(|o| o.node == *id && o.covers(k as u32)))
            .collect();
        let all = rounds(
            &self.graph,
            &self.params,
            &scenario.fusion,
            local,
            &live,
            &self.sources,
            &self.coverage,
        )
        .map_err(|cause| ConsensusError::Fusion {
            run,
            scan: k as u32,
            cause,
        })?;
        // Between the live nodes: a dead one reports nothing.
        self.disagreement = all
            .iter()
            .map(|nodes| {
                let alive: Vec<&[FusedTrack]> = nodes
                    .iter()
                    .zip(&live)
                    .filter(|(_, l)| **l)
                    .map(|(n, _)| n.as_slice())
                    .collect();
                disagreement(scenario, &alive)
            })
            .collect();
        let last = all.into_iter().last().unwrap_or_default();
        for (i, mut fused) in last.into_iter().enumerate() {
            self.labels[i].assign(k as u32, &mut fused);
            if let Some(filters) = self.own.as_mut() {
                filters[i].set_posterior(as_local(&fused, self.sources[i], &mut self.fresh[i]));
            }
            self.tracks[i] = fused.into_iter().map(|f| f.track).collect();
        }
        Ok(())
    }
}

/// The mean OSPA between every two nodes' estimates (0 with fewer than two).
fn disagreement(scenario: &Scenario, nodes: &[&[FusedTrack]]) -> f64 {
    let rule = scenario.report_rule();
    let m = &scenario.metrics;
    let points: Vec<Vec<Position>> = nodes
        .iter()
        .map(|fused| {
            let tracks: Vec<Track> = fused.iter().map(|f| f.track.clone()).collect();
            rule.estimates(&tracks)
                .iter()
                .map(|e| Position::new(e.state[0], e.state[1]))
                .collect()
        })
        .collect();
    let pairs: Vec<f64> = (0..points.len())
        .flat_map(|a| (a + 1..points.len()).map(move |b| (a, b)))
        .map(|(a, b)| ospa(&points[a], &points[b], m.ospa_order, m.ospa_cutoff))
        .collect();
    if pairs.is_empty() {
        0.0
    } else {
        pairs.iter().sum::<f64>() / pairs.len() as f64
    }
}
