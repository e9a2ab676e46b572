//! `labelfuse launch`: a supervisor that starts every node of a network as
//! its own process, restarts failed ones per the network's policy, forwards
//! termination, and makes sure no child outlives it.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use tracing::{info, warn};

use crate::network::{Network, RestartPolicy};

/// Options of a launch.
#[derive(Clone, Debug, Default)]
pub struct LaunchOptions {
    pub scans: Option<u32>,
    /// Directory for every fusion node's `<id>.jsonl`.
    pub out: PathBuf,
    /// Directory holding the `sensor-node` and `fusion-node` executables.
    pub bin_dir: PathBuf,
    /// Extra arguments per node name (`sensor/1`, `fusion/center`), e.g. fault
    /// injection in tests.
    pub extra_args: BTreeMap<String, Vec<String>>,
}

/// One node's life as seen by the supervisor.
#[derive(Clone, Debug, Default)]
pub struct NodeRecord {
    pub name: String,
    pub exits: Vec<String>,
    pub restarts: u32,
    pub succeeded: bool,
}

/// The outcome of a launch.
#[derive(Clone, Debug, Default)]
pub struct LaunchReport {
    pub nodes: Vec<NodeRecord>,
    pub interrupted: bool,
}

impl LaunchReport {
    /// Fusion nodes that did not complete their scans.
    pub fn failed_fusion_nodes(&self) -> Vec<&str> {
        self.nodes
            .iter()
            .filter(|n| n.name.starts_with("fusion/") && !n.succeeded)
            .map(|n| n.name.as_str())
            .collect()
    }
}

struct Managed {
    record: NodeRecord,
    program: PathBuf,
    args: Vec<String>,
    child: Option<Child>,
    restart_at: Option<Instant>,
    is_fusion: bool,
}

impl Managed {
    /// A node to start now: `program` from the launch's binary directory with
    /// `args` and any extra arguments the options give for `name`.
    fn new(name: String, opts: &LaunchOptions, program: &str, mut args: Vec<String>) -> Self {
        args.extend(opts.extra_args.get(&name).cloned().unwrap_or_default());
        Self {
            is_fusion: program == "fusion-node",
            record: NodeRecord {
                name,
                ..Default::default()
            },
            program: opts.bin_dir.join(program),
            args,
            child: None,
            restart_at: Some(Instant::now()),
        }
    }
}

