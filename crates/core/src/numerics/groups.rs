//! Connected components of a bipartite graph: the independent groups of an
//! association or matching problem, each of which can be solved on its own.

/// Disjoint-set forest with path halving; a set's root is its smallest member.
pub struct DisjointSets(Vec<usize>);

impl DisjointSets {
    pub fn new(n: usize) -> Self {
        Self((0..n).collect())
    }

    pub fn find(&mut self, mut x: usize) -> usize {
        while self.0[x] != x {
            self.0[x] = self.0[self.0[x]];
            x = self.0[x];
        }
        x
    }

    pub fn union(&mut self, a: usize, b: usize) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            self.0[ra.max(rb)] = ra.min(rb);
        }
    }
}

/// One connected component: left and right vertices, each ascending.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Component {
    pub left: Vec<usize>,
    pub right: Vec<usize>,
}

/// The connected components of the bipartite graph with `n` left and `m`
/// right vertices and the given edges `(left, right)`. Every left vertex is
/// in exactly one component (alone if it has no edge); right vertices with
/// no edge are in none. Components are ordered by their smallest left vertex.
pub fn bipartite_components(n: usize, m: usize, edges: impl IntoIterator<Item = (usize, usize)>) -> Vec<Component> {
    let mut sets = DisjointSets::new(n + m);
    for (a, b) in edges {
        sets.union(a, n + b);
    }
    // Union keeps the smaller index as root, so a component's root is its
    // first left vertex: numbering roots as left vertices are met keeps the
    // components in that order.
    let mut group_of_root = vec![usize::MAX; n + m];
    let mut out: Vec<Component> = Vec::new();
    for i in 0..n {
        let root = sets.find(i);
        if group_of_root[root] == usize::MAX {
            group_of_root[root] = out.len();
            out.push(Component::default());
        }
        out[group_of_root[root]].left.push(i);
    }
    for j in 0..m {
        let g = group_of_root[sets.find(n + j)];
        if g != usize::MAX {
            out[g].right.push(j);
        }
    }
    out
}
