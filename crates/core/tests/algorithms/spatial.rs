//! The spatial index against a linear scan over every box.

use crate::common;

use common::rng;
use labelfuse::numerics::spatial::{Aabb, BoxIndex};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;

fn random_box(r: &mut ChaCha8Rng, extent: f64, size: f64) -> Aabb {
    let centre = [r.random_range(-extent..extent), r.random_range(-extent..extent)];
    // A quarter are points, as measurements are.
    if r.random_range(0..4) == 0 {
        return Aabb::point(centre);
    }
    Aabb::around(centre, [r.random_range(0.0..size), r.random_range(0.0..size)])
}

fn linear(boxes: &[Aabb], q: &Aabb) -> Vec<usize> {
    (0..boxes.len()).filter(|&i| boxes[i].intersects(q)).collect()
}

#[test]
fn intersecting_equals_a_linear_scan() {
    let mut r = rng(5);
    // Sizes on both sides of the linear-scan limit.
    for n in [0, 1, 10, 48, 49, 200, 3000] {
        let mut boxes: Vec<Aabb> = (0..n).map(|_| random_box(&mut r, 1000.0, 30.0)).collect();
        if n > 100 {
            // Boxes of infinite extent are kept beside the tree, not lost.
            boxes[7] = Aabb::around([0.0, 0.0], [f64::INFINITY, 1.0]);
        }
        let index = BoxIndex::new(boxes.clone());
        assert_eq!(index.len(), n);
        let mut out = Vec::new();
        for _ in 0..300 {
            let q = random_box(&mut r, 1100.0, 200.0);
            index.intersecting(&q, &mut out);
            assert_eq!(out, linear(&boxes, &q), "n = {n}, query {q:?}");
        }
        // A query that covers everything, and an infinite one.
        for q in [
            Aabb::around([0.0, 0.0], [5000.0, 5000.0]),
            Aabb::around([0.0, 0.0], [f64::INFINITY, f64::INFINITY]),
        ] {
            index.intersecting(&q, &mut out);
            assert_eq!(out, (0..n).collect::<Vec<_>>());
        }
    }
}

#[test]
fn touching_boxes_intersect_and_padding_only_grows() {
    let a = Aabb::around([0.0, 0.0], [1.0, 1.0]);
    let b = Aabb::around([2.0, 0.0], [1.0, 1.0]);
    assert!(a.intersects(&b) && b.intersects(&a));
    let c = Aabb::point([1.0 + 1e-6, 0.0]);
    assert!(!a.intersects(&c));
    let p = a.padded();
    assert!(p.lo[0] < a.lo[0] && p.hi[1] > a.hi[1]);
    assert!(p.hi[0] - a.hi[0] < 1e-8);
}
