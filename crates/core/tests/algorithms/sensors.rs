//! The range–bearing sensor and fields of view (docs/math.md section 15):
//! the unscented and linearised updates against importance-sampled
//! posterior moments, the Jacobian against finite differences, bearing
//! wrapping across ±π, P_D and κ(z) inside, outside and on the edge, and
//! the simulated clutter against κ(z).

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

use crate::common::rng;
use labelfuse::eval::simulate_sensor;
use labelfuse::models::{FieldOfView, MeasurementKind, Nonlinear, Region, SensorModel};
use labelfuse::numerics::kalman::wrap_angle;
use labelfuse::types::{Measurement, State, StateCov, Truth, TruthPoint};
use nalgebra::{Matrix4, Vector2, Vector4};
use rand::RngExt;
use rand_distr::{Distribution, StandardNormal};

fn radar(origin: [f64; 2], nonlinear: Nonlinear) -> SensorModel {
    let region = Region {
        x: [-2000.0, 2000.0],
        y: [-2000.0, 2000.0],
    };
    let mut s = SensorModel::range_bearing(origin, (10.0, 0.01), 0.95, 20.0, region);
    s.nonlinear = nonlinear;
    s
}

/// One update of `N(m, P)` with `z`: the library's mean and covariance.
fn library_update(sensor: &SensorModel, m: &State, p: &StateCov, z: &Measurement) -> (State, StateCov, f64) {
    let inn = sensor.innovation(m, p).unwrap();
    let terms = sensor.complete(inn, m, p);
    let u = terms.apply(z);
    (u.mean, u.cov, u.log_likelihood)
}

/// The posterior mean and covariance of `N(m, P)` given `z` by importance
/// sampling from the prior (weights the exact likelihood, bearing wrapped),
/// and the evidence `p(z) = E[N(z; h(x), R)]`.
fn sampled_posterior(
    sensor: &SensorModel,
    m: &State,
    p: &StateCov,
    z: &Measurement,
    n: usize,
) -> (State, StateCov, f64) {
    let l = p.cholesky().unwrap().unpack();
    let mut r = rng(41);
    let (sr, st) = (sensor.r[(0, 0)].sqrt(), sensor.r[(1, 1)].sqrt());
    let mut samples = Vec::with_capacity(n);
    for _ in 0..n {
        let e = Vector4::from_fn(|_, _| StandardNormal.sample(&mut r));
        let x = m + l * e;
        let h = sensor.measure(&x);
        let (dr, dt) = ((z.x - h.x) / sr, wrap_angle(z.y - h.y) / st);
        let w = (-0.5 * (dr * dr + dt * dt)).exp() / (2.0 * PI * sr * st);
        samples.push((x, w));
    }
    let total: f64 = samples.iter().map(|s| s.1).sum();
    let mean = samples.iter().map(|(x, w)| x * *w).sum::<State>() / total;
    let cov = samples
        .iter()
        .map(|(x, w)| (x - mean) * (x - mean).transpose() * *w)
        .sum::<Matrix4<f64>>()
        / total;
    (mean, cov, total / n as f64)
}

fn prior(at: [f64; 2], position_std: f64) -> (State, StateCov) {
    let m = Vector4::new(at[0], at[1], 5.0, -3.0);
    let mut p = Matrix4::from_diagonal(&Vector4::new(
        position_std.powi(2),
        (0.7 * position_std).powi(2),
        100.0,
        100.0,
    ));
    // Position–velocity correlation, so the velocity is updated too.
    p[(0, 2)] = 0.5 * position_std * 10.0;
    p[(2, 0)] = p[(0, 2)];
    p[(1, 0)] = 0.3 * position_std * 0.7 * position_std;
    p[(0, 1)] = p[(1, 0)];
    (m, p)
}

