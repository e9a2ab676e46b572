//! One-way latency of a posterior between two hosts (`labelfuse-bridge`):
//! from the sensor's send on host A to the message checked in a
//! subscriber's hands on host B, through both hosts' bridges and Zenoh
//! over TCP. The hosts are two network namespaces joined by a veth pair,
//! each with its own /dev/shm and iceoryx2 directory, as in `crates/cli/tests/hosts.rs`.
//!
//! Two sizes: scenario 2's posterior (4.7 KB) and a synthetic one of about
//! 1 MB. One message every 20 ms (4.7 KB) or 50 ms (1 MB), far longer than
//! the latency, so the figures carry no queueing; the same path within
//! host A (shared memory, no bridge) is measured first, at the same pace.
//! The machine is otherwise idle: this is the bridges' cost, not a
//! network's under load (see the bridges' exit lines of `labelfuse launch
//! --host` for that). The pace matters: every hop is a thread's wake-up,
//! slower from an idle CPU than from a busy one.
//!
//! Needs root and `ip netns`; otherwise it says why and exits. Run with
//! `cargo bench -p labelfuse-bridge --bench hosts`; `-- --quick` sends fewer
//! messages, `-- --period-ms N` spaces the 4.7 KB messages N ms apart, and
//! `LABELFUSE_BRIDGE=path` measures another build's `labelfuse-bridge`.
#![allow(clippy::unwrap_used)] // test code: an unwrap is the assertion

use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

use labelfuse::types::Track;
use labelfuse_daemon::transport::{self as ipc, Inlet, Outlet, unix_ns};
use labelfuse_daemon::wire::{self, Posterior, SenderKind};

use labelfuse_testkit::netns;
use labelfuse_testkit::posteriors::{scenario2_posterior, synthetic};

/// The `labelfuse-bridge` measured: this build's, or another
/// build's (`LABELFUSE_BRIDGE=path`, to compare two builds on one machine).
fn bridge() -> String {
    std::env::var("LABELFUSE_BRIDGE").unwrap_or_else(|_| env!("CARGO_BIN_EXE_labelfuse-bridge").into())
}
const NET: &str = "hbench";
const DOMAIN: &str = "lfhbench_";
const SERVICE: &str = "labelfuse/hbench/sensor/1/posterior";
const MAX: u64 = 4 << 20;

/// The bench's options: `--quick`, `--period-ms N`.
struct Options {
    quick: bool,
    period_ms: u64,
}

impl Options {
    fn parse(args: &[String]) -> Self {
        let period_ms = args
            .iter()
            .position(|a| a == "--period-ms")
            .map(|i| {
                args.get(i + 1)
                    .and_then(|v| v.parse().ok())
                    .expect("--period-ms takes a number of ms")
            })
            .unwrap_or(20);
        Self {
            quick: args.iter().any(|a| a == "--quick"),
            period_ms,
        }
    }

    /// The same options, for a role's command line.
    fn args(&self) -> String {
        format!(
            "{} --period-ms {}",
            if self.quick { "--quick" } else { "" },
            self.period_ms
        )
    }
}

/// The two sizes: (name, posterior, period between messages).
fn sizes(o: &Options) -> Vec<(&'static str, Vec<Track>, Duration)> {
    vec![
        ("scenario 2", scenario2_posterior(), Duration::from_millis(o.period_ms)),
        ("synthetic", synthetic(600, 10), Duration::from_millis(50)),
    ]
}

fn messages(quick: bool) -> [usize; 2] {
    if quick { [100, 20] } else { [1000, 200] }
}

/// Host A: publishes every size's messages once a remote reader is there.
fn publisher(o: &Options) {
    let node = ipc::create_node(DOMAIN, "bench-pub").unwrap();
    let sizes = sizes(o);
    let len = sizes
        .iter()
        .map(|(_, t, _)| wire::encoded_len(&Posterior(t)))
        .max()
        .unwrap();
    let outlet = Outlet::new(&node, SERVICE, NET, SenderKind::Sensor, "1", len, None).unwrap();
    let end = Instant::now() + Duration::from_secs(20);
    while outlet.subscribers() < 1 {
        assert!(Instant::now() < end, "no reader on host B within 20 s");
        std::thread::sleep(Duration::from_millis(5));
    }
    // The route is up end to end once the bridge here subscribes; give
    // Zenoh's declarations a moment to settle on both sides.
    std::thread::sleep(Duration::from_millis(300));
    for ((_, tracks, period), n) in sizes.iter().zip(messages(o.quick)) {
        for k in 0..n {
            outlet.publish(k as u32, 0.0, &Posterior(tracks), MAX).unwrap();
            std::thread::sleep(*period);
        }
    }
}

