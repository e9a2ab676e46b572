//! The labeled multi-Bernoulli (LMB) filter of one sensor (docs/math.md section 2).
//!
//! A posterior is a list of [`Track`]s, each a labeled Bernoulli component
//! `(ℓ, r, p)` with a Gaussian-mixture spatial density. One scan is
//! [`LmbFilter::step`]: predict the survivors, add the births, update through
//! the K best joint associations of every independent group, manage the
//! mixtures, truncate, and propose the adaptive births of the next scan.

use serde::{Deserialize, Serialize};

mod update;

pub use update::{Gated, Group, Marginals, Pair, UpdateOutput, gate, groups, marginals, posterior, update};

use crate::models::{BirthKind, BirthModel, MotionModel, Nonlinear, SensorModel, Transition};
use crate::numerics::gaussian::{GmParams, Mixture};
use crate::types::{Estimate, Label, Measurement, Track, extract_estimates};

use super::{Filter, FilterError, interval};

/// Parameters of the LMB filter.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LmbParams {
    /// Gaussian-mixture management of each track's density.
    pub mixture: GmParams,
    /// γt: tracks with an existence probability below this are dropped.
    pub truncation_threshold: f64,
    /// Tracks with an existence probability at or above this are reported.
    pub estimate_threshold: f64,
    /// K: joint associations kept per independent group (Murty).
    pub max_hypotheses: usize,
    /// Associations whose weight is below this fraction of the best one's are
    /// not enumerated (they could change no existence probability by more
    /// than K times this).
    pub min_hypothesis_weight: f64,
    /// Probability mass of the ellipsoidal gate; a pair whose innovation lies
    /// outside it for every component is treated as impossible.
    pub gate_probability: f64,
    /// Groups of more tracks than this take their association marginals
    /// from loopy belief propagation instead of the K best associations
    /// (docs/math.md section 2): in dense clutter wide births chain hundreds
    /// of tracks into one group, whose K best are neither affordable nor a
    /// good summary of its mass.
    pub exact_group_limit: usize,
    /// How a range–bearing report updates a component: `ukf` or `ekf`
    /// (docs/math.md section 15). Position sensors are linear and ignore it.
    pub nonlinear: Nonlinear,
}

impl Default for LmbParams {
    fn default() -> Self {
        Self {
            mixture: GmParams::default(),
            truncation_threshold: 1e-4,
            estimate_threshold: 0.5,
            max_hypotheses: 100,
            min_hypothesis_weight: 1e-9,
            gate_probability: 0.9999,
            exact_group_limit: 24,
            nonlinear: Nonlinear::Ukf,
        }
    }
}

impl LmbParams {
    /// Gate on the squared Mahalanobis distance: the χ² quantile with two
    /// degrees of freedom, `−2 ln(1 − P_G)` (closed form for 2-D measurements).
    pub fn gate_threshold(&self) -> f64 {
        if self.gate_probability >= 1.0 {
            f64::INFINITY
        } else {
            -2.0 * (1.0 - self.gate_probability).ln()
        }
    }
}

/// Tracks predicted `dt` seconds ahead with no births (docs/math.md
/// section 18): each survives with `P_S^(Δt/Δ)` and every component is
/// predicted with F(Δt), Q(Δt). For `dt < 0` (within a fusion instant's
/// tolerance) moved back by [`MotionModel::toward`]; at `dt = 0` the
/// tracks themselves.
pub fn predict_tracks(tracks: &[Track], motion: &MotionModel, dt: f64) -> Vec<Track> {
    if dt == 0.0 || !dt.is_finite() {
        return tracks.to_vec();
    }
    let motion = motion.toward(dt);
    tracks
        .iter()
        .map(|t| Track {
            label: t.label,
            existence: motion.survival * t.existence,
            density: motion.predict_mixture(&t.density),
        })
        .collect()
}

/// One sensor's LMB filter.
#[derive(Clone, Debug)]
pub struct LmbFilter {
    motion: MotionModel,
    sensor: SensorModel,
    params: LmbParams,
    birth: BirthModel,
    posterior: Vec<Track>,
    /// The time of the last scan (s); None before the first.
    time: Option<f64>,
    /// Adaptive births proposed by the last scan's measurements, at that
    /// scan's time: predicted with the survivors once the next scan's time
    /// is known.
    proposed_births: Vec<Track>,
}

impl LmbFilter {
    pub fn new(motion: MotionModel, sensor: SensorModel, params: LmbParams, birth: BirthModel) -> Self {
        Self {
            motion,
            sensor,
            params,
            birth,
            posterior: Vec::new(),
            time: None,
            proposed_births: Vec::new(),
        }
    }

    pub fn params(&self) -> &LmbParams {
        &self.params
    }

    /// The time of the last scan (s); None before the first.
    pub fn time(&self) -> Option<f64> {
        self.time
    }

