//! The methods as runners built from parts: each [`Method`] becomes a
//! runner that turns one scan of local filters into estimates. Local
//! filters that several methods read are stepped once per scan and shared;
//! with `fusion.feedback` a fusion method owns its local filters instead and
//! overwrites their priors with its fused posterior.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fmt;

use serde::Serialize;

use crate::filter::lag::FixedLag;
use crate::filter::phd::intensity_estimates;
use crate::filter::{Filter, FilterError, LmbFilter, PhdFilter};
use crate::fusion::consensus::as_local;
use crate::fusion::{
    ConsensusLabels, FusionError, FusionParams, SensorIntensity, SensorPosterior, WeightRule, gci_gmb, gci_lmb,
    gci_lsm, gci_phd, metropolis_weights,
};
use crate::types::{Estimate, FusedTrack, RunData, Source, Track};

use super::consensus::{ConsensusError, ConsensusRun};
use super::scenario::Scenario;

/// A tracking or fusion method, by its command-line name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
pub enum Method {
    /// Sensor 1's own LMB filter (the first sensor's, `local`).
    Local,
    /// Sensor N's own LMB filter (`local:N`), to score each sensor.
    LocalOf(u32),
    /// Sensor 1's own GM-PHD filter.
    LocalPhd,
    /// GCI with label-space matching (the paper's method).
    GciLsm,
    /// Label-wise GCI of LMBs, no matching.
    GciLmb,
    /// GCI over the K best fusion maps, collapsed to an LMB.
    GciGmb,
    /// GCI of GM-PHD intensities.
    GciPhd,
    /// The centre-less consensus of the scenario's `[consensus]` graph:
    /// node N's round-L estimates (`consensus:N`); 0 stands for every node
    /// (`consensus`, expanded by [`Method::expand`]).
    Consensus(u32),
}

impl Method {
    /// Every method, in the order of the outputs.
    pub const ALL: [Method; 6] = [
        Method::Local,
        Method::LocalPhd,
        Method::GciLsm,
        Method::GciLmb,
        Method::GciGmb,
        Method::GciPhd,
    ];

    /// The default selection: the local LMB and the four fusion methods.
    pub const DEFAULT: [Method; 5] = [
        Method::Local,
        Method::GciLsm,
        Method::GciLmb,
        Method::GciGmb,
        Method::GciPhd,
    ];

    pub fn name(self) -> Cow<'static, str> {
        Cow::Borrowed(match self {
            Method::LocalOf(id) => return Cow::Owned(format!("local:{id}")),
            Method::Consensus(0) => "consensus",
            Method::Consensus(id) => return Cow::Owned(format!("consensus:{id}")),
            Method::Local => "local",
            Method::LocalPhd => "local-phd",
            Method::GciLsm => "gci-lsm",
            Method::GciLmb => "gci-lmb",
            Method::GciGmb => "gci-gmb",
            Method::GciPhd => "gci-phd",
        })
    }

    /// Whether the method's estimates carry labels (OSPA(2) needs them).
    pub fn labeled(self) -> bool {
        !matches!(self, Method::LocalPhd | Method::GciPhd)
    }

    /// Whether the method fuses the local LMB posteriors.
    pub fn fuses_lmb(self) -> bool {
        matches!(self, Method::GciLsm | Method::GciLmb | Method::GciGmb)
    }

    /// Parses a comma-separated list such as `local,local:2,local-phd`
    /// (`local:1` is `local`).
    pub fn parse_list(text: &str) -> Result<Vec<Method>, MethodListError> {
        let mut out = Vec::new();
        for name in text.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let sensor = |id: &str| match id.parse::<u32>() {
                Ok(id) if id > 0 => Ok(id),
                _ => Err(MethodListError::BadSensor(name.to_string())),
            };
            let m = if let Some(id) = name.strip_prefix("local:") {
                match sensor(id)? {
                    1 => Method::Local,
                    id => Method::LocalOf(id),
                }
            } else if let Some(id) = name.strip_prefix("consensus:") {
                Method::Consensus(sensor(id)?)
            } else if name == "consensus" {
                Method::Consensus(0)
            } else {
                Method::ALL
                    .into_iter()
                    .find(|m| m.name() == name)
                    .ok_or_else(|| MethodListError::Unknown(name.to_string()))?
            };
            if !out.contains(&m) {
                out.push(m);
            }
        }
        if out.is_empty() {
            return Err(MethodListError::Empty);
        }
        Ok(out)
    }
}

