//! End-to-end properties of the filters on simulated scenarios.

use std::path::Path;

use labelfuse::eval::Scenario;
use labelfuse::eval::{Method, evaluate, run_methods, simulate_run};
use labelfuse::io::config::load_scenario;
use labelfuse::types::Label;

fn scenario(name: &str) -> Scenario {
    load_scenario(
        &Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
            .join("config/scenarios")
            .join(name),
    )
    .unwrap()
}

/// Noise-free, clutter-free, P_D = 1: with adaptive birth every target is
/// reported from its second scan on, under one label, and nothing else is.
#[test]
fn ideal_sensor_tracks_every_target_with_one_stable_label() {
    let mut s = scenario("scenario2.toml");
    for sensor in &mut s.sensors {
        sensor.model.detection_probability = 1.0;
        sensor.model.clutter_rate = 0.0;
    }
    // Noise-free data: simulate with a tiny noise, filter with the nominal R.
    let mut data_scenario = s.clone();
    for sensor in &mut data_scenario.sensors {
        sensor.model.r *= 1e-12;
    }
    let data = simulate_run(&data_scenario, 0);
    let out = run_methods(&s, &data, &[Method::Local], 0, false).unwrap();
    let est = &out.methods[&Method::Local];
    let truth = data.truth.as_ref().unwrap();
    let mut label_of: std::collections::BTreeMap<u32, Label> = Default::default();
    for (k, (est_k, truth_k)) in est.iter().zip(&truth.scans).enumerate() {
        let expected: Vec<_> = truth_k
            .iter()
            .filter(|t| s.targets[t.id as usize - 1].born < k as u32)
            .collect();
        assert_eq!(est_k.len(), expected.len(), "scan {k}: {est_k:?}");
        for t in expected {
            let e = est_k
                .iter()
                .find(|e| (e.state.xy() - t.state.xy()).norm() < 5.0)
                .unwrap_or_else(|| panic!("scan {k}: target {} not reported", t.id));
            let label = e.label.unwrap();
            assert_eq!(
                *label_of.entry(t.id).or_insert(label),
                label,
                "scan {k}: target {} relabelled",
                t.id
            );
        }
    }
    assert_eq!(label_of.len(), 5);
}

/// The same seed gives identical figures with 1 and 2 worker threads.
#[test]
fn evaluation_is_independent_of_thread_count() {
    let s = scenario("scenario2.toml");
    let methods = Method::ALL;
    let run_with = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| evaluate(&s, 6, &methods, &|| {}).unwrap())
    };
    let (a, b) = (run_with(1), run_with(2));
    assert_eq!(a.methods, b.methods);
    assert_eq!(a.first_output, b.first_output);
    // And a different seed gives different data.
    let mut other = s.clone();
    other.seed += 1;
    assert_ne!(simulate_run(&other, 0), simulate_run(&s, 0));
}

/// Known birth locations (PBP) report targets on their birth scan; the
/// local LMB stays near the localisation floor on scenario 2.
#[test]
fn prior_birth_local_lmb_is_accurate() {
    let s = scenario("scenario2-pbp.toml");
    let e = evaluate(&s, 8, &[Method::Local], &|| {}).unwrap();
    let m = &e.methods[&Method::Local];
    // Localisation alone is about 1.7 m (the Kalman filter's steady state);
    // cardinality errors add to it.
    assert!(m.mean_ospa.unwrap() < 5.0, "{m:?}");
    assert!(m.mean_abs_cardinality_error.unwrap() < 0.2, "{m:?}");
    // Scan 0: both targets present and reported in most runs.
    assert!(m.cardinality[0] > 1.5, "{:?}", m.cardinality);
}

/// The paper's Experiment 1 in miniature: with adaptive birth the sensors'
/// labels disagree, label-wise GCI-LMB collapses and GCI-LSM does not.
#[test]
fn label_space_matching_survives_adaptive_birth() {
    let s = scenario("scenario1-abp.toml");
    let e = evaluate(&s, 6, &Method::DEFAULT, &|| {}).unwrap();
    let ospa = |m: Method| e.methods[&m].mean_ospa.unwrap();
    assert!(ospa(Method::GciLsm) < 0.5 * ospa(Method::GciLmb), "{:?}", e.methods);
    assert!(ospa(Method::GciLsm) < ospa(Method::Local), "{:?}", e.methods);
    assert!(ospa(Method::GciGmb) < 0.5 * ospa(Method::GciLmb), "{:?}", e.methods);
}

/// Consensus labels persist: in a run of scenario 1 with known birth points,
/// GCI-LSM reports its two targets under (nearly) two labels in all.
#[test]
fn consensus_labels_follow_targets() {
    let s = scenario("scenario1-pbp.toml");
    let data = simulate_run(&s, 0);
    let out = run_methods(&s, &data, &[Method::GciLsm], 0, false).unwrap();
    let labels: std::collections::BTreeSet<Label> = out.methods[&Method::GciLsm]
        .iter()
        .flatten()
        .filter_map(|e| e.label)
        .collect();
    assert!((2..=3).contains(&labels.len()), "{labels:?}");
}

/// `fusion.feedback`: off, each local filter stays independent; on, every
/// local filter starts each scan from the fused posterior. The local method
/// is the same either way, the fused result is not, and both track well.
#[test]
fn feedback_mode_changes_fusion_but_not_the_local_filter() {
    let off = scenario("scenario1-pbp.toml");
    let mut on = off.clone();
    on.fusion.feedback = true;
    let methods = [Method::Local, Method::GciLsm, Method::GciGmb, Method::GciPhd];
    let (a, b) = (
        evaluate(&off, 4, &methods, &|| {}).unwrap(),
        evaluate(&on, 4, &methods, &|| {}).unwrap(),
    );
    assert_eq!(a.methods[&Method::Local], b.methods[&Method::Local]);
    for m in [Method::GciLsm, Method::GciGmb, Method::GciPhd] {
        assert_ne!(a.methods[&m].ospa, b.methods[&m].ospa, "{m}");
    }
    for m in [Method::GciLsm, Method::GciGmb] {
        assert!(b.methods[&m].mean_ospa.unwrap() < 10.0, "{m}: {:?}", b.methods[&m]);
    }
}

/// With feedback the consensus labels persist as without it: each filter
/// takes the fused tracks back under its own labels (`fusion::consensus::
/// as_local`), so the next scan's sources are the ones the consensus labels
/// were kept by. (Fed back under consensus labels, every target born after
/// the first scan got a new consensus label at every scan: OSPA(2) of
/// scenario 2 with prior birth 16.4 m against 1.7 m.) Five targets, on one
/// clock and on their own clocks: at most a few labels more than targets
/// (a target lost and found again, a short false track).
#[test]
fn feedback_keeps_the_consensus_labels() {
    for name in ["scenario2-pbp.toml", "async.toml"] {
        let mut s = scenario(name);
        s.fusion.feedback = true;
        let data = simulate_run(&s, 0);
        let out = run_methods(&s, &data, &[Method::GciLsm, Method::GciGmb], 0, false).unwrap();
        for (m, estimates) in &out.methods {
            let labels: std::collections::BTreeSet<Label> =
                estimates.iter().flatten().filter_map(|e| e.label).collect();
            assert!(
                (5..=8).contains(&labels.len()),
                "{name}, {m}: {} labels {labels:?}",
                labels.len()
            );
        }
    }
}
