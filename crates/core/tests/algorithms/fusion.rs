//! GCI of Gaussian mixtures and Bernoulli tracks, the Rényi matching cost,
//! label-space matching and the fusion methods, each against an independent
//! computation (grid integration, closed forms, brute force).

use crate::common;

use approx::assert_relative_eq;
use common::{normal_pdf, random_spd, random_vector, rng};
use labelfuse::fusion::gci::{fuse_densities, fuse_tracks, log_normaliser, power, renyi_cost};
use labelfuse::fusion::{
    ConsensusLabels, Coverage, FusionParams, SensorPosterior, Unmatched, gci_gmb, gci_lmb, gci_lsm, match_label_spaces,
    matching_costs, metropolis_weights,
};
use labelfuse::numerics::gaussian::{Component, Mixture};
use labelfuse::types::{FusedTrack, Label, Source, Track};
use nalgebra::{Matrix4, SMatrix, SVector, Vector4};
use rand::RngExt;
use rand::seq::SliceRandom;

/// Riemann sum of `f` over the box `[lo, hi]^D` with `n` points per axis.
fn grid_integral<const D: usize>(
    lo: &SVector<f64, D>,
    hi: &SVector<f64, D>,
    n: usize,
    f: impl Fn(&SVector<f64, D>) -> f64,
) -> f64 {
    let step = (hi - lo) / n as f64;
    let cell: f64 = step.iter().product();
    let mut idx = [0usize; D];
    let mut sum = 0.0;
    loop {
        let x = SVector::<f64, D>::from_fn(|d, _| lo[d] + (idx[d] as f64 + 0.5) * step[d]);
        sum += f(&x);
        let mut d = 0;
        loop {
            idx[d] += 1;
            if idx[d] < n {
                break;
            }
            idx[d] = 0;
            d += 1;
            if d == D {
                return sum * cell;
            }
        }
    }
}

fn mixture_pdf<const D: usize>(p: &Mixture<D>, x: &SVector<f64, D>) -> f64
where
    nalgebra::Const<D>: nalgebra::DimMin<nalgebra::Const<D>, Output = nalgebra::Const<D>>,
{
    p.components
        .iter()
        .map(|c| c.weight * normal_pdf(x, &c.mean, &c.cov))
        .sum()
}

/// The power of a single Gaussian is exact: `(w N(x; m, P))^ω` pointwise.
#[test]
fn power_of_one_gaussian_is_exact() {
    let mut r = rng(40);
    for _ in 0..50 {
        let omega = r.random_range(0.1..0.9);
        let p = Mixture::new(vec![Component::new(
            r.random_range(0.2..3.0),
            random_vector::<4>(&mut r, 5.0),
            random_spd::<4>(&mut r, 2.0),
        )]);
        let pw = power(&p, omega).unwrap();
        for _ in 0..5 {
            let x = p.components[0].mean + random_vector::<4>(&mut r, 2.0);
            assert_relative_eq!(
                mixture_pdf(&pw, &x),
                mixture_pdf(&p, &x).powf(omega),
                max_relative = 1e-9
            );
        }
    }
}

/// K(ω1, ω2) against a grid integral of `p1^ω1 p2^ω2`: exact for single
/// Gaussians (2-D and 4-D); for well-separated 2-D mixtures the power
/// approximation holds to 1e-6 relative.
#[test]
fn normaliser_matches_grid_integration() {
    let mut r = rng(41);
    for case in 0..10 {
        let (w1, w2) = {
            let a = r.random_range(0.2..0.8);
            (a, 1.0 - a)
        };
        // 2-D single Gaussians.
        let p1 = Mixture::single(random_vector::<2>(&mut r, 3.0), random_spd::<2>(&mut r, 2.0));
        let p2 = Mixture::single(random_vector::<2>(&mut r, 3.0), random_spd::<2>(&mut r, 2.0));
        let k = log_normaliser(&p1, &p2, w1, w2).unwrap().exp();
        let lo = SVector::<f64, 2>::repeat(-30.0);
        let grid = grid_integral(&lo, &-lo, 600, |x| {
            mixture_pdf(&p1, x).powf(w1) * mixture_pdf(&p2, x).powf(w2)
        });
        assert_relative_eq!(k, grid, max_relative = 1e-6);

        // 2-D mixtures whose components are far apart (the regime where the
        // power approximation is accurate).
        let sep = |r: &mut rand_chacha::ChaCha8Rng, centre: f64| {
            let mut m = Mixture::new(vec![
                Component::new(0.3, SVector::<f64, 2>::new(centre, 0.0), random_spd::<2>(r, 1.0)),
                Component::new(0.7, SVector::<f64, 2>::new(centre + 40.0, 5.0), random_spd::<2>(r, 1.0)),
            ]);
            m.rescale_to(1.0);
            m
        };
        let (q1, q2) = (sep(&mut r, -20.0), sep(&mut r, -19.0));
        let k = log_normaliser(&q1, &q2, w1, w2).unwrap().exp();
        let lo = SVector::<f64, 2>::new(-45.0, -25.0);
        let hi = SVector::<f64, 2>::new(45.0, 30.0);
        let grid = grid_integral(&lo, &hi, 900, |x| {
            mixture_pdf(&q1, x).powf(w1) * mixture_pdf(&q2, x).powf(w2)
        });
        assert_relative_eq!(k, grid, max_relative = 1e-6);

        if case < 2 {
            // 4-D single Gaussians on a 40⁴ grid.
            let p1 = Mixture::single(random_vector::<4>(&mut r, 1.0), random_spd::<4>(&mut r, 1.0));
            let p2 = Mixture::single(random_vector::<4>(&mut r, 1.0), random_spd::<4>(&mut r, 1.0));
            let k = log_normaliser(&p1, &p2, w1, w2).unwrap().exp();
            let lo = SVector::<f64, 4>::repeat(-9.0);
            let grid = grid_integral(&lo, &-lo, 40, |x| {
                mixture_pdf(&p1, x).powf(w1) * mixture_pdf(&p2, x).powf(w2)
            });
            assert_relative_eq!(k, grid, max_relative = 1e-3);
        }
    }
}

