//! Label-space matching (docs/math.md section 7; the paper's Section IV-B):
//! the Rényi-divergence cost between Bernoulli tracks of two sensors, and the
//! assignment that picks the consensual label space.
//!
//! Costs are sparse: only pairs whose densities overlap (the spatial gate)
//! have one, and they are found through a spatial index. The assignment
//! splits into the connected groups of those pairs, each solved on its own.

use crate::numerics::gaussian::NumericError;
use crate::numerics::partial::best_partial;
use crate::types::Track;

use super::gci::{Prepared, gated_pairs, renyi_from_log_k};

/// A sparse `rows × cols` cost matrix: for each row, its finite entries
/// `(col, cost)` in ascending column order; every other entry is `+∞`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SparseCosts {
    pub cols: usize,
    pub rows: Vec<Vec<(usize, f64)>>,
}

impl SparseCosts {
    /// The finite entries of a dense matrix with `cols` columns.
    pub fn from_dense(costs: &[Vec<f64>], cols: usize) -> Self {
        Self {
            cols,
            rows: costs
                .iter()
                .map(|row| row.iter().copied().enumerate().filter(|(_, c)| c.is_finite()).collect())
                .collect(),
        }
    }

    /// The dense matrix, `+∞` off the entries.
    pub fn to_dense(&self) -> Vec<Vec<f64>> {
        self.rows
            .iter()
            .map(|row| {
                let mut dense = vec![f64::INFINITY; self.cols];
                row.iter().for_each(|&(j, c)| dense[j] = c);
                dense
            })
            .collect()
    }

    /// The entry at `(row, col)`, `+∞` when absent.
    pub fn get(&self, row: usize, col: usize) -> f64 {
        let entries = &self.rows[row];
        entries
            .binary_search_by_key(&col, |e| e.0)
            .map_or(f64::INFINITY, |k| entries[k].1)
    }
}

/// The matching costs `C_ij = R_α(π1^(i) ‖ π2^(j))` (Rényi divergence
/// between Bernoulli tracks, docs/math.md section 7) of the pairs inside the
/// spatial gate `−ln K(α, 1 − α) ≤ gate`; pairs outside it have none.
pub fn sparse_matching_costs<'a>(
    t1: impl IntoIterator<Item = &'a Track>,
    t2: &[Track],
    alpha: f64,
    spatial_gate: f64,
) -> Result<SparseCosts, NumericError> {
    let t1: Vec<&Track> = t1.into_iter().collect();
    let p1 = prepare(t1.iter().copied())?;
    let p2 = prepare(t2)?;
    prepared_matching_costs((&t1, &p1), (t2, &p2), alpha, spatial_gate)
}

/// Every track's density [`Prepared`] for pairing.
pub fn prepare<'a>(tracks: impl IntoIterator<Item = &'a Track>) -> Result<Vec<Prepared<4>>, NumericError> {
    tracks.into_iter().map(|t| Prepared::new(&t.density)).collect()
}

/// [`sparse_matching_costs`] on tracks already [`prepare`]d.
pub fn prepared_matching_costs(
    (t1, p1): (&[&Track], &[Prepared<4>]),
    (t2, p2): (&[Track], &[Prepared<4>]),
    alpha: f64,
    spatial_gate: f64,
) -> Result<SparseCosts, NumericError> {
    let rows = gated_pairs(p1, p2, alpha, 1.0 - alpha, spatial_gate)?
        .into_iter()
        .zip(t1)
        .map(|(row, a)| {
            row.into_iter()
                .map(|(j, log_k)| (j, renyi_from_log_k(a.existence, t2[j].existence, log_k, alpha)))
                .collect()
        })
        .collect();
    Ok(SparseCosts { cols: t2.len(), rows })
}

