//! The Monte Carlo evaluation, as a library function: simulate (or take
//! recorded) data, run every requested method scan by scan, score it against
//! the truth, and average over runs.
//!
//! Runs are independent and seeded from `(seed, run, sensor)`, so they are
//! computed in parallel with rayon and summed in run order: the result does
//! not depend on the number of threads.

use std::collections::BTreeMap;
use std::fmt;

use rayon::prelude::*;
use serde::Serialize;

use crate::config::{Scenario, Sensor};
use crate::fusion::{
    ConsensusLabels, FusedTrack, FusionError, SensorIntensity, SensorPosterior, WeightRule, gci_gmb, gci_lmb, gci_lsm,
    gci_phd, metropolis_weights,
};
use crate::lmb::{Estimate, FilterError, Label, LmbFilter, extract_estimates};
use crate::metrics::{Position, TrackHistory, ospa, ospa2};
use crate::phd::{PhdFilter, intensity_estimates};
use crate::sim::{ScanReports, StreamPurpose, Truth, simulate_sensor, stream};

/// A tracking or fusion method, by its command-line name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
pub enum Method {
    /// Sensor 1's own LMB filter.
    Local,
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

    pub fn name(self) -> &'static str {
        match self {
            Method::Local => "local",
            Method::LocalPhd => "local-phd",
            Method::GciLsm => "gci-lsm",
            Method::GciLmb => "gci-lmb",
            Method::GciGmb => "gci-gmb",
            Method::GciPhd => "gci-phd",
        }
    }

    /// Whether the method's estimates carry labels (OSPA(2) needs them).
    pub fn labeled(self) -> bool {
        !matches!(self, Method::LocalPhd | Method::GciPhd)
    }

    /// Whether the method fuses the local LMB posteriors.
    pub fn fuses_lmb(self) -> bool {
        matches!(self, Method::GciLsm | Method::GciLmb | Method::GciGmb)
    }

    /// Parses a comma-separated list such as `local,local-phd`.
    pub fn parse_list(text: &str) -> Result<Vec<Method>, String> {
        let mut out = Vec::new();
        for name in text.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let m = Method::ALL.into_iter().find(|m| m.name() == name).ok_or_else(|| {
                let known: Vec<_> = Method::ALL.iter().map(|m| m.name()).collect();
                format!("unknown method `{name}` (known: {})", known.join(", "))
            })?;
            if !out.contains(&m) {
                out.push(m);
            }
        }
        if out.is_empty() {
            return Err("no method given".into());
        }
        Ok(out)
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The data of one run: the truth, when known, and each sensor's reports.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunData {
    pub scans: usize,
    pub truth: Option<Truth>,
    /// `(sensor id, reports per scan)`, in the scenario's sensor order.
    pub sensors: Vec<(u32, Vec<ScanReports>)>,
}

/// Simulates run `run` of a scenario.
pub fn simulate_run(scenario: &Scenario, run: u64) -> RunData {
    let cfg = &scenario.config;
    let truth = Truth::generate(&cfg.targets, cfg.scans, &scenario.motion);
    let sensors = scenario
        .sensors
        .iter()
        .map(|s| (s.id, simulate_sensor_run(scenario, s, &truth, run)))
        .collect();
    RunData {
        scans: cfg.scans as usize,
        truth: Some(truth),
        sensors,
    }
}

/// One sensor's reports in run `run`, from its own random stream.
pub fn simulate_sensor_run(scenario: &Scenario, sensor: &Sensor, truth: &Truth, run: u64) -> Vec<ScanReports> {
    let mut rng = stream(scenario.config.seed, run, sensor.id as u64, StreamPurpose::Measurements);
    simulate_sensor(truth, &sensor.model, &mut rng)
}

/// Failure of one evaluation.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EvalError {
    #[error("run {run}, sensor {sensor}: {cause}")]
    Filter { run: u64, sensor: u32, cause: FilterError },
    #[error("run {run}, scan {scan}: fusion: {cause}")]
    Fusion { run: u64, scan: u32, cause: FusionError },
    #[error("sensor {0} of the data is not in the scenario")]
    UnknownSensor(u32),
    #[error("the data has no sensor")]
    NoSensor,
}

