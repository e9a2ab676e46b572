//! The methods with sensors on their own clocks (docs/math.md section 18):
//! each sensor's filter steps at its own scan times, and the fusion runs at
//! the fusion instants `t_i = i · fusion.period`, on every input's latest
//! posterior at or before `t_i`, predicted to `t_i`.
//!
//! Events are taken in time order; a scan at exactly an instant comes
//! before it (its posterior is "at or before" the instant). Without I/O or
//! clock: the daemons' fusion at instants is checked against it.

use std::collections::BTreeMap;

use crate::filter::lag::FixedLag;
use crate::filter::phd::{intensity_estimates, predict_intensity};
use crate::filter::{Filter, LmbFilter, PhdFilter, predict_tracks};
use crate::fusion::consensus::as_local;
use crate::fusion::{ConsensusLabels, SensorIntensity, SensorPosterior, gci_gmb, gci_lmb, gci_lsm, gci_phd};
use crate::numerics::gaussian::Mixture;
use crate::types::{Estimate, RunData, Source, Track};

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

/// A fusion method at instants: its fusion and its consensus labels; with
/// `fusion.feedback`, its own local filters, which take its fused
/// posterior at each instant.
struct AtInstants {
    method: Method,
    fuse: LmbFusionFn,
    labels: ConsensusLabels,
    own: Option<Vec<LmbFilter>>,
    /// Per own filter, the next label of a fused track it did not hold.
    fresh: Vec<u32>,
}

/// A local method: the sensor (its index in the data) it reports, and
/// which of that sensor's filters.
#[derive(Clone, Copy)]
struct LocalAt {
    method: Method,
    sensor: usize,
    phd: bool,
}

/// The state of one run at instants: the sensors' filters (an LMB filter
/// each, and a GM-PHD filter each when a PHD method runs), the fusions
/// (with feedback, each with its own filters), and the fixed-lag
/// reporters of the labeled methods.
struct InstantsRun<'s> {
    scenario: &'s Scenario,
    run: u64,
    ids: Vec<u32>,
    weights: Vec<(u32, f64)>,
    filters: Vec<LmbFilter>,
    phd: Vec<PhdFilter>,
    locals: Vec<LocalAt>,
    fusions: Vec<AtInstants>,
    gci_phd: bool,
    /// GCI-PHD's own GM-PHD filters (feedback).
    phd_own: Option<Vec<PhdFilter>>,
    lagged: BTreeMap<Method, FixedLag>,
    out: RunOutput,
}

/// Runs `methods` on a run whose sensors keep their own clocks
/// (`data.clocks`): the local methods report at their sensor's scans, the
/// fusion methods at the fusion instants; `RunOutput::times` has each
/// method's times. With `all_sensors` every sensor's local estimates are
/// kept, at its own scans. With `estimate.lag` L > 0 the labeled methods'
/// fixed-lag estimates follow each method's own times (L of its steps).
pub fn run_methods_at_instants(
    scenario: &Scenario,
    data: &RunData,
    methods: &[Method],
    run: u64,
    all_sensors: bool,
) -> Result<RunOutput, EvalError> {
    let clocks = data.clocks.as_deref().ok_or(EvalError::NoSensor)?;
    if methods.iter().any(|m| matches!(m, Method::Consensus(_))) {
        return Err(EvalError::ConsensusOnOwnClocks);
    }
    let mut state = InstantsRun::new(scenario, data, methods, run)?;
    let instants = fusion_instants(scenario);
    // Instant i comes after the scans up to its cut t_i + ε, and is fused
    // at t_i.
    let cuts: Vec<f64> = instants.iter().map(|t| t + scenario.fusion_tolerance()).collect();
    for (t, event) in events(clocks, &cuts) {
        match event {
            Event::Scan { s, j } => state.scan(data, s, j, t, all_sensors)?,
            Event::Instant(i) => state.instant(i, instants[i])?,
        }
    }
    Ok(state.finish())
}

