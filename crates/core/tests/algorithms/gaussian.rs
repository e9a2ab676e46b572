//! Gaussian mixtures: density, merging, pruning and capping.

use crate::common;

use approx::assert_relative_eq;
use common::{normal_pdf, random_spd, random_vector, rng};
use labelfuse::numerics::gaussian::{Component, GmParams, Mixture, log_normal_pdf, log_sum_exp};
use rand::RngExt;

#[test]
fn log_pdf_matches_the_explicit_formula() {
    let mut r = rng(10);
    for _ in 0..200 {
        let p = random_spd::<4>(&mut r, 4.0);
        let m = random_vector::<4>(&mut r, 5.0);
        let x = random_vector::<4>(&mut r, 5.0);
        let (lp, maha) = log_normal_pdf(&(x - m), &p).unwrap();
        assert_relative_eq!(lp.exp(), normal_pdf(&x, &m, &p), max_relative = 1e-9);
        let d = x - m;
        assert_relative_eq!(
            maha,
            (d.transpose() * p.try_inverse().unwrap() * d)[0],
            max_relative = 1e-9
        );
    }
}

#[test]
fn log_sum_exp_is_stable() {
    assert_eq!(log_sum_exp([f64::NEG_INFINITY; 3]), f64::NEG_INFINITY);
    assert_relative_eq!(
        log_sum_exp([-1000.0, -1000.0]),
        -1000.0 + 2f64.ln(),
        max_relative = 1e-14
    );
    assert_relative_eq!(
        log_sum_exp([1.0, 2.0, 3.0]),
        (1f64.exp() + 2f64.exp() + 3f64.exp()).ln()
    );
}

/// Merging a group keeps its total weight, mean and covariance: compared with
/// the moments of the mixture computed by sampling-free summation here.
#[test]
fn merge_preserves_weight_mean_and_covariance() {
    let mut r = rng(11);
    for _ in 0..100 {
        let n = r.random_range(2..8);
        let centre = random_vector::<4>(&mut r, 100.0);
        let comps: Vec<Component<4>> = (0..n)
            .map(|_| {
                Component::new(
                    r.random_range(0.01..1.0),
                    centre + random_vector::<4>(&mut r, 0.5),
                    random_spd::<4>(&mut r, 3.0),
                )
            })
            .collect();
        let w: f64 = comps.iter().map(|c| c.weight).sum();
        let mean = comps
            .iter()
            .fold(nalgebra::Vector4::zeros(), |a, c| a + c.mean * c.weight)
            / w;
        let cov = comps.iter().fold(nalgebra::Matrix4::zeros(), |a, c| {
            let d = c.mean - mean;
            a + (c.cov + d * d.transpose()) * c.weight
        }) / w;
        let mut mix = Mixture::new(comps);
        // Everything lies within a huge threshold: one component remains.
        mix.merge(1e9);
        assert_eq!(mix.len(), 1);
        let c = &mix.components[0];
        assert_relative_eq!(c.weight, w, max_relative = 1e-12);
        assert_relative_eq!(c.mean, mean, max_relative = 1e-10);
        assert_relative_eq!(c.cov, cov, max_relative = 1e-10);
    }
}

/// Components far apart (beyond γm) are not merged; near ones are.
#[test]
fn merge_respects_the_threshold() {
    let p = nalgebra::Matrix4::identity();
    let at = |x: f64| Component::new(0.25, nalgebra::Vector4::new(x, 0.0, 0.0, 0.0), p);
    // Squared distances 1 (merged, ≤ 4) and 100 (kept apart).
    let mut mix = Mixture::new(vec![at(0.0), at(1.0), at(10.0), at(11.0)]);
    mix.merge(4.0);
    assert_eq!(mix.len(), 2);
    let mut means: Vec<f64> = mix.components.iter().map(|c| c.mean[0]).collect();
    means.sort_by(f64::total_cmp);
    assert_relative_eq!(means[0], 0.5);
    assert_relative_eq!(means[1], 10.5);
}

#[test]
fn prune_and_cap_renormalise_a_density() {
    let mut r = rng(12);
    let comps: Vec<Component<4>> = (0..30)
        .map(|i| {
            let w = if i % 5 == 0 { 1e-7 } else { r.random_range(0.1..1.0) };
            Component::new(w, random_vector::<4>(&mut r, 1e4), random_spd::<4>(&mut r, 1.0))
        })
        .collect();
    let total: f64 = comps.iter().map(|c| c.weight).sum();
    let mut heaviest: Vec<f64> = comps.iter().map(|c| c.weight).collect();
    heaviest.sort_by(|a, b| b.total_cmp(a));
    let mut mix = Mixture::new(comps);
    let params = GmParams::default();
    mix.manage_density(&params);
    assert_eq!(mix.len(), params.max_components);
    assert_relative_eq!(mix.total_weight(), 1.0, max_relative = 1e-12);
    // The kept components are the ten heaviest, rescaled.
    let kept: f64 = heaviest[..10].iter().sum();
    let mut got: Vec<f64> = mix.components.iter().map(|c| c.weight).collect();
    got.sort_by(|a, b| b.total_cmp(a));
    for (g, h) in got.iter().zip(&heaviest) {
        assert_relative_eq!(*g, h / kept, max_relative = 1e-12);
    }
    assert!(kept < total);
}

#[test]
fn manage_intensity_keeps_the_expected_cardinality() {
    let mut r = rng(13);
    let comps: Vec<Component<4>> = (0..300)
        .map(|_| {
            Component::new(
                r.random_range(0.0..0.02),
                random_vector::<4>(&mut r, 1e4),
                random_spd::<4>(&mut r, 1.0),
            )
        })
        .collect();
    let mut mix = Mixture::new(comps);
    let mass = mix.total_weight();
    mix.manage_intensity(&GmParams {
        max_components: 100,
        ..GmParams::default()
    });
    assert_eq!(mix.len(), 100);
    assert_relative_eq!(mix.total_weight(), mass, max_relative = 1e-12);
}