/// Single-Gaussian GCI is covariance intersection:
/// `P⁻¹ = ω1 P1⁻¹ + ω2 P2⁻¹`, `P⁻¹ m = ω1 P1⁻¹ m1 + ω2 P2⁻¹ m2`.
#[test]
fn single_gaussian_gci_is_covariance_intersection() {
    let mut r = rng(42);
    for _ in 0..100 {
        let w1 = r.random_range(0.05..0.95);
        let (m1, p1) = (random_vector::<4>(&mut r, 10.0), random_spd::<4>(&mut r, 3.0));
        let (m2, p2) = (random_vector::<4>(&mut r, 10.0), random_spd::<4>(&mut r, 3.0));
        let (_, fused) = fuse_densities(&Mixture::single(m1, p1), &Mixture::single(m2, p2), w1, 1.0 - w1).unwrap();
        assert_eq!(fused.len(), 1);
        let i1 = p1.try_inverse().unwrap();
        let i2 = p2.try_inverse().unwrap();
        let info = i1 * w1 + i2 * (1.0 - w1);
        let cov = info.try_inverse().unwrap();
        let mean = cov * (i1 * m1 * w1 + i2 * m2 * (1.0 - w1));
        let c = &fused.components[0];
        assert_relative_eq!(c.weight, 1.0, max_relative = 1e-12);
        assert_relative_eq!(c.cov, cov, epsilon = 1e-9, max_relative = 1e-8);
        assert_relative_eq!(c.mean, mean, epsilon = 1e-8, max_relative = 1e-8);
    }
}

/// Two sensors' posteriors with equal weights.
fn equal_pair<'a>(s1: &'a [Track], s2: &'a [Track]) -> [SensorPosterior<'a>; 2] {
    [
        SensorPosterior::new(Source::Sensor(1), 0.5, s1),
        SensorPosterior::new(Source::Sensor(2), 0.5, s2),
    ]
}

fn track(label: (u32, u32), r: f64, density: Mixture<4>) -> Track {
    Track {
        label: Label::new(label.0, label.1),
        existence: r,
        density,
    }
}

fn random_track(r: &mut rand_chacha::ChaCha8Rng, label: (u32, u32), centre: Vector4<f64>, components: usize) -> Track {
    let mut d = Mixture::new(
        (0..components)
            .map(|_| {
                Component::new(
                    r.random_range(0.2..1.0),
                    centre + random_vector::<4>(r, 1.0),
                    random_spd::<4>(r, 1.5),
                )
            })
            .collect(),
    );
    d.rescale_to(1.0);
    track(label, r.random_range(0.3..0.99), d)
}

/// Fusing a track with itself returns it: r and p unchanged. Exact for one
/// component; for a mixture whose components are well apart (as mixture
/// management leaves them) up to the GM power approximation.
#[test]
fn fusing_a_track_with_itself_returns_it() {
    let mut r = rng(43);
    for n in [1, 3] {
        for _ in 0..20 {
            let centre = random_vector::<4>(&mut r, 50.0);
            let mut t = random_track(&mut r, (0, 0), centre, n);
            for (i, c) in t.density.components.iter_mut().enumerate() {
                c.mean[0] += 30.0 * i as f64;
            }
            let (mut f, _) = fuse_tracks(&t, &t, 0.5, 0.5).unwrap();
            f.density.manage_density(&Default::default());
            let tol: f64 = if n == 1 { 1e-9 } else { 1e-6 };
            assert_relative_eq!(f.existence, t.existence, max_relative = tol);
            let (fm, fc) = f.density.moments();
            let (tm, tc) = t.density.moments();
            assert_relative_eq!(fm, tm, epsilon = 1e-6, max_relative = tol);
            assert_relative_eq!(fc, tc, epsilon = 1e-6, max_relative = tol);
            for x in [tm, tm + random_vector::<4>(&mut r, 2.0)] {
                assert_relative_eq!(
                    f.density.pdf(&x),
                    t.density.pdf(&x),
                    epsilon = 1e-15,
                    max_relative = tol * 10.0
                );
            }
        }
    }
}

/// Bhattacharyya coefficient of two Gaussians, closed form.
fn bhattacharyya(m1: &Vector4<f64>, p1: &Matrix4<f64>, m2: &Vector4<f64>, p2: &Matrix4<f64>) -> f64 {
    let p = (p1 + p2) / 2.0;
    let d = m1 - m2;
    let db = (d.transpose() * p.try_inverse().unwrap() * d)[0] / 8.0
        + 0.5 * (p.determinant() / (p1.determinant() * p2.determinant()).sqrt()).ln();
    (-db).exp()
}

