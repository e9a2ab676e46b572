//! Fusion weights: the sensor weighting rule, Metropolis weights of a graph
//! (docs/math.md section 6), and the fold weights of Algorithm 1.

use serde::{Deserialize, Serialize};

/// How the sensors are weighted.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WeightRule {
    /// Every sensor weighs 1/N.
    #[default]
    Equal,
    /// The Metropolis weights of the fusion node's row in the sensor graph.
    Metropolis,
}

/// Metropolis weights of an undirected graph on `n` nodes: for neighbours
/// `w_ij = 1 / (1 + max(deg i, deg j))`, and `w_ii = 1 − Σ_{j≠i} w_ij`.
/// Rows sum to one; the matrix is symmetric.
pub fn metropolis_weights(n: usize, edges: &[(usize, usize)]) -> Vec<Vec<f64>> {
    let mut adj = vec![vec![false; n]; n];
    for &(a, b) in edges {
        if a != b {
            adj[a][b] = true;
            adj[b][a] = true;
        }
    }
    let deg: Vec<usize> = adj.iter().map(|r| r.iter().filter(|&&x| x).count()).collect();
    let mut w = vec![vec![0.0; n]; n];
    for i in 0..n {
        for j in 0..n {
            if adj[i][j] {
                w[i][j] = 1.0 / (1 + deg[i].max(deg[j])) as f64;
            }
        }
        w[i][i] = 1.0 - w[i].iter().sum::<f64>();
    }
    w
}

/// Fusion weights `(ω1, ω2)` when folding a sensor of weight `w` into the
/// result of sensors whose weights sum to `acc`: `(acc, w) / (acc + w)`,
/// which is `((s − 1)/s, 1/s)` for equal weights.
pub fn fold_weights(acc: f64, w: f64) -> (f64, f64) {
    (acc / (acc + w), w / (acc + w))
}
