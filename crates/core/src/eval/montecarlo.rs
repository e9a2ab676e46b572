//! The Monte Carlo evaluation: run the methods on simulated (or recorded)
//! data, score them against the truth, and average over runs.
//!
//! Runs are independent and seeded from `(seed, run, sensor)`, so they are
//! computed in parallel with rayon and summed in run order: the result does
//! not depend on the number of threads.

use std::collections::{BTreeMap, HashMap};

use rayon::prelude::*;
use serde::Serialize;

use crate::types::{Estimate, Label, RunData, State, Truth};

use super::methods::{EvalError, Method, RunOutput};
use super::metrics::{
    OspaSplit, Position, TracksByScan, close_pairs, ospa_with_split_of_close_pairs, ospa2_of_close_pairs,
};
use super::run::run_methods;
use super::scenario::Scenario;
use super::sim::{simulate_run, truth_at_times, truth_rows_at_times};

/// Scores of one method in one run, per scan.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Scores {
    pub ospa: Vec<f64>,
    /// The OSPA of each scan by cause.
    pub ospa_split: Vec<OspaSplit>,
    pub cardinality: Vec<f64>,
    pub abs_cardinality_error: Vec<f64>,
    /// OSPA(2) per scan, for labeled methods.
    pub ospa2: Option<Vec<f64>>,
}

fn position(x: &State) -> Position {
    Position::new(x[0], x[1])
}

/// Scores one method's estimates against the truth.
pub fn score(truth: &Truth, estimates: &[Vec<Estimate>], labeled: bool, scenario: &Scenario) -> Scores {
    let mp = &scenario.metrics;
    let (p, c) = (mp.ospa_order, mp.ospa_cutoff);
    let mut s = Scores::default();
    // The close (estimate, true target) pairs of every scan serve the OSPA
    // and the OSPA(2) alike.
    let mut close_at = Vec::with_capacity(estimates.len());
    for (k, est) in estimates.iter().enumerate() {
        let truth_k: Vec<Position> = truth
            .scans
            .get(k)
            .map_or_else(Vec::new, |t| t.iter().map(|t| position(&t.state)).collect());
        let est_k: Vec<Position> = est.iter().map(|e| position(&e.state)).collect();
        let close = close_pairs(&est_k, &truth_k, c);
        let (ospa, split) = ospa_with_split_of_close_pairs(est_k.len(), truth_k.len(), &close, p, c);
        s.ospa.push(ospa);
        s.ospa_split.push(split);
        s.cardinality.push(est.len() as f64);
        s.abs_cardinality_error
            .push((est.len() as f64 - truth_k.len() as f64).abs());
        close_at.push(close);
    }
    if labeled {
        // Tracks numbered by first appearance; the map is only looked up.
        let mut number: HashMap<Label, usize> = HashMap::new();
        // Each estimate's track number (None: an unlabeled estimate, which
        // the OSPA(2) cannot follow).
        let numbers: Vec<Vec<Option<usize>>> = estimates
            .iter()
            .map(|est| {
                est.iter()
                    .map(|e| {
                        let next = number.len();
                        e.label.map(|l| *number.entry(l).or_insert(next))
                    })
                    .collect()
            })
            .collect();
        let est_scans: Vec<Vec<(usize, Position)>> = estimates
            .iter()
            .zip(&numbers)
            .map(|(est, nums)| {
                est.iter()
                    .zip(nums)
                    .filter_map(|(e, n)| n.map(|n| (n, position(&e.state))))
                    .collect()
            })
            .collect();
        let est = TracksByScan::from_scans(est_scans, number.len());
        let mut ids: HashMap<u32, usize> = HashMap::new();
        let tru_scans: Vec<Vec<(usize, Position)>> = (0..estimates.len())
            .map(|k| {
                truth.scans.get(k).map_or_else(Vec::new, |scan| {
                    scan.iter()
                        .map(|t| {
                            let next = ids.len();
                            (*ids.entry(t.id).or_insert(next), position(&t.state))
                        })
                        .collect()
                })
            })
            .collect();
        let tru = TracksByScan::from_scans(tru_scans, ids.len());
        let track_pairs: Vec<Vec<(usize, usize)>> = close_at
            .iter()
            .enumerate()
            .map(|(k, close)| {
                close
                    .iter()
                    .filter_map(|&(i, j, _)| Some((numbers[k][i]?, tru.track_at(k, j))))
                    .collect()
            })
            .collect();
        s.ospa2 = Some(ospa2_of_close_pairs(&est, &tru, &track_pairs, mp.ospa2_window, p, c));
    }
    s
}