fn spawn(program: &Path, args: &[String]) -> std::io::Result<Child> {
    let mut cmd = Command::new(program);
    cmd.args(args);
    #[cfg(target_os = "linux")]
    {
        use std::os::unix::process::CommandExt;
        // SAFETY: prctl is async-signal-safe; it only asks the kernel to send
        // SIGTERM to the child when this process dies, even by SIGKILL.
        unsafe {
            cmd.pre_exec(|| {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
    }
    cmd.spawn()
}

fn describe(status: ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(s)) => format!("killed by signal {s}"),
        _ => "unknown exit".into(),
    }
}

fn terminate(child: &mut Child) {
    // SAFETY: sending a signal to our own child's pid.
    unsafe {
        libc::kill(child.id() as libc::pid_t, libc::SIGTERM);
    }
}

/// Starts every node of `net` (fusion nodes first, so they subscribe before
/// sensors publish), supervises them until every fusion node has exited (or
/// `stop` is raised), then stops the sensors.
pub fn launch(net: &Network, opts: &LaunchOptions, stop: &AtomicBool) -> std::io::Result<LaunchReport> {
    std::fs::create_dir_all(&opts.out)?;
    let epoch_ms = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64)
        + 300;
    let file = net.file.display().to_string();
    let mut common = vec!["--config".to_string(), file];
    if let Some(s) = opts.scans {
        common.extend(["--scans".into(), s.to_string()]);
    }
    let mut nodes: Vec<Managed> = Vec::new();
    for f in &net.config.fusion {
        let mut args = common.clone();
        args.extend([
            "--id".into(),
            f.id.clone(),
            "--out".into(),
            opts.out.join(format!("{}.jsonl", f.id)).display().to_string(),
        ]);
        nodes.push(Managed::new(format!("fusion/{}", f.id), opts, "fusion-node", args));
    }
    for s in &net.config.sensors {
        let mut args = common.clone();
        args.extend([
            "--id".into(),
            s.id.to_string(),
            "--epoch-ms".into(),
            epoch_ms.to_string(),
        ]);
        nodes.push(Managed::new(format!("sensor/{}", s.id), opts, "sensor-node", args));
    }
    let cfg = &net.config;
    let mut report = LaunchReport::default();
    loop {
        if stop.load(Ordering::SeqCst) && !report.interrupted {
            report.interrupted = true;
            info!("termination requested: stopping every node");
            for n in &mut nodes {
                n.restart_at = None;
                if let Some(c) = n.child.as_mut() {
                    terminate(c);
                }
            }
        }
        for n in &mut nodes {
            if let Some(at) = n.restart_at
                && Instant::now() >= at
                && n.child.is_none()
            {
                n.restart_at = None;
                match spawn(&n.program, &n.args) {
                    Ok(c) => {
                        info!(node = %n.record.name, pid = c.id(), "started");
                        n.child = Some(c);
                    }
                    Err(e) => {
                        warn!(node = %n.record.name, error = %e, "cannot start");
                        n.record.exits.push(format!("failed to start: {e}"));
                    }
                }
            }
            let Some(child) = n.child.as_mut() else {
                continue;
            };
            if let Some(status) = child.try_wait()? {
                n.child = None;
                let text = describe(status);
                eprintln!("launch: {} exited ({text})", n.record.name);
                n.record.exits.push(text);
                n.record.succeeded = status.success();
                let failed = !status.success();
                if failed
                    && !report.interrupted
                    && cfg.restart == RestartPolicy::OnFailure
                    && n.record.restarts < cfg.max_restarts
                {
                    n.record.restarts += 1;
                    n.restart_at = Some(Instant::now() + Duration::from_millis(cfg.restart_backoff_ms));
                    eprintln!(
                        "launch: restarting {} in {} ms ({} of {})",
                        n.record.name, cfg.restart_backoff_ms, n.record.restarts, cfg.max_restarts
                    );
                }
            }
        }
        let fusion_running = nodes
            .iter()
            .any(|n| n.is_fusion && (n.child.is_some() || n.restart_at.is_some()));
        if !fusion_running {
            // Sensors linger until their subscribers leave; stop them now.
            for n in &mut nodes {
                n.restart_at = None;
                if let Some(c) = n.child.as_mut() {
                    terminate(c);
                }
            }
            let deadline = Instant::now() + Duration::from_secs(5);
            for n in &mut nodes {
                if let Some(mut c) = n.child.take() {
                    while c.try_wait()?.is_none() && Instant::now() < deadline {
                        std::thread::sleep(Duration::from_millis(10));
                    }
                    if c.try_wait()?.is_none() {
                        let _ = c.kill();
                    }
                    let status = c.wait()?;
                    n.record.exits.push(describe(status));
                    // A sensor stopped by the supervisor after the fusion
                    // nodes finished has done its job.
                    n.record.succeeded = true;
                }
            }
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    report.nodes = nodes.into_iter().map(|n| n.record).collect();
    Ok(report)
}

/// The consensus a fusion node wrote (`<id>.jsonl`) as a printable table:
/// per scan the contributors, the reported tracks and, when the network
/// simulates its data, the OSPA against the truth.
pub fn consensus_table(net: &Network, path: &Path) -> Result<String, String> {
    use std::fmt::Write as _;
    let text = std::fs::read_to_string(path).map_err(|e| e.to_string())?;
    let sc = &net.scenario.config;
    let simulated = net.config.sensors.iter().all(|s| s.measurements.is_none());
    let truth =
        simulated.then(|| crate::sim::Truth::generate(&sc.targets, net.scans().max(sc.scans), &net.scenario.motion));
    let mut out = String::new();
    let name = path
        .file_stem()
        .map_or_else(String::new, |s| s.to_string_lossy().into_owned());
    let _ = writeln!(out, "consensus of {name}:");
    let _ = writeln!(
        out,
        "  {:>4}  {:>6}  {:>9}  {:<28}  tracks [label] (x, y)",
        "scan", "truth", "OSPA (m)", "contributors"
    );
    let mut total = 0.0;
    let mut n = 0usize;
    for line in text.lines() {
        let v: serde_json::Value = serde_json::from_str(line).map_err(|e| format!("{}: {e}", path.display()))?;
        let scan = v["scan"].as_u64().unwrap_or(0) as usize;
        let tracks = v["tracks"].as_array().cloned().unwrap_or_default();
        let positions: Vec<crate::metrics::Position> = tracks
            .iter()
            .filter_map(|t| Some(crate::metrics::Position::new(t["x"][0].as_f64()?, t["x"][1].as_f64()?)))
            .collect();
        let contributors: Vec<String> = v["contributors"]
            .as_array()
            .map(|a| a.iter().filter_map(|c| c.as_str().map(String::from)).collect())
            .unwrap_or_default();
        let (truth_n, ospa) = match &truth {
            Some(t) => {
                let tk: Vec<crate::metrics::Position> = t.scans.get(scan).map_or_else(Vec::new, |s| {
                    s.iter()
                        .map(|p| crate::metrics::Position::new(p.state[0], p.state[1]))
                        .collect()
                });
                let d = crate::metrics::ospa(&positions, &tk, sc.metrics.ospa_order, sc.metrics.ospa_cutoff);
                total += d;
                n += 1;
                (tk.len().to_string(), format!("{d:.2}"))
            }
            None => ("-".into(), "-".into()),
        };
        let listed: Vec<String> = tracks
            .iter()
            .map(|t| {
                format!(
                    "[{},{}] ({:.0}, {:.0})",
                    t["label"][0],
                    t["label"][1],
                    t["x"][0].as_f64().unwrap_or(f64::NAN),
                    t["x"][1].as_f64().unwrap_or(f64::NAN)
                )
            })
            .collect();
        let _ = writeln!(
            out,
            "  {scan:>4}  {truth_n:>6}  {ospa:>9}  {:<28}  {}",
            contributors.join(","),
            listed.join(" ")
        );
    }
    if n > 0 {
        let _ = writeln!(out, "  mean OSPA over {n} scans: {:.3} m", total / n as f64);
    }
    Ok(out)
}

/// Subscribes to `service` in `domain` and calls `on_message(scan, tracks,
/// contributors)` for every valid consensus until it returns false or a
/// signal arrives. Rejected messages are logged and skipped.
pub fn listen(
    domain: &str,
    service: &str,
    max_len: u64,
    mut on_message: impl FnMut(u32, &[crate::lmb::Track], &[String]) -> std::io::Result<bool>,
) -> Result<(), crate::nodes::NodeError> {
    let node = crate::ipc::create_node(domain, &format!("listen-{}", std::process::id()))?;
    let inlet = crate::ipc::Inlet::new(&node, service)?;
    let waiter = crate::ipc::Waiter::new()?;
    let _guard = waiter.attach(&[&inlet])?;
    loop {
        if !waiter.wait(Duration::from_millis(500))? {
            return Ok(());
        }
        let (messages, _) = inlet.drain(max_len)?;
        for (header, decoded) in messages {
            match decoded {
                Ok(p) => {
                    let tracks: Vec<crate::lmb::Track> = p.tracks.iter().map(|t| t.to_track()).collect();
                    let go_on = on_message(header.scan, &tracks, &p.contributors).map_err(|cause| {
                        crate::nodes::NodeError::Output {
                            file: "stdout".into(),
                            cause,
                        }
                    })?;
                    if !go_on {
                        return Ok(());
                    }
                }
                Err(e) => warn!(scan = header.scan, error = %e, "message rejected"),
            }
        }
    }
}
