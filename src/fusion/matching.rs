//! Label-space matching (docs/math.md section 7; the paper's Section IV-B):
//! the Rényi-divergence cost between Bernoulli tracks of two sensors, and the
//! assignment that picks the consensual label space.

use crate::numerics::assignment::{CostMatrix, best_assignment};
use crate::numerics::gaussian::NumericError;
use crate::types::Track;

use super::gci::{Prepared, log_normaliser_prepared, log_normaliser_upper_bound, renyi_from_log_k};

/// The matching cost matrix `C_ij = R_α(π1^(i) ‖ π2^(j))` (Rényi divergence
/// between Bernoulli tracks, docs/math.md section 7); `+∞` for pairs outside the
/// spatial gate.
pub fn matching_costs<'a>(
    t1: impl IntoIterator<Item = &'a Track>,
    t2: &[Track],
    alpha: f64,
    spatial_gate: f64,
) -> Result<Vec<Vec<f64>>, NumericError> {
    let p2: Vec<Prepared<4>> = t2.iter().map(|t| Prepared::new(&t.density)).collect::<Result<_, _>>()?;
    t1.into_iter()
        .map(|a| {
            let pa = Prepared::new(&a.density)?;
            t2.iter()
                .zip(&p2)
                .map(|(b, pb)| {
                    if -log_normaliser_upper_bound(&pa, pb, alpha, 1.0 - alpha) > spatial_gate {
                        return Ok(f64::INFINITY);
                    }
                    let log_k = log_normaliser_prepared(&pa, pb, alpha, 1.0 - alpha)?;
                    Ok(if -log_k > spatial_gate {
                        f64::INFINITY
                    } else {
                        renyi_from_log_k(a.existence, b.existence, log_k, alpha)
                    })
                })
                .collect()
        })
        .collect()
}

/// Label-space matching: the assignment minimising `Σ C_ij S_ij` where a track
/// may stay unmatched at cost Γm/2 on each side, so a pair is matched only
/// when `C_ij < Γm`. The matrix is `n1 × (n2 + n1)`: `[C | diag(Γm)]`, the
/// same objective up to a constant as the symmetric augmentation with Γm/2
/// dummies on both sides. Returns the matched `(i, j)` pairs, the consensual
/// label space of the paper.
pub fn match_label_spaces(costs: &[Vec<f64>], n2: usize, threshold: f64) -> Vec<(usize, usize)> {
    let n1 = costs.len();
    if n1 == 0 || n2 == 0 {
        return Vec::new();
    }
    let mut m = CostMatrix::forbidden(n1, n2 + n1).expect("rows never exceed columns");
    for (i, row) in costs.iter().enumerate() {
        for (j, &c) in row.iter().enumerate() {
            // A cost at or above Γm can never beat leaving both unmatched.
            if c < threshold {
                m.set(i, j, c).expect("costs are finite");
            }
        }
        m.set(i, n2 + i, threshold).expect("a finite threshold");
    }
    let best = best_assignment(&m).expect("every row has its unmatched column");
    best.cols
        .iter()
        .enumerate()
        .filter(|&(_, &j)| j < n2)
        .map(|(i, &j)| (i, j))
        .collect()
}
