//! Network files: fusion weights from the graph, and the checks.

use std::path::Path;

use approx::assert_relative_eq;
use labelfuse::types::Source;
use labelfuse_daemon::network::Network;

fn bundled(name: &str) -> Network {
    Network::load(&labelfuse_testkit::bundled("config/networks").join(name)).unwrap()
}

/// The chain `top ← {sensor 3, left}`, `left ← {sensor 1, sensor 2}`:
/// degrees s3 = 1, left = 3, top = 2, so Metropolis gives top the row
/// w(top, s3) = 1/(1 + 2) and w(top, left) = 1/(1 + 3); renormalised over
/// its inputs (a fusion node has no posterior of its own): 4/7 and 3/7.
#[test]
fn metropolis_weights_of_the_chain() {
    let net = bundled("scenario2-chain.toml");
    let w = net.input_weights("top");
    assert_eq!(w.len(), 2);
    assert_relative_eq!(w[0], 4.0 / 7.0, max_relative = 1e-12);
    assert_relative_eq!(w[1], 3.0 / 7.0, max_relative = 1e-12);
    assert_eq!(net.input_weights("left"), vec![0.5, 0.5]);
    assert_eq!(net.fusion_source("left"), Some(Source::Fusion(0)));
    assert_eq!(net.listeners_of_fusion("left"), 1);
    assert_eq!(net.listeners_of_sensor(3), 1);
}

#[test]
fn every_bundled_network_loads() {
    let dir = labelfuse_testkit::bundled("config/networks");
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".toml"))
        .collect();
    names.sort();
    assert!(names.len() >= 10, "{names:?}");
    for name in &names {
        let net = bundled(name);
        assert!(net.scans() > 0, "{name}");
        for f in &net.config.fusion {
            let w = net.input_weights(&f.id);
            assert_relative_eq!(w.iter().sum::<f64>(), 1.0, max_relative = 1e-12);
        }
    }
}

/// A cycle of fusion inputs would make each node wait for the other.
#[test]
fn cycles_are_refused() {
    let base = std::fs::read_to_string(labelfuse_testkit::bundled("config/networks/scenario2-chain.toml")).unwrap();
    let text = base.replace(
        "id = \"left\"\nsensors = [1, 2]",
        "id = \"left\"\nsensors = [1, 2]\nfusion_inputs = [\"top\"]",
    );
    assert_ne!(text, base);
    let file = labelfuse_testkit::bundled("config/networks/cycle-test.toml");
    let err = Network::from_toml(&text, &file).unwrap_err();
    let problems = err.problems();
    assert!(
        problems
            .iter()
            .any(|p| p.path == "fusion" && p.message.contains("cycle")),
        "{problems:?}"
    );
}

/// A network is refused up front, with the key named, when a sensor's
/// recording is missing, malformed, has no rows for it or is too short;
/// and a node or launch may not run more scans than the network has.
#[test]
fn recordings_and_scans_are_checked_before_anything_runs() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = labelfuse_testkit::bundled("config/scenarios/scenario2.toml");
    let load = |measurements: &str| {
        let text = format!(
            "name = \"n\"\nscenario = \"{}\"\n[[sensors]]\nid = 1\nmeasurements = \"{measurements}\"\n\
             [[fusion]]\nid = \"c\"\nsensors = [1]\n",
            scenario.display()
        );
        let file = dir.path().join("net.toml");
        std::fs::write(&file, text).unwrap();
        Network::load(&file).map_err(|e| e.problems())
    };
    let refused = |measurements: &str, needle: &str| {
        let problems = load(measurements).expect_err(measurements);
        assert_eq!(problems.len(), 1, "{problems:?}");
        assert_eq!(problems[0].path, "sensors[0].measurements");
        assert!(problems[0].message.contains(needle), "{problems:?}");
    };
    refused("missing.csv", "cannot open");
    let header = "scan,sensor,kind,id,x,y,vx,vy\n";
    std::fs::write(dir.path().join("bad.csv"), format!("{header}0,1,radar,,1,2,,\n")).unwrap();
    refused("bad.csv", "unknown kind `radar`");
    std::fs::write(
        dir.path().join("other.csv"),
        format!("{header}64,2,measurement,,1,2,,\n"),
    )
    .unwrap();
    refused("other.csv", "no rows for sensor 1");
    std::fs::write(
        dir.path().join("short.csv"),
        format!("{header}9,1,measurement,,1,2,,\n"),
    )
    .unwrap();
    refused("short.csv", "10 scans, fewer than the network's 65");
    std::fs::write(dir.path().join("ok.csv"), format!("{header}64,1,measurement,,1,2,,\n")).unwrap();
    let net = load("ok.csv").unwrap();
    assert_eq!(net.scans_to_run(None).unwrap(), 65);
    assert_eq!(net.scans_to_run(Some(10)).unwrap(), 10);
    for bad in [0, 66, 2000] {
        let problems = net.scans_to_run(Some(bad)).unwrap_err().problems();
        assert_eq!(problems[0].path, "--scans", "{problems:?}");
    }
}

