//! Linear assignment: the single best assignment and Murty's K best.
//!
//! Written by hand: the assignment crates on crates.io either need integer
//! (`Ord`) costs, cannot express forbidden pairs as `+∞`, or do not offer a
//! ranked (Murty) list on top of the same solver.
//!
//! Costs are a row-major `rows × cols` matrix of `f64` with `rows ≤ cols`;
//! `+∞` marks a forbidden pair, NaN and `−∞` are rejected. Every row is
//! assigned to a distinct column.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// Why a cost matrix was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AssignmentError {
    #[error("cost matrix has {rows} rows but only {cols} columns (rows must not exceed columns)")]
    MoreRowsThanColumns { rows: usize, cols: usize },
    #[error("cost at row {row}, column {col} is {value} (NaN and -inf are not costs)")]
    InvalidCost { row: usize, col: usize, value: f64 },
    #[error("cost matrix has {len} entries, expected {rows} x {cols}")]
    BadShape { rows: usize, cols: usize, len: usize },
}

/// A dense row-major cost matrix.
#[derive(Clone, Debug, PartialEq)]
pub struct CostMatrix {
    rows: usize,
    cols: usize,
    data: Vec<f64>,
}

impl CostMatrix {
    /// Checks the shape and every entry.
    pub fn new(rows: usize, cols: usize, data: Vec<f64>) -> Result<Self, AssignmentError> {
        if data.len() != rows * cols {
            return Err(AssignmentError::BadShape {
                rows,
                cols,
                len: data.len(),
            });
        }
        if rows > cols {
            return Err(AssignmentError::MoreRowsThanColumns { rows, cols });
        }
        if let Some(k) = data.iter().position(|v| v.is_nan() || *v == f64::NEG_INFINITY) {
            return Err(AssignmentError::InvalidCost {
                row: k / cols,
                col: k % cols,
                value: data[k],
            });
        }
        Ok(Self { rows, cols, data })
    }

    /// A matrix filled with `+∞`, to be written with [`CostMatrix::set`].
    pub fn forbidden(rows: usize, cols: usize) -> Result<Self, AssignmentError> {
        Self::new(rows, cols, vec![f64::INFINITY; rows * cols])
    }

    /// A `rows × (cols + rows)` matrix of `+∞`: room for `cols` columns and
    /// a private column per row (the shape of [`super::partial`]'s groups,
    /// never more rows than columns).
    pub fn forbidden_padded(rows: usize, cols: usize) -> Self {
        let cols = cols + rows;
        Self {
            rows,
            cols,
            data: vec![f64::INFINITY; rows * cols],
        }
    }

    /// Sets one entry, or forbids it (`+∞`) if `value` is not a cost (NaN,
    /// `−∞`).
    pub fn set_or_forbid(&mut self, row: usize, col: usize, value: f64) {
        let value = if value.is_nan() || value == f64::NEG_INFINITY {
            f64::INFINITY
        } else {
            value
        };
        self.data[row * self.cols + col] = value;
    }

    pub fn rows(&self) -> usize {
        self.rows
    }

    pub fn cols(&self) -> usize {
        self.cols
    }

    pub fn get(&self, row: usize, col: usize) -> f64 {
        self.data[row * self.cols + col]
    }

    /// Sets one entry; NaN and `−∞` are refused.
    pub fn set(&mut self, row: usize, col: usize, value: f64) -> Result<(), AssignmentError> {
        if value.is_nan() || value == f64::NEG_INFINITY {
            return Err(AssignmentError::InvalidCost { row, col, value });
        }
        self.data[row * self.cols + col] = value;
        Ok(())
    }

    /// Total cost of assigning row `i` to `cols[i]`.
    pub fn cost_of(&self, cols: &[usize]) -> f64 {
        cols.iter().enumerate().map(|(i, &j)| self.get(i, j)).sum()
    }
}

/// One assignment: row `i` goes to column `cols[i]`.
#[derive(Clone, Debug, PartialEq)]
pub struct Assignment {
    pub cols: Vec<usize>,
    pub cost: f64,
}

const NONE: usize = usize::MAX;

/// Buffers of the shortest-augmenting-path solver, reused across the many
/// solves of one Murty enumeration.
#[derive(Default)]
struct Workspace {
    u: Vec<f64>,
    v: Vec<f64>,
    col4row: Vec<usize>,
    row4col: Vec<usize>,
    shortest: Vec<f64>,
    path: Vec<usize>,
    remaining: Vec<usize>,
    visited_row: Vec<bool>,
    visited_col: Vec<bool>,
    /// Buffers of Murty's reduced subproblems.
    col_used: Vec<bool>,
    free_cols: Vec<usize>,
    reduced: Vec<f64>,
}

