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

/// Below this many boxes a linear scan beats building grids.
const LINEAR_LIMIT: usize = 48;

/// An index of boxes, queried by box intersection.
///
/// Boxes are sorted into size classes a factor of four apart, and each class
/// into a uniform grid over its boxes' lower corners (cells of about two
/// boxes, and no smaller than the class's largest box): a query visits, in
/// each class, the cells its box grown by that class's largest box covers,
/// and tests the boxes listed there. So a few wide boxes (birth tracks among
/// confirmed ones) cost only the queries that reach them. Boxes of infinite
/// extent are tested on every query.
#[derive(Debug)]
pub struct BoxIndex {
    boxes: Vec<Aabb>,
    classes: Vec<Grid>,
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
    /// The largest width and height of a box of the class.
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

    fn cell_of(&self, b: &Aabb) -> usize {
        let (cx, cy) = (
            *self.span(b.lo[0], b.lo[0], 0).start(),
            *self.span(b.lo[1], b.lo[1], 1).start(),
        );
        cy * self.dims[0] + cx
    }

    fn new(boxes: &[Aabb], members: &[usize]) -> Self {
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        let mut reach = [0.0_f64; 2];
        for &i in members {
            let b = &boxes[i];
            for a in 0..2 {
                lo[a] = lo[a].min(b.lo[a]);
                hi[a] = hi[a].max(b.lo[a]);
                reach[a] = reach[a].max(b.hi[a] - b.lo[a]);
            }
        }
        let extent = [
            (hi[0] - lo[0]).max(f64::MIN_POSITIVE),
            (hi[1] - lo[1]).max(f64::MIN_POSITIVE),
        ];
        let n = members.len() as f64;
        let cell = (2.0 * extent[0] * extent[1] / n)
            .sqrt()
            .max(extent[0].max(extent[1]) / n)
            .max(reach[0].max(reach[1]));
        let dims = extent.map(|e| ((e / cell).floor() as usize + 1).min(members.len()));
        let mut grid = Grid {
            origin: lo,
            cell,
            dims,
            starts: vec![0; dims[0] * dims[1] + 1],
            items: vec![0; members.len()],
            reach,
        };
        for &i in members {
            let c = grid.cell_of(&boxes[i]);
            grid.starts[c + 1] += 1;
        }
        for c in 0..dims[0] * dims[1] {
            grid.starts[c + 1] += grid.starts[c];
        }
        let mut fill = grid.starts.clone();
        for &i in members {
            let c = grid.cell_of(&boxes[i]);
            grid.items[fill[c]] = i;
            fill[c] += 1;
        }
        grid
    }

    fn query(&self, boxes: &[Aabb], query: &Aabb, out: &mut Vec<usize>) {
        // A box meets the query only if its lower corner lies in
        // [q.lo − reach, q.hi]; a query outside the grid clamps to an edge
        // cell, whose boxes the exact test rejects.
        let xs = self.span(query.lo[0] - self.reach[0], query.hi[0], 0);
        let ys = self.span(query.lo[1] - self.reach[1], query.hi[1], 1);
        for cy in ys {
            let row = cy * self.dims[0];
            let cells = self.starts[row + xs.start()]..self.starts[row + xs.end() + 1];
            out.extend(
                self.items[cells]
                    .iter()
                    .copied()
                    .filter(|&i| boxes[i].intersects(query)),
            );
        }
    }
}

/// Size classes: a factor of four apart, at most this many.
const CLASSES: usize = 24;

impl BoxIndex {
    pub fn new(boxes: Vec<Aabb>) -> Self {
        if boxes.len() <= LINEAR_LIMIT {
            return Self {
                wide: (0..boxes.len()).collect(),
                boxes,
                classes: Vec::new(),
            };
        }
        let size = |b: &Aabb| (b.hi[0] - b.lo[0]).max(b.hi[1] - b.lo[1]);
        let smallest = boxes
            .iter()
            .filter(|b| b.is_finite())
            .map(size)
            .filter(|&s| s > 0.0)
            .fold(f64::INFINITY, f64::min);
        let mut members: Vec<Vec<usize>> = vec![Vec::new(); CLASSES];
        let mut wide = Vec::new();
        for (i, b) in boxes.iter().enumerate() {
            if !b.is_finite() {
                wide.push(i);
                continue;
            }
            let ratio = size(b) / smallest;
            // Points and the smallest boxes in class 0, then one class per factor 4.
            let class = if ratio <= 1.0 {
                0
            } else {
                (ratio.log2() / 2.0).ceil() as usize
            };
            match members.get_mut(class) {
                Some(m) => m.push(i),
                None => wide.push(i),
            }
        }
        let classes = members
            .iter()
            .filter(|m| !m.is_empty())
            .map(|m| Grid::new(&boxes, m))
            .collect();
        Self { boxes, classes, wide }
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
        for class in &self.classes {
            class.query(&self.boxes, query, out);
        }
        out.extend(self.wide.iter().copied().filter(|&i| self.boxes[i].intersects(query)));
        out.sort_unstable();
    }
}
