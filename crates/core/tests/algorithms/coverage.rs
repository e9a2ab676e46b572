//! Fusion under fields of view (docs/math.md section 16): each track is
//! fused over the sensors that could see it, checked against the n-way GCI
//! of exactly those sensors in closed form (information form, all at once),
//! and a track only one sensor sees keeps that sensor's existence.

use std::f64::consts::PI;

use crate::common::{random_spd, rng};
use labelfuse::fusion::{
    Coverage, FusionParams, SensorIntensity, SensorPosterior, Unmatched, gci_gmb, gci_lmb, gci_lsm, gci_phd,
};
use labelfuse::models::FieldOfView;
use labelfuse::numerics::gaussian::{Component, Mixture};
use labelfuse::types::{FusedTrack, Label, Source, Track};
use nalgebra::{Matrix4, Vector4};
use rand::RngExt;

fn sector(origin: [f64; 2], orientation: f64, half_angle: f64, max_range: f64) -> Coverage {
    Coverage::Sector {
        origin,
        fov: FieldOfView {
            min_range: 0.0,
            max_range,
            orientation,
            half_angle,
        },
    }
}

/// Whether `p` is within `margin` of the edge of the coverage (sampled on
/// a circle around it: some points in, some out).
fn near_edge(c: &Coverage, p: [f64; 2], margin: f64) -> bool {
    let inside = c.covers(p);
    (0..32).any(|k| {
        let a = k as f64 * PI / 16.0;
        c.covers([p[0] + margin * a.cos(), p[1] + margin * a.sin()]) != inside
    })
}

/// The GCI of single-Gaussian Bernoullis `(r_s, m_s, P_s)` with weights
/// `w_s` (summing to one), all at once: `Λ = Σ w P⁻¹`, `η = Σ w P⁻¹ m`,
/// `K = |Λ|^{-½} Π |P_s|^{-w_s/2} exp(½ ηᵀΛ⁻¹η − ½ Σ w mᵀP⁻¹m)`,
/// `r = K Π r^w / (K Π r^w + Π (1 − r)^w)`.
fn n_way_gci(parts: &[(f64, Vector4<f64>, Matrix4<f64>, f64)]) -> (f64, Vector4<f64>, Matrix4<f64>) {
    let mut lambda = Matrix4::zeros();
    let mut eta = Vector4::zeros();
    let (mut log_k, mut log_a, mut log_b) = (0.0, 0.0, 0.0);
    for (r, m, p, w) in parts {
        let inv = p.try_inverse().unwrap();
        lambda += inv * *w;
        eta += inv * m * *w;
        log_k += -0.5 * w * p.determinant().ln() - 0.5 * w * (m.transpose() * inv * m)[0];
        log_a += w * r.ln();
        log_b += w * (1.0 - r).ln();
    }
    let cov = lambda.try_inverse().unwrap();
    let mean = cov * eta;
    log_k += -0.5 * lambda.determinant().ln() + 0.5 * (eta.transpose() * cov * eta)[0];
    let a = log_k + log_a;
    let r = 1.0 / (1.0 + (log_b - a).exp());
    (r, mean, cov)
}

struct Case {
    coverages: Vec<Coverage>,
    targets: Vec<[f64; 2]>,
    /// Per sensor: `(target, track)` for every target it covers.
    tracks: Vec<Vec<(usize, Track)>>,
}

