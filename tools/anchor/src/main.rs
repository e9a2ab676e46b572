//! The outside anchor: multisensor-lmb-filters-rs 0.3 (LBP data association,
//! its default pruning) on the runs `labelfuse simulate` scores, scored by
//! the same OSPA. Its single-sensor LMB runs on the scenario's first sensor,
//! as labelfuse's `local`; its centralised multi-sensor LMBs (iterated
//! corrector, parallel update, geometric average) take every sensor's
//! reports and share one prior, so they bound what a distributed fusion can
//! reach. The library has prior-knowledge birth only.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;
use std::process::ExitCode;

use labelfuse::eval::montecarlo::score;
use labelfuse::eval::sim::simulate_run;
use labelfuse::io::config::load_scenario;
use labelfuse::models::BirthKind;
use labelfuse::types::{Estimate, Label, RunData, State, StateCov};
use multisensor_lmb_filters_rs::lmb::{
    AssociationConfig, BirthLocation, BirthModel, Filter, GeometricAverageMerger, IteratedCorrectorMerger, LmbFilter,
    MotionModel, MultisensorConfig, MultisensorLmbFilter, ParallelUpdateMerger, SensorModel, SimpleRng, StateEstimate,
};
use nalgebra::{DMatrix, DVector};

const USAGE: &str = "usage: labelfuse-anchor SCENARIO.toml [--runs N] [--filters lmb,ic,pu,ga]";

/// The library's models built from a labelfuse scenario.
struct Models {
    motion: MotionModel,
    sensors: Vec<SensorModel>,
    birth: BirthModel,
}

