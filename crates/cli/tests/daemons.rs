//! Process tests of the daemons: the real `sensor-node`, `fusion-node` and
//! `labelfuse` binaries, each test in its own iceoryx2 domain, with its
//! shared memory removed afterwards.
#![allow(clippy::unwrap_used)] // test code: an unwrap is the assertion

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use labelfuse_daemon::network::Network;
use labelfuse_daemon::transport as ipc;
use labelfuse_daemon::wire::Payload;
mod support;

use labelfuse::eval::{Method, run_methods, simulate_run};
use labelfuse_testkit::{assert_same_as_in_process, contributors, pids_with, read_lines};
use support::rogue::Rogue;

/// The tests that depend on real-time deadlines run one at a time, so that
/// the others' CPU bursts on a 2-core machine cannot make a deadline pass.
static REAL_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn real_time() -> std::sync::MutexGuard<'static, ()> {
    REAL_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

const SENSOR: &str = env!("CARGO_BIN_EXE_sensor-node");
const FUSION: &str = env!("CARGO_BIN_EXE_fusion-node");
const LABELFUSE: &str = env!("CARGO_BIN_EXE_labelfuse");

/// A network file in a temporary directory with a domain of its own; kills
/// leftover children and removes the domain's shared memory on drop.
struct TestNet {
    dir: tempfile::TempDir,
    domain: String,
    file: PathBuf,
    children: Vec<Child>,
}

