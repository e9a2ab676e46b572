//! The Gaussian-mixture PHD filter (Vo and Ma 2006) with measurement-driven
//! adaptive birth: the local filter of the GCI-PHD baseline.
//!
//! The intensity `D(x) = Σ_c w_c N(x; m_c, P_c)` integrates to the expected
//! number of targets. Birth follows the same rule as the LMB's adaptive birth:
//! each measurement proposes a component for the next scan with mass
//! `min(r_Bmax, λB (1 − r_U(z)) / Σ_ξ (1 − r_U(ξ)))`, where `r_U(z)` is the
//! share of z explained by the predicted intensity.

use serde::{Deserialize, Serialize};

use crate::models::{AdaptiveBirth, MotionModel, SensorModel, Transition};
use crate::numerics::gaussian::{Component, GmParams, Mixture, NumericError};
use crate::numerics::kalman::UpdateTerms;
use crate::types::{Estimate, Measurement};

use super::{Filter, FilterError, interval};

/// Parameters of the GM-PHD filter.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PhdParams {
    /// Mixture management of the intensity (more components than a track).
    pub mixture: GmParams,
    /// Adaptive birth.
    pub birth: AdaptiveBirth,
}

impl Default for PhdParams {
    fn default() -> Self {
        Self {
            mixture: GmParams {
                max_components: 100,
                ..GmParams::default()
            },
            birth: AdaptiveBirth::default(),
        }
    }
}

/// One sensor's GM-PHD filter.
#[derive(Clone, Debug)]
pub struct PhdFilter {
    motion: MotionModel,
    sensor: SensorModel,
    params: PhdParams,
    intensity: Mixture<4>,
    /// The time of the last scan (s); None before the first.
    time: Option<f64>,
    /// Births proposed by the last scan's reports, at that scan's time.
    proposed_births: Vec<Component<4>>,
}

impl PhdFilter {
    /// The time of the last scan (s); None before the first.
    pub fn time(&self) -> Option<f64> {
        self.time
    }

    pub fn new(motion: MotionModel, sensor: SensorModel, params: PhdParams) -> Self {
        Self {
            motion,
            sensor,
            params,
            intensity: Mixture::default(),
            time: None,
            proposed_births: Vec::new(),
        }
    }

    /// One scan over the interval `motion`: predict (`w⁺ = P_S^(Δt/Δ) w`,
    /// plus the proposed births predicted, their expected number scaled by
    /// Δt/Δ: births arrive at a constant rate), update
    /// `D'(x) = (1 − P_D) D⁺(x) + Σ_z P_D g(z|x) D⁺(x) / (κ + P_D ∫ g(z|·) D⁺)`,
    /// manage the mixture, and propose the births of the next scan.
    fn advance(&mut self, motion: &Transition, measurements: &[Measurement]) -> Result<(), NumericError> {
        let ps = motion.survival;
        let mut predicted = motion.predict_mixture(&self.intensity);
        predicted.components.iter_mut().for_each(|c| c.weight *= ps);
        let births = motion.predict_mixture(&Mixture::new(std::mem::take(&mut self.proposed_births)));
        predicted.components.extend(births.components.into_iter().map(|mut c| {
            c.weight *= motion.periods;
            c
        }));

        let sensor = &self.sensor;
        // P_D(m_c) per component: the scalar P_D without a field of view.
        let pd: Vec<f64> = predicted
            .components
            .iter()
            .map(|c| sensor.detection_probability_at(&c.mean))
            .collect();
        let terms: Vec<UpdateTerms<4, 2>> = predicted
            .components
            .iter()
            .map(|c| Ok(sensor.complete(sensor.innovation(&c.mean, &c.cov)?, &c.mean, &c.cov)))
            .collect::<Result<_, NumericError>>()?;

        let mut updated: Vec<Component<4>> = predicted
            .components
            .iter()
            .zip(&pd)
            .map(|(c, pd)| Component::new((1.0 - pd) * c.weight, c.mean, c.cov))
            .collect();
        let mut assigned = Vec::with_capacity(measurements.len());
        for z in measurements {
            let detections: Vec<Component<4>> = predicted
                .components
                .iter()
                .zip(&terms)
                .zip(&pd)
                .map(|((c, t), pd)| {
                    let (ll, _) = t.log_likelihood(z);
                    Component::new(pd * c.weight * ll.exp(), t.updated_mean(z), t.cov)
                })
                .collect();
            let explained: f64 = detections.iter().map(|c| c.weight).sum();
            let norm = sensor.clutter_density(z) + explained;
            assigned.push((explained / norm).min(1.0));
            updated.extend(detections.into_iter().map(|mut c| {
                c.weight /= norm;
                c
            }));
        }
        let mut intensity = Mixture::new(updated);
        intensity.manage_intensity(&self.params.mixture);
        self.intensity = intensity;

        let birth = &self.params.birth;
        self.proposed_births = measurements
            .iter()
            .zip(birth.existence(&assigned))
            .filter(|(_, w)| *w > 0.0)
            .map(|(z, w)| {
                let (mean, cov) = self.sensor.birth_density(birth, z);
                Component::new(w, mean, cov)
            })
            .collect();
        Ok(())
    }
}