#[test]
fn renyi_cost_matches_closed_forms() {
    let mut r = rng(44);
    for _ in 0..100 {
        let (m1, p1) = (random_vector::<4>(&mut r, 3.0), random_spd::<4>(&mut r, 2.0));
        let (m2, p2) = (random_vector::<4>(&mut r, 3.0), random_spd::<4>(&mut r, 2.0));
        let (r1, r2) = (r.random_range(0.01..0.99), r.random_range(0.01..0.99));
        let t1 = track((0, 0), r1, Mixture::single(m1, p1));
        let t2 = track((0, 1), r2, Mixture::single(m2, p2));
        // Zero for identical tracks.
        assert!(renyi_cost(&t1, &t1, 0.5).unwrap().abs() < 1e-12);
        // α = 0.5: −2 ln(√((1−r1)(1−r2)) + √(r1 r2) BC).
        let bc = bhattacharyya(&m1, &p1, &m2, &p2);
        let want = -2.0 * (((1.0 - r1) * (1.0 - r2)).sqrt() + (r1 * r2).sqrt() * bc).ln();
        assert_relative_eq!(renyi_cost(&t1, &t2, 0.5).unwrap(), want, max_relative = 1e-9);
    }
}

/// α ≠ 0.5: the definition `R_α(f‖g) = 1/(α−1) ln ∫ f^α g^(1−α)` for two
/// Bernoulli densities, `∫ f^α g^β = (1−r1)^α (1−r2)^β + r1^α r2^β ∫ p1^α p2^β`,
/// with the spatial integral on a 4-D grid. Not symmetric.
#[test]
fn renyi_cost_matches_the_definition_off_half() {
    let mut r = rng(45);
    for alpha in [0.3, 0.7] {
        let (m1, p1) = (random_vector::<4>(&mut r, 1.0), random_spd::<4>(&mut r, 1.0));
        let (m2, p2) = (random_vector::<4>(&mut r, 1.0), random_spd::<4>(&mut r, 1.0));
        let (r1, r2) = (0.8, 0.6);
        let t1 = track((0, 0), r1, Mixture::single(m1, p1));
        let t2 = track((0, 1), r2, Mixture::single(m2, p2));
        let beta = 1.0 - alpha;
        let lo = SVector::<f64, 4>::repeat(-9.0);
        let spatial = grid_integral(&lo, &-lo, 40, |x| {
            normal_pdf(x, &m1, &p1).powf(alpha) * normal_pdf(x, &m2, &p2).powf(beta)
        });
        let integral = (1.0 - r1).powf(alpha) * (1.0 - r2).powf(beta) + r1.powf(alpha) * r2.powf(beta) * spatial;
        let want = integral.ln() / (alpha - 1.0);
        assert_relative_eq!(renyi_cost(&t1, &t2, alpha).unwrap(), want, max_relative = 1e-3);
        let swapped = renyi_cost(&t2, &t1, alpha).unwrap();
        assert!((swapped - want).abs() > 1e-4, "asymmetric for α = {alpha}");
    }
}

#[test]
fn renyi_cost_grows_with_separation() {
    let p = Matrix4::from_diagonal(&Vector4::new(2.0, 2.0, 10.0, 10.0));
    let base = track((0, 0), 0.95, Mixture::single(Vector4::zeros(), p));
    let mut last = 0.0;
    for d in [0.5, 1.0, 2.0, 4.0, 8.0, 16.0] {
        let other = track((0, 1), 0.95, Mixture::single(Vector4::new(d, 0.0, 0.0, 0.0), p));
        let c = renyi_cost(&base, &other, 0.5).unwrap();
        assert!(c > last, "cost {c} at {d} m not above {last}");
        last = c;
    }
}

