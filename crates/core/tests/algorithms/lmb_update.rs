//! The LMB update against brute-force enumeration of every joint association
//! with the three outcomes of docs/math.md section 2 (absent, missed, measurement j).

use crate::common;

use approx::assert_relative_eq;
use common::{normal_pdf, random_spd, rng};
use labelfuse::filter::lmb::{LmbParams, gate, groups, marginals, update};
use labelfuse::models::{Region, SensorModel};
use labelfuse::numerics::gaussian::{Component, Mixture};
use labelfuse::types::Measurement;
use labelfuse::types::{Label, Track};
use nalgebra::{Vector2, Vector4};
use rand::RngExt;

type Reference = (Vec<(f64, Vec<Component<4>>)>, Vec<f64>);

/// For one (track, measurement): `q_ij`, whether a component gates it, and
/// the updated components weighted by `w_c N(z; H m_c, S_c)`.
fn pair_reference(t: &Track, zj: &Measurement, sensor: &SensorModel, gate: f64) -> (f64, bool, Vec<Component<4>>) {
    let (h, rr) = (sensor.h, sensor.r);
    let mut q = 0.0;
    let mut inside = false;
    let mut comps = Vec::new();
    for c in &t.density.components {
        let s = h * c.cov * h.transpose() + rr;
        let lik = normal_pdf(zj, &(h * c.mean), &s);
        let nu = zj - h * c.mean;
        inside |= (nu.transpose() * s.try_inverse().unwrap() * nu)[0] <= gate;
        q += c.weight * lik;
        // Information-form update, independent of the library's Joseph form.
        let p_inv = c.cov.try_inverse().unwrap();
        let r_inv = rr.try_inverse().unwrap();
        let cov = (p_inv + h.transpose() * r_inv * h).try_inverse().unwrap();
        let mean = cov * (p_inv * c.mean + h.transpose() * r_inv * zj);
        comps.push(Component::new(c.weight * lik, mean, cov));
    }
    (q, inside, comps)
}

/// The (track, measurement) pairs some component gates, in all-pairs order.
fn gated_by_reference(tracks: &[Track], z: &[Measurement], sensor: &SensorModel, gate: f64) -> Vec<(usize, usize)> {
    (0..tracks.len())
        .flat_map(|i| (0..z.len()).map(move |j| (i, j)))
        .filter(|&(i, j)| pair_reference(&tracks[i], &z[j], sensor, gate).1)
        .collect()
}

/// Every joint association of `n` tracks and `m` measurements, as outcome
/// codes per track: 0 absent, 1 missed, 2 + j measurement j (each at most once).
fn all_associations(n: usize, m: usize) -> Vec<Vec<usize>> {
    fn rec(i: usize, n: usize, m: usize, used: &mut Vec<bool>, cur: &mut Vec<usize>, out: &mut Vec<Vec<usize>>) {
        if i == n {
            out.push(cur.clone());
            return;
        }
        for o in 0..m + 2 {
            if o >= 2 && used[o - 2] {
                continue;
            }
            if o >= 2 {
                used[o - 2] = true;
            }
            cur.push(o);
            rec(i + 1, n, m, used, cur, out);
            cur.pop();
            if o >= 2 {
                used[o - 2] = false;
            }
        }
    }
    let mut all = Vec::new();
    rec(0, n, m, &mut vec![false; m], &mut Vec::new(), &mut all);
    all
}