/// A scenario with `fusion.feedback` is refused for a network, naming it:
/// its sensor nodes would run without the fused posterior, silently unlike
/// the in-process run.
#[test]
fn feedback_is_refused_for_a_network() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(labelfuse_testkit::bundled("config/scenarios/scenario2.toml")).unwrap();
    let fed_back = text.replace("feedback = false", "feedback = true");
    assert_ne!(fed_back, text);
    let scenario = dir.path().join("s.toml");
    std::fs::write(&scenario, fed_back).unwrap();
    let file = dir.path().join("net.toml");
    std::fs::write(
        &file,
        format!(
            "name = \"n\"\nscenario = \"{}\"\n[[sensors]]\nid = 1\n[[fusion]]\nid = \"c\"\nsensors = [1]\n",
            scenario.display()
        ),
    )
    .unwrap();
    let problems = Network::load(&file).unwrap_err().problems();
    assert!(
        problems
            .iter()
            .any(|p| p.path == "scenario" && p.message.contains("fusion.feedback")),
        "{problems:?}"
    );
}

/// `auth_key_file` must hold exactly 32 bytes readable by its owner alone.
#[test]
fn the_key_file_is_checked() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let scenario = labelfuse_testkit::bundled("config/scenarios/scenario2.toml");
    let file = dir.path().join("net.toml");
    std::fs::write(
        &file,
        format!(
            "name = \"n\"\nscenario = \"{}\"\nauth_key_file = \"key\"\n[[sensors]]\nid = 1\n[[fusion]]\nid = \"c\"\nsensors = [1]\n",
            scenario.display()
        ),
    )
    .unwrap();
    let key = dir.path().join("key");
    let write = |bytes: &[u8], mode: u32| {
        std::fs::write(&key, bytes).unwrap();
        std::fs::set_permissions(&key, std::fs::Permissions::from_mode(mode)).unwrap();
    };
    let refused = |needle: &str| {
        let problems = Network::load(&file).unwrap_err().problems();
        assert_eq!(problems[0].path, "auth_key_file", "{problems:?}");
        assert!(problems[0].message.contains(needle), "{problems:?}");
    };
    write(&[1; 32], 0o644);
    refused("mode 644 lets others read the key");
    write(&[1; 31], 0o600);
    refused("expected a 32-byte key, found 31 bytes");
    write(&[1; 32], 0o600);
    assert_eq!(Network::load(&file).unwrap().auth_key, Some([1; 32]));
    std::fs::remove_file(&key).unwrap();
    refused("No such file");
}

/// A network file with hosts, from its `[[hosts]]` and node lines (the
/// scenario-2 scenario, given by its absolute path).
fn split(dir: &Path, top: &str, body: &str) -> Result<Network, Vec<labelfuse::io::config::Problem>> {
    let scenario = labelfuse_testkit::bundled("config/scenarios/scenario2.toml");
    let file = dir.join("net.toml");
    std::fs::write(
        &file,
        format!("name = \"n\"\nscenario = \"{}\"\n{top}\n{body}", scenario.display()),
    )
    .unwrap();
    Network::load(&file).map_err(|e| e.problems())
}

const TWO_HOSTS: &str = "[[hosts]]\nname = \"A\"\nlisten = [\"tcp/10.0.0.1:7447\"]\n\
                         [[hosts]]\nname = \"B\"\nconnect = [\"tcp/10.0.0.1:7447\"]\n";

/// `(service, "from->to,…", to a fusion node)` of every crossing, those
/// that carry tracks apart from those that carry statistics.
type Crossings = Vec<(String, String, bool)>;

