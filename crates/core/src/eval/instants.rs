//! The methods with sensors on their own clocks (docs/math.md section 18):
//! each sensor's filter steps at its own scan times, and the fusion runs at
//! the fusion instants `t_i = i · fusion.period`, on every input's latest
//! posterior at or before `t_i`, predicted to `t_i`.
//!
//! Events are taken in time order; a scan at exactly an instant comes
//! before it (its posterior is "at or before" the instant). Without I/O or
//! clock: the daemons' fusion at instants is checked against it.

use std::collections::BTreeMap;

use crate::filter::{Filter, LmbFilter, predict_tracks};
use crate::fusion::{ConsensusLabels, SensorPosterior, gci_gmb, gci_lmb, gci_lsm};
use crate::types::{RunData, Source, Track};

use super::methods::{EvalError, LmbFusionFn, Method, RunOutput, fusion_weights};
use super::scenario::Scenario;

/// One thing that happens in a run: sensor `s` (its index in the data)
/// takes its scan `j`, or the fusion reaches instant `i`.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Event {
    Scan { s: usize, j: usize },
    Instant(usize),
}

/// The fusion instants of a run: `i · period` before the horizon.
pub fn fusion_instants(scenario: &Scenario) -> Vec<f64> {
    let (period, horizon) = (scenario.fusion_period(), scenario.horizon());
    (0..)
        .map(|i| f64::from(i) * period)
        .take_while(|&t| t < horizon)
        .collect()
}

/// Every scan of every sensor and every instant, in time order (scans
/// before an instant at the same time, sensors in data order).
fn events(clocks: &[Vec<f64>], instants: &[f64]) -> Vec<(f64, Event)> {
    let mut all: Vec<(f64, u8, Event)> = clocks
        .iter()
        .enumerate()
        .flat_map(|(s, times)| {
            times
                .iter()
                .enumerate()
                .map(move |(j, &t)| (t, 0, Event::Scan { s, j }))
        })
        .chain(instants.iter().enumerate().map(|(i, &t)| (t, 1, Event::Instant(i))))
        .collect();
    // Stable: equal keys keep sensor then scan order.
    all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    all.into_iter().map(|(t, _, e)| (t, e)).collect()
}

/// Which methods run at instants, and why one cannot yet.
fn supported(scenario: &Scenario, methods: &[Method]) -> Result<(), EvalError> {
    let refuse = |what: &str| Err(EvalError::NotAtInstants(what.to_string()));
    if scenario.fusion.feedback {
        return refuse("fusion.feedback");
    }
    if scenario.estimate.lag > 0 {
        return refuse("estimate.lag");
    }
    match methods.iter().find(|m| matches!(m, Method::LocalPhd | Method::GciPhd)) {
        Some(m) => refuse(&format!("the method {}", m.name())),
        None => Ok(()),
    }
}

/// A fusion method at instants: its fusion and its consensus labels.
struct AtInstants {
    method: Method,
    fuse: LmbFusionFn,
    labels: ConsensusLabels,
}

/// Runs `methods` on a run whose sensors keep their own clocks
/// (`data.clocks`): the local methods report at their sensor's scans, the
/// fusion methods at the fusion instants; `RunOutput::times` has each
/// method's times. With `all_sensors` every sensor's local estimates are
/// kept, at its own scans.
pub fn run_methods_at_instants(
    scenario: &Scenario,
    data: &RunData,
    methods: &[Method],
    run: u64,
    all_sensors: bool,
) -> Result<RunOutput, EvalError> {
    supported(scenario, methods)?;
    let clocks = data.clocks.as_deref().ok_or(EvalError::NoSensor)?;
    let ids: Vec<u32> = data.sensors.iter().map(|(id, _)| *id).collect();
    let mut filters: Vec<LmbFilter> = ids
        .iter()
        .map(|&id| scenario.lmb_filter(id).ok_or(EvalError::UnknownSensor(id)))
        .collect::<Result<_, _>>()?;
    let locals = local_methods(methods, &ids)?;
    let mut fusions = fusion_methods(methods);
    let weights = fusion_weights(scenario, &ids);
    let instants = fusion_instants(scenario);
    let rule = scenario.report_rule();
    let mut out = RunOutput::default();
    for (t, event) in events(clocks, &instants) {
        match event {
            Event::Scan { s, j } => {
                let reports = &data.sensors[s].1[j];
                filters[s]
                    .step(j as u32, t, &reports.measurements)
                    .map_err(|cause| EvalError::Filter {
                        run,
                        sensor: ids[s],
                        cause,
                    })?;
                for &(m, _) in locals.iter().filter(|(_, of)| *of == s) {
                    out.methods.entry(m).or_default().push(filters[s].estimates());
                    out.times.entry(m).or_default().push(t);
                }
                if all_sensors {
                    out.sensors.entry(ids[s]).or_default().push(filters[s].estimates());
                }
            }
            Event::Instant(i) => {
                let (latest, aged) = latest_posteriors(scenario, &ids, &filters, &weights, t);
                let inputs: Vec<SensorPosterior> = latest
                    .iter()
                    .map(|(source, weight, tracks)| {
                        SensorPosterior::new(*source, *weight, tracks).seeing(scenario.coverage(*source))
                    })
                    .collect();
                for f in &mut fusions {
                    let mut fused = (f.fuse)(&inputs, &scenario.fusion).map_err(|cause| EvalError::Fusion {
                        run,
                        scan: i as u32,
                        cause,
                    })?;
                    // An instant no input could serve says nothing of the
                    // tracks: the labels carry over it (as in a fusion node).
                    if !inputs.is_empty() {
                        f.labels.assign(i as u32, &mut fused);
                    }
                    let tracks: Vec<Track> = fused.into_iter().map(|f| f.track).collect();
                    out.methods.entry(f.method).or_default().push(rule.estimates(&tracks));
                    out.times.entry(f.method).or_default().push(t);
                }
                out.left_out += aged as u64;
            }
        }
    }
    Ok(out)
}

