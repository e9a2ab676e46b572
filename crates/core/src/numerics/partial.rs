//! Partial assignment with a miss per row: row `i` takes at most one column
//! `j` of its pairs, at cost `c_ij`, or misses at its own cost `m_i`; a
//! column goes to one row at most. Label-space matching, GCI-GMB's fusion
//! maps, the LMB filter's associations and the OSPA are all this problem.
//!
//! Since every row has a miss of its own, rows that share no column (even
//! through other rows) are independent problems: the problem splits into
//! the connected groups of its pairs, and each group is the square-free
//! assignment of its `rows × (cols + rows)` matrix `[C | diag(m)]`, `+∞`
//! where a row has no pair. Solving each group alone gives the optimum of
//! the whole.

use super::assignment::{Assignment, CostMatrix, best_assignment};
use super::groups::bipartite_components;

/// The matrix `[C | diag(m)]` of one group: `rows.len() × (cols.len() +
/// rows.len())`, column `c < cols.len()` being the problem's column
/// `cols[c]` and `cols.len() + r` the miss of row `rows[r]`.
///
/// `pairs(i)` gives row `i`'s pairs `(j, c_ij)` (a `j` outside `cols` is
/// not of this group and is left out), `miss(i)` its miss cost. A cost the
/// solver cannot take (NaN, `−∞`) is a forbidden entry (`+∞`).
pub fn miss_matrix<I>(
    rows: &[usize],
    cols: &[usize],
    mut pairs: impl FnMut(usize) -> I,
    mut miss: impl FnMut(usize) -> f64,
) -> CostMatrix
where
    I: IntoIterator<Item = (usize, f64)>,
{
    let mut m = CostMatrix::forbidden_padded(rows.len(), cols.len());
    for (r, &i) in rows.iter().enumerate() {
        for (j, c) in pairs(i) {
            if let Ok(col) = cols.binary_search(&j) {
                m.set_or_forbid(r, col, c);
            }
        }
        m.set_or_forbid(r, cols.len() + r, miss(i));
    }
    m
}

/// One connected group of a partial assignment problem, with its matrix
/// ([`miss_matrix`]).
#[derive(Clone, Debug, PartialEq)]
pub struct MissGroup {
    /// The group's rows, ascending.
    pub rows: Vec<usize>,
    /// The group's columns, ascending (at least one).
    pub cols: Vec<usize>,
    pub costs: CostMatrix,
}

impl MissGroup {
    /// The pairs `(i, j)` an assignment of this group's matrix makes, in the
    /// problem's numbering (its misses left out).
    pub fn matched<'a>(&'a self, a: &'a Assignment) -> impl Iterator<Item = (usize, usize)> + 'a {
        a.cols
            .iter()
            .enumerate()
            .filter(|&(_, &c)| c < self.cols.len())
            .map(|(r, &c)| (self.rows[r], self.cols[c]))
    }
}

/// The connected groups of the problem of `n_rows` rows and `n_cols`
/// columns whose pairs are `pairs`, `(i, j, c_ij)` by ascending `i`, in
/// the order of their smallest row. A row with no pair is in no group: it
/// misses for sure.
pub fn miss_groups(
    n_rows: usize,
    n_cols: usize,
    pairs: &[(usize, usize, f64)],
    mut miss: impl FnMut(usize) -> f64,
) -> Vec<MissGroup> {
    debug_assert!(pairs.windows(2).all(|w| w[0].0 <= w[1].0), "pairs by ascending row");
    let of_row = |i: usize| {
        let from = pairs.partition_point(|p| p.0 < i);
        pairs[from..]
            .iter()
            .take_while(move |p| p.0 == i)
            .map(|&(_, j, c)| (j, c))
    };
    bipartite_components(n_rows, n_cols, pairs.iter().map(|&(i, j, _)| (i, j)))
        .into_iter()
        .filter(|g| !g.right.is_empty())
        .map(|g| {
            let costs = miss_matrix(&g.left, &g.right, of_row, &mut miss);
            MissGroup {
                rows: g.left,
                cols: g.right,
                costs,
            }
        })
        .collect()
}

/// The best partial assignment of a whole problem.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BestPartial {
    /// The matched pairs `(i, j)`, by ascending `i`.
    pub pairs: Vec<(usize, usize)>,
    /// The cost of the groups' assignments: their matched pairs and the
    /// misses of their rows (a row in no group, which misses for sure, is
    /// not counted).
    pub cost: f64,
}

/// The minimum-cost partial assignment of `pairs` (as for [`miss_groups`]),
/// group by group.
pub fn best_partial(
    n_rows: usize,
    n_cols: usize,
    pairs: &[(usize, usize, f64)],
    miss: impl FnMut(usize) -> f64,
) -> BestPartial {
    let mut out = BestPartial::default();
    for group in miss_groups(n_rows, n_cols, pairs, miss) {
        // Every row has its own finite miss column: an assignment exists
        // unless a miss cost is +∞ and the row has no finite pair left.
        if let Some(best) = best_assignment(&group.costs) {
            out.cost += best.cost;
            out.pairs.extend(group.matched(&best));
        }
    }
    out.pairs.sort_unstable();
    out
}
