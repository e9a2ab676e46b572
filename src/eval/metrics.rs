//! Performance metrics (docs/math.md section 9): OSPA per scan, OSPA(2) over
//! tracks in a sliding window (label consistency), cardinality.

use std::collections::BTreeMap;

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::numerics::assignment::{CostMatrix, best_assignment};
use crate::numerics::groups::bipartite_components;
use crate::numerics::spatial::{Aabb, BoxIndex};

/// A position `[x, y]` (m).
pub type Position = Vector2<f64>;

/// Parameters of the metrics.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MetricParams {
    /// OSPA order p.
    pub ospa_order: f64,
    /// OSPA cut-off c (m).
    pub ospa_cutoff: f64,
    /// OSPA(2) window length (scans).
    pub ospa2_window: usize,
}

impl Default for MetricParams {
    fn default() -> Self {
        Self {
            ospa_order: 1.0,
            ospa_cutoff: 100.0,
            ospa2_window: 10,
        }
    }
}

/// `d^p`, without `powf` for the usual p = 1.
fn pow_p(d: f64, p: f64) -> f64 {
    if p == 1.0 { d } else { d.powf(p) }
}

/// `v^(1/p)`, without `powf` for p = 1.
fn root_p(v: f64, p: f64) -> f64 {
    if p == 1.0 { v } else { v.powf(1.0 / p) }
}

/// The OSPA of order p and cut-off c from the pairs that are closer than c,
/// as `(i, j, min(c, d_ij)^p)` over sets of `n1` and `n2` elements.
///
/// With `n = max(n1, n2)`, `n·OSPA^p = min_π Σ_i min(c, d_iπ(i))^p +
/// c^p |n1 − n2|`, and a pair at or beyond c costs `c^p`, as an element left
/// unassigned does. So `n·OSPA^p = c^p n + min Σ (d_ij^p − c^p)` over partial
/// matchings of the close pairs: a sum of independent problems over the
/// connected groups of close pairs, each solved alone. Far pairs are never
/// stored, so the cost grows with the close pairs, not with `n1 · n2`.
fn ospa_from_close_pairs(n1: usize, n2: usize, close: &[(usize, usize, f64)], p: f64, c: f64) -> f64 {
    let n = n1.max(n2);
    if n == 0 {
        return 0.0;
    }
    let cp = pow_p(c, p);
    let mut gain = 0.0;
    let groups = bipartite_components(n1, n2, close.iter().map(|&(i, j, _)| (i, j)));
    // Close pairs by row, for each group's matrix.
    let mut by_row: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n1];
    close.iter().for_each(|&(i, j, d)| by_row[i].push((j, d - cp)));
    for g in groups.iter().filter(|g| !g.right.is_empty()) {
        if let ([i], [_]) = (g.left.as_slice(), g.right.as_slice()) {
            gain += by_row[*i][0].1;
            continue;
        }
        let (rows, cols) = (g.left.len(), g.right.len());
        let mut m = CostMatrix::forbidden(rows, cols + rows).expect("rows never exceed columns");
        for (r, &i) in g.left.iter().enumerate() {
            for &(j, v) in &by_row[i] {
                let col = g
                    .right
                    .binary_search(&j)
                    .expect("a close pair's column is in its group");
                m.set(r, col, v).expect("finite");
            }
            m.set(r, cols + r, 0.0).expect("finite");
        }
        gain += best_assignment(&m).expect("every row has its own free column").cost;
    }
    root_p(((cp * n as f64 + gain) / n as f64).max(0.0), p)
}

/// OSPA distance of order `p` with cut-off `c` between two position sets.
pub fn ospa(x: &[Position], y: &[Position], p: f64, c: f64) -> f64 {
    let index = BoxIndex::new(y.iter().map(|b| Aabb::point([b.x, b.y])).collect());
    let mut near = Vec::new();
    let mut close = Vec::new();
    for (i, a) in x.iter().enumerate() {
        index.intersecting(&Aabb::around([a.x, a.y], [c, c]).padded(), &mut near);
        for &j in &near {
            let d = (a - y[j]).norm();
            if d < c {
                close.push((i, j, pow_p(d, p)));
            }
        }
    }
    ospa_from_close_pairs(x.len(), y.len(), &close, p, c)
}

/// A track as a function of time: its position at each scan where it exists.
pub type TrackHistory = BTreeMap<usize, Position>;

/// Tracks laid out by scan: which tracks exist at each scan and where.
struct ByScan {
    /// Per scan, `(track, position)` of every track that exists then.
    scans: Vec<Vec<(usize, Position)>>,
    /// Per track, its positions by scan (flat: `first` and one slot per scan).
    first: Vec<usize>,
    positions: Vec<Vec<Option<Position>>>,
}

