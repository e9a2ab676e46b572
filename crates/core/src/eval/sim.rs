//! Simulation: ground truth from a scenario's target list and each sensor's
//! measurements (detections with noise, Poisson clutter).
//!
//! Every random stream is a ChaCha8 generator seeded from
//! `(scenario seed, run, sensor, purpose)`, so a sensor's data is the same
//! whether it is simulated in one process, in a thread pool of any size, or in
//! its own sensor-node process.

use rand::seq::SliceRandom;
use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, Poisson};

use std::f64::consts::PI;

use crate::models::{FieldOfView, MeasurementKind, MotionModel, SensorModel};
use crate::numerics::kalman::wrap_angle;
/// Where it was first defined; it is plain data, in [`crate::types`].
pub use crate::types::TargetSpec;
use crate::types::{Measurement, Origin, RunData, ScanReports, State, Truth, TruthPoint};

use super::scenario::{Scenario, Sensor};

/// What a random stream is used for; part of its seed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u64)]
pub enum StreamPurpose {
    Measurements = 1,
    /// A sensor's scan-time jitter.
    Clock = 2,
}

/// The random stream for `(seed, run, sensor, purpose)`. The four words fill
/// ChaCha's 256-bit key, so distinct tuples give unrelated streams.
pub fn stream(seed: u64, run: u64, sensor: u64, purpose: StreamPurpose) -> ChaCha8Rng {
    let mut key = [0u8; 32];
    for (chunk, word) in key.chunks_exact_mut(8).zip([seed, run, sensor, purpose as u64]) {
        chunk.copy_from_slice(&word.to_le_bytes());
    }
    ChaCha8Rng::from_seed(key)
}

/// Ground truth of `scans` scans: straight-line motion (`x_{k+1} = F x_k`,
/// no process noise) of each target from its birth state.
pub fn generate_truth(targets: &[TargetSpec], scans: u32, motion: &MotionModel) -> Truth {
    let mut out = vec![Vec::new(); scans as usize];
    for (id, t) in targets.iter().enumerate() {
        let mut x = State::from_column_slice(&t.state);
        for k in t.born..t.dies.min(scans) {
            out[k as usize].push(TruthPoint {
                id: id as u32 + 1,
                state: x,
            });
            x = motion.f * x;
        }
    }
    Truth { scans: out }
}

/// The targets of `scenario` present at time `t` (s), on their straight
/// lines: a target is present from `(born − ½) · Δ` until before
/// `(dies − ½) · Δ`, at its birth state moved by `(t − born · Δ)` times its
/// velocity. At `t = k · Δ` this is the truth of scan k (to rounding:
/// [`generate_truth`] steps with F). A scenario says only that a target
/// born at scan b was absent at b − 1 and present at b; its appearance is
/// put halfway between, so that a sensor scanning in that interval may see
/// it (docs/math.md section 18), and likewise its death; a target that
/// `dies` at or past the last scan lives to the end of the run.
pub fn truth_at(scenario: &Scenario, t: f64) -> Vec<TruthPoint> {
    let period = scenario.motion.period;
    let from = |scan: u32| (f64::from(scan) - 0.5) * period;
    let until = |dies: u32| {
        if dies >= scenario.scans {
            f64::INFINITY
        } else {
            from(dies)
        }
    };
    scenario
        .targets
        .iter()
        .enumerate()
        .filter(|(_, s)| from(s.born) <= t && t < until(s.dies))
        .map(|(id, s)| {
            let tau = t - f64::from(s.born) * period;
            let [px, py, vx, vy] = s.state;
            TruthPoint {
                id: id as u32 + 1,
                state: State::new(px + vx * tau, py + vy * tau, vx, vy),
            }
        })
        .collect()
}

