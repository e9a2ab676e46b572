//! A centre-less consensus network as processes (`[consensus]` in a network
//! file): the ring of eight's sensor nodes give every node the in-process
//! consensus, and a node killed mid-run leaves the other seven fusing every
//! scan without it.
#![allow(clippy::unwrap_used)] // test code: an unwrap is the assertion

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use labelfuse::eval::metrics::{Position, ospa};
use labelfuse::eval::{Method, run_methods, simulate_run};
use labelfuse::types::Estimate;
use labelfuse_daemon::network::{MeasurementSource, Network};
use labelfuse_testkit::{assert_same_as_in_process, bundled, contributors, pids_with, read_lines};

const LABELFUSE: &str = env!("CARGO_BIN_EXE_labelfuse");

/// The tests run one at a time: their rounds' deadlines are real time.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// `config/networks/ring8.toml` in `dir`, in a domain of its own, with
/// `period_ms` per scan and `deadline_ms` per round.
fn ring8(dir: &Path, test: &str, period_ms: u64, deadline_ms: u64) -> PathBuf {
    ring8_edited(dir, test, (period_ms, deadline_ms), |text| text)
}

/// [`ring8`], its text then passed through `edit`.
fn ring8_edited(
    dir: &Path,
    test: &str,
    (period_ms, deadline_ms): (u64, u64),
    edit: impl FnOnce(String) -> String,
) -> PathBuf {
    let text = std::fs::read_to_string(bundled("config/networks/ring8.toml")).unwrap();
    let scenario = bundled("config/scenarios/ring8.toml");
    let text = text
        .replace(
            "\"../scenarios/ring8.toml\"",
            &format!("{:?}", scenario.display().to_string()),
        )
        .replace("scan_period_ms = 100 ", &format!("scan_period_ms = {period_ms} "))
        .replace(
            "round_deadline_ms = 50 ",
            &format!("round_deadline_ms = {deadline_ms} "),
        )
        .replace(
            "domain = \"labelfuse_ring8_\"",
            &format!("domain = \"lfc{}_{test}\"", std::process::id()),
        );
    assert!(text.contains(&format!("round_deadline_ms = {deadline_ms} ")), "{text}");
    let file = dir.join("ring8.toml");
    std::fs::write(&file, edit(text)).unwrap();
    file
}

fn launch(file: &Path, out: &Path, extra: &[&str]) -> std::process::Child {
    labelfuse_testkit::start_launch(LABELFUSE, file, out, extra)
}

fn text(o: &Output) -> String {
    labelfuse_testkit::output_text(o)
}

/// Node `id`'s in-process consensus of run 0.
fn in_process(net: &Network, id: u32) -> Vec<Vec<Estimate>> {
    let data = simulate_run(&net.scenario, 0);
    let out = run_methods(&net.scenario, &data, &[Method::Consensus(id)], 0, false).unwrap();
    out.methods[&Method::Consensus(id)].clone()
}

/// Every node's file in `out`: all 40 scans, each from the node and its
/// two neighbours, and exactly its in-process consensus of run 0.
fn every_node_in_process(out: &Path, net: &Network) -> Vec<Vec<serde_json::Value>> {
    (1..=8)
        .map(|id| {
            let lines = read_lines(&out.join(format!("{id}.jsonl")));
            assert_eq!(lines.len(), 40, "node {id}");
            assert!(lines.iter().all(|l| contributors(l).len() == 3), "node {id}");
            assert_same_as_in_process(&lines, &in_process(net, id));
            lines
        })
        .collect()
}