/// Two sensors see the same targets under unrelated labels: sensor 2 is a
/// noisy copy of sensor 1, relabelled by a hidden permutation, with some
/// tracks dropped and spurious ones added. GCI-LSM pairs every true pair and
/// leaves the spurious ones out (the paper's rule for unmatched tracks);
/// GCI-LMB, pairing equal labels, loses them.
#[test]
fn matching_recovers_a_hidden_permutation_where_label_fusion_fails() {
    let mut r = rng(46);
    let params = FusionParams {
        unmatched: Unmatched::Drop,
        ..FusionParams::default()
    };
    for case in 0..50 {
        let n = r.random_range(3..9);
        let s1: Vec<Track> = (0..n)
            .map(|i| {
                let centre = Vector4::new(i as f64 * 200.0 - 800.0, r.random_range(-800.0..800.0), 10.0, -5.0);
                let k = r.random_range(1..3);
                let mut t = random_track(&mut r, (0, i as u32), centre, k);
                t.existence = r.random_range(0.6..0.999);
                t
            })
            .collect();
        let mut perm: Vec<u32> = (0..n as u32).collect();
        perm.shuffle(&mut r);
        let keep: Vec<bool> = (0..n).map(|_| r.random::<f64>() > 0.25).collect();
        let mut s2: Vec<Track> = Vec::new();
        let mut truth: Vec<(usize, Label)> = Vec::new();
        for (i, t) in s1.iter().enumerate() {
            if keep[i] {
                let mut u = t.clone();
                u.label = Label::new(3, perm[i]);
                u.density
                    .components
                    .iter_mut()
                    .for_each(|c| c.mean += random_vector::<4>(&mut r, 0.5));
                u.existence = (t.existence + r.random_range(-0.05..0.05)).clamp(0.5, 0.999);
                truth.push((i, u.label));
                s2.push(u);
            }
        }
        for k in 0..r.random_range(0..4) {
            let far = Vector4::new(r.random_range(-900.0..900.0), 2000.0 + 300.0 * k as f64, 0.0, 0.0);
            let mut t = random_track(&mut r, (3, 100 + k), far, 1);
            t.existence = r.random_range(0.5..0.99);
            s2.push(t);
        }
        s2.shuffle(&mut r);
        let costs = matching_costs(&s1, &s2, params.alpha, params.spatial_gate).unwrap();
        let mut pairs: Vec<(usize, Label)> = match_label_spaces(&costs, s2.len(), params.match_threshold)
            .into_iter()
            .map(|(i, j)| (i, s2[j].label))
            .collect();
        pairs.sort();
        assert_eq!(pairs, truth, "case {case}");

        let inputs = equal_pair(&s1, &s2);
        let lsm = gci_lsm(&inputs, &params).unwrap();
        assert_eq!(lsm.len(), truth.len(), "case {case}");
        for f in &lsm {
            assert!(f.track.existence > 0.5, "case {case}: {f:?}");
            let (i, l2) = (f.sources[0].1.index as usize, f.sources[1].1);
            assert!(truth.contains(&(i, l2)), "case {case}: wrong pair");
        }
        // Label-wise fusion pairs (0, i) with (3, j): no label is shared.
        assert!(gci_lmb(&inputs, &params).unwrap().is_empty());
    }
}

/// Every fusion map of `n1` onto `n2` tracks: each sensor-1 track paired
/// with a distinct sensor-2 track or unpaired (None).
fn fusion_maps(n1: usize, n2: usize) -> Vec<Vec<Option<usize>>> {
    fn rec(
        n1: usize,
        n2: usize,
        used: &mut Vec<bool>,
        cur: &mut Vec<Option<usize>>,
        out: &mut Vec<Vec<Option<usize>>>,
    ) {
        if cur.len() == n1 {
            out.push(cur.clone());
            return;
        }
        cur.push(None);
        rec(n1, n2, used, cur, out);
        cur.pop();
        for j in 0..n2 {
            if !used[j] {
                used[j] = true;
                cur.push(Some(j));
                rec(n1, n2, used, cur, out);
                cur.pop();
                used[j] = false;
            }
        }
    }
    let mut all = Vec::new();
    rec(n1, n2, &mut vec![false; n2], &mut Vec::new(), &mut all);
    all
}

/// GCI-GMB with K = 1 is the fusion on the single best fusion map, found
/// here by brute force over every map with its weight from the definition.
#[test]
fn gmb_with_one_map_is_the_best_map_fusion() {
    let mut r = rng(47);
    let params = FusionParams {
        gmb_hypotheses: 1,
        spatial_gate: f64::INFINITY,
        ..FusionParams::default()
    };
    for case in 0..30 {
        let make = |r: &mut rand_chacha::ChaCha8Rng, sensor: u32, n: usize| -> Vec<Track> {
            (0..n)
                .map(|i| random_track(r, (sensor, i as u32), Vector4::new(i as f64 * 3.0, 0.0, 0.0, 0.0), 1))
                .collect()
        };
        let (n1, n2) = (r.random_range(1..4), r.random_range(1..4));
        let (s1, s2) = (make(&mut r, 1, n1), make(&mut r, 2, n2));
        let (w1, w2) = (0.5, 0.5);
        // Every fusion map: each sensor-1 track paired with a distinct sensor-2
        // track or unpaired. W(τ) = Π pairs (a + b) · Π unpaired (1 − r)^ω.
        let mut best: Option<(f64, Vec<Option<usize>>)> = None;
        for tau in fusion_maps(s1.len(), s2.len()) {
            let mut w = 1.0;
            let mut paired2 = vec![false; s2.len()];
            for (i, t) in tau.iter().enumerate() {
                match t {
                    Some(j) => {
                        paired2[*j] = true;
                        let k = log_normaliser(&s1[i].density, &s2[*j].density, w1, w2).unwrap().exp();
                        let (r1, r2) = (s1[i].existence, s2[*j].existence);
                        w *= r1.powf(w1) * r2.powf(w2) * k + (1.0 - r1).powf(w1) * (1.0 - r2).powf(w2);
                    }
                    None => w *= (1.0 - s1[i].existence).powf(w1),
                }
            }
            for (j, p) in paired2.iter().enumerate() {
                if !p {
                    w *= (1.0 - s2[j].existence).powf(w2);
                }
            }
            if best.as_ref().is_none_or(|b| w > b.0) {
                best = Some((w, tau));
            }
        }
        let (_, tau) = best.unwrap();
        let inputs = equal_pair(&s1, &s2);
        let gmb = gci_gmb(&inputs, &params).unwrap();
        let expected: Vec<(usize, usize)> = tau.iter().enumerate().filter_map(|(i, t)| t.map(|j| (i, j))).collect();
        assert_eq!(gmb.len(), expected.len(), "case {case}");
        for (f, &(i, j)) in gmb.iter().zip(&expected) {
            let (mut want, _) = fuse_tracks(&s1[i], &s2[j], w1, w2).unwrap();
            want.density.manage_density(&params.mixture);
            assert_eq!(f.track.label, s1[i].label);
            assert_relative_eq!(f.track.existence, want.existence, max_relative = 1e-9);
            assert_relative_eq!(
                f.track.density.moments().0,
                want.density.moments().0,
                max_relative = 1e-9
            );
        }
    }
}

