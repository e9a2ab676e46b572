//! Performance metrics (docs/math.md section 9): OSPA per scan, OSPA(2) over
//! tracks in a sliding window (label consistency), cardinality.

use std::collections::BTreeMap;

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::numerics::assignment::{CostMatrix, best_assignment};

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

/// OSPA between two finite sets, given the cut-off base distances
/// `d[i][j] = min(c, d(x_i, y_j))` for the `m ≤ n` sets' pairs:
/// `( (1/n) (min_π Σ_i d[i][π(i)]^p + c^p (n − m)) )^(1/p)`.
fn ospa_from_distances(d: &[Vec<f64>], m: usize, n: usize, p: f64, c: f64) -> f64 {
    if n == 0 {
        return 0.0;
    }
    let matched = if m == 0 {
        0.0
    } else {
        let data = d.iter().flatten().map(|v| v.powf(p)).collect();
        let costs = CostMatrix::new(m, n, data).expect("finite distances, m ≤ n");
        best_assignment(&costs)
            .expect("finite costs are always assignable")
            .cost
    };
    ((matched + c.powf(p) * (n - m) as f64) / n as f64).powf(1.0 / p)
}

/// OSPA distance of order `p` with cut-off `c` between two position sets.
pub fn ospa(x: &[Position], y: &[Position], p: f64, c: f64) -> f64 {
    let (small, large) = if x.len() <= y.len() { (x, y) } else { (y, x) };
    let d: Vec<Vec<f64>> = small
        .iter()
        .map(|a| large.iter().map(|b| (a - b).norm().min(c)).collect())
        .collect();
    ospa_from_distances(&d, small.len(), large.len(), p, c)
}

/// A track as a function of time: its position at each scan where it exists.
pub type TrackHistory = BTreeMap<usize, Position>;

/// OSPA(2) at the scan ending the window `[end + 1 − window, end]` (Beard et
/// al. 2017): OSPA between the sets of tracks that exist somewhere in the
/// window, with the base distance between two tracks the mean over the scans
/// where at least one of them exists of `min(c, ‖x_t − y_t‖)^p` (`c^p` where
/// only one exists), raised to `1/p`.
pub fn ospa2(estimated: &[TrackHistory], truth: &[TrackHistory], end: usize, window: usize, p: f64, c: f64) -> f64 {
    let start = (end + 1).saturating_sub(window);
    let active = |tracks: &[TrackHistory]| -> Vec<usize> {
        (0..tracks.len())
            .filter(|&i| tracks[i].range(start..=end).next().is_some())
            .collect()
    };
    let (ex, tx) = (active(estimated), active(truth));
    let base = |a: &TrackHistory, b: &TrackHistory| -> f64 {
        let mut sum = 0.0;
        let mut count = 0usize;
        for t in start..=end {
            let d = match (a.get(&t), b.get(&t)) {
                (Some(u), Some(v)) => (u - v).norm().min(c),
                (None, None) => continue,
                _ => c,
            };
            sum += d.powf(p);
            count += 1;
        }
        (sum / count as f64).powf(1.0 / p)
    };
    let (small, large, flip) = if ex.len() <= tx.len() {
        (&ex, &tx, false)
    } else {
        (&tx, &ex, true)
    };
    let d: Vec<Vec<f64>> = small
        .iter()
        .map(|&i| {
            large
                .iter()
                .map(|&j| {
                    if flip {
                        base(&truth[i], &estimated[j])
                    } else {
                        base(&estimated[i], &truth[j])
                    }
                })
                .collect()
        })
        .collect();
    ospa_from_distances(&d, small.len(), large.len(), p, c)
}
