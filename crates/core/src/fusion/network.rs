//! Centre-less consensus (docs/math.md section 19): every node of a graph
//! fuses its density with its neighbours' for L rounds per scan, matching
//! label spaces in every round. No I/O here.
//!
//! Round l at node i, over itself and its neighbours N_i that are live:
//!
//!   π_i^(l) = GCI-LSM{ (π_j^(l−1), w_ij) : j ∈ {i} ∪ N_i },  π_i^(0) = node i's local posterior,
//!
//! folded in ascending node order (Algorithm 1 with the weights w_ij), so
//! that on a complete graph with uniform weights one round is the star's
//! GCI-LSM at every node. Each round's result is taken into node i's own
//! label space ([`super::consensus::as_local_from`]) before it is sent on, so
//! that the next round matches densities, not labels. For Gaussians that
//! all pair up, L rounds give node i the weighted geometric mean
//! Π_j p_j^{(W^L)_ij}, which tends to the network average as L grows when
//! W is doubly stochastic and the graph connected (Xiao and Boyd).

use serde::{Deserialize, Serialize};

use crate::types::{FusedTrack, Source, Track};

use super::consensus::{ROUND_FRESH, as_local_from};
use super::coverage::{Coverage, SensorPosterior};
use super::methods::{FusionError, FusionParams, gci_gmb, gci_lmb, gci_lsm};

/// How a consensus network's graph is given.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Topology {
    /// Each node with the next, the last with the first.
    Ring,
    /// Every pair.
    Complete,
    /// Each node with the next.
    Line,
    /// An edge between sensors within `comm_range` m of each other.
    Geometric,
}

/// The weights of a round.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ConsensusWeights {
    /// `w_ij = 1 / (1 + max(d_i, d_j))`, `w_ii = 1 − Σ_j w_ij`: symmetric
    /// and doubly stochastic.
    #[default]
    Metropolis,
    /// `1 / (1 + |N_i|)` over itself and each neighbour.
    Uniform,
}

/// The fusion of each round.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ConsensusMethod {
    #[default]
    GciLsm,
    GciGmb,
    GciLmb,
}

/// `[consensus]`: the graph, the rounds and the weights.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConsensusParams {
    /// Rounds L per scan (1 to 100).
    #[serde(default = "one")]
    pub rounds: usize,
    /// Edges `[a, b]` over sensor ids (undirected; cycles allowed).
    #[serde(default)]
    pub edges: Vec<[u32; 2]>,
    /// Or a topology over the sensors in file order.
    #[serde(default)]
    pub topology: Option<Topology>,
    /// `topology = "geometric"`: the range (m) within which sensors talk.
    #[serde(default)]
    pub comm_range: Option<f64>,
    #[serde(default)]
    pub weights: ConsensusWeights,
    /// Whether round L's result becomes the node's prior for the next scan.
    #[serde(default)]
    pub feedback: bool,
    #[serde(default)]
    pub method: ConsensusMethod,
    /// Daemons: how long a node waits for a round's neighbours (ms).
    #[serde(default = "default_round_deadline")]
    pub round_deadline_ms: u64,
    /// `simulate` only: nodes dead over some scans (they send nothing and
    /// report nothing; their neighbours fuse without them).
    #[serde(default)]
    pub down: Vec<Outage>,
}

/// A node dead from scan `from` up to (not including) `until`, or to the
/// end.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Outage {
    pub node: u32,
    pub from: u32,
    #[serde(default)]
    pub until: Option<u32>,
}

impl Outage {
    /// Whether the node is dead at scan `k`.
    pub fn covers(&self, k: u32) -> bool {
        k >= self.from && self.until.is_none_or(|u| k < u)
    }
}

impl Default for ConsensusParams {
    fn default() -> Self {
        Self {
            rounds: one(),
            edges: Vec::new(),
            topology: None,
            comm_range: None,
            weights: ConsensusWeights::default(),
            feedback: false,
            method: ConsensusMethod::default(),
            round_deadline_ms: default_round_deadline(),
            down: Vec::new(),
        }
    }
}

fn one() -> usize {
    1
}
fn default_round_deadline() -> u64 {
    200
}

/// An undirected graph over nodes `0..n`, without self-loops or repeated
/// edges; each node's neighbours in ascending order.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Graph {
    neighbours: Vec<Vec<usize>>,
}