impl Method {
    /// `methods` with `consensus` (every node) as `consensus:N` for each of
    /// the scenario's sensors, in its order.
    pub fn expand(methods: &[Method], scenario: &Scenario) -> Vec<Method> {
        let mut out = Vec::new();
        for &m in methods {
            let more: Vec<Method> = match m {
                Method::Consensus(0) => scenario.sensors.iter().map(|s| Method::Consensus(s.id)).collect(),
                m => vec![m],
            };
            for m in more {
                if !out.contains(&m) {
                    out.push(m);
                }
            }
        }
        out
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.name())
    }
}

/// The methods `simulate` and `track` run unless told otherwise (on any
/// clocks).
pub const DEFAULT_METHODS: &str = "local,gci-lsm,gci-lmb,gci-gmb,gci-phd";

/// Why a method list was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MethodListError {
    #[error(
        "unknown method `{0}` (known: local, local:N, local-phd, gci-lsm, gci-lmb, gci-gmb, gci-phd, consensus, consensus:N)"
    )]
    Unknown(String),
    #[error("`{0}`: expected local:N or consensus:N with N a sensor id (1, 2, ...)")]
    BadSensor(String),
    #[error("no method given")]
    Empty,
}

/// Failure of one evaluation.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EvalError {
    #[error("run {run}, sensor {sensor}")]
    Filter {
        run: u64,
        sensor: u32,
        #[source]
        cause: FilterError,
    },
    #[error("run {run}, scan {scan}: fusion")]
    Fusion {
        run: u64,
        scan: u32,
        #[source]
        cause: FusionError,
    },
    #[error("sensor {0} of the data is not in the scenario")]
    UnknownSensor(u32),
    #[error("local:{0}: the data has no sensor {0}")]
    NoLocalSensor(u32),
    #[error("the data has no sensor")]
    NoSensor,
    #[error(transparent)]
    Consensus(#[from] ConsensusError),
    #[error("method consensus runs on one clock: the scenario's sensors keep their own")]
    ConsensusOnOwnClocks,
}

/// What one run produced: per method and per scan, the estimates; and each
/// sensor's local LMB estimates where they were computed.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunOutput {
    pub methods: BTreeMap<Method, Vec<Vec<Estimate>>>,
    pub sensors: BTreeMap<u32, Vec<Vec<Estimate>>>,
    /// With `estimate.lag` L > 0, the labeled methods' fixed-lag estimates
    /// (docs/math.md section 14): scan k reported after scan k + L.
    pub lagged: BTreeMap<Method, Vec<Vec<Estimate>>>,
    /// With sensors on their own clocks, each method's estimate times (s):
    /// its sensor's scans for a local method, the fusion instants for a
    /// fusion. Empty otherwise (estimate k is at scan k's time).
    pub times: BTreeMap<Method, Vec<f64>>,
    /// Inputs left out of a fusion instant as older than `fusion.max_age`,
    /// summed over the instants (one not yet heard is not counted).
    pub left_out: u64,
    /// With `consensus`: per scan, each round's disagreement (the mean
    /// OSPA between every two nodes' estimates).
    pub disagreement: Vec<Vec<f64>>,
}

impl RunOutput {
    /// The time of method `m`'s estimate k (s): its own times, when the
    /// sensors keep their own clocks, else scan k's.
    pub fn time(&self, m: Method, k: usize, data: &RunData, period: f64) -> f64 {
        self.times
            .get(&m)
            .and_then(|t| t.get(k).copied())
            .unwrap_or_else(|| data.time(k, period))
    }
}

