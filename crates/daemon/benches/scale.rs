//! How cost grows with targets, sensors and clutter, with accuracy beside
//! every cost: `cargo bench --bench scale -- [--quick] [--scans K]
//! [--targets N,N,..] [--clutter λ,λ,..] [--only=targets|sensors|clutter|messages|scoring]
//! [--sensor-model range-bearing] [--fov-deg F]` (the last two: the targets
//! table's sensors, as `labelfuse generate` takes them).
//!
//! Every case is a `labelfuse generate` scenario (run 0 of its seed), so a
//! row can be reproduced with `labelfuse generate` + `simulate`. Times are
//! wall milliseconds per scan on one thread (the bench runs nothing else);
//! "fusion MB" is the largest extra heap a fusion step allocated, read from a
//! counting allocator. Methods whose step took over half a second at one size
//! are not run at larger ones ("–").
#![allow(clippy::unwrap_used)] // test code: an unwrap is the assertion

use std::alloc::{GlobalAlloc, Layout, System};
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use labelfuse::eval::{Scenario, score, simulate_run};
use labelfuse::filter::{Filter, LmbFilter};
use labelfuse::fusion::{FusionParams, SensorPosterior, gci_gmb, gci_lsm};
use labelfuse::io::config::parse_scenario;
use labelfuse::io::generate::{GenerateSpec, SensorView, scenario_toml};
use labelfuse::models::{BirthKind, MeasurementKind};
use labelfuse::types::{Estimate, FusedTrack, Source, Track, extract_estimates};

struct Counting;

static CURRENT: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator and only counts bytes.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let now = CURRENT.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
        PEAK.fetch_max(now, Ordering::Relaxed);
        // SAFETY: same layout contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        CURRENT.fetch_sub(layout.size(), Ordering::Relaxed);
        // SAFETY: `ptr` came from `alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// Runs `f`, returning its result, its wall time (ms) and the extra heap it
/// held at its peak (bytes).
fn measured<T>(f: impl FnOnce() -> T) -> (T, f64, usize) {
    let base = CURRENT.load(Ordering::Relaxed);
    PEAK.store(base, Ordering::Relaxed);
    let start = Instant::now();
    let out = f();
    let ms = start.elapsed().as_secs_f64() * 1e3;
    (out, ms, PEAK.load(Ordering::Relaxed).saturating_sub(base))
}

type FuseFn = fn(&[SensorPosterior], &FusionParams) -> Result<Vec<FusedTrack>, labelfuse::fusion::FusionError>;

/// Bytes of a posterior on the wire (payload, as a sensor node publishes it).
fn wire_bytes(tracks: &[Track]) -> usize {
    use labelfuse_daemon::wire::{Posterior, encoded_len};
    encoded_len(&Posterior(tracks))
}

/// Message sizes of the daemons at the last scan of a case: one sensor's
/// posterior and the consensus of all of them.
fn sizes_table(targets: &[usize], sensors: usize, scans: u32) {
    println!(
        "\n## Messages: {sensors} sensors, λ = 10, prior birth, at scan {} (payload bytes)\n",
        scans - 1
    );
    println!("| targets N | sensor posterior (tracks) | consensus (tracks) |");
    println!("|---|---|---|");
    for &n in targets {
        let c = case(n, sensors, 10.0, BirthKind::Prior, scans);
        let sc = &c.scenario;
        let mut filters = lmb_filters(sc);
        for k in 0..c.data.scans {
            for (f, (_, reports)) in filters.iter_mut().zip(&c.data.sensors) {
                f.step(k as u32, c.data.time(k, sc.motion.period), &reports[k].measurements)
                    .expect("filter step");
            }
        }
        let inputs = sensor_inputs(&filters, sc);
        let fused: Vec<Track> = gci_lsm(&inputs, &sc.fusion)
            .expect("fusion")
            .into_iter()
            .map(|f| f.track)
            .collect();
        let p = filters[0].posterior();
        println!(
            "| {n} | {} ({}) | {} ({}) |",
            wire_bytes(p),
            p.len(),
            wire_bytes(&fused),
            fused.len()
        );
    }
}