impl Graph {
    /// The graph of `edges` over `n` nodes (an edge out of range, a
    /// self-loop or a repeat is ignored: a checked file has none).
    pub fn from_edges(n: usize, edges: &[(usize, usize)]) -> Self {
        let mut neighbours = vec![Vec::new(); n];
        for &(a, b) in edges {
            if a != b && a < n && b < n {
                neighbours[a].push(b);
                neighbours[b].push(a);
            }
        }
        for list in &mut neighbours {
            list.sort_unstable();
            list.dedup();
        }
        Self { neighbours }
    }

    pub fn ring(n: usize) -> Self {
        let edges: Vec<_> = (0..n).map(|i| (i, (i + 1) % n)).collect();
        Self::from_edges(n, &edges)
    }

    pub fn line(n: usize) -> Self {
        let edges: Vec<_> = (1..n).map(|i| (i - 1, i)).collect();
        Self::from_edges(n, &edges)
    }

    pub fn complete(n: usize) -> Self {
        let edges: Vec<_> = (0..n).flat_map(|a| (a + 1..n).map(move |b| (a, b))).collect();
        Self::from_edges(n, &edges)
    }

    /// An edge between every two points within `range` of each other.
    pub fn geometric(points: &[[f64; 2]], range: f64) -> Self {
        let n = points.len();
        let near = |a: usize, b: usize| (points[a][0] - points[b][0]).hypot(points[a][1] - points[b][1]) <= range;
        let edges: Vec<_> = (0..n)
            .flat_map(|a| (a + 1..n).map(move |b| (a, b)))
            .filter(|&(a, b)| near(a, b))
            .collect();
        Self::from_edges(n, &edges)
    }

    pub fn len(&self) -> usize {
        self.neighbours.len()
    }

    pub fn is_empty(&self) -> bool {
        self.neighbours.is_empty()
    }

    pub fn neighbours(&self, i: usize) -> &[usize] {
        &self.neighbours[i]
    }

    pub fn degree(&self, i: usize) -> usize {
        self.neighbours[i].len()
    }

    /// Every edge once, `(a, b)` with a < b, in order.
    pub fn edges(&self) -> Vec<(usize, usize)> {
        self.neighbours
            .iter()
            .enumerate()
            .flat_map(|(a, list)| list.iter().filter(move |&&b| b > a).map(move |&b| (a, b)))
            .collect()
    }

