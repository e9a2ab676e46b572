//! One matching + fusion step of three scenario-2 posteriors (scan 45, all
//! five targets present), per fusion method; and on the ring of eight
//! (ring8, scan 30), one node's consensus round against the star's
//! GCI-LSM over all eight.
#![allow(clippy::unwrap_used)] // test code: an unwrap is the assertion

use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use labelfuse::eval::Scenario;
use labelfuse::eval::simulate_run;
use labelfuse::filter::Filter;
use labelfuse::fusion::{SensorPosterior, gci_gmb, gci_lmb, gci_lsm};
use labelfuse::io::config::load_scenario;
use labelfuse::types::{Source, Track};

fn posteriors(name: &str) -> (Scenario, Vec<Vec<Track>>) {
    let root = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."));
    let scenario = load_scenario(&root.join(format!("config/scenarios/{name}.toml"))).expect("bundled config");
    let data = simulate_run(&scenario, 0);
    let tracks = scenario
        .sensors
        .iter()
        .zip(&data.sensors)
        .map(|(s, (_, reports))| {
            let mut f = scenario.lmb_filter(s.id).expect("a sensor of the scenario");
            for (k, scan) in reports.iter().enumerate().take(if name == "ring8" { 31 } else { 46 }) {
                let time = data.time(k, scenario.motion.period);
                f.step(k as u32, time, &scan.measurements).expect("filter step");
            }
            f.posterior().to_vec()
        })
        .collect();
    (scenario, tracks)
}

fn fusion_step(c: &mut Criterion) {
    for name in ["scenario2", "scenario2-pbp"] {
        let (scenario, tracks) = posteriors(name);
        let inputs: Vec<SensorPosterior> = tracks
            .iter()
            .enumerate()
            .map(|(i, t)| SensorPosterior::new(Source::Sensor(i as u32 + 1), 1.0 / 3.0, t))
            .collect();
        let params = &scenario.fusion;
        let sizes: Vec<usize> = tracks.iter().map(Vec::len).collect();
        eprintln!("{name}: tracks per sensor {sizes:?}");
        c.bench_function(&format!("gci-lsm/{name}"), |b| {
            b.iter(|| gci_lsm(&inputs, params).expect("fusion"))
        });
        c.bench_function(&format!("gci-gmb/{name}"), |b| {
            b.iter(|| gci_gmb(&inputs, params).expect("fusion"))
        });
        c.bench_function(&format!("gci-lmb/{name}"), |b| {
            b.iter(|| gci_lmb(&inputs, params).expect("fusion"))
        });
    }
}

/// The cost of consensus per node and round against the star's per scan:
/// node 1 of the ring folds itself and its two neighbours (Metropolis, 1/3
/// each); the star folds all eight (1/8 each).
fn consensus_round(c: &mut Criterion) {
    let (scenario, tracks) = posteriors("ring8");
    let params = &scenario.fusion;
    let star: Vec<SensorPosterior> = tracks
        .iter()
        .enumerate()
        .map(|(i, t)| SensorPosterior::new(Source::Sensor(i as u32 + 1), 1.0 / 8.0, t))
        .collect();
    let node: Vec<SensorPosterior> = [0, 1, 7]
        .iter()
        .map(|&i| SensorPosterior::new(Source::Sensor(i as u32 + 1), 1.0 / 3.0, &tracks[i]))
        .collect();
    let sizes: Vec<usize> = tracks.iter().map(Vec::len).collect();
    eprintln!("ring8: tracks per sensor {sizes:?}");
    c.bench_function("gci-lsm/ring8 star of 8", |b| {
        b.iter(|| gci_lsm(&star, params).expect("fusion"))
    });
    c.bench_function("consensus/ring8 one node, one round", |b| {
        b.iter(|| gci_lsm(&node, params).expect("fusion"))
    });
}

criterion_group!(benches, fusion_step, consensus_round);
criterion_main!(benches);