/// A recorded truth (its rows at the reference scans k·Δ) at each of
/// `times`: at t, the targets of the nearest scan k = ⌊t/Δ + ½⌋ moved by
/// their velocity over t − k·Δ (a row stands for the half period either
/// side of its scan, as [`truth_at`] places births and deaths; the last
/// row to the end of the run); none outside the run. For the truth of
/// straight lines ([`generate_truth`]) this is [`truth_at`] to rounding.
pub fn truth_rows_at_times(truth: &Truth, times: &[f64], period: f64) -> Truth {
    let scans = truth.scans.len();
    let at = |t: f64| -> Vec<TruthPoint> {
        let k = (t / period + 0.5).floor().min(scans as f64 - 1.0);
        if !(k >= 0.0 && t >= -0.5 * period && t < scans as f64 * period) {
            return Vec::new();
        }
        let dt = t - k * period;
        truth.scans[k as usize]
            .iter()
            .map(|p| {
                let [px, py, vx, vy] = [p.state[0], p.state[1], p.state[2], p.state[3]];
                TruthPoint {
                    id: p.id,
                    state: State::new(px + vx * dt, py + vy * dt, vx, vy),
                }
            })
            .collect()
    };
    Truth {
        scans: times.iter().map(|&t| at(t)).collect(),
    }
}

/// The truth of `scenario` at each of `times`.
pub fn truth_at_times(scenario: &Scenario, times: &[f64]) -> Truth {
    Truth {
        scans: times.iter().map(|&t| truth_at(scenario, t)).collect(),
    }
}

/// Reports of one sensor at every scan of `truth`: each present target is
/// detected with probability P_D(x) and measured with noise `N(0, R)`; a
/// Poisson(λc) number of clutter reports is spread uniformly over the region
/// (or as [`SensorModel::clutter_density`] says under a field of view or
/// for a range–bearing sensor); the reports of a scan are shuffled, as a
/// real sensor does not sort them by origin. `R` must be diagonal (the
/// paper's `σε² I₂`, or `diag(σr², σθ²)`). For the paper's sensor (a
/// position, no field of view) the random numbers are drawn in the order
/// they always were: P_D(x) is the scalar P_D, h(x) = H x, and clutter is
/// x then y uniform over the region.
pub fn simulate_sensor(truth: &Truth, sensor: &SensorModel, rng: &mut impl Rng) -> Vec<ScanReports> {
    let noise = [sensor.r[(0, 0)].sqrt(), sensor.r[(1, 1)].sqrt()]
        .map(|s| Normal::new(0.0, s).expect("a standard deviation is finite and non-negative"));
    let clutter =
        (sensor.clutter_rate > 0.0).then(|| Poisson::new(sensor.clutter_rate).expect("a positive clutter rate"));
    let bearing = sensor.kind == MeasurementKind::RangeBearing;
    truth
        .scans
        .iter()
        .map(|targets| {
            let mut reports: Vec<(Measurement, Origin)> = Vec::new();
            for t in targets {
                if rng.random::<f64>() < sensor.detection_probability_at(&t.state) {
                    let mut z = sensor.measure(&t.state) + Measurement::new(noise[0].sample(rng), noise[1].sample(rng));
                    if bearing {
                        z.y = wrap_angle(z.y);
                    }
                    reports.push((z, Origin::Target(t.id)));
                }
            }
            let n_clutter = clutter.map_or(0, |c| c.sample(rng) as usize);
            for _ in 0..n_clutter {
                reports.push((draw_clutter(sensor, rng), Origin::Clutter));
            }
            reports.shuffle(rng);
            let (measurements, origins) = reports.into_iter().unzip();
            ScanReports { measurements, origins }
        })
        .collect()
}