/// Algorithm 1 with three sensors and equal weights does not depend on the
/// order in which sensors are folded in, for single-Gaussian tracks (the GM
/// power is then exact and GCI is associative). With mixtures the power
/// approximation and mixture management make the order matter slightly.
#[test]
fn three_sensor_fusion_is_independent_of_order() {
    let mut r = rng(48);
    let params = FusionParams::default();
    for _ in 0..20 {
        let centres: Vec<Vector4<f64>> = (0..4).map(|i| Vector4::new(i as f64 * 300.0, 0.0, 5.0, 5.0)).collect();
        let mut sensors: Vec<Vec<Track>> = Vec::new();
        for s in 0..3 {
            let mut tracks = Vec::new();
            for (i, c) in centres.iter().enumerate() {
                let c = c + random_vector::<4>(&mut r, 1.0);
                tracks.push(random_track(&mut r, (s, i as u32), c, 1));
            }
            sensors.push(tracks);
        }
        let fuse = |order: [usize; 3]| -> Vec<FusedTrack> {
            let inputs: Vec<SensorPosterior> = order
                .iter()
                .map(|&s| SensorPosterior::new(Source::Sensor(s as u32), 1.0 / 3.0, &sensors[s]))
                .collect();
            let mut f = gci_lsm(&inputs, &params).unwrap();
            f.sort_by(|a, b| a.track.density.components[0].mean[0].total_cmp(&b.track.density.components[0].mean[0]));
            f
        };
        let a = fuse([0, 1, 2]);
        for order in [[2, 1, 0], [1, 2, 0], [0, 2, 1]] {
            let b = fuse(order);
            assert_eq!(a.len(), b.len());
            for (x, y) in a.iter().zip(&b) {
                assert_relative_eq!(x.track.existence, y.track.existence, max_relative = 1e-9);
                let (cx, cy) = (&x.track.density.components[0], &y.track.density.components[0]);
                assert_relative_eq!(cx.mean, cy.mean, max_relative = 1e-9);
                assert_relative_eq!(cx.cov, cy.cov, max_relative = 1e-9);
            }
        }
    }
}

