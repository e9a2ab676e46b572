//! A network split over two hosts: each host is a network namespace with
//! its own /dev/shm and iceoryx2 directory (so its nodes share memory only
//! with each other), the two joined by a veth pair with test addresses
//! inside them only. Sensors 1 and 2 run on host A; sensor 3 and the fusion
//! node on host B; each host's bridge carries what crosses over Zenoh.
//!
//! Needs root and `ip netns` (CI runs as root); otherwise each test says it
//! is skipped and why. Every wait is bounded, and the namespaces are
//! deleted at the end even when a test fails.
#![allow(clippy::unwrap_used)] // test code: an unwrap is the assertion

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use labelfuse::eval::{Method, run_methods, simulate_run};
use labelfuse_daemon::network::Network;

use labelfuse_testkit::{assert_same_as_in_process, contributors, netns, read_lines};

const LABELFUSE: &str = env!("CARGO_BIN_EXE_labelfuse");

/// The two-host tests run one at a time: each starts two networks and two
/// Zenoh sessions that must link within their deadlines, and several at
/// once on a loaded 2-core machine made a handshake time out.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Scan 0's time for a paced split network: far enough ahead that both
/// hosts' bridges have linked (a second or so on a loaded machine) before
/// the first scan is due.
fn epoch_after_link() -> String {
    let now = SystemTime::now().duration_since(UNIX_EPOCH).unwrap();
    (now + Duration::from_secs(4)).as_millis().to_string()
}

/// An unpaced split network: its first scan starts as soon as the local
/// sensors publish, and a remote input's first message comes only once the
/// bridges have linked (which took over 2 s once on a loaded machine). The
/// deadline covers that; every later scan is in long before it.
const UNPACED: &str = "scan_period_ms = 0\ndeadline_ms = 10000";

/// Two network namespaces joined by a veth pair, removed on drop.
struct Hosts {
    a: String,
    b: String,
    veth_a: String,
    addr_a: String,
    addr_b: String,
    _one_at_a_time: std::sync::MutexGuard<'static, ()>,
}

impl Hosts {
    /// The pair for test `n`, or why it cannot be made here.
    fn new(n: u32) -> Result<Self, String> {
        let guard = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
        // `launch --host` runs the bridge beside `labelfuse`: its own package,
        // which `cargo test` builds with `--workspace` or after
        // `cargo build --release -p labelfuse-bridge`. CI must not skip.
        let bridge = Path::new(LABELFUSE).with_file_name("labelfuse-bridge");
        if !bridge.is_file() {
            let why = format!(
                "{} is not built (cargo build --release -p labelfuse-bridge)",
                bridge.display()
            );
            assert!(std::env::var_os("CI").is_none(), "{why}");
            return Err(why);
        }
        let tag = format!("lf{}{n}", std::process::id() % 100_000);
        let subnet = 10 + (std::process::id() % 200) as u8 + n as u8;
        let hosts = Self {
            a: format!("{tag}a"),
            b: format!("{tag}b"),
            veth_a: format!("{tag}a0"),
            addr_a: format!("10.97.{subnet}.1"),
            addr_b: format!("10.97.{subnet}.2"),
            _one_at_a_time: guard,
        };
        let veth_b = format!("{tag}b0");
        netns::make_pair(
            [&hosts.a, &hosts.b],
            [&hosts.veth_a, &veth_b],
            [&hosts.addr_a, &hosts.addr_b],
        )?;
        Ok(hosts)
    }

    /// `labelfuse args…` on host `ns`, with its own /dev/shm, iceoryx2
    /// directory and temporary directory (`tmp`, for the nodes' claims).
    fn labelfuse(&self, ns: &str, tmp: &Path, args: &[&str]) -> Command {
        std::fs::create_dir_all(tmp).unwrap();
        let mut c = netns::host_shell(ns, "exec \"$0\" \"$@\"");
        c.arg(LABELFUSE)
            .args(args)
            .env("TMPDIR", tmp)
            // LF_TEST_LOG (say `info,zenoh_transport=debug`) puts more of the
            // hosts' logs into a failing case's message.
            .env("RUST_LOG", std::env::var("LF_TEST_LOG").unwrap_or("warn".into()))
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        c
    }

    /// Takes host A's end of the link down or up.
    fn link(&self, up: bool) {
        let state = if up { "up" } else { "down" };
        netns::ip(&["-n", &self.a, "link", "set", &self.veth_a, state]).unwrap();
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        netns::delete([&self.a, &self.b]);
    }
}

/// A network key (32 bytes, mode 0600) in `dir`, every byte `byte`.
fn key_file(dir: &Path, byte: u8) {
    use std::os::unix::fs::PermissionsExt;
    let key = dir.join("network.key");
    std::fs::write(&key, [byte; 32]).unwrap();
    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o600)).unwrap();
}

