//! The posteriors the IPC and hosts benchmarks send.

use labelfuse::eval::simulate_run;
use labelfuse::filter::Filter;
use labelfuse::io::config::load_scenario;
use labelfuse::numerics::gaussian::{Component, Mixture};
use labelfuse::types::{Label, Track};
use nalgebra::{Matrix4, Vector4};

/// Sensor 1's posterior of scenario 2, run 0, after 46 scans (4.7 KB).
pub fn scenario2_posterior() -> Vec<Track> {
    let s = load_scenario(&crate::bundled("config/scenarios/scenario2.toml")).unwrap();
    let data = simulate_run(&s, 0);
    let mut f = s.lmb_filter(s.sensors[0].id).expect("a sensor of the scenario");
    for (k, scan) in data.sensors[0].1.iter().enumerate().take(46) {
        f.step(k as u32, k as f64 * s.motion.period, &scan.measurements)
            .unwrap();
    }
    f.posterior().to_vec()
}

/// `n` tracks of `per` components each, with full (correlated) covariances.
pub fn synthetic(n: u32, per: u32) -> Vec<Track> {
    let cov = {
        let b = Matrix4::new(
            2.0, 0.0, 0.0, 0.0, 0.5, 3.0, 0.0, 0.0, 0.1, 0.2, 1.0, 0.0, 0.0, 0.3, 0.1, 1.5,
        );
        b * b.transpose()
    };
    (0..n)
        .map(|i| Track {
            label: Label::new(i / 7, i % 7),
            existence: 0.5,
            density: Mixture::new(
                (0..per)
                    .map(|c| Component::new(1.0 / per as f64, Vector4::new(i as f64, c as f64, 1.0, -1.0), cov))
                    .collect(),
            ),
        })
        .collect()
}
