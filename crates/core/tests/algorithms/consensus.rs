//! Centre-less consensus (fusion::network): the graph and its weights
//! against their definitions, one round on a complete graph against the
//! star's GCI-LSM, and many rounds against the closed form of the
//! weighted geometric mean of Gaussians.

use labelfuse::filter::Filter;
use labelfuse::fusion::network::{ConsensusParams, ConsensusWeights, Graph, rounds};
use labelfuse::fusion::{Coverage, FusionParams, SensorPosterior, gci_lsm, metropolis_weights};
use labelfuse::numerics::gaussian::Mixture;
use labelfuse::types::{FusedTrack, Label, Source, Track};
use nalgebra::{Matrix4, Vector4};
use rand::RngExt;

use super::common::{random_spd, rng};

/// A random graph on n nodes: each pair an edge with probability p.
fn random_graph(r: &mut impl RngExt, n: usize, p: f64) -> (Graph, Vec<(usize, usize)>) {
    let edges: Vec<(usize, usize)> = (0..n)
        .flat_map(|a| (a + 1..n).map(move |b| (a, b)))
        .filter(|_| r.random::<f64>() < p)
        .collect();
    (Graph::from_edges(n, &edges), edges)
}

/// The full weight matrix of `graph` under `rule` with the nodes `live`.
fn matrix(graph: &Graph, rule: ConsensusWeights, live: &[bool]) -> Vec<Vec<f64>> {
    let n = graph.len();
    let mut w = vec![vec![0.0; n]; n];
    for (i, row) in w.iter_mut().enumerate().filter(|(i, _)| live[*i]) {
        for (j, x) in graph.weights(rule, i, live) {
            row[j] = x;
        }
    }
    w
}

#[test]
fn metropolis_weights_are_symmetric_and_doubly_stochastic_on_random_graphs() {
    let mut r = rng(29);
    for case in 0..200 {
        let n = 1 + case % 12;
        let (graph, edges) = random_graph(&mut r, n, 0.4);
        let live = vec![true; n];
        let w = matrix(&graph, ConsensusWeights::Metropolis, &live);
        // The fusion weights' own Metropolis function, written apart.
        let reference = metropolis_weights(n, &edges);
        for i in 0..n {
            assert!((w[i].iter().sum::<f64>() - 1.0).abs() < 1e-12, "row {i}");
            assert!(
                (w.iter().map(|row| row[i]).sum::<f64>() - 1.0).abs() < 1e-12,
                "column {i}"
            );
            for j in 0..n {
                assert!(w[i][j] >= 0.0);
                assert_eq!(w[i][j], w[j][i], "symmetric at ({i}, {j})");
                assert!((w[i][j] - reference[i][j]).abs() < 1e-15);
                let edge = i != j && graph.neighbours(i).contains(&j);
                assert_eq!(w[i][j] > 0.0, edge || (i == j && w[i][i] > 0.0));
            }
        }
    }
}

/// A neighbour missing from a round: its weight goes to the node itself,
/// every row of the live nodes still sums to one, and the live part stays
/// symmetric (Metropolis over the live neighbours).
#[test]
fn a_missing_neighbours_weight_goes_to_the_node_itself() {
    let mut r = rng(30);
    for _ in 0..100 {
        let n = 8;
        let (graph, _) = random_graph(&mut r, n, 0.5);
        let full = matrix(&graph, ConsensusWeights::Metropolis, &[true; 8]);
        let mut live = [true; 8];
        let dead = r.random_range(0..n);
        live[dead] = false;
        let w = matrix(&graph, ConsensusWeights::Metropolis, &live);
        for i in (0..n).filter(|&i| live[i]) {
            assert!((w[i].iter().sum::<f64>() - 1.0).abs() < 1e-12);
            assert_eq!(w[i][dead], 0.0);
            assert!((w[i][i] - (full[i][i] + full[i][dead])).abs() < 1e-12);
            for j in (0..n).filter(|&j| live[j]) {
                assert_eq!(w[i][j], w[j][i]);
            }
        }
        for rule in [ConsensusWeights::Uniform, ConsensusWeights::Metropolis] {
            let u = matrix(&graph, rule, &live);
            assert!(
                (0..n)
                    .filter(|&i| live[i])
                    .all(|i| (u[i].iter().sum::<f64>() - 1.0).abs() < 1e-12)
            );
        }
    }
}