/// Reference posterior of each track `(r, weighted components)` and `r_U(z_j)`.
fn brute_force(tracks: &[Track], z: &[Measurement], sensor: &SensorModel, gate: f64) -> Reference {
    let pd = sensor.detection_probability;
    let kappa = sensor.clutter_intensity();
    let pairs: Vec<Vec<(f64, bool, Vec<Component<4>>)>> = tracks
        .iter()
        .map(|t| z.iter().map(|zj| pair_reference(t, zj, sensor, gate)).collect())
        .collect();

    // Outcome codes: 0 absent, 1 missed, 2 + j measurement j.
    let n = tracks.len();
    let mut assoc: Vec<(f64, Vec<usize>)> = Vec::new();
    for a in all_associations(n, z.len()) {
        let mut w = 1.0;
        for (i, &o) in a.iter().enumerate() {
            let r = tracks[i].existence;
            w *= match o {
                0 => 1.0 - r,
                1 => r * (1.0 - pd),
                j => {
                    let (q, inside, _) = &pairs[i][j - 2];
                    if *inside { r * pd * q / kappa } else { 0.0 }
                }
            };
        }
        assoc.push((w, a));
    }
    let total: f64 = assoc.iter().map(|a| a.0).sum();
    let assigned = (0..z.len())
        .map(|j| {
            assoc
                .iter()
                .filter(|(_, a)| a.contains(&(j + 2)))
                .map(|(w, _)| w / total)
                .sum()
        })
        .collect();
    let tracks = (0..n)
        .map(|i| {
            let mut r = 0.0;
            let mut comps: Vec<Component<4>> = Vec::new();
            for (w, a) in &assoc {
                let w = w / total;
                match a[i] {
                    0 => {}
                    1 => {
                        r += w;
                        comps.extend(
                            tracks[i]
                                .density
                                .components
                                .iter()
                                .map(|c| Component::new(w * c.weight, c.mean, c.cov)),
                        );
                    }
                    j => {
                        r += w;
                        let (q, _, up) = &pairs[i][j - 2];
                        comps.extend(up.iter().map(|c| Component::new(w * c.weight / q, c.mean, c.cov)));
                    }
                }
            }
            comps.iter_mut().for_each(|c| c.weight /= r);
            (r, comps)
        })
        .collect();
    (tracks, assigned)
}

fn random_case(seed: u64) -> (Vec<Track>, Vec<Measurement>, SensorModel) {
    let mut r = rng(seed);
    let n = r.random_range(1..4);
    let m = r.random_range(0..4);
    let sensor = SensorModel::position(
        r.random_range(0.5..3.0),
        r.random_range(0.5..0.99),
        r.random_range(0.5..20.0),
        Region {
            x: [-50.0, 50.0],
            y: [-50.0, 50.0],
        },
    );
    let tracks = (0..n)
        .map(|i| {
            let k = r.random_range(1..4);
            let centre = Vector4::new(r.random_range(-10.0..10.0), r.random_range(-10.0..10.0), 0.0, 0.0);
            let comps = (0..k)
                .map(|_| {
                    Component::new(
                        r.random_range(0.1..1.0),
                        centre + common::random_vector::<4>(&mut r, 3.0),
                        random_spd::<4>(&mut r, 2.0),
                    )
                })
                .collect();
            let mut density = Mixture::new(comps);
            density.rescale_to(1.0);
            Track {
                label: Label::new(0, i as u32),
                existence: r.random_range(0.05..0.98),
                density,
            }
        })
        .collect();
    let z = (0..m)
        .map(|_| Vector2::new(r.random_range(-12.0..12.0), r.random_range(-12.0..12.0)))
        .collect();
    (tracks, z, sensor)
}

fn check(seed: u64, params: &LmbParams) {
    let (tracks, z, sensor) = random_case(seed);
    let out = update(&tracks, &z, &sensor, params).unwrap();
    let (reference, assigned) = brute_force(&tracks, &z, &sensor, params.gate_threshold());
    let mut probe = rng(seed ^ 0xabc);
    for (got, (r, comps)) in out.tracks.iter().zip(&reference) {
        assert_relative_eq!(got.existence, *r, max_relative = 1e-9);
        let want = Mixture::new(comps.clone());
        // Same density: moments and values at random points.
        let (gm, gc) = got.density.moments();
        let (wm, wc) = want.moments();
        assert_relative_eq!(gm, wm, epsilon = 1e-8, max_relative = 1e-8);
        assert_relative_eq!(gc, wc, epsilon = 1e-8, max_relative = 1e-7);
        for _ in 0..5 {
            let x = wm + common::random_vector::<4>(&mut probe, 2.0);
            assert_relative_eq!(got.density.pdf(&x), want.pdf(&x), epsilon = 1e-14, max_relative = 1e-7);
        }
        assert_relative_eq!(got.density.total_weight(), 1.0, max_relative = 1e-12);
    }
    // r_U(z_j): probability that some track took z_j.
    assert_eq!(out.assigned.len(), z.len());
    for (got, want) in out.assigned.iter().zip(&assigned) {
        assert_relative_eq!(*got, *want, epsilon = 1e-12, max_relative = 1e-9);
    }
}