/// The minimum-cost assignment of every row to a distinct column, or `None`
/// when every complete assignment uses a `+∞` entry.
///
/// Shortest augmenting paths with dual potentials (Jonker–Volgenant, in the
/// rectangular form of Crouse 2016): one Dijkstra-like search per row,
/// `O(rows² · cols)`.
pub fn best_assignment(costs: &CostMatrix) -> Option<Assignment> {
    solve(costs, &mut Workspace::default())
}

impl Workspace {
    /// Sizes the buffers for an `n × m` problem and clears the solution.
    fn reset(&mut self, n: usize, m: usize) {
        fn fill<T: Clone>(v: &mut Vec<T>, len: usize, x: T) {
            v.clear();
            v.resize(len, x);
        }
        fill(&mut self.u, n, 0.0);
        fill(&mut self.v, m, 0.0);
        fill(&mut self.col4row, n, NONE);
        fill(&mut self.row4col, m, NONE);
        fill(&mut self.path, m, NONE);
        fill(&mut self.visited_row, n, false);
        fill(&mut self.visited_col, m, false);
        fill(&mut self.shortest, m, f64::INFINITY);
    }
}

fn solve(costs: &CostMatrix, ws: &mut Workspace) -> Option<Assignment> {
    ws.reset(costs.rows, costs.cols);
    for cur_row in 0..costs.rows {
        let (sink, min_val) = shortest_augmenting_path(costs, ws, cur_row)?;
        update_duals(ws, cur_row, min_val);
        augment(ws, cur_row, sink);
    }
    let cost = costs.cost_of(&ws.col4row);
    Some(Assignment {
        cols: ws.col4row.clone(),
        cost,
    })
}

/// The Dijkstra-like search from row `cur_row` over reduced costs: the free
/// column it reaches first (the sink) and the path length to it; None when
/// every column left is at `+∞`.
fn shortest_augmenting_path(costs: &CostMatrix, ws: &mut Workspace, cur_row: usize) -> Option<(usize, f64)> {
    let Workspace {
        u,
        v,
        row4col,
        shortest,
        path,
        remaining,
        visited_row,
        visited_col,
        ..
    } = ws;
    shortest.fill(f64::INFINITY);
    path.fill(NONE);
    visited_row.fill(false);
    visited_col.fill(false);
    remaining.clear();
    remaining.extend((0..costs.cols).rev());
    let mut min_val = 0.0;
    let mut i = cur_row;
    loop {
        visited_row[i] = true;
        let mut lowest = f64::INFINITY;
        let mut index = NONE;
        for (it, &j) in remaining.iter().enumerate() {
            let reduced = min_val + costs.get(i, j) - u[i] - v[j];
            if reduced < shortest[j] {
                path[j] = i;
                shortest[j] = reduced;
            }
            // Prefer a free column on ties: it ends the search sooner.
            if shortest[j] < lowest || (shortest[j] == lowest && row4col[j] == NONE) {
                lowest = shortest[j];
                index = it;
            }
        }
        min_val = lowest;
        if !min_val.is_finite() {
            return None;
        }
        let j = remaining.swap_remove(index);
        visited_col[j] = true;
        if row4col[j] == NONE {
            return Some((j, min_val));
        }
        i = row4col[j];
    }
}

/// Updates the dual potentials along the search tree of `cur_row`.
fn update_duals(ws: &mut Workspace, cur_row: usize, min_val: f64) {
    ws.u[cur_row] += min_val;
    for r in 0..ws.u.len() {
        if ws.visited_row[r] && r != cur_row {
            ws.u[r] += min_val - ws.shortest[ws.col4row[r]];
        }
    }
    for c in 0..ws.v.len() {
        if ws.visited_col[c] {
            ws.v[c] -= min_val - ws.shortest[c];
        }
    }
}

/// Augments along the alternating path from `cur_row` ending at `sink`.
fn augment(ws: &mut Workspace, cur_row: usize, sink: usize) {
    let mut j = sink;
    loop {
        let r = ws.path[j];
        ws.row4col[j] = r;
        std::mem::swap(&mut ws.col4row[r], &mut j);
        if r == cur_row {
            break;
        }
    }
}

/// A node of Murty's partition: a solution and the constraints it was found
/// under. Rows `0..fixed` are forced to `solution.cols[0..fixed]`.
struct Node {
    solution: Assignment,
    fixed: usize,
    forbidden: Vec<(usize, usize)>,
}