/// The split scenario-2 network: sensors 1 and 2 on A, sensor 3 and the
/// fusion node `center` on B, B connecting to A's endpoint.
fn split_network(dir: &Path, hosts: &Hosts, keys: &str) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let scenario = labelfuse_testkit::bundled("config/scenarios/scenario2.toml");
    let text = format!(
        r#"name = "s2split"
scenario = "{}"
restart = "never"
domain = "lfhosts_"
{keys}

[[hosts]]
name = "A"
listen = ["tcp/{}:7447"]

[[hosts]]
name = "B"
connect = ["tcp/{}:7447"]

[[sensors]]
id = 1
host = "A"
[[sensors]]
id = 2
host = "A"
[[sensors]]
id = 3
host = "B"

[[fusion]]
id = "center"
sensors = [1, 2, 3]
host = "B"
"#,
        scenario.display(),
        hosts.addr_a,
        hosts.addr_a
    );
    let file = dir.join("net.toml");
    std::fs::write(&file, text).unwrap();
    file
}

/// Waits for a child at most `bound`, killing it after.
fn finish(mut child: Child, bound: Duration) -> Output {
    let end = Instant::now() + bound;
    while child.try_wait().unwrap().is_none() && Instant::now() < end {
        std::thread::sleep(Duration::from_millis(20));
    }
    if child.try_wait().unwrap().is_none() {
        let _ = child.kill();
    }
    child.wait_with_output().unwrap()
}

