//! OSPA against brute force over all permutations, its axioms, and OSPA(2).

use crate::common;

use std::collections::BTreeMap;

use approx::assert_relative_eq;
use common::rng;
use labelfuse::eval::metrics::{
    Position, TrackHistory, close_pairs, ospa, ospa_with_split_of_close_pairs, ospa2, ospa2_series,
};
use labelfuse::numerics::assignment::{CostMatrix, best_assignment};
use rand::RngExt;

fn permutations(n: usize) -> Vec<Vec<usize>> {
    if n == 0 {
        return vec![vec![]];
    }
    let mut out = Vec::new();
    for p in permutations(n - 1) {
        for i in 0..=p.len() {
            let mut q = p.clone();
            q.insert(i, n - 1);
            out.push(q);
        }
    }
    out
}

/// Definition of docs/math.md section 9, minimised over every permutation of the
/// larger set.
fn ospa_brute(x: &[Position], y: &[Position], p: f64, c: f64) -> f64 {
    let (s, l) = if x.len() <= y.len() { (x, y) } else { (y, x) };
    let (m, n) = (s.len(), l.len());
    if n == 0 {
        return 0.0;
    }
    let best = permutations(n)
        .into_iter()
        .map(|perm| (0..m).map(|i| (s[i] - l[perm[i]]).norm().min(c).powf(p)).sum::<f64>())
        .fold(f64::INFINITY, f64::min);
    ((best + c.powf(p) * (n - m) as f64) / n as f64).powf(1.0 / p)
}

/// The OSPA of estimates `x` against truth `y` split by cause, from the
/// best permutation found by brute force: matched pairs within c are
/// localisation, pairs at c or beyond half a miss and half a false track,
/// the larger set's unassigned elements misses (truth) or false tracks
/// (estimates); scaled to sum to the OSPA.
fn split_brute(x: &[Position], y: &[Position], p: f64, c: f64) -> [f64; 3] {
    let n = x.len().max(y.len());
    if n == 0 {
        return [0.0; 3];
    }
    let cp = c.powf(p);
    let mut best = (f64::INFINITY, [0.0; 3]);
    for perm in permutations(n) {
        // Element i of x with element perm[i] of y, where both exist.
        let mut parts = [0.0; 3];
        for (i, &j) in perm.iter().enumerate() {
            match (i < x.len(), j < y.len()) {
                (true, true) => {
                    let d = (x[i] - y[j]).norm();
                    if d < c {
                        parts[0] += d.powf(p);
                    } else {
                        parts[1] += cp / 2.0;
                        parts[2] += cp / 2.0;
                    }
                }
                (false, true) => parts[1] += cp,
                (true, false) => parts[2] += cp,
                (false, false) => {}
            }
        }
        let total: f64 = parts.iter().sum();
        if total < best.0 - 1e-12 {
            best = (total, parts);
        }
    }
    let ospa = (best.0 / n as f64).powf(1.0 / p);
    best.1.map(|v| if best.0 > 0.0 { v * ospa / best.0 } else { 0.0 })
}

#[test]
fn ospa_split_matches_brute_force_and_sums_to_the_ospa() {
    let mut r = rng(31);
    for _ in 0..500 {
        let (x, y) = random_pair(&mut r);
        for (p, c) in [(1.0, 100.0), (2.0, 50.0), (1.0, 20.0)] {
            let (o, s) = ospa_with_split_of_close_pairs(x.len(), y.len(), &close_pairs(&x, &y, c), p, c);
            assert_eq!(o, ospa(&x, &y, p, c), "the same OSPA, bit for bit");
            let [loc, missed, false_tracks] = split_brute(&x, &y, p, c);
            assert_relative_eq!(s.localisation, loc, epsilon = 1e-9);
            assert_relative_eq!(s.missed, missed, epsilon = 1e-9);
            assert_relative_eq!(s.false_tracks, false_tracks, epsilon = 1e-9);
            assert_relative_eq!(
                s.localisation + s.missed + s.false_tracks,
                ospa(&x, &y, p, c),
                epsilon = 1e-9
            );
        }
    }
}

/// Two random sets of 0 to 5 points.
fn random_pair(r: &mut rand_chacha::ChaCha8Rng) -> (Vec<Position>, Vec<Position>) {
    let n = r.random_range(0..6);
    let x = random_set(r, n);
    let n = r.random_range(0..6);
    (x, random_set(r, n))
}

