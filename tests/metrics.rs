//! OSPA against brute force over all permutations, its axioms, and OSPA(2).

mod common;

use std::collections::BTreeMap;

use approx::assert_relative_eq;
use common::rng;
use labelfuse::eval::metrics::{Position, TrackHistory, ospa, ospa2};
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

fn random_set(r: &mut rand_chacha::ChaCha8Rng, n: usize) -> Vec<Position> {
    (0..n)
        .map(|_| Position::new(r.random_range(-150.0..150.0), r.random_range(-150.0..150.0)))
        .collect()
}

#[test]
fn ospa_matches_brute_force() {
    let mut r = rng(30);
    for _ in 0..500 {
        let x = {
            let n = r.random_range(0..6);
            random_set(&mut r, n)
        };
        let y = {
            let n = r.random_range(0..6);
            random_set(&mut r, n)
        };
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
