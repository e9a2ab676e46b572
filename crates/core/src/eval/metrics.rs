//! Performance metrics (docs/math.md section 9): OSPA per scan, OSPA(2) over
//! tracks in a sliding window (label consistency), cardinality.

use std::collections::BTreeMap;

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::numerics::assignment::best_assignment;
use crate::numerics::partial::miss_groups;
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
///
/// `n` is the size of the larger set; elements are numbered below `n1` and
/// `n2` (which may exceed the sets' sizes when the numbers are those of a
/// larger collection, as OSPA(2)'s tracks are).
fn ospa_from_close_pairs(n: usize, (n1, n2): (usize, usize), close: &[(usize, usize, f64)], p: f64, c: f64) -> f64 {
    if n == 0 {
        return 0.0;
    }
    let cp = pow_p(c, p);
    let (gain, _) = best_matching((n1, n2), close, cp);
    root_p(((cp * n as f64 + gain) / n as f64).max(0.0), p)
}

/// The best partial matching of the close pairs `(i, j, d^p)`: its gain
/// `Σ (d^p − c^p)` over the matched pairs (at most 0) and how many pairs it
/// matches.
fn best_matching((n1, n2): (usize, usize), close: &[(usize, usize, f64)], cp: f64) -> (f64, usize) {
    // A pair whose two elements have no other close partner is a group of
    // its own, matched for sure (its gain is negative): most pairs of a
    // tracker that works. The rest are split into groups and solved.
    let (mut deg1, mut deg2) = (vec![0u32; n1], vec![0u32; n2]);
    close.iter().for_each(|&(i, j, _)| {
        deg1[i] += 1;
        deg2[j] += 1;
    });
    let (mut gain, mut matched) = (0.0, 0);
    let mut shared: Vec<(usize, usize, f64)> = Vec::new();
    for &(i, j, d) in close {
        if deg1[i] == 1 && deg2[j] == 1 {
            gain += d - cp;
            matched += 1;
        } else {
            shared.push((i, j, d - cp));
        }
    }
    if shared.is_empty() {
        return (gain, matched);
    }
    // The groups of the shared pairs, over the elements they touch only.
    let compact = |ids: &mut Vec<usize>| {
        ids.sort_unstable();
        ids.dedup();
    };
    let (mut left, mut right): (Vec<usize>, Vec<usize>) = shared.iter().map(|e| (e.0, e.1)).unzip();
    compact(&mut left);
    compact(&mut right);
    for e in &mut shared {
        e.0 = left.binary_search(&e.0).expect("listed");
        e.1 = right.binary_search(&e.1).expect("listed");
    }
    shared.sort_unstable_by_key(|e| (e.0, e.1));
    for g in miss_groups(left.len(), right.len(), &shared, |_| 0.0) {
        let best = best_assignment(&g.costs).expect("every row has its own free column");
        gain += best.cost;
        matched += g.matched(&best).count();
    }
    (gain, matched)
}

/// OSPA distance of order `p` with cut-off `c` between two position sets.
pub fn ospa(x: &[Position], y: &[Position], p: f64, c: f64) -> f64 {
    ospa_of_close_pairs(x.len(), y.len(), &close_pairs(x, y, c), p, c)
}

/// The pairs `(i, j, ‖x_i − y_j‖)` closer than `c`, by ascending `i`, found
/// through a spatial index of `y`.
pub fn close_pairs(x: &[Position], y: &[Position], c: f64) -> Vec<(usize, usize, f64)> {
    let index = BoxIndex::new(y.iter().map(|b| Aabb::point([b.x, b.y])).collect());
    let mut near = Vec::new();
    let mut close = Vec::new();
    for (i, a) in x.iter().enumerate() {
        index.intersecting(&Aabb::around([a.x, a.y], [c, c]).padded(), &mut near);
        for &j in &near {
            let d = (a - y[j]).norm();
            if d < c {
                close.push((i, j, d));
            }
        }
    }
    close
}