    /// The posterior predicted to `time` (s, not before the last scan's):
    /// each track survives with `P_S^(Δt/Δ)` and its density is predicted
    /// with F(Δt), Q(Δt); nothing is born (births come with the sensor's
    /// scans). At the last scan's own time it is the posterior itself
    /// (docs/math.md section 18).
    pub fn posterior_at(&self, time: f64) -> Vec<Track> {
        match self.time {
            Some(last) => predict_tracks(&self.posterior, &self.motion, time - last),
            None => self.posterior.clone(),
        }
    }

    /// Prediction to scan `scan` over the interval `motion` since the last
    /// one: surviving tracks (`r⁺ = P_S^(Δt/Δ) r`, Kalman prediction of every
    /// component with F(Δt), Q(Δt)) followed by the births of that scan
    /// (prior birth: the locations inside the sensor's field of view, each
    /// with r_B over Δt; adaptive: the last scan's proposals, predicted).
    pub fn predict(&self, scan: u32, motion: &Transition) -> Vec<Track> {
        let ps = motion.survival;
        let mut tracks: Vec<Track> = self
            .posterior
            .iter()
            .map(|t| Track {
                label: t.label,
                existence: ps * t.existence,
                density: motion.predict_mixture(&t.density),
            })
            .collect();
        match self.birth.kind {
            BirthKind::Adaptive => tracks.extend(self.proposed_births.iter().map(|t| Track {
                label: t.label,
                existence: motion.per_interval(t.existence),
                density: motion.predict_mixture(&t.density),
            })),
            // Only where the sensor can see: a birth at a mean outside its
            // field of view could never be detected, only coast (math.md
            // section 15). The label keeps the location's index.
            BirthKind::Prior => tracks.extend(self.birth.locations.iter().enumerate().filter_map(|(i, loc)| {
                let (mean, cov) = loc.density();
                self.sensor.covers([mean[0], mean[1]]).then(|| Track {
                    label: Label::new(scan, i as u32),
                    existence: motion.per_interval(loc.existence),
                    density: Mixture::single(mean, cov),
                })
            })),
        }
        tracks
    }

    /// Adaptive births for scan `next_scan` from this scan's measurements,
    /// at this scan's time; proposals with `r_B < γt` are not created.
    fn propose_births(&self, next_scan: u32, measurements: &[Measurement], assigned: &[f64]) -> Vec<Track> {
        let abp = &self.birth.adaptive;
        let existence = abp.existence(assigned);
        measurements
            .iter()
            .zip(existence)
            .filter(|(_, r)| *r >= self.params.truncation_threshold)
            .enumerate()
            .map(|(index, (z, r))| {
                let (mean, cov) = self.sensor.birth_density(abp, z);
                Track {
                    label: Label::new(next_scan, index as u32),
                    existence: r,
                    density: Mixture::single(mean, cov),
                }
            })
            .collect()
    }
}

impl Filter for LmbFilter {
    type Posterior = [Track];

    /// One scan at `time` (s; the tracker step of Stone Soup's shape):
    /// predict over the interval since the last scan, update with
    /// `measurements`, manage the mixtures and truncate, and (adaptive
    /// birth) propose the births of scan `scan + 1`. A time not after the
    /// last scan's is refused ([`FilterError::Time`]).
    fn step(&mut self, scan: u32, time: f64, measurements: &[Measurement]) -> Result<&[Track], FilterError> {
        let motion = interval(&self.motion, self.time, scan, time)?;
        let predicted = self.predict(scan, &motion);
        let out = update(&predicted, measurements, &self.sensor, &self.params)
            .map_err(|cause| FilterError::Numeric { scan, cause })?;
        let gamma_t = self.params.truncation_threshold;
        self.posterior = out
            .tracks
            .into_iter()
            .filter(|t| t.existence >= gamma_t && !t.density.is_empty())
            .map(|mut t| {
                t.density.manage_density(&self.params.mixture);
                t
            })
            .collect();
        self.proposed_births = match self.birth.kind {
            BirthKind::Adaptive => self.propose_births(scan + 1, measurements, &out.assigned),
            BirthKind::Prior => Vec::new(),
        };
        self.time = Some(time);
        Ok(&self.posterior)
    }

    fn posterior(&self) -> &[Track] {
        &self.posterior
    }

    /// Replaces the posterior (e.g. with a fused one fed back as the prior of
    /// the next scan).
    fn set_posterior(&mut self, tracks: Vec<Track>) {
        self.posterior = tracks;
    }

    fn set_posterior_at(&mut self, tracks: Vec<Track>, time: f64) {
        if let Some(last) = self.time {
            // Births keep their rate; their densities move to `time`.
            let motion = self.motion.toward(time - last);
            for b in &mut self.proposed_births {
                b.density = motion.predict_mixture(&b.density);
            }
        }
        self.posterior = tracks;
        self.time = Some(time);
    }

    /// Tracks with `r ≥` the estimate threshold.
    fn estimates(&self) -> Vec<Estimate> {
        extract_estimates(&self.posterior, self.params.estimate_threshold)
    }
}