/// The local methods and the index of the sensor each reports.
fn local_methods(methods: &[Method], ids: &[u32]) -> Result<Vec<(Method, usize)>, EvalError> {
    let first = *ids.first().ok_or(EvalError::NoSensor)?;
    methods
        .iter()
        .filter_map(|&m| {
            let id = match m {
                Method::Local => first,
                Method::LocalOf(id) => id,
                _ => return None,
            };
            Some(
                ids.iter()
                    .position(|&s| s == id)
                    .map(|s| (m, s))
                    .ok_or(EvalError::NoLocalSensor(id)),
            )
        })
        .collect()
}

/// The fusion methods, each with its consensus labels.
fn fusion_methods(methods: &[Method]) -> Vec<AtInstants> {
    methods
        .iter()
        .filter_map(|&method| {
            let fuse: LmbFusionFn = match method {
                Method::GciLsm => gci_lsm,
                Method::GciLmb => gci_lmb,
                Method::GciGmb => gci_gmb,
                _ => return None,
            };
            Some(AtInstants {
                method,
                fuse,
                labels: ConsensusLabels::new(),
            })
        })
        .collect()
}

/// `(source, weight, posterior at t)` of every weighted sensor that has
/// scanned and whose last scan is at most `fusion.max_age` before `t`
/// ([`at_instant`]), and how many were left out for their age.
fn latest_posteriors(
    scenario: &Scenario,
    ids: &[u32],
    filters: &[LmbFilter],
    weights: &[(u32, f64)],
    t: f64,
) -> (Vec<(Source, f64, Vec<Track>)>, usize) {
    let by_id: BTreeMap<u32, &LmbFilter> = ids.iter().copied().zip(filters).collect();
    let latest = weights
        .iter()
        .filter_map(|&(id, weight)| {
            let f = by_id.get(&id)?;
            Some(Latest {
                key: Source::Sensor(id),
                weight,
                time: f.time()?,
                tracks: f.posterior(),
            })
        })
        .collect();
    at_instant(scenario, t, latest)
}

/// One input's latest posterior when a fusion instant is due.
#[derive(Clone, Debug)]
pub struct Latest<'a, K> {
    /// Whatever the caller tells its inputs by.
    pub key: K,
    pub weight: f64,
    /// The posterior's time τ ≤ t (s).
    pub time: f64,
    pub tracks: &'a [Track],
}

/// The inputs of the fusion at instant `t` (docs/math.md section 18): each
/// input's latest posterior predicted from τ to `t` with the scenario's
/// motion model ([`predict_tracks`]), left out when `t − τ` exceeds
/// `fusion.max_age`, the weights renormalised over those kept (in input
/// order, as a fusion node does over the inputs that arrived). Returns
/// `(key, weight, tracks at t)` and how many were left out. The in-process
/// run at instants and the daemons' fusion at instants both go through it.
pub fn at_instant<K>(scenario: &Scenario, t: f64, latest: Vec<Latest<'_, K>>) -> (Vec<(K, f64, Vec<Track>)>, usize) {
    let offered = latest.len();
    let kept: Vec<Latest<'_, K>> = latest
        .into_iter()
        .filter(|l| !scenario.fusion.max_age.is_some_and(|max| t - l.time > max))
        .collect();
    let left_out = offered - kept.len();
    let total: f64 = kept.iter().map(|l| l.weight).sum();
    let inputs = kept
        .into_iter()
        .map(|l| {
            let tracks = predict_tracks(l.tracks, &scenario.motion, t - l.time);
            (l.key, l.weight / total, tracks)
        })
        .collect();
    (inputs, left_out)
}