/// The close pairs with their distances raised to the power p (borrowed
/// as they are for p = 1).
fn powered(close: &[(usize, usize, f64)], p: f64) -> std::borrow::Cow<'_, [(usize, usize, f64)]> {
    if p == 1.0 {
        return close.into();
    }
    close.iter().map(|&(i, j, d)| (i, j, pow_p(d, p))).collect()
}

/// OSPA between sets of `n1` and `n2` positions from their [`close_pairs`].
pub fn ospa_of_close_pairs(n1: usize, n2: usize, close: &[(usize, usize, f64)], p: f64, c: f64) -> f64 {
    ospa_from_close_pairs(n1.max(n2), (n1, n2), &powered(close, p), p, c)
}

/// The OSPA of one scan split by cause (m): localisation of the matched
/// estimates, missed targets and false tracks; the three sum to the OSPA.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct OspaSplit {
    pub localisation: f64,
    pub missed: f64,
    pub false_tracks: f64,
}

/// [`ospa_of_close_pairs`] between `n_est` estimates and `n_truth` true
/// targets (the same value, from the same one matching), and its split by
/// cause. In `n·OSPA^p = Σ_matched d^p + c^p (n − m)` (m pairs matched
/// within c), the first sum is localisation; of the
/// `n − m = max(u_est, u_truth)` unmatched terms, `|u_truth − u_est|` are a
/// missed target or a false track by which side has more, and each of the
/// other `min(u_est, u_truth)` pairs an estimate with a target beyond c, a
/// miss and a false track at once, counted half to each. The terms are
/// then scaled to sum to the OSPA (for p = 1 each is its own share of it).
pub fn ospa_with_split_of_close_pairs(
    n_est: usize,
    n_truth: usize,
    close: &[(usize, usize, f64)],
    p: f64,
    c: f64,
) -> (f64, OspaSplit) {
    let n = n_est.max(n_truth);
    if n == 0 {
        return (0.0, OspaSplit::default());
    }
    let cp = pow_p(c, p);
    let (gain, matched) = best_matching((n_est, n_truth), &powered(close, p), cp);
    let ospa = root_p(((cp * n as f64 + gain) / n as f64).max(0.0), p);
    let localisation = (gain + cp * matched as f64).max(0.0);
    let (ue, ut) = ((n_est - matched) as f64, (n_truth - matched) as f64);
    let half_both = ue.min(ut) / 2.0;
    let missed = cp * (ut - half_both);
    let false_tracks = cp * (ue - half_both);
    let total = localisation + missed + false_tracks;
    let share = if total > 0.0 { ospa / total } else { 0.0 };
    let split = OspaSplit {
        localisation: localisation * share,
        missed: missed * share,
        false_tracks: false_tracks * share,
    };
    (ospa, split)
}

/// A track as a function of time: its position at each scan where it exists.
pub type TrackHistory = BTreeMap<usize, Position>;

/// Tracks laid out by scan: which tracks exist at each scan and where.
pub struct TracksByScan {
    /// Per scan, `(track, position)` of every track that exists then.
    scans: Vec<Vec<(usize, Position)>>,
    /// Per track, its positions by scan (flat: `first` and one slot per scan).
    first: Vec<usize>,
    positions: Vec<Vec<Option<Position>>>,
}

impl TracksByScan {
    /// From each scan's `(track, position)` list, tracks numbered `0..tracks`.
    pub fn from_scans(scans: Vec<Vec<(usize, Position)>>, tracks: usize) -> Self {
        let (mut first, mut last) = (vec![usize::MAX; tracks], vec![0; tracks]);
        for (k, scan) in scans.iter().enumerate() {
            for &(i, _) in scan {
                first[i] = first[i].min(k);
                last[i] = k;
            }
        }
        let mut positions: Vec<Vec<Option<Position>>> = (0..tracks)
            .map(|i| {
                if first[i] == usize::MAX {
                    Vec::new()
                } else {
                    vec![None; last[i] - first[i] + 1]
                }
            })
            .collect();
        for (k, scan) in scans.iter().enumerate() {
            for &(i, x) in scan {
                positions[i][k - first[i]] = Some(x);
            }
        }
        Self {
            scans,
            first,
            positions,
        }
    }