/// What one run produced: per method and per scan, the estimates; and each
/// sensor's local LMB estimates where they were computed.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunOutput {
    pub methods: BTreeMap<Method, Vec<Vec<Estimate>>>,
    pub sensors: BTreeMap<u32, Vec<Vec<Estimate>>>,
}

/// One filter per sensor, by sensor id.
#[derive(Clone)]
struct Bank<F>(Vec<(u32, F)>);

impl<F> Bank<F> {
    fn get(&self, id: u32) -> Option<&F> {
        self.0.iter().find(|(s, _)| *s == id).map(|(_, f)| f)
    }
}

type LmbBank = Bank<LmbFilter>;
type PhdBank = Bank<PhdFilter>;

impl Bank<LmbFilter> {
    fn new(scenario: &Scenario, ids: &[u32]) -> Result<Self, EvalError> {
        let cfg = &scenario.config;
        ids.iter()
            .map(|&id| {
                let s = scenario.sensor(id).ok_or(EvalError::UnknownSensor(id))?;
                let f = LmbFilter::new(
                    scenario.motion.clone(),
                    s.model.clone(),
                    cfg.filter.clone(),
                    cfg.birth.clone(),
                );
                Ok((id, f))
            })
            .collect::<Result<_, _>>()
            .map(Self)
    }

    fn step(&mut self, data: &RunData, k: usize, run: u64) -> Result<(), EvalError> {
        for (id, f) in &mut self.0 {
            f.step(k as u32, &data.reports(*id)[k].measurements)
                .map_err(|cause| EvalError::Filter {
                    run,
                    sensor: *id,
                    cause,
                })?;
        }
        Ok(())
    }

    fn posteriors<'a>(&'a self, weights: &[(u32, f64)]) -> Vec<SensorPosterior<'a>> {
        weights
            .iter()
            .filter_map(|&(id, weight)| {
                Some(SensorPosterior {
                    sensor: id,
                    weight,
                    tracks: self.get(id)?.posterior(),
                })
            })
            .collect()
    }

    fn feed_back(&mut self, fused: &[FusedTrack]) {
        let tracks: Vec<_> = fused.iter().map(|f| f.track.clone()).collect();
        self.0.iter_mut().for_each(|(_, f)| f.set_posterior(tracks.clone()));
    }
}

impl Bank<PhdFilter> {
    fn intensities<'a>(&'a self, weights: &[(u32, f64)]) -> Vec<SensorIntensity<'a>> {
        weights
            .iter()
            .filter_map(|&(id, weight)| {
                Some(SensorIntensity {
                    sensor: id,
                    weight,
                    intensity: self.get(id)?.intensity(),
                })
            })
            .collect()
    }

    fn new(scenario: &Scenario, ids: &[u32]) -> Result<Self, EvalError> {
        ids.iter()
            .map(|&id| {
                let s = scenario.sensor(id).ok_or(EvalError::UnknownSensor(id))?;
                Ok((
                    id,
                    PhdFilter::new(scenario.motion.clone(), s.model.clone(), scenario.config.phd.clone()),
                ))
            })
            .collect::<Result<_, _>>()
            .map(Self)
    }

    fn step(&mut self, data: &RunData, k: usize, run: u64) -> Result<(), EvalError> {
        for (id, f) in &mut self.0 {
            f.step(&data.reports(*id)[k].measurements)
                .map_err(|e| EvalError::Filter {
                    run,
                    sensor: *id,
                    cause: FilterError::Numeric {
                        scan: k as u32,
                        cause: e,
                    },
                })?;
        }
        Ok(())
    }
}

impl RunData {
    /// The reports of sensor `id` (which must be in the data).
    fn reports(&self, id: u32) -> &[ScanReports] {
        &self
            .sensors
            .iter()
            .find(|(s, _)| *s == id)
            .expect("ids come from the data")
            .1
    }
}