/// One LMB filter per sensor of the scenario, in its order.
fn lmb_filters(sc: &Scenario) -> Vec<LmbFilter> {
    sc.sensors
        .iter()
        .map(|s| sc.lmb_filter(s.id).expect("a sensor of the scenario"))
        .collect()
}

/// Every sensor's posterior, with equal weights, as the fusion reads them.
fn sensor_inputs<'a>(filters: &'a [LmbFilter], sc: &Scenario) -> Vec<SensorPosterior<'a>> {
    let weight = 1.0 / filters.len() as f64;
    filters
        .iter()
        .zip(&sc.sensors)
        .map(|(f, s)| {
            let source = Source::Sensor(s.id);
            SensorPosterior::new(source, weight, f.posterior()).seeing(sc.coverage(source))
        })
        .collect()
}

/// One method's cost and accuracy on one case.
#[derive(Clone, Copy, Default)]
struct Figure {
    ms: f64,
    peak_bytes: usize,
    ospa: f64,
}

struct Case {
    scenario: Scenario,
    data: labelfuse::types::RunData,
}

fn case(targets: usize, sensors: usize, clutter_rate: f64, birth: BirthKind, scans: u32) -> Case {
    case_seen(targets, sensors, clutter_rate, birth, scans, SensorView::default())
}

fn case_seen(
    targets: usize,
    sensors: usize,
    clutter_rate: f64,
    birth: BirthKind,
    scans: u32,
    sensor_view: SensorView,
) -> Case {
    let spec = GenerateSpec {
        targets,
        sensors,
        clutter_rate,
        birth,
        scans,
        seed: 1,
        sensor_view,
    };
    let scenario = parse_scenario(&scenario_toml(&spec), Path::new("generated")).expect("a generated scenario loads");
    let data = simulate_run(&scenario, 0);
    Case { scenario, data }
}

fn mean_ospa(case: &Case, estimates: &[Vec<Estimate>]) -> f64 {
    let truth = case.data.truth.as_ref().expect("simulated data has truth");
    let s = score(truth, estimates, false, &case.scenario);
    s.ospa.iter().sum::<f64>() / s.ospa.len() as f64
}

/// Runs every sensor's filter over the case; sensor 1's step times and
/// estimates, and the fusion methods on the posteriors of every scan.
fn run_case(case: &Case, methods: &[(&str, Option<FuseFn>)]) -> (Figure, Vec<Option<Figure>>) {
    let sc = &case.scenario;
    let mut filters = lmb_filters(sc);
    let scans = case.data.scans;
    let mut local = (0.0, Vec::with_capacity(scans));
    let mut fused: Vec<(Figure, Vec<Vec<Estimate>>)> = methods.iter().map(|_| Default::default()).collect();
    for k in 0..scans {
        for (i, (f, (_, reports))) in filters.iter_mut().zip(&case.data.sensors).enumerate() {
            let (_, ms, _) = measured(|| {
                f.step(k as u32, case.data.time(k, sc.motion.period), &reports[k].measurements)
                    .expect("filter step");
            });
            if i == 0 {
                local.0 += ms / scans as f64;
                local.1.push(f.estimates());
            }
        }
        let inputs = sensor_inputs(&filters, sc);
        for ((_, method), (fig, est)) in methods.iter().zip(&mut fused) {
            let Some(fuse) = method else { continue };
            let (out, ms, peak) = measured(|| fuse(&inputs, &sc.fusion).expect("fusion"));
            fig.ms += ms / scans as f64;
            fig.peak_bytes = fig.peak_bytes.max(peak);
            let tracks: Vec<Track> = out.into_iter().map(|f| f.track).collect();
            est.push(extract_estimates(&tracks, sc.filter.estimate_threshold));
        }
    }
    let local_fig = Figure {
        ms: local.0,
        peak_bytes: 0,
        ospa: mean_ospa(case, &local.1),
    };
    let figures = methods
        .iter()
        .zip(fused)
        .map(|((_, m), (mut fig, est))| {
            m.map(|_| {
                fig.ospa = mean_ospa(case, &est);
                fig
            })
        })
        .collect();
    (local_fig, figures)
}