#[test]
fn update_matches_brute_force_without_gating() {
    let params = LmbParams {
        gate_probability: 1.0,
        max_hypotheses: 10_000,
        min_hypothesis_weight: 0.0,
        ..LmbParams::default()
    };
    for seed in 0..300 {
        check(seed, &params);
    }
}

#[test]
fn update_matches_brute_force_with_gating_and_groups() {
    // A tight gate splits most cases into independent groups; the brute force
    // applies the same gate to the joint problem.
    let params = LmbParams {
        gate_probability: 0.9,
        max_hypotheses: 10_000,
        min_hypothesis_weight: 0.0,
        ..LmbParams::default()
    };
    for seed in 1000..1300 {
        check(seed, &params);
    }
}

/// Belief propagation (forced on every group by `exact_group_limit = 0`)
/// against the enumeration of every joint association: exact where the
/// graph of gated pairs is a forest, and close on graphs with loops.
#[test]
fn belief_propagation_against_brute_force() {
    let params = LmbParams {
        gate_probability: 0.9999,
        exact_group_limit: 0,
        ..LmbParams::default()
    };
    let (mut forests, mut loopy, mut worst_loopy, mut sum_loopy) = (0, 0, 0.0_f64, 0.0);
    for seed in 3000..3600 {
        let (tracks, z, sensor) = random_case(seed);
        let gated = gate(&tracks, &z, &sensor, &params).unwrap();
        let forest = groups(tracks.len(), z.len(), &gated.pairs).iter().all(|g| {
            let edges = gated.pairs.iter().filter(|p| g.tracks.contains(&p.track)).count();
            edges + 1 == g.tracks.len() + g.measurements.len() || g.measurements.is_empty()
        });
        let out = update(&tracks, &z, &sensor, &params).unwrap();
        let (reference, assigned) = brute_force(&tracks, &z, &sensor, params.gate_threshold());
        let err = out
            .tracks
            .iter()
            .zip(&reference)
            .map(|(t, (r, _))| (t.existence - r).abs())
            .chain(out.assigned.iter().zip(&assigned).map(|(a, b)| (a - b).abs()))
            .fold(0.0, f64::max);
        if forest {
            assert!(err < 1e-9, "seed {seed}: a forest, error {err}");
            forests += 1;
        } else {
            worst_loopy = worst_loopy.max(err);
            sum_loopy += err;
            loopy += 1;
        }
    }
    assert!(forests > 100 && loopy > 20, "{forests} forests, {loopy} with loops");
    // Small dense loops (three tracks all gating three measurements) are
    // the hardest case for belief propagation; large sparse groups, where it
    // is used, are closer to forests.
    let mean = sum_loopy / loopy as f64;
    eprintln!("{forests} forests, {loopy} with loops: largest error {worst_loopy:.3}, mean {mean:.4}");
    assert!(
        worst_loopy < 0.08 && mean < 0.02,
        "with loops: largest error {worst_loopy}, mean {mean}"
    );
}

