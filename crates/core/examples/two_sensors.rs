//! Two sensors watch one target; each runs its own LMB filter, and GCI-LSM
//! fuses their posteriors scan by scan. Built in code, no files.
use labelfuse::eval::sim::{StreamPurpose, TargetSpec, generate_truth, simulate_sensor, stream};
use labelfuse::filter::{Filter, LmbFilter, LmbParams};
use labelfuse::fusion::{FusionParams, SensorPosterior, gci_lsm};
use labelfuse::models::{BirthLocation, BirthModel, MotionModel, Region, SensorModel};
use labelfuse::types::{Source, extract_estimates};

fn main() {
    // The paper's models: Δ = 1 s, σv = 5 m/s², P_S = 0.99; σε = 1.4 m,
    // P_D = 0.99, 10 clutter reports per scan over a 2 km square.
    let motion = MotionModel::constant_velocity(1.0, 5.0, 0.99);
    let sensor = SensorModel::position(1.4, 0.99, 10.0, Region::default());
    // One target from (-800, -600) at (20, 15) m/s, known to appear there.
    let target = TargetSpec {
        born: 0,
        dies: 30,
        state: [-800.0, -600.0, 20.0, 15.0],
    };
    let birth = BirthModel::prior(vec![BirthLocation::at([-800.0, -600.0])]);
    let truth = generate_truth(&[target], 30, &motion);

    let mut filters: Vec<LmbFilter> = (1..=2)
        .map(|_| LmbFilter::new(motion.clone(), sensor.clone(), LmbParams::default(), birth.clone()))
        .collect();
    let reports: Vec<_> = (1..=2u64)
        .map(|id| simulate_sensor(&truth, &sensor, &mut stream(7, 0, id, StreamPurpose::Measurements)))
        .collect();
    let params = FusionParams::default();
    let mut last_error = f64::NAN;
    for k in 0..30 {
        for (filter, reports) in filters.iter_mut().zip(&reports) {
            filter
                .step(k, f64::from(k), &reports[k as usize].measurements)
                .expect("a finite scan");
        }
        let inputs: Vec<SensorPosterior> = filters
            .iter()
            .zip(1..)
            .map(|(f, id)| SensorPosterior::new(Source::Sensor(id), 0.5, f.posterior()))
            .collect();
        let fused = gci_lsm(&inputs, &params).expect("valid weights");
        let tracks: Vec<_> = fused.into_iter().map(|f| f.track).collect();
        let estimates = extract_estimates(&tracks, 0.5);
        if let (Some(e), Some(t)) = (estimates.first(), truth.scans[k as usize].first()) {
            last_error = ((e.state[0] - t.state[0]).powi(2) + (e.state[1] - t.state[1]).powi(2)).sqrt();
        }
        if k % 10 == 9 {
            println!(
                "scan {k}: {} fused estimate(s), position error {last_error:.2} m",
                estimates.len()
            );
        }
    }
    // Two 1.4 m sensors fused: the target is held to within a few metres.
    assert!(last_error < 5.0, "position error {last_error} m");
}

#[test]
fn two_sensors_fuse_one_target() {
    main();
}