#[test]
fn the_topologies_are_their_definitions() {
    for n in 1..10 {
        let ring = Graph::ring(n);
        let expected_ring = match n {
            1 => 0,
            2 => 1,
            _ => n,
        };
        assert_eq!(ring.edges().len(), expected_ring, "ring of {n}");
        assert!(n < 3 || (0..n).all(|i| ring.degree(i) == 2));
        assert_eq!(Graph::line(n).edges().len(), n - 1);
        assert_eq!(Graph::complete(n).edges().len(), n * (n - 1) / 2);
    }
    // Geometric: an edge exactly where two points are within range.
    let mut r = rng(31);
    let points: Vec<[f64; 2]> = (0..15)
        .map(|_| [r.random_range(-1000.0..1000.0), r.random_range(-1000.0..1000.0)])
        .collect();
    let g = Graph::geometric(&points, 600.0);
    for a in 0..15 {
        for b in 0..15 {
            let d = (points[a][0] - points[b][0]).hypot(points[a][1] - points[b][1]);
            assert_eq!(g.neighbours(a).contains(&b), a != b && d <= 600.0);
        }
    }
    // A ring with two nodes gone splits in two parts.
    let mut live = [true; 8];
    live[2] = false;
    live[6] = false;
    assert_eq!(Graph::ring(8).components(&live), [vec![0, 1, 7], vec![3, 4, 5]]);
    // A triangle and a separate edge: one independent cycle, two parts.
    let split = Graph::from_edges(5, &[(0, 1), (1, 2), (2, 0), (3, 4)]);
    assert_eq!(
        split.describe(&[1, 2, 3, 4, 5]),
        "5 nodes, 4 edges, 1 independent cycle(s), in 2 parts: 1–2 1–3 2–3 4–5"
    );
}

/// Scenario 2's three local filters, stepped to each scan in turn.
fn scenario2_posteriors() -> Vec<Vec<Vec<Track>>> {
    let scenario = labelfuse::io::config::load_scenario(
        &std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../..")).join("config/scenarios/scenario2.toml"),
    )
    .unwrap();
    let data = labelfuse::eval::simulate_run(&scenario, 0);
    let mut filters: Vec<_> = scenario
        .sensors
        .iter()
        .map(|s| scenario.lmb_filter(s.id).unwrap())
        .collect();
    (0..data.scans)
        .map(|k| {
            filters
                .iter_mut()
                .zip(&data.sensors)
                .map(|(f, (_, reports))| {
                    f.step(k as u32, data.time(k, 1.0), &reports[k].measurements).unwrap();
                    f.posterior().to_vec()
                })
                .collect()
        })
        .collect()
}

fn assert_same_tracks(a: &[FusedTrack], b: &[FusedTrack], what: &str) {
    assert_eq!(a.len(), b.len(), "{what}");
    for (x, y) in a.iter().zip(b) {
        assert!((x.track.existence - y.track.existence).abs() < 1e-9, "{what}");
        let ((mx, px), (my, py)) = (x.track.density.moments(), y.track.density.moments());
        assert!((mx - my).norm() < 1e-9 * (1.0 + my.norm()), "{what}: {mx} {my}");
        assert!((px - py).norm() < 1e-9 * (1.0 + py.norm()), "{what}");
        assert_eq!(x.sources, y.sources, "{what}");
    }
}