/// With no measurement at all, every track takes the closed form
/// `r' = r (1 − P_D) / (1 − r P_D)` with its density unchanged.
#[test]
fn missed_detection_closed_form() {
    let (tracks, _, sensor) = random_case(7);
    let out = update(&tracks, &[], &sensor, &LmbParams::default()).unwrap();
    let pd = sensor.detection_probability;
    for (t, u) in tracks.iter().zip(&out.tracks) {
        let r = t.existence;
        assert_relative_eq!(u.existence, r * (1.0 - pd) / (1.0 - r * pd), max_relative = 1e-12);
        assert_relative_eq!(u.density.moments().0, t.density.moments().0, max_relative = 1e-12);
    }
}

/// Phase 1 and 2 on their own: the gated pairs are exactly the pairs with a
/// component inside the gate (explicit Mahalanobis distances), and the
/// groups are the connected components of the track–measurement graph
/// (found here by flooding from each track).
#[test]
fn gate_and_groups_match_brute_force() {
    let params = LmbParams {
        gate_probability: 0.9,
        ..LmbParams::default()
    };
    let threshold = params.gate_threshold();
    for seed in 2000..2200 {
        let (tracks, z, sensor) = random_case(seed);
        let gated = gate(&tracks, &z, &sensor, &params).unwrap();
        let want = gated_by_reference(&tracks, &z, &sensor, threshold);
        let got: Vec<(usize, usize)> = gated.pairs.iter().map(|p| (p.track, p.meas)).collect();
        assert_eq!(got, want, "seed {seed}: gated pairs");
        for p in &gated.pairs {
            let q = pair_reference(&tracks[p.track], &z[p.meas], &sensor, threshold).0;
            assert_relative_eq!(p.log_q, q.ln(), max_relative = 1e-9);
        }

        let found = groups(tracks.len(), z.len(), &gated.pairs);
        let mut seen = vec![false; tracks.len()];
        let mut flooded: Vec<(Vec<usize>, Vec<usize>)> = Vec::new();
        for start in 0..tracks.len() {
            if seen[start] {
                continue;
            }
            let (mut ts, mut ms, mut stack) = (vec![start], Vec::new(), vec![start]);
            seen[start] = true;
            while let Some(i) = stack.pop() {
                for &(_, j) in want.iter().filter(|(ti, _)| *ti == i) {
                    if !ms.contains(&j) {
                        ms.push(j);
                        for &(k, _) in want.iter().filter(|(_, mj)| *mj == j) {
                            if !seen[k] {
                                seen[k] = true;
                                ts.push(k);
                                stack.push(k);
                            }
                        }
                    }
                }
            }
            ts.sort_unstable();
            ms.sort_unstable();
            flooded.push((ts, ms));
        }
        let found: Vec<(Vec<usize>, Vec<usize>)> = found.into_iter().map(|g| (g.tracks, g.measurements)).collect();
        assert_eq!(found, flooded, "seed {seed}: groups");
    }
}