/// Fusion weights of the data's sensors: equal, or the Metropolis row of the
/// first sensor in the configured graph (sensors it does not hear get none).
pub fn fusion_weights(scenario: &Scenario, ids: &[u32]) -> Vec<(u32, f64)> {
    let f = &scenario.config.fusion;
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

/// Runs `methods` on one run's data. With `all_sensors`, every sensor's local
/// LMB is run and its estimates kept (for plots); otherwise only what the
/// methods need. The LMB-based fusion methods share one bank of local
/// filters, unless `fusion.feedback` is set: then each has its own, whose
/// priors it overwrites with its fused posterior every scan.
pub fn run_methods(
    scenario: &Scenario,
    data: &RunData,
    methods: &[Method],
    run: u64,
    all_sensors: bool,
) -> Result<RunOutput, EvalError> {
    let cfg = &scenario.config;
    let feedback = cfg.fusion.feedback;
    let ids: Vec<u32> = data.sensors.iter().map(|(id, _)| *id).collect();
    let first = *ids.first().ok_or(EvalError::NoSensor)?;
    let weights = fusion_weights(scenario, &ids);
    let fusing_lmb = methods.iter().any(|m| m.fuses_lmb());
    let shared_ids: Vec<u32> = if all_sensors || (fusing_lmb && !feedback) {
        ids.clone()
    } else if methods.contains(&Method::Local) {
        vec![first]
    } else {
        Vec::new()
    };
    let mut shared = LmbBank::new(scenario, &shared_ids)?;
    let mut own_lmb: BTreeMap<Method, LmbBank> = BTreeMap::new();
    if feedback {
        for &m in methods.iter().filter(|m| m.fuses_lmb()) {
            own_lmb.insert(m, LmbBank::new(scenario, &ids)?);
        }
    }
    let phd_ids: Vec<u32> = if methods.contains(&Method::GciPhd) && !feedback {
        ids.clone()
    } else if methods.contains(&Method::LocalPhd) {
        vec![first]
    } else {
        Vec::new()
    };
    let mut phds = PhdBank::new(scenario, &phd_ids)?;
    let mut own_phd = if feedback && methods.contains(&Method::GciPhd) {
        Some(PhdBank::new(scenario, &ids)?)
    } else {
        None
    };
    let mut consensus: BTreeMap<Method, ConsensusLabels> = BTreeMap::new();
    let threshold = cfg.filter.estimate_threshold;

    let mut out = RunOutput::default();
    for k in 0..data.scans {
        shared.step(data, k, run)?;
        phds.step(data, k, run)?;
        for bank in own_lmb.values_mut() {
            bank.step(data, k, run)?;
        }
        if let Some(bank) = own_phd.as_mut() {
            bank.step(data, k, run)?;
        }
        if all_sensors {
            for (id, f) in &shared.0 {
                out.sensors.entry(*id).or_default().push(f.estimates());
            }
        }
        for &m in methods {
            let estimates = match m {
                Method::Local => shared.get(first).map(LmbFilter::estimates).unwrap_or_default(),
                Method::LocalPhd => phds.get(first).map(PhdFilter::estimates).unwrap_or_default(),
                Method::GciLsm | Method::GciLmb | Method::GciGmb => {
                    let bank = own_lmb.get(&m).unwrap_or(&shared);
                    let inputs = bank.posteriors(&weights);
                    let fuse = match m {
                        Method::GciLsm => gci_lsm,
                        Method::GciLmb => gci_lmb,
                        _ => gci_gmb,
                    };
                    let mut fused = fuse(&inputs, &cfg.fusion).map_err(|cause| EvalError::Fusion {
                        run,
                        scan: k as u32,
                        cause,
                    })?;
                    consensus.entry(m).or_default().assign(k as u32, &mut fused);
                    if let Some(bank) = own_lmb.get_mut(&m) {
                        bank.feed_back(&fused);
                    }
                    let tracks: Vec<_> = fused.into_iter().map(|f| f.track).collect();
                    extract_estimates(&tracks, threshold)
                }
                Method::GciPhd => {
                    let bank = own_phd.as_ref().unwrap_or(&phds);
                    let inputs = bank.intensities(&weights);
                    let fused = gci_phd(&inputs, &cfg.fusion.phd_mixture).map_err(|cause| EvalError::Fusion {
                        run,
                        scan: k as u32,
                        cause,
                    })?;
                    let estimates = intensity_estimates(&fused);
                    if let Some(bank) = own_phd.as_mut() {
                        bank.0.iter_mut().for_each(|(_, f)| f.set_intensity(fused.clone()));
                    }
                    estimates
                }
            };
            out.methods.entry(m).or_default().push(estimates);
        }
    }
    Ok(out)
}

/// Scores of one method in one run, per scan.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Scores {
    pub ospa: Vec<f64>,
    pub cardinality: Vec<f64>,
    pub abs_cardinality_error: Vec<f64>,
    /// OSPA(2) per scan, for labeled methods.
    pub ospa2: Option<Vec<f64>>,
}