/// The first target: a complete graph of scenario 2's three
/// sensors, one round, uniform weights, gives every node exactly the star's
/// GCI-LSM consensus, scan by scan.
#[test]
fn one_round_on_a_complete_graph_is_the_stars_gci_lsm_at_every_node() {
    let params = ConsensusParams {
        rounds: 1,
        weights: ConsensusWeights::Uniform,
        ..ConsensusParams::default()
    };
    let fusion = FusionParams::default();
    let sources: Vec<Source> = (1..=3).map(Source::Sensor).collect();
    let graph = Graph::complete(3);
    let mut compared = 0;
    for (k, local) in scenario2_posteriors().into_iter().enumerate() {
        let star: Vec<SensorPosterior> = local
            .iter()
            .zip(&sources)
            .map(|(t, &s)| SensorPosterior::new(s, 1.0 / 3.0, t))
            .collect();
        let expected = gci_lsm(&star, &fusion).unwrap();
        let got = rounds(
            &graph,
            &params,
            &fusion,
            local.clone(),
            &[true; 3],
            &sources,
            &[Coverage::Everywhere; 3],
        )
        .unwrap();
        for node in &got[0] {
            assert_same_tracks(node, &expected, &format!("scan {k}"));
            compared += node.len();
        }
    }
    assert!(compared > 100, "the scans have tracks: {compared}");
}

/// One target seen by every node as one Gaussian: after L rounds node i
/// holds Π_j p_j^{(W^L)_ij}, in information form Σ_j (W^L)_ij P_j⁻¹ (and
/// the same of P_j⁻¹ m_j), and as L grows every node tends to the network
/// average (1/n) Σ_j of them.
#[test]
fn many_rounds_tend_to_the_network_average_of_the_gaussians() {
    let n = 6;
    let graph = Graph::ring(n);
    let mut r = rng(32);
    let gaussians: Vec<(Vector4<f64>, Matrix4<f64>)> = (0..n)
        .map(|_| {
            let m = Vector4::new(r.random_range(-1.0..1.0), r.random_range(-1.0..1.0), 10.0, -5.0);
            (m, Matrix4::identity() * 2.0 + random_spd::<4>(&mut r, 0.5))
        })
        .collect();
    let local: Vec<Vec<Track>> = gaussians
        .iter()
        .map(|(m, p)| {
            vec![Track {
                label: Label::new(0, 0),
                existence: 0.95,
                density: Mixture::single(*m, *p),
            }]
        })
        .collect();
    let sources: Vec<Source> = (1..=n as u32).map(Source::Sensor).collect();
    let w = matrix(&graph, ConsensusWeights::Metropolis, &vec![true; n]);
    let info = |weights: &[f64]| {
        let (mut y, mut omega) = (Vector4::zeros(), Matrix4::zeros());
        for ((m, p), &x) in gaussians.iter().zip(weights) {
            let inv = p.try_inverse().unwrap();
            omega += inv * x;
            y += inv * m * x;
        }
        let p = omega.try_inverse().unwrap();
        (p * y, p)
    };
    let fusion = FusionParams::default();
    let mut power: Vec<Vec<f64>> = (0..n)
        .map(|i| (0..n).map(|j| f64::from(u8::from(i == j))).collect())
        .collect();
    let max_rounds = 40;
    let params = ConsensusParams {
        rounds: max_rounds,
        ..ConsensusParams::default()
    };
    let all = rounds(
        &graph,
        &params,
        &fusion,
        local,
        &vec![true; n],
        &sources,
        &vec![Coverage::Everywhere; n],
    )
    .unwrap();
    for (l, nodes) in all.iter().enumerate() {
        power = (0..n)
            .map(|i| (0..n).map(|j| (0..n).map(|k| w[i][k] * power[k][j]).sum()).collect())
            .collect();
        for (i, fused) in nodes.iter().enumerate() {
            assert_eq!(fused.len(), 1, "round {}: one track", l + 1);
            let (m, p) = fused[0].track.density.moments();
            let (em, ep) = info(&power[i]);
            assert!((m - em).norm() < 1e-8, "round {}, node {i}: {m} against {em}", l + 1);
            assert!((p - ep).norm() < 1e-8, "round {}, node {i}", l + 1);
        }
    }
    let (am, ap) = info(&vec![1.0 / n as f64; n]);
    for fused in &all[max_rounds - 1] {
        let (m, p) = fused[0].track.density.moments();
        assert!(
            (m - am).norm() < 1e-4 && (p - ap).norm() < 1e-4,
            "round {max_rounds}: {m} against {am}"
        );
    }
}