impl<'s> InstantsRun<'s> {
    fn new(scenario: &'s Scenario, data: &RunData, methods: &[Method], run: u64) -> Result<Self, EvalError> {
        let ids: Vec<u32> = data.sensors.iter().map(|(id, _)| *id).collect();
        let filters: Vec<LmbFilter> = ids
            .iter()
            .map(|&id| scenario.lmb_filter(id).ok_or(EvalError::UnknownSensor(id)))
            .collect::<Result<_, _>>()?;
        let gci_phd = methods.contains(&Method::GciPhd);
        let phd = if gci_phd || methods.contains(&Method::LocalPhd) {
            ids.iter()
                .map(|&id| scenario.phd_filter(id).ok_or(EvalError::UnknownSensor(id)))
                .collect::<Result<_, _>>()?
        } else {
            Vec::new()
        };
        // With feedback each fusion steps filters of its own, fresh ones.
        let feedback = scenario.fusion.feedback;
        let mut fusions = fusion_methods(methods);
        for f in fusions.iter_mut().filter(|_| feedback) {
            f.own = Some(filters.clone());
            f.fresh = vec![0; filters.len()];
        }
        Ok(Self {
            scenario,
            run,
            weights: fusion_weights(scenario, &ids),
            locals: local_methods(methods, &ids)?,
            ids,
            phd_own: (feedback && gci_phd).then(|| phd.clone()),
            filters,
            phd,
            fusions,
            gci_phd,
            lagged: BTreeMap::new(),
            out: RunOutput::default(),
        })
    }

    /// Method `m`'s estimates at `t`; with a lag, a labeled method's tracks
    /// also go to its fixed-lag reporter.
    fn report(&mut self, m: Method, t: f64, estimates: Vec<Estimate>, tracks: Option<Vec<Track>>) {
        if let Some(tracks) = tracks {
            let reporter = self.lagged.entry(m).or_insert_with(|| self.scenario.fixed_lag());
            if let Some(e) = reporter.push(t, tracks) {
                self.out.lagged.entry(m).or_default().push(e);
            }
        }
        self.out.methods.entry(m).or_default().push(estimates);
        self.out.times.entry(m).or_default().push(t);
    }

    /// Sensor `s` takes its scan `j` at `t`: its filters step, and its
    /// local methods report.
    fn scan(&mut self, data: &RunData, s: usize, j: usize, t: f64, all_sensors: bool) -> Result<(), EvalError> {
        let reports = &data.sensors[s].1[j];
        let failed = |cause| EvalError::Filter {
            run: self.run,
            sensor: self.ids[s],
            cause,
        };
        self.filters[s]
            .step(j as u32, t, &reports.measurements)
            .map_err(failed)?;
        if let Some(phd) = self.phd.get_mut(s) {
            phd.step(j as u32, t, &reports.measurements).map_err(failed)?;
        }
        for own in self.fusions.iter_mut().filter_map(|f| f.own.as_mut()) {
            own[s].step(j as u32, t, &reports.measurements).map_err(failed)?;
        }
        if let Some(own) = self.phd_own.as_mut() {
            own[s].step(j as u32, t, &reports.measurements).map_err(failed)?;
        }
        let locals: Vec<LocalAt> = self.locals.iter().filter(|l| l.sensor == s).copied().collect();
        for l in locals {
            if l.phd {
                let estimates = self.phd[s].estimates();
                self.report(l.method, t, estimates, None);
            } else {
                let tracks = self.lag().then(|| self.filters[s].posterior().to_vec());
                self.report(l.method, t, self.filters[s].estimates(), tracks);
            }
        }
        if all_sensors {
            self.out
                .sensors
                .entry(self.ids[s])
                .or_default()
                .push(self.filters[s].estimates());
        }
        Ok(())
    }