/// One clutter report from κ(z): uniform in range and bearing over a field of
/// view (range–bearing), uniform in area over it (position: the range's
/// density ∝ ρ), or uniform over the region in the plane.
fn draw_clutter(sensor: &SensorModel, rng: &mut impl Rng) -> Measurement {
    match (sensor.kind, sensor.field_of_view) {
        (MeasurementKind::RangeBearing, Some(f)) => {
            let range = rng.random_range(f.min_range..=f.max_range);
            Measurement::new(range, draw_bearing(&f, rng))
        }
        (MeasurementKind::Position, Some(f)) => {
            let (lo, hi) = (f.min_range.powi(2), f.max_range.powi(2));
            let range = rng.random_range(lo..=hi).sqrt();
            let bearing = draw_bearing(&f, rng);
            Measurement::new(
                sensor.origin[0] + range * bearing.cos(),
                sensor.origin[1] + range * bearing.sin(),
            )
        }
        (_, None) => {
            let region = sensor.region;
            let p = Measurement::new(
                rng.random_range(region.x[0]..=region.x[1]),
                rng.random_range(region.y[0]..=region.y[1]),
            );
            match sensor.kind {
                MeasurementKind::Position => p,
                MeasurementKind::RangeBearing => {
                    let (dx, dy) = (p.x - sensor.origin[0], p.y - sensor.origin[1]);
                    Measurement::new(dx.hypot(dy), dy.atan2(dx))
                }
            }
        }
    }
}

/// A bearing uniform over a field of view, wrapped to (−π, π].
fn draw_bearing(f: &FieldOfView, rng: &mut impl Rng) -> f64 {
    if f.half_angle >= PI {
        return wrap_angle(rng.random_range(-PI..=PI));
    }
    wrap_angle(f.orientation + rng.random_range(-f.half_angle..=f.half_angle))
}

/// Simulates run `run` of a scenario: the truth and every sensor's reports.
///
/// With sensors on their own clocks each sensor scans at its own times
/// (drawn from its own clock stream) and sees the targets where they are
/// then ([`truth_at`]); the run's truth stays at the reference scans.
pub fn simulate_run(scenario: &Scenario, run: u64) -> RunData {
    let truth = generate_truth(&scenario.targets, scenario.scans, &scenario.motion);
    if !scenario.synchronous() {
        let (sensors, clocks) = scenario
            .sensors
            .iter()
            .map(|s| {
                let (reports, times) = simulate_sensor_on_its_clock(scenario, s, run);
                ((s.id, reports), times)
            })
            .unzip();
        return RunData {
            scans: scenario.scans as usize,
            truth: Some(truth),
            sensors,
            times: None,
            first_scan: 0,
            clocks: Some(clocks),
        };
    }
    let sensors = scenario
        .sensors
        .iter()
        .map(|s| (s.id, simulate_sensor_run(scenario, s, &truth, run)))
        .collect();
    RunData {
        scans: scenario.scans as usize,
        truth: Some(truth),
        sensors,
        times: None,
        first_scan: 0,
        clocks: None,
    }
}

/// Sensor `sensor`'s scan times in run `run`, from its own clock stream.
pub fn sensor_times(scenario: &Scenario, sensor: &Sensor, run: u64) -> Vec<f64> {
    let mut rng = stream(scenario.seed, run, sensor.id as u64, StreamPurpose::Clock);
    sensor.clock.times(scenario.horizon(), &mut rng)
}

/// One sensor's reports in run `run` at its own scan times
/// ([`sensor_times`]), seeing the targets where they are then, and those
/// times: what [`simulate_run`] gives it, for a sensor node to run alone.
pub fn simulate_sensor_on_its_clock(scenario: &Scenario, sensor: &Sensor, run: u64) -> (Vec<ScanReports>, Vec<f64>) {
    let times = sensor_times(scenario, sensor, run);
    let seen = truth_at_times(scenario, &times);
    (simulate_sensor_run(scenario, sensor, &seen, run), times)
}

/// One sensor's reports in run `run`, from its own random stream.
pub fn simulate_sensor_run(scenario: &Scenario, sensor: &Sensor, truth: &Truth, run: u64) -> Vec<ScanReports> {
    let mut rng = stream(scenario.seed, run, sensor.id as u64, StreamPurpose::Measurements);
    simulate_sensor(truth, &sensor.model, &mut rng)
}