fn bundled(name: &str) -> labelfuse::eval::Scenario {
    labelfuse::io::config::load_scenario(
        &std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
            .join("config/scenarios")
            .join(name),
    )
    .unwrap()
}

/// End to end through the evaluation: scenario 2 as a complete graph, one
/// round, uniform weights; every node's figures are the star's GCI-LSM's,
/// and `consensus` is every node.
#[test]
fn every_node_of_a_one_round_complete_graph_scores_as_the_star() {
    use labelfuse::eval::{Method, evaluate};
    let mut scenario = bundled("scenario2.toml");
    scenario.consensus = Some(ConsensusParams {
        rounds: 1,
        weights: ConsensusWeights::Uniform,
        ..ConsensusParams::default()
    });
    let eval = evaluate(&scenario, 3, &[Method::GciLsm, Method::Consensus(0)], &|| ()).unwrap();
    let names: Vec<String> = eval.methods.keys().map(|m| m.name().into_owned()).collect();
    assert_eq!(names, ["gci-lsm", "consensus:1", "consensus:2", "consensus:3"]);
    let star = &eval.methods[&Method::GciLsm];
    for id in 1..=3 {
        let node = &eval.methods[&Method::Consensus(id)];
        for (a, b) in node.ospa.iter().zip(&star.ospa) {
            assert!((a - b).abs() < 1e-9, "node {id}: {a} against {b}");
        }
        assert_eq!(node.cardinality, star.cardinality, "node {id}");
        assert!(
            (node.ospa2.unwrap() - star.ospa2.unwrap()).abs() < 1e-9,
            "node {id}: the same labels"
        );
    }
    assert_eq!(eval.disagreement.len(), 1);
    assert!(eval.disagreement[0] < 1e-6, "the nodes agree: {:?}", eval.disagreement);
}

/// The bundled ring: three rounds, the disagreement falling round by
/// round, each node scored; a scenario without `[consensus]` is refused
/// with a reason.
#[test]
fn on_the_ring_the_nodes_disagree_less_with_every_round() {
    use labelfuse::eval::{EvalError, Method, evaluate};
    let ring = bundled("ring8.toml");
    let eval = evaluate(&ring, 2, &[Method::Consensus(0)], &|| ()).unwrap();
    assert_eq!(eval.methods.len(), 8);
    let d = &eval.disagreement;
    assert_eq!(d.len(), 3);
    assert!(d[0] > d[1] && d[1] > d[2] && d[2] > 0.0, "{d:?}");
    let err = evaluate(&bundled("scenario2.toml"), 1, &[Method::Consensus(0)], &|| ()).unwrap_err();
    assert!(matches!(err, EvalError::Consensus(_)), "{err}");
    assert!(err.to_string().contains("[consensus]"), "{err}");
}

/// A bad `[consensus]` table: every problem named by its key.
#[test]
fn a_bad_consensus_table_is_refused_key_by_key() {
    let base = std::fs::read_to_string(
        std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../..")).join("config/scenarios/scenario2.toml"),
    )
    .unwrap();
    let cases = [
        ("rounds = 0", "consensus.rounds"),
        ("edges = [[1, 9]]", "consensus.edges"),
        ("topology = \"geometric\"", "consensus.topology"),
        ("topology = \"ring\"\nedges = [[1, 2]]", "consensus.edges"),
        ("topology = \"ring\"\ncomm_range = 5.0", "consensus.comm_range"),
        ("round_deadline_ms = 0", "consensus.round_deadline_ms"),
        ("down = [{ node = 9, from = 1 }]", "consensus.down"),
        ("down = [{ node = 3, from = 5, until = 5 }]", "consensus.down"),
    ];
    for (table, key) in cases {
        let text = format!("{base}\n[consensus]\n{table}\n");
        let err = labelfuse::io::config::parse_scenario(&text, std::path::Path::new("s.toml")).unwrap_err();
        assert!(err.to_string().contains(key), "{table}: {err}");
    }
    let ok = format!("{base}\n[consensus]\nedges = [[1, 2], [2, 3], [3, 1]]\nrounds = 2\n");
    let s = labelfuse::io::config::parse_scenario(&ok, std::path::Path::new("s.toml")).unwrap();
    assert_eq!(s.consensus.unwrap().rounds, 2);
}