#[test]
fn the_unscented_and_linearised_updates_match_sampled_posterior_moments() {
    // A target 1 km north-east of the radar, 30 m position spread: the
    // bearing's 0.01 rad is 10 m across, so the posterior is near Gaussian.
    for nonlinear in [Nonlinear::Ukf, Nonlinear::Ekf] {
        let sensor = radar([0.0, 0.0], nonlinear);
        let (m, p) = prior([700.0, 700.0], 30.0);
        let truth = Vector4::new(720.0, 690.0, 0.0, 0.0);
        let z = sensor.measure(&truth) + Measurement::new(3.0, -0.004);
        let (mean, cov, ll) = library_update(&sensor, &m, &p, &z);
        let (mc_mean, mc_cov, evidence) = sampled_posterior(&sensor, &m, &p, &z, 400_000);
        for i in 0..4 {
            let sd = mc_cov[(i, i)].sqrt();
            assert!(
                (mean[i] - mc_mean[i]).abs() < 0.05 * sd + 0.2,
                "{nonlinear:?} mean[{i}] {} vs sampled {} (sd {sd})",
                mean[i],
                mc_mean[i]
            );
            for j in 0..4 {
                let scale = (mc_cov[(i, i)] * mc_cov[(j, j)]).sqrt();
                assert!(
                    (cov[(i, j)] - mc_cov[(i, j)]).abs() < 0.06 * scale,
                    "{nonlinear:?} cov[{i},{j}] {} vs sampled {}",
                    cov[(i, j)],
                    mc_cov[(i, j)]
                );
            }
        }
        // The predicted likelihood is the evidence p(z).
        assert!(
            (ll - evidence.ln()).abs() < 0.05,
            "{nonlinear:?} ln p(z) {ll} vs {}",
            evidence.ln()
        );
        assert!(cov.cholesky().is_some() && cov == cov.transpose());
    }
}

/// The unscented transform is second-order accurate: with a wide spread
/// (100 m at 600 m) its predicted range carries the curvature that the
/// linearisation's `h(m)` misses (E‖p − s‖ > ‖m − s‖), and its innovation
/// covariance is that of the sampled reports.
#[test]
fn the_unscented_moments_of_a_report_are_those_of_sampled_reports() {
    let (m, p) = prior([400.0, 450.0], 100.0);
    let sensor = radar([0.0, 0.0], Nonlinear::Ukf);
    let l = p.cholesky().unwrap().unpack();
    let mut r = rng(5);
    let n = 400_000;
    let centre = sensor.measure(&m);
    let offsets: Vec<Vector2<f64>> = (0..n)
        .map(|_| {
            let x = m + l * Vector4::from_fn(|_, _| StandardNormal.sample(&mut r));
            let z = sensor.measure(&x);
            Vector2::new(z.x - centre.x, wrap_angle(z.y - centre.y))
        })
        .collect();
    let mean = offsets.iter().sum::<Vector2<f64>>() / n as f64;
    let cov = offsets
        .iter()
        .map(|d| (d - mean) * (d - mean).transpose())
        .sum::<nalgebra::Matrix2<f64>>()
        / n as f64
        + sensor.r;
    let inn = sensor.innovation(&m, &p).unwrap();
    let ukf = Vector2::new(inn.predicted.x - centre.x, wrap_angle(inn.predicted.y - centre.y));
    // The curvature: about σ²/2ρ of range; the UT within 1 m of it.
    assert!(mean.x > 3.0, "sampled range offset {}", mean.x);
    assert!(
        (ukf.x - mean.x).abs() < 1.0,
        "UT range offset {} vs sampled {}",
        ukf.x,
        mean.x
    );
    assert!(
        (ukf.y - mean.y).abs() < 2e-3,
        "UT bearing offset {} vs sampled {}",
        ukf.y,
        mean.y
    );
    for i in 0..2 {
        let got = inn.innovation_var[i];
        assert!(
            (got - cov[(i, i)]).abs() < 0.1 * cov[(i, i)],
            "S[{i},{i}] {got} vs sampled {}",
            cov[(i, i)]
        );
    }
}

#[test]
fn the_jacobian_is_the_finite_difference_of_range_and_bearing() {
    let sensor = radar([120.0, -40.0], Nonlinear::Ekf);
    let mut r = rng(7);
    for _ in 0..50 {
        let x = Vector4::new(
            r.random_range(-2000.0..2000.0),
            r.random_range(-2000.0..2000.0),
            r.random_range(-20.0..20.0),
            r.random_range(-20.0..20.0),
        );
        let j = sensor.jacobian(&x);
        for k in 0..4 {
            let h = 1e-4;
            let (mut up, mut down) = (x, x);
            up[k] += h;
            down[k] -= h;
            let (zu, zd) = (sensor.measure(&up), sensor.measure(&down));
            let d = Vector2::new((zu.x - zd.x) / (2.0 * h), wrap_angle(zu.y - zd.y) / (2.0 * h));
            for row in 0..2 {
                assert!(
                    (j[(row, k)] - d[row]).abs() < 1e-6 * (1.0 + d[row].abs()),
                    "∂h{row}/∂x{k} at {x:?}: {} vs {}",
                    j[(row, k)],
                    d[row]
                );
            }
        }
    }
}