fn crossings_of(net: &Network) -> (Crossings, Crossings) {
    use labelfuse_daemon::network::hosts::Carries;
    let (tracks, stats): (Vec<_>, Vec<_>) = net.crossings().into_iter().partition(|c| c.carries == Carries::Tracks);
    let row = |c: labelfuse_daemon::network::hosts::Crossing| {
        let to: Vec<String> = c.to.into_iter().collect();
        (c.service, format!("{}->{}", c.from, to.join(",")), c.to_fusion)
    };
    (
        tracks.into_iter().map(row).collect(),
        stats.into_iter().map(row).collect(),
    )
}

fn owned(v: &[(&str, &str, bool)]) -> Crossings {
    v.iter().map(|(a, b, c)| (a.to_string(), b.to_string(), *c)).collect()
}

/// What crosses hosts follows the graph: a sensor's posterior to the host of
/// a fusion node that fuses it, a consensus to the host of a fusion node
/// that takes it, and (unpaced) to the hosts of the sensors that follow its
/// progress, flagged as such; every node's statistics to the linked hosts;
/// nothing within a host. Each publisher waits for its local readers and
/// one bridge for all its remote ones.
#[test]
fn only_what_crosses_a_host_boundary_goes_over_the_bridge() {
    let net = bundled("scenario2-hosts.toml");
    let (data, stats) = crossings_of(&net);
    assert_eq!(
        data,
        owned(&[
            ("labelfuse/scenario2-hosts/sensor/1/posterior", "mast->cabinet", true),
            ("labelfuse/scenario2-hosts/sensor/2/posterior", "mast->cabinet", true),
        ])
    );
    assert_eq!(
        stats,
        owned(&[
            ("labelfuse/scenario2-hosts/fusion/center/stats", "cabinet->mast", false),
            ("labelfuse/scenario2-hosts/sensor/1/stats", "mast->cabinet", false),
            ("labelfuse/scenario2-hosts/sensor/2/stats", "mast->cabinet", false),
            ("labelfuse/scenario2-hosts/sensor/3/stats", "cabinet->mast", false),
        ])
    );
    assert_eq!(
        (net.listeners_of_sensor(1), net.listeners_of_sensor(3)),
        (1, 1),
        "the bridge, and the local fusion node"
    );

    // The chain split: left (sensors 1, 2) on A, top (sensor 3 and left) on B,
    // unpaced, with sensor 1 read by both fusion nodes.
    let dir = tempfile::tempdir().unwrap();
    let body = "[[sensors]]\nid = 1\nhost = \"A\"\n[[sensors]]\nid = 2\nhost = \"A\"\n[[sensors]]\nid = 3\nhost = \"B\"\n\
                [[fusion]]\nid = \"left\"\nsensors = [1, 2]\nhost = \"A\"\n\
                [[fusion]]\nid = \"top\"\nsensors = [1, 3]\nfusion_inputs = [\"left\"]\nhost = \"B\"\n";
    let net = split(dir.path(), &format!("scan_period_ms = 0\n{TWO_HOSTS}"), body).unwrap();
    assert_eq!(
        crossings_of(&net).0,
        owned(&[
            ("labelfuse/n/fusion/left/consensus", "A->B", true),
            ("labelfuse/n/fusion/top/consensus", "B->A", false),
            ("labelfuse/n/sensor/1/posterior", "A->B", true),
        ])
    );
    // Sensor 1: `left` here and the bridge for `top`. `left`: sensors 1 and
    // 2 following its progress, and the bridge for `top`; `top`: sensor 3
    // here, and the bridge for sensors 1 and 2, which follow it too.
    assert_eq!(net.listeners_of_sensor(1), 2);
    assert_eq!(net.listeners_of_sensor(3), 1);
    assert_eq!(net.listeners_of_fusion("left"), 3);
    assert_eq!(net.listeners_of_fusion("top"), 2);
    assert_eq!(
        net.fusion_on(Some("B")).map(|f| f.id.as_str()).collect::<Vec<_>>(),
        ["top"]
    );
    assert_eq!(net.fusion_on(None).count(), 2);

    // The chain with `top` fusing sensor 3 only: sensors 1 and 2 still
    // follow `top`'s progress (downstream of `left`), so its consensus
    // crosses back to A though `top` fuses nothing of A's directly.
    let body = body.replace("sensors = [1, 3]", "sensors = [3]");
    let net = split(dir.path(), &format!("scan_period_ms = 0\n{TWO_HOSTS}"), &body).unwrap();
    let ids = |s: u32| -> Vec<&str> {
        net.config
            .downstream_of_sensor(s)
            .iter()
            .map(|f| f.id.as_str())
            .collect()
    };
    assert_eq!(
        (ids(1), ids(2), ids(3)),
        (vec!["left", "top"], vec!["left", "top"], vec!["top"])
    );
    assert_eq!(
        crossings_of(&net).0,
        owned(&[
            ("labelfuse/n/fusion/left/consensus", "A->B", true),
            ("labelfuse/n/fusion/top/consensus", "B->A", false),
        ])
    );
    assert_eq!(
        (net.listeners_of_fusion("left"), net.listeners_of_fusion("top")),
        (3, 2)
    );
    // Paced, nobody follows progress: only what a fusion node reads crosses,
    // and only fusion nodes are waited for.
    let net = split(dir.path(), &format!("scan_period_ms = 100\n{TWO_HOSTS}"), &body).unwrap();
    assert_eq!(
        crossings_of(&net).0,
        owned(&[("labelfuse/n/fusion/left/consensus", "A->B", true)])
    );
    assert_eq!(
        (net.listeners_of_fusion("left"), net.listeners_of_fusion("top")),
        (1, 0)
    );
}