impl Filter for PhdFilter {
    type Posterior = Mixture<4>;

    fn step(&mut self, scan: u32, time: f64, measurements: &[Measurement]) -> Result<&Mixture<4>, FilterError> {
        let motion = interval(&self.motion, self.time, scan, time)?;
        self.advance(&motion, measurements)
            .map_err(|cause| FilterError::Numeric { scan, cause })?;
        self.time = Some(time);
        Ok(&self.intensity)
    }

    /// The intensity `D`.
    fn posterior(&self) -> &Mixture<4> {
        &self.intensity
    }

    fn set_posterior(&mut self, intensity: Mixture<4>) {
        self.intensity = intensity;
    }

    fn set_posterior_at(&mut self, intensity: Mixture<4>, time: f64) {
        if let Some(last) = self.time {
            // Births keep their mass; their Gaussians move to `time`.
            let proposed = Mixture::new(std::mem::take(&mut self.proposed_births));
            self.proposed_births = self.motion.toward(time - last).predict_mixture(&proposed).components;
        }
        self.intensity = intensity;
        self.time = Some(time);
    }

    /// The `round(∫D)` heaviest components, as unlabeled estimates.
    fn estimates(&self) -> Vec<Estimate> {
        intensity_estimates(&self.intensity)
    }
}

/// A PHD intensity predicted over `dt` seconds without births (to a
/// fusion instant, docs/math.md section 18): each component's weight times
/// `P_S^(dt/Δ)`, its Gaussian moved by F(dt) with Q(dt) added; back for
/// `dt < 0` ([`MotionModel::toward`]); at `dt = 0` the intensity itself.
pub fn predict_intensity(intensity: &Mixture<4>, motion: &MotionModel, dt: f64) -> Mixture<4> {
    if dt == 0.0 || !dt.is_finite() {
        return intensity.clone();
    }
    let motion = motion.toward(dt);
    let mut out = motion.predict_mixture(intensity);
    out.components.iter_mut().for_each(|c| c.weight *= motion.survival);
    out
}

/// Estimates of a PHD intensity: the `round(∫D)` heaviest components.
pub fn intensity_estimates(intensity: &Mixture<4>) -> Vec<Estimate> {
    let count = intensity.total_weight().round() as usize;
    let mut order: Vec<&Component<4>> = intensity.components.iter().collect();
    order.sort_by(|a, b| b.weight.total_cmp(&a.weight));
    order
        .into_iter()
        .take(count)
        .map(|c| Estimate {
            label: None,
            existence: c.weight.min(1.0),
            state: c.mean,
            covariance: c.cov,
        })
        .collect()
}
