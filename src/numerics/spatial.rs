//! A spatial index of axis-aligned boxes in the plane, for the searches that
//! would otherwise test every pair: gating tracks against measurements,
//! candidate pairs of two sensors' tracks, close pairs of the OSPA metrics.
//!
//! Every caller turns its exact test into a box that contains every point
//! (or every partner box) the test could accept, asks the index for the
//! boxes that intersect it, and runs the exact test on those only. So the
//! index changes what is computed, never the result. Results come in
//! ascending index order, the order an all-pairs loop would visit them.

/// A closed axis-aligned box `[lo, hi]` (a point when `lo == hi`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    pub lo: [f64; 2],
    pub hi: [f64; 2],
}

impl Aabb {
    pub fn point(p: [f64; 2]) -> Self {
        Self { lo: p, hi: p }
    }

    /// The box `centre ± half`.
    pub fn around(centre: [f64; 2], half: [f64; 2]) -> Self {
        Self {
            lo: [centre[0] - half[0], centre[1] - half[1]],
            hi: [centre[0] + half[0], centre[1] + half[1]],
        }
    }

    /// The smallest box holding both.
    pub fn union(&self, other: &Self) -> Self {
        Self {
            lo: [self.lo[0].min(other.lo[0]), self.lo[1].min(other.lo[1])],
            hi: [self.hi[0].max(other.hi[0]), self.hi[1].max(other.hi[1])],
        }
    }

    /// The box grown by a relative margin of its coordinates' magnitude, so
    /// that rounding in the caller's box arithmetic cannot exclude a point
    /// its exact test accepts on the boundary.
    pub fn padded(&self) -> Self {
        let pad = |v: f64, w: f64| 1e-9 * (v.abs() + w) + 1e-12;
        let w = [self.hi[0] - self.lo[0], self.hi[1] - self.lo[1]];
        Self {
            lo: [self.lo[0] - pad(self.lo[0], w[0]), self.lo[1] - pad(self.lo[1], w[1])],
            hi: [self.hi[0] + pad(self.hi[0], w[0]), self.hi[1] + pad(self.hi[1], w[1])],
        }
    }

    pub fn intersects(&self, other: &Self) -> bool {
        self.lo[0] <= other.hi[0] && other.lo[0] <= self.hi[0] && self.lo[1] <= other.hi[1] && other.lo[1] <= self.hi[1]
    }

    fn is_finite(&self) -> bool {
        self.lo.iter().chain(&self.hi).all(|v| v.is_finite())
    }
}

/// Below this many boxes a linear scan beats building a grid.
const LINEAR_LIMIT: usize = 48;

/// An index of boxes, queried by box intersection.
///
/// A uniform grid over the boxes' lower corners, about two boxes per cell:
/// a query visits the cells its box (grown by the widest and tallest
/// indexed box) covers, and tests the boxes listed there. The few boxes much
/// larger than the typical one (a wide birth track, an infinite gate) would
/// grow every query: they are kept aside and tested on every query.
#[derive(Debug)]
pub struct BoxIndex {
    boxes: Vec<Aabb>,
    grid: Option<Grid>,
    /// Boxes tested on every query.
    wide: Vec<usize>,
}

#[derive(Debug)]
struct Grid {
    origin: [f64; 2],
    cell: f64,
    dims: [usize; 2],
    /// Boxes by cell (row-major), as offsets into `items`.
    starts: Vec<usize>,
    items: Vec<usize>,
    /// The largest width and height of a gridded box.
    reach: [f64; 2],
}

impl Grid {
    /// The cell range covering `[lo, hi]` along `axis`, clamped to the grid.
    fn span(&self, lo: f64, hi: f64, axis: usize) -> std::ops::RangeInclusive<usize> {
        let at = |v: f64| {
            ((v - self.origin[axis]) / self.cell)
                .floor()
                .clamp(0.0, (self.dims[axis] - 1) as f64) as usize
        };
        at(lo)..=at(hi)
    }
}