/// What a method has after a scan: a labeled posterior, from which the
/// estimates of any lag are made (borrowed from a shared local filter, so
/// that lag 0 copies nothing), or the estimates of an unlabeled one.
enum Posterior<'a> {
    Labeled(Cow<'a, [Track]>),
    Unlabeled(Vec<Estimate>),
}

/// One filter per sensor, by sensor id, and the scenario's period (the
/// time of a scan the data does not time).
#[derive(Clone)]
struct Bank<F> {
    filters: Vec<(u32, F)>,
    period: f64,
}

impl<F: Filter> Bank<F> {
    fn new(scenario: &Scenario, ids: &[u32], make: impl Fn(u32) -> Option<F>) -> Result<Self, EvalError> {
        let filters = ids
            .iter()
            .map(|&id| Ok::<_, EvalError>((id, make(id).ok_or(EvalError::UnknownSensor(id))?)))
            .collect::<Result<_, _>>()?;
        Ok(Self {
            filters,
            period: scenario.motion.period,
        })
    }

    fn get(&self, id: u32) -> Option<&F> {
        self.filters.iter().find(|(s, _)| *s == id).map(|(_, f)| f)
    }

    /// Every filter's step on scan `k` of the data.
    fn step(&mut self, data: &RunData, k: usize, run: u64) -> Result<(), EvalError> {
        let time = data.time(k, self.period);
        for (id, f) in &mut self.filters {
            let reports = data.reports(*id).ok_or(EvalError::UnknownSensor(*id))?;
            f.step(k as u32, time, &reports[k].measurements)
                .map_err(|cause| EvalError::Filter {
                    run,
                    sensor: *id,
                    cause,
                })?;
        }
        Ok(())
    }

    /// `(source, weight, posterior)` of the weighted sensors the bank has.
    fn inputs(&self, weights: &[(u32, f64)]) -> Vec<(Source, f64, &F::Posterior)> {
        weights
            .iter()
            .filter_map(|&(id, w)| Some((Source::Sensor(id), w, self.get(id)?.posterior())))
            .collect()
    }

    /// The fused posterior becomes every filter's prior for the next scan.
    fn feed_back(&mut self, fused: &<F::Posterior as ToOwned>::Owned)
    where
        <F::Posterior as ToOwned>::Owned: Clone,
    {
        self.filters
            .iter_mut()
            .for_each(|(_, f)| f.set_posterior(fused.clone()));
    }
}

/// The local filters shared by the methods of one run, and the consensus
/// network that the `consensus:N` methods each read a node of.
struct Shared {
    lmb: Bank<LmbFilter>,
    phd: Bank<PhdFilter>,
    consensus: Option<ConsensusRun>,
}