impl TestNet {
    fn new(test: &str, period_ms: u64, deadline_ms: u64) -> Self {
        let dir = tempfile::tempdir().unwrap();
        let domain = format!("lft{}_{test}", std::process::id());
        let text = labelfuse_testkit::scenario2_network(&domain, period_ms, deadline_ms, "");
        let file = dir.path().join("net.toml");
        std::fs::write(&file, text).unwrap();
        Self {
            dir,
            domain,
            file,
            children: Vec::new(),
        }
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    /// Runs the network on scenario 2 with `extra` appended to it.
    fn scenario_with(&self, extra: &str) {
        let bundled = labelfuse_testkit::bundled("config/scenarios/scenario2.toml");
        let scenario = self.path("scenario.toml");
        std::fs::write(&scenario, std::fs::read_to_string(&bundled).unwrap() + extra).unwrap();
        let text = std::fs::read_to_string(&self.file).unwrap();
        let text = text.replace(&bundled.display().to_string(), &scenario.display().to_string());
        std::fs::write(&self.file, text).unwrap();
    }

    /// Runs the network on config/scenarios/async.toml (sensors on their
    /// own clocks) as `edit` changes it, written beside the network file;
    /// returns its path.
    fn on_own_clocks(&self, edit: impl FnOnce(&str) -> String) -> PathBuf {
        let bundled = labelfuse_testkit::bundled("config/scenarios/scenario2.toml");
        let scenario = self.path("async.toml");
        let text = std::fs::read_to_string(labelfuse_testkit::bundled("config/scenarios/async.toml")).unwrap();
        std::fs::write(&scenario, edit(&text)).unwrap();
        let net_text = std::fs::read_to_string(&self.file).unwrap();
        let moved = net_text.replace(&bundled.display().to_string(), &scenario.display().to_string());
        assert_ne!(moved, net_text);
        std::fs::write(&self.file, moved).unwrap();
        scenario
    }

    /// `launch` restarts failed nodes.
    fn restart_on_failure(&self) {
        let text = std::fs::read_to_string(&self.file).unwrap();
        std::fs::write(
            &self.file,
            text.replace("restart = \"never\"", "restart = \"on-failure\""),
        )
        .unwrap();
    }

    /// Gives the network a key file (mode 0600) holding `key`.
    fn authenticate(&self, key: [u8; 32]) {
        use std::os::unix::fs::PermissionsExt;
        let path = self.path("net.key");
        std::fs::write(&path, key).unwrap();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
        let text = std::fs::read_to_string(&self.file).unwrap();
        std::fs::write(&self.file, format!("auth_key_file = \"net.key\"\n{text}")).unwrap();
    }

    /// Starts the three sensors with `args`; their indices among the children.
    fn spawn_sensors(&mut self, args: &[&str]) -> Vec<usize> {
        ["1", "2", "3"]
            .iter()
            .map(|s| self.spawn(SENSOR, &[&["--id", s][..], args].concat()))
            .collect()
    }

    fn spawn(&mut self, program: &str, args: &[&str]) -> usize {
        let child = Command::new(program)
            .arg("--config")
            .arg(&self.file)
            .args(args)
            .env("RUST_LOG", "warn")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn");
        self.children.push(child);
        self.children.len() - 1
    }

    fn wait(&mut self, i: usize, timeout: Duration) -> (bool, String) {
        let deadline = Instant::now() + timeout;
        let child = &mut self.children[i];
        loop {
            if let Some(status) = child.try_wait().unwrap() {
                let mut err = String::new();
                use std::io::Read;
                child.stderr.take().unwrap().read_to_string(&mut err).unwrap();
                return (status.success(), err);
            }
            assert!(Instant::now() < deadline, "child {i} did not finish in time");
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    fn shm_files(&self) -> Vec<String> {
        std::fs::read_dir("/dev/shm")
            .map(|d| {
                d.filter_map(|e| e.ok())
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .filter(|n| n.starts_with(&self.domain))
                    .collect()
            })
            .unwrap_or_default()
    }
}

impl TestNet {
    /// Whether an iceoryx2 resource is this test's: its name starts with the
    /// domain, or it is a node's directory (named by the node's id, under
    /// `nodes/`) whose files do. A node killed with SIGKILL leaves its
    /// directory behind, and every later node of the machine stats it when
    /// it looks for dead nodes.
    fn owns(&self, path: &Path, node_dir: bool) -> bool {
        let ours = |p: &Path| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with(&self.domain))
        };
        ours(path)
            || node_dir && path.is_dir() && std::fs::read_dir(path).is_ok_and(|d| d.flatten().any(|e| ours(&e.path())))
    }
}

impl Drop for TestNet {
    fn drop(&mut self) {
        for c in &mut self.children {
            let _ = c.kill();
            let _ = c.wait();
        }
        for f in self.shm_files() {
            let _ = std::fs::remove_file(Path::new("/dev/shm").join(f));
        }
        // The role claims of the test's nodes (see `daemon::node::claim`).
        if let Ok(d) = std::fs::read_dir(std::env::temp_dir()) {
            let prefix = format!("labelfuse-{}-", self.domain);
            for e in d.flatten() {
                if e.file_name().to_string_lossy().starts_with(&prefix) {
                    let _ = std::fs::remove_file(e.path());
                }
            }
        }
        for sub in ["", "nodes", "services"] {
            if let Ok(d) = std::fs::read_dir(Path::new("/tmp/iceoryx2").join(sub)) {
                for e in d.flatten() {
                    if self.owns(&e.path(), sub == "nodes") {
                        let _ = std::fs::remove_dir_all(e.path()).or_else(|_| std::fs::remove_file(e.path()));
                    }
                }
            }
        }
    }
}

/// Starts `labelfuse launch` on the test network with its consensus in
/// `out`, its output piped.
fn start_launch(net: &TestNet, out: &Path, extra: &[&str]) -> Child {
    labelfuse_testkit::start_launch(LABELFUSE, &net.file, out, extra)
}

/// Runs `labelfuse launch` on the test network with its consensus in `out`;
/// returns success and everything it printed.
fn run_launch(net: &TestNet, out: &Path) -> (bool, String) {
    let o = Command::new(LABELFUSE)
        .args([
            "launch",
            "--config",
            net.file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .env("RUST_LOG", "warn")
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    (o.status.success(), text)
}

/// The in-process GCI-LSM estimates of run 0 of the network's scenario.
fn in_process(net: &TestNet) -> Vec<Vec<labelfuse::types::Estimate>> {
    let network = Network::load(&net.file).unwrap();
    let data = simulate_run(&network.scenario, 0);
    let out = run_methods(&network.scenario, &data, &[Method::GciLsm], 0, false).unwrap();
    out.methods[&Method::GciLsm].clone()
}

/// `launch` on the scenario-2 network, all 65 scans, gives exactly the
/// consensus of the in-process evaluation for the same seed, and warns
/// once that the network has no key (it used to warn four times).
#[test]
fn launch_matches_the_in_process_evaluation() {
    let net = TestNet::new("equiv", 0, 2000);
    let out = net.path("out");
    let (ok, text) = run_launch(&net, &out);
    assert!(ok, "{text}");
    assert!(text.contains("mean OSPA over 65 scans"), "{text}");
    // The network has no key: said once by `launch`, not once per node.
    assert_eq!(text.matches("no auth_key_file").count(), 1, "{text}");
    let lines = read_lines(&out.join("center.jsonl"));
    assert!(lines.iter().all(|l| contributors(l).len() == 3));
    assert_same_as_in_process(&lines, &in_process(&net));
    // The last node to leave removed the domain's management segment too.
    assert_eq!(net.shm_files(), Vec::<String>::new(), "left in /dev/shm");
}

/// The bundled network of sensors on their own clocks (periods 0.5, 0.8
/// and 1.3 s, offsets and 20 ms jitter; fusion every 1 s), paced at 40 ms
/// a second: each sensor node scans by its own clock and the fusion node
/// fuses at the instants on the network's clock, exactly as the in-process
/// run at instants does (the same labels, states to 1e-9), and so is its
/// fixed-lag consensus with `estimate.lag = 2`. Instant 0 precedes sensors
/// 2's and 3's first scans: it is fused from sensor 1 alone, or from
/// nothing if its jittered first scan came after 0 s.
#[test]
fn a_network_on_its_own_clocks_matches_the_in_process_fusion_at_instants() {
    let _serial = real_time();
    let net = TestNet::new("async", 40, 100);
    let bundled = labelfuse_testkit::bundled("config/networks/async.toml");
    // The bundled scenario with fixed-lag estimates two instants back.
    let scenario = net.path("async.toml");
    let with_lag = std::fs::read_to_string(labelfuse_testkit::bundled("config/scenarios/async.toml")).unwrap()
        + "\n[estimate]\nlag = 2\n";
    std::fs::write(&scenario, with_lag).unwrap();
    let text = std::fs::read_to_string(&bundled)
        .unwrap()
        .replace(
            "\"../scenarios/async.toml\"",
            &format!("{:?}", scenario.display().to_string()),
        )
        .replace("scan_period_ms = 100", "scan_period_ms = 40")
        .replace("deadline_ms = 200", "deadline_ms = 100")
        .replace("domain = \"labelfuse_\"", &format!("domain = \"{}\"", net.domain))
        .replace("restart = \"on-failure\"", "restart = \"never\"");
    assert!(
        text.contains(&net.domain) && text.contains("scan_period_ms = 40"),
        "{text}"
    );
    std::fs::write(&net.file, text).unwrap();
    let network = Network::load(&net.file).unwrap();
    assert!(!network.scenario.synchronous());
    let out = net.path("out");
    let (ok, text) = run_launch(&net, &out);
    assert!(ok, "{text}");
    let lines = read_lines(&out.join("center.jsonl"));
    assert_eq!(lines.len(), 65, "one line per fusion instant: {text}");
    for (i, l) in lines.iter().enumerate() {
        assert_eq!(l["time"].as_f64(), Some(i as f64), "instant {i}'s time");
    }
    assert!(lines[2..].iter().all(|l| contributors(l).len() == 3), "{text}");
    let data = simulate_run(&network.scenario, 0);
    let expected = run_methods(&network.scenario, &data, &[Method::GciLsm], 0, false).unwrap();
    assert_same_as_in_process(&lines, &expected.methods[&Method::GciLsm]);
    // The lagged consensus, by time, as in process.
    let lagged = read_lines(&out.join("center.lag.jsonl"));
    assert_eq!(lagged.len(), 65, "{text}");
    assert_same_as_in_process(&lagged, &expected.lagged[&Method::GciLsm]);
    assert_ne!(expected.lagged[&Method::GciLsm], expected.methods[&Method::GciLsm]);
    // Each input's age at each instant: within the tolerance after the
    // instant and its period (and the jitter's reach) before it; on average
    // about half a period, but about 0 for sensor 1, whose scans fall on
    // the instants (within the tolerance); the live lines show them.
    let period = |name: &str| match name {
        "sensor/1" => 0.5,
        "sensor/2" => 0.8,
        _ => 1.3,
    };
    let mut by_input: std::collections::BTreeMap<String, Vec<f64>> = Default::default();
    for l in &lines {
        let ages: Vec<f64> = l["ages"]
            .as_array()
            .unwrap()
            .iter()
            .map(|a| a.as_f64().unwrap())
            .collect();
        assert_eq!(ages.len(), contributors(l).len(), "{l}");
        for (c, a) in contributors(l).iter().zip(ages) {
            // From 0.1 s after the instant (the tolerance) to a period and
            // the jitter's reach before it.
            assert!((-0.1..period(c) + 0.1).contains(&a), "{c} aged {a} s at {l}");
            by_input.entry(c.clone()).or_default().push(a);
        }
    }
    for (c, ages) in &by_input {
        let mean = ages.iter().sum::<f64>() / ages.len() as f64;
        let expected = if c == "sensor/1" { 0.0 } else { period(c) / 2.0 };
        assert!((mean - expected).abs() < 0.25 * period(c), "{c}: mean age {mean} s");
    }
    assert!(
        text.contains("center     instant   12 (12.0 s)  3/3 inputs (ages "),
        "{text}"
    );
}

/// `labelfuse status` of the network in `cfg`, run once `jsonl` has
/// `lines` lines, in a thread.
fn status_after(cfg: &Path, jsonl: &Path, lines: usize) -> std::thread::JoinHandle<String> {
    let (cfg, jsonl) = (cfg.to_path_buf(), jsonl.to_path_buf());
    std::thread::spawn(move || {
        wait_until("the consensus", Duration::from_secs(30), || {
            read_lines(&jsonl).len() >= lines
        });
        let o = Command::new(LABELFUSE)
            .args(["status", "--config", cfg.to_str().unwrap()])
            .output()
            .unwrap();
        String::from_utf8_lossy(&o.stdout).into_owned()
    })
}

/// Sensors on their own clocks (config/scenarios/async.toml, 40 ms a
/// second, deadline 1 s of scenario time): sensor 3's scan of about 10.85 s
/// is held back two of its periods (104 ms). Instants 11 and 12 are fused
/// at their deadlines with its latest posterior then, of about 9.55 s,
/// predicted to them; with `fusion.max_age = 1.5` it is left out of
/// instant 12 (2.45 s old) but not of 11 (1.45 s), and counted, in the log
/// and in `status` (with the oldest input of the last instant).
#[test]
fn a_delayed_posterior_is_predicted_over_the_instants_it_misses_or_left_out_past_max_age() {
    let _serial = real_time();
    for max_age in [None, Some(1.5)] {
        let mut net = TestNet::new("delayed", 40, 40);
        let path = net.on_own_clocks(|scenario| match max_age {
            Some(age) => scenario.replace(
                "period = 1.0                 # s between fusion instants",
                &format!("max_age = {age}\nperiod = 1.0 #"),
            ),
            None => scenario.to_string(),
        });
        assert_eq!(
            std::fs::read_to_string(&path).unwrap().contains("max_age"),
            max_age.is_some()
        );
        let jsonl = net.path("center.jsonl");
        let epoch = epoch_in_ms(1500);
        let fusion = net.spawn(
            FUSION,
            &[
                "--id",
                "center",
                "--scans",
                "45",
                "--epoch-ms",
                &epoch,
                "--out",
                jsonl.to_str().unwrap(),
            ],
        );
        for s in ["1", "2"] {
            net.spawn(SENSOR, &["--id", s, "--scans", "45", "--epoch-ms", &epoch]);
        }
        net.spawn(
            SENSOR,
            &["--id", "3", "--scans", "45", "--epoch-ms", &epoch, "--delay", "8=104"],
        );
        // `status` from instant 14 on (of 45, 1.2 s of the run left): it
        // hears the node's statistics once a second and its last record.
        let status = max_age.map(|_| status_after(&net.file, &jsonl, 14));
        let (ok, err) = net.wait(fusion, Duration::from_secs(60));
        assert!(ok, "{err}");
        if let Some(status) = status {
            let table = status.join().unwrap();
            assert!(table.contains("   oldest  too old\n"), "{table}");
            let row: Vec<&str> = table
                .lines()
                .find(|l| l.starts_with("fusion/center"))
                .unwrap_or_else(|| panic!("{table}"))
                .split_whitespace()
                .collect();
            let oldest: f64 = row[row.len() - 3].parse().unwrap_or_else(|_| panic!("{table}"));
            assert_eq!(row[row.len() - 1], "1", "{table}");
            assert!(oldest > 0.0 && oldest <= 1.5, "{table}");
        }
        let lines = read_lines(&jsonl);
        assert_eq!(lines.len(), 45, "{err}");
        let has3 = |i: usize| contributors(&lines[i]).contains(&"sensor/3".to_string());
        assert!((1..12).all(has3), "{err}");
        assert_eq!(has3(12), max_age.is_none(), "{:?}", lines[12]["contributors"]);
        assert!((13..45).all(has3), "{err}");
        assert_eq!(
            err.contains("older than fusion.max_age left out"),
            max_age.is_some(),
            "{err}"
        );
    }
}

/// The bundled radars network (four range–bearing radars, each over its
/// own sector), unpaced: `launch` gives exactly the in-process consensus,
/// each track fused over the radars whose field of view covers it, every
/// scan from all four.
#[test]
fn the_radars_network_matches_the_in_process_evaluation() {
    let net = TestNet::new("radars", 0, 2000);
    let bundled = labelfuse_testkit::bundled("config/networks/radars.toml");
    let scenario = labelfuse_testkit::bundled("config/scenarios/radars.toml");
    let text = std::fs::read_to_string(&bundled)
        .unwrap()
        .replace(
            "\"../scenarios/radars.toml\"",
            &format!("{:?}", scenario.display().to_string()),
        )
        .replace("scan_period_ms = 100", "scan_period_ms = 0")
        .replace(
            "deadline_ms = 50",
            &format!("deadline_ms = 2000\ndomain = \"{}\"\nrestart = \"never\"", net.domain),
        );
    assert!(
        text.contains("scan_period_ms = 0") && text.contains(&net.domain),
        "{text}"
    );
    std::fs::write(&net.file, text).unwrap();
    let network = Network::load(&net.file).unwrap();
    assert!(network.scenario.sensors.iter().all(|s| s.model.field_of_view.is_some()));
    let out = net.path("out");
    let (ok, text) = run_launch(&net, &out);
    assert!(ok, "{text}");
    let lines = read_lines(&out.join("center.jsonl"));
    assert_eq!(lines.len(), network.scenario.scans as usize, "{text}");
    assert!(lines.iter().all(|l| contributors(l).len() == 4), "{text}");
    assert_same_as_in_process(&lines, &in_process(&net));
}

/// With `estimate.lag = 1` a fusion node also writes (and publishes) the
/// lagged consensus: equal to the in-process lagged GCI-LSM estimates, scan
/// by scan, while its live consensus stays that of lag 0.
#[test]
fn a_lagged_consensus_matches_the_in_process_lagged_estimates() {
    let net = TestNet::new("lagged", 0, 2000);
    net.scenario_with("\n[estimate]\nlag = 1\n");
    let out = net.path("out");
    let listener = Command::new(LABELFUSE)
        .args([
            "listen",
            "--config",
            net.file.to_str().unwrap(),
            "--lagged",
            "--timeout",
            "60",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(300));
    let (ok, text) = run_launch(&net, &out);
    assert!(ok, "{text}");
    let mut listener = listener;
    listener.kill().unwrap();
    let heard = listener.wait_with_output().unwrap();
    assert!(
        String::from_utf8_lossy(&heard.stderr).contains("waiting on labelfuse/s2/fusion/center/consensus-lag"),
        "{}",
        String::from_utf8_lossy(&heard.stderr)
    );
    let network = Network::load(&net.file).unwrap();
    assert_eq!(network.scenario.estimate.lag, 1);
    let data = simulate_run(&network.scenario, 0);
    let expected = run_methods(&network.scenario, &data, &[Method::GciLsm], 0, false).unwrap();
    assert_same_as_in_process(
        &read_lines(&out.join("center.jsonl")),
        &expected.methods[&Method::GciLsm],
    );
    let lagged = read_lines(&out.join("center.lag.jsonl"));
    assert_same_as_in_process(&lagged, &expected.lagged[&Method::GciLsm]);
    // `listen --lagged` hears the same lagged scans (a reader may miss some
    // of an unpaced run, never change one).
    let heard: Vec<serde_json::Value> = String::from_utf8_lossy(&heard.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert!(!heard.is_empty(), "listen --lagged heard nothing");
    let labels = |v: &serde_json::Value| -> Vec<String> {
        v["tracks"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| t["label"].to_string())
            .collect()
    };
    for h in &heard {
        let scan = h["scan"].as_u64().unwrap();
        let line = lagged.iter().find(|l| l["scan"].as_u64() == Some(scan)).unwrap();
        assert_eq!(labels(h), labels(line), "scan {scan}");
    }
    // Smoothing changed something: some scan reports a target the live
    // consensus did not, or the same ones elsewhere.
    assert_ne!(expected.lagged[&Method::GciLsm], expected.methods[&Method::GciLsm]);
}

/// Starts the three sensors, waits for the fusion node (which must succeed)
/// and them, and checks its consensus in `jsonl` against the clean
/// in-process result; returns what the fusion node printed.
fn run_sensors_to_the_clean_consensus(net: &mut TestNet, fusion: usize, jsonl: &Path) -> String {
    let sensors = net.spawn_sensors(&[]);
    let (ok, err) = net.wait(fusion, Duration::from_secs(60));
    assert!(ok, "{err}");
    for s in sensors {
        net.wait(s, Duration::from_secs(30));
    }
    assert_same_as_in_process(&read_lines(jsonl), &in_process(net));
    err
}

/// A rogue publisher on sensor 2's service sends garbage, a wrong version, an
/// over-long length, a NaN covariance, a track 10³⁰ m away, a covariance of
/// 10³⁰⁰ I (both once written to the consensus), and two valid messages for
/// scans from the far future (u32::MAX, and 1000 of a 65-scan run): the
/// fusion node rejects all eight, and its consensus equals the clean
/// in-process result (a future scan used to start the deadline of every
/// later scan).
#[test]
fn fusion_node_rejects_bad_messages() {
    let mut net = TestNet::new("rogue", 0, 2000);
    let jsonl = net.path("center.jsonl");
    let fusion = net.spawn(FUSION, &["--id", "center", "--out", jsonl.to_str().unwrap()]);
    let rogue = Rogue::on_sensor(&net.domain, "rogue", "s2", 2, 1, None);
    rogue.wait_for_listeners(1);
    rogue.garbage();
    rogue.wrong_version();
    rogue.over_long();
    rogue.nan_covariance();
    rogue.far_away();
    rogue.huge_covariance();
    // Valid messages for scans from the far future.
    rogue.send(u32::MAX, &Payload::from_tracks(&[]));
    rogue.send(1000, &Payload::from_tracks(&[]));

    let err = run_sensors_to_the_clean_consensus(&mut net, fusion, &jsonl);
    assert!(
        err.contains("rejected 8 messages (0 not forward, 2 outside the window, 0 replayed)"),
        "{err}"
    );
}

/// A sensor delayed past the deadline: those scans are fused without it, the
/// scans before and after with it.
#[test]
fn slow_sensor_is_fused_without_on_late_scans() {
    let _serial = real_time();
    let mut net = TestNet::new("slow", 40, 15);
    let jsonl = net.path("center.jsonl");
    let fusion = net.spawn(
        FUSION,
        &["--id", "center", "--scans", "30", "--out", jsonl.to_str().unwrap()],
    );
    let epoch = epoch_in_ms(1500);
    for s in ["1", "2"] {
        net.spawn(SENSOR, &["--id", s, "--scans", "30", "--epoch-ms", &epoch]);
    }
    net.spawn(
        SENSOR,
        &["--id", "3", "--scans", "30", "--epoch-ms", &epoch, "--delay", "10=120"],
    );
    let (ok, err) = net.wait(fusion, Duration::from_secs(60));
    assert!(ok, "{err}");
    let lines = read_lines(&jsonl);
    assert_eq!(lines.len(), 30);
    let has3 = |k: usize| contributors(&lines[k]).contains(&"sensor/3".to_string());
    assert!((0..10).all(has3), "{lines:?}");
    assert!(!has3(10), "scan 10 waited for the slow sensor");
    assert!((15..30).all(has3), "sensor 3 did not come back");
    assert!((0..30).all(|k| contributors(&lines[k]).len() >= 2));
}

/// Unpaced, a slow sensor that delivers every scan is waited for: sensor 3
/// takes 300 ms (six deadlines) over three of its scans, and every scan is
/// still fused with all three, as in process. (Found from outside: such a
/// sensor was dropped at the deadline in 34 of 65 scans, and `launch`
/// exited 0.)
#[test]
fn unpaced_a_slow_sensor_is_waited_for() {
    let _serial = real_time();
    let mut net = TestNet::new("slowunpaced", 0, 50);
    let jsonl = net.path("center.jsonl");
    let fusion = net.spawn(FUSION, &["--id", "center", "--out", jsonl.to_str().unwrap()]);
    net.spawn(
        SENSOR,
        &["--id", "3", "--delay", "5=300", "--delay", "6=300", "--delay", "30=300"],
    );
    // The fast ones hold their last scan, so that all three are up together
    // (the fusion node waits for that) before they have sent the rest.
    for s in ["1", "2"] {
        net.spawn(SENSOR, &["--id", s, "--delay", "64=1000"]);
    }
    let (ok, err) = net.wait(fusion, Duration::from_secs(60));
    assert!(ok, "{err}");
    let lines = read_lines(&jsonl);
    assert!(
        lines.iter().all(|l| contributors(l).len() == 3),
        "a scan was fused without the slow sensor: {err}"
    );
    assert_same_as_in_process(&lines, &in_process(&net));
    // Its log went to a pipe: plain text, no colour codes.
    assert!(err.contains("WARN") && !err.contains('\x1b'), "{err:?}");
}

/// kill -9 one sensor at scan 20: the fusion node keeps publishing every
/// scan with the others; the restarted sensor rejoins within a few scans;
/// the dead sensor's shared memory is cleaned up.
#[test]
fn fusion_survives_a_killed_sensor_and_picks_up_its_restart() {
    let _serial = real_time();
    let mut net = TestNet::new("crash", 50, 20);
    let jsonl = net.path("center.jsonl");
    let scans = "45";
    let fusion = net.spawn(
        FUSION,
        &["--id", "center", "--scans", scans, "--out", jsonl.to_str().unwrap()],
    );
    let epoch = epoch_in_ms(1500);
    let sensor2 = net.spawn_sensors(&["--scans", scans, "--epoch-ms", &epoch])[1];
    let wait_for_scan = |k: usize| {
        wait_until(&format!("the consensus of scan {k}"), Duration::from_secs(30), || {
            read_lines(&jsonl).len() > k
        })
    };
    wait_for_scan(20);
    assert_eq!(ipc::node_counts(&net.domain).unwrap(), (4, 0));
    net.children[sensor2].kill().unwrap(); // SIGKILL
    net.children[sensor2].wait().unwrap();
    wait_for_scan(26);
    // The fusion node noticed the dead peer and removed its resources.
    assert_eq!(ipc::node_counts(&net.domain).unwrap(), (3, 0), "stale node left behind");
    net.spawn(SENSOR, &["--id", "2", "--scans", scans, "--epoch-ms", &epoch]);
    let (ok, err) = net.wait(fusion, Duration::from_secs(60));
    assert!(ok, "{err}");
    let lines = read_lines(&jsonl);
    assert_eq!(lines.len(), 45, "a scan was not published");
    let has2 = |k: usize| contributors(&lines[k]).contains(&"sensor/2".to_string());
    assert!((23..26).all(|k| !has2(k)), "dead sensor still contributing");
    assert!((23..26).all(|k| contributors(&lines[k]).len() == 2));
    // It rejoins once it has stepped through the scans it missed (a few
    // scans; more on a loaded machine).
    assert!((38..45).all(has2), "restarted sensor did not rejoin");
    // The killed sensor's node was cleaned up by the fusion node.
    let files = net.shm_files();
    assert!(
        !files.iter().any(|f| f.contains("sensor-2") && f.contains("dead")),
        "{files:?}"
    );
}

#[test]
fn bad_networks_are_refused_with_a_clear_message() {
    let net = TestNet::new("cli", 0, 100);
    let base = std::fs::read_to_string(&net.file).unwrap();
    let bad = net.path("bad.toml");
    let run = |text: String| {
        std::fs::write(&bad, text).unwrap();
        let o = Command::new(LABELFUSE)
            .args(["check", "--config", bad.to_str().unwrap()])
            .output()
            .unwrap();
        let t = format!(
            "{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(!o.status.success(), "{t}");
        assert!(!t.contains("panicked"), "{t}");
        let l = Command::new(LABELFUSE)
            .args(["launch", "--config", bad.to_str().unwrap()])
            .output()
            .unwrap();
        assert!(!l.status.success());
        t
    };
    let t = run(base.replace("sensors = [1, 2, 3]", "sensors = [1, 2, 7]"));
    assert!(
        t.contains("fusion[0].sensors[2]") && t.contains("unknown sensor 7"),
        "{t}"
    );
    let t = run(base.replace("[[sensors]]\nid = 3", "[[sensors]]\nid = 9"));
    assert!(
        t.contains("sensors[2].id") && t.contains("sensor 9 is not in the scenario"),
        "{t}"
    );
    let t = run(base.replace("sensors = [1, 2, 3]", "sensors = []"));
    assert!(t.contains("fusion[0]") && t.contains("not connected"), "{t}");
    let t = run(base.replace("restart = \"never\"", "restart = \"sometimes\""));
    assert!(t.contains("restart"), "{t}");
}

fn wait_until(what: &str, timeout: Duration, mut cond: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !cond() {
        assert!(t0.elapsed() < timeout, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Under `launch` with `restart = "on-failure"`, a sensor killed with
/// SIGKILL is restarted and the run still completes, `launch` exiting
/// non-zero with the kill named; `listen` meanwhile prints the consensus
/// as JSON lines.
#[test]
fn launch_restarts_a_killed_sensor_and_listen_prints_the_consensus() {
    let _serial = real_time();
    let net = TestNet::new("restart", 50, 25);
    net.restart_on_failure();
    let out = net.path("out");
    let launch = start_launch(&net, &out, &["--scans", "40"]);
    let listen = Command::new(LABELFUSE)
        .args(["listen", "--config", net.file.to_str().unwrap(), "--count", "5"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let file = net.file.to_str().unwrap().to_string();
    wait_until("the sensor processes", Duration::from_secs(10), || {
        pids_with(&[&file]).len() == 4
    });
    std::thread::sleep(Duration::from_millis(800));
    let sensor2: Vec<i32> = pids_with(&[&file, "sensor-node", "--id 2"]);
    assert_eq!(sensor2.len(), 1, "{sensor2:?}");
    unsafe { libc::kill(sensor2[0], libc::SIGKILL) };
    let o = launch.wait_with_output().unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    // Restarted and rejoined, but a failure all the same.
    assert!(!o.status.success(), "{text}");
    assert!(
        text.contains(
            "nodes that failed during the run: sensor/2 (killed by signal 9; restarted 1 time(s), then completed)"
        ),
        "{text}"
    );
    assert!(text.contains("restarting sensor/2"), "{text}");
    assert!(
        text.lines()
            .any(|l| l.contains("sensor/2") && l.contains("restarts: 1")),
        "{text}"
    );
    let lines = read_lines(&out.join("center.jsonl"));
    assert_eq!(lines.len(), 40);
    assert!(
        contributors(&lines[39]).contains(&"sensor/2".to_string()),
        "sensor 2 did not rejoin"
    );
    let heard = listen.wait_with_output().unwrap();
    let heard = String::from_utf8_lossy(&heard.stdout);
    assert_eq!(heard.lines().count(), 5, "{heard}");
    for l in heard.lines() {
        let v: serde_json::Value = serde_json::from_str(l).unwrap();
        assert_eq!(v["method"], "gci-lsm");
        assert!(v["contributors"].as_array().is_some());
    }
}

/// Killing `launch` itself with SIGKILL takes every node down with it.
#[test]
fn no_node_outlives_a_killed_launch() {
    let net = TestNet::new("orphans", 100, 50);
    let mut launch = Command::new(LABELFUSE)
        .args(["launch", "--config", net.file.to_str().unwrap()])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let file = net.file.to_str().unwrap().to_string();
    wait_until("the nodes", Duration::from_secs(10), || pids_with(&[&file]).len() == 4);
    launch.kill().unwrap();
    launch.wait().unwrap();
    wait_until("every node to exit", Duration::from_secs(10), || {
        pids_with(&[&file]).is_empty()
    });
}

/// Ctrl-C (SIGINT) of `launch` stops every node and is reported as an
/// interruption, exit status 130: not as "every sensor failed" and 1, as
/// it was.
#[test]
fn a_ctrl_c_of_launch_is_an_interruption() {
    let net = TestNet::new("ctrlc", 100, 50);
    let out = net.path("out");
    let launch = start_launch(&net, &out, &[]);
    let file = net.file.to_str().unwrap().to_string();
    wait_until("the nodes", Duration::from_secs(10), || pids_with(&[&file]).len() == 4);
    std::thread::sleep(Duration::from_millis(500));
    unsafe { libc::kill(launch.id() as i32, libc::SIGINT) };
    let o = launch.wait_with_output().unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(o.status.code(), Some(130), "{text}");
    assert!(
        text.contains("interrupted: every node of the network was stopped"),
        "{text}"
    );
    assert!(!text.contains("every sensor failed"), "{text}");
    assert!(!text.contains("nodes that failed"), "{text}");
    wait_until("every node to exit", Duration::from_secs(10), || {
        pids_with(&[&file]).is_empty()
    });
}

/// A chain: `left` fuses sensors 1 and 2, `top` fuses sensor 3 with the
/// consensus of `left`. Both complete; `top` hears both of its inputs and
/// tracks the targets well.
#[test]
fn fusion_nodes_can_form_a_chain() {
    let net = TestNet::new("chain", 0, 2000);
    let text = std::fs::read_to_string(&net.file).unwrap();
    let text = text.replace(
        "[[fusion]]\nid = \"center\"\nsensors = [1, 2, 3]\n",
        "[[fusion]]\nid = \"left\"\nsensors = [1, 2]\n\n[[fusion]]\nid = \"top\"\nsensors = [3]\nfusion_inputs = [\"left\"]\nweights = \"metropolis\"\n",
    );
    std::fs::write(&net.file, text).unwrap();
    let out = net.path("out");
    let (ok, text) = run_launch(&net, &out);
    assert!(ok, "{text}");
    let top = read_lines(&out.join("top.jsonl"));
    assert_eq!(top.len(), 65);
    assert!(
        top.iter().all(|l| contributors(l) == ["sensor/3", "fusion/left"]),
        "{:?}",
        top[0]
    );
    // From scan 45 on all five targets are confirmed: the chain reports them.
    assert!(top[50]["tracks"].as_array().unwrap().len() >= 4, "{:?}", top[50]);
    let mean_ospa: f64 = text
        .lines()
        .filter(|l| l.contains("mean OSPA over 65 scans"))
        .map(|l| {
            l.rsplit(": ")
                .next()
                .unwrap()
                .trim_end_matches(" m")
                .parse::<f64>()
                .unwrap()
        })
        .fold(0.0, f64::max);
    assert!(mean_ospa < 15.0, "{text}");
}

/// Sensors replaying a `labelfuse export` recording give the same consensus
/// as sensors simulating the same run.
#[test]
fn replayed_recording_matches_the_simulation() {
    let net = TestNet::new("replay", 0, 2000);
    export_run0(&net, "run0.csv");
    sensors_with(&net, "measurements = \"run0.csv\"");
    let out = net.path("out");
    let (ok, text) = run_launch(&net, &out);
    assert!(ok, "{text}");
    assert_same_as_in_process(&read_lines(&out.join("center.jsonl")), &in_process(&net));
}

/// Writes run 0 of scenario 2 as a recording, `name` in the test network's folder.
fn export_run0(net: &TestNet, name: &str) -> PathBuf {
    export_run0_of(
        net,
        &labelfuse_testkit::bundled("config/scenarios/scenario2.toml"),
        name,
    )
}

/// Writes run 0 of `scenario` as a recording, `name` in the test network's folder.
fn export_run0_of(net: &TestNet, scenario: &Path, name: &str) -> PathBuf {
    let csv = net.path(name);
    let o = Command::new(LABELFUSE)
        .args([
            "export",
            "--config",
            scenario.to_str().unwrap(),
            "--out",
            csv.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    csv
}

/// `labelfuse replay` of `csv` to the test network, with `args`.
fn replay_cmd(net: &TestNet, csv: &Path, args: &[&str]) -> Command {
    let mut c = Command::new(LABELFUSE);
    c.args([
        "replay",
        "--config",
        net.file.to_str().unwrap(),
        "--recording",
        csv.to_str().unwrap(),
    ])
    .args(args)
    .env("RUST_LOG", "warn");
    c
}

/// `labelfuse replay` of `csv` to the test network at speed 100, which
/// must succeed; its standard output.
fn replayed_at_speed_100(net: &TestNet, csv: &Path) -> String {
    let replay = replay_cmd(net, csv, &["--speed", "100"]).output().unwrap();
    let replayed = String::from_utf8_lossy(&replay.stdout).into_owned();
    assert!(
        replay.status.success(),
        "{replayed}{}",
        String::from_utf8_lossy(&replay.stderr)
    );
    replayed
}

/// Moves every scan time of a recording `offset` seconds later.
fn shift_times(csv: &Path, offset: f64) {
    let text = std::fs::read_to_string(csv).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    assert!(header.ends_with(",time"), "{header}");
    let shifted: Vec<String> = lines
        .map(|l| {
            let (rest, t) = l.rsplit_once(',').unwrap();
            format!("{rest},{}", t.parse::<f64>().unwrap() + offset)
        })
        .collect();
    std::fs::write(csv, format!("{header}\n{}\n", shifted.join("\n"))).unwrap();
}

/// Gives every sensor of the test network `line` (a key of its entry).
fn sensors_with(net: &TestNet, line: &str) {
    let text = std::fs::read_to_string(&net.file).unwrap();
    let text = (1..=3).fold(text, |t, s| {
        t.replace(
            &format!("[[sensors]]\nid = {s}\n"),
            &format!("[[sensors]]\nid = {s}\n{line}\n"),
        )
    });
    assert_eq!(text.matches(line).count(), 3);
    std::fs::write(&net.file, text).unwrap();
}

/// Sensors fed by `labelfuse replay` through their measurement services
/// give exactly the consensus of sensors that read the same file themselves
/// (and so the in-process result).
#[test]
fn sensors_fed_by_replay_match_sensors_reading_the_file() {
    let file_net = TestNet::new("fromfile", 0, 2000);
    shift_times(&export_run0(&file_net, "run0.csv"), 100.5);
    sensors_with(&file_net, "measurements = \"run0.csv\"");
    let (ok, text) = run_launch(&file_net, &file_net.path("out"));
    assert!(ok, "{text}");
    let from_file = read_lines(&file_net.path("out/center.jsonl"));

    let fed = TestNet::new("fed", 0, 2000);
    let csv = export_run0(&fed, "run0.csv");
    shift_times(&csv, 100.5);
    sensors_with(&fed, "source = \"service\"");
    let out = fed.path("out");
    let launch = start_launch(&fed, &out, &[]);
    let replayed = replayed_at_speed_100(&fed, &csv);
    assert!(replayed.contains("replayed 65 scans (195 messages)"), "{replayed}");
    let o = launch.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // Fed sensors come with no truth the scenario knows: no OSPA is claimed.
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(
        table.contains("consensus of center") && !table.contains("mean OSPA"),
        "{table}"
    );
    let from_service = read_lines(&out.join("center.jsonl"));
    assert_eq!(from_service.len(), 65);
    for (a, b) in from_service.iter().zip(&from_file) {
        assert_eq!(
            (&a["scan"], &a["time"], &a["tracks"], &a["contributors"]),
            (&b["scan"], &b["time"], &b["tracks"], &b["contributors"])
        );
        // The recording's times, not k·Δ, reach the consensus.
        assert_eq!(a["time"].as_f64().unwrap(), 100.5 + a["scan"].as_f64().unwrap());
    }
    assert_same_as_in_process(&from_service, &in_process(&fed));
}

/// `track --mcap` on a recording of fed sensors gives exactly what `track
/// --measurements` gives on the file the producer read (truth left out:
/// the recording has none), and says what it took.
#[test]
fn track_on_a_recording_of_fed_sensors_is_track_on_the_file_they_were_fed() {
    let net = TestNet::new("trackmcap", 0, 2000);
    let csv = export_run0(&net, "run0.csv");
    shift_times(&csv, 7.25);
    sensors_with(&net, "source = \"service\"");
    let mcap = net.path("run.mcap");
    let launch = start_launch(&net, &net.path("out"), &["--record", mcap.to_str().unwrap()]);
    replayed_at_speed_100(&net, &csv);
    let o = launch.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", labelfuse_testkit::output_text(&o));
    // The same reports without the truth rows.
    let text = std::fs::read_to_string(&csv).unwrap();
    let untruthful: Vec<&str> = text.lines().filter(|l| !l.contains(",truth,")).collect();
    let plain = net.path("plain.csv");
    std::fs::write(&plain, untruthful.join("\n") + "\n").unwrap();
    let scenario = labelfuse_testkit::bundled("config/scenarios/scenario2.toml");
    let track = |input: [&str; 2], out: &str| {
        let o = Command::new(LABELFUSE)
            .args([
                "track",
                "--config",
                scenario.to_str().unwrap(),
                "--methods",
                "local,gci-lsm",
            ])
            .args(input)
            .args(["--out", net.path(out).to_str().unwrap()])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", labelfuse_testkit::output_text(&o));
        (
            String::from_utf8_lossy(&o.stderr).into_owned(),
            std::fs::read_to_string(net.path(out).join("estimates.jsonl")).unwrap(),
        )
    };
    let (said, from_mcap) = track(["--mcap", mcap.to_str().unwrap()], "a");
    assert!(
        said.contains("measurements of sensor(s) 1, 2, 3 over 195 sensor scans"),
        "{said}"
    );
    let (_, from_csv) = track(["--measurements", plain.to_str().unwrap()], "b");
    assert_eq!(from_mcap.lines().count(), from_csv.lines().count());
    assert!(from_mcap == from_csv, "track --mcap differs from track --measurements");
}

/// Sensors on their own clocks reading a recording of them (`labelfuse
/// export` of config/scenarios/async.toml) are paced by its times and give
/// exactly the in-process fusion at instants of the same run.
#[test]
fn recorded_sensors_on_their_own_clocks_match_the_in_process_fusion_at_instants() {
    let _serial = real_time();
    let net = TestNet::new("asyncrec", 40, 100);
    let scenario = net.on_own_clocks(str::to_string);
    export_run0_of(&net, &scenario, "run0.csv");
    sensors_with(&net, "measurements = \"run0.csv\"");
    let out = net.path("out");
    let (ok, text) = run_launch(&net, &out);
    assert!(ok, "{text}");
    let lines = read_lines(&out.join("center.jsonl"));
    assert_eq!(lines.len(), 65, "one line per fusion instant: {text}");
    assert_same_as_in_process(&lines, &in_process(&net));
}

/// Sensors on their own clocks fed by `labelfuse replay` on an unpaced
/// network: the replay sends each sensor's own scans in time order, the
/// fusion node fuses each instant once every input has passed it, and the
/// consensus is exactly the in-process fusion at instants of the same run.
#[test]
fn sensors_on_their_own_clocks_fed_by_replay_match_the_in_process_fusion_at_instants() {
    let net = TestNet::new("asyncfed", 0, 5000);
    let scenario = net.on_own_clocks(str::to_string);
    let csv = export_run0_of(&net, &scenario, "run0.csv");
    sensors_with(&net, "source = \"service\"");
    let network = Network::load(&net.file).unwrap();
    let end = f64::from(network.scans()) * network.scenario.motion.period;
    let scans: usize = network.scenario.sensors.iter().map(|s| s.clock.scans_before(end)).sum();
    let out = net.path("out");
    let launch = start_launch(&net, &out, &[]);
    let replayed = replayed_at_speed_100(&net, &csv);
    assert!(
        replayed.contains(&format!(
            "replayed {scans} scans ({scans} messages, each sensor's on its own clock)"
        )),
        "{replayed}"
    );
    let o = launch.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    // `launch` said who feeds the sensors.
    assert!(
        stderr.contains("sensors [1, 2, 3] take their measurements from their services"),
        "{stderr}"
    );
    let lines = read_lines(&out.join("center.jsonl"));
    assert_eq!(lines.len(), 65);
    assert!(lines[2..].iter().all(|l| contributors(l).len() == 3));
    assert_same_as_in_process(&lines, &in_process(&net));
}

/// A replay killed mid-run and started again: the sensor nodes drop the
/// scans they already have and carry on, and the consensus is still that
/// of sensors reading the file themselves.
#[test]
fn a_killed_replay_restarted_from_scan_0_completes_the_run() {
    let fed = TestNet::new("rereplay", 0, 5000);
    let csv = export_run0(&fed, "run0.csv");
    sensors_with(&fed, "source = \"service\"");
    let out = fed.path("out");
    let launch = start_launch(&fed, &out, &[]);
    let replay = |speed: &str| {
        replay_cmd(&fed, &csv, &["--speed", speed])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    // 65 scans at 20 scans/s, killed once 10 are fused: mid-run.
    let mut first = replay("20");
    let jsonl = out.join("center.jsonl");
    wait_until("10 scans fused", Duration::from_secs(20), || {
        read_lines(&jsonl).len() >= 10
    });
    first.kill().unwrap();
    first.wait().unwrap();
    let fused_before = read_lines(&jsonl).len();
    assert!(fused_before < 60, "{fused_before} scans fused before the kill");
    let second = replay("100").wait_with_output().unwrap();
    assert!(second.status.success(), "{}", String::from_utf8_lossy(&second.stderr));
    let o = launch.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let lines = read_lines(&out.join("center.jsonl"));
    assert!(lines.iter().all(|l| contributors(l).len() == 3));
    assert_same_as_in_process(&lines, &in_process(&fed));
}

/// `replay` with no sensor node listening says so, naming the services,
/// rather than sending into the void.
#[test]
fn replay_without_a_running_network_names_the_services() {
    let net = TestNet::new("nofeed", 0, 2000);
    let csv = export_run0(&net, "run0.csv");
    sensors_with(&net, "source = \"service\"");
    let o = replay_cmd(&net, &csv, &["--connect-timeout-s", "1"]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(
        err.contains("labelfuse/s2/sensor/1/measurements") && err.contains("start the network first"),
        "{err}"
    );
}

/// A sensor fed by its service, faced with a producer that lies (a report
/// that is not finite, from a second publisher), sends a scan past the run,
/// repeats a scan and skips one: the lie and the scan past the run are
/// refused and counted, the repeat dropped, the skipped scan stepped with no
/// measurements, and every scan is still fused with every sensor.
#[test]
fn a_fed_sensor_refuses_lies_drops_repeats_and_steps_over_a_skipped_scan() {
    use labelfuse_daemon::producer::MeasurementFeed;
    use labelfuse_daemon::transport::{MessageHeader, Outlet};
    use labelfuse_daemon::wire::SenderKind;
    let net = TestNet::new("feedfaults", 0, 2000);
    sensors_with(&net, "source = \"service\"");
    let network = Network::load(&net.file).unwrap();
    let data = simulate_run(&network.scenario, 0);
    let out = net.path("out");
    let launch = start_launch(&net, &out, &[]);
    let feed = MeasurementFeed::open(&network, &[1, 2, 3], "test").unwrap();
    assert!(feed.wait_for_sensors(Duration::from_secs(10)).unwrap());

    let node = ipc::create_node(&net.domain, "liar").unwrap();
    let service = ipc::measurement_service("s2", 1);
    let liar = Outlet::new(&node, &service, "s2", SenderKind::Producer, "liar", 4096, None).unwrap();
    wait_until("the liar's subscriber", Duration::from_secs(10), || {
        liar.subscribers() == 1
    });
    let mut payload = Vec::new();
    for word in [
        1u64.to_ne_bytes(),
        0u64.to_ne_bytes(),
        f64::NAN.to_ne_bytes(),
        0f64.to_ne_bytes(),
    ] {
        payload.extend_from_slice(&word);
    }
    let header = MessageHeader {
        scan: 0,
        payload_len: payload.len() as u64,
        checksum: crc32fast::hash(&payload),
        ..liar.header_template()
    };
    liar.publish_raw(header, &payload).unwrap();
    // A valid message for a scan past the 65-scan run (within the window):
    // refused, where it used to read as every scan up to it skipped.
    feed.publish(2, 227, 227.0, &[[1.0, 2.0]]).unwrap();

    for k in 0..65u32 {
        for (id, scans) in &data.sensors {
            if (*id, k) == (1, 5) {
                continue;
            }
            let z: Vec<[f64; 2]> = scans[k as usize].measurements.iter().map(|z| [z.x, z.y]).collect();
            feed.publish(*id, k, k as f64, &z).unwrap();
            if (*id, k) == (1, 7) {
                feed.publish(*id, k, k as f64, &z).unwrap();
            }
        }
    }
    feed.finish(Duration::from_secs(30));
    let o = launch.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("measurements refused") && err.contains("report 0 is not finite"),
        "{err}"
    );
    assert!(err.contains("the producer skipped this scan"), "{err}");
    assert!(err.contains("measurements for a scan past the run refused"), "{err}");
    let lines = read_lines(&out.join("center.jsonl"));
    assert_eq!(lines.len(), 65);
    assert!(
        lines.iter().all(|l| contributors(l).len() == 3),
        "a scan was fused without a sensor"
    );
}

/// `listen` names what it waits on, refuses a node the network does not
/// have (or a lagged consensus it does not publish), and gives up on
/// silence.
#[test]
fn listen_is_checked_and_timed() {
    let net = TestNet::new("listen", 0, 2000);
    let cfg = net.file.to_str().unwrap();
    let o = Command::new(LABELFUSE)
        .args(["listen", "--config", cfg, "--id", "centre"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("no fusion node `centre`") && err.contains("center"),
        "{err}"
    );
    let o = Command::new(LABELFUSE)
        .args(["listen", "--config", cfg, "--timeout", "0.5"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(
        err.contains("listen: waiting on labelfuse/s2/fusion/center/consensus"),
        "{err}"
    );
    assert!(
        err.contains("no message on labelfuse/s2/fusion/center/consensus within 0.5 s"),
        "{err}"
    );

    let o = Command::new(LABELFUSE)
        .args(["listen", "--config", cfg, "--lagged"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("publishes no lagged consensus: its scenario's estimate.lag is 0"),
        "{err}"
    );
}

/// `listen` labels a sensor's posterior as such with its sender and
/// covariances; and a `listen` left open no longer holds up the fusion
/// node's exit (it used to wait up to 10 s for readers to leave).
#[test]
fn a_listen_left_open_never_holds_up_the_network() {
    let net = TestNet::new("listenopen", 0, 2000);
    let cfg = net.file.to_str().unwrap();
    let spawn_listen = |args: &[&str]| {
        Command::new(LABELFUSE)
            .args(["listen", "--config", cfg, "--timeout", "60"])
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let mut open_reader = spawn_listen(&[]);
    let sensor_reader = spawn_listen(&["--sensor", "2", "--count", "3"]);
    std::thread::sleep(Duration::from_millis(300));
    let t0 = Instant::now();
    let (ok, text) = run_launch(&net, &net.path("out"));
    let took = t0.elapsed();
    assert!(ok, "{text}");
    assert!(
        open_reader.try_wait().unwrap().is_none(),
        "the open reader is still there"
    );
    // The unpaced run takes about a second; lingering for the reader took 10 s more.
    assert!(took < Duration::from_secs(8), "launch took {took:?} with a reader open");
    open_reader.kill().unwrap();
    let heard = open_reader.wait_with_output().unwrap();
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&heard.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert!(!lines.is_empty());
    for v in &lines {
        assert_eq!(
            (&v["method"], &v["sender"]),
            (&serde_json::json!("gci-lsm"), &serde_json::json!("fusion/center"))
        );
        assert!(
            v["tracks"]
                .as_array()
                .unwrap()
                .iter()
                .all(|t| t["cov"].as_array().is_some_and(|c| c.len() == 4))
        );
    }
    let heard = sensor_reader.wait_with_output().unwrap();
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&heard.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 3, "{}", String::from_utf8_lossy(&heard.stderr));
    for v in &lines {
        assert_eq!(
            (&v["method"], &v["sensor"], &v["sender"]),
            (
                &serde_json::json!("sensor"),
                &serde_json::json!(2),
                &serde_json::json!("sensor/2")
            )
        );
        assert!(v.get("contributors").is_none());
    }
}

/// `launch` prints a line per fused scan as it happens (contributors,
/// tracks, OSPA against the simulated truth, latency), each matching the
/// consensus file; `--quiet` keeps only the final report.
#[test]
fn launch_shows_every_fused_scan_as_it_happens_unless_quiet() {
    let net = TestNet::new("live", 0, 2000);
    let out = net.path("out");
    let (ok, text) = run_launch(&net, &out);
    assert!(ok, "{text}");
    let live: Vec<&str> = text.lines().filter(|l| l.starts_with("center ")).collect();
    let lines = read_lines(&out.join("center.jsonl"));
    assert_eq!(live.len(), 65, "{text}");
    for (l, c) in live.iter().zip(&lines) {
        let tracks = c["tracks"].as_array().unwrap().len();
        let expected = format!(
            "scan {:>4}  3/3 inputs  {tracks:>3} tracks  OSPA ",
            c["scan"].as_u64().unwrap()
        );
        assert!(l.contains(&expected) && l.ends_with(" µs"), "`{l}` lacks `{expected}`");
    }
    // The live lines come before the final report.
    let first_live = text.find("center     scan    0").unwrap();
    assert!(first_live < text.find("consensus of center:").unwrap(), "{text}");

    let quiet = start_launch(&net, &net.path("quiet"), &["--quiet"])
        .wait_with_output()
        .unwrap();
    let (stdout, stderr) = (
        String::from_utf8_lossy(&quiet.stdout),
        String::from_utf8_lossy(&quiet.stderr),
    );
    assert!(quiet.status.success(), "{stderr}");
    assert!(!stdout.lines().any(|l| l.starts_with("center ")), "{stdout}");
    assert!(!stderr.contains("launch: "), "{stderr}");
    assert!(stdout.contains("consensus of center:"), "{stdout}");
}

/// `labelfuse status` on a running network lists every node running with
/// its pid and figures, from the statistics the nodes publish once a
/// second; a paused sensor is listed silent, a killed one dead.
#[test]
fn status_lists_every_node_and_a_killed_sensor_as_dead() {
    let net = TestNet::new("status", 100, 300);
    let cfg = net.file.to_str().unwrap().to_string();
    let mut launch = start_launch(&net, &net.path("out"), &["--quiet"]);
    wait_until("the nodes", Duration::from_secs(10), || pids_with(&[&cfg]).len() == 4);
    let status = || {
        let o = Command::new(LABELFUSE)
            .args(["status", "--config", &cfg])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    let row = |table: &str, node: &str| -> Vec<String> {
        let line = table
            .lines()
            .find(|l| l.starts_with(node))
            .unwrap_or_else(|| panic!("no {node} in {table}"));
        line.split_whitespace().map(str::to_string).collect()
    };
    std::thread::sleep(Duration::from_millis(1500));
    let table = status();
    let sensor2: Vec<i32> = pids_with(&[&cfg, "sensor-node", "--id 2"]);
    assert_eq!(sensor2.len(), 1);
    for node in ["sensor/1", "sensor/2", "sensor/3", "fusion/center"] {
        let r = row(&table, node);
        assert_eq!(r[2], "running", "{table}");
        let rate: f64 = r[3].parse().unwrap();
        assert!(
            (5.0..=15.0).contains(&rate),
            "{node} at {rate} scans/s (10 expected):\n{table}"
        );
    }
    assert_eq!(row(&table, "sensor/2")[1], sensor2[0].to_string(), "{table}");
    assert_eq!(row(&table, "fusion/center")[5], "3", "{table}");
    // Paused: alive but saying nothing.
    let sensor3: Vec<i32> = pids_with(&[&cfg, "sensor-node", "--id 3"]);
    unsafe { libc::kill(sensor3[0], libc::SIGSTOP) };
    let table = status();
    unsafe { libc::kill(sensor3[0], libc::SIGCONT) };
    assert_eq!(row(&table, "sensor/3")[2], "silent", "{table}");
    unsafe { libc::kill(sensor2[0], libc::SIGKILL) };
    std::thread::sleep(Duration::from_millis(300));
    let table = status();
    assert_eq!(row(&table, "sensor/2")[2], "dead", "{table}");
    assert_eq!(row(&table, "sensor/1")[2], "running", "{table}");
    let _ = launch.kill();
    let _ = launch.wait();
}

/// Wall-clock ms since the Unix epoch, `ms` from now: a shared scan-0 time.
fn epoch_in_ms(ms: u128) -> String {
    (std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_millis()
        + ms)
        .to_string()
}

fn signal(child: &Child, sig: i32) {
    // SAFETY: sending a signal to our own child's pid.
    assert_eq!(unsafe { libc::kill(child.id() as i32, sig) }, 0);
}

/// SIGSTOP and SIGCONT are not termination: a sensor paused for 1 s and a
/// fusion node paused for 0.3 s both resume and complete their scans, the
/// sensor missing only the scans it was stopped for.
#[test]
fn paused_nodes_resume_after_sigcont() {
    let _serial = real_time();
    let mut net = TestNet::new("pause", 50, 40);
    let jsonl = net.path("center.jsonl");
    let scans = "60";
    let fusion = net.spawn(
        FUSION,
        &["--id", "center", "--scans", scans, "--out", jsonl.to_str().unwrap()],
    );
    let epoch = epoch_in_ms(1500);
    let sensors = net.spawn_sensors(&["--scans", scans, "--epoch-ms", &epoch]);
    let scan_reached = |k: usize| read_lines(&jsonl).len() > k;
    wait_until("scan 10", Duration::from_secs(30), || scan_reached(10));
    signal(&net.children[sensors[1]], libc::SIGSTOP);
    std::thread::sleep(Duration::from_secs(1));
    signal(&net.children[sensors[1]], libc::SIGCONT);
    wait_until("scan 40", Duration::from_secs(30), || scan_reached(40));
    signal(&net.children[fusion], libc::SIGSTOP);
    std::thread::sleep(Duration::from_millis(300));
    signal(&net.children[fusion], libc::SIGCONT);
    for (i, s) in sensors.iter().enumerate() {
        let (ok, err) = net.wait(*s, Duration::from_secs(60));
        assert!(ok, "sensor {} did not complete: {err}", i + 1);
    }
    let (ok, err) = net.wait(fusion, Duration::from_secs(60));
    assert!(ok, "fusion node did not complete: {err}");
    let lines = read_lines(&jsonl);
    assert_eq!(lines.len(), 60, "a scan was not published");
    let has2 = |k: usize| contributors(&lines[k]).contains(&"sensor/2".to_string());
    assert!(!(15..25).all(has2), "sensor 2 contributed while it was stopped");
    assert!((35..60).all(has2), "sensor 2 did not resume");
}

/// SIGHUP ends a node the way SIGINT and SIGTERM do: it exits as
/// interrupted (130), not killed by the signal, and removes its resources.
#[test]
fn sighup_ends_a_node_cleanly() {
    let _serial = real_time();
    let mut net = TestNet::new("hup", 50, 40);
    let fusion = net.spawn(FUSION, &["--id", "center"]);
    wait_until("the fusion node", Duration::from_secs(10), || {
        ipc::node_counts(&net.domain).is_ok_and(|(alive, _)| alive == 1)
    });
    signal(&net.children[fusion], libc::SIGHUP);
    let deadline = Instant::now() + Duration::from_secs(10);
    let status = loop {
        if let Some(s) = net.children[fusion].try_wait().unwrap() {
            break s;
        }
        assert!(Instant::now() < deadline, "SIGHUP did not end the node");
        std::thread::sleep(Duration::from_millis(10));
    };
    assert_eq!(status.code(), Some(130), "{status:?}");
    assert_eq!(ipc::node_counts(&net.domain).unwrap(), (0, 0), "resources left behind");
}

/// Every sensor fails at start and none may restart: `launch` stops the
/// fusion node instead of leaving it waiting for input that cannot come, and
/// reports it (the supervisor called in-process, on the real binaries).
#[test]
fn launch_gives_up_when_every_sensor_is_gone() {
    use labelfuse_daemon::supervisor::{LaunchOptions, SupervisorEvent, launch};
    let net = TestNet::new("gone", 20, 40);
    let network = Network::load(&net.file).unwrap();
    let bad_scans = vec!["--scans".to_string(), "0".to_string()];
    let opts = LaunchOptions {
        scans: None,
        out: net.path("out"),
        bin_dir: Path::new(SENSOR).parent().unwrap().to_path_buf(),
        extra_args: ["sensor/1", "sensor/2", "sensor/3"]
            .iter()
            .map(|n| (n.to_string(), bad_scans.clone()))
            .collect(),
        ..LaunchOptions::default()
    };
    let stop = std::sync::atomic::AtomicBool::new(false);
    let mut gone_events = 0;
    let t0 = Instant::now();
    let report = launch(&network, &opts, &stop, &mut |e| {
        if matches!(e, SupervisorEvent::SensorsGone) {
            gone_events += 1;
        }
    })
    .unwrap();
    assert!(t0.elapsed() < Duration::from_secs(20), "took {:?}", t0.elapsed());
    assert!(report.sensors_gone);
    assert_eq!(gone_events, 1);
    let fusion = report.nodes.iter().find(|n| n.name == "fusion/center").unwrap();
    assert!(!fusion.succeeded, "{fusion:?}");
    assert!(
        report
            .nodes
            .iter()
            .filter(|n| n.name.starts_with("sensor/"))
            .all(|n| !n.succeeded)
    );
}

/// kill -9 of the fusion node under `launch`: the restart appends to its
/// output (the scans before the kill are kept as they were), resumes the
/// consensus labels, marks the scans it was down for as gaps, and `launch`
/// exits non-zero naming them. (It used to truncate the output, restart the
/// labels, and exit 0.)
#[test]
fn a_restarted_fusion_node_keeps_its_history() {
    restarted_fusion_node_keeps_its_history(false);
}

/// The same on own clocks with a fusion instant every 2 s (33 instants):
/// the restart resumes at the instant due, by instants, not by scans, and
/// its gaps carry their instants' times.
#[test]
fn a_restarted_fusion_node_at_instants_keeps_its_history() {
    restarted_fusion_node_keeps_its_history(true);
}

fn restarted_fusion_node_keeps_its_history(own_clocks: bool) {
    let _serial = real_time();
    let net = TestNet::new("fusionkill", 50, if own_clocks { 150 } else { 25 });
    net.restart_on_failure();
    let (steps, period) = if own_clocks {
        net.on_own_clocks(|text| {
            let every_2s = text.replace(
                "period = 1.0                 # s between fusion instants",
                "period = 2.0 #",
            );
            assert_ne!(every_2s, text);
            every_2s
        });
        (33u64, 2.0)
    } else {
        (65u64, 1.0)
    };
    let out = net.path("out");
    let jsonl = out.join("center.jsonl");
    let launch = start_launch(&net, &out, &[]);
    let file = net.file.to_str().unwrap().to_string();
    let at = steps / 3;
    wait_until("a third of the run", Duration::from_secs(30), || {
        read_lines(&jsonl).len() as u64 > at
    });
    let fusion = pids_with(&[&file, "fusion-node"]);
    assert_eq!(fusion.len(), 1, "{fusion:?}");
    unsafe { libc::kill(fusion[0], libc::SIGKILL) };
    let before = read_lines(&jsonl);
    let o = launch.wait_with_output().unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(!o.status.success(), "{text}");
    assert!(text.contains("restarting fusion/center"), "{text}");
    assert!(text.contains("center did not fuse scans"), "{text}");

    let lines = read_lines(&jsonl);
    let scans: Vec<u64> = lines.iter().map(|l| l["scan"].as_u64().unwrap()).collect();
    assert_eq!(scans, (0..steps).collect::<Vec<u64>>(), "every scan once, in order");
    for l in &lines {
        assert_eq!(l["time"].as_f64(), Some(l["scan"].as_f64().unwrap() * period), "{l}");
    }
    assert_eq!(
        lines[..before.len()],
        before[..],
        "the scans before the kill were rewritten"
    );
    let gap = |l: &serde_json::Value| l["gap"].as_bool() == Some(true);
    let first_gap = lines.iter().position(gap).expect("the scans missed are marked");
    let resumed = lines.iter().skip(first_gap).position(|l| !gap(l)).unwrap() + first_gap;
    assert!(
        first_gap >= before.len() && resumed < (steps * 2 / 3) as usize,
        "gap {first_gap}..{resumed}"
    );
    assert!(lines[resumed..].iter().all(|l| !gap(l)));
    let labels = |ls: &[serde_json::Value]| -> std::collections::BTreeSet<(u64, u64)> {
        ls.iter()
            .flat_map(|l| l["tracks"].as_array().unwrap().clone())
            .map(|t| (t["label"][0].as_u64().unwrap(), t["label"][1].as_u64().unwrap()))
            .collect()
    };
    let kept = labels(&lines[first_gap - 1..first_gap]);
    let after = labels(&lines[resumed..resumed + 3]);
    assert!(
        kept.len() >= 2 && kept.is_subset(&after),
        "labels {kept:?} not resumed in {after:?}"
    );
}

/// A second `launch` of a network already running in the same domain is
/// refused at once, naming the running one; so is a second copy of one of
/// its nodes. The first run is undisturbed. (Both used to run, mixing
/// their messages, and both exited 0.)
#[test]
fn a_network_runs_once_per_domain() {
    // The first network is held up by its sensors, fed by their services
    // and given nothing until the checks are done: it is still running
    // however long they take. A replay then completes its run.
    let net = TestNet::new("twice", 0, 2000);
    let csv = export_run0(&net, "run0.csv");
    sensors_with(&net, "source = \"service\"");
    let out = net.path("out");
    let first = start_launch(&net, &out, &[]);
    let file = net.file.to_str().unwrap().to_string();
    wait_until("the nodes", Duration::from_secs(10), || pids_with(&[&file]).len() == 4);
    let sorted = |mut pids: Vec<i32>| {
        pids.sort_unstable();
        pids
    };
    let nodes = sorted(pids_with(&[&file]));
    let t0 = Instant::now();
    let (ok, text) = run_launch(&net, &net.path("out2"));
    assert!(!ok && t0.elapsed() < Duration::from_secs(5), "{text}");
    assert!(
        text.contains("launch of network `s2` is already running in domain")
            && text.contains(&format!("pid {}", first.id())),
        "{text}"
    );
    let o = Command::new(SENSOR)
        .args(["--config", &file, "--id", "2"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("sensor-2 of network `s2` is already running"),
        "{err}"
    );
    // The refused copies left the first run's nodes as they were.
    assert_eq!(sorted(pids_with(&[&file])), nodes);
    let replay = replay_cmd(&net, &csv, &["--speed", "100"]).output().unwrap();
    assert!(replay.status.success(), "{}", String::from_utf8_lossy(&replay.stderr));
    let o = first.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let lines = read_lines(&out.join("center.jsonl"));
    assert_eq!(lines.len(), 65);
    assert!(
        lines.iter().all(|l| contributors(l).len() == 3),
        "the first run was disturbed"
    );
    assert_same_as_in_process(&lines, &in_process(&net));
}

/// On a network with `auth_key_file`, a process without the key (or with
/// another key) that publishes a confident phantom track as sensor 2 for
/// every scan is refused message by message: the consensus equals the clean
/// in-process result. (Without a key the phantom reached the consensus.)
#[test]
fn forged_messages_are_refused_on_an_authenticated_network() {
    let mut net = TestNet::new("auth", 0, 2000);
    net.authenticate([42u8; 32]);
    let jsonl = net.path("center.jsonl");
    let fusion = net.spawn(FUSION, &["--id", "center", "--out", jsonl.to_str().unwrap()]);
    let unkeyed = Rogue::on_sensor(&net.domain, "unkeyed", "s2", 2, 1, None);
    let wrong = Rogue::on_sensor(&net.domain, "wrongkey", "s2", 2, 1, Some([1; 32]));
    unkeyed.wait_for_listeners(1);
    for k in 0..65 {
        unkeyed.phantom(k);
        wrong.phantom(k);
    }
    let err = run_sensors_to_the_clean_consensus(&mut net, fusion, &jsonl);
    assert!(err.contains("rejected 130 messages"), "{err}");
}

/// An earlier run's messages of sensor 2, signed with the network's key
/// and published again unchanged into a new run (a confident phantom each
/// scan, sent a minute ago): each verifies, but was sent before the fusion
/// node subscribed, which no live message can be, so each is refused as
/// replayed and the consensus is the clean one. (They used to verify, read
/// as a restart of sensor 2, and put the phantom in the consensus.)
#[test]
fn an_earlier_runs_messages_replayed_are_refused_on_an_authenticated_network() {
    let mut net = TestNet::new("replayrun", 0, 2000);
    let key = [42u8; 32];
    net.authenticate(key);
    let jsonl = net.path("center.jsonl");
    let fusion = net.spawn(FUSION, &["--id", "center", "--out", jsonl.to_str().unwrap()]);
    let replay = Rogue::on_sensor(&net.domain, "replay", "s2", 2, 1, Some(key));
    replay.wait_for_listeners(1);
    for k in 0..65 {
        replay.phantom_of_an_earlier_run(k, Duration::from_secs(60), &key);
    }
    let err = run_sensors_to_the_clean_consensus(&mut net, fusion, &jsonl);
    assert!(err.contains("65 replayed)"), "{err}");
}

/// Unpaced (`scan_period_ms = 0`) over many more scans than the fusion
/// node's window: the sensors wait for its consensus (credit), so every scan
/// is fused with every input. (Without it the sensors outran the window and
/// the fusion node stalled.)
#[test]
fn an_unpaced_network_fuses_every_scan_of_a_long_run() {
    let _serial = real_time();
    let net = TestNet::new("credit", 0, 2000);
    let scenario = std::fs::read_to_string(labelfuse_testkit::bundled("config/scenarios/scenario2.toml"))
        .unwrap()
        .replace("scans = 65 ", "scans = 1500 ");
    let long = net.path("long.toml");
    std::fs::write(&long, scenario).unwrap();
    let text = std::fs::read_to_string(&net.file).unwrap();
    let text = text.replace("scan_period_ms = 0", "scan_period_ms = 0\nscan_window = 32");
    let text = text
        .lines()
        .map(|l| {
            if l.starts_with("scenario = ") {
                format!("scenario = \"{}\"", long.display())
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(&net.file, text).unwrap();
    let out = net.path("out");
    let (ok, text) = run_launch(&net, &out);
    assert!(ok, "{text}");
    assert!(text.contains("published 1500 scans, rejected 0 messages"), "{text}");
    let lines = read_lines(&out.join("center.jsonl"));
    assert_eq!(lines.len(), 1500);
    assert!(
        lines.iter().all(|l| contributors(l).len() == 3),
        "a scan was fused without every input"
    );
}

fn peak_rss_kb(pid: u32) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .unwrap_or_default()
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap_or(0)
}

/// A flood of 10⁵ valid-looking messages for sensor 2, without the key of an
/// authenticated network, for scans anywhere in the run and past it: the
/// fusion node's memory stays bounded, its log does not grow with the flood
/// (an unread stderr pipe would otherwise block it), and the consensus of
/// the real scans is the clean in-process one.
#[test]
fn a_flood_neither_grows_the_fusion_node_nor_changes_the_consensus() {
    let _serial = real_time();
    let mut net = TestNet::new("flood", 0, 2000);
    net.authenticate([9u8; 32]);
    let jsonl = net.path("center.jsonl");
    let fusion = net.spawn(FUSION, &["--id", "center", "--out", jsonl.to_str().unwrap()]);
    let rogue = Rogue::on_sensor(&net.domain, "flood", "s2", 2, 1, None);
    rogue.wait_for_listeners(1);
    rogue.flood(100_000, 100_000);
    std::thread::sleep(Duration::from_millis(500));
    let rss = peak_rss_kb(net.children[fusion].id());
    assert!(rss > 0 && rss < 64 * 1024, "fusion node peak RSS {rss} kB");
    let err = run_sensors_to_the_clean_consensus(&mut net, fusion, &jsonl);
    assert!(err.lines().count() < 100, "{} log lines", err.lines().count());
    eprintln!("fusion node peak RSS after the flood: {rss} kB");
}

/// A process that holds every publisher slot of sensor 2's service keeps
/// the real sensor from starting: it fails at once, naming the holder, and
/// `launch` exits non-zero naming the sensor (it used to exit 0).
#[test]
fn a_sensor_whose_publisher_slots_are_taken_names_the_holder() {
    let _serial = real_time();
    let net = TestNet::new("slots", 20, 30);
    let _hog = Rogue::on_sensor(&net.domain, "hog", "s2", 2, 4, None);
    let o = Command::new(SENSOR)
        .args([
            "--config",
            net.file.to_str().unwrap(),
            "--id",
            "2",
            "--connect-timeout-s",
            "0",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(
        err.contains("every publisher slot of labelfuse/s2/sensor/2/posterior is taken")
            && err.contains(&format!("node `hog` (pid {})", std::process::id())),
        "{err}"
    );
    let (ok, text) = run_launch(&net, &net.path("out"));
    assert!(
        !ok && text.contains("sensors that failed for good") && text.contains("sensor/2 (exit code 1)"),
        "{text}"
    );
}

/// Run as root, another Unix user (created here) can neither publish on nor
/// subscribe to a running network's services: iceoryx2 keeps its files
/// owner-only. Skipped, with a note, when not root.
#[test]
fn another_user_cannot_publish_or_subscribe() {
    use std::os::unix::fs::PermissionsExt;
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("skipped: needs root to create a second user");
        return;
    }
    let user = "lfother";
    let exists = Command::new("id").arg(user).output().is_ok_and(|o| o.status.success());
    if !exists {
        let o = Command::new("useradd")
            .args(["--system", "--no-create-home", "--shell", "/usr/sbin/nologin", user])
            .output()
            .unwrap();
        assert!(o.status.success(), "useradd: {}", String::from_utf8_lossy(&o.stderr));
    }
    let mut net = TestNet::new("peruser", 0, 2000);
    // The other user may read the network file and run the binaries, not
    // use the shared memory. The checkout may sit where that user cannot
    // enter (a clone in a 0700 home): the scenario and the binaries it runs
    // are copies in the test's own directory.
    net.scenario_with("");
    let bin = net.path("bin");
    std::fs::create_dir(&bin).unwrap();
    let copy = |program: &str| {
        let to = bin.join(Path::new(program).file_name().unwrap());
        std::fs::copy(program, &to).unwrap();
        to.to_str().unwrap().to_string()
    };
    let (sensor, labelfuse) = (copy(SENSOR), copy(LABELFUSE));
    for (path, mode) in [
        (net.dir.path(), 0o755),
        (bin.as_path(), 0o755),
        (net.file.as_path(), 0o644),
        (net.path("scenario.toml").as_path(), 0o644),
    ] {
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode)).unwrap();
    }
    let fusion = net.spawn(FUSION, &["--id", "center", "--scans", "5"]);
    wait_until("the fusion node", Duration::from_secs(10), || {
        ipc::node_counts(&net.domain).is_ok_and(|(alive, _)| alive == 1)
    });
    let config = net.file.to_str().unwrap().to_string();
    let as_other = |program: &str, args: &[&str]| {
        let o = Command::new("runuser")
            .args(["-u", user, "--", program])
            .args(args)
            .output()
            .unwrap();
        (o.status.success(), String::from_utf8_lossy(&o.stderr).into_owned())
    };
    let (ok, err) = as_other(&sensor, &["--config", &config, "--id", "2", "--scans", "5"]);
    assert!(!ok && err.contains("iceoryx2"), "the other user published: {err}");
    let (ok, err) = as_other(&labelfuse, &["listen", "--config", &config, "--count", "1"]);
    assert!(!ok && err.contains("iceoryx2"), "the other user subscribed: {err}");
    let _ = net.children[fusion].kill();
}

/// Without a key, a process publishing early scans as sensor 2 cannot be
/// told from it; but the real sensor's scans then repeat the input's, so the
/// fusion node ends with an error naming the conflict instead of exiting 0.
#[test]
fn two_publishers_for_one_input_fail_the_fusion_node() {
    let _serial = real_time();
    let mut net = TestNet::new("twopub", 50, 40);
    let jsonl = net.path("center.jsonl");
    let fusion = net.spawn(FUSION, &["--id", "center", "--out", jsonl.to_str().unwrap()]);
    let impostor = Rogue::on_sensor(&net.domain, "impostor", "s2", 2, 1, None);
    impostor.wait_for_listeners(1);
    for k in 0..65 {
        impostor.send(k, &Payload::from_tracks(&[]));
    }
    let sensors = net.spawn_sensors(&[]);
    let (ok, err) = net.wait(fusion, Duration::from_secs(60));
    assert!(!ok, "{err}");
    assert!(err.contains("two publishers speak for one input"), "{err}");
    for s in sensors {
        net.wait(s, Duration::from_secs(30));
    }
}

/// The same impostor under `launch` with `restart = "on-failure"`: the
/// fusion node exits 3 at the end of the run, its restart has nothing left
/// to fuse and exits 0, and `launch` still exits non-zero, naming the
/// failure (it used to exit 0). The advice fits an unkeyed network.
#[test]
fn a_failure_stays_a_failure_after_its_restart() {
    let _serial = real_time();
    let net = TestNet::new("failrestart", 50, 40);
    net.restart_on_failure();
    let impostor = Rogue::on_sensor(&net.domain, "impostor", "s2", 2, 1, None);
    let out = net.path("out");
    let launch = start_launch(&net, &out, &[]);
    impostor.wait_for_listeners(1);
    for k in 0..65 {
        impostor.send(k, &Payload::from_tracks(&[]));
    }
    let o = launch.wait_with_output().unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(!o.status.success(), "{text}");
    assert!(text.contains("restarting fusion/center"), "{text}");
    assert!(
        text.contains(
            "nodes that failed during the run: fusion/center (exit code 3; restarted 1 time(s), then completed)"
        ),
        "{text}"
    );
    assert!(text.contains("give the network an auth_key_file"), "{text}");
}

/// Without a key, one valid posterior for scan 60 sent as sensor 2 at about
/// scan 15 of a paced run: the fusion node keeps the network's pace (every
/// scan fused once, none a gap, scans 15–59 from the real sensors 1 and 3,
/// at least one of them on a loaded machine), and since the real sensor 2
/// then repeats an input that has
/// passed, the node ends with the two-publishers error, not 0. (It used to
/// fuse scans 15–59 as empty gaps one deadline apart, restart the labels
/// at scan 61, and report the gaps as "the node was down".)
#[test]
fn one_early_message_does_not_make_the_fusion_node_race_ahead() {
    let _serial = real_time();
    // A deadline well inside the period: a node fusing ahead of the
    // sensors shows as gaps, and a loaded machine still meets it.
    let mut net = TestNet::new("early", 100, 80);
    let jsonl = net.path("center.jsonl");
    let fusion = net.spawn(FUSION, &["--id", "center", "--out", jsonl.to_str().unwrap()]);
    let rogue = Rogue::on_sensor(&net.domain, "early", "s2", 2, 1, None);
    let sensors = net.spawn_sensors(&[]);
    wait_until("scan 15", Duration::from_secs(30), || read_lines(&jsonl).len() >= 15);
    rogue.send(60, &Payload::from_tracks(&[]));
    let (ok, err) = net.wait(fusion, Duration::from_secs(60));
    for s in sensors {
        net.wait(s, Duration::from_secs(30));
    }
    assert!(!ok && err.contains("two publishers speak for one input"), "{err}");
    let lines = read_lines(&jsonl);
    let scans: Vec<u64> = lines.iter().map(|l| l["scan"].as_u64().unwrap()).collect();
    assert_eq!(scans, (0..65).collect::<Vec<u64>>(), "{err}");
    assert!(lines.iter().all(|l| l["gap"].as_bool() != Some(true)), "{err}");
    for l in &lines[20..58] {
        let c = contributors(l);
        assert!(
            c.contains(&"sensor/1".to_string()) || c.contains(&"sensor/3".to_string()),
            "{l}"
        );
    }
}

/// Found from outside: `view` (and other readers) left the 0666
/// `global_mgmt` file in /dev/shm when they were the last of their domain,
/// and `status` on a network that was never started listed every node as
/// "dead". Each reader, run alone on an idle domain, leaves nothing; status
/// says "not started".
#[test]
fn readers_of_an_idle_network_leave_nothing_and_status_says_not_started() {
    let net = TestNet::new("readers", 0, 2000);
    let cfg = net.file.to_str().unwrap().to_string();
    let o = Command::new(LABELFUSE)
        .args(["status", "--config", &cfg])
        .output()
        .unwrap();
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for node in ["sensor/1", "sensor/2", "sensor/3", "fusion/center"] {
        let line = table
            .lines()
            .find(|l| l.starts_with(node))
            .unwrap_or_else(|| panic!("{table}"));
        assert!(line.contains("not started"), "{table}");
    }
    assert_eq!(net.shm_files(), Vec::<String>::new(), "left by status");

    let o = Command::new(LABELFUSE)
        .args(["listen", "--config", &cfg, "--timeout", "1"])
        .output()
        .unwrap();
    assert!(
        !o.status.success(),
        "nothing came: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(net.shm_files(), Vec::<String>::new(), "left by listen");

    let mut view = view_serving(&cfg);
    std::thread::sleep(Duration::from_millis(500));
    signal(&view, libc::SIGINT);
    assert!(view.wait().unwrap().success());
    assert_eq!(net.shm_files(), Vec::<String>::new(), "left by view");
}

/// `labelfuse view` of the network file `cfg` on any free port, once it
/// has said where it serves.
fn view_serving(cfg: &str) -> Child {
    let mut view = Command::new(LABELFUSE)
        .args(["view", "--config", cfg, "--listen", "127.0.0.1:0"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    std::io::BufRead::read_line(&mut std::io::BufReader::new(view.stdout.take().unwrap()), &mut line).unwrap();
    assert!(line.contains("http://"), "{line}");
    view
}

/// Every message of a recording, by topic, with the header and payload it
/// carries (`labelfuse_record::message::parse` of its `wire` field).
fn recorded(file: &Path) -> Vec<(String, labelfuse_record::message::WireMessage, u64)> {
    let rec = labelfuse_record::read(file).unwrap();
    rec.messages
        .iter()
        .filter(|m| m.schema.starts_with("labelfuse."))
        .map(|m| {
            (
                m.topic.clone(),
                labelfuse_record::message::parse(&m.data).unwrap(),
                m.publish_time,
            )
        })
        .collect()
}

fn consensus_payloads(file: &Path) -> Vec<(u32, Vec<u8>)> {
    recorded(file)
        .into_iter()
        .filter(|(t, _, _)| t.ends_with("/fusion/center/consensus"))
        .map(|(_, m, _)| (m.header.scan, m.payload))
        .collect()
}

/// The checks of a recording of a 20-scan run against the consensus file
/// its fusion node wrote (see the test below).
fn assert_recorded_as_written(net: &TestNet, first: &Path, jsonl: &Path) {
    let messages = recorded(first);
    let lines = read_lines(jsonl);
    assert_eq!(lines.len(), 20);
    for topic in [
        "sensor/1/posterior",
        "sensor/2/posterior",
        "sensor/3/posterior",
        "fusion/center/consensus",
    ] {
        let on: Vec<_> = messages.iter().filter(|(t, _, _)| t.ends_with(topic)).collect();
        let scans: Vec<u32> = on.iter().map(|(_, m, _)| m.header.scan).collect();
        assert_eq!(scans, (0..20).collect::<Vec<_>>(), "{topic}");
    }
    let mut last: std::collections::HashMap<(String, u64), u64> = Default::default();
    for (topic, m, publish_time) in &messages {
        assert_eq!(crc32fast::hash(&m.payload), m.header.checksum, "{topic}");
        assert_eq!(*publish_time, m.header.sent_ns, "{topic}");
        if let Some(prev) = last.insert((topic.clone(), m.header.nonce), m.header.sequence) {
            assert_eq!(m.header.sequence, prev + 1, "{topic}: a message missing");
        }
    }
    // The consensus as decoded from the recording is the consensus file's.
    let threshold = Network::load(&net.file).unwrap().scenario.filter.estimate_threshold;
    for ((scan, payload), line) in consensus_payloads(first).iter().zip(&lines) {
        assert_eq!(line["scan"], *scan);
        let aligned = labelfuse_daemon::wire::AlignedBytes::copy_from(payload);
        let view = labelfuse_daemon::wire::check_payload(&aligned).unwrap();
        let labels: Vec<serde_json::Value> = view
            .to_payload()
            .tracks
            .iter()
            .filter(|t| t.existence >= threshold)
            .map(|t| serde_json::json!(t.label))
            .collect();
        let written: Vec<serde_json::Value> = line["tracks"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| t["label"].clone())
            .collect();
        assert_eq!(labels, written, "scan {scan}");
    }
    // `view --replay run.mcap` draws what the consensus file holds.
    let run = labelfuse_view::replay::Run::read_recording(first, threshold).unwrap();
    assert_eq!(run.sensors, vec![1, 2, 3]);
    assert_eq!(run.sources, vec!["fusion/center".to_string()]);
    let center: Vec<_> = run.frames.iter().filter(|f| f.source == "fusion/center").collect();
    assert_eq!(center.len(), lines.len());
    for (frame, line) in center.iter().zip(&lines) {
        let drawn: Vec<Option<String>> = frame.tracks.iter().map(|t| t.label.clone()).collect();
        let written = labelfuse_testkit::drawn_labels(line);
        assert_eq!(drawn, written, "scan {}", frame.scan);
    }
    let scenes = labelfuse_record::read(first)
        .unwrap()
        .messages
        .iter()
        .filter(|m| m.schema == "foxglove.SceneUpdate")
        .count();
    assert_eq!(scenes, 20);
}

/// `launch --record` writes every message of the network: each sensor's
/// posteriors and the consensus, one per scan as the consensus file has
/// them, each sender's sequence numbers without a gap, every payload the
/// bytes its header's CRC was taken of, and the send time as the MCAP
/// publish time; the scene beside each consensus. The recorded posteriors
/// replayed into a fusion node alone (`replay --mcap`) give the recorded
/// consensus byte for byte, as a second recorder sees it.
#[test]
fn a_recording_holds_every_message_and_replays_to_the_same_consensus_byte_for_byte() {
    let net = TestNet::new("record", 0, 5000);
    let text = std::fs::read_to_string(&net.file).unwrap();
    std::fs::write(
        &net.file,
        text.replace("restart = \"never\"", "restart = \"never\"\nscans = 20"),
    )
    .unwrap();
    let (first, out1) = (net.path("first.mcap"), net.path("out1"));
    let o = Command::new(LABELFUSE)
        .args(["launch", "--config", net.file.to_str().unwrap(), "--quiet"])
        .args(["--out", out1.to_str().unwrap(), "--record", first.to_str().unwrap()])
        .env("RUST_LOG", "warn")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", labelfuse_testkit::output_text(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("0 missed"), "{stdout}");

    assert_recorded_as_written(&net, &first, &out1.join("center.jsonl"));

    // Replayed into the fusion node alone, recorded again.
    let (second, out2) = (net.path("second.mcap"), net.path("out2"));
    std::fs::create_dir_all(&out2).unwrap();
    let cfg = net.file.to_str().unwrap();
    // Subscribed before anything is sent: a recorder that starts late reads
    // nothing and, waiting for a first message, never ends.
    let ready = net.path("recorder-ready");
    let recorder = Command::new(LABELFUSE)
        .args([
            "record",
            "--config",
            cfg,
            "--out",
            second.to_str().unwrap(),
            "--end-after",
            "1",
            "--ready-file",
            ready.to_str().unwrap(),
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_until("the recorder's subscriptions", Duration::from_secs(20), || {
        ready.exists()
    });
    let fusion = Command::new(FUSION)
        .args(["--config", cfg, "--id", "center"])
        .args(["--out", out2.join("center.jsonl").to_str().unwrap()])
        .env("RUST_LOG", "warn")
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let replay = Command::new(LABELFUSE)
        .args([
            "replay",
            "--config",
            cfg,
            "--mcap",
            first.to_str().unwrap(),
            "--speed",
            "4",
        ])
        .output()
        .unwrap();
    assert!(replay.status.success(), "{}", labelfuse_testkit::output_text(&replay));
    let fused = fusion.wait_with_output().unwrap();
    assert!(fused.status.success(), "{}", labelfuse_testkit::output_text(&fused));
    let rec = recorder.wait_with_output().unwrap();
    assert!(rec.status.success(), "{}", labelfuse_testkit::output_text(&rec));
    let (a, b) = (consensus_payloads(&first), consensus_payloads(&second));
    assert_eq!(a.len(), 20);
    assert!(a == b, "the replayed consensus differs from the recorded one");
}

/// Found from outside: after Ctrl-C, a reader that was the last of its
/// domain left the 0666 `global_mgmt` file in /dev/shm. Each reader
/// (`view`, `listen`, `status --watch`, `record`), stopped by SIGINT on an
/// idle domain, exits 0 and leaves nothing.
#[test]
fn readers_stopped_by_ctrl_c_leave_nothing_in_dev_shm() {
    let net = TestNet::new("ctrlc", 0, 2000);
    let cfg = net.file.to_str().unwrap().to_string();
    let mcap = net.path("idle.mcap");
    let readers: [Vec<&str>; 4] = [
        vec!["view", "--config", &cfg, "--listen", "127.0.0.1:0"],
        vec!["listen", "--config", &cfg],
        vec!["status", "--config", &cfg, "--watch"],
        vec!["record", "--config", &cfg, "--out", mcap.to_str().unwrap()],
    ];
    for args in readers {
        let child = Command::new(LABELFUSE)
            .args(&args)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        // Long enough for its node and services to exist.
        std::thread::sleep(Duration::from_millis(800));
        signal(&child, libc::SIGINT);
        let mut child = child;
        let status = child.wait().unwrap();
        assert!(status.success(), "{} after SIGINT: {status}", args[0]);
        assert_eq!(net.shm_files(), Vec::<String>::new(), "left by {}", args[0]);
    }
    // The recorder finished its file: readable, with its channels and no message.
    let rec = labelfuse_record::read(&mcap).unwrap();
    assert!(rec.messages.is_empty());
    assert!(rec.network_toml.unwrap().contains("[[fusion]]"));
}

/// Found by trying: with 16 sensors following their fusion node's progress,
/// a recorder started first took the consensus service's 16th subscriber
/// slot and a sensor failed to start; `view` did the same. Both now leave
/// a service whose slots the network needs (the recorder says so in its
/// summary); the run completes.
#[test]
fn readers_never_take_a_subscriber_slot_the_network_needs() {
    let dir = tempfile::tempdir().unwrap();
    let (scenario, network) = (dir.path().join("s16.toml"), dir.path().join("n16.toml"));
    let domain = format!("lft{}_slots", std::process::id());
    let o = Command::new(LABELFUSE)
        .args([
            "generate",
            "--targets",
            "5",
            "--sensors",
            "16",
            "--scans",
            "6",
            "--period-ms",
            "0",
        ])
        .args([
            "--domain",
            &domain,
            "--out",
            scenario.to_str().unwrap(),
            "--network",
            network.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", labelfuse_testkit::output_text(&o));
    let mcap = dir.path().join("s16.mcap");
    let mut view = view_serving(network.to_str().unwrap());
    let o = Command::new(LABELFUSE)
        .args(["launch", "--config", network.to_str().unwrap(), "--quiet"])
        .args(["--record", mcap.to_str().unwrap()])
        .env("RUST_LOG", "warn")
        .output()
        .unwrap();
    signal(&view, libc::SIGINT);
    assert!(view.wait().unwrap().success());
    labelfuse_daemon::transport::remove_domain_leftovers(&domain);
    let text = labelfuse_testkit::output_text(&o);
    assert!(o.status.success(), "{text}");
    assert!(
        text.contains("not recorded: labelfuse/") && text.contains("/consensus: the network's own 16 readers"),
        "{text}"
    );
    let topics: std::collections::BTreeSet<String> = labelfuse_record::read(&mcap)
        .unwrap()
        .messages
        .into_iter()
        .map(|m| m.topic)
        .collect();
    assert!(
        topics.iter().filter(|t| t.ends_with("/posterior")).count() == 16,
        "{topics:?}"
    );
}