impl BoxIndex {
    pub fn new(boxes: Vec<Aabb>) -> Self {
        if boxes.len() <= LINEAR_LIMIT {
            return Self {
                wide: (0..boxes.len()).collect(),
                boxes,
                grid: None,
            };
        }
        let size = |b: &Aabb| (b.hi[0] - b.lo[0]).max(b.hi[1] - b.lo[1]);
        let mut sizes: Vec<f64> = boxes.iter().filter(|b| b.is_finite()).map(size).collect();
        let typical = if sizes.is_empty() {
            0.0
        } else {
            let mid = sizes.len() / 2;
            *sizes.select_nth_unstable_by(mid, f64::total_cmp).1
        };
        // Larger than four typical boxes: aside. Points (size 0) are all
        // gridded when the typical box is a point.
        let (mut gridded, mut wide) = (Vec::with_capacity(boxes.len()), Vec::new());
        for (i, b) in boxes.iter().enumerate() {
            if b.is_finite() && size(b) <= 4.0 * typical {
                gridded.push(i);
            } else {
                wide.push(i);
            }
        }
        let grid = Self::grid(&boxes, &gridded);
        Self { boxes, grid, wide }
    }

    fn grid(boxes: &[Aabb], gridded: &[usize]) -> Option<Grid> {
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        let mut reach = [0.0_f64; 2];
        for &i in gridded {
            let b = &boxes[i];
            for a in 0..2 {
                lo[a] = lo[a].min(b.lo[a]);
                hi[a] = hi[a].max(b.lo[a]);
                reach[a] = reach[a].max(b.hi[a] - b.lo[a]);
            }
        }
        if gridded.is_empty() {
            return None;
        }
        let extent = [
            (hi[0] - lo[0]).max(f64::MIN_POSITIVE),
            (hi[1] - lo[1]).max(f64::MIN_POSITIVE),
        ];
        // About two boxes per cell over the occupied rectangle, and never
        // more cells than boxes along a line.
        let n = gridded.len() as f64;
        let cell = (2.0 * extent[0] * extent[1] / n)
            .sqrt()
            .max(extent[0].max(extent[1]) / n);
        let dims = extent.map(|e| ((e / cell).floor() as usize + 1).min(gridded.len()));
        let mut grid = Grid {
            origin: lo,
            cell,
            dims,
            starts: vec![0; dims[0] * dims[1] + 1],
            items: vec![0; gridded.len()],
            reach,
        };
        let cell_of = |g: &Grid, b: &Aabb| {
            let (cx, cy) = (
                *g.span(b.lo[0], b.lo[0], 0).start(),
                *g.span(b.lo[1], b.lo[1], 1).start(),
            );
            cy * g.dims[0] + cx
        };
        for &i in gridded {
            let c = cell_of(&grid, &boxes[i]);
            grid.starts[c + 1] += 1;
        }
        for c in 0..dims[0] * dims[1] {
            grid.starts[c + 1] += grid.starts[c];
        }
        let mut fill = grid.starts.clone();
        for &i in gridded {
            let c = cell_of(&grid, &boxes[i]);
            grid.items[fill[c]] = i;
            fill[c] += 1;
        }
        Some(grid)
    }

    pub fn len(&self) -> usize {
        self.boxes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.boxes.is_empty()
    }

    /// Indices of the boxes that intersect `query`, ascending, into `out`
    /// (cleared first).
    pub fn intersecting(&self, query: &Aabb, out: &mut Vec<usize>) {
        out.clear();
        if query.lo.iter().chain(&query.hi).any(|v| v.is_nan()) {
            return;
        }
        if let Some(g) = &self.grid {
            // A gridded box meets the query only if its lower corner lies in
            // [q.lo − reach, q.hi].
            let (xs, ys) = (
                g.span(query.lo[0] - g.reach[0], query.hi[0], 0),
                g.span(query.lo[1] - g.reach[1], query.hi[1], 1),
            );
            // A query wholly outside the occupied rectangle clamps to an
            // edge cell; the exact test below rejects what it holds.
            for cy in ys {
                let row = cy * g.dims[0];
                let cells = g.starts[row + xs.start()]..g.starts[row + xs.end() + 1];
                out.extend(
                    g.items[cells]
                        .iter()
                        .copied()
                        .filter(|&i| self.boxes[i].intersects(query)),
                );
            }
        }
        out.extend(self.wide.iter().copied().filter(|&i| self.boxes[i].intersects(query)));
        out.sort_unstable();
    }
}