fn models(sc: &labelfuse::eval::Scenario) -> Result<Models, String> {
    if sc.birth.kind != BirthKind::Prior {
        return Err(format!(
            "{}: the library has prior-knowledge birth only (birth.kind = \"prior\")",
            sc.name
        ));
    }
    let m = &sc.motion;
    let motion = MotionModel::new(
        DMatrix::from_fn(4, 4, |i, j| m.f[(i, j)]),
        DMatrix::from_fn(4, 4, |i, j| m.q[(i, j)]),
        DVector::zeros(4),
        m.survival_probability,
    );
    let sensors = sc
        .sensors
        .iter()
        .map(|s| {
            let (r, region) = (&s.model.r, &s.model.region);
            if r[(0, 1)] != 0.0 || r[(0, 0)] != r[(1, 1)] {
                return Err(format!("sensor {}: the library takes an isotropic noise", s.id));
            }
            let area = (region.x[1] - region.x[0]) * (region.y[1] - region.y[0]);
            Ok(SensorModel::position_sensor_2d(
                r[(0, 0)].sqrt(),
                s.model.detection_probability,
                s.model.clutter_rate,
                area,
            ))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let existence = sc.birth.locations.first().map_or(0.0, |l| l.existence);
    if sc.birth.locations.iter().any(|l| l.existence != existence) {
        return Err("the library takes one birth existence for every location".into());
    }
    let locations = sc
        .birth
        .locations
        .iter()
        .enumerate()
        .map(|(i, l)| {
            let (mean, cov) = l.density();
            BirthLocation::new(
                i,
                DVector::from_fn(4, |k, _| mean[k]),
                DMatrix::from_fn(4, 4, |a, b| cov[(a, b)]),
            )
        })
        .collect();
    Ok(Models {
        motion,
        sensors,
        birth: BirthModel::new(locations, existence, existence),
    })
}

fn estimates(e: &StateEstimate) -> Vec<Estimate> {
    e.tracks
        .iter()
        .map(|t| Estimate {
            label: Some(Label::new(t.label.birth_time as u32, t.label.birth_location as u32)),
            existence: 1.0,
            state: State::from_fn(|i, _| t.mean[i]),
            covariance: StateCov::from_fn(|i, j| t.covariance[(i, j)]),
        })
        .collect()
}

fn reports(data: &RunData, k: usize, sensor: usize) -> Vec<DVector<f64>> {
    data.sensors[sensor].1[k]
        .measurements
        .iter()
        .map(|z| DVector::from_vec(vec![z[0], z[1]]))
        .collect()
}

/// One filter's estimates of every scan of one run.
fn run_filter(name: &str, m: &Models, data: &RunData) -> Result<Vec<Vec<Estimate>>, String> {
    let mut rng = SimpleRng::new(42);
    let assoc = AssociationConfig::lbp(100, 1e-6);
    let all = |k: usize| (0..m.sensors.len()).map(|s| reports(data, k, s)).collect::<Vec<_>>();
    let config = || MultisensorConfig::new(m.sensors.clone());
    let fail = |e: multisensor_lmb_filters_rs::lmb::FilterError| format!("{name}: {e:?}");
    let mut out = Vec::with_capacity(data.scans);
    macro_rules! multi {
        ($merger:expr) => {{
            let mut f = MultisensorLmbFilter::new(m.motion.clone(), config(), m.birth.clone(), assoc, $merger);
            for k in 0..data.scans {
                out.push(estimates(&f.step(&mut rng, &all(k), k).map_err(fail)?));
            }
        }};
    }
    match name {
        "lmb" => {
            let mut f = LmbFilter::new(m.motion.clone(), m.sensors[0].clone(), m.birth.clone(), assoc);
            for k in 0..data.scans {
                out.push(estimates(&f.step(&mut rng, &reports(data, k, 0), k).map_err(fail)?));
            }
        }
        "ic" => multi!(IteratedCorrectorMerger::new()),
        "pu" => multi!(ParallelUpdateMerger::new(Vec::new())),
        "ga" => multi!(GeometricAverageMerger::uniform(m.sensors.len())),
        other => return Err(format!("unknown filter {other:?}: expected lmb, ic, pu or ga")),
    }
    Ok(out)
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut file = None;
    let (mut runs, mut filters) = (None, "lmb,ic,pu,ga".to_string());
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--runs" => runs = it.next().and_then(|v| v.parse::<u64>().ok()),
            "--filters" => filters = it.next().cloned().unwrap_or_default(),
            "-h" | "--help" => {
                println!("{USAGE}");
                return ExitCode::SUCCESS;
            }
            f if file.is_none() => file = Some(f.to_owned()),
            other => {
                eprintln!("unexpected argument {other:?}\n{USAGE}");
                return ExitCode::FAILURE;
            }
        }
    }
    let Some(file) = file else {
        eprintln!("{USAGE}");
        return ExitCode::FAILURE;
    };
    let sc = match load_scenario(Path::new(&file)) {
        Ok(sc) => sc,
        Err(e) => {
            eprintln!("{e}");
            return ExitCode::FAILURE;
        }
    };
    let m = match models(&sc) {
        Ok(m) => m,
        Err(e) => {
            eprintln!("{file}: {e}");
            return ExitCode::FAILURE;
        }
    };
    let runs = runs.unwrap_or(sc.runs as u64);
    println!(
        "{}: {runs} runs x {} scans, OSPA p = {}, c = {} m",
        sc.name, sc.scans, sc.metrics.ospa_order, sc.metrics.ospa_cutoff
    );
    println!("filter  OSPA (m)  localisation  missed  false   wall (s)");
    for name in filters.split(',').filter(|f| !f.is_empty()) {
        let started = std::time::Instant::now();
        let (mut total, mut split, mut scans) = (0.0, [0.0; 3], 0usize);
        let mut failed = None;
        for run in 0..runs {
            let data = simulate_run(&sc, run);
            let truth = data.truth.as_ref().expect("a simulated run has its truth");
            // The library panics on some inputs; that is its result, not ours.
            match catch_unwind(AssertUnwindSafe(|| run_filter(name, &m, &data))) {
                Ok(Ok(est)) => {
                    let s = score(truth, &est, true, &sc);
                    total += s.ospa.iter().sum::<f64>();
                    for p in &s.ospa_split {
                        split[0] += p.localisation;
                        split[1] += p.missed;
                        split[2] += p.false_tracks;
                    }
                    scans += s.ospa.len();
                }
                Ok(Err(e)) => failed = Some(format!("run {run}: {e}")),
                Err(_) => failed = Some(format!("run {run}: the library panicked")),
            }
            if failed.is_some() {
                break;
            }
        }
        let wall = started.elapsed().as_secs_f64();
        match failed {
            Some(why) => println!("{name:<7} failed ({why})"),
            None => {
                let n = scans as f64;
                println!(
                    "{name:<7} {:>8.3}  {:>12.2}  {:>6.2}  {:>5.2}  {wall:>9.2}",
                    total / n,
                    split[0] / n,
                    split[1] / n,
                    split[2] / n
                );
            }
        }
    }
    ExitCode::SUCCESS
}