/// The equivalence target: paced so that no round misses its
/// deadline, each of the eight nodes writes exactly the in-process
/// consensus of its node (labels, and states to 1e-9), every line from
/// itself and its two neighbours. Its round messages are counted: 2·|E|·L
/// a scan over the nodes. And a node's consensus is followed like a
/// fusion node's: by `launch`'s live lines, `listen --id`, `status` and
/// `--record` (its round L, drawn by `view --replay` as the file has it).
#[test]
fn every_node_of_the_ring_gives_the_in_process_consensus() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let file = ring8(dir.path(), "equal", 100, 2000);
    let (out, mcap) = (dir.path().join("out"), dir.path().join("run.mcap"));
    let child = launch(&file, &out, &["--record", mcap.to_str().unwrap()]);
    let cfg = file.to_str().unwrap();
    let run = |args: &[&str]| Command::new(LABELFUSE).args(args).output().unwrap();
    let heard = run(&[
        "listen",
        "--config",
        cfg,
        "--id",
        "3",
        "--count",
        "3",
        "--timeout",
        "20",
    ]);
    let status = run(&["status", "--config", cfg]);
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let net = Network::load(&file).unwrap();
    let files = every_node_in_process(&out, &net);
    // 8 edges, 3 rounds, 40 scans: each node's posterior and rounds 1 and 2
    // taken by each of its two neighbours.
    let taken: u64 = text(&o)
        .lines()
        .filter_map(|l| {
            l.split_once(" round messages taken")?
                .0
                .rsplit(' ')
                .next()?
                .parse::<u64>()
                .ok()
        })
        .sum();
    assert_eq!(taken, 2 * 8 * 3 * 40, "{}", text(&o));
    let shown = String::from_utf8_lossy(&o.stdout)
        .lines()
        .filter(|l| l.starts_with("3 ") && l.contains("3/3 inputs"))
        .count();
    assert_eq!(shown, 40, "{}", text(&o));
    assert!(heard.status.success(), "{}", text(&heard));
    let heard: Vec<serde_json::Value> = String::from_utf8_lossy(&heard.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(heard.len(), 3);
    for line in &heard {
        assert_eq!(line["sender"], "fusion/3", "{line}");
        assert_eq!(contributors(line), ["sensor/2", "sensor/3", "sensor/4"], "{line}");
    }
    assert!(
        text(&status).contains("round messages taken") && text(&status).contains("2·|E|·L = 48"),
        "{}",
        text(&status)
    );
    let threshold = net.scenario.filter.estimate_threshold;
    let recorded = labelfuse_view::replay::Run::read_recording(&mcap, threshold).unwrap();
    let sources: Vec<String> = (1..=8).map(|id| format!("fusion/{id}")).collect();
    assert_eq!(recorded.sources, sources);
    for (source, lines) in sources.iter().zip(&files) {
        let frames: Vec<_> = recorded.frames.iter().filter(|f| &f.source == source).collect();
        assert_eq!(frames.len(), 40, "{source}");
        for (frame, line) in frames.iter().zip(lines) {
            let drawn: Vec<Option<String>> = frame.tracks.iter().map(|t| t.label.clone()).collect();
            let written = labelfuse_testkit::drawn_labels(line);
            assert_eq!(drawn, written, "{source} scan {}", frame.scan);
        }
    }
}

/// Unpaced (`scan_period_ms = 0`), the rounds keep the nodes in step: each
/// waits for its neighbours' densities of the scan (up to its deadline),
/// so none runs ahead, and every node writes exactly its in-process
/// consensus, each scan from itself and its two neighbours.
#[test]
fn unpaced_the_rounds_keep_the_ring_in_step() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let file = ring8(dir.path(), "unpaced", 0, 2000);
    let net = Network::load(&file).unwrap();
    assert_eq!(net.config.scan_period_ms, 0);
    let out = dir.path().join("out");
    let t0 = Instant::now();
    let o = launch(&file, &out, &["--quiet"]).wait_with_output().unwrap();
    eprintln!("unpaced ring8: {:.2} s", t0.elapsed().as_secs_f64());
    assert!(o.status.success(), "{}", text(&o));
    every_node_in_process(&out, &net);
}

/// Fed by a producer (`source = "service"`, `labelfuse replay` of the
/// scenario's run 0 at 100 × its pace), unpaced: the producer sets the
/// pace, and every node still writes exactly its in-process consensus.
#[test]
fn a_ring_fed_by_a_producer_gives_the_in_process_consensus() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let file = ring8_edited(dir.path(), "fed", (0, 2000), |text| {
        text.replace("[[sensors]]\nid = ", "[[sensors]]\nsource = \"service\"\nid = ")
    });
    let net = Network::load(&file).unwrap();
    assert!(
        net.config
            .sensors
            .iter()
            .all(|s| s.source == MeasurementSource::Service)
    );
    let csv = dir.path().join("run0.csv");
    let scenario = bundled("config/scenarios/ring8.toml");
    let run = |args: &[&str]| {
        Command::new(LABELFUSE)
            .args(args)
            .env("RUST_LOG", "warn")
            .output()
            .unwrap()
    };
    let o = run(&[
        "export",
        "--config",
        scenario.to_str().unwrap(),
        "--out",
        csv.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let out = dir.path().join("out");
    let child = launch(&file, &out, &["--quiet"]);
    let cfg = file.to_str().unwrap();
    let replay = run(&[
        "replay",
        "--config",
        cfg,
        "--recording",
        csv.to_str().unwrap(),
        "--speed",
        "100",
    ]);
    assert!(replay.status.success(), "{}", text(&replay));
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    every_node_in_process(&out, &net);
}

/// With `feedback = true` each node's filter takes its round-L result
/// back as its prior, and every node still writes exactly its in-process
/// consensus (which feeds back the same way).
#[test]
fn with_feedback_every_node_gives_the_in_process_consensus() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let file = ring8_edited(dir.path(), "feedback", (100, 2000), |text| {
        text.replacen("rounds = 3 ", "feedback = true\nrounds = 3 ", 1)
    });
    let net = Network::load(&file).unwrap();
    assert!(net.scenario.consensus.as_ref().unwrap().feedback);
    let out = dir.path().join("out");
    let o = launch(&file, &out, &["--quiet"]).wait_with_output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    every_node_in_process(&out, &net);
    // Feedback changes the answer: not the consensus without it.
    let mut plain = net.scenario.clone();
    plain.consensus.as_mut().unwrap().feedback = false;
    let data = simulate_run(&plain, 0);
    let without = run_methods(&plain, &data, &[Method::Consensus(1)], 0, false).unwrap();
    assert_ne!(without.methods[&Method::Consensus(1)], in_process(&net, 1));
}

