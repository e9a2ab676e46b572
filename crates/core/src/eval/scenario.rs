//! A scenario as the evaluation runs it: the models built, the parameters of
//! every algorithm, the targets and the seed. Built in code, or from a file
//! by [`crate::io::config`] (which owns the file format and its checks).

use crate::filter::lag::{EstimateParams, FixedLag, LagTooLong, MAX_LAG, ReportRule};
use crate::filter::{LmbFilter, LmbParams, PhdFilter, PhdParams};
use crate::fusion::{Coverage, FusionParams};
use crate::models::{BirthKind, BirthModel, Clock, MeasurementKind, MotionModel, Region, SensorModel};
use crate::types::{Source, TargetSpec};

use super::metrics::MetricParams;

/// A sensor of a scenario, with its model resolved.
#[derive(Clone, Debug, PartialEq)]
pub struct Sensor {
    /// Sensor id (from 1); also part of the sensor's random streams.
    pub id: u32,
    /// Position `[x, y]` (m), as the scenario gives it: the model's origin
    /// (range–bearing, field of view), drawn on plots.
    pub position: Option<[f64; 2]>,
    pub model: SensorModel,
    /// When it scans (the reference clock: every `motion.period` from 0).
    pub clock: Clock,
}

/// A scenario with its models built.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// Name used in outputs.
    pub name: String,
    /// Number of scans, one every `motion.period` seconds.
    pub scans: u32,
    /// Every random stream derives from it.
    pub seed: u64,
    /// Default number of Monte Carlo runs.
    pub runs: usize,
    pub region: Region,
    pub motion: MotionModel,
    pub sensors: Vec<Sensor>,
    pub targets: Vec<TargetSpec>,
    pub birth: BirthModel,
    pub filter: LmbParams,
    pub phd: PhdParams,
    pub metrics: MetricParams,
    pub fusion: FusionParams,
    /// Fixed-lag reporting (docs/math.md section 14).
    pub estimate: EstimateParams,
    /// `[consensus]`: the graph, rounds and weights of `--methods consensus`.
    pub consensus: Option<crate::fusion::network::ConsensusParams>,
}

impl Scenario {
    /// Whether every sensor scans on the reference clock and the fusion
    /// runs at every scan: the paper's setting, where scan k of every
    /// sensor is at k·Δ (docs/math.md section 18).
    pub fn synchronous(&self) -> bool {
        let period = self.motion.period;
        self.sensors.iter().all(|s| s.clock.is_reference(period)) && self.fusion.period.is_none_or(|p| p == period)
    }

    /// The fusion instants' period (s).
    pub fn fusion_period(&self) -> f64 {
        self.fusion.period.unwrap_or(self.motion.period)
    }

    /// ε (s), how long after an instant a posterior may be and serve it:
    /// `fusion.tolerance`, or by default five times the sensors' largest
    /// jitter σ (a jittered scan due on an instant lands within it), at
    /// most a quarter of the fusion period; 0 without jitter.
    pub fn fusion_tolerance(&self) -> f64 {
        self.fusion.tolerance.unwrap_or_else(|| {
            let jitter = self.sensors.iter().map(|s| s.clock.jitter_std).fold(0.0, f64::max);
            (5.0 * jitter).min(self.fusion_period() / 4.0)
        })
    }

    /// The end of a run (s): its scans' span, `scans · Δ`.
    pub fn horizon(&self) -> f64 {
        f64::from(self.scans) * self.motion.period
    }

    pub fn sensor(&self, id: u32) -> Option<&Sensor> {
        self.sensors.iter().find(|s| s.id == id)
    }

    /// The sensors' ids and positions in file order: the nodes of a
    /// `[consensus]` graph.
    pub fn sensor_layout(&self) -> (Vec<u32>, Vec<Option<[f64; 2]>>) {
        self.sensors.iter().map(|s| (s.id, s.position)).unzip()
    }

    /// What sensor `id` measures.
    pub fn measurement_kind(&self, id: u32) -> Option<MeasurementKind> {
        self.sensor(id).map(|s| s.model.kind)
    }

    /// Where an input could see: its sensor's field of view (another fusion
    /// node's consensus, or a sensor without one: everywhere).
    pub fn coverage(&self, source: Source) -> Coverage {
        match source {
            Source::Sensor(id) => self.sensor(id).map(|s| Coverage::of(&s.model)).unwrap_or_default(),
            Source::Fusion(_) => Coverage::Everywhere,
        }
    }

    /// Sensor `id`'s LMB filter, before its first scan.
    pub fn lmb_filter(&self, id: u32) -> Option<LmbFilter> {
        let s = self.sensor(id)?;
        Some(LmbFilter::new(
            self.motion.clone(),
            s.model.clone(),
            self.filter.clone(),
            self.birth.clone(),
        ))
    }

    /// How the labeled methods' posteriors are reported.
    pub fn report_rule(&self) -> ReportRule {
        ReportRule {
            threshold: self.filter.estimate_threshold,
            one_report: self.estimate.one_report,
        }
    }

    /// Reports every labeled method `lag` scans late (`estimate.lag`), at
    /// most [`MAX_LAG`].
    pub fn set_lag(&mut self, lag: usize) -> Result<(), LagTooLong> {
        if lag > MAX_LAG {
            return Err(LagTooLong(lag));
        }
        self.estimate.lag = lag;
        Ok(())
    }

    /// The fixed-lag reporter of one labeled method (`estimate.lag`).
    pub fn fixed_lag(&self) -> FixedLag {
        let adaptive = self.birth.kind == BirthKind::Adaptive;
        FixedLag::new(self.estimate.lag, self.motion.clone(), self.report_rule(), adaptive)
    }

    /// Sensor `id`'s GM-PHD filter, before its first scan.
    pub fn phd_filter(&self, id: u32) -> Option<PhdFilter> {
        let s = self.sensor(id)?;
        Some(PhdFilter::new(self.motion.clone(), s.model.clone(), self.phd.clone()))
    }
}