/// Host B: receives and checks every message, then prints p50 / p99 per size.
fn subscriber(o: &Options) {
    let node = ipc::create_node(DOMAIN, "bench-sub").unwrap();
    let inlet = Inlet::new(&node, SERVICE).unwrap();
    let waiter = ipc::Waiter::new().unwrap();
    let _guard = waiter.attach(&[&inlet]).unwrap();
    let sizes = sizes(o);
    let lens: Vec<usize> = sizes.iter().map(|(_, t, _)| wire::encoded_len(&Posterior(t))).collect();
    let want = messages(o.quick);
    let mut lat = [Vec::new(), Vec::new()];
    // Time enough for the route to come up and every message to be sent.
    let sending: Duration = sizes
        .iter()
        .zip(want)
        .map(|((_, _, period), n)| *period * n as u32)
        .sum();
    let end = Instant::now() + Duration::from_secs(30) + sending;
    while lat.iter().zip(want).any(|(l, n)| l.len() < n) && Instant::now() < end {
        waiter.wait(Duration::from_millis(100)).unwrap();
        inlet
            .drain_with(|h, bytes| {
                let v = wire::view_authenticated(&h, bytes, MAX, None).expect("a valid posterior");
                std::hint::black_box(v.tracks.len());
                let t = unix_ns().saturating_sub(h.sent_ns);
                if let Some(i) = lens.iter().position(|&l| l == bytes.len()) {
                    lat[i].push(t);
                }
            })
            .unwrap();
    }
    for (((name, _, _), len), (mut l, n)) in sizes.iter().zip(&lens).zip(lat.into_iter().zip(want)) {
        if l.is_empty() {
            println!("{name:<11} {:>9.1} KB  none of {n} received", *len as f64 / 1e3);
            continue;
        }
        l.sort_unstable();
        let at = |q: f64| l[((l.len() - 1) as f64 * q).round() as usize] as f64 / 1e3;
        println!(
            "{name:<11} {:>9.1} KB  {:>5} of {n} received  p50 {:>7.0} µs  p99 {:>7.0} µs  max {:>7.0} µs",
            *len as f64 / 1e3,
            l.len(),
            at(0.5),
            at(0.99),
            at(1.0)
        );
    }
}

/// Two namespaces joined by a veth pair, deleted on drop.
struct Namespaces([String; 2]);

impl Namespaces {
    fn new() -> Result<Self, String> {
        let tag = format!("lfhb{}", std::process::id() % 100_000);
        let ns = Self([format!("{tag}a"), format!("{tag}b")]);
        let veth = [format!("{tag}a0"), format!("{tag}b0")];
        netns::make_pair([&ns.0[0], &ns.0[1]], [&veth[0], &veth[1]], ["10.96.1.1", "10.96.1.2"])?;
        Ok(ns)
    }
}

impl Drop for Namespaces {
    fn drop(&mut self) {
        netns::delete([&self.0[0], &self.0[1]]);
    }
}

fn network_file(dir: &Path) -> PathBuf {
    let scenario = labelfuse_testkit::bundled("config/scenarios/scenario2.toml");
    let file = dir.join("net.toml");
    std::fs::write(
        &file,
        format!(
            r#"name = "{NET}"
scenario = "{}"
domain = "{DOMAIN}"
max_message_bytes = {MAX}

[[hosts]]
name = "A"
listen = ["tcp/10.96.1.1:7447"]

[[hosts]]
name = "B"
connect = ["tcp/10.96.1.1:7447"]

[[sensors]]
id = 1
host = "A"

[[fusion]]
id = "center"
sensors = [1]
host = "B"
"#,
            scenario.display()
        ),
    )
    .unwrap();
    file
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let options = Options::parse(&args);
    match args.iter().position(|a| a == "--role").map(|i| args[i + 1].as_str()) {
        Some("pub") => return publisher(&options),
        Some("sub") => return subscriber(&options),
        _ => {}
    }
    let ns = match Namespaces::new() {
        Ok(ns) => ns,
        Err(why) => {
            println!("hosts bench skipped: {why}");
            return;
        }
    };
    let dir = std::env::temp_dir().join(format!("lfhbench{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let net = network_file(&dir);
    let me = std::env::current_exe().unwrap();
    let role_args = options.args();
    // `script` on host `i`, with its own /dev/shm, iceoryx2 directory and
    // temporary directory; $0 is labelfuse-bridge, $1 the network file, $2 the
    // host's name, $3 this bench, $4 the options for its roles.
    let host = |i: usize, name: &str, script: &str| {
        let tmp = dir.join(format!("{name}{}", script.len()));
        std::fs::create_dir_all(&tmp).unwrap();
        netns::host_shell(&ns.0[i], script)
            .args([&bridge(), net.to_str().unwrap(), name, me.to_str().unwrap(), &role_args])
            .env("TMPDIR", &tmp)
            .env("RUST_LOG", "warn")
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let report = |name: &str, o: &std::process::Output, results: bool| {
        if results {
            print!("{}", String::from_utf8_lossy(&o.stdout));
        }
        let err = String::from_utf8_lossy(&o.stderr);
        if !o.status.success() {
            println!("host {name} failed:\n{err}");
        }
        for line in err.lines().filter(|l| l.starts_with("bridge ")) {
            println!("  {line}");
        }
    };
    // The host's bridge in the background and the bench's role in front;
    // the bridge is stopped (SIGTERM) when the role is done, and prints its
    // exit line.
    let bridged = |role: &str| {
        format!(
            "\"$0\" --config \"$1\" --host \"$2\" & b=$!; \
             \"$3\" --role {role} $4; r=$?; kill -TERM $b; wait $b; exit $r"
        )
    };
    println!(
        "posterior one way, from the send to the message checked in the reader's hands \
         (4.7 KB every {} ms, 1 MB every 50 ms):",
        options.period_ms
    );
    println!("within host A (shared memory, no bridge):");
    let local = host(0, "A", "\"$3\" --role sub $4 & s=$!; \"$3\" --role pub $4; wait $s");
    report("A", &local.wait_with_output().unwrap(), true);
    println!("host A to host B (two bridges, Zenoh over TCP on a veth pair):");
    let b = host(1, "B", &bridged("sub"));
    let a = host(0, "A", &bridged("pub"));
    let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
    report("B", &b, true);
    report("A", &a, false);
    drop(ns);
    let _ = std::fs::remove_dir_all(&dir);
}