fn position(x: &crate::models::State) -> Position {
    Position::new(x[0], x[1])
}

/// Scores one method's estimates against the truth.
pub fn score(truth: &Truth, estimates: &[Vec<Estimate>], labeled: bool, scenario: &Scenario) -> Scores {
    let mp = &scenario.config.metrics;
    let (p, c) = (mp.ospa_order, mp.ospa_cutoff);
    let mut s = Scores::default();
    for (k, est) in estimates.iter().enumerate() {
        let truth_k: Vec<Position> = truth
            .scans
            .get(k)
            .map_or_else(Vec::new, |t| t.iter().map(|t| position(&t.state)).collect());
        let est_k: Vec<Position> = est.iter().map(|e| position(&e.state)).collect();
        s.ospa.push(ospa(&est_k, &truth_k, p, c));
        s.cardinality.push(est.len() as f64);
        s.abs_cardinality_error
            .push((est.len() as f64 - truth_k.len() as f64).abs());
    }
    if labeled {
        let mut tracks: BTreeMap<Label, TrackHistory> = BTreeMap::new();
        for (k, est) in estimates.iter().enumerate() {
            for e in est {
                if let Some(l) = e.label {
                    tracks.entry(l).or_default().insert(k, position(&e.state));
                }
            }
        }
        let mut true_tracks: BTreeMap<u32, TrackHistory> = BTreeMap::new();
        for (k, scan) in truth.scans.iter().enumerate() {
            for t in scan {
                true_tracks.entry(t.id).or_default().insert(k, position(&t.state));
            }
        }
        let est: Vec<TrackHistory> = tracks.into_values().collect();
        let tru: Vec<TrackHistory> = true_tracks.into_values().collect();
        s.ospa2 = Some(
            (0..estimates.len())
                .map(|k| ospa2(&est, &tru, k, mp.ospa2_window, p, c))
                .collect(),
        );
    }
    s
}

/// One method's figures averaged over the runs (per-scan means and overall).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MethodSummary {
    /// Mean OSPA over scans and runs (m); None without truth.
    pub mean_ospa: Option<f64>,
    /// Per-scan mean OSPA over the runs (m).
    pub ospa: Vec<f64>,
    /// Per-scan mean estimated cardinality.
    pub cardinality: Vec<f64>,
    /// Mean |estimated − true| cardinality over scans and runs.
    pub mean_abs_cardinality_error: Option<f64>,
    /// Mean OSPA(2) over scans and runs (m), for labeled methods.
    pub ospa2: Option<f64>,
}

/// The result of an evaluation.
#[derive(Clone, Debug, PartialEq)]
pub struct Evaluation {
    pub runs: usize,
    pub scans: usize,
    pub truth_cardinality: Option<Vec<usize>>,
    pub methods: BTreeMap<Method, MethodSummary>,
    /// Run 0's data and output, for the track plot and `estimates.jsonl`.
    pub first_data: RunData,
    pub first_output: RunOutput,
}

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        0.0
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

/// Sums per-scan vectors over runs, in run order, and divides by the count.
fn per_scan_mean<'a>(rows: impl Iterator<Item = &'a Vec<f64>>, scans: usize) -> Vec<f64> {
    let mut sum = vec![0.0; scans];
    let mut n = 0usize;
    for row in rows {
        sum.iter_mut().zip(row).for_each(|(s, v)| *s += v);
        n += 1;
    }
    sum.iter().map(|s| s / n.max(1) as f64).collect()
}