impl ByScan {
    fn new(tracks: &[TrackHistory], scans: usize) -> Self {
        let mut by_scan = vec![Vec::new(); scans];
        let (mut first, mut positions) = (Vec::with_capacity(tracks.len()), Vec::with_capacity(tracks.len()));
        for (i, t) in tracks.iter().enumerate() {
            let (Some((&lo, _)), Some((&hi, _))) = (t.first_key_value(), t.last_key_value()) else {
                first.push(0);
                positions.push(Vec::new());
                continue;
            };
            let mut flat = vec![None; hi - lo + 1];
            for (&k, &x) in t {
                flat[k - lo] = Some(x);
                if let Some(s) = by_scan.get_mut(k) {
                    s.push((i, x));
                }
            }
            first.push(lo);
            positions.push(flat);
        }
        Self {
            scans: by_scan,
            first,
            positions,
        }
    }

    fn at(&self, track: usize, scan: usize) -> Option<Position> {
        let k = scan.checked_sub(self.first[track])?;
        self.positions[track].get(k).copied().flatten()
    }
}

/// OSPA(2) at every scan `end` in `0..scans`, over the window
/// `[end + 1 − window, end]` (Beard et al. 2017): OSPA between the sets of
/// tracks that exist somewhere in the window, with the base distance between
/// two tracks the mean over the scans where at least one of them exists of
/// `min(c, ‖x_t − y_t‖)^p` (`c^p` where only one exists), raised to `1/p`.
///
/// Two tracks that are never closer than c in the window are at base
/// distance exactly c, the cost of leaving a track unassigned; so only pairs
/// that come closer than c at some scan of the window (found per scan
/// through a spatial index) enter the assignment, as in [`ospa`].
pub fn ospa2_series(
    estimated: &[TrackHistory],
    truth: &[TrackHistory],
    scans: usize,
    window: usize,
    p: f64,
    c: f64,
) -> Vec<f64> {
    let (est, tru) = (ByScan::new(estimated, scans), ByScan::new(truth, scans));
    // Close (estimated, true) track pairs at each scan.
    let mut near = Vec::new();
    let close_at: Vec<Vec<(usize, usize)>> = (0..scans)
        .map(|k| {
            let e = &est.scans[k];
            let index = BoxIndex::new(e.iter().map(|(_, x)| Aabb::point([x.x, x.y])).collect());
            let mut out = Vec::new();
            for &(ti, y) in &tru.scans[k] {
                index.intersecting(&Aabb::around([y.x, y.y], [c, c]).padded(), &mut near);
                out.extend(near.iter().filter(|&&n| (e[n].1 - y).norm() < c).map(|&n| (e[n].0, ti)));
            }
            out
        })
        .collect();
    let cp = pow_p(c, p);
    let (mut est_local, mut tru_local) = (vec![usize::MAX; estimated.len()], vec![usize::MAX; truth.len()]);
    (0..scans)
        .map(|end| {
            let start = (end + 1).saturating_sub(window);
            // The tracks active in the window, numbered locally.
            let active = |set: &ByScan, local: &mut Vec<usize>| -> Vec<usize> {
                let mut ids: Vec<usize> = (start..=end).flat_map(|k| set.scans[k].iter().map(|t| t.0)).collect();
                ids.sort_unstable();
                ids.dedup();
                ids.iter().enumerate().for_each(|(n, &i)| local[i] = n);
                ids
            };
            let (ea, ta) = (active(&est, &mut est_local), active(&tru, &mut tru_local));
            let mut pairs: Vec<(usize, usize)> = (start..=end).flat_map(|k| close_at[k].iter().copied()).collect();
            pairs.sort_unstable();
            pairs.dedup();
            let close: Vec<(usize, usize, f64)> = pairs
                .iter()
                .map(|&(e, t)| {
                    let (mut sum, mut count) = (0.0, 0usize);
                    for k in start..=end {
                        let d = match (est.at(e, k), tru.at(t, k)) {
                            (Some(u), Some(v)) => (u - v).norm().min(c),
                            (None, None) => continue,
                            _ => c,
                        };
                        sum += pow_p(d, p);
                        count += 1;
                    }
                    // A base distance is its p-th root; the OSPA takes its p-th power again.
                    (est_local[e], tru_local[t], (sum / count as f64).min(cp))
                })
                .collect();
            ospa_from_close_pairs(ea.len(), ta.len(), &close, p, c)
        })
        .collect()
}

/// [`ospa2_series`] at the single scan `end`.
pub fn ospa2(estimated: &[TrackHistory], truth: &[TrackHistory], end: usize, window: usize, p: f64, c: f64) -> f64 {
    ospa2_series(estimated, truth, end + 1, window, p, c)[end]
}
