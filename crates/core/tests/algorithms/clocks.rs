//! Sensors on their own clocks (docs/math.md section 18): a clock's scan
//! times, the truth at any time, a posterior predicted to an instant
//! against the closed forms, the keys' checks, and the run at fusion
//! instants against the scan-by-scan run when every clock is the reference.

use std::path::Path;

use labelfuse::eval::{
    Method, generate_truth, run_methods, simulate_run, truth_at, truth_at_times, truth_rows_at_times,
};
use labelfuse::filter::{Filter, LmbFilter, LmbParams, predict_tracks};
use labelfuse::io::config::parse_scenario;
use labelfuse::models::{BirthModel, Clock, MotionModel, Region, SensorModel};
use labelfuse::numerics::gaussian::Mixture;
use labelfuse::types::{Label, Measurement, Track};
use nalgebra::{Matrix4, Vector4};

use crate::common::rng;

fn bundled(name: &str) -> String {
    std::fs::read_to_string(Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../..")).join(name)).unwrap()
}

/// Scan j at offset + j·period, every one before the horizon and no more
/// (counted by brute force).
#[test]
fn a_clock_scans_at_its_offset_plus_periods_before_the_horizon() {
    for (period, offset, horizon) in [
        (0.8, 0.2, 65.0),
        (0.5, 0.0, 65.0),
        (1.3, 0.45, 65.0),
        (1.0, 0.0, 65.0),
        (0.7, 0.3, 0.3),
    ] {
        let clock = Clock {
            period,
            offset,
            jitter_std: 0.0,
        };
        let times = clock.times(horizon, &mut rng(1));
        let mut expected = Vec::new();
        let mut j = 0u32;
        while offset + f64::from(j) * period < horizon {
            expected.push(offset + f64::from(j) * period);
            j += 1;
        }
        assert_eq!(times, expected, "period {period}, offset {offset}");
    }
    assert_eq!(Clock::reference(1.0).times(65.0, &mut rng(1)).len(), 65);
}

/// Jittered times strictly increase, and their deviations from the due
/// times have mean 0 and the given standard deviation (20 000 draws: the
/// bounds are 5 standard errors).
#[test]
fn jitter_is_gaussian_about_the_due_times_and_keeps_the_order() {
    let clock = Clock {
        period: 0.5,
        offset: 0.1,
        jitter_std: 0.02,
    };
    let times = clock.times(10_000.0, &mut rng(7));
    assert_eq!(times.len(), 20_000);
    assert!(times.windows(2).all(|w| w[1] > w[0]));
    let dev: Vec<f64> = times.iter().enumerate().map(|(j, t)| t - clock.due(j)).collect();
    let n = dev.len() as f64;
    let mean = dev.iter().sum::<f64>() / n;
    let std = (dev.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    assert!(mean.abs() < 5.0 * 0.02 / n.sqrt(), "mean {mean}");
    assert!((std - 0.02).abs() < 5.0 * 0.02 / (2.0 * n).sqrt(), "std {std}");
}

/// The truth at k·Δ is scenario 2's truth of scan k; between scans each
/// target is on its line (F(τ) of the scan's state), and a target is
/// present from its birth time until before its death time.
#[test]
fn the_truth_at_any_time_is_on_the_targets_lines() {
    let scenario = parse_scenario(&bundled("config/scenarios/scenario2.toml"), Path::new("s2.toml")).unwrap();
    let period = scenario.motion.period;
    let truth = generate_truth(&scenario.targets, scenario.scans, &scenario.motion);
    for (k, scan) in truth.scans.iter().enumerate() {
        let at = truth_at(&scenario, k as f64 * period);
        assert_eq!(at.len(), scan.len(), "scan {k}");
        for (a, b) in at.iter().zip(scan) {
            assert_eq!(a.id, b.id);
            assert!((a.state - b.state).abs().max() < 1e-9, "scan {k}");
        }
        let tau = 0.3 * period;
        let moved = MotionModel::constant_velocity(tau, 0.0, 1.0).f;
        for (a, b) in truth_at(&scenario, k as f64 * period + tau).iter().zip(scan) {
            assert!((a.state - moved * b.state).abs().max() < 1e-9, "scan {k} + {tau}");
        }
    }
    // Target 1 (scans 0 to 54) vanishes halfway between scans 54 and 55;
    // target 3 appears halfway between 9 and 10 and, alive at the last
    // scan (64), lives to the end of the run.
    let present = |id: u32, time: f64| truth_at(&scenario, time).iter().any(|p| p.id == id);
    let half = |scan: u32| (f64::from(scan) - 0.5) * period;
    let (dies, born) = (scenario.targets[0].dies, scenario.targets[2].born);
    assert_eq!((dies, born, scenario.targets[2].dies, scenario.scans), (55, 10, 65, 65));
    assert!(present(1, half(dies) - 1e-9) && !present(1, half(dies)));
    assert!(!present(3, half(born) - 1e-9) && present(3, half(born)));
    assert!(present(3, 65.0 * period - 1e-9));
}

/// A recording's truth rows read at any time within the run are the
/// scenario's truth then: the same targets, on the same lines, births and
/// deaths at the same half periods.
#[test]
fn a_recorded_truth_at_any_time_is_the_scenarios() {
    let scenario = parse_scenario(&bundled("config/scenarios/scenario2.toml"), Path::new("s2.toml")).unwrap();
    let period = scenario.motion.period;
    let truth = generate_truth(&scenario.targets, scenario.scans, &scenario.motion);
    // Every half period and a step off each (the edges), to the end.
    let last = f64::from(scenario.scans) * period;
    let times: Vec<f64> = (0..2 * scenario.scans)
        .flat_map(|h| {
            let t = f64::from(h) * 0.5 * period;
            [t - 1e-7, t, t + 0.013 * period]
        })
        .filter(|&t| (0.0..last).contains(&t))
        .collect();
    let rows = truth_rows_at_times(&truth, &times, period);
    let lines = truth_at_times(&scenario, &times);
    for ((t, a), b) in times.iter().zip(&rows.scans).zip(&lines.scans) {
        let ids = |v: &[labelfuse::types::TruthPoint]| v.iter().map(|p| p.id).collect::<Vec<_>>();
        assert_eq!(ids(a), ids(b), "t = {t}");
        for (p, q) in a.iter().zip(b) {
            assert!((p.state - q.state).abs().max() < 1e-6, "t = {t}");
        }
    }
}

fn motion() -> MotionModel {
    MotionModel::constant_velocity(1.0, 2.0, 0.9)
}

/// A filter with one track after one scan at `t0`.
fn stepped(t0: f64) -> LmbFilter {
    let region = Region {
        x: [-1000.0, 1000.0],
        y: [-1000.0, 1000.0],
    };
    let sensor = SensorModel::position(5.0, 0.9, 1.0, region);
    let mut f = LmbFilter::new(motion(), sensor, LmbParams::default(), BirthModel::prior(Vec::new()));
    f.step(0, t0, &[]).unwrap();
    f.set_posterior(vec![Track {
        label: Label::new(0, 0),
        existence: 0.8,
        density: Mixture::single(Vector4::new(1.0, 2.0, 10.0, -4.0), Matrix4::identity() * 4.0),
    }]);
    f
}

/// Feedback at an instant: a posterior set at 0.4 s, after a scan at 0,
/// goes on as if it had been predicted there. Without process noise (the
/// paper's discretised Q does not compose over split intervals; F and
/// P_S^(dt/Δ) do) and without births (their rate is per interval), the
/// next scan (1.0 s) from `F(0.4)`-predicted tracks set at 0.4 s equals the
/// next scan from the same tracks set at 0 s.
#[test]
fn a_posterior_fed_back_at_an_instant_composes_with_the_next_scan() {
    let motion = || MotionModel::constant_velocity(1.0, 0.0, 0.9);
    let region = Region {
        x: [-1000.0, 1000.0],
        y: [-1000.0, 1000.0],
    };
    let sensor = SensorModel::position(5.0, 0.9, 1.0, region);
    let mut at0 = LmbFilter::new(motion(), sensor, LmbParams::default(), BirthModel::prior(Vec::new()));
    at0.step(0, 0.0, &[Measurement::new(100.0, 50.0)]).unwrap();
    let fused = vec![
        Track {
            label: Label::new(0, 7),
            existence: 0.8,
            density: Mixture::single(Vector4::new(1.0, 2.0, 10.0, -4.0), Matrix4::identity() * 4.0),
        },
        Track {
            label: Label::new(0, 8),
            existence: 0.6,
            density: Mixture::single(Vector4::new(14.0, -1.0, 2.0, 1.0), Matrix4::identity() * 9.0),
        },
    ];
    let mut at_instant = at0.clone();
    at0.set_posterior(fused.clone());
    at_instant.set_posterior_at(predict_tracks(&fused, &motion(), 0.4), 0.4);
    assert_eq!(at_instant.time(), Some(0.4));
    // The filter is at 0.4 s now: a scan at 0.3 s is not after it.
    assert!(at_instant.clone().step(1, 0.3, &[]).is_err());
    assert!(at0.clone().step(1, 0.3, &[]).is_ok());
    // Both targets near one report, and clutter: the association couples them.
    let z = [Measurement::new(11.0, -2.0), Measurement::new(500.0, 500.0)];
    let a = at0.step(1, 1.0, &z).unwrap().to_vec();
    let b = at_instant.step(1, 1.0, &z).unwrap().to_vec();
    assert_eq!(a.len(), 2);
    assert_eq!(a.len(), b.len());
    for (p, q) in a.iter().zip(&b) {
        assert_eq!(p.label, q.label);
        assert!((p.existence - q.existence).abs() < 1e-12, "{p:?} {q:?}");
        assert_eq!(p.density.components.len(), q.density.components.len());
        for (c, d) in p.density.components.iter().zip(&q.density.components) {
            assert!((c.mean - d.mean).abs().max() < 1e-9 && (c.cov - d.cov).abs().max() < 1e-9);
            assert!((c.weight - d.weight).abs() < 1e-12);
        }
    }
}

/// Predicted to an instant 0.35 s after its scan: r·P_S^0.35, the mean on
/// its line, F P Fᵀ + Q(0.35) from the written-out white-noise model; at
/// the scan's own time, the posterior itself.
#[test]
fn a_posterior_is_predicted_to_an_instant_by_the_closed_form() {
    let f = stepped(3.0);
    assert_eq!(f.posterior_at(3.0), f.posterior().to_vec());
    let dt = 0.35;
    let at = f.posterior_at(3.0 + dt);
    assert!((at[0].existence - 0.8 * 0.9f64.powf(dt)).abs() < 1e-15);
    let c = &at[0].density.components[0];
    assert!(
        (c.mean - Vector4::new(1.0 + 10.0 * dt, 2.0 - 4.0 * dt, 10.0, -4.0))
            .abs()
            .max()
            < 1e-12
    );
    let mut ff = Matrix4::identity();
    ff[(0, 2)] = dt;
    ff[(1, 3)] = dt;
    let s2 = 4.0;
    let mut q = Matrix4::zeros();
    for (p, v) in [(0, 2), (1, 3)] {
        q[(p, p)] = s2 * dt.powi(4) / 4.0;
        q[(p, v)] = s2 * dt.powi(3) / 2.0;
        q[(v, p)] = s2 * dt.powi(3) / 2.0;
        q[(v, v)] = s2 * dt * dt;
    }
    assert!(
        (c.cov - (ff * Matrix4::identity() * 4.0 * ff.transpose() + q))
            .abs()
            .max()
            < 1e-12
    );
}

/// A posterior a little after an instant, moved back to it (the
/// tolerance): the mean by F(−δ), the covariance F(−δ) P F(−δ)ᵀ + Q(δ)
/// (wider, not narrower), the existence kept.
#[test]
fn a_posterior_just_after_an_instant_is_moved_back_by_the_closed_form() {
    let f = stepped(3.0);
    let delta = 0.04;
    let at = f.posterior_at(3.0 - delta);
    assert_eq!(at[0].existence, 0.8);
    let c = &at[0].density.components[0];
    let expected = Vector4::new(1.0 - 10.0 * delta, 2.0 + 4.0 * delta, 10.0, -4.0);
    assert!((c.mean - expected).abs().max() < 1e-12);
    let mut back = Matrix4::identity();
    back[(0, 2)] = -delta;
    back[(1, 3)] = -delta;
    let ahead = MotionModel::constant_velocity(delta, 2.0, 0.9);
    let widened = back * Matrix4::identity() * 4.0 * back.transpose() + ahead.q;
    assert!((c.cov - widened).abs().max() < 1e-12);
    assert!(c.cov[(0, 0)] > 4.0 && c.cov.symmetric_eigen().eigenvalues.min() > 0.0);
}

/// A PHD intensity predicted to an instant: each weight times
/// P_S^(dt/Δ), each Gaussian as a track's is (the test above), at the
/// scan's own time the intensity itself.
#[test]
fn an_intensity_is_predicted_to_an_instant_by_the_closed_form() {
    use labelfuse::filter::phd::predict_intensity;
    let m = motion();
    let intensity = Mixture::new(vec![
        labelfuse::numerics::gaussian::Component::new(
            0.7,
            Vector4::new(1.0, 2.0, 10.0, -4.0),
            Matrix4::identity() * 4.0,
        ),
        labelfuse::numerics::gaussian::Component::new(0.2, Vector4::new(-5.0, 0.0, 0.0, 3.0), Matrix4::identity()),
    ]);
    assert_eq!(predict_intensity(&intensity, &m, 0.0), intensity);
    let dt = 0.35;
    let at = predict_intensity(&intensity, &m, dt);
    let tracks = stepped(3.0).posterior_at(3.0 + dt);
    let track = &tracks[0].density.components[0];
    for (c, w) in at.components.iter().zip([0.7, 0.2]) {
        assert!((c.weight - w * 0.9f64.powf(dt)).abs() < 1e-15);
    }
    // The first component is the track's Gaussian of the test above.
    assert!((at.components[0].mean - track.mean).abs().max() < 1e-12);
    assert!((at.components[0].cov - track.cov).abs().max() < 1e-12);
    let moved = MotionModel::constant_velocity(dt, 0.0, 1.0).f * intensity.components[1].mean;
    assert!((at.components[1].mean - moved).abs().max() < 1e-12);
}

/// A sensor's clock keys and the fusion's are checked with their key paths.
#[test]
fn clock_keys_out_of_range_are_refused_by_name() {
    let base = bundled("config/scenarios/async.toml");
    let refused = |from: &str, to: &str, expect: &str| {
        let text = base.replacen(from, to, 1);
        assert_ne!(text, base, "{from}");
        let e = parse_scenario(&text, Path::new("a.toml")).unwrap_err();
        let problems: Vec<String> = e.problems().iter().map(ToString::to_string).collect();
        assert!(problems.iter().any(|p| p.contains(expect)), "{expect}: {problems:?}");
    };
    refused(
        "offset = 0.2\n",
        "offset = 0.8\n",
        "sensors[1].offset: expected a time in [0, 0.8)",
    );
    refused(
        "jitter_std = 0.02            #",
        "jitter_std = 0.2            #",
        "sensors[0].jitter_std: expected 0 to 0.125",
    );
    refused("period = 1.3\n", "period = 0.0\n", "sensors[2].period");
    refused(
        "period = 1.0                 # s between",
        "period = -1.0                 # s between",
        "fusion.period",
    );
    refused(
        "period = 1.0                 # s between",
        "max_age = 1e9\nperiod = 1.0                 # s between",
        "fusion.max_age: expected at most 3600",
    );
    refused(
        "tolerance = 0.1 ",
        "tolerance = 0.5 ",
        "fusion.tolerance: expected seconds in [0, fusion.period / 2 = 0.5), found 0.5",
    );
    refused("tolerance = 0.1 ", "tolerance = -0.01 ", "fusion.tolerance");
    // A period so short that the run would hold more than 10⁶ scans.
    refused(
        "period = 0.8\n",
        "period = 1e-9\n",
        "sensors[1].period: expected at most 1000000 scans",
    );
    refused(
        "period = 1.0                 # s between",
        "period = 1e-5                 # s between",
        "fusion.period: expected at most 1000000 scans",
    );
    let scenario = parse_scenario(&base, Path::new("async.toml")).unwrap();
    assert!(!scenario.synchronous());
    let s2 = parse_scenario(&bundled("config/scenarios/scenario2-pbp.toml"), Path::new("s.toml")).unwrap();
    assert!(s2.synchronous());
}

/// The tolerance ε: as written; by default five times the largest jitter
/// σ, at most a quarter of the fusion period; 0 without jitter, so every
/// scenario without jitter is as before.
#[test]
fn the_tolerance_defaults_to_five_times_the_jitter() {
    let base = bundled("config/scenarios/async.toml");
    let tolerance = |text: &str| {
        parse_scenario(text, Path::new("async.toml"))
            .unwrap()
            .fusion_tolerance()
    };
    let line = base.lines().find(|l| l.starts_with("tolerance =")).unwrap();
    let unset = base.replace(line, "");
    assert_eq!(tolerance(&base), 0.1);
    assert_eq!(
        tolerance(&base.replace(line, "tolerance = 0.0")),
        0.0,
        "written, it is kept"
    );
    // σ = 0.02 s on every sensor: 0.1 s.
    assert_eq!(tolerance(&unset), 5.0 * 0.02);
    // One sensor at 0.03 s: the largest counts.
    let one = unset.replacen("jitter_std = 0.02", "jitter_std = 0.03", 1);
    assert!((tolerance(&one) - 0.15).abs() < 1e-15);
    // Capped at a quarter of an instant every 0.4 s.
    let fast = one.replace(
        "period = 1.0                 # s between",
        "period = 0.4                 # s between",
    );
    assert!((tolerance(&fast) - 0.1).abs() < 1e-15, "{}", tolerance(&fast));
    // No jitter: none.
    assert_eq!(tolerance(&unset.replace("jitter_std = 0.02", "jitter_std = 0.0")), 0.0);
    let s2 = parse_scenario(&bundled("config/scenarios/scenario2-pbp.toml"), Path::new("s.toml")).unwrap();
    assert_eq!(s2.fusion_tolerance(), 0.0);
}

/// With every sensor on the reference clock, the run at fusion instants
/// (each sensor's scans at k·Δ, instants at i·Δ) is the scan-by-scan run:
/// two code paths, the same estimates to 1e-9 for every method they share,
/// with a lag and with feedback too.
#[test]
fn at_instants_on_the_reference_clocks_is_the_scan_by_scan_run() {
    let mut scenario = parse_scenario(&bundled("config/scenarios/scenario2-pbp.toml"), Path::new("s.toml")).unwrap();
    let methods = [
        Method::Local,
        Method::LocalOf(3),
        Method::LocalPhd,
        Method::GciLsm,
        Method::GciLmb,
        Method::GciGmb,
        Method::GciPhd,
    ];
    for (run, lag, feedback) in [(0, 0, false), (1, 0, false), (2, 3, false), (3, 0, true), (4, 2, true)] {
        scenario.estimate.lag = lag;
        scenario.fusion.feedback = feedback;
        let by_scan = simulate_run(&scenario, run);
        let mut at_instants = by_scan.clone();
        let period = scenario.motion.period;
        at_instants.clocks = Some(
            by_scan
                .sensors
                .iter()
                .map(|(_, r)| (0..r.len()).map(|k| k as f64 * period).collect())
                .collect(),
        );
        let a = run_methods(&scenario, &by_scan, &methods, run, true).unwrap();
        let b = run_methods(&scenario, &at_instants, &methods, run, true).unwrap();
        assert!(a.times.is_empty() && !b.times.is_empty());
        assert_eq!(a.lagged.len(), if lag > 0 { 5 } else { 0 });
        assert_eq!(a.lagged.keys().collect::<Vec<_>>(), b.lagged.keys().collect::<Vec<_>>());
        let estimates = methods.iter().map(|m| (m, &a.methods[m], &b.methods[m]));
        let lagged = a.lagged.iter().map(|(m, e)| (m, e, &b.lagged[m]));
        for (m, ea, eb) in estimates.chain(lagged) {
            assert_eq!(ea.len(), eb.len(), "{m:?}");
            for (k, (x, y)) in ea.iter().zip(eb).enumerate() {
                assert_eq!(x.len(), y.len(), "{m:?}, run {run}, scan {k}");
                for (p, q) in x.iter().zip(y) {
                    assert_eq!(p.label, q.label, "{m:?}, run {run}, scan {k}");
                    assert!((p.state - q.state).abs().max() < 1e-9, "{m:?}, run {run}, scan {k}");
                    assert!((p.existence - q.existence).abs() < 1e-9);
                }
            }
        }
        assert_eq!(a.sensors, b.sensors);
    }
}

/// The bundled asynchronous scenario: each sensor's scans are its clock's,
/// strictly increasing, and the same seed gives the same data.
#[test]
fn the_async_scenario_simulates_each_sensor_on_its_clock() {
    let scenario = parse_scenario(&bundled("config/scenarios/async.toml"), Path::new("async.toml")).unwrap();
    let data = simulate_run(&scenario, 4);
    assert_eq!(data, simulate_run(&scenario, 4));
    let clocks = data.clocks.as_ref().unwrap();
    for ((id, reports), times) in data.sensors.iter().zip(clocks) {
        let clock = scenario.sensor(*id).unwrap().clock;
        assert_eq!(times.len(), clock.scans_before(scenario.horizon()), "sensor {id}");
        assert_eq!(reports.len(), times.len());
        assert!(times.windows(2).all(|w| w[1] > w[0]));
    }
    assert_eq!([clocks[0].len(), clocks[1].len(), clocks[2].len()], [130, 81, 50]);
}

/// Feedback on own clocks: each fusion's own filters go on from its fused
/// posterior at every instant, so the fusions change and the local filters
/// (the shared ones) do not; the fused posterior fed back keeps the targets.
#[test]
fn feedback_at_instants_changes_the_fusions_and_not_the_locals() {
    let mut scenario = parse_scenario(&bundled("config/scenarios/async.toml"), Path::new("async.toml")).unwrap();
    let data = simulate_run(&scenario, 0);
    let methods = [Method::LocalOf(3), Method::GciLsm, Method::GciPhd];
    let off = run_methods(&scenario, &data, &methods, 0, false).unwrap();
    scenario.fusion.feedback = true;
    let on = run_methods(&scenario, &data, &methods, 0, false).unwrap();
    assert_eq!(on.methods[&Method::LocalOf(3)], off.methods[&Method::LocalOf(3)]);
    for m in [Method::GciLsm, Method::GciPhd] {
        assert_ne!(on.methods[&m], off.methods[&m], "{m:?}");
        assert_eq!(on.times[&m], off.times[&m], "{m:?} at the same instants");
    }
    // Between the births and the deaths (12 to 24 s: three targets), the
    // consensus holds each of them.
    let truth = labelfuse::eval::truth_at_times(&scenario, &on.times[&Method::GciLsm]);
    for k in 12..24 {
        assert_eq!(
            on.methods[&Method::GciLsm][k].len(),
            truth.scans[k].len(),
            "instant {k}"
        );
    }
}

/// On own clocks every method runs, each at its own times: the locals at
/// their sensor's scans (the 0.5 s sensor's 130), the fusions at the 65
/// instants; with a lag, the labeled methods' lagged estimates at the same
/// times. GCI-LSM's count is the truth's within one at most instants;
/// GCI-PHD, which misses targets on its synchronous twin too (51 m there,
/// 200 runs), reports only targets that are there.
#[test]
fn every_method_and_the_lag_run_on_own_clocks() {
    let mut scenario = parse_scenario(&bundled("config/scenarios/async.toml"), Path::new("async.toml")).unwrap();
    scenario.estimate.lag = 2;
    let data = simulate_run(&scenario, 0);
    let methods = [Method::Local, Method::LocalPhd, Method::GciLsm, Method::GciPhd];
    let out = run_methods(&scenario, &data, &methods, 0, false).unwrap();
    for m in methods {
        let n = if matches!(m, Method::Local | Method::LocalPhd) {
            130
        } else {
            65
        };
        assert_eq!(out.methods[&m].len(), n, "{m:?}");
        assert_eq!(out.times[&m].len(), n, "{m:?}");
        let lagged = out.lagged.get(&m).map_or(0, Vec::len);
        assert_eq!(lagged, if m.labeled() { n } else { 0 }, "{m:?}");
    }
    let truth = truth_at_times(&scenario, &out.times[&Method::GciPhd]);
    let close = (out.methods[&Method::GciLsm].iter().zip(&truth.scans))
        .skip(2)
        .filter(|(e, t)| e.len().abs_diff(t.len()) <= 1)
        .count();
    assert!(close >= 55, "GCI-LSM: {close} of 63 instants");
    let (mut reported, mut instants) = (0, 0);
    for (i, (e, t)) in out.methods[&Method::GciPhd].iter().zip(&truth.scans).enumerate() {
        for x in e {
            let near = t.iter().any(|p| (p.state.xy() - x.state.xy()).norm() < 20.0);
            assert!(near, "instant {i}: {:?} is no target", x.state);
        }
        reported += e.len();
        instants += usize::from(!e.is_empty());
    }
    assert!(
        instants >= 40 && reported >= instants,
        "GCI-PHD: {reported} estimates at {instants} instants"
    );
}

/// All partial matchings of `rows` rows into `cols` columns (each row to a
/// distinct column or to none), by brute force.
fn partial_matchings(rows: usize, cols: usize) -> Vec<Vec<Option<usize>>> {
    let mut out = vec![Vec::new()];
    for _ in 0..rows {
        out = out
            .into_iter()
            .flat_map(|m: Vec<Option<usize>>| {
                let free: Vec<Option<usize>> = (0..cols).filter(|j| !m.contains(&Some(*j))).map(Some).collect();
                std::iter::once(None).chain(free).map(move |c| {
                    let mut next = m.clone();
                    next.push(c);
                    next
                })
            })
            .collect();
    }
    out
}

/// The matching with existence-dependent miss costs minimises
/// `Σ C_ij + Σ_unmatched m_i + Σ_unmatched m'_j` with `m = −(α/β) ln(1 − r)`
/// for rows and `−ln(1 − r)` for columns, each at most Γm/2, over pairs
/// below Γm: against every partial matching, on 300 random problems up to
/// 4 × 4 with random existences and some forbidden pairs.
#[test]
fn matching_by_existence_is_the_brute_force_optimum() {
    use labelfuse::fusion::{SparseCosts, match_sparse_by_existence};
    use rand::RngExt;
    let mut r = rng(11);
    for case in 0..300 {
        let (rows, cols) = (r.random_range(1..=4usize), r.random_range(1..=4usize));
        let (alpha, threshold) = (r.random_range(0.2..0.8), r.random_range(2.0..12.0));
        let r1: Vec<f64> = (0..rows).map(|_| r.random_range(0.0..0.9999)).collect();
        let r2: Vec<f64> = (0..cols).map(|_| r.random_range(0.0..0.9999)).collect();
        let dense: Vec<Vec<f64>> = (0..rows)
            .map(|_| {
                (0..cols)
                    .map(|_| {
                        if r.random_bool(0.2) {
                            f64::INFINITY
                        } else {
                            r.random_range(0.0..15.0)
                        }
                    })
                    .collect()
            })
            .collect();
        let miss1: Vec<f64> = r1
            .iter()
            .map(|&x| (-(alpha / (1.0 - alpha)) * (1.0 - x).ln()).min(threshold / 2.0))
            .collect();
        let miss2: Vec<f64> = r2.iter().map(|&x| (-(1.0 - x).ln()).min(threshold / 2.0)).collect();
        let objective = |m: &[Option<usize>]| -> f64 {
            let mut total = 0.0;
            for (i, c) in m.iter().enumerate() {
                total += match c {
                    Some(j) if dense[i][*j] < threshold => dense[i][*j],
                    Some(_) => f64::INFINITY,
                    None => miss1[i],
                };
            }
            total
                + (0..cols)
                    .filter(|j| !m.contains(&Some(*j)))
                    .map(|j| miss2[j])
                    .sum::<f64>()
        };
        let best = partial_matchings(rows, cols)
            .iter()
            .map(|m| objective(m))
            .fold(f64::INFINITY, f64::min);
        let pairs = match_sparse_by_existence(&SparseCosts::from_dense(&dense, cols), &r1, &r2, alpha, threshold);
        let mut chosen = vec![None; rows];
        for (i, j) in pairs {
            chosen[i] = Some(j);
        }
        let got = objective(&chosen);
        assert!(
            (got - best).abs() < 1e-9,
            "case {case}: {got} against the optimum {best}"
        );
    }
}

/// Section 18's normaliser of two single-detection tracks of different
/// ages: each is a ridge p − vτ_s = z_s (variance R) over the velocity
/// prior N(0, σ_v²), and ∫ p₁^½ p₂^½ = s²/(σ_v² + s²) · exp(−|v|²/(2(σ_v² +
/// s²))) with s² = R / Var(τ), Var(τ) = (τ₁ − τ₂)²/4; equal ages give 1.
#[test]
fn the_normaliser_of_ridges_of_different_ages_is_the_closed_form() {
    use labelfuse::fusion::gci::log_normaliser;
    let (r, sv) = (2.0, 10.0);
    let (p0, v0) = ([30.0, -20.0], [20.0, 15.0]);
    // Detected τ seconds before the instant, predicted to it without
    // process noise: state (px, py, vx, vy).
    let ridge = |tau: f64| {
        let mut cov = Matrix4::zeros();
        for axis in 0..2 {
            cov[(axis, axis)] = r + tau * tau * sv * sv;
            cov[(axis, axis + 2)] = tau * sv * sv;
            cov[(axis + 2, axis)] = tau * sv * sv;
            cov[(axis + 2, axis + 2)] = sv * sv;
        }
        let z = |axis: usize| p0[axis] - v0[axis] * tau;
        Mixture::single(Vector4::new(z(0), z(1), 0.0, 0.0), cov)
    };
    let speed2 = v0[0] * v0[0] + v0[1] * v0[1];
    for (t1, t2) in [(0.15, 0.51), (0.0, 0.8), (0.3, 1.3), (0.4, 0.4)] {
        let k = log_normaliser(&ridge(t1), &ridge(t2), 0.5, 0.5).unwrap().exp();
        let var_tau: f64 = (t1 - t2) * (t1 - t2) / 4.0;
        let expected = if var_tau == 0.0 {
            1.0
        } else {
            let s2 = r / var_tau;
            s2 / (sv * sv + s2) * (-speed2 / (2.0 * (sv * sv + s2))).exp()
        };
        assert!(
            (k - expected).abs() < 1e-9 * expected.max(1e-12),
            "τ = {t1}, {t2}: {k} vs {expected}"
        );
    }
}