#[test]
fn metropolis_weights_of_a_path_graph() {
    // 0 - 1 - 2: degrees 1, 2, 1.
    let w = metropolis_weights(3, &[(0, 1), (1, 2)]);
    let third = 1.0 / 3.0;
    let want = [
        [1.0 - third, third, 0.0],
        [third, third, third],
        [0.0, third, 1.0 - third],
    ];
    for i in 0..3 {
        for j in 0..3 {
            assert_relative_eq!(w[i][j], want[i][j], max_relative = 1e-12);
            assert_relative_eq!(w[i][j], w[j][i]);
        }
        assert_relative_eq!(w[i].iter().sum::<f64>(), 1.0, max_relative = 1e-12);
    }
    // Fully connected: equal weights.
    let w = metropolis_weights(4, &[(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]);
    assert!(w.iter().flatten().all(|&x| (x - 0.25).abs() < 1e-12));
}

/// Consensus labels follow shared sources from scan to scan, even when one
/// sensor relabels its track, and new tracks get new labels.
#[test]
fn consensus_labels_persist() {
    let t = |l: (u32, u32)| track(l, 0.9, Mixture::single(Vector4::zeros(), Matrix4::identity()));
    let fused = |sources: Vec<(u32, (u32, u32))>| FusedTrack {
        track: t((99, 99)),
        sources: sources
            .into_iter()
            .map(|(s, l)| (Source::Sensor(s), Label::new(l.0, l.1)))
            .collect(),
    };
    let mut c = ConsensusLabels::new();
    let mut k0 = vec![
        fused(vec![(1, (0, 0)), (2, (0, 5))]),
        fused(vec![(1, (0, 1)), (2, (0, 6))]),
    ];
    c.assign(0, &mut k0);
    let (a, b) = (k0[0].track.label, k0[1].track.label);
    assert_ne!(a, b);
    // Scan 1: sensor 1 relabelled the first target; order swapped; a new track.
    let mut k1 = vec![
        fused(vec![(1, (0, 1)), (2, (0, 6))]),
        fused(vec![(1, (1, 3)), (2, (0, 5))]),
        fused(vec![(1, (1, 4)), (2, (1, 0))]),
    ];
    c.assign(1, &mut k1);
    assert_eq!(k1[0].track.label, b);
    assert_eq!(k1[1].track.label, a);
    assert_eq!(k1[2].track.label, Label::new(1, 0));
    // Scan 2: the first target now only through sensor 1's new label.
    let mut k2 = vec![fused(vec![(1, (1, 3)), (2, (2, 0))])];
    c.assign(2, &mut k2);
    assert_eq!(k2[0].track.label, a);
}

/// Consensus labels against their definition, computed over every pair of
/// fused and previous tracks: the greatest number of shared sources first,
/// ties to the lower fused then previous index, each previous label used once.
#[test]
fn consensus_labels_match_the_all_pairs_rule() {
    let mut r = rng(54);
    let t = || track((99, 99), 0.9, Mixture::single(Vector4::zeros(), Matrix4::identity()));
    let random_fused = |r: &mut rand_chacha::ChaCha8Rng, n: usize| -> Vec<FusedTrack> {
        (0..n)
            .map(|_| FusedTrack {
                track: t(),
                sources: (1..=r.random_range(1..5))
                    .map(|s| (Source::Sensor(s), Label::new(0, r.random_range(0..6))))
                    .collect(),
            })
            .collect()
    };
    for case in 0..200 {
        let mut c = ConsensusLabels::new();
        let n = r.random_range(0..12);
        let mut prev = random_fused(&mut r, n);
        c.assign(0, &mut prev);
        let n = r.random_range(0..12);
        let mut now = random_fused(&mut r, n);
        let mut want: Vec<Option<Label>> = vec![None; now.len()];
        let mut candidates = Vec::new();
        for (i, f) in now.iter().enumerate() {
            for (p, g) in prev.iter().enumerate() {
                let shared = f.sources.iter().filter(|s| g.sources.contains(s)).count();
                if shared > 0 {
                    candidates.push((std::cmp::Reverse(shared), i, p));
                }
            }
        }
        candidates.sort();
        let mut taken = vec![false; prev.len()];
        for (_, i, p) in candidates {
            if want[i].is_none() && !taken[p] {
                want[i] = Some(prev[p].track.label);
                taken[p] = true;
            }
        }
        c.assign(1, &mut now);
        let mut fresh = 0;
        for (f, w) in now.iter().zip(want) {
            let expected = w.unwrap_or_else(|| {
                fresh += 1;
                Label::new(1, fresh - 1)
            });
            assert_eq!(f.track.label, expected, "case {case}");
        }
    }
}

/// A covariance matrix helper check: fused covariances stay SPD over a long
/// chain of folds (GCI never loses positive definiteness).
#[test]
fn repeated_fusion_keeps_covariances_spd() {
    let mut r = rng(49);
    let mut t = random_track(&mut r, (0, 0), Vector4::zeros(), 3);
    for _ in 0..200 {
        let centre = random_vector::<4>(&mut r, 1.0);
        let other = random_track(&mut r, (1, 0), centre, 2);
        let (mut f, _) = fuse_tracks(&t, &other, 0.7, 0.3).unwrap();
        f.density.manage_density(&Default::default());
        for c in &f.density.components {
            let c: &SMatrix<f64, 4, 4> = &c.cov;
            assert_eq!(*c, c.transpose());
            assert!(c.symmetric_eigenvalues().min() > 0.0);
        }
        assert!(f.existence.is_finite());
        t = f;
    }
}

/// The position-only bound used to skip far pairs never undercuts ln K.
#[test]
fn normaliser_upper_bound_holds() {
    use labelfuse::fusion::gci::{Prepared, log_normaliser_prepared, log_normaliser_upper_bound};
    let mut r = rng(50);
    for _ in 0..500 {
        let w1 = r.random_range(0.1..0.9);
        let (n1, n2) = (r.random_range(1..4), r.random_range(1..4));
        let c1 = random_vector::<4>(&mut r, 20.0);
        let c2 = random_vector::<4>(&mut r, 20.0);
        let a = random_track(&mut r, (0, 0), c1, n1).density;
        let b = random_track(&mut r, (0, 1), c2, n2).density;
        let (pa, pb) = (Prepared::new(&a).unwrap(), Prepared::new(&b).unwrap());
        let exact = log_normaliser_prepared(&pa, &pb, w1, 1.0 - w1).unwrap();
        let bound = log_normaliser_upper_bound(&pa, &pb, w1, 1.0 - w1);
        assert!(bound >= exact - 1e-9, "bound {bound} < ln K {exact}");
    }
}

/// GCI-PHD: the fused intensity `D1^½ D2^½` of two single-target intensities
/// has mass `√(w1 w2) · BC` (closed-form Bhattacharyya coefficient), and an
/// intensity fused with itself keeps its mass.
#[test]
fn phd_fusion_mass_matches_the_bhattacharyya_coefficient() {
    use labelfuse::fusion::{SensorIntensity, gci_phd};
    let mut r = rng(51);
    let params = FusionParams::default();
    for _ in 0..50 {
        let (m1, p1) = (random_vector::<4>(&mut r, 2.0), random_spd::<4>(&mut r, 2.0));
        let (m2, p2) = (random_vector::<4>(&mut r, 2.0), random_spd::<4>(&mut r, 2.0));
        let (w1, w2) = (r.random_range(0.5..2.0), r.random_range(0.5..2.0));
        let d1 = Mixture::new(vec![Component::new(w1, m1, p1)]);
        let d2 = Mixture::new(vec![Component::new(w2, m2, p2)]);
        let inputs = [
            SensorIntensity {
                source: Source::Sensor(1),
                weight: 0.5,
                intensity: &d1,
                coverage: Coverage::Everywhere,
            },
            SensorIntensity {
                source: Source::Sensor(2),
                weight: 0.5,
                intensity: &d2,
                coverage: Coverage::Everywhere,
            },
        ];
        let fused = gci_phd(&inputs, &params.phd_mixture).unwrap();
        let want = (w1 * w2).sqrt() * bhattacharyya(&m1, &p1, &m2, &p2);
        assert_relative_eq!(fused.total_weight(), want, max_relative = 1e-9);
        let same = [
            inputs[0],
            SensorIntensity {
                source: Source::Sensor(2),
                weight: 0.5,
                intensity: &d1,
                coverage: Coverage::Everywhere,
            },
        ];
        assert_relative_eq!(
            gci_phd(&same, &params.phd_mixture).unwrap().total_weight(),
            w1,
            max_relative = 1e-9
        );
    }
}

/// The spatial index of the fusion gate loses no pair: every pair whose
/// exact `−ln K(ω1, ω2)` is within the gate is a candidate, on tracks spread
/// over a wide area (the index's tree path), with mixtures, wide tracks and
/// uneven weights. The index must also prune, or this test would pass with
/// all pairs.
#[test]
fn gate_candidates_keep_every_pair_within_the_gate() {
    use labelfuse::fusion::gci::{Prepared, gate_candidates, log_normaliser_prepared};
    let mut r = rng(51);
    for case in 0..6 {
        let spread = |r: &mut rand_chacha::ChaCha8Rng, n: usize, sensor: u32| -> Vec<Track> {
            (0..n)
                .map(|i| {
                    // Targets on a coarse lattice so both sides have near pairs.
                    let c = Vector4::new((i % 12) as f64 * 40.0, (i / 12) as f64 * 40.0, 0.0, 0.0);
                    let (jitter, k) = (random_vector::<4>(r, 8.0), r.random_range(1..4));
                    let mut t = random_track(r, (sensor, i as u32), c + jitter, k);
                    if i % 9 == 0 {
                        t.density.components.iter_mut().for_each(|c| c.cov *= 60.0);
                    }
                    t
                })
                .collect()
        };
        let (a, b) = (spread(&mut r, 120, 1), spread(&mut r, 100, 2));
        let pa: Vec<Prepared<4>> = a.iter().map(|t| Prepared::new(&t.density).unwrap()).collect();
        let pb: Vec<Prepared<4>> = b.iter().map(|t| Prepared::new(&t.density).unwrap()).collect();
        let w1 = [0.5, 0.2, 0.8][case % 3];
        let gate = [10.0, 3.0][case % 2];
        let found = gate_candidates(&pa, &pb, w1, 1.0 - w1, gate);
        let mut within = 0;
        for (i, x) in pa.iter().enumerate() {
            assert!(found[i].windows(2).all(|w| w[0] < w[1]), "ascending");
            for (j, y) in pb.iter().enumerate() {
                if -log_normaliser_prepared(x, y, w1, 1.0 - w1).unwrap() <= gate {
                    within += 1;
                    assert!(found[i].contains(&j), "case {case}: pair ({i}, {j}) lost");
                }
            }
        }
        let candidates: usize = found.iter().map(Vec::len).sum();
        assert!(within > 20, "case {case}: {within} pairs within the gate");
        assert!(
            candidates < a.len() * b.len() / 4,
            "case {case}: {candidates} candidates"
        );
    }
}

/// Sparse costs in several independent clusters, `+∞` elsewhere.
fn clustered_costs(r: &mut rand_chacha::ChaCha8Rng, n1: usize, n2: usize, lo: f64, hi: f64) -> Vec<Vec<f64>> {
    let cluster1: Vec<usize> = (0..n1).map(|_| r.random_range(0..5)).collect();
    let cluster2: Vec<usize> = (0..n2).map(|_| r.random_range(0..5)).collect();
    (0..n1)
        .map(|i| {
            (0..n2)
                .map(|j| {
                    if cluster1[i] == cluster2[j] && r.random::<f64>() < 0.7 {
                        r.random_range(lo..hi)
                    } else {
                        f64::INFINITY
                    }
                })
                .collect()
        })
        .collect()
}

/// The whole `n1 × (n2 + n1)` matrix `[C | diag(d)]`, keeping the entries
/// of `C` that `keep` accepts.
fn augmented(
    costs: &[Vec<f64>],
    n2: usize,
    d: f64,
    keep: impl Fn(f64) -> bool,
) -> labelfuse::numerics::assignment::CostMatrix {
    let n1 = costs.len();
    let mut m = labelfuse::numerics::assignment::CostMatrix::forbidden(n1, n2 + n1).unwrap();
    for (i, row) in costs.iter().enumerate() {
        for (j, &c) in row.iter().enumerate() {
            if keep(c) {
                m.set(i, j, c).unwrap();
            }
        }
        m.set(i, n2 + i, d).unwrap();
    }
    m
}

/// Matching group by group gives the assignment of the whole matrix
/// `[C | diag(Γm)]`, solved at once.
#[test]
fn label_matching_by_groups_equals_the_whole_assignment() {
    use labelfuse::numerics::assignment::best_assignment;
    let mut r = rng(52);
    let threshold = 10.0;
    for case in 0..300 {
        let (n1, n2) = (r.random_range(0..14), r.random_range(0..14));
        let costs = clustered_costs(&mut r, n1, n2, 0.0, 14.0);
        let got = match_label_spaces(&costs, n2, threshold);
        if n1 == 0 {
            assert!(got.is_empty());
            continue;
        }
        let m = augmented(&costs, n2, threshold, |c| c < threshold);
        let best = best_assignment(&m).unwrap();
        let want: Vec<(usize, usize)> = best.cols.iter().copied().enumerate().filter(|&(_, j)| j < n2).collect();
        assert_eq!(got, want, "case {case}");
    }
}

/// GCI-GMB's K best fusion maps found group by group are Murty's K best on
/// the whole `n1 × (n2 + n1)` matrix: the same maps at the same costs.
#[test]
fn gmb_maps_by_groups_equal_murty_on_the_whole_matrix() {
    use labelfuse::fusion::SparseCosts;
    use labelfuse::fusion::methods::gmb_maps;
    use labelfuse::numerics::assignment::murty;
    let mut r = rng(53);
    for case in 0..200 {
        let (n1, n2) = (r.random_range(1..9), r.random_range(0..9));
        let costs = clustered_costs(&mut r, n1, n2, -6.0, -0.01);
        let k = r.random_range(1..25);
        let got = gmb_maps(&SparseCosts::from_dense(&costs, n2), k);
        let m = augmented(&costs, n2, 0.0, f64::is_finite);
        let want = murty(&m, k);
        assert_eq!(got.len(), want.len(), "case {case}");
        for (g, w) in got.iter().zip(&want) {
            assert_relative_eq!(g.cost, w.cost, epsilon = 1e-12);
            assert_relative_eq!(g.cost, m.cost_of(&g.cols), epsilon = 1e-12);
        }
        let sorted = |maps: &[labelfuse::numerics::assignment::Assignment]| {
            let mut c: Vec<Vec<usize>> = maps.iter().map(|a| a.cols.clone()).collect();
            c.sort();
            c
        };
        // Continuous costs: no ties, so the same set of maps.
        assert_eq!(sorted(&got), sorted(&want), "case {case}");
    }
}

/// `fusion.unmatched = "floor"` against the joint GCI of three sensors'
/// Bernoullis, evaluated directly: a sensor that does not hold a target
/// stands for a Bernoulli at the floor with the same density, so the fused
/// existence is `Π r_s^ω / (Π (1 − r_s)^ω + Π r_s^ω)`, whatever the order of
/// the fold and whichever sensor starts it; with `drop`, a target not held
/// by every sensor is gone.
#[test]
fn unmatched_tracks_are_fused_with_a_floor_counterpart_as_the_joint_gci_says() {
    let mut rng = rng(77);
    let floor = 1e-4;
    for case in 0..50 {
        // Eight targets far apart, each held by a random non-empty subset.
        let mut holders: Vec<[bool; 3]> = Vec::new();
        let mut sensors: Vec<Vec<Track>> = vec![Vec::new(); 3];
        let mut truth: Vec<(Vector4<f64>, f64)> = Vec::new();
        for t in 0..8u32 {
            let held = loop {
                let h = [rng.random_bool(0.6), rng.random_bool(0.6), rng.random_bool(0.6)];
                if h.iter().any(|&x| x) {
                    break h;
                }
            };
            let centre = Vector4::new(500.0 * t as f64, 0.0, 1.0, 0.0);
            let cov = random_spd::<4>(&mut rng, 1.0);
            let mut joint = (0.0, 0.0); // ln Π r^ω, ln Π (1 − r)^ω
            for (s, tracks) in sensors.iter_mut().enumerate() {
                let r = if held[s] { rng.random_range(0.6..0.99) } else { floor };
                if held[s] {
                    tracks.push(track((t, s as u32), r, Mixture::single(centre, cov)));
                }
                joint.0 += r.ln() / 3.0;
                joint.1 += (1.0 - r).ln() / 3.0;
            }
            holders.push(held);
            truth.push((centre, 1.0 / (1.0 + (joint.1 - joint.0).exp())));
        }
        for tracks in &mut sensors {
            tracks.shuffle(&mut rng);
        }
        let inputs: Vec<SensorPosterior> = sensors
            .iter()
            .enumerate()
            .map(|(s, tracks)| SensorPosterior::new(Source::Sensor(s as u32 + 1), 1.0 / 3.0, tracks))
            .collect();
        let floor_params = FusionParams {
            unmatched: Unmatched::Floor,
            unmatched_floor: floor,
            ..FusionParams::default()
        };
        let fused = gci_lsm(&inputs, &floor_params).unwrap();
        for (t, (centre, r)) in truth.iter().enumerate() {
            let found: Vec<&FusedTrack> = fused
                .iter()
                .filter(|f| (f.track.density.heaviest().unwrap().mean - centre).norm() < 1e-6)
                .collect();
            if *r < floor {
                assert!(found.is_empty(), "case {case}, target {t}");
                continue;
            }
            assert_eq!(found.len(), 1, "case {case}, target {t}: {:?}", holders[t]);
            assert_relative_eq!(found[0].track.existence, *r, max_relative = 1e-9);
            let mut from: Vec<Source> = found[0].sources.iter().map(|(s, _)| *s).collect();
            from.sort();
            let expected: Vec<Source> = (0..3)
                .filter(|&s| holders[t][s])
                .map(|s| Source::Sensor(s as u32 + 1))
                .collect();
            assert_eq!(from, expected, "case {case}, target {t}: its sources");
        }
        // The paper's rule: only the targets every sensor holds.
        let paper = FusionParams {
            unmatched: Unmatched::Drop,
            ..FusionParams::default()
        };
        let dropped = gci_lsm(&inputs, &paper).unwrap();
        assert_eq!(dropped.len(), holders.iter().filter(|h| h.iter().all(|&x| x)).count());
    }
}