/// One method's figures averaged over the runs (per-scan means and overall).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MethodSummary {
    /// Mean OSPA over scans and runs (m); None without truth.
    pub mean_ospa: Option<f64>,
    /// The mean OSPA by cause (m): localisation, missed targets, false
    /// tracks; None without truth.
    pub ospa_split: Option<OspaSplit>,
    /// Per-scan mean OSPA over the runs (m).
    pub ospa: Vec<f64>,
    /// Per-scan mean estimated cardinality.
    pub cardinality: Vec<f64>,
    /// Mean |estimated − true| cardinality over scans and runs.
    pub mean_abs_cardinality_error: Option<f64>,
    /// Mean OSPA(2) over scans and runs (m), for labeled methods.
    pub ospa2: Option<f64>,
    /// How the runs' mean OSPA spreads over the runs; None without truth.
    pub ospa_spread: Option<Spread>,
    /// Per scan, the 10 % and 90 % quantiles of the OSPA over the runs (m):
    /// the band of the OSPA figure.
    pub ospa_q10: Vec<f64>,
    pub ospa_q90: Vec<f64>,
}

/// The spread of one figure over Monte Carlo runs: standard deviation (with
/// the n − 1 denominator; 0 for one run) and the 10, 50 and 90 % quantiles.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Spread {
    pub std: f64,
    pub q10: f64,
    pub q50: f64,
    pub q90: f64,
}

impl Spread {
    /// The spread of `values` (at least one).
    pub fn of(values: &[f64]) -> Self {
        let m = mean(values);
        let n = values.len();
        let var = values.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / (n.max(2) - 1) as f64;
        let mut sorted = values.to_vec();
        sorted.sort_by(f64::total_cmp);
        Self {
            std: if n > 1 { var.sqrt() } else { 0.0 },
            q10: quantile(&sorted, 0.1),
            q50: quantile(&sorted, 0.5),
            q90: quantile(&sorted, 0.9),
        }
    }
}

/// The q-quantile of sorted values, interpolated linearly between the order
/// statistics at positions q·(n − 1) (Hyndman and Fan's definition 7, the
/// default of NumPy and R).
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    let Some(&last) = sorted.last() else {
        return f64::NAN;
    };
    let h = q * (sorted.len() - 1) as f64;
    let (i, frac) = (h.floor() as usize, h - h.floor());
    match sorted.get(i + 1) {
        Some(&next) => sorted[i] + frac * (next - sorted[i]),
        None => last,
    }
}

/// The result of an evaluation.
#[derive(Clone, Debug, PartialEq)]
pub struct Evaluation {
    pub runs: usize,
    pub scans: usize,
    pub truth_cardinality: Option<Vec<usize>>,
    pub methods: BTreeMap<Method, MethodSummary>,
    /// `estimate.lag` (0: none).
    pub lag: usize,
    /// With a lag, the labeled methods' fixed-lag figures.
    pub lagged: BTreeMap<Method, MethodSummary>,
    /// Run 0's data and output, for the track plot and `estimates.jsonl`.
    pub first_data: RunData,
    pub first_output: RunOutput,
    /// With `consensus`: each round's disagreement (the mean OSPA between
    /// every two nodes' estimates), averaged over the scans and runs.
    pub disagreement: Vec<f64>,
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
            // Every run has as many scores as the method has times: the
            // scans, or on their own clocks its sensor's scans or instants.
            let scans = scores.first().map_or(scans, |s| s.ospa.len());
            let ospa = per_scan_mean(scores.iter().map(|s| &s.ospa), scans);
            let ace = per_scan_mean(scores.iter().map(|s| &s.abs_cardinality_error), scans);
            let ospa2 = scores
                .iter()
                .map(|s| s.ospa2.as_ref())
                .collect::<Option<Vec<_>>>()
                .map(|rows| mean(&per_scan_mean(rows.into_iter(), scans)));
            let run_means: Vec<f64> = scores.iter().map(|s| mean(&s.ospa)).collect();
            let band = |q: f64| -> Vec<f64> {
                if !has_truth {
                    return Vec::new();
                }
                (0..scans)
                    .map(|k| {
                        let mut at_k: Vec<f64> = scores.iter().filter_map(|s| s.ospa.get(k).copied()).collect();
                        at_k.sort_by(f64::total_cmp);
                        quantile(&at_k, q)
                    })
                    .collect()
            };
            let summary = MethodSummary {
                ospa_spread: (has_truth && !run_means.is_empty()).then(|| Spread::of(&run_means)),
                ospa_q10: band(0.1),
                ospa_q90: band(0.9),
                mean_ospa: has_truth.then(|| mean(&ospa)),
                ospa_split: has_truth.then(|| {
                    let all: Vec<&OspaSplit> = scores.iter().flat_map(|s| &s.ospa_split).collect();
                    let avg = |f: fn(&OspaSplit) -> f64| mean(&all.iter().map(|s| f(s)).collect::<Vec<_>>());
                    OspaSplit {
                        localisation: avg(|s| s.localisation),
                        missed: avg(|s| s.missed),
                        false_tracks: avg(|s| s.false_tracks),
                    }
                }),
                ospa: if has_truth { ospa } else { Vec::new() },
                cardinality: per_scan_mean(scores.iter().map(|s| &s.cardinality), scans),
                mean_abs_cardinality_error: has_truth.then(|| mean(&ace)),
                ospa2: if has_truth { ospa2 } else { None },
            };
            (m, summary)
        })
        .collect()
}

/// One run's scores (and its lagged scores, with a lag).
type RunScores = (BTreeMap<Method, Scores>, BTreeMap<Method, Scores>);