/// The matching cost matrix, dense: [`sparse_matching_costs`] with `+∞`
/// for pairs outside the spatial gate.
pub fn matching_costs<'a>(
    t1: impl IntoIterator<Item = &'a Track>,
    t2: &[Track],
    alpha: f64,
    spatial_gate: f64,
) -> Result<Vec<Vec<f64>>, NumericError> {
    Ok(sparse_matching_costs(t1, t2, alpha, spatial_gate)?.to_dense())
}

/// Label-space matching: the assignment minimising `Σ C_ij S_ij` where a track
/// may stay unmatched at cost Γm/2 on each side, so a pair is matched only
/// when `C_ij < Γm`. Per group the matrix is `n1 × (n2 + n1)`: `[C | diag(Γm)]`,
/// the same objective up to a constant as the symmetric augmentation with
/// Γm/2 dummies on both sides. Returns the matched `(i, j)` pairs by
/// ascending `i`, the consensual label space of the paper.
///
/// Only pairs with `C_ij < Γm` can be matched, and every row has its own
/// unmatched column, so the problem is the sum of independent problems over
/// the connected groups of those pairs: solving each group alone gives the
/// optimum of the whole matrix.
pub fn match_sparse(costs: &SparseCosts, threshold: f64) -> Vec<(usize, usize)> {
    // A cost at or above Γm can never beat leaving both unmatched.
    let pairs: Vec<(usize, usize, f64)> = costs
        .rows
        .iter()
        .enumerate()
        .flat_map(|(i, row)| row.iter().filter(|e| e.1 < threshold).map(move |&(j, c)| (i, j, c)))
        .collect();
    best_partial(costs.rows.len(), costs.cols, &pairs, |_| threshold).pairs
}

/// [`match_sparse`] with the cost of leaving a track unmatched its Rényi
/// divergence from no track (docs/math.md section 18): for a track of the
/// first side `m_i = −(α/β) ln(1 − r_i)`, of the second `m'_j = −ln(1 − r_j)`
/// (the cost of section 7 with the other existence 0), each at most Γm/2.
/// An unlikely track is then cheap to leave out and a confident one dear,
/// so a confident track is not left unmatched so that two unlikely ones
/// can pair. `r1` and `r2` are the existences of the rows and columns.
///
/// Solved in the one-sided form of [`match_sparse`]: a pair costs
/// `C_ij − m'_j + s` and a row's miss `m_i + s`, with `s = max m'_j` (so
/// that no cost is negative); this differs from the objective
/// `Σ C_ij + Σ_unmatched m_i + Σ_unmatched m'_j` by a constant.
pub fn match_sparse_by_existence(
    costs: &SparseCosts,
    r1: &[f64],
    r2: &[f64],
    alpha: f64,
    threshold: f64,
) -> Vec<(usize, usize)> {
    let beta = 1.0 - alpha;
    let half = threshold / 2.0;
    let miss1: Vec<f64> = r1.iter().map(|&r| (-(alpha / beta) * (-r).ln_1p()).min(half)).collect();
    let miss2: Vec<f64> = r2.iter().map(|&r| (-(-r).ln_1p()).min(half)).collect();
    let shift = miss2.iter().copied().fold(0.0, f64::max);
    let pairs: Vec<(usize, usize, f64)> = costs
        .rows
        .iter()
        .enumerate()
        .flat_map(|(i, row)| {
            let (miss1, miss2) = (&miss1, &miss2);
            row.iter()
                .filter(move |&&(j, c)| c < threshold && c < miss1[i] + miss2[j])
                .map(move |&(j, c)| (i, j, c - miss2[j] + shift))
        })
        .collect();
    best_partial(costs.rows.len(), costs.cols, &pairs, |i| miss1[i] + shift).pairs
}

/// [`match_sparse`] on a dense cost matrix with `n2` columns (`+∞` for
/// pairs that may not match).
pub fn match_label_spaces(costs: &[Vec<f64>], n2: usize, threshold: f64) -> Vec<(usize, usize)> {
    match_sparse(&SparseCosts::from_dense(costs, n2), threshold)
}