/// Node `id`'s estimated positions of run 0, scan by scan, sorted.
fn positions(scenario: &labelfuse::eval::Scenario, id: u32) -> Vec<Vec<[f64; 2]>> {
    use labelfuse::eval::{Method, run_methods, simulate_run};
    let data = simulate_run(scenario, 0);
    let out = run_methods(scenario, &data, &[Method::Consensus(id)], 0, false).unwrap();
    out.methods[&Method::Consensus(id)]
        .iter()
        .map(|scan| {
            let mut p: Vec<[f64; 2]> = scan.iter().map(|e| [e.state[0], e.state[1]]).collect();
            p.sort_by(|a, b| a.partial_cmp(b).unwrap());
            p
        })
        .collect()
}

fn assert_close(a: &[[f64; 2]], b: &[[f64; 2]], what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: {a:?} against {b:?}");
    for (p, q) in a.iter().zip(b) {
        assert!(
            (p[0] - q[0]).abs() < 1e-9 && (p[1] - q[1]).abs() < 1e-9,
            "{what}: {p:?} against {q:?}"
        );
    }
}

/// A node down (`consensus.down`) reports nothing while it is, and the
/// ring fuses around it: over those scans each other node's estimates are
/// those of the ring cut open there (the line 4–5–6–7–8–1–2, its Metropolis
/// weights the ring's with the dead neighbour's weight at home); before
/// and once it is back, the whole ring's.
#[test]
fn a_node_down_is_fused_around_as_the_ring_cut_open_there() {
    use labelfuse::fusion::network::Outage;
    let ring = bundled("ring8.toml");
    let with = |down: Vec<Outage>, edges: Vec<[u32; 2]>| {
        let mut s = ring.clone();
        let c = s.consensus.as_mut().unwrap();
        c.down = down;
        if !edges.is_empty() {
            (c.topology, c.edges) = (None, edges);
        }
        s
    };
    let outage = Outage {
        node: 3,
        from: 15,
        until: Some(25),
    };
    let hurt = with(vec![outage], Vec::new());
    let line = with(Vec::new(), vec![[4, 5], [5, 6], [6, 7], [7, 8], [8, 1], [1, 2]]);
    let dead = positions(&hurt, 3);
    assert!(
        dead[15..25].iter().all(Vec::is_empty),
        "node 3 reports nothing while down"
    );
    assert!(!dead[14].is_empty() && !dead[25].is_empty());
    for id in [1, 2, 4, 8] {
        let (h, l, whole) = (positions(&hurt, id), positions(&line, id), positions(&ring, id));
        for k in 0..ring.scans as usize {
            let want = if outage.covers(k as u32) { &l[k] } else { &whole[k] };
            assert_close(&h[k], want, &format!("node {id}, scan {k}"));
        }
    }
}