/// The spatial index behind the gate: many tracks and measurements spread
/// over a wide area (the index's tree path, not its linear scan) give the
/// pairs of the all-pairs loop, in its order. Some tracks are wide births
/// that reach many measurements, some measurements sit on a gate's edge.
#[test]
fn gate_over_a_wide_area_matches_all_pairs() {
    let mut r = rng(77);
    let sensor = SensorModel::position(
        2.0,
        0.9,
        100.0,
        Region {
            x: [-3000.0, 3000.0],
            y: [-3000.0, 3000.0],
        },
    );
    let params = LmbParams::default();
    let threshold = params.gate_threshold();
    let tracks: Vec<Track> = (0..300)
        .map(|i| {
            let centre = Vector4::new(
                r.random_range(-3000.0..3000.0),
                r.random_range(-3000.0..3000.0),
                0.0,
                0.0,
            );
            let spread = if i % 10 == 0 { 60.0 } else { 4.0 };
            let comps = (0..r.random_range(1..4))
                .map(|_| {
                    Component::new(
                        r.random_range(0.1..1.0),
                        centre + common::random_vector::<4>(&mut r, spread),
                        random_spd::<4>(&mut r, spread),
                    )
                })
                .collect();
            let mut density = Mixture::new(comps);
            density.rescale_to(1.0);
            Track {
                label: Label::new(0, i as u32),
                existence: 0.5,
                density,
            }
        })
        .collect();
    let mut z: Vec<Measurement> = (0..2000)
        .map(|_| Vector2::new(r.random_range(-3000.0..3000.0), r.random_range(-3000.0..3000.0)))
        .collect();
    // Measurements near tracks, and some exactly on a component's gate box
    // corner along an axis (inside the gate only when S is diagonal-dominant).
    for t in tracks.iter().take(100) {
        let c = &t.density.components[0];
        let s = sensor.h * c.cov * sensor.h.transpose() + sensor.r;
        z.push(Vector2::new(c.mean[0] + (threshold * s[(0, 0)]).sqrt(), c.mean[1]));
        z.push(Vector2::new(
            c.mean[0] + r.random_range(-5.0..5.0),
            c.mean[1] + r.random_range(-5.0..5.0),
        ));
    }
    let gated = gate(&tracks, &z, &sensor, &params).unwrap();
    let want = gated_by_reference(&tracks, &z, &sensor, threshold);
    let got: Vec<(usize, usize)> = gated.pairs.iter().map(|p| (p.track, p.meas)).collect();
    assert!(want.len() > 300, "the case gates many pairs: {}", want.len());
    assert_eq!(got, want);
}

/// Phase 3 on its own: the association marginals of every pair, of "no
/// measurement" per track, and r_U per measurement, against the enumeration
/// of every joint association with the three outcomes absent, missed, j.
#[test]
fn marginals_match_brute_force() {
    let params = LmbParams {
        gate_probability: 0.95,
        max_hypotheses: 10_000,
        min_hypothesis_weight: 0.0,
        ..LmbParams::default()
    };
    let threshold = params.gate_threshold();
    for seed in 3000..3200 {
        let (tracks, z, sensor) = random_case(seed);
        let gated = gate(&tracks, &z, &sensor, &params).unwrap();
        let groups = groups(tracks.len(), z.len(), &gated.pairs);
        let got = marginals(&tracks, z.len(), &gated, &groups, &params);

        let (pd, kappa) = (sensor.detection_probability, sensor.clutter_intensity());
        let refs: Vec<Vec<_>> = tracks
            .iter()
            .map(|t| z.iter().map(|zj| pair_reference(t, zj, &sensor, threshold)).collect())
            .collect();
        let assoc: Vec<(f64, Vec<usize>)> = all_associations(tracks.len(), z.len())
            .into_iter()
            .map(|a| {
                let w = a.iter().enumerate().fold(1.0, |w, (i, &o)| {
                    let r = tracks[i].existence;
                    w * match o {
                        0 => 1.0 - r,
                        1 => r * (1.0 - pd),
                        j if refs[i][j - 2].1 => r * pd * refs[i][j - 2].0 / kappa,
                        _ => 0.0,
                    }
                });
                (w, a)
            })
            .collect();
        let total: f64 = assoc.iter().map(|a| a.0).sum();
        let prob =
            |f: &dyn Fn(&[usize]) -> bool| assoc.iter().filter(|(_, a)| f(a)).map(|(w, _)| w / total).sum::<f64>();
        for (p, pair) in gated.pairs.iter().enumerate() {
            let want = prob(&|a| a[pair.track] == pair.meas + 2);
            assert_relative_eq!(got.detection[p], want, epsilon = 1e-12, max_relative = 1e-9);
        }
        for i in 0..tracks.len() {
            assert_relative_eq!(got.none[i], prob(&|a| a[i] < 2), epsilon = 1e-12, max_relative = 1e-9);
        }
        for j in 0..z.len() {
            assert_relative_eq!(
                got.assigned[j],
                prob(&|a| a.contains(&(j + 2))),
                epsilon = 1e-12,
                max_relative = 1e-9
            );
        }
    }
}