fn text(o: &Output) -> String {
    format!(
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// Starts both hosts' `launch` (B first: it connects to A) and waits for
/// both; `during` runs while they do, given host B's `launch` pid.
fn run_split(hosts: &Hosts, dir: &Path, net: &Path, extra: &[&str], during: impl FnOnce(u32)) -> (Output, Output) {
    run_hosts(hosts, dir, [net, net], extra, during)
}

/// [`run_split`] with each host's own copy of the network file (A's, B's).
fn run_hosts(
    hosts: &Hosts,
    dir: &Path,
    nets: [&Path; 2],
    extra: &[&str],
    during: impl FnOnce(u32),
) -> (Output, Output) {
    let launch = |ns: &str, host: &str| {
        let out = dir.join(format!("out{host}"));
        let cfg = nets[usize::from(host == "B")].to_str().unwrap();
        let mut args = vec![
            "launch",
            "--config",
            cfg,
            "--host",
            host,
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        hosts
            .labelfuse(ns, &dir.join(format!("tmp{host}")), &args)
            .spawn()
            .unwrap()
    };
    let b = launch(&hosts.b, "B");
    let a = launch(&hosts.a, "A");
    during(b.id());
    let a = finish(a, Duration::from_secs(60));
    let b = finish(b, Duration::from_secs(60));
    (a, b)
}

/// Around an outage of host A: the scans fused from sensor 3 alone, and
/// the scans after the last of them fused from all three again.
fn fused_around(lines: &[serde_json::Value]) -> (Vec<u64>, Vec<u64>) {
    let scan = |l: &serde_json::Value| l["scan"].as_u64().unwrap();
    let alone: Vec<u64> = lines
        .iter()
        .filter(|l| contributors(l) == ["sensor/3"])
        .map(scan)
        .collect();
    let rejoined = match alone.last() {
        Some(&last) => lines
            .iter()
            .filter(|l| scan(l) > last && contributors(l).len() == 3)
            .map(scan)
            .collect(),
        None => Vec::new(),
    };
    (alone, rejoined)
}

macro_rules! hosts_or_skip {
    ($n:expr) => {
        match Hosts::new($n) {
            Ok(h) => h,
            Err(why) => {
                eprintln!("skipped: {why}");
                return;
            }
        }
    };
}

/// Split over two hosts, the unpaced scenario-2 network gives exactly the
/// consensus of the in-process evaluation (so, of one host), to 1e-9, every
/// scan fused from all three sensors; the sensors on A follow the fusion
/// node's progress across the link (a window of 16 scans makes them wait
/// for it), and nothing is refused on the way: the messages keep their MAC
/// end to end (the network has a key).
#[test]
fn a_network_split_over_two_hosts_fuses_as_on_one() {
    let hosts = hosts_or_skip!(0);
    let dir = tempfile::tempdir().unwrap();
    key_file(dir.path(), 7);
    let keys = format!("{UNPACED}\nscan_window = 16\nauth_key_file = \"network.key\"");
    let keys = keys.as_str();
    let net = split_network(dir.path(), &hosts, keys);
    let network = Network::load(&net).unwrap();
    let t0 = Instant::now();
    let (a, b) = run_split(&hosts, dir.path(), &net, &[], |_| {});
    eprintln!("split run: {:.2} s", t0.elapsed().as_secs_f64());
    assert!(a.status.success(), "host A: {}", text(&a));
    assert!(b.status.success(), "host B: {}", text(&b));
    let lines = read_lines(&dir.path().join("outB/center.jsonl"));
    assert_eq!(lines.len(), 65, "{}", text(&b));
    assert!(lines.iter().all(|l| contributors(l).len() == 3), "{}", text(&b));
    assert_same_as_in_process(&lines, &expected(&network));
    // Host A has no fusion node: it writes no consensus.
    assert!(!dir.path().join("outA/center.jsonl").exists());
    // Every posterior crossed (and some statistics), none refused.
    let (ta, tb) = (text(&a), text(&b));
    let count = |t: &str, after: &str| -> u64 {
        let at = t.find(after).unwrap_or_else(|| panic!("no {after:?} in {t}")) + after.len();
        t[at..]
            .split_whitespace()
            .next()
            .unwrap()
            .trim_end_matches(',')
            .parse()
            .unwrap()
    };
    assert!(count(&ta, "bridge A:") >= 130, "{ta}");
    assert!(count(&tb, "messages sent,") >= 130, "{tb}");
    assert!(
        tb.contains("KiB), 0 refused") && ta.contains("KiB), 0 refused"),
        "{ta}\n{tb}"
    );
}

/// A cut link (host A's end down for 3 s, longer than the bridges' 2 s
/// lease) is a dead pair of sensors to the fusion node: the scans go on,
/// fused from sensor 3 alone within their deadline; the bridges report the
/// other host unreachable, then reachable again once the link is back, and
/// the scans are fused from all three again. Paced at 100 ms, both hosts
/// with the same scan-0 time; 160 scans, so that on a loaded machine (where
/// the cut came at scan 23 and `status` took seconds) the run still has
/// tens of scans left once the bridges have linked again.
#[test]
fn a_cut_link_is_fused_around_and_rejoined() {
    let hosts = hosts_or_skip!(1);
    let dir = tempfile::tempdir().unwrap();
    let net = split_network(
        dir.path(),
        &hosts,
        "scan_period_ms = 100\ndeadline_ms = 60\nscans = 160",
    );
    let epoch = epoch_after_link();
    let consensus = dir.path().join("outB/center.jsonl");
    let tmp_b = dir.path().join("tmpB");
    let mut status = (String::new(), String::new());
    let (a, b) = run_split(&hosts, dir.path(), &net, &["--epoch-ms", &epoch], |pid_b| {
        // `status` on host B, in its network and its shared memory.
        let status_b = || {
            let o = Command::new("nsenter")
                .args(["-t", &pid_b.to_string(), "-m", "-n", LABELFUSE, "status", "--config"])
                .arg(&net)
                .args(["--host", "B"])
                .env("TMPDIR", &tmp_b)
                .output()
                .unwrap();
            text(&o)
        };
        // Cut after scan 10 has been fused from every sensor.
        let end = Instant::now() + Duration::from_secs(20);
        while Instant::now() < end
            && read_lines(&consensus)
                .iter()
                .filter(|l| l["scan"].as_u64() >= Some(10))
                .count()
                == 0
        {
            std::thread::sleep(Duration::from_millis(20));
        }
        status.0 = status_b();
        hosts.link(false);
        std::thread::sleep(Duration::from_millis(1500));
        // `status` takes 1.2 s, so it ends past its 2.5 s staleness.
        status.1 = status_b();
        std::thread::sleep(Duration::from_millis(300));
        hosts.link(true);
    });
    let (ta, tb) = (text(&a), text(&b));
    assert!(b.status.success(), "host B: {tb}");
    assert!(a.status.success(), "host A: {ta}");
    let lines = read_lines(&consensus);
    assert_eq!(lines.len(), 160, "{tb}");
    let (alone, rejoined) = fused_around(&lines);
    assert!(alone.len() >= 5, "scans fused from sensor 3 alone: {alone:?}\n{tb}");
    assert!(alone.iter().all(|&k| k > 10), "{alone:?}");
    assert!(
        rejoined.len() >= 5,
        "scans fused from all three after the cut: {rejoined:?}\n{tb}"
    );
    // `status` on B knows host A's sensors by the statistics the bridge
    // carries: running before the cut, unreachable during it.
    let state = |table: &str, node: &str| {
        let row = table.lines().find(|l| l.trim_start().starts_with(node));
        row.map(|r| r.split_whitespace().nth(2).unwrap_or("").to_string())
    };
    let (before, during) = &status;
    for node in ["sensor/1", "sensor/2"] {
        assert_eq!(state(before, node).as_deref(), Some("running"), "{before}");
        assert_eq!(state(during, node).as_deref(), Some("unreachable"), "{during}");
    }
    assert_eq!(state(during, "fusion/center").as_deref(), Some("running"), "{during}");
    let (lost, back) = (tb.find("host unreachable"), tb.find("host reachable again"));
    assert!(
        lost.is_some() && back > lost,
        "the partition and its end are reported: {tb}"
    );
    for line in tb.lines().chain(ta.lines()).filter(|l| l.starts_with("bridge ")) {
        eprintln!("{line}");
    }
}

/// A host whose messages do not carry the network's MAC (its key differs)
/// is refused at the other host's bridge, message by message, as a forged
/// shared-memory message would be at a node: the fusion node never sees
/// them and fuses sensor 3 alone, every scan.
#[test]
fn a_host_with_another_key_is_refused_at_the_bridge() {
    let hosts = hosts_or_skip!(2);
    let dir = tempfile::tempdir().unwrap();
    let keys = "scan_period_ms = 0\ndeadline_ms = 100\nscans = 12\nauth_key_file = \"network.key\"";
    let (da, db) = (dir.path().join("a"), dir.path().join("b"));
    let (na, nb) = (split_network(&da, &hosts, keys), split_network(&db, &hosts, keys));
    key_file(&da, 1);
    key_file(&db, 2);
    let (a, b) = run_hosts(&hosts, dir.path(), [&na, &nb], &[], |_| {});
    let (ta, tb) = (text(&a), text(&b));
    assert!(b.status.success(), "host B: {tb}");
    let lines = read_lines(&dir.path().join("outB/center.jsonl"));
    assert_eq!(lines.len(), 12, "{tb}");
    assert!(lines.iter().all(|l| contributors(l) == ["sensor/3"]), "{tb}");
    assert!(tb.contains("refused a message from another host"), "{tb}");
    // Its posteriors (24) and its statistics, every one.
    assert!(tb.contains(" 0 received (largest 0.0 KiB), "), "{tb}\n{ta}");
    // Logged the first ten times, then at powers of two, with the total.
    let refused: u64 = tb
        .lines()
        .find_map(|l| l.strip_prefix("bridge B: "))
        .and_then(|l| l.split(" refused, ").next())
        .and_then(|t| t.rsplit(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no refusal count in {tb}"));
    let logged = tb.matches("refused a message from another host").count() as u64;
    assert!(refused >= 24, "{tb}");
    assert!(
        logged <= 10 + u64::from(refused.ilog2()),
        "{logged} lines for {refused} refusals: {tb}"
    );
}

/// Environment of [`rogue_zenoh_peer`], the test binary run again inside a
/// namespace: the endpoint it listens on, the network's name and key file.
const ROGUE: [&str; 3] = ["LF_ROGUE_LISTEN", "LF_ROGUE_NETWORK", "LF_ROGUE_KEY"];

/// Not a test of its own: with [`ROGUE`] set, a Zenoh peer listening where
/// host A's bridge would, that replays sensor 1's messages "of an earlier
/// run" (signed with the network's key, sent a minute ago, a confident
/// phantom at (500, 500)) for 12 s, as captured `tcp/` traffic would be.
#[test]
fn rogue_zenoh_peer() {
    use labelfuse_daemon::transport::{self as ipc, MessageHeader};
    use labelfuse_daemon::wire::{self, FORMAT_VERSION, Payload, SenderKind, WireComponent, WireTrack};
    use zenoh::Wait;
    let [Ok(listen), Ok(network), Ok(key)] = ROGUE.map(std::env::var) else {
        return;
    };
    let key: wire::AuthKey = std::fs::read(key).unwrap().try_into().unwrap();
    let mut config = zenoh::Config::default();
    for (k, v) in [
        ("mode", "\"peer\"".to_string()),
        ("listen/endpoints", format!("[\"{listen}\"]")),
        ("scouting/multicast/enabled", "false".to_string()),
    ] {
        config.insert_json5(k, &v).unwrap();
    }
    let session = zenoh::open(config).wait().unwrap();
    let publisher = session
        .declare_publisher(ipc::sensor_service(&network, 1))
        .wait()
        .unwrap();
    let name = |s: &str| {
        let mut b = [0u8; wire::NAME_LEN];
        b[..s.len()].copy_from_slice(s.as_bytes());
        b
    };
    let cov = std::array::from_fn(|k| if k % 5 == 0 { 4.0 } else { 0.0 });
    let phantom = Payload {
        tracks: vec![WireTrack {
            label: [0, 0],
            existence: 0.99,
            components: vec![WireComponent {
                weight: 1.0,
                mean: [500.0, 500.0, 0.0, 0.0],
                cov,
            }],
            sources: vec![],
        }],
        ..Payload::default()
    };
    let (bytes, checksum) = wire::encode_to_vec(&phantom);
    let end = Instant::now() + Duration::from_secs(12);
    let mut sent = 0u64;
    while Instant::now() < end {
        for scan in 2..65u32 {
            let mut h = MessageHeader {
                version: FORMAT_VERSION,
                kind: SenderKind::Sensor as u32,
                network: name(&network),
                sender: name("1"),
                scan,
                checksum,
                scan_time: f64::from(scan),
                payload_len: bytes.len() as u64,
                sent_ns: ipc::unix_ns() - 60_000_000_000,
                nonce: 7,
                sequence: u64::from(scan) + 1,
                mac: [0; 32],
            };
            h.mac = wire::mac(&key, &h.to_header(), &bytes);
            publisher.put([&h.to_le_bytes()[..], &bytes].concat()).wait().unwrap();
            sent += 1;
            std::thread::sleep(Duration::from_millis(5));
        }
    }
    eprintln!("rogue: {sent} replayed messages put");
}

/// Found from outside: a Zenoh peer without the key, replaying captured
/// `tcp/` traffic of an earlier run of the same keyed network, had all 65
/// scans fused from the replay, and `launch` exited 0. Here a rogue peer
/// takes host A's place and replays sensor 1's signed messages of a minute
/// ago: host B's bridge refuses every one that reaches it as sent before it
/// subscribed, and B's consensus is its sensor 3 alone.
#[test]
fn an_earlier_runs_traffic_replayed_by_a_zenoh_peer_is_refused() {
    let hosts = hosts_or_skip!(7);
    let dir = tempfile::tempdir().unwrap();
    let keys = "scan_period_ms = 100\ndeadline_ms = 50\nscans = 40\nauth_key_file = \"network.key\"";
    let net = split_network(dir.path(), &hosts, keys);
    key_file(dir.path(), 5);
    let mut rogue = netns::host_shell(&hosts.a, "exec \"$0\" \"$@\"");
    rogue
        .arg(std::env::current_exe().unwrap())
        .args(["--exact", "rogue_zenoh_peer", "--nocapture"])
        .env(ROGUE[0], format!("tcp/{}:7447", hosts.addr_a))
        .env(ROGUE[1], "s2split")
        .env(ROGUE[2], dir.path().join("network.key"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let rogue = rogue.spawn().unwrap();
    let epoch = epoch_after_link();
    let out = dir.path().join("outB");
    let b = hosts
        .labelfuse(
            &hosts.b,
            &dir.path().join("tmpB"),
            &[
                "launch",
                "--config",
                net.to_str().unwrap(),
                "--host",
                "B",
                "--quiet",
                "--out",
                out.to_str().unwrap(),
                "--epoch-ms",
                &epoch,
            ],
        )
        .spawn()
        .unwrap();
    let b = finish(b, Duration::from_secs(60));
    let r = finish(rogue, Duration::from_secs(30));
    let (tb, tr) = (text(&b), text(&r));
    assert!(tr.contains("replayed messages put"), "the rogue did not run: {tr}");
    assert!(b.status.success(), "host B: {tb}");
    let lines = read_lines(&out.join("center.jsonl"));
    assert_eq!(lines.len(), 40, "{tb}");
    assert!(lines.iter().all(|l| contributors(l) == ["sensor/3"]), "{tb}");
    assert!(tb.contains("a replayed message (of an earlier run?)"), "{tb}");
    assert!(tb.contains(" 0 received (largest 0.0 KiB), "), "{tb}");
}

/// A chain split over the hosts: `left` on A fuses sensors 1 and 2, `top`
/// on B fuses sensor 3 with `left`'s consensus, which crosses. `top` gives
/// the same consensus, to 1e-9, as the same chain on one host.
#[test]
fn a_chain_split_over_two_hosts_fuses_as_on_one() {
    let hosts = hosts_or_skip!(6);
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let net = split_network(d, &hosts, UNPACED);
    let split = std::fs::read_to_string(&net).unwrap().replace(
        "[[fusion]]\nid = \"center\"\nsensors = [1, 2, 3]\nhost = \"B\"\n",
        "[[fusion]]\nid = \"left\"\nsensors = [1, 2]\nhost = \"A\"\n\n\
         [[fusion]]\nid = \"top\"\nsensors = [3]\nfusion_inputs = [\"left\"]\nhost = \"B\"\n",
    );
    assert!(split.contains("id = \"top\""));
    std::fs::write(&net, &split).unwrap();
    let (a, b) = run_split(&hosts, d, &net, &[], |_| {});
    assert!(a.status.success(), "host A: {}", text(&a));
    assert!(b.status.success(), "host B: {}\nhost A: {}", text(&b), text(&a));
    // The same network without its hosts, on host A alone.
    let one: String = split
        .split("\n\n")
        .filter(|block| !block.starts_with("[[hosts]]"))
        .flat_map(|block| block.lines().chain([""]))
        .filter(|l| !l.starts_with("host = "))
        .map(|l| format!("{l}\n"))
        .collect();
    let one_file = d.join("one.toml");
    std::fs::write(&one_file, one).unwrap();
    let out = d.join("outOne");
    let args = [
        "launch",
        "--config",
        one_file.to_str().unwrap(),
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ];
    let single = finish(
        hosts.labelfuse(&hosts.a, &d.join("tmpOne"), &args).spawn().unwrap(),
        Duration::from_secs(60),
    );
    assert!(single.status.success(), "one host: {}", text(&single));
    let (split_top, one_top) = (
        read_lines(&d.join("outB/top.jsonl")),
        read_lines(&out.join("top.jsonl")),
    );
    assert_eq!(split_top.len(), 65, "{}", text(&b));
    assert_eq!(one_top.len(), 65, "{}", text(&single));
    // Everything but the wall-clock latency.
    let fused = |line: &serde_json::Value| {
        let mut line = line.clone();
        line.as_object_mut().unwrap().remove("latency_us");
        line
    };
    for (k, (x, y)) in split_top.iter().zip(&one_top).enumerate() {
        assert_eq!(contributors(x), ["sensor/3", "fusion/left"], "scan {k}");
        assert!(same_numbers(&fused(x), &fused(y), 1e-9), "scan {k}:\n{x}\n{y}");
    }
}

/// `a` and `b` have the same shape and strings, and numbers within `tol`
/// (relative to the larger, or absolute below 1).
fn same_numbers(a: &serde_json::Value, b: &serde_json::Value, tol: f64) -> bool {
    use serde_json::Value::*;
    match (a, b) {
        (Number(x), Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            (x - y).abs() <= tol * x.abs().max(y.abs()).max(1.0)
        }
        (Array(x), Array(y)) => x.len() == y.len() && x.iter().zip(y).all(|(x, y)| same_numbers(x, y, tol)),
        (Object(x), Object(y)) => {
            x.len() == y.len() && x.iter().all(|(k, v)| y.get(k).is_some_and(|w| same_numbers(v, w, tol)))
        }
        _ => a == b,
    }
}

/// The bridges' link over QUIC: the same consensus as on one host.
#[test]
fn the_link_between_hosts_can_be_quic() {
    let hosts = hosts_or_skip!(5);
    let Some((lines, b, network)) = encrypted_link(&hosts, "quic/", false) else {
        return;
    };
    assert_eq!(
        lines.iter().filter(|l| contributors(l).len() == 3).count(),
        20,
        "{}",
        text(&b)
    );
    assert_same_as_in_process(&lines, &expected(&network)[..lines.len()]);
}

/// The bridges' link over TLS. Zenoh 1.10's TLS link uses its stream from
/// two threads without a lock (eclipse-zenoh/zenoh#2557): in a few runs in
/// a hundred a write fails, the link drops and host B reconnects within
/// milliseconds, and what was in flight is lost (unpaced, that was every
/// later message of host A). Paced, that is a scan or two fused without
/// host A, so the test asks for most scans from all three, equality before
/// the first that is not, and both bridges alive.
#[test]
fn the_link_between_hosts_can_be_tls() {
    let hosts = hosts_or_skip!(3);
    let Some((lines, b, network)) = encrypted_link(&hosts, "tls/", true) else {
        return;
    };
    let whole = lines.iter().filter(|l| contributors(l).len() == 3).count();
    assert!(whole >= 15, "{whole} of 20 scans from all three: {}", text(&b));
    let agree = lines.iter().take_while(|l| contributors(l).len() == 3).count();
    assert_same_as_in_process(&lines[..agree], &expected(&network)[..agree]);
}

/// The in-process GCI-LSM consensus of the network's scenario, run 0.
fn expected(network: &Network) -> Vec<Vec<labelfuse::types::Estimate>> {
    let data = simulate_run(&network.scenario, 0);
    let mut all = run_methods(&network.scenario, &data, &[Method::GciLsm], 0, false).unwrap();
    all.methods.remove(&Method::GciLsm).unwrap()
}

/// A test CA (`ca.crt`, `ca.key`) and host A's key and certificate for
/// `addr`, signed by it (`a.key`, `a.crt`), made in `d` by `openssl`; false
/// where it cannot.
fn test_certificates(d: &Path, addr: &str) -> bool {
    let openssl = |args: &[&str]| {
        let o = Command::new("openssl").args(args).current_dir(d).output();
        o.is_ok_and(|o| o.status.success())
    };
    let san = format!("subjectAltName=IP:{}", addr);
    openssl(&[
        "req",
        "-x509",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-days",
        "1",
        "-subj",
        "/CN=test CA",
        "-keyout",
        "ca.key",
        "-out",
        "ca.crt",
    ]) && openssl(&[
        "req",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-subj",
        "/CN=host A",
        "-keyout",
        "a.key",
        "-out",
        "a.csr",
    ]) && {
        std::fs::write(d.join("a.ext"), &san).unwrap();
        openssl(&[
            "x509",
            "-req",
            "-in",
            "a.csr",
            "-CA",
            "ca.crt",
            "-CAkey",
            "ca.key",
            "-CAcreateserial",
            "-days",
            "1",
            "-extfile",
            "a.ext",
            "-out",
            "a.crt",
        ])
    }
}

/// The split network over `protocol` (`tls/` or `quic/`), 20 scans paced
/// at 100 ms or unpaced, from the
/// Zenoh config file each host names (`zenoh_config`): host A listens with
/// a certificate for its address, signed by a test CA that host B trusts.
/// Host B's consensus lines, its `launch` output, and the network. Needs
/// `openssl` to make the certificates (skips otherwise).
fn encrypted_link(hosts: &Hosts, protocol: &str, paced: bool) -> Option<(Vec<serde_json::Value>, Output, Network)> {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    if !test_certificates(d, &hosts.addr_a) {
        eprintln!("skipped: openssl could not make the test certificates");
        return None;
    }
    let path = |f: &str| d.join(f).display().to_string();
    std::fs::write(
        d.join("zenoh-a.json5"),
        format!(
            "{{ transport: {{ link: {{ tls: {{ listen_private_key: \"{}\", listen_certificate: \"{}\" }} }} }} }}",
            path("a.key"),
            path("a.crt")
        ),
    )
    .unwrap();
    std::fs::write(
        d.join("zenoh-b.json5"),
        format!(
            "{{ transport: {{ link: {{ tls: {{ root_ca_certificate: \"{}\" }} }} }} }}",
            path("ca.crt")
        ),
    )
    .unwrap();
    let keys = if paced {
        "scan_period_ms = 100\ndeadline_ms = 60\nscans = 20".to_string()
    } else {
        format!("{UNPACED}\nscans = 20")
    };
    let net = split_network(d, hosts, &keys);
    let text_tls = std::fs::read_to_string(&net)
        .unwrap()
        .replace("tcp/", protocol)
        .replace("name = \"A\"\n", "name = \"A\"\nzenoh_config = \"zenoh-a.json5\"\n")
        .replace("name = \"B\"\n", "name = \"B\"\nzenoh_config = \"zenoh-b.json5\"\n");
    std::fs::write(&net, text_tls).unwrap();
    let network = Network::load(&net).unwrap();
    let epoch = epoch_after_link();
    let args: &[&str] = if paced { &["--epoch-ms", &epoch] } else { &[] };
    let (a, b) = run_split(hosts, d, &net, args, |_| {});
    assert!(a.status.success(), "host A: {}", text(&a));
    assert!(b.status.success(), "host B: {}", text(&b));
    let bridges_alive = |o: &Output, h: &str| {
        text(o)
            .lines()
            .any(|l| l.trim_start().starts_with(&format!("bridge/{h}")) && l.contains("exit code 0 (restarts: 0)"))
    };
    assert!(
        bridges_alive(&a, "A") && bridges_alive(&b, "B"),
        "{}\n{}",
        text(&a),
        text(&b)
    );
    let lines = read_lines(&d.join("outB/center.jsonl"));
    assert_eq!(lines.len(), 20, "{}", text(&b));
    Some((lines, b, network))
}

/// Host A's bridge killed (SIGKILL) is restarted by `launch` (restart =
/// "on-failure"): meanwhile the scans are fused from sensor 3 alone, and
/// once the new bridge has rejoined, from all three again.
#[test]
fn a_killed_bridge_is_restarted_and_rejoins() {
    let hosts = hosts_or_skip!(4);
    let dir = tempfile::tempdir().unwrap();
    let net = split_network(dir.path(), &hosts, "scan_period_ms = 100\ndeadline_ms = 60\nscans = 80");
    let file = std::fs::read_to_string(&net)
        .unwrap()
        .replace("restart = \"never\"", "restart = \"on-failure\"");
    std::fs::write(&net, file).unwrap();
    let epoch = epoch_after_link();
    let consensus = dir.path().join("outB/center.jsonl");
    let pattern = format!("bridge --config {} --host A", net.display());
    let (a, b) = run_split(&hosts, dir.path(), &net, &["--epoch-ms", &epoch], |_| {
        let end = Instant::now() + Duration::from_secs(20);
        while Instant::now() < end && read_lines(&consensus).len() <= 10 {
            std::thread::sleep(Duration::from_millis(20));
        }
        // A bridge ignores SIGPIPE: a peer's closed socket is an error to
        // handle, not its death (`labelfuse` restores SIGPIPE's default for
        // its other commands).
        let pids = Command::new("pgrep").args(["-f", &pattern]).output().unwrap();
        let pid = String::from_utf8_lossy(&pids.stdout).lines().next().map(str::to_owned);
        let status = std::fs::read_to_string(format!("/proc/{}/status", pid.expect("host A's bridge"))).unwrap();
        let ignored = status.lines().find_map(|l| l.strip_prefix("SigIgn:")).unwrap();
        let ignored = u64::from_str_radix(ignored.trim(), 16).unwrap();
        assert!(ignored & (1 << (libc::SIGPIPE - 1)) != 0, "SigIgn {ignored:x}");
        let killed = Command::new("pkill").args(["-KILL", "-f", &pattern]).status().unwrap();
        assert!(killed.success(), "no bridge of host A to kill");
    });
    let (ta, tb) = (text(&a), text(&b));
    assert!(b.status.success(), "host B: {tb}");
    // Host A's run completed, and its launch names the kill all the same.
    assert!(!a.status.success(), "host A: {ta}");
    assert!(
        ta.contains(
            "nodes that failed during the run: bridge/A (killed by signal 9; restarted 1 time(s), then completed)"
        ),
        "{ta}"
    );
    assert!(
        ta.contains("killed by signal 9") && ta.contains("(restarts: 1)"),
        "{ta}"
    );
    // Host B's bridge outlived its peer's death.
    assert!(
        tb.lines()
            .any(|l| l.trim_start().starts_with("bridge/B") && l.contains("exit code 0 (restarts: 0)")),
        "{tb}"
    );
    let lines = read_lines(&consensus);
    assert_eq!(lines.len(), 80, "{tb}");
    let (alone, rejoined) = fused_around(&lines);
    assert!(!alone.is_empty() && alone.iter().all(|&k| k >= 10), "{alone:?}\n{tb}");
    let rejoined = rejoined.len();
    assert!(rejoined >= 5, "{rejoined} scans from all three after the restart\n{tb}");
}

/// The ring of eight with no centre, split over the hosts: sensors 1 to 4
/// on A, 5 to 8 on B, so that edges 4–5 and 8–1 cross. Each node's round
/// messages cross as posteriors do, and every node of both hosts writes
/// exactly its in-process consensus (to 1e-9), each scan from itself and
/// its two neighbours (paced, with a round deadline no round misses).
#[test]
fn a_consensus_ring_split_over_two_hosts_gives_the_in_process_consensus() {
    let hosts = hosts_or_skip!(7);
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let scenario = labelfuse_testkit::bundled("config/scenarios/ring8.toml");
    let mut text_of_net = std::fs::read_to_string(labelfuse_testkit::bundled("config/networks/ring8.toml"))
        .unwrap()
        .replace(
            "\"../scenarios/ring8.toml\"",
            &format!("{:?}", scenario.display().to_string()),
        )
        .replace("round_deadline_ms = 50 ", "round_deadline_ms = 2000 ")
        .replace("domain = \"labelfuse_ring8_\"", "domain = \"lfring_\"");
    for id in 1..=8 {
        let host = if id <= 4 { "A" } else { "B" };
        text_of_net = text_of_net.replace(&format!("id = {id}\n"), &format!("id = {id}\nhost = \"{host}\"\n"));
    }
    text_of_net.push_str(&format!(
        "\n[[hosts]]\nname = \"A\"\nlisten = [\"tcp/{}:7447\"]\n\n[[hosts]]\nname = \"B\"\nconnect = [\"tcp/{}:7447\"]\n",
        hosts.addr_a, hosts.addr_a
    ));
    assert!(text_of_net.contains("round_deadline_ms = 2000 ") && text_of_net.contains("host = \"B\""));
    let net = d.join("ring.toml");
    std::fs::write(&net, &text_of_net).unwrap();
    let network = Network::load(&net).unwrap();
    let epoch = epoch_after_link();
    let (a, b) = run_split(&hosts, d, &net, &["--epoch-ms", &epoch], |_| {});
    assert!(a.status.success(), "host A: {}\nhost B: {}", text(&a), text(&b));
    assert!(b.status.success(), "host B: {}\nhost A: {}", text(&b), text(&a));
    let data = simulate_run(&network.scenario, 0);
    for id in 1..=8u32 {
        let host = if id <= 4 { "A" } else { "B" };
        let lines = read_lines(&d.join(format!("out{host}/{id}.jsonl")));
        assert_eq!(
            lines.len(),
            40,
            "node {id} on {host}: {}",
            text(if id <= 4 { &a } else { &b })
        );
        assert!(lines.iter().all(|l| contributors(l).len() == 3), "node {id}");
        let method = Method::Consensus(id);
        let mut want = run_methods(&network.scenario, &data, &[method], 0, false).unwrap();
        assert_same_as_in_process(&lines, &want.methods.remove(&method).unwrap());
    }
}