    /// The connected components of the nodes `live` keeps, each in
    /// ascending order, ordered by their first node.
    pub fn components(&self, live: &[bool]) -> Vec<Vec<usize>> {
        let mut seen = vec![false; self.len()];
        let mut out = Vec::new();
        for start in 0..self.len() {
            if seen[start] || !live[start] {
                continue;
            }
            let (mut part, mut stack) = (Vec::new(), vec![start]);
            seen[start] = true;
            while let Some(i) = stack.pop() {
                part.push(i);
                for &j in &self.neighbours[i] {
                    if live[j] && !seen[j] {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
            part.sort_unstable();
            out.push(part);
        }
        out
    }

    /// Node i's weights over itself and its neighbours that `live` keeps,
    /// in ascending node order, summing to one. Metropolis takes the
    /// whole graph's degrees (what a node knows ahead), so that a missing
    /// neighbour's weight goes to the node itself: the weights of the live
    /// nodes stay symmetric, and every row still sums to one.
    pub fn weights(&self, rule: ConsensusWeights, i: usize, live: &[bool]) -> Vec<(usize, f64)> {
        let heard: Vec<usize> = self.neighbours[i].iter().copied().filter(|&j| live[j]).collect();
        let mut w: Vec<(usize, f64)> = match rule {
            ConsensusWeights::Metropolis => heard
                .iter()
                .map(|&j| (j, 1.0 / (1 + self.degree(i).max(self.degree(j))) as f64))
                .collect(),
            ConsensusWeights::Uniform => heard.iter().map(|&j| (j, 1.0 / (1 + heard.len()) as f64)).collect(),
        };
        let own = 1.0 - w.iter().map(|(_, x)| x).sum::<f64>();
        w.push((i, own));
        w.sort_unstable_by_key(|&(j, _)| j);
        w
    }
}

/// One node's density in a round: its tracks, in its own label space.
pub type Density = Vec<Track>;

/// Node i's round: its density and those of its neighbours that came
/// (`density(j)`, None for one that did not: it is left out and its weight
/// goes to node i), fused with the weights in ascending node order. The
/// fused tracks (their sources name the inputs' tracks) and the result in
/// node i's own label space, for the next round. `sources[j]` names node j,
/// `coverage[j]` where its density could have seen; `fresh` numbers the
/// tracks node i did not hold ([`as_local_from`], born at
/// [`ROUND_FRESH`]). The daemons' consensus nodes and [`round`] both step
/// through it.
#[allow(clippy::too_many_arguments)] // one node's round, passed as it is
pub fn node_round<'a>(
    graph: &Graph,
    params: &ConsensusParams,
    fusion: &FusionParams,
    i: usize,
    density: impl Fn(usize) -> Option<&'a [Track]>,
    sources: &[Source],
    coverage: &[Coverage],
    fresh: &mut u32,
) -> Result<(Vec<FusedTrack>, Density), FusionError> {
    let fuse = match params.method {
        ConsensusMethod::GciLsm => gci_lsm,
        ConsensusMethod::GciGmb => gci_gmb,
        ConsensusMethod::GciLmb => gci_lmb,
    };
    let came: Vec<Option<&[Track]>> = (0..graph.len())
        .map(|j| {
            if j == i || graph.neighbours(i).contains(&j) {
                density(j)
            } else {
                None
            }
        })
        .collect();
    let live: Vec<bool> = came.iter().map(Option::is_some).collect();
    let inputs: Vec<SensorPosterior> = graph
        .weights(params.weights, i, &live)
        .into_iter()
        .filter_map(|(j, w)| Some(SensorPosterior::new(sources[j], w, came[j]?).seeing(coverage[j])))
        .collect();
    let fused = fuse(&inputs, fusion)?;
    let own = as_local_from(&fused, sources[i], fresh, ROUND_FRESH);
    Ok((fused, own))
}

/// One round at every live node: each fuses its own and its live
/// neighbours' densities of the round before ([`node_round`]). A node not
/// live keeps nothing (an empty result).
#[allow(clippy::too_many_arguments)] // one round's whole state, passed as it is
pub fn round(
    graph: &Graph,
    params: &ConsensusParams,
    fusion: &FusionParams,
    densities: &[Density],
    live: &[bool],
    sources: &[Source],
    coverage: &[Coverage],
    fresh: &mut [u32],
) -> Result<Vec<(Vec<FusedTrack>, Density)>, FusionError> {
    (0..graph.len())
        .map(|i| {
            if !live[i] {
                return Ok((Vec::new(), Vec::new()));
            }
            let density = |j: usize| live[j].then(|| densities[j].as_slice());
            node_round(graph, params, fusion, i, density, sources, coverage, &mut fresh[i])
        })
        .collect()
}

/// L rounds at every node from their local posteriors: each node's
/// round-by-round fused tracks (whose sources name the neighbours' tracks
/// of the round before). `coverage` is each node's sensor's, for round 1.
#[allow(clippy::too_many_arguments)] // as `round`, plus the rounds
pub fn rounds(
    graph: &Graph,
    params: &ConsensusParams,
    fusion: &FusionParams,
    local: Vec<Density>,
    live: &[bool],
    sources: &[Source],
    coverage: &[Coverage],
) -> Result<Vec<Vec<Vec<FusedTrack>>>, FusionError> {
    let mut fresh = vec![0; graph.len()];
    let everywhere = vec![Coverage::Everywhere; graph.len()];
    let mut densities = local;
    let mut out = Vec::with_capacity(params.rounds);
    for l in 0..params.rounds {
        let cover = if l == 0 { coverage } else { &everywhere };
        let (fused, next): (Vec<_>, Vec<_>) =
            round(graph, params, fusion, &densities, live, sources, cover, &mut fresh)?
                .into_iter()
                .unzip();
        out.push(fused);
        densities = next;
    }
    Ok(out)
}

/// Why a consensus graph cannot be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum GraphError {
    #[error("consensus.edges: sensor {0} is not one of the sensors")]
    UnknownSensor(u32),
    #[error("consensus: give `edges` or `topology`, not both")]
    Both,
    #[error("consensus: topology = \"geometric\" needs `comm_range` (m, > 0)")]
    NoRange,
    #[error("consensus: topology = \"geometric\" needs every sensor's `position`; sensor {0} has none")]
    NoPosition(u32),
}

impl ConsensusParams {
    /// Every problem of the table as `(key, message)`, over the sensors
    /// `ids` with their positions: what a scenario file and a network file
    /// both check.
    pub fn problems(&self, ids: &[u32], positions: &[Option<[f64; 2]>]) -> Vec<(&'static str, String)> {
        let mut out = Vec::new();
        if !(1..=100).contains(&self.rounds) {
            out.push(("consensus.rounds", format!("expected 1 to 100, found {}", self.rounds)));
        }
        if self.comm_range.is_some_and(|r| !(r.is_finite() && r > 0.0)) {
            out.push(("consensus.comm_range", "expected a range in m, > 0".into()));
        }
        if self.comm_range.is_some() && self.topology != Some(Topology::Geometric) {
            out.push((
                "consensus.comm_range",
                "only topology = \"geometric\" takes a range".into(),
            ));
        }
        if !(1..=3_600_000).contains(&self.round_deadline_ms) {
            out.push(("consensus.round_deadline_ms", "expected 1 to 3 600 000 ms".into()));
        }
        for o in &self.down {
            if !ids.contains(&o.node) {
                out.push((
                    "consensus.down",
                    format!("node {} is not one of the sensors {ids:?}", o.node),
                ));
            }
            if o.until.is_some_and(|u| u <= o.from) {
                out.push((
                    "consensus.down",
                    format!(
                        "node {}: expected until > from, found {}..{:?}",
                        o.node, o.from, o.until
                    ),
                ));
            }
        }
        if let Err(e) = graph_of(self, ids, positions) {
            let key = if self.edges.is_empty() {
                "consensus.topology"
            } else {
                "consensus.edges"
            };
            out.push((key, e.to_string()));
        }
        out
    }
}

/// The graph of `params` over the sensors `ids` (node i is `ids[i]`), with
/// their positions for a geometric graph. Neither edges nor a topology: the
/// complete graph.
pub fn graph_of(params: &ConsensusParams, ids: &[u32], positions: &[Option<[f64; 2]>]) -> Result<Graph, GraphError> {
    let n = ids.len();
    match (params.edges.is_empty(), params.topology) {
        (false, Some(_)) => Err(GraphError::Both),
        (false, None) => {
            let index = |id: u32| ids.iter().position(|&s| s == id).ok_or(GraphError::UnknownSensor(id));
            let edges = params
                .edges
                .iter()
                .map(|&[a, b]| Ok((index(a)?, index(b)?)))
                .collect::<Result<Vec<_>, GraphError>>()?;
            Ok(Graph::from_edges(n, &edges))
        }
        (true, None | Some(Topology::Complete)) => Ok(Graph::complete(n)),
        (true, Some(Topology::Ring)) => Ok(Graph::ring(n)),
        (true, Some(Topology::Line)) => Ok(Graph::line(n)),
        (true, Some(Topology::Geometric)) => {
            let range = params.comm_range.filter(|r| *r > 0.0).ok_or(GraphError::NoRange)?;
            let points = ids
                .iter()
                .zip(positions)
                .map(|(&id, p)| p.ok_or(GraphError::NoPosition(id)))
                .collect::<Result<Vec<_>, _>>()?;
            Ok(Graph::geometric(&points, range))
        }
    }
}

impl Graph {
    /// The graph in a line, over the sensors `ids` (node i is `ids[i]`):
    /// its size, its independent cycles (|E| − |V| + parts), its parts and
    /// every edge.
    pub fn describe(&self, ids: &[u32]) -> String {
        let edges = self.edges();
        let parts = self.components(&vec![true; self.len()]);
        let cycles = (edges.len() + parts.len()).saturating_sub(self.len());
        let listed: Vec<String> = edges.iter().map(|&(a, b)| format!("{}–{}", ids[a], ids[b])).collect();
        let connected = match parts.len() {
            1 => "connected".to_string(),
            n => format!("in {n} parts"),
        };
        format!(
            "{} nodes, {} edges, {cycles} independent cycle(s), {connected}: {}",
            self.len(),
            edges.len(),
            listed.join(" ")
        )
    }
}

impl ConsensusWeights {
    /// The name a file gives it.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Metropolis => "metropolis",
            Self::Uniform => "uniform",
        }
    }
}

impl ConsensusMethod {
    /// The name a file gives it.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::GciLsm => "gci-lsm",
            Self::GciGmb => "gci-gmb",
            Self::GciLmb => "gci-lmb",
        }
    }
}