impl Shared {
    /// What the methods read: every sensor's LMB when they fuse LMBs without
    /// feedback or when `all_sensors` asks for them (plots), otherwise sensor
    /// 1's alone for `local`; likewise for the PHD.
    fn new(scenario: &Scenario, ids: &[u32], methods: &[Method], all_sensors: bool) -> Result<Self, EvalError> {
        let feedback = scenario.fusion.feedback;
        let pick = |all: bool, first_only: bool| -> Vec<u32> {
            if all {
                ids.to_vec()
            } else if first_only {
                ids[..1].to_vec()
            } else {
                Vec::new()
            }
        };
        let mut lmb_ids = pick(
            all_sensors || (methods.iter().any(|m| m.fuses_lmb()) && !feedback),
            methods.contains(&Method::Local),
        );
        // `local:N`: sensor N's filter too, in the data's sensor order.
        let wanted: Vec<u32> = methods
            .iter()
            .filter_map(|m| if let Method::LocalOf(id) = m { Some(*id) } else { None })
            .collect();
        if let Some(id) = wanted.iter().find(|id| !ids.contains(id)) {
            return Err(EvalError::NoLocalSensor(*id));
        }
        if !wanted.is_empty() {
            lmb_ids = ids
                .iter()
                .copied()
                .filter(|id| lmb_ids.contains(id) || wanted.contains(id))
                .collect();
        }
        let phd_ids = pick(
            methods.contains(&Method::GciPhd) && !feedback,
            methods.contains(&Method::LocalPhd),
        );
        let consensus = methods
            .iter()
            .any(|m| matches!(m, Method::Consensus(_)))
            .then(|| ConsensusRun::new(scenario, ids))
            .transpose()?;
        if consensus.as_ref().is_some_and(ConsensusRun::reads_shared) {
            lmb_ids = ids.to_vec();
        }
        Ok(Self {
            lmb: Bank::new(scenario, &lmb_ids, |id| scenario.lmb_filter(id))?,
            phd: Bank::new(scenario, &phd_ids, |id| scenario.phd_filter(id))?,
            consensus,
        })
    }

    fn step(&mut self, scenario: &Scenario, data: &RunData, k: usize, run: u64) -> Result<(), EvalError> {
        self.lmb.step(data, k, run)?;
        self.phd.step(data, k, run)?;
        if let Some(c) = self.consensus.as_mut() {
            let lmb = &self.lmb;
            c.step(scenario, |id| lmb.get(id).map(Filter::posterior), data, (k, run))?;
        }
        Ok(())
    }
}

/// One method in one run: the estimates of every scan, given the shared
/// local filters already stepped to that scan.
trait Runner {
    fn step<'s>(&mut self, shared: &'s Shared, data: &RunData, k: usize, run: u64) -> Result<Posterior<'s>, EvalError>;
}

/// A local filter's own estimates (`local`, `local-phd`).
struct Local<F> {
    sensor: u32,
    bank: fn(&Shared) -> &Bank<F>,
    report: fn(&F) -> Posterior<'_>,
}

impl<F: Filter + 'static> Runner for Local<F> {
    fn step<'s>(&mut self, shared: &'s Shared, _: &RunData, _: usize, _: u64) -> Result<Posterior<'s>, EvalError> {
        Ok((self.bank)(shared)
            .get(self.sensor)
            .map_or(Posterior::Unlabeled(Vec::new()), self.report))
    }
}

/// One node of the consensus network (`consensus:N`).
struct ConsensusNode(u32);

impl Runner for ConsensusNode {
    fn step<'s>(&mut self, shared: &'s Shared, _: &RunData, _: usize, _: u64) -> Result<Posterior<'s>, EvalError> {
        let tracks = shared.consensus.as_ref().map_or(&[][..], |c| c.node(self.0));
        Ok(Posterior::Labeled(Cow::Borrowed(tracks)))
    }
}

pub(super) type LmbFusionFn = fn(&[SensorPosterior], &FusionParams) -> Result<Vec<FusedTrack>, FusionError>;

/// The local filters a fusion reads at scan `k`: its own, stepped to `k`
/// (feedback mode), or the shared ones.
fn stepped_or_shared<'a, F: Filter>(
    own: &'a mut Option<Bank<F>>,
    shared: &'a Bank<F>,
    data: &RunData,
    k: usize,
    run: u64,
) -> Result<&'a Bank<F>, EvalError> {
    match own {
        Some(bank) => {
            bank.step(data, k, run)?;
            Ok(bank)
        }
        None => Ok(shared),
    }
}

/// A fusion of the local LMB posteriors with persistent consensus labels.
struct LmbFusion<'s> {
    fuse: LmbFusionFn,
    scenario: &'s Scenario,
    weights: Vec<(u32, f64)>,
    /// The method's own local filters (feedback mode), and the next label
    /// each gives a fused track it did not hold.
    own: Option<Bank<LmbFilter>>,
    fresh: Vec<u32>,
    labels: ConsensusLabels,
}

