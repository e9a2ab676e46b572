//! The assignment solver and Murty's ranked assignment against brute-force
//! enumeration of every assignment.

use crate::common;

use approx::assert_relative_eq;
use common::rng;
use labelfuse::numerics::assignment::{AssignmentError, CostMatrix, best_assignment, k_best_sums, murty, murty_within};
use proptest::prelude::*;
use rand::RngExt;

/// Every injective row → column map with a finite total cost, cheapest first.
fn all_assignments(c: &CostMatrix) -> Vec<(f64, Vec<usize>)> {
    fn rec(c: &CostMatrix, row: usize, used: &mut Vec<bool>, cur: &mut Vec<usize>, out: &mut Vec<(f64, Vec<usize>)>) {
        if row == c.rows() {
            let cost: f64 = cur.iter().enumerate().map(|(i, &j)| c.get(i, j)).sum();
            if cost.is_finite() {
                out.push((cost, cur.clone()));
            }
            return;
        }
        for j in 0..c.cols() {
            if !used[j] {
                used[j] = true;
                cur.push(j);
                rec(c, row + 1, used, cur, out);
                cur.pop();
                used[j] = false;
            }
        }
    }
    let mut out = Vec::new();
    rec(c, 0, &mut vec![false; c.cols()], &mut Vec::new(), &mut out);
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    out
}

fn random_matrix(r: &mut rand_chacha::ChaCha8Rng, rows: usize, cols: usize, p_inf: f64) -> CostMatrix {
    let data = (0..rows * cols)
        .map(|_| {
            if r.random::<f64>() < p_inf {
                f64::INFINITY
            } else {
                r.random_range(-5.0..20.0)
            }
        })
        .collect();
    CostMatrix::new(rows, cols, data).unwrap()
}

#[test]
fn best_assignment_matches_brute_force() {
    let mut r = rng(20);
    for case in 0..2000 {
        let rows = r.random_range(0..6);
        let cols = r.random_range(rows..8).max(rows);
        let c = random_matrix(&mut r, rows, cols, 0.3);
        let all = all_assignments(&c);
        match best_assignment(&c) {
            None => assert!(
                all.is_empty(),
                "case {case}: solver found none, brute force {}",
                all.len()
            ),
            Some(a) => {
                assert!(!all.is_empty(), "case {case}");
                assert_relative_eq!(a.cost, all[0].0, epsilon = 1e-9);
                assert_relative_eq!(a.cost, c.cost_of(&a.cols), epsilon = 1e-12);
                let mut cols = a.cols.clone();
                cols.sort_unstable();
                cols.dedup();
                assert_eq!(cols.len(), rows, "case {case}: a column used twice");
            }
        }
    }
}

fn check_murty_against_brute_force(r: &mut rand_chacha::ChaCha8Rng, rows: usize, cols: usize, p_inf: f64, case: usize) {
    let c = random_matrix(r, rows, cols, p_inf);
    let all = all_assignments(&c);
    let k = r.random_range(1..(all.len() + 3).min(400));
    let ranked = murty(&c, k);
    assert_eq!(ranked.len(), k.min(all.len()), "case {case}");
    for (i, (a, b)) in ranked.iter().zip(&all).enumerate() {
        // Continuous random costs: no ties, so the order is unique.
        assert_relative_eq!(a.cost, b.0, epsilon = 1e-9);
        assert_eq!(a.cols, b.1, "case {case}, rank {i}");
    }
}

/// Small problems (few candidate assignments, listed directly).
#[test]
fn murty_matches_brute_force_on_small_problems() {
    let mut r = rng(21);
    for case in 0..500 {
        let rows = r.random_range(1..5);
        let cols = r.random_range(rows..7);
        check_murty_against_brute_force(&mut r, rows, cols, 0.25, case);
    }
}

/// Larger problems, beyond direct listing: the partition search itself.
#[test]
fn murty_search_matches_brute_force() {
    let mut r = rng(22);
    for case in 0..120 {
        let rows = r.random_range(4..7);
        let cols = r.random_range(rows..8);
        check_murty_against_brute_force(&mut r, rows, cols, 0.05, case);
    }
}