fn random_set(r: &mut rand_chacha::ChaCha8Rng, n: usize) -> Vec<Position> {
    (0..n)
        .map(|_| Position::new(r.random_range(-150.0..150.0), r.random_range(-150.0..150.0)))
        .collect()
}

#[test]
fn ospa_matches_brute_force() {
    let mut r = rng(30);
    for _ in 0..500 {
        let (x, y) = random_pair(&mut r);
        for (p, c) in [(1.0, 100.0), (2.0, 50.0), (1.5, 300.0)] {
            assert_relative_eq!(ospa(&x, &y, p, c), ospa_brute(&x, &y, p, c), epsilon = 1e-9);
        }
    }
}

#[test]
fn ospa_axioms() {
    let mut r = rng(31);
    for _ in 0..200 {
        let x = {
            let n = r.random_range(1..6);
            random_set(&mut r, n)
        };
        let y = {
            let n = r.random_range(0..6);
            random_set(&mut r, n)
        };
        assert_eq!(ospa(&x, &x, 1.0, 100.0), 0.0);
        assert_relative_eq!(ospa(&x, &y, 1.0, 100.0), ospa(&y, &x, 1.0, 100.0), epsilon = 1e-12);
        assert_eq!(ospa(&x, &[], 1.0, 100.0), 100.0);
        assert_eq!(ospa(&[], &x, 2.0, 40.0), 40.0);
        let d = ospa(&x, &y, 1.0, 100.0);
        assert!((0.0..=100.0).contains(&d));
    }
    assert_eq!(ospa(&[], &[], 1.0, 100.0), 0.0);
}

fn history(points: &[(usize, f64)]) -> TrackHistory {
    points
        .iter()
        .map(|&(k, x)| (k, Position::new(x, 0.0)))
        .collect::<BTreeMap<_, _>>()
}

/// A label switch costs OSPA(2) even when every scan's OSPA is zero.
#[test]
fn ospa2_sees_label_switches() {
    let truth = vec![history(&[(0, 0.0), (1, 0.0), (2, 0.0), (3, 0.0)])];
    let one_track = vec![history(&[(0, 0.0), (1, 0.0), (2, 0.0), (3, 0.0)])];
    let switched = vec![history(&[(0, 0.0), (1, 0.0)]), history(&[(2, 0.0), (3, 0.0)])];
    assert_eq!(ospa2(&one_track, &truth, 3, 4, 1.0, 100.0), 0.0);
    // Window of 4 scans: the best track matches 2 of 4 scans (mean distance
    // 50), the other is unassigned (c): (50 + 100) / 2.
    assert_relative_eq!(ospa2(&switched, &truth, 3, 4, 1.0, 100.0), 75.0);
    // A window that sees only the second track: no penalty.
    assert_eq!(ospa2(&switched, &truth, 3, 2, 1.0, 100.0), 0.0);
    // Base distance: mean over scans where either exists, offset 10 m.
    let offset = vec![history(&[(0, 10.0), (1, 10.0), (2, 10.0), (3, 10.0)])];
    assert_relative_eq!(ospa2(&offset, &truth, 3, 4, 1.0, 100.0), 10.0);
}

/// OSPA from the dense matrix of every pair's `min(c, d)^p`, solved at once.
fn ospa_dense(x: &[Position], y: &[Position], p: f64, c: f64, base: impl Fn(usize, usize) -> f64) -> f64 {
    let (m, n) = (x.len().min(y.len()), x.len().max(y.len()));
    if n == 0 {
        return 0.0;
    }
    let flip = x.len() > y.len();
    let data = (0..m)
        .flat_map(|i| (0..n).map(move |j| (i, j)))
        .map(|(i, j)| if flip { base(j, i) } else { base(i, j) }.min(c).powf(p))
        .collect();
    let best = best_assignment(&CostMatrix::new(m, n, data).unwrap()).unwrap().cost;
    ((best + c.powf(p) * (n - m) as f64) / n as f64).powf(1.0 / p)
}