/// Every placement mistake is named with its key: a node without a host
/// once there are hosts, a host key without `[[hosts]]`, an unknown or
/// duplicate host, an endpoint that is not `tcp/<address>:<port>`, and a
/// crossing between two hosts neither of which connects to the other.
#[test]
fn placements_are_checked() {
    let dir = tempfile::tempdir().unwrap();
    let nodes = |h1: &str, h3: &str| {
        format!(
            "[[sensors]]\nid = 1\n{h1}\n[[sensors]]\nid = 3\nhost = \"B\"\n[[fusion]]\nid = \"c\"\nsensors = [1, 3]\n{h3}\n"
        )
    };
    let refused = |top: &str, body: &str, path: &str, needle: &str| {
        let problems = split(dir.path(), top, body)
            .err()
            .unwrap_or_else(|| panic!("accepted: {top}\n{body}"));
        assert!(
            problems.iter().any(|p| p.path == path && p.message.contains(needle)),
            "{path}: {needle}\n{problems:?}"
        );
    };
    let ok = nodes("host = \"A\"", "host = \"B\"");
    assert!(split(dir.path(), TWO_HOSTS, &ok).is_ok());
    refused(
        TWO_HOSTS,
        &nodes("", "host = \"B\""),
        "sensors[0].host",
        "sensor 1 names no host",
    );
    refused(
        TWO_HOSTS,
        &nodes("host = \"C\"", "host = \"B\""),
        "sensors[0].host",
        "unknown host \"C\"",
    );
    refused(
        "",
        &nodes("host = \"A\"", "host = \"B\""),
        "sensors[0].host",
        "the network has no [[hosts]]",
    );
    let twice = format!("{TWO_HOSTS}[[hosts]]\nname = \"A\"\n");
    refused(&twice, &ok, "hosts[2].name", "duplicate host \"A\"");
    let bad = TWO_HOSTS.replace("tcp/10.0.0.1:7447\"]\n[[hosts]]", "udp/10.0.0.1:7447\"]\n[[hosts]]");
    refused(
        &bad,
        &ok,
        "hosts[0].listen[0]",
        "expected a Zenoh endpoint tcp/<address>:<port>, quic/<address>:<port> or tls/<address>:<port>",
    );
    let apart = "[[hosts]]\nname = \"A\"\nlisten = [\"tcp/10.0.0.1:7447\"]\n[[hosts]]\nname = \"B\"\nlisten = [\"tcp/10.0.0.2:7447\"]\n";
    refused(
        apart,
        &ok,
        "hosts",
        "crosses between hosts \"A\" and \"B\", but neither connects to an endpoint the other listens on",
    );
    // On one host, nothing needs a link.
    assert!(split(dir.path(), apart, &nodes("host = \"B\"", "host = \"B\"")).is_ok());
}

/// A bundled file's text.
fn read(path: &str) -> String {
    std::fs::read_to_string(labelfuse_testkit::bundled(path)).unwrap()
}