/// The relative cut-off keeps exactly the assignments within `max_excess`
/// of the best.
#[test]
fn murty_within_cuts_at_the_excess() {
    let mut r = rng(23);
    for _ in 0..100 {
        let rows = r.random_range(1..7);
        let c = random_matrix(&mut r, rows, rows + 2, 0.05);
        let all = all_assignments(&c);
        let ranked = murty_within(&c, 1000, 3.0);
        let want: Vec<_> = all.iter().filter(|a| a.0 <= all[0].0 + 3.0).take(1000).collect();
        assert_eq!(ranked.len(), want.len());
        for (a, b) in ranked.iter().zip(want) {
            assert_eq!(a.cols, b.1);
        }
    }
}

proptest! {
    /// Murty never repeats an assignment and lists them by increasing cost.
    #[test]
    fn murty_lists_distinct_assignments_in_order(
        rows in 1usize..5, extra in 0usize..3, seed in any::<u64>(), k in 1usize..40
    ) {
        let mut r = rng(seed);
        let c = random_matrix(&mut r, rows, rows + extra, 0.2);
        let ranked = murty(&c, k);
        for w in ranked.windows(2) {
            prop_assert!(w[0].cost <= w[1].cost + 1e-12);
        }
        for i in 0..ranked.len() {
            for j in 0..i {
                prop_assert_ne!(&ranked[i].cols, &ranked[j].cols);
            }
        }
    }
}

#[test]
fn bad_matrices_are_refused() {
    assert!(matches!(
        CostMatrix::new(1, 2, vec![0.0, f64::NAN]),
        Err(AssignmentError::InvalidCost { row: 0, col: 1, .. })
    ));
    assert!(matches!(
        CostMatrix::new(1, 1, vec![f64::NEG_INFINITY]),
        Err(AssignmentError::InvalidCost { .. })
    ));
    assert!(matches!(
        CostMatrix::new(3, 2, vec![0.0; 6]),
        Err(AssignmentError::MoreRowsThanColumns { rows: 3, cols: 2 })
    ));
    assert!(matches!(
        CostMatrix::new(2, 2, vec![0.0; 3]),
        Err(AssignmentError::BadShape { .. })
    ));
    let mut c = CostMatrix::forbidden(1, 1).unwrap();
    assert!(c.set(0, 0, f64::NAN).is_err());
    assert!(best_assignment(&c).is_none(), "all-forbidden has no assignment");
}

/// Every way of choosing one entry per list, with its sum.
fn all_sums(lists: &[Vec<f64>]) -> Vec<(f64, Vec<usize>)> {
    let mut out = vec![(0.0, Vec::new())];
    for l in lists {
        out = out
            .into_iter()
            .flat_map(|(s, picks)| {
                l.iter().enumerate().map(move |(i, v)| {
                    let mut p = picks.clone();
                    p.push(i);
                    (s + v, p)
                })
            })
            .collect();
    }
    out
}

/// The K best sums against sorting every combination: the same sums in
/// the same order, each a real combination with its sum, none repeated.
#[test]
fn k_best_sums_match_brute_force() {
    let mut r = rng(31);
    for case in 0..300 {
        let lists: Vec<Vec<f64>> = (0..r.random_range(0..6))
            .map(|_| {
                let mut l: Vec<f64> = (0..r.random_range(1..5))
                    // Integers make ties, which must not lose or repeat a choice.
                    .map(|_| {
                        if case % 2 == 0 {
                            r.random_range(0..4) as f64
                        } else {
                            r.random_range(-3.0..3.0)
                        }
                    })
                    .collect();
                l.sort_by(f64::total_cmp);
                l
            })
            .collect();
        let mut want = all_sums(&lists);
        want.sort_by(|a, b| a.0.total_cmp(&b.0));
        let k = r.random_range(1..40);
        let refs: Vec<&[f64]> = lists.iter().map(Vec::as_slice).collect();
        let got = k_best_sums(&refs, k);
        assert_eq!(got.len(), k.min(want.len()), "case {case}");
        for (g, w) in got.iter().zip(&want) {
            assert_relative_eq!(g.0, w.0, epsilon = 1e-12);
            let sum: f64 = g.1.iter().zip(&lists).map(|(&p, l)| l[p]).sum();
            assert_relative_eq!(sum, g.0, epsilon = 1e-12);
        }
        let mut picks: Vec<&Vec<usize>> = got.iter().map(|g| &g.1).collect();
        picks.sort();
        picks.dedup();
        assert_eq!(picks.len(), got.len(), "case {case}: a choice repeated");
    }
    assert!(k_best_sums(&[&[1.0], &[]], 3).is_empty());
    assert!(k_best_sums(&[&[1.0]], 0).is_empty());
}