    /// Fusion instant `i` at `t`: every fusion method on the sensors'
    /// latest posteriors predicted to `t`.
    fn instant(&mut self, i: usize, t: f64) -> Result<(), EvalError> {
        let (scenario, run) = (self.scenario, self.run);
        let failed = |cause| EvalError::Fusion {
            run,
            scan: i as u32,
            cause,
        };
        let (shared, aged) = latest_posteriors(scenario, &self.ids, &self.filters, &self.weights, t);
        let mut reported = Vec::with_capacity(self.fusions.len());
        for f in &mut self.fusions {
            let own = f
                .own
                .as_ref()
                .map(|own| latest_posteriors(scenario, &self.ids, own, &self.weights, t).0);
            let inputs: Vec<SensorPosterior> = own
                .as_ref()
                .unwrap_or(&shared)
                .iter()
                .map(|(source, weight, tracks)| {
                    SensorPosterior::new(*source, *weight, tracks).seeing(scenario.coverage(*source))
                })
                .collect();
            let mut fused = (f.fuse)(&inputs, &scenario.fusion).map_err(failed)?;
            // An instant no input could serve says nothing of the tracks:
            // the labels carry over it (as in a fusion node).
            if !inputs.is_empty() {
                f.labels.assign(i as u32, &mut fused);
            }
            // Feedback: every filter goes on from the fused posterior at t,
            // each under its own labels.
            if let Some(own) = f.own.as_mut().filter(|_| !inputs.is_empty()) {
                for ((filter, &id), fresh) in own.iter_mut().zip(&self.ids).zip(&mut f.fresh) {
                    filter.set_posterior_at(as_local(&fused, Source::Sensor(id), fresh), t);
                }
            }
            let tracks: Vec<Track> = fused.into_iter().map(|f| f.track).collect();
            reported.push((f.method, tracks));
        }
        for (m, tracks) in reported {
            let estimates = scenario.report_rule().estimates(&tracks);
            let lagged = self.lag().then_some(tracks);
            self.report(m, t, estimates, lagged);
        }
        if self.gci_phd {
            let filters = self.phd_own.as_deref().unwrap_or(&self.phd);
            let (latest, _) = latest_intensities(scenario, &self.ids, filters, &self.weights, t);
            let inputs: Vec<SensorIntensity> = latest
                .iter()
                .map(|(source, weight, intensity)| SensorIntensity {
                    source: *source,
                    weight: *weight,
                    intensity,
                    coverage: scenario.coverage(*source),
                })
                .collect();
            let fused = gci_phd(&inputs, &scenario.fusion.phd_mixture).map_err(failed)?;
            let fed = !inputs.is_empty();
            for filter in self.phd_own.iter_mut().flatten().filter(|_| fed) {
                filter.set_posterior_at(fused.clone(), t);
            }
            self.report(Method::GciPhd, t, intensity_estimates(&fused), None);
        }
        self.out.left_out += aged as u64;
        Ok(())
    }

    /// Whether the labeled methods also report with a lag.
    fn lag(&self) -> bool {
        self.scenario.estimate.lag > 0
    }

    /// The output, with the last steps of each fixed-lag reporter.
    fn finish(mut self) -> RunOutput {
        for (m, reporter) in std::mem::take(&mut self.lagged) {
            self.out.lagged.entry(m).or_default().extend(reporter.finish());
        }
        self.out
    }
}

/// The local methods, the index of the sensor each reports, and whether
/// it is that sensor's PHD filter.
fn local_methods(methods: &[Method], ids: &[u32]) -> Result<Vec<LocalAt>, EvalError> {
    let first = *ids.first().ok_or(EvalError::NoSensor)?;
    methods
        .iter()
        .filter_map(|&method| {
            let (id, phd) = match method {
                Method::Local => (first, false),
                Method::LocalPhd => (first, true),
                Method::LocalOf(id) => (id, false),
                _ => return None,
            };
            Some(
                ids.iter()
                    .position(|&s| s == id)
                    .map(|sensor| LocalAt { method, sensor, phd })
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
                own: None,
                fresh: Vec::new(),
            })
        })
        .collect()
}