#[test]
fn a_target_due_west_is_updated_across_the_bearing_wrap() {
    for nonlinear in [Nonlinear::Ukf, Nonlinear::Ekf] {
        let sensor = radar([0.0, 0.0], nonlinear);
        // Predicted just above the −x axis (bearing π − 0.002), measured
        // just below it (bearing −π + 0.002): 4 mrad apart, not 2π.
        let m = Vector4::new(-1000.0, 2.0, 0.0, 0.0);
        let p = Matrix4::from_diagonal(&Vector4::new(400.0, 400.0, 25.0, 25.0));
        let z = Measurement::new(1000.0, -PI + 0.002);
        let inn = sensor.innovation(&m, &p).unwrap();
        let nu = inn.residual(&z);
        assert!(
            (nu.y - 0.004).abs() < 1e-3,
            "{nonlinear:?}: bearing innovation {}",
            nu.y
        );
        let (_, maha2) = inn.log_likelihood(&z);
        assert!(maha2 < 1.0, "{nonlinear:?}: νᵀS⁻¹ν = {maha2}");
        let (mean, _, _) = library_update(&sensor, &m, &p, &z);
        assert!(
            mean.x < -990.0 && mean.y < 2.0 && mean.y > -4.0,
            "{nonlinear:?}: {mean:?}"
        );
    }
    assert_eq!(wrap_angle(PI), PI);
    assert_eq!(wrap_angle(-PI), PI);
    assert!((wrap_angle(3.0 * PI + 0.1) - (-PI + 0.1)).abs() < 1e-12);
    assert!((wrap_angle(-7.0 * PI / 2.0) - FRAC_PI_2).abs() < 1e-12);
}

fn sector() -> FieldOfView {
    FieldOfView {
        min_range: 100.0,
        max_range: 1000.0,
        orientation: FRAC_PI_2,
        half_angle: FRAC_PI_4,
    }
}

#[test]
fn detection_and_clutter_are_the_field_of_views_inside_outside_and_on_its_edge() {
    let origin = [50.0, -20.0];
    let sensor = radar(origin, Nonlinear::Ukf).with_field_of_view(sector());
    let at = |range: f64, bearing: f64| {
        Vector4::new(
            origin[0] + range * bearing.cos(),
            origin[1] + range * bearing.sin(),
            0.0,
            0.0,
        )
    };
    let pd = |x: State| sensor.detection_probability_at(&x);
    assert_eq!(pd(at(500.0, FRAC_PI_2)), 0.95);
    assert_eq!(pd(at(500.0, FRAC_PI_2 + FRAC_PI_4 - 1e-9)), 0.95);
    assert_eq!(pd(at(500.0, FRAC_PI_2 + FRAC_PI_4 + 1e-6)), 0.0);
    assert_eq!(pd(at(500.0, -FRAC_PI_2)), 0.0);
    assert_eq!(pd(at(1000.0 - 1e-6, FRAC_PI_2)), 0.95);
    assert_eq!(pd(at(1000.0 + 1e-6, FRAC_PI_2)), 0.0);
    assert_eq!(pd(at(99.0, FRAC_PI_2)), 0.0);
    // κ(z) in range and bearing: λc over (max − min) · 2 half_angle inside.
    let inside = 20.0 / (900.0 * 2.0 * FRAC_PI_4);
    assert!((sensor.clutter_density(&Measurement::new(500.0, 1.6)) - inside).abs() < 1e-15);
    assert!(sensor.clutter_density(&Measurement::new(500.0, -1.6)) < 1e-6 * inside);
    assert!(sensor.clutter_density(&Measurement::new(1000.5, 1.6)) < 1e-6 * inside);
    // A position sensor with the same field of view: λc over its area.
    let mut position = SensorModel::position(5.0, 0.9, 20.0, sensor.region).with_field_of_view(sector());
    position.origin = origin;
    let area = FRAC_PI_4 * (1000.0_f64.powi(2) - 100.0_f64.powi(2));
    let p = at(400.0, 1.2);
    assert!((position.clutter_density(&Measurement::new(p.x, p.y)) - 20.0 / area).abs() < 1e-15);
    assert_eq!(position.detection_probability_at(&at(400.0, 0.0)), 0.0);
}