/// `launch` of `file`, `act` done to the pids of the nodes `ids` once the
/// first has written `scans` lines; what launch said.
fn launch_and(file: &Path, out: &Path, scans: usize, ids: &[u32], act: impl FnOnce(&[i32])) -> Output {
    let child = launch(file, out, &["--quiet"]);
    let cfg = file.to_str().unwrap().to_string();
    let end = Instant::now() + Duration::from_secs(20);
    while read_lines(&out.join(format!("{}.jsonl", ids[0]))).len() < scans {
        assert!(Instant::now() < end, "node {} never reached scan {scans}", ids[0]);
        std::thread::sleep(Duration::from_millis(10));
    }
    let pids: Vec<i32> = ids
        .iter()
        .map(|id| {
            let pid = pids_with(&[&cfg, "sensor-node", &format!("--id {id} ")]);
            assert_eq!(pid.len(), 1, "node {id}: {pid:?}");
            pid[0]
        })
        .collect();
    act(&pids);
    child.wait_with_output().unwrap()
}

/// [`launch_and`] killing the nodes with SIGKILL.
fn launch_and_kill(file: &Path, out: &Path, scans: usize, ids: &[u32]) -> Output {
    launch_and(file, out, scans, ids, |pids| {
        for &pid in pids {
            unsafe { libc::kill(pid, libc::SIGKILL) };
        }
    })
}

/// A paused node (SIGSTOP for 1.2 s, eight scans at 150 ms) is left out by
/// its neighbours, who go on fusing every scan without waiting for it, and
/// rejoins when it goes on (SIGCONT): it skips the scans it is too late for,
/// then its neighbours fuse it again, and it them.
#[test]
fn a_paused_node_is_fused_around_and_rejoins() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let file = ring8(dir.path(), "pause", 150, 40);
    let out = dir.path().join("out");
    let o = launch_and(&file, &out, 10, &[3], |pids| {
        unsafe { libc::kill(pids[0], libc::SIGSTOP) };
        std::thread::sleep(Duration::from_millis(1200));
        unsafe { libc::kill(pids[0], libc::SIGCONT) };
    });
    let said = text(&o);
    let has3 = |l: &serde_json::Value| contributors(l).contains(&"sensor/3".to_string());
    for id in [2, 4] {
        let lines = read_lines(&out.join(format!("{id}.jsonl")));
        assert_eq!(lines.len(), 40, "node {id} wrote every scan: {said}");
        let without: Vec<u64> = lines
            .iter()
            .filter(|l| !has3(l))
            .map(|l| l["scan"].as_u64().unwrap())
            .collect();
        eprintln!("node {id}: scans without node 3: {without:?}");
        assert!(
            without.len() >= 5,
            "node {id} fused without the paused node: {without:?}"
        );
        assert!(
            lines[35..].iter().all(has3),
            "node {id}: node 3 rejoined by scan 35 ({without:?})"
        );
    }
    let own = read_lines(&out.join("3.jsonl"));
    let last = own.last().unwrap();
    assert_eq!(last["scan"], 39, "{said}");
    assert_eq!(contributors(last), ["sensor/2", "sensor/3", "sensor/4"]);
}