#[test]
fn every_problem_of_a_network_file_is_reported_at_once() {
    let dir = labelfuse_testkit::bundled("config/networks");
    let text = read("config/networks/scenario2.toml")
        .replacen("deadline_ms =", "dedline_ms =", 1)
        .replacen("scan_window = 256", "scan_window = \"wide\"", 1)
        .replacen("id = \"center\"", "id = \"a b\"", 1);
    let e = Network::from_toml(&text, &dir.join("edited.toml")).unwrap_err();
    let found: Vec<String> = e.problems().iter().map(|p| p.to_string()).collect();
    for key in [
        "dedline_ms: unknown field",
        "scan_window: invalid type",
        "fusion[0].id: expected 1-32 letters",
    ] {
        assert!(found.iter().any(|p| p.starts_with(key)), "no `{key}` in {found:#?}");
    }
    // A scenario file where a network is expected is named as such.
    let e = Network::from_toml(&read("config/scenarios/scenario2.toml"), &dir.join("s.toml")).unwrap_err();
    assert!(e.problems()[0].message.contains("this is a scenario file"));
}

/// A consensus network: its graph over the sensor nodes, no fusion node
/// needed, each node's neighbours subscribing to its posterior; and what
/// it does not run yet refused by key.
#[test]
fn a_consensus_network_has_its_graph_and_refuses_what_it_cannot_run() {
    let file = labelfuse_testkit::bundled("config/networks/ring8.toml");
    let net = Network::load(&file).unwrap();
    assert!(net.config.fusion.is_empty());
    assert_eq!(net.consensus_neighbours(1), [2, 8]);
    assert_eq!(net.listeners_of_sensor(5), 2);
    assert_eq!(net.scenario.consensus.as_ref().unwrap().rounds, 3);
    let base = std::fs::read_to_string(&file).unwrap();
    for (from, to, key) in [
        (
            "rounds = 3",
            "rounds = 3\ndown = [{ node = 3, from = 1 }]",
            "consensus.down",
        ),
        ("rounds = 3", "rounds = 0", "consensus.rounds"),
        ("topology = \"ring\"", "edges = [[1, 9]]", "consensus.edges"),
    ] {
        let text = base.replacen(from, to, 1);
        assert_ne!(text, base);
        let err = Network::from_toml(&text, &file).unwrap_err().to_string();
        assert!(err.contains(key), "{to}: {err}");
    }
}

/// The ring of eight split over two hosts, sensors 1 to 4 on A and 5 to 8
/// on B: what crosses is each end of the two cut edges (4–5, 8–1), its
/// posterior (round 0) and rounds 1 and 2, waited for as a fusion node's
/// inputs are; round 3 (the consensus) stays home. An end node waits for
/// its neighbour on its own host and the bridge; without a link between
/// the hosts the file is refused.
#[test]
fn a_consensus_ring_over_two_hosts_crosses_at_its_cut_edges() {
    let dir = tempfile::tempdir().unwrap();
    let base = read("config/networks/ring8.toml").replace(
        "\"../scenarios/ring8.toml\"",
        &format!(
            "{:?}",
            labelfuse_testkit::bundled("config/scenarios/ring8.toml")
                .display()
                .to_string()
        ),
    );
    let placed = |hosts: &str| {
        let mut text = base.clone();
        for id in 1..=8 {
            let host = if id <= 4 { "A" } else { "B" };
            text = text.replace(&format!("id = {id}\n"), &format!("id = {id}\nhost = \"{host}\"\n"));
        }
        text.push_str(hosts);
        Network::from_toml(&text, &dir.path().join("ring.toml"))
    };
    let net = placed(&format!("\n{TWO_HOSTS}")).unwrap();
    let (data, _) = crossings_of(&net);
    let s = |id: u32, what: &str| format!("labelfuse/ring8/sensor/{id}/{what}");
    let mut want = Vec::new();
    for (id, way) in [(1, "A->B"), (4, "A->B"), (5, "B->A"), (8, "B->A")] {
        for what in ["posterior", "round/1", "round/2"] {
            want.push((s(id, what), way.to_string(), true));
        }
    }
    want.sort();
    assert_eq!(data, want);
    assert_eq!(net.listeners_of_sensor(4), 2);
    assert_eq!(net.listeners_of_rounds(4), 2);
    assert_eq!(net.listeners_of_sensor(2), 2);
    // Unlinked: A listens, B connects elsewhere.
    let unlinked = TWO_HOSTS.replace("connect = [\"tcp/10.0.0.1:7447\"]", "connect = [\"tcp/10.0.0.9:7447\"]");
    let err = placed(&format!("\n{unlinked}")).unwrap_err().to_string();
    assert!(err.contains("crosses between hosts \"A\" and \"B\""), "{err}");
}