/// Large sets (the spatial index's tree path, many groups of close pairs)
/// against the dense assignment over every pair.
#[test]
fn ospa_of_large_sets_matches_the_dense_assignment() {
    let mut r = rng(32);
    for _ in 0..20 {
        let n = r.random_range(50..300);
        let spread = |r: &mut rand_chacha::ChaCha8Rng, k: usize| -> Vec<Position> {
            (0..k)
                .map(|_| Position::new(r.random_range(-3000.0..3000.0), r.random_range(-3000.0..3000.0)))
                .collect()
        };
        let x = spread(&mut r, n);
        // y: most of x perturbed (close pairs), some missing, some extra.
        let mut y: Vec<Position> = Vec::new();
        for a in &x {
            if r.random::<f64>() < 0.8 {
                y.push(a + Position::new(r.random_range(-80.0..80.0), r.random_range(-80.0..80.0)));
            }
        }
        let extra = r.random_range(0..40);
        y.extend(spread(&mut r, extra));
        for (p, c) in [(1.0, 100.0), (2.0, 50.0)] {
            let want = ospa_dense(&x, &y, p, c, |i, j| (x[i] - y[j]).norm());
            assert_relative_eq!(ospa(&x, &y, p, c), want, epsilon = 1e-9);
            assert_relative_eq!(ospa(&y, &x, p, c), want, epsilon = 1e-9);
        }
    }
}

/// Random labelled tracks with gaps, some estimated tracks following a
/// true one with noise, some switching between true tracks.
fn random_tracks(r: &mut rand_chacha::ChaCha8Rng, scans: usize) -> (Vec<TrackHistory>, Vec<TrackHistory>) {
    let truth: Vec<TrackHistory> = (0..r.random_range(0..6))
        .map(|_| {
            let (born, dies) = (r.random_range(0..scans), r.random_range(0..=scans));
            let (x0, v) = (r.random_range(-200.0..200.0), r.random_range(-20.0..20.0));
            (born.min(dies)..born.max(dies))
                .map(|k| (k, Position::new(x0 + v * k as f64, r.random_range(-5.0..5.0))))
                .collect()
        })
        .collect();
    let mut est: Vec<TrackHistory> = Vec::new();
    for t in &truth {
        let mut cur = TrackHistory::new();
        for (&k, x) in t {
            if r.random::<f64>() < 0.15 {
                continue; // a missed estimate
            }
            if r.random::<f64>() < 0.1 && !cur.is_empty() {
                est.push(std::mem::take(&mut cur)); // a new label
            }
            cur.insert(
                k,
                x + Position::new(r.random_range(-30.0..30.0), r.random_range(-30.0..30.0)),
            );
        }
        est.push(cur);
    }
    for _ in 0..r.random_range(0..3) {
        let k = r.random_range(0..scans);
        est.push(
            [(k, Position::new(r.random_range(-300.0..300.0), 0.0))]
                .into_iter()
                .collect(),
        );
    }
    est.retain(|t| !t.is_empty());
    (est, truth)
}

/// OSPA(2) at every scan against its definition computed directly: the
/// tracks active in the window, every pair's mean base distance over the
/// scans where either exists, and the best assignment over all of them.
#[test]
fn ospa2_series_matches_the_definition() {
    let mut r = rng(33);
    for case in 0..300 {
        let scans = r.random_range(1..25);
        let (est, truth) = random_tracks(&mut r, scans);
        let window = r.random_range(1..12);
        let (p, c) = [(1.0, 100.0), (2.0, 50.0), (1.0, 20.0)][case % 3];
        let series = ospa2_series(&est, &truth, scans, window, p, c);
        for (end, &got) in series.iter().enumerate() {
            let start = (end + 1).saturating_sub(window);
            let active = |t: &[TrackHistory]| -> Vec<TrackHistory> {
                t.iter()
                    .filter(|h| h.range(start..=end).next().is_some())
                    .cloned()
                    .collect()
            };
            let (ea, ta) = (active(&est), active(&truth));
            let base = |a: &TrackHistory, b: &TrackHistory| -> f64 {
                let terms: Vec<f64> = (start..=end)
                    .filter_map(|k| match (a.get(&k), b.get(&k)) {
                        (Some(u), Some(v)) => Some((u - v).norm().min(c).powf(p)),
                        (None, None) => None,
                        _ => Some(c.powf(p)),
                    })
                    .collect();
                (terms.iter().sum::<f64>() / terms.len() as f64).powf(1.0 / p)
            };
            // Positions are not used: `ospa_dense` reads distances from `base`.
            let (xs, ys) = (vec![Position::zeros(); ea.len()], vec![Position::zeros(); ta.len()]);
            let want = ospa_dense(&xs, &ys, p, c, |i, j| base(&ea[i], &ta[j]));
            assert_relative_eq!(got, want, epsilon = 1e-9, max_relative = 1e-9);
            assert_relative_eq!(ospa2(&est, &truth, end, window, p, c), got, epsilon = 1e-12);
        }
    }
}