/// The latest posterior of each weighted sensor that has scanned, as
/// [`Latest`]s ([`at_instant`] then keeps, predicts and reweighs them).
fn latest_of<'a, F, P: ?Sized + 'a>(
    ids: &[u32],
    filters: &'a [F],
    weights: &[(u32, f64)],
    time: impl Fn(&F) -> Option<f64>,
    posterior: impl Fn(&'a F) -> &'a P,
) -> Vec<Latest<'a, Source, P>> {
    let by_id: BTreeMap<u32, &F> = ids.iter().copied().zip(filters).collect();
    weights
        .iter()
        .filter_map(|&(id, weight)| {
            let f = *by_id.get(&id)?;
            Some(Latest {
                key: Source::Sensor(id),
                weight,
                time: time(f)?,
                posterior: posterior(f),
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
    let latest = latest_of(ids, filters, weights, LmbFilter::time, Filter::posterior);
    at_instant(scenario, t, latest)
}

/// [`latest_posteriors`] of the sensors' GM-PHD filters.
fn latest_intensities(
    scenario: &Scenario,
    ids: &[u32],
    filters: &[PhdFilter],
    weights: &[(u32, f64)],
    t: f64,
) -> (Vec<(Source, f64, Mixture<4>)>, usize) {
    let latest = latest_of(ids, filters, weights, PhdFilter::time, Filter::posterior);
    intensities_at_instant(scenario, t, latest)
}

/// One input's latest posterior when a fusion instant is due: its tracks,
/// or a PHD intensity.
#[derive(Clone, Debug)]
pub struct Latest<'a, K, P: ?Sized = [Track]> {
    /// Whatever the caller tells its inputs by.
    pub key: K,
    pub weight: f64,
    /// The posterior's time τ ≤ t (s).
    pub time: f64,
    pub posterior: &'a P,
}

/// The inputs of an instant kept: those at most `fusion.max_age` old,
/// their weights renormalised over them (in input order); and how many
/// were left out.
fn kept<'a, K, P: ?Sized>(
    scenario: &Scenario,
    t: f64,
    latest: Vec<Latest<'a, K, P>>,
) -> (Vec<Latest<'a, K, P>>, usize) {
    let offered = latest.len();
    let mut kept: Vec<Latest<'_, K, P>> = latest
        .into_iter()
        .filter(|l| !scenario.fusion.max_age.is_some_and(|max| t - l.time > max))
        .collect();
    let total: f64 = kept.iter().map(|l| l.weight).sum();
    kept.iter_mut().for_each(|l| l.weight /= total);
    let left_out = offered - kept.len();
    (kept, left_out)
}

/// The inputs of the fusion at instant `t` (docs/math.md section 18): each
/// input's latest posterior predicted from τ to `t` with the scenario's
/// motion model ([`predict_tracks`]), left out when `t − τ` exceeds
/// `fusion.max_age`, the weights renormalised over those kept (in input
/// order, as a fusion node does over the inputs that arrived). Returns
/// `(key, weight, tracks at t)` and how many were left out. The in-process
/// run at instants and the daemons' fusion at instants both go through it.
pub fn at_instant<K>(scenario: &Scenario, t: f64, latest: Vec<Latest<'_, K>>) -> (Vec<(K, f64, Vec<Track>)>, usize) {
    let (kept, left_out) = kept(scenario, t, latest);
    let inputs = kept
        .into_iter()
        .map(|l| {
            let tracks = predict_tracks(l.posterior, &scenario.motion, t - l.time);
            (l.key, l.weight, tracks)
        })
        .collect();
    (inputs, left_out)
}

/// [`at_instant`] for GM-PHD intensities, each predicted to `t` by
/// [`predict_intensity`].
pub fn intensities_at_instant<K>(
    scenario: &Scenario,
    t: f64,
    latest: Vec<Latest<'_, K, Mixture<4>>>,
) -> (Vec<(K, f64, Mixture<4>)>, usize) {
    let (kept, left_out) = kept(scenario, t, latest);
    let inputs = kept
        .into_iter()
        .map(|l| {
            let intensity = predict_intensity(l.posterior, &scenario.motion, t - l.time);
            (l.key, l.weight, intensity)
        })
        .collect();
    (inputs, left_out)
}
