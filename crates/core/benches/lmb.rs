//! One LMB scan of scenario 2 (sensor 1), from a filter state mid-run; and
//! the same with its sensors turned into range–bearing sensors of similar
//! accuracy at 1 km (σr 1.4 m, σθ 1.4 mrad), updated by the UKF and the EKF.
#![allow(clippy::unwrap_used)] // test code: an unwrap is the assertion

use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use labelfuse::eval::simulate_run;
use labelfuse::filter::Filter;
use labelfuse::io::config::parse_scenario;

fn lmb_scan(c: &mut Criterion) {
    let root = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."));
    let text = |name: &str| std::fs::read_to_string(root.join(format!("config/scenarios/{name}.toml"))).unwrap();
    let radar = |nonlinear: &str| {
        text("scenario2")
            .replacen(
                "[sensor]",
                "[sensor]\nmodel = \"range_bearing\"\nrange_std = 1.4\nbearing_std = 0.0014",
                1,
            )
            .replacen("[filter]", &format!("[filter]\nnonlinear = \"{nonlinear}\""), 1)
    };
    let cases = [
        ("scenario2", text("scenario2")),
        ("scenario2-pbp", text("scenario2-pbp")),
        ("scenario2-range-bearing-ukf", radar("ukf")),
        ("scenario2-range-bearing-ekf", radar("ekf")),
    ];
    for (name, toml) in cases {
        let scenario = parse_scenario(&toml, Path::new(name)).expect("bundled config");
        let data = simulate_run(&scenario, 0);
        let sensor = &scenario.sensors[0];
        let mut filter = scenario.lmb_filter(sensor.id).expect("a sensor of the scenario");
        let reports = &data.sensors[0].1;
        // Warm up to scan 45, when all five targets are present.
        let k0 = 45;
        for (k, scan) in reports.iter().enumerate().take(k0) {
            let time = data.time(k, scenario.motion.period);
            filter.step(k as u32, time, &scan.measurements).expect("filter step");
        }
        let z = reports[k0].measurements.clone();
        let t0 = data.time(k0, scenario.motion.period);
        c.bench_function(&format!("lmb_scan/{name}"), |b| {
            b.iter_batched(
                || filter.clone(),
                |mut f| {
                    f.step(k0 as u32, t0, &z).expect("filter step");
                    f
                },
                criterion::BatchSize::SmallInput,
            )
        });
    }
}

criterion_group!(benches, lmb_scan);
criterion_main!(benches);