    /// From one history per track, over scans `0..scans`.
    pub fn from_histories(tracks: &[TrackHistory], scans: usize) -> Self {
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

    pub fn scans(&self) -> usize {
        self.scans.len()
    }

    /// The track of entry `i` of scan `k`'s list.
    pub fn track_at(&self, k: usize, i: usize) -> usize {
        self.scans[k][i].0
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
    let est = TracksByScan::from_histories(estimated, scans);
    let tru = TracksByScan::from_histories(truth, scans);
    let close_at: Vec<Vec<(usize, usize)>> = (0..scans)
        .map(|k| {
            let positions = |t: &TracksByScan| -> Vec<Position> { t.scans[k].iter().map(|e| e.1).collect() };
            close_pairs(&positions(&est), &positions(&tru), c)
                .into_iter()
                .map(|(i, j, _)| (est.track_at(k, i), tru.track_at(k, j)))
                .collect()
        })
        .collect();
    ospa2_of_close_pairs(&est, &tru, &close_at, window, p, c)
}

/// [`ospa2_series`] on tracks laid out by scan, given for each scan the
/// (estimated, true) track pairs closer than c at that scan.
pub fn ospa2_of_close_pairs(
    est: &TracksByScan,
    tru: &TracksByScan,
    close_at: &[Vec<(usize, usize)>],
    window: usize,
    p: f64,
    c: f64,
) -> Vec<f64> {
    let scans = est.scans();
    let cp = pow_p(c, p);
    // The close pairs of the sliding window, with the number of its scans
    // at which each is close: pairs enter and leave as the window moves.
    let mut open: BTreeMap<(usize, usize), usize> = BTreeMap::new();
    // The tracks active in the window, counted as scans enter and leave.
    let (mut est_active, mut tru_active) = (Active::new(est.first.len()), Active::new(tru.first.len()));
    (0..scans)
        .map(|end| {
            let start = (end + 1).saturating_sub(window);
            for &pair in &close_at[end] {
                *open.entry(pair).or_default() += 1;
            }
            est_active.enter(&est.scans[end]);
            tru_active.enter(&tru.scans[end]);
            if let Some(gone) = end.checked_sub(window) {
                for pair in &close_at[gone] {
                    if let Some(n) = open.get_mut(pair) {
                        *n -= 1;
                        if *n == 0 {
                            open.remove(pair);
                        }
                    }
                }
                est_active.leave(&est.scans[gone]);
                tru_active.leave(&tru.scans[gone]);
            }
            let close: Vec<(usize, usize, f64)> = open
                .keys()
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
                    (e, t, (sum / count as f64).min(cp))
                })
                .collect();
            let n = est_active.active.max(tru_active.active);
            ospa_from_close_pairs(n, (est.first.len(), tru.first.len()), &close, p, c)
        })
        .collect()
}

/// How many of a window's scans each track exists at, and how many tracks
/// exist at one of them at least.
struct Active {
    scans: Vec<u32>,
    active: usize,
}

impl Active {
    fn new(tracks: usize) -> Self {
        Self {
            scans: vec![0; tracks],
            active: 0,
        }
    }

    fn enter(&mut self, scan: &[(usize, Position)]) {
        for &(i, _) in scan {
            self.scans[i] += 1;
            self.active += usize::from(self.scans[i] == 1);
        }
    }

    fn leave(&mut self, scan: &[(usize, Position)]) {
        for &(i, _) in scan {
            self.scans[i] -= 1;
            self.active -= usize::from(self.scans[i] == 0);
        }
    }
}

/// [`ospa2_series`] at the single scan `end`.
pub fn ospa2(estimated: &[TrackHistory], truth: &[TrackHistory], end: usize, window: usize, p: f64, c: f64) -> f64 {
    ospa2_series(estimated, truth, end + 1, window, p, c)[end]
}