/// Three sensors with random sectors (one sometimes all-seeing), five
/// targets at least 800 m apart and 60 m from every edge; each sensor
/// holds one track per target it covers, labelled by the target (so that
/// label-wise fusion pairs them too).
fn random_case(r: &mut rand_chacha::ChaCha8Rng) -> Case {
    let coverages: Vec<Coverage> = (0..3)
        .map(|_| {
            if r.random::<f64>() < 0.2 {
                Coverage::Everywhere
            } else {
                let origin = [r.random_range(-3000.0..3000.0), r.random_range(-3000.0..3000.0)];
                sector(
                    origin,
                    r.random_range(-PI..PI),
                    r.random_range(0.3..2.0),
                    r.random_range(1500.0..5000.0),
                )
            }
        })
        .collect();
    let mut targets: Vec<[f64; 2]> = Vec::new();
    while targets.len() < 5 {
        let p = [r.random_range(-2500.0..2500.0), r.random_range(-2500.0..2500.0)];
        let apart = targets.iter().all(|q| (p[0] - q[0]).hypot(p[1] - q[1]) > 800.0);
        if apart && coverages.iter().all(|c| !near_edge(c, p, 60.0)) {
            targets.push(p);
        }
    }
    let tracks = coverages
        .iter()
        .map(|c| {
            targets
                .iter()
                .enumerate()
                .filter(|(_, p)| c.covers(**p))
                .map(|(k, p)| {
                    let mean = Vector4::new(
                        p[0] + r.random_range(-3.0..3.0),
                        p[1] + r.random_range(-3.0..3.0),
                        r.random_range(-2.0..2.0),
                        r.random_range(-2.0..2.0),
                    );
                    let track = Track {
                        label: Label::new(7, k as u32),
                        existence: r.random_range(0.6..0.99),
                        density: Mixture::single(mean, random_spd::<4>(r, 3.0)),
                    };
                    (k, track)
                })
                .collect()
        })
        .collect();
    Case {
        coverages,
        targets,
        tracks,
    }
}

fn inputs<'a>(case: &Case, tracks: &'a [Vec<Track>], weights: &[f64]) -> Vec<SensorPosterior<'a>> {
    tracks
        .iter()
        .enumerate()
        .map(|(s, t)| SensorPosterior::new(Source::Sensor(s as u32 + 1), weights[s], t).seeing(case.coverages[s]))
        .collect()
}

/// The fused track nearest to target `p`.
fn nearest(fused: &[FusedTrack], p: [f64; 2]) -> Option<&FusedTrack> {
    fused.iter().min_by(|a, b| {
        let d = |f: &FusedTrack| {
            let m = f.track.density.components[0].mean;
            (m[0] - p[0]).hypot(m[1] - p[1])
        };
        d(a).total_cmp(&d(b))
    })
}

#[test]
fn each_track_is_the_gci_of_the_sensors_that_could_see_it() {
    let mut r = rng(2024);
    let mut checked = [0usize; 4];
    for _ in 0..60 {
        let case = random_case(&mut r);
        let weights = [0.2, 0.3, 0.5];
        let tracks: Vec<Vec<Track>> = case
            .tracks
            .iter()
            .map(|v| v.iter().map(|(_, t)| t.clone()).collect())
            .collect();
        let inputs = inputs(&case, &tracks, &weights);
        let params = FusionParams::default();
        for (name, fused) in [
            ("GCI-LSM", gci_lsm(&inputs, &params).unwrap()),
            ("GCI-LMB", gci_lmb(&inputs, &params).unwrap()),
        ] {
            let covered: Vec<usize> = (0..case.targets.len())
                .filter(|&k| case.coverages.iter().any(|c| c.covers(case.targets[k])))
                .collect();
            assert_eq!(fused.len(), covered.len(), "{name}: one track per covered target");
            for &k in &covered {
                let seers: Vec<usize> = (0..3).filter(|&s| case.coverages[s].covers(case.targets[k])).collect();
                let total: f64 = seers.iter().map(|&s| weights[s]).sum();
                let parts: Vec<_> = seers
                    .iter()
                    .map(|&s| {
                        let t = &case.tracks[s].iter().find(|(j, _)| *j == k).unwrap().1;
                        let c = &t.density.components[0];
                        (t.existence, c.mean, c.cov, weights[s] / total)
                    })
                    .collect();
                let (er, em, ep) = n_way_gci(&parts);
                let f = nearest(&fused, case.targets[k]).unwrap();
                let c = &f.track.density.components[0];
                assert!(
                    (f.track.existence - er).abs() < 1e-7,
                    "{name}: r {} vs {er}",
                    f.track.existence
                );
                assert!((c.mean - em).norm() < 1e-6, "{name}: mean {} vs {em}", c.mean);
                assert!((c.cov - ep).norm() < 1e-6 * ep.norm(), "{name}: cov");
                assert_eq!(f.sources.len(), seers.len(), "{name}: sources {:?}", f.sources);
                checked[seers.len()] += 1;
            }
        }
    }
    // Targets seen by one, two and three sensors all occurred.
    assert!(checked[1] > 20 && checked[2] > 20 && checked[3] > 10, "{checked:?}");
}