impl Runner for LmbFusion<'_> {
    fn step<'s>(&mut self, shared: &'s Shared, data: &RunData, k: usize, run: u64) -> Result<Posterior<'s>, EvalError> {
        let bank = stepped_or_shared(&mut self.own, &shared.lmb, data, k, run)?;
        let inputs: Vec<SensorPosterior> = bank
            .inputs(&self.weights)
            .into_iter()
            .map(|(source, weight, tracks)| {
                SensorPosterior::new(source, weight, tracks).seeing(self.scenario.coverage(source))
            })
            .collect();
        let mut fused = (self.fuse)(&inputs, &self.scenario.fusion).map_err(|cause| EvalError::Fusion {
            run,
            scan: k as u32,
            cause,
        })?;
        self.labels.assign(k as u32, &mut fused);
        if let Some(own) = self.own.as_mut() {
            for ((id, filter), fresh) in own.filters.iter_mut().zip(&mut self.fresh) {
                filter.set_posterior(as_local(&fused, Source::Sensor(*id), fresh));
            }
        }
        let tracks: Vec<Track> = fused.into_iter().map(|f| f.track).collect();
        Ok(Posterior::Labeled(Cow::Owned(tracks)))
    }
}

/// GCI-PHD: the GCI of the local PHD intensities.
struct PhdFusion<'s> {
    scenario: &'s Scenario,
    weights: Vec<(u32, f64)>,
    own: Option<Bank<PhdFilter>>,
}

impl Runner for PhdFusion<'_> {
    fn step<'s>(&mut self, shared: &'s Shared, data: &RunData, k: usize, run: u64) -> Result<Posterior<'s>, EvalError> {
        let bank = stepped_or_shared(&mut self.own, &shared.phd, data, k, run)?;
        let inputs: Vec<SensorIntensity> = bank
            .inputs(&self.weights)
            .into_iter()
            .map(|(source, weight, intensity)| SensorIntensity {
                source,
                weight,
                intensity,
                coverage: self.scenario.coverage(source),
            })
            .collect();
        let fused = gci_phd(&inputs, &self.scenario.fusion.phd_mixture).map_err(|cause| EvalError::Fusion {
            run,
            scan: k as u32,
            cause,
        })?;
        let estimates = intensity_estimates(&fused);
        if let Some(own) = self.own.as_mut() {
            own.feed_back(&fused);
        }
        Ok(Posterior::Unlabeled(estimates))
    }
}

/// The runner of method `m` on a run with sensors `ids` (the first is the
/// local one).
fn runner<'s>(m: Method, scenario: &'s Scenario, ids: &[u32]) -> Result<Box<dyn Runner + 's>, EvalError> {
    let feedback = scenario.fusion.feedback;
    let weights = fusion_weights(scenario, ids);
    let lmb_fusion = |fuse: LmbFusionFn| -> Result<Box<dyn Runner + 's>, EvalError> {
        Ok(Box::new(LmbFusion {
            fuse,
            scenario,
            weights: weights.clone(),
            own: feedback
                .then(|| Bank::new(scenario, ids, |id| scenario.lmb_filter(id)))
                .transpose()?,
            fresh: vec![0; ids.len()],
            labels: ConsensusLabels::new(),
        }))
    };
    Ok(match m {
        Method::Local => Box::new(Local::<LmbFilter> {
            sensor: ids[0],
            bank: |s| &s.lmb,
            report: |f| Posterior::Labeled(Cow::Borrowed(f.posterior())),
        }),
        Method::LocalOf(id) => Box::new(Local::<LmbFilter> {
            sensor: id,
            bank: |s| &s.lmb,
            report: |f| Posterior::Labeled(Cow::Borrowed(f.posterior())),
        }),
        Method::LocalPhd => Box::new(Local::<PhdFilter> {
            sensor: ids[0],
            bank: |s| &s.phd,
            report: |f| Posterior::Unlabeled(f.estimates()),
        }),
        Method::GciLsm => lmb_fusion(gci_lsm)?,
        Method::GciLmb => lmb_fusion(gci_lmb)?,
        Method::GciGmb => lmb_fusion(gci_gmb)?,
        Method::Consensus(id) => Box::new(ConsensusNode(id)),
        Method::GciPhd => Box::new(PhdFusion {
            scenario,
            weights,
            own: feedback
                .then(|| Bank::new(scenario, ids, |id| scenario.phd_filter(id)))
                .transpose()?,
        }),
    })
}