/// Per round, the mean over the scans of each scan's disagreement.
fn disagreement_per_round(per_scan: &[Vec<f64>]) -> Vec<f64> {
    let rounds = per_scan.first().map_or(0, Vec::len);
    (0..rounds)
        .map(|l| mean(&per_scan.iter().map(|d| d[l]).collect::<Vec<_>>()))
        .collect()
}

/// Runs and scores one run's data; keeps the output when `keep` is set.
fn evaluate_run(
    scenario: &Scenario,
    data: &RunData,
    methods: &[Method],
    run: u64,
    (keep, recorded): (bool, bool),
) -> Result<(RunScores, Vec<f64>, Option<RunOutput>), EvalError> {
    let output = run_methods(scenario, data, methods, run, keep)?;
    let empty = Truth::default();
    let truth = data.truth.as_ref().unwrap_or(&empty);
    // On their own clocks, each method is scored at its own times (its
    // sensor's scans, or the fusion instants) against the truth then: the
    // scenario's targets on their lines when simulated, a recording's truth
    // rows moved on from their scan when recorded.
    let truth_then = |times: &[f64]| {
        if recorded {
            truth_rows_at_times(truth, times, scenario.motion.period)
        } else {
            truth_at_times(scenario, times)
        }
    };
    let score_all = |by: &BTreeMap<Method, Vec<Vec<Estimate>>>| {
        by.iter()
            .map(|(&m, est)| {
                let scored = match output.times.get(&m) {
                    Some(times) if data.truth.is_some() => score(&truth_then(times), est, m.labeled(), scenario),
                    _ => score(truth, est, m.labeled(), scenario),
                };
                (m, scored)
            })
            .collect()
    };
    let scores = (score_all(&output.methods), score_all(&output.lagged));
    let disagreement = disagreement_per_round(&output.disagreement);
    Ok((scores, disagreement, keep.then_some(output)))
}

/// One run's scores, and its data and output when they are kept (run 0).
struct RunResult {
    scores: RunScores,
    disagreement: Vec<f64>,
    kept: Option<(RunData, RunOutput)>,
}

/// The methods that have lagged figures: the labeled ones, with a lag.
fn lagged_methods(scenario: &Scenario, methods: &[Method]) -> Vec<Method> {
    if scenario.estimate.lag == 0 {
        return Vec::new();
    }
    methods.iter().copied().filter(|m| m.labeled()).collect()
}

/// The Monte Carlo evaluation of `methods` over `runs` simulated runs.
/// `on_run_done` is called once per finished run (from worker threads).
pub fn evaluate(
    scenario: &Scenario,
    runs: usize,
    methods: &[Method],
    on_run_done: &(dyn Fn() + Sync),
) -> Result<Evaluation, EvalError> {
    let methods = &Method::expand(methods, scenario);
    let results: Vec<RunResult> = (0..runs)
        .into_par_iter()
        .map(|run| {
            let data = simulate_run(scenario, run as u64);
            let (scores, disagreement, output) = evaluate_run(scenario, &data, methods, run as u64, (run == 0, false))?;
            on_run_done();
            Ok(RunResult {
                scores,
                disagreement,
                kept: output.map(|o| (data, o)),
            })
        })
        .collect::<Result<_, EvalError>>()?;
    let scans = scenario.scans as usize;
    let (mut scores, mut lagged) = (Vec::with_capacity(runs), Vec::with_capacity(runs));
    let (mut first_data, mut first_output) = (RunData::default(), RunOutput::default());
    let rounds: Vec<Vec<f64>> = results.iter().map(|r| r.disagreement.clone()).collect();
    let disagreement = disagreement_per_round(&rounds);
    for r in results {
        scores.push(r.scores.0);
        lagged.push(r.scores.1);
        if let Some((d, o)) = r.kept {
            (first_data, first_output) = (d, o);
        }
    }
    Ok(Evaluation {
        runs,
        scans,
        truth_cardinality: first_data.truth.as_ref().map(Truth::cardinality),
        methods: summarise(methods, &scores, scans, true),
        lag: scenario.estimate.lag,
        lagged: summarise(&lagged_methods(scenario, methods), &lagged, scans, true),
        first_data,
        first_output,
        disagreement,
    })
}

/// The same methods on one recorded run (truth used for scoring when present).
pub fn evaluate_recorded(scenario: &Scenario, data: RunData, methods: &[Method]) -> Result<Evaluation, EvalError> {
    let methods = &Method::expand(methods, scenario);
    let ((scores, lagged), disagreement, output) = evaluate_run(scenario, &data, methods, 0, (true, true))?;
    let has_truth = data.truth.is_some();
    Ok(Evaluation {
        runs: 1,
        scans: data.scans,
        truth_cardinality: data.truth.as_ref().map(Truth::cardinality),
        methods: summarise(methods, &[scores], data.scans, has_truth),
        lag: scenario.estimate.lag,
        lagged: summarise(&lagged_methods(scenario, methods), &[lagged], data.scans, has_truth),
        first_data: data,
        first_output: output.unwrap_or_default(),
        disagreement,
    })
}
