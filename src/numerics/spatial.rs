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

/// Below this many boxes a linear scan beats sorting them.
const LINEAR_LIMIT: usize = 48;

/// An index of boxes, queried by box intersection.
///
/// Boxes are sorted by their left edge; a query scans the boxes whose left
/// edge lies in `[q.lo.x − w, q.hi.x]`, w the widest indexed box, so the
/// scan is a strip of the query's width plus w. The few boxes much wider
/// than the typical one (a wide birth track, an infinite gate) would widen
/// every strip: they are kept aside and tested on every query.
#[derive(Debug)]
pub struct BoxIndex {
    boxes: Vec<Aabb>,
    /// Indices of the narrow boxes, by left edge, and their left edges.
    order: Vec<usize>,
    left: Vec<f64>,
    /// The widest narrow box along x.
    width: f64,
    /// Boxes tested on every query.
    wide: Vec<usize>,
}

impl BoxIndex {
    pub fn new(boxes: Vec<Aabb>) -> Self {
        if boxes.len() <= LINEAR_LIMIT {
            return Self {
                wide: (0..boxes.len()).collect(),
                boxes,
                order: Vec::new(),
                left: Vec::new(),
                width: 0.0,
            };
        }
        let width = |b: &Aabb| b.hi[0] - b.lo[0];
        let mut widths: Vec<f64> = boxes.iter().filter(|b| b.is_finite()).map(width).collect();
        let typical = if widths.is_empty() {
            0.0
        } else {
            let mid = widths.len() / 2;
            *widths.select_nth_unstable_by(mid, f64::total_cmp).1
        };
        // Wider than four typical boxes: aside. Boxes of no width (points)
        // are all narrow when the typical box is a point.
        let limit = 4.0 * typical;
        let (mut order, mut wide) = (Vec::with_capacity(boxes.len()), Vec::new());
        for (i, b) in boxes.iter().enumerate() {
            if b.is_finite() && width(b) <= limit {
                order.push(i);
            } else {
                wide.push(i);
            }
        }
        order.sort_unstable_by(|&a, &b| boxes[a].lo[0].total_cmp(&boxes[b].lo[0]));
        let left = order.iter().map(|&i| boxes[i].lo[0]).collect();
        let width = order.iter().map(|&i| width(&boxes[i])).fold(0.0, f64::max);
        Self {
            boxes,
            order,
            left,
            width,
            wide,
        }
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
        let from = self.left.partition_point(|&x| x < query.lo[0] - self.width);
        let to = self.left.partition_point(|&x| x <= query.hi[0]);
        out.extend(
            self.order[from..to.max(from)]
                .iter()
                .copied()
                .filter(|&i| self.boxes[i].intersects(query)),
        );
        out.extend(self.wide.iter().copied().filter(|&i| self.boxes[i].intersects(query)));
        out.sort_unstable();
    }
}
