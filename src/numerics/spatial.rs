//! A spatial index of axis-aligned boxes in the plane, for the searches that
//! would otherwise test every pair: gating tracks against measurements,
//! candidate pairs of two sensors' tracks, close pairs of the OSPA metrics.
//!
//! Every caller turns its exact test into a box that contains every point
//! (or every partner box) the test could accept, asks the index for the
//! boxes that intersect it, and runs the exact test on those only. So the
//! index changes what is computed, never the result. Results come in
//! ascending index order, the order an all-pairs loop would visit them.

use rstar::primitives::{GeomWithData, Rectangle};
use rstar::{AABB, RTree};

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

/// Below this many boxes a linear scan beats building a tree.
const LINEAR_LIMIT: usize = 48;

type Entry = GeomWithData<Rectangle<[f64; 2]>, usize>;

/// An index of boxes, queried by box intersection.
#[derive(Debug)]
pub struct BoxIndex {
    boxes: Vec<Aabb>,
    tree: Option<RTree<Entry>>,
    /// Boxes the tree cannot hold (infinite extent); always tested.
    unbounded: Vec<usize>,
}

impl BoxIndex {
    pub fn new(boxes: Vec<Aabb>) -> Self {
        if boxes.len() <= LINEAR_LIMIT {
            return Self {
                boxes,
                tree: None,
                unbounded: Vec::new(),
            };
        }
        let (mut entries, mut unbounded) = (Vec::with_capacity(boxes.len()), Vec::new());
        for (i, b) in boxes.iter().enumerate() {
            if b.is_finite() {
                entries.push(GeomWithData::new(Rectangle::from_corners(b.lo, b.hi), i));
            } else {
                unbounded.push(i);
            }
        }
        Self {
            boxes,
            tree: Some(RTree::bulk_load(entries)),
            unbounded,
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
        match &self.tree {
            None => out.extend((0..self.boxes.len()).filter(|&i| self.boxes[i].intersects(query))),
            Some(tree) => {
                if query.lo.iter().chain(&query.hi).any(|v| v.is_nan()) {
                    return;
                }
                // rstar wants finite corners; clamping an infinite query to
                // the largest float keeps its meaning.
                let clamp = |v: f64| v.clamp(f64::MIN, f64::MAX);
                let envelope = AABB::from_corners(query.lo.map(clamp), query.hi.map(clamp));
                out.extend(tree.locate_in_envelope_intersecting(envelope).map(|e| e.data));
                out.extend(
                    self.unbounded
                        .iter()
                        .copied()
                        .filter(|&i| self.boxes[i].intersects(query)),
                );
                out.sort_unstable();
            }
        }
    }
}