/// κ(z) integrates to λc over measurement space: a midpoint rule over
/// range and bearing for a radar that sees the whole region (its κ ∝ range
/// inside the region).
#[test]
fn the_clutter_density_of_a_radar_over_the_region_integrates_to_its_rate() {
    let sensor = radar([300.0, -500.0], Nonlinear::Ukf);
    let (nr, nt) = (2000, 2000);
    let max_range = 4000.0;
    let (dr, dt) = (max_range / nr as f64, 2.0 * PI / nt as f64);
    let mut total = 0.0;
    for i in 0..nr {
        for k in 0..nt {
            let z = Measurement::new((i as f64 + 0.5) * dr, -PI + (k as f64 + 0.5) * dt);
            total += sensor.clutter_density(&z) * dr * dt;
        }
    }
    assert!((total - 20.0).abs() < 0.05, "∫κ = {total}");
}

#[test]
fn simulated_reports_follow_the_field_of_view_and_the_clutter_density() {
    let origin = [0.0, 0.0];
    let sensor = radar(origin, Nonlinear::Ukf).with_field_of_view(sector());
    assert_eq!(sensor.kind, MeasurementKind::RangeBearing);
    // One target inside, one outside, over many scans.
    let inside = Vector4::new(0.0, 500.0, 0.0, 0.0);
    let outside = Vector4::new(0.0, -500.0, 0.0, 0.0);
    let scans = 4000;
    let truth = Truth {
        scans: (0..scans)
            .map(|_| {
                vec![
                    TruthPoint { id: 1, state: inside },
                    TruthPoint { id: 2, state: outside },
                ]
            })
            .collect(),
    };
    let reports = simulate_sensor(&truth, &sensor, &mut rng(3));
    let (mut detected, mut clutter, mut ranges, mut out_of_view) = (0, 0, Vec::new(), 0);
    for scan in &reports {
        for (z, origin) in scan.measurements.iter().zip(&scan.origins) {
            match origin {
                labelfuse::types::Origin::Target(1) => detected += 1,
                labelfuse::types::Origin::Target(_) => out_of_view += 1,
                _ => {
                    clutter += 1;
                    assert!(sector().contains_polar(z.x, z.y), "clutter at {z:?}");
                    assert!(z.y > -PI && z.y <= PI);
                    ranges.push(z.x);
                }
            }
        }
    }
    assert_eq!(out_of_view, 0);
    let pd = detected as f64 / scans as f64;
    assert!((pd - 0.95).abs() < 0.01, "P_D {pd}");
    let rate = clutter as f64 / scans as f64;
    assert!((rate - 20.0).abs() < 0.3, "λc {rate}");
    // Uniform in range: the mean is the midpoint, the spread (max − min)/√12.
    let mean = ranges.iter().sum::<f64>() / ranges.len() as f64;
    let sd = (ranges.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / ranges.len() as f64).sqrt();
    assert!(
        (mean - 550.0).abs() < 5.0 && (sd - 900.0 / 12f64.sqrt()).abs() < 5.0,
        "{mean} {sd}"
    );
}

/// Prior birth adds only the locations the sensor covers: one inside the
/// sector (north of the radar, in range) and one outside (south of it).
/// With no report the inside birth is a missed detection (its existence
/// falls to r_B(1 − P_D)/(1 − r_B P_D)); the outside one is not there at all,
/// where before it coasted at r_B.
#[test]
fn prior_birth_is_made_only_inside_the_field_of_view() {
    use labelfuse::filter::{Filter, LmbFilter, LmbParams};
    use labelfuse::models::{BirthLocation, BirthModel, MotionModel};
    let sensor = radar([0.0, 0.0], Nonlinear::Ukf).with_field_of_view(sector());
    let at = |position: [f64; 2]| BirthLocation {
        position,
        velocity: [0.0, 0.0],
        position_std: 10.0,
        velocity_std: 1.0,
        existence: 0.1,
    };
    let births = BirthModel::prior(vec![at([0.0, -500.0]), at([0.0, 500.0])]);
    assert!(!sensor.covers([0.0, -500.0]) && sensor.covers([0.0, 500.0]));
    let motion = MotionModel::constant_velocity(1.0, 1.0, 0.99);
    let mut filter = LmbFilter::new(motion, sensor.clone(), LmbParams::default(), births);
    let posterior = filter.step(0, 0.0, &[]).unwrap();
    let indices: Vec<u32> = posterior.iter().map(|t| t.label.index).collect();
    assert_eq!(indices, [1], "only the covered location's birth");
    let pd = sensor.detection_probability;
    let missed = 0.1 * (1.0 - pd) / (1.0 - 0.1 * pd);
    assert!((posterior[0].existence - missed).abs() < 1e-12);
}