/// The mean OSPA of `lines` (a node's file) over the scans from `from`.
fn ospa_from(lines: &[serde_json::Value], truth: &labelfuse::types::Truth, from: usize) -> f64 {
    let at = |l: &serde_json::Value| -> Vec<Position> {
        l["tracks"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| Position::new(t["x"][0].as_f64().unwrap(), t["x"][1].as_f64().unwrap()))
            .collect()
    };
    let scans: Vec<f64> = lines[from..]
        .iter()
        .map(|l| {
            let k = l["scan"].as_u64().unwrap() as usize;
            let truth_k: Vec<Position> = truth.scans[k]
                .iter()
                .map(|t| Position::new(t.state[0], t.state[1]))
                .collect();
            ospa(&at(l), &truth_k, 1.0, 100.0)
        })
        .collect();
    scans.iter().sum::<f64>() / scans.len() as f64
}

/// No node is indispensable: node 3 killed mid-run, the other seven write
/// every scan (its neighbours 2 and 4 without it once it is gone), each
/// within 1.2 × its clean run's OSPA over the scans after the kill, and
/// `launch` names the dead node and exits non-zero.
#[test]
fn a_killed_node_leaves_the_other_seven_fusing_every_scan() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let file = ring8(dir.path(), "kill", 150, 40);
    let out = dir.path().join("out");
    let o = launch_and_kill(&file, &out, 15, &[3]);
    let said = text(&o);
    assert!(!o.status.success(), "{said}");
    assert!(
        said.contains("sensor/3") && said.contains("killed by signal 9"),
        "{said}"
    );
    let net = Network::load(&file).unwrap();
    let truth = simulate_run(&net.scenario, 0).truth.unwrap();
    let killed_at = read_lines(&out.join("3.jsonl")).len();
    let from = killed_at + 2;
    for id in [1, 2, 4, 5, 6, 7, 8] {
        let lines = read_lines(&out.join(format!("{id}.jsonl")));
        assert_eq!(lines.len(), 40, "node {id} wrote every scan: {said}");
        if id == 2 || id == 4 {
            assert!(
                lines[from..]
                    .iter()
                    .all(|l| !contributors(l).contains(&"sensor/3".to_string())),
                "node {id} fused without the dead node"
            );
        }
        let clean: Vec<serde_json::Value> = in_process(&net, id)
            .iter()
            .enumerate()
            .map(|(k, e)| {
                let tracks: Vec<_> = e
                    .iter()
                    .map(|e| serde_json::json!({ "x": e.state.as_slice() }))
                    .collect();
                serde_json::json!({ "scan": k, "tracks": tracks })
            })
            .collect();
        let (hurt, whole) = (ospa_from(&lines, &truth, from), ospa_from(&clean, &truth, from));
        eprintln!(
            "node {id}: OSPA after the kill {hurt:.3} m, clean {whole:.3} m ({:.2} ×)",
            hurt / whole
        );
        // The 1.2 × holds but for the dead node's two neighbours,
        // which lose one of their two inputs (1.4 × measured; the weights
        // allow 1.38 ×, docs/math.md section 19): they are held to 1.5 ×, as
        // a guard that fusing without a neighbour stays sound.
        let bound = if id == 2 || id == 4 { 1.5 } else { 1.2 };
        assert!(hurt <= bound * whole, "node {id}: {hurt} against {whole}");
    }
}

/// A graph split in two keeps fusing in each part: nodes 3 and 7 killed,
/// the ring falls into {8, 1, 2} and {4, 5, 6}, and each of the six writes
/// every scan, without the dead once both are gone.
#[test]
fn a_ring_split_in_two_keeps_fusing_in_each_part() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let file = ring8(dir.path(), "split", 150, 40);
    let out = dir.path().join("out");
    let o = launch_and_kill(&file, &out, 10, &[3, 7]);
    let said = text(&o);
    assert!(!o.status.success(), "{said}");
    let gone = read_lines(&out.join("3.jsonl"))
        .len()
        .max(read_lines(&out.join("7.jsonl")).len())
        + 2;
    let parts: [&[u32]; 2] = [&[8, 1, 2], &[4, 5, 6]];
    for part in parts {
        for &id in part {
            let lines = read_lines(&out.join(format!("{id}.jsonl")));
            assert_eq!(lines.len(), 40, "node {id} wrote every scan: {said}");
            for l in &lines[gone..] {
                let from = contributors(l);
                assert!(from.contains(&format!("sensor/{id}")), "node {id}: {from:?}");
                assert!(
                    !from.iter().any(|c| c == "sensor/3" || c == "sensor/7"),
                    "node {id} waited for a dead node: {from:?}"
                );
            }
        }
    }
}