/// Sensor 1 sees the east, sensor 2 the west; a target in the east only.
fn east_and_west() -> (Vec<Track>, Coverage, Coverage) {
    let east = sector([0.0, 0.0], 0.0, PI / 4.0, 3000.0);
    let west = sector([0.0, 0.0], PI, PI / 4.0, 3000.0);
    let t = Track {
        label: Label::new(3, 0),
        existence: 0.9,
        density: Mixture::single(Vector4::new(1500.0, 100.0, 5.0, 0.0), Matrix4::identity() * 25.0),
    };
    (vec![t], east, west)
}

#[test]
fn a_track_only_one_sensor_can_see_keeps_its_existence_in_every_method() {
    let (tracks, east, west) = east_and_west();
    let none: Vec<Track> = Vec::new();
    let inputs = [
        SensorPosterior::new(Source::Sensor(1), 0.5, &tracks).seeing(east),
        SensorPosterior::new(Source::Sensor(2), 0.5, &none).seeing(west),
    ];
    let params = FusionParams::default();
    for (name, fused) in [
        ("GCI-LSM", gci_lsm(&inputs, &params).unwrap()),
        ("GCI-LMB", gci_lmb(&inputs, &params).unwrap()),
        ("GCI-GMB", gci_gmb(&inputs, &params).unwrap()),
        (
            "GCI-LSM drop",
            gci_lsm(
                &inputs,
                &FusionParams {
                    unmatched: Unmatched::Drop,
                    ..FusionParams::default()
                },
            )
            .unwrap(),
        ),
    ] {
        assert_eq!(fused.len(), 1, "{name}");
        assert!(
            (fused[0].track.existence - 0.9).abs() < 0.01,
            "{name}: r = {}",
            fused[0].track.existence
        );
        assert_eq!(fused[0].track.density, tracks[0].density, "{name}");
    }
    // The same order reversed: the silent sensor first.
    let reversed = [inputs[1], inputs[0]];
    let fused = gci_lsm(&reversed, &params).unwrap();
    assert_eq!(fused.len(), 1);
    assert!((fused[0].track.existence - 0.9).abs() < 0.01);
    // Without the fields of view, the silence reads as absence (the floor).
    let blind = [
        SensorPosterior::new(Source::Sensor(1), 0.5, &tracks),
        SensorPosterior::new(Source::Sensor(2), 0.5, &none),
    ];
    let fused = gci_lsm(&blind, &params).unwrap();
    assert!(fused.iter().all(|f| f.track.existence < 0.1), "{fused:?}");
}

#[test]
fn a_phd_component_only_one_sensor_can_see_keeps_its_weight() {
    let (_, east, west) = east_and_west();
    let d1 = Mixture::new(vec![Component::new(
        0.9,
        Vector4::new(1500.0, 100.0, 5.0, 0.0),
        Matrix4::identity() * 25.0,
    )]);
    let d2 = Mixture::new(vec![Component::new(
        0.8,
        Vector4::new(-1500.0, 0.0, 0.0, 0.0),
        Matrix4::identity() * 25.0,
    )]);
    let params = FusionParams::default();
    let inputs = [
        SensorIntensity {
            source: Source::Sensor(1),
            weight: 0.5,
            intensity: &d1,
            coverage: east,
        },
        SensorIntensity {
            source: Source::Sensor(2),
            weight: 0.5,
            intensity: &d2,
            coverage: west,
        },
    ];
    let fused = gci_phd(&inputs, &params.phd_mixture).unwrap();
    let mut weights: Vec<f64> = fused.components.iter().map(|c| c.weight).collect();
    weights.sort_by(f64::total_cmp);
    assert_eq!(weights, vec![0.8, 0.9]);
}