/// Labels through the rounds and back into a filter: a fused track that
/// holds the node's own track keeps that label; one it did not hold is
/// numbered at `ROUND_FRESH` in a round and at `FED_BACK` fed back; and a
/// round's label, which the next scan's rounds hand out again, is never
/// fed back (it would appear twice in the filter's next rounds).
#[test]
fn a_rounds_labels_stay_in_its_scan() {
    use labelfuse::fusion::consensus::{FED_BACK, ROUND_FRESH, as_local, as_local_from};
    let me = Source::Sensor(2);
    let track = |label: Label| Track {
        label,
        existence: 0.9,
        density: Mixture::single(Vector4::zeros(), Matrix4::identity()),
    };
    let fused = |own: Option<Label>| FusedTrack {
        track: track(Label::new(7, 7)),
        sources: own
            .map(|l| (me, l))
            .into_iter()
            .chain([(Source::Sensor(1), Label::new(3, 0))])
            .collect(),
    };
    let tracks = [
        fused(Some(Label::new(4, 1))),
        fused(None),
        fused(Some(Label::new(ROUND_FRESH, 0))),
    ];
    let labels = |v: Vec<Track>| v.into_iter().map(|t| t.label).collect::<Vec<_>>();
    let mut fresh = 5;
    assert_eq!(
        labels(as_local_from(&tracks, me, &mut fresh, ROUND_FRESH)),
        [Label::new(4, 1), Label::new(ROUND_FRESH, 5), Label::new(ROUND_FRESH, 0)]
    );
    let mut fresh = 0;
    assert_eq!(
        labels(as_local(&tracks, me, &mut fresh)),
        [Label::new(4, 1), Label::new(FED_BACK, 0), Label::new(FED_BACK, 1)]
    );
    assert_eq!(fresh, 2);
}

/// Row `i` of `W^L`.
fn power_row(w: &[Vec<f64>], i: usize, rounds: usize) -> Vec<f64> {
    let n = w.len();
    let mut row: Vec<f64> = (0..n).map(|j| f64::from(u8::from(j == i))).collect();
    for _ in 0..rounds {
        row = (0..n).map(|j| (0..n).map(|k| row[k] * w[k][j]).sum()).collect();
    }
    row
}

/// docs/math.md's "What L rounds can reach" on the ring of eight: the
/// spread ratio `√(S Σ_j (W^L)_ij²)` from the Metropolis matrix against
/// the three-step walk's shares 1, 3, 6, 7, 6, 3, 1 over 27 (L = 3), and
/// the ratio of a dead node's neighbour, the end of a line of seven, from
/// that walk's shares (a step off the end stays home): √(267 / 141).
#[test]
fn what_three_rounds_on_the_ring_of_eight_can_reach() {
    let ring = Graph::ring(8);
    let w = matrix(&ring, ConsensusWeights::Metropolis, &[true; 8]);
    let spread = |row: &[f64]| row.iter().map(|x| x * x).sum::<f64>();
    let whole = spread(&power_row(&w, 0, 3));
    let shares = [1.0, 3.0, 6.0, 7.0, 6.0, 3.0, 1.0];
    let closed = shares.iter().map(|s| (s / 27.0) * (s / 27.0)).sum::<f64>();
    assert!((whole - closed).abs() < 1e-12, "{whole} against {closed}");
    assert!(((8.0 * whole).sqrt() - 1.2439).abs() < 1e-4);
    // Node 2 dead (index 2): node 1's neighbour 2 gone, its weight home.
    let mut live = [true; 8];
    live[2] = false;
    let cut = matrix(&ring, ConsensusWeights::Metropolis, &live);
    // Walks of three steps from the end of the line 1, 0, 7, 6, …: each
    // 1/3 to a side or home, a step off the end home; of the 27, those
    // ending 0, 1, 2, 3 steps in: 13, 9, 4, 1.
    let line = [13.0 / 27.0, 9.0 / 27.0, 4.0 / 27.0, 1.0 / 27.0];
    let end = power_row(&cut, 1, 3);
    let order = [1, 0, 7, 6];
    for (k, &node) in order.iter().enumerate() {
        assert!(
            (end[node] - line[k]).abs() < 1e-12,
            "{k} in: {} against {}",
            end[node],
            line[k]
        );
    }
    let ratio = (spread(&end) / whole).sqrt();
    assert!((ratio - 1.3761).abs() < 1e-4, "{ratio}");
}