/// Fusion weights of the data's sensors: equal, or the Metropolis row of the
/// first sensor in the configured graph (sensors it does not hear get none).
pub fn fusion_weights(scenario: &Scenario, ids: &[u32]) -> Vec<(u32, f64)> {
    let f = &scenario.fusion;
    match f.weights {
        WeightRule::Equal => ids.iter().map(|&id| (id, 1.0 / ids.len() as f64)).collect(),
        WeightRule::Metropolis => {
            let index = |id: u32| ids.iter().position(|&s| s == id);
            let edges: Vec<(usize, usize)> = if f.edges.is_empty() {
                (0..ids.len())
                    .flat_map(|a| (a + 1..ids.len()).map(move |b| (a, b)))
                    .collect()
            } else {
                f.edges
                    .iter()
                    .filter_map(|e| Some((index(e[0])?, index(e[1])?)))
                    .collect()
            };
            let w = metropolis_weights(ids.len(), &edges);
            ids.iter()
                .zip(&w[0])
                .filter(|(_, w)| **w > 0.0)
                .map(|(&id, &w)| (id, w))
                .collect()
        }
    }
}

/// Runs `methods` on one run's data, scan by scan. With `all_sensors`, every
/// sensor's local LMB is run and its estimates kept (for plots); otherwise
/// only what the methods need.
pub fn run_methods_by_scan(
    scenario: &Scenario,
    data: &RunData,
    methods: &[Method],
    run: u64,
    all_sensors: bool,
) -> Result<RunOutput, EvalError> {
    let ids: Vec<u32> = data.sensors.iter().map(|(id, _)| *id).collect();
    if ids.is_empty() {
        return Err(EvalError::NoSensor);
    }
    let mut shared = Shared::new(scenario, &ids, methods, all_sensors)?;
    let mut runners = methods
        .iter()
        .map(|&m| Ok((m, runner(m, scenario, &ids)?)))
        .collect::<Result<Vec<_>, EvalError>>()?;
    let rule = scenario.report_rule();
    let lag = scenario.estimate.lag;
    let mut lagged: BTreeMap<Method, FixedLag> = BTreeMap::new();
    let mut out = RunOutput::default();
    for k in 0..data.scans {
        shared.step(scenario, data, k, run)?;
        if let Some(c) = &shared.consensus {
            out.disagreement.push(c.disagreement.clone());
        }
        if all_sensors {
            for (id, f) in &shared.lmb.filters {
                out.sensors.entry(*id).or_default().push(f.estimates());
            }
        }
        for (m, r) in &mut runners {
            let estimates = match r.step(&shared, data, k, run)? {
                Posterior::Unlabeled(estimates) => estimates,
                Posterior::Labeled(tracks) => {
                    let estimates = rule.estimates(&tracks);
                    if lag > 0 {
                        let reporter = lagged.entry(*m).or_insert_with(|| scenario.fixed_lag());
                        if let Some(e) = reporter.push(data.time(k, scenario.motion.period), tracks.into_owned()) {
                            out.lagged.entry(*m).or_default().push(e);
                        }
                    }
                    estimates
                }
            };
            out.methods.entry(*m).or_default().push(estimates);
        }
    }
    for (m, reporter) in lagged {
        out.lagged.entry(m).or_default().extend(reporter.finish());
    }
    Ok(out)
}