/// The best partial assignment by enumeration: every row takes one of its
/// pairs' columns (each column once) or misses; the cheapest total.
fn brute_partial(n_rows: usize, pairs: &[(usize, usize, f64)], miss: &[f64]) -> f64 {
    fn rec(i: usize, n: usize, pairs: &[(usize, usize, f64)], miss: &[f64], used: &mut Vec<usize>) -> f64 {
        if i == n {
            return 0.0;
        }
        let mut best = miss[i] + rec(i + 1, n, pairs, miss, used);
        for &(_, j, c) in pairs.iter().filter(|p| p.0 == i) {
            if !used.contains(&j) {
                used.push(j);
                best = best.min(c + rec(i + 1, n, pairs, miss, used));
                used.pop();
            }
        }
        best
    }
    rec(0, n_rows, pairs, miss, &mut Vec::new())
}

/// Random sparse problems with a miss per row, split into groups and solved
/// group by group, against enumeration of the whole problem: the same
/// optimum, the pairs it reports are pairs of the problem (each row and
/// column once), and its cost is theirs plus the grouped rows' misses.
#[test]
fn partial_assignment_by_groups_matches_brute_force() {
    use labelfuse::numerics::partial::{best_partial, miss_groups};
    let mut r = rng(21);
    for case in 0..1500 {
        let (n_rows, n_cols) = (r.random_range(0..7), r.random_range(0..7));
        let mut pairs = Vec::new();
        for i in 0..n_rows {
            for j in 0..n_cols {
                if r.random::<f64>() < 0.3 {
                    pairs.push((i, j, r.random_range(-5.0..10.0)));
                }
            }
        }
        let miss: Vec<f64> = (0..n_rows).map(|_| r.random_range(0.0..6.0)).collect();
        let best = best_partial(n_rows, n_cols, &pairs, |i| miss[i]);
        let groups = miss_groups(n_rows, n_cols, &pairs, |i| miss[i]);
        let grouped: Vec<usize> = groups.iter().flat_map(|g| g.rows.clone()).collect();
        let ungrouped_misses: f64 = (0..n_rows).filter(|i| !grouped.contains(i)).map(|i| miss[i]).sum();
        assert_relative_eq!(
            best.cost + ungrouped_misses,
            brute_partial(n_rows, &pairs, &miss),
            epsilon = 1e-9
        );
        // The cost is that of the pairs reported, plus the grouped misses.
        let matched_rows: Vec<usize> = best.pairs.iter().map(|p| p.0).collect();
        let mut cols: Vec<usize> = best.pairs.iter().map(|p| p.1).collect();
        cols.sort_unstable();
        cols.dedup();
        assert_eq!(cols.len(), best.pairs.len(), "case {case}: a column taken twice");
        let pair_cost: f64 = best
            .pairs
            .iter()
            .map(|&(i, j)| {
                pairs
                    .iter()
                    .find(|p| p.0 == i && p.1 == j)
                    .expect("a pair of the problem")
                    .2
            })
            .sum();
        let missed: f64 = grouped
            .iter()
            .filter(|i| !matched_rows.contains(i))
            .map(|&i| miss[i])
            .sum();
        assert_relative_eq!(best.cost, pair_cost + missed, epsilon = 1e-9);
    }
}

/// A forbidden pair (NaN or −∞ given as its cost) is never taken, and the
/// group's matrix has the shape `rows × (cols + rows)` with the misses on
/// its private columns.
#[test]
fn partial_assignment_forbids_what_is_not_a_cost() {
    use labelfuse::numerics::partial::{best_partial, miss_matrix};
    let pairs = [(0, 0, f64::NAN), (0, 1, 2.0), (1, 0, f64::NEG_INFINITY)];
    let best = best_partial(2, 2, &pairs, |_| 1.0);
    assert_eq!(best.pairs, Vec::<(usize, usize)>::new());
    assert_eq!(best.cost, 2.0);
    let m = miss_matrix(
        &[0, 1],
        &[0, 1],
        |i| pairs.iter().filter(move |p| p.0 == i).map(|p| (p.1, p.2)),
        |i| 1.0 + i as f64,
    );
    assert_eq!((m.rows(), m.cols()), (2, 4));
    assert_eq!(
        (m.get(0, 0), m.get(0, 1), m.get(0, 2), m.get(0, 3)),
        (f64::INFINITY, 2.0, 1.0, f64::INFINITY)
    );
    assert_eq!((m.get(1, 0), m.get(1, 3)), (f64::INFINITY, 2.0));
}