/// The least-squares slope of ln(cost) on ln(size).
fn exponent(points: &[(f64, f64)]) -> Option<f64> {
    let pts: Vec<(f64, f64)> = points
        .iter()
        .filter(|(_, y)| *y > 0.0)
        .map(|(x, y)| (x.ln(), y.ln()))
        .collect();
    if pts.len() < 2 {
        return None;
    }
    let n = pts.len() as f64;
    let (mx, my) = (
        pts.iter().map(|p| p.0).sum::<f64>() / n,
        pts.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let sxy: f64 = pts.iter().map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = pts.iter().map(|(x, _)| (x - mx).powi(2)).sum();
    Some(sxy / sxx)
}

fn cell(f: Option<Figure>) -> String {
    f.map_or("–".into(), |f| format!("{:.3} ({:.2} m)", f.ms, f.ospa))
}

const SLOW_MS: f64 = 500.0;

fn targets_table(sizes: &[usize], scans: u32, view: SensorView) {
    let how = match (view.model, view.fov_deg) {
        (MeasurementKind::Position, None) => String::new(),
        (MeasurementKind::Position, Some(f)) => format!(", position sensors over {f}°"),
        (MeasurementKind::RangeBearing, None) => ", range–bearing sensors".into(),
        (MeasurementKind::RangeBearing, Some(f)) => format!(", range–bearing sensors over {f}°"),
    };
    println!("\n## Targets: 3 sensors{how}, λ = 10, prior birth, {scans} scans (ms per scan, mean OSPA)\n");
    println!("| targets N | LMB step (1 sensor) | GCI-LSM step | GCI-GMB step | fusion MB (LSM / GMB) |");
    println!("|---|---|---|---|---|");
    let mut slow = [false, false];
    let mut series: [Vec<(f64, f64)>; 3] = Default::default();
    for &n in sizes {
        let c = case_seen(n, 3, 10.0, BirthKind::Prior, scans, view);
        let methods: [(&str, Option<FuseFn>); 2] = [
            ("gci-lsm", (!slow[0]).then_some(gci_lsm as FuseFn)),
            ("gci-gmb", (!slow[1]).then_some(gci_gmb as FuseFn)),
        ];
        let (local, fused) = run_case(&c, &methods);
        let mb = |f: Option<Figure>| f.map_or("–".into(), |f| format!("{:.1}", f.peak_bytes as f64 / 1e6));
        println!(
            "| {n} | {} | {} | {} | {} / {} |",
            cell(Some(local)),
            cell(fused[0]),
            cell(fused[1]),
            mb(fused[0]),
            mb(fused[1])
        );
        if n >= 100 {
            series[0].push((n as f64, local.ms));
            for (i, f) in fused.iter().enumerate() {
                if let Some(f) = f {
                    series[i + 1].push((n as f64, f.ms));
                }
            }
        }
        for (s, f) in slow.iter_mut().zip(&fused) {
            *s |= f.is_some_and(|f| f.ms > SLOW_MS);
        }
    }
    let fmt = |e: Option<f64>| e.map_or("–".into(), |e| format!("{e:.2}"));
    println!(
        "\nGrowth exponents from N = 100 up: LMB {}, GCI-LSM {}, GCI-GMB {}",
        fmt(exponent(&series[0])),
        fmt(exponent(&series[1])),
        fmt(exponent(&series[2]))
    );
}

fn sensors_table(counts: &[usize], scans: u32) {
    println!("\n## Sensors: 20 targets, λ = 10, prior birth (ms per scan, mean OSPA)\n");
    println!("| sensors S | GCI-LSM step | GCI-GMB step |");
    println!("|---|---|---|");
    let mut series = Vec::new();
    for &s in counts {
        let c = case(20, s, 10.0, BirthKind::Prior, scans);
        let (_, fused) = run_case(&c, &[("gci-lsm", Some(gci_lsm)), ("gci-gmb", Some(gci_gmb))]);
        println!("| {s} | {} | {} |", cell(fused[0]), cell(fused[1]));
        if let Some(f) = fused[0] {
            series.push((s as f64, f.ms));
        }
    }
    if let Some(e) = exponent(&series) {
        println!("\nGrowth exponent of GCI-LSM in S: {e:.2}");
    }
}

fn clutter_table(rates: &[f64], scans: u32) {
    println!("\n## Clutter: 10 targets, 1 sensor, adaptive birth (ms per LMB step, mean OSPA)\n");
    println!("| clutter λ | LMB step |");
    println!("|---|---|");
    for &lambda in rates {
        let c = case(10, 1, lambda, BirthKind::Adaptive, scans);
        let (local, _) = run_case(&c, &[]);
        println!("| {lambda} | {} |", cell(Some(local)));
        // Association cost grows steeply with λ: past this, the next rate
        // would not finish.
        if local.ms > SLOW_MS / 5.0 {
            println!("| larger λ | not run (step over {} ms) |", SLOW_MS / 5.0);
            break;
        }
    }
}

/// The scoring's share of a `local` run: sensor 1's filter over every scan,
/// then OSPA and OSPA(2) of its estimates, as `simulate --methods local` does.
fn scoring_table(sizes: &[usize], scans: u32) {
    println!("\n## Scoring: OSPA + OSPA(2) against the LMB filter, 1 sensor, prior birth\n");
    println!("| targets N | filter ms (all scans) | scoring ms (of which OSPA) | scoring share |");
    println!("|---|---|---|---|");
    for &n in sizes {
        let c = case(n, 1, 10.0, BirthKind::Prior, scans);
        let sc = &c.scenario;
        let mut f = sc.lmb_filter(sc.sensors[0].id).expect("sensor 1");
        let reports = &c.data.sensors[0].1;
        let (estimates, filter_ms, _) = measured(|| {
            reports
                .iter()
                .enumerate()
                .map(|(k, r)| {
                    f.step(k as u32, c.data.time(k, c.scenario.motion.period), &r.measurements)
                        .expect("filter step");
                    f.estimates()
                })
                .collect::<Vec<_>>()
        });
        let truth = c.data.truth.as_ref().expect("truth");
        let (_, score_ms, _) = measured(|| score(truth, &estimates, true, sc));
        let (_, ospa_ms, _) = measured(|| score(truth, &estimates, false, sc));
        println!(
            "| {n} | {filter_ms:.1} | {score_ms:.1} (OSPA {ospa_ms:.1}) | {:.0} % |",
            100.0 * score_ms / (filter_ms + score_ms)
        );
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let quick = args.iter().any(|a| a == "--quick");
    let scans = args
        .iter()
        .position(|a| a == "--scans")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok())
        .unwrap_or(if quick { 10 } else { 30 });
    let only = |name: &str| {
        !args.iter().any(|a| a.starts_with("--only=")) || args.iter().any(|a| a == &format!("--only={name}"))
    };
    let listed: Option<Vec<usize>> = args
        .iter()
        .position(|a| a == "--targets")
        .and_then(|i| args.get(i + 1))
        .map(|s| s.split(',').filter_map(|n| n.parse().ok()).collect());
    let sizes: &[usize] = match &listed {
        Some(l) => l,
        None if quick => &[10, 100, 300],
        None => &[10, 20, 50, 100, 200, 500, 1000],
    };
    let after = |flag: &str| args.iter().position(|a| a == flag).and_then(|i| args.get(i + 1));
    let view = SensorView {
        model: match after("--sensor-model").map(String::as_str) {
            Some("range-bearing") => MeasurementKind::RangeBearing,
            _ => MeasurementKind::Position,
        },
        fov_deg: after("--fov-deg").and_then(|s| s.parse().ok()),
        max_range: None,
    };
    println!("# labelfuse scale benchmark ({scans} scans per case)");
    if only("targets") {
        targets_table(sizes, scans, view);
    }
    if only("sensors") {
        sensors_table(if quick { &[2, 4] } else { &[2, 3, 4, 8, 16] }, scans);
    }
    if only("clutter") {
        clutter_table(
            if quick {
                &[10.0, 100.0]
            } else {
                &[10.0, 50.0, 200.0, 1000.0]
            },
            scans,
        );
    }
    if only("messages") {
        sizes_table(if quick { &[100] } else { &[20, 100, 1000] }, 16, scans);
    }
    if only("scoring") {
        scoring_table(if quick { &[100] } else { &[100, 1000] }, scans);
    }
}