impl PartialEq for Node {
    fn eq(&self, other: &Self) -> bool {
        self.solution.cost == other.solution.cost
    }
}
impl Eq for Node {}
impl PartialOrd for Node {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Node {
    // Reversed: `BinaryHeap` is a max-heap and we want the cheapest first.
    fn cmp(&self, other: &Self) -> Ordering {
        other.solution.cost.total_cmp(&self.solution.cost)
    }
}

/// Solves the subproblem with rows `0..fixed` forced to `forced_cols` and the
/// `forbidden` pairs excluded, by solving the reduced matrix over the free rows
/// and columns.
fn solve_constrained(
    costs: &CostMatrix,
    forced_cols: &[usize],
    forbidden: &[(usize, usize)],
    ws: &mut Workspace,
) -> Option<Assignment> {
    let fixed = forced_cols.len();
    ws.col_used.clear();
    ws.col_used.resize(costs.cols, false);
    forced_cols.iter().for_each(|&c| ws.col_used[c] = true);
    let mut free_cols = std::mem::take(&mut ws.free_cols);
    free_cols.clear();
    free_cols.extend((0..costs.cols).filter(|&c| !ws.col_used[c]));
    let rows = costs.rows - fixed;
    let mut data = std::mem::take(&mut ws.reduced);
    data.clear();
    for r in fixed..costs.rows {
        for &c in &free_cols {
            data.push(if forbidden.contains(&(r, c)) {
                f64::INFINITY
            } else {
                costs.get(r, c)
            });
        }
    }
    let reduced = CostMatrix {
        rows,
        cols: free_cols.len(),
        data,
    };
    let sub = solve(&reduced, ws);
    ws.reduced = reduced.data;
    let sub = sub.map(|sub| {
        let mut cols = forced_cols.to_vec();
        cols.extend(sub.cols.iter().map(|&c| free_cols[c]));
        cols
    });
    ws.free_cols = free_cols;
    let cols = sub?;
    let cost = costs.cost_of(&cols);
    cost.is_finite().then_some(Assignment { cols, cost })
}

/// The `k` cheapest assignments in order of increasing cost (Murty 1968):
/// each solution found splits its subproblem into disjoint children, one per
/// row, that exclude it; the cheapest open child is the next solution. Fewer
/// than `k` are returned when fewer finite assignments exist.
pub fn murty(costs: &CostMatrix, k: usize) -> Vec<Assignment> {
    murty_within(costs, k, f64::INFINITY)
}

/// Below this many candidate assignments, [`murty_within`] lists them all.
const ENUMERATION_LIMIT: usize = 256;

/// Every finite assignment, cheapest first, when the product over rows of
/// their finite entries is at most `limit` (None otherwise). Small groups of
/// the LMB update (one to three tracks) take this path.
fn enumerate_small(costs: &CostMatrix, limit: usize) -> Option<Vec<Assignment>> {
    let options: Vec<Vec<usize>> = (0..costs.rows)
        .map(|r| (0..costs.cols).filter(|&c| costs.get(r, c).is_finite()).collect())
        .collect();
    let mut bound = 1usize;
    for o in &options {
        bound = bound.saturating_mul(o.len());
        if bound > limit {
            return None;
        }
    }
    fn rec(
        costs: &CostMatrix,
        options: &[Vec<usize>],
        used: &mut [bool],
        cols: &mut Vec<usize>,
        cost: f64,
        out: &mut Vec<Assignment>,
    ) {
        let row = cols.len();
        if row == options.len() {
            out.push(Assignment {
                cols: cols.clone(),
                cost,
            });
            return;
        }
        for &c in &options[row] {
            if !used[c] {
                used[c] = true;
                cols.push(c);
                rec(costs, options, used, cols, cost + costs.get(row, c), out);
                cols.pop();
                used[c] = false;
            }
        }
    }
    let mut out = Vec::with_capacity(bound);
    rec(
        costs,
        &options,
        &mut vec![false; costs.cols],
        &mut Vec::new(),
        0.0,
        &mut out,
    );
    // Recompute in row order so costs equal `cost_of` bit for bit.
    out.iter_mut().for_each(|a| a.cost = costs.cost_of(&a.cols));
    out.sort_by(|a, b| a.cost.total_cmp(&b.cost));
    Some(out)
}

/// [`murty`], keeping only assignments that cost at most `max_excess` more
/// than the best one. Subproblems beyond that bound are never expanded, which
/// is what makes a relative-weight cut-off cheap.
pub fn murty_within(costs: &CostMatrix, k: usize, max_excess: f64) -> Vec<Assignment> {
    let mut out = Vec::with_capacity(k);
    if k == 0 {
        return out;
    }
    if let Some(all) = enumerate_small(costs, ENUMERATION_LIMIT.max(k)) {
        // Few assignments exist at all: listing them beats the search.
        let limit = all.first().map_or(f64::INFINITY, |a| a.cost + max_excess);
        out.extend(all.into_iter().take(k).take_while(|a| a.cost <= limit));
        return out;
    }
    let mut ws = Workspace::default();
    let Some(first) = solve(costs, &mut ws) else {
        return out;
    };
    let limit = first.cost + max_excess;
    let mut heap = BinaryHeap::new();
    heap.push(Node {
        solution: first,
        fixed: 0,
        forbidden: Vec::new(),
    });
    while let Some(node) = heap.pop() {
        out.push(node.solution.clone());
        if out.len() == k {
            break;
        }
        // Child t: rows before t keep this solution's columns, row t may not
        // use its column, rows after t are free. Forbidden pairs of rows that
        // become forced are moot.
        for t in node.fixed..costs.rows {
            let mut forbidden: Vec<(usize, usize)> = node.forbidden.iter().copied().filter(|&(r, _)| r >= t).collect();
            forbidden.push((t, node.solution.cols[t]));
            if let Some(solution) = solve_constrained(costs, &node.solution.cols[..t], &forbidden, &mut ws)
                && solution.cost <= limit
            {
                heap.push(Node {
                    solution,
                    fixed: t,
                    forbidden,
                });
            }
        }
    }
    out
}

/// A candidate of [`k_best_sums`]: the choice `parent` (an index into the
/// output) with list `movable[pivot]` advanced by one, and its sum.
#[derive(Clone, Copy)]
struct Child {
    cost: f64,
    parent: usize,
    pivot: usize,
}

impl PartialEq for Child {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for Child {}
impl PartialOrd for Child {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Child {
    // Reversed for a min-heap; ties broken by birth, so the order is total.
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .cost
            .total_cmp(&self.cost)
            .then_with(|| (other.parent, other.pivot).cmp(&(self.parent, self.pivot)))
    }
}

/// The `k` smallest sums choosing one entry from each list, cheapest first,
/// as `(sum, index chosen in each list)`. Each list must be sorted ascending
/// and non-empty. This is how the K best joint assignments of independent
/// groups are built from each group's K best: a joint assignment is one
/// assignment per group and its cost is the sum of theirs.
///
/// Best-first search over index vectors, starting from all zeros. A vector
/// is reached only from the one with its last advanced list's index one
/// lower, advancing lists in non-decreasing order (lists at or after the
/// parent's pivot), so each is generated once, and no child is cheaper
/// than its parent. Heap entries name their parent instead of copying its
/// indices: `O(k (L + M log(k M)))` for L lists of which M have two entries
/// or more.
pub fn k_best_sums(lists: &[&[f64]], k: usize) -> Vec<(f64, Vec<usize>)> {
    let mut out: Vec<(f64, Vec<usize>)> = Vec::with_capacity(k);
    if k == 0 || lists.iter().any(|l| l.is_empty()) {
        return out;
    }
    // Only lists with a second entry can ever advance.
    let movable: Vec<usize> = (0..lists.len()).filter(|&g| lists[g].len() > 1).collect();
    // The pivot of each output entry: the first movable list it may advance.
    let mut pivots: Vec<usize> = Vec::with_capacity(k);
    let mut heap = BinaryHeap::new();
    out.push((lists.iter().map(|l| l[0]).sum::<f64>(), vec![0; lists.len()]));
    pivots.push(0);
    loop {
        let id = out.len() - 1;
        if out.len() == k {
            break;
        }
        let (cost, picks) = &out[id];
        for (m, &g) in movable.iter().enumerate().skip(pivots[id]) {
            let next = picks[g] + 1;
            if next < lists[g].len() {
                heap.push(Child {
                    cost: cost - lists[g][next - 1] + lists[g][next],
                    parent: id,
                    pivot: m,
                });
            }
        }
        let Some(child) = heap.pop() else { break };
        let mut picks = out[child.parent].1.clone();
        picks[movable[child.pivot]] += 1;
        // Summed afresh rather than by differences, so no rounding accumulates.
        let cost = picks.iter().zip(lists).map(|(&p, l)| l[p]).sum();
        out.push((cost, picks));
        pivots.push(child.pivot);
    }
    out
}