/// Summarises per-run scores (run order) into per-method figures.
fn summarise(
    methods: &[Method],
    runs: &[BTreeMap<Method, Scores>],
    scans: usize,
    has_truth: bool,
) -> BTreeMap<Method, MethodSummary> {
    methods
        .iter()
        .map(|&m| {
            let scores: Vec<&Scores> = runs.iter().map(|r| &r[&m]).collect();
            let ospa = per_scan_mean(scores.iter().map(|s| &s.ospa), scans);
            let ace = per_scan_mean(scores.iter().map(|s| &s.abs_cardinality_error), scans);
            let ospa2 = scores
                .iter()
                .map(|s| s.ospa2.as_ref())
                .collect::<Option<Vec<_>>>()
                .map(|rows| mean(&per_scan_mean(rows.into_iter(), scans)));
            let summary = MethodSummary {
                mean_ospa: has_truth.then(|| mean(&ospa)),
                ospa: if has_truth { ospa } else { Vec::new() },
                cardinality: per_scan_mean(scores.iter().map(|s| &s.cardinality), scans),
                mean_abs_cardinality_error: has_truth.then(|| mean(&ace)),
                ospa2: if has_truth { ospa2 } else { None },
            };
            (m, summary)
        })
        .collect()
}

/// Runs and scores one run's data; keeps the output when `keep` is set.
fn evaluate_run(
    scenario: &Scenario,
    data: &RunData,
    methods: &[Method],
    run: u64,
    keep: bool,
) -> Result<(BTreeMap<Method, Scores>, Option<RunOutput>), EvalError> {
    let output = run_methods(scenario, data, methods, run, keep)?;
    let empty = Truth::default();
    let truth = data.truth.as_ref().unwrap_or(&empty);
    let scores = output
        .methods
        .iter()
        .map(|(&m, est)| (m, score(truth, est, m.labeled(), scenario)))
        .collect();
    Ok((scores, keep.then_some(output)))
}

/// One run's scores, and its data and output when they are kept (run 0).
struct RunResult {
    scores: BTreeMap<Method, Scores>,
    kept: Option<(RunData, RunOutput)>,
}

/// The Monte Carlo evaluation of `methods` over `runs` simulated runs.
/// `on_run_done` is called once per finished run (from worker threads).
pub fn evaluate(
    scenario: &Scenario,
    runs: usize,
    methods: &[Method],
    on_run_done: &(dyn Fn() + Sync),
) -> Result<Evaluation, EvalError> {
    let results: Vec<RunResult> = (0..runs)
        .into_par_iter()
        .map(|run| {
            let data = simulate_run(scenario, run as u64);
            let (scores, output) = evaluate_run(scenario, &data, methods, run as u64, run == 0)?;
            on_run_done();
            Ok(RunResult {
                scores,
                kept: output.map(|o| (data, o)),
            })
        })
        .collect::<Result<_, EvalError>>()?;
    let scans = scenario.config.scans as usize;
    let mut scores = Vec::with_capacity(runs);
    let (mut first_data, mut first_output) = (RunData::default(), RunOutput::default());
    for r in results {
        scores.push(r.scores);
        if let Some((d, o)) = r.kept {
            (first_data, first_output) = (d, o);
        }
    }
    Ok(Evaluation {
        runs,
        scans,
        truth_cardinality: first_data.truth.as_ref().map(Truth::cardinality),
        methods: summarise(methods, &scores, scans, true),
        first_data,
        first_output,
    })
}

/// The same methods on one recorded run (truth used for scoring when present).
pub fn evaluate_recorded(scenario: &Scenario, data: RunData, methods: &[Method]) -> Result<Evaluation, EvalError> {
    let (scores, output) = evaluate_run(scenario, &data, methods, 0, true)?;
    let has_truth = data.truth.is_some();
    Ok(Evaluation {
        runs: 1,
        scans: data.scans,
        truth_cardinality: data.truth.as_ref().map(Truth::cardinality),
        methods: summarise(methods, &[scores], data.scans, has_truth),
        first_data: data,
        first_output: output.unwrap_or_default(),
    })
}
