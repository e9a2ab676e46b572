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
use labelfuse::io::consensus_log::{ConsensusLine, Tail};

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
    /// On a network split over hosts: start only this host's nodes, and its
    /// bridge (`labelfuse-bridge`, from `bin_dir`).
    pub host: Option<String>,
    /// Scan 0's wall-clock time (ms since the Unix epoch); every host of a
    /// split network needs the same. Default: [`START_LEAD_MS`] from now.
    pub epoch_ms: Option<u64>,
}

/// One node's life as seen by the supervisor.
#[derive(Clone, Debug, Default)]
pub struct NodeRecord {
    pub name: String,
    pub exits: Vec<String>,
    pub restarts: u32,
    pub succeeded: bool,
    /// Every exit that was a failure (not asked for by the supervisor or an
    /// interruption), restarted or not: what a failed node did before it
    /// failed may be in the consensus, so a restart does not undo it.
    pub failures: Vec<String>,
}

/// The outcome of a launch.
#[derive(Clone, Debug, Default)]
pub struct LaunchReport {
    pub nodes: Vec<NodeRecord>,
    pub interrupted: bool,
    /// Every sensor failed with no restart left, so the fusion nodes were
    /// stopped rather than left waiting for input that cannot come.
    pub sensors_gone: bool,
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

    /// Every node that failed at some time in the run, with each failure and
    /// what followed.
    pub fn failures(&self) -> Vec<String> {
        self.nodes
            .iter()
            .filter(|n| !n.failures.is_empty())
            .map(|n| {
                let then = match (n.restarts, n.succeeded) {
                    (0, _) => String::new(),
                    (r, true) => format!("; restarted {r} time(s), then completed"),
                    (r, false) => format!("; restarted {r} time(s)"),
                };
                format!("{} ({}{then})", n.name, n.failures.join(", then "))
            })
            .collect()
    }

    /// Sensors that failed for good (no restart left), with their last exit.
    pub fn failed_sensors(&self) -> Vec<String> {
        self.nodes
            .iter()
            .filter(|n| n.name.starts_with("sensor/") && !n.succeeded)
            .map(|n| {
                format!(
                    "{} ({})",
                    n.name,
                    n.exits.last().map_or("never started", String::as_str)
                )
            })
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
    /// A host's bridge: it runs until the host's nodes are done.
    is_bridge: bool,
}

impl Managed {
    /// A node to start now: `program` from the launch's binary directory with
    /// `args` and any extra arguments the options give for `name`.
    fn new(name: String, opts: &LaunchOptions, program: &str, mut args: Vec<String>) -> Self {
        args.extend(opts.extra_args.get(&name).cloned().unwrap_or_default());
        Self {
            is_fusion: program == "fusion-node",
            is_bridge: name.starts_with("bridge/"),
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
    cmd.args(args).env(crate::node::LAUNCHED, "1");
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

/// What the supervisor tells its caller as it happens (the binary prints it).
#[derive(Debug)]
pub enum SupervisorEvent<'a> {
    Started {
        node: &'a str,
        pid: u32,
    },
    CannotStart {
        node: &'a str,
        error: &'a std::io::Error,
    },
    Exited {
        node: &'a str,
        status: &'a str,
    },
    Restarting {
        node: &'a str,
        backoff_ms: u64,
        restart: u32,
        max: u32,
    },
    /// SIGINT or SIGTERM: every node is being stopped.
    Stopping,
    /// Every sensor failed for good: the fusion nodes are being stopped.
    SensorsGone,
    /// A fusion node wrote the consensus of a scan (read from its output
    /// file as it grows, at most 100 ms late).
    Consensus {
        node: &'a str,
        line: &'a ConsensusLine,
    },
}

/// How far ahead of the launch scan 0 is due: every node must be up by
/// then, or its first scans are late (a sensor more than two periods
/// behind steps them unsent). 300 ms was too little on a loaded 2-core
/// machine (scans 0-2 lost while other builds ran).
pub const START_LEAD_MS: u64 = 1000;

/// The nodes of a launch, fusion nodes first (so they subscribe before
/// sensors publish), every sensor with the same scan-0 epoch.
fn plan(net: &Network, opts: &LaunchOptions) -> Vec<Managed> {
    let epoch_ms = opts.epoch_ms.unwrap_or_else(|| {
        SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_millis() as u64)
            + START_LEAD_MS
    });
    let here = |host: &Option<String>| crate::network::hosts::runs_on(host.as_deref(), opts.host.as_deref());
    let file = net.file.display().to_string();
    let mut common = vec!["--config".to_string(), file];
    if let Some(s) = opts.scans {
        common.extend(["--scans".into(), s.to_string()]);
    }
    common.extend(["--epoch-ms".into(), epoch_ms.to_string()]);
    let mut nodes: Vec<Managed> = Vec::new();
    if let Some(host) = &opts.host {
        // First, so that the remote nodes' services are there when the
        // local nodes look for their subscribers.
        let args = vec![
            "--config".into(),
            net.file.display().to_string(),
            "--host".into(),
            host.clone(),
        ];
        nodes.push(Managed::new(format!("bridge/{host}"), opts, "labelfuse-bridge", args));
    }
    for f in net.config.fusion.iter().filter(|f| here(&f.host)) {
        let mut args = common.clone();
        args.extend([
            "--id".into(),
            f.id.clone(),
            "--out".into(),
            opts.out.join(format!("{}.jsonl", f.id)).display().to_string(),
        ]);
        nodes.push(Managed::new(format!("fusion/{}", f.id), opts, "fusion-node", args));
    }
    for s in net.config.sensors.iter().filter(|s| here(&s.host)) {
        let mut args = common.clone();
        args.extend(["--id".into(), s.id.to_string()]);
        if net.config.consensus.is_some() {
            let out = opts.out.join(format!("{}.jsonl", s.id));
            args.extend(["--out".into(), out.display().to_string()]);
        }
        nodes.push(Managed::new(format!("sensor/{}", s.id), opts, "sensor-node", args));
    }
    nodes
}

/// Starts `n` if its (re)start is due.
fn start_if_due(n: &mut Managed, on_event: &mut dyn FnMut(&SupervisorEvent)) {
    let due = n.restart_at.is_some_and(|at| Instant::now() >= at);
    if !due || n.child.is_some() {
        return;
    }
    n.restart_at = None;
    let mut args = n.args.clone();
    if n.is_fusion && n.record.restarts > 0 {
        // Keep what the node published before it failed, and its labels.
        args.push("--resume".into());
    }
    match spawn(&n.program, &args) {
        Ok(c) => {
            info!(node = %n.record.name, pid = c.id(), "started");
            on_event(&SupervisorEvent::Started {
                node: &n.record.name,
                pid: c.id(),
            });
            n.child = Some(c);
        }
        Err(e) => {
            warn!(node = %n.record.name, error = %e, "cannot start");
            on_event(&SupervisorEvent::CannotStart {
                node: &n.record.name,
                error: &e,
            });
            n.record.exits.push(format!("failed to start: {e}"));
        }
    }
}

/// Records `n`'s exit if it exited, and schedules its restart per policy.
fn reap(
    n: &mut Managed,
    net: &Network,
    interrupted: bool,
    on_event: &mut dyn FnMut(&SupervisorEvent),
) -> std::io::Result<()> {
    let Some(child) = n.child.as_mut() else {
        return Ok(());
    };
    let Some(status) = child.try_wait()? else {
        return Ok(());
    };
    let cfg = &net.config;
    n.child = None;
    let text = describe(status);
    on_event(&SupervisorEvent::Exited {
        node: &n.record.name,
        status: &text,
    });
    if !status.success() && !interrupted {
        n.record.failures.push(text.clone());
    }
    n.record.exits.push(text);
    n.record.succeeded = status.success();
    if !status.success()
        && !interrupted
        && cfg.restart == RestartPolicy::OnFailure
        && n.record.restarts < cfg.max_restarts
    {
        n.record.restarts += 1;
        n.restart_at = Some(Instant::now() + Duration::from_millis(cfg.restart_backoff_ms));
        on_event(&SupervisorEvent::Restarting {
            node: &n.record.name,
            backoff_ms: cfg.restart_backoff_ms,
            restart: n.record.restarts,
            max: cfg.max_restarts,
        });
    }
    Ok(())
}

/// Stops every node still running (SIGTERM, SIGKILL after 5 s): the
/// fusion nodes are done (or have no sensor left), and sensors linger until
/// their subscribers leave.
fn stop_remaining(nodes: &mut [Managed]) -> std::io::Result<()> {
    for n in nodes.iter_mut() {
        n.restart_at = None;
        if let Some(c) = n.child.as_mut() {
            terminate(c);
        }
    }
    let deadline = Instant::now() + Duration::from_secs(5);
    for n in nodes.iter_mut() {
        if let Some(mut c) = n.child.take() {
            while c.try_wait()?.is_none() && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(10));
            }
            if c.try_wait()?.is_none() {
                let _ = c.kill();
            }
            let status = c.wait()?;
            n.record.exits.push(describe(status));
            // A sensor (or bridge) stopped by the supervisor after the
            // fusion nodes finished has done its job; a fusion node has not.
            n.record.succeeded = !n.is_fusion;
        }
    }
    Ok(())
}

/// Starts every node of `net` (fusion nodes first, so they subscribe before
/// sensors publish), supervises them until every fusion node has exited (or
/// `stop` is raised), then stops the sensors. Events go to `on_event`.
pub fn launch(
    net: &Network,
    opts: &LaunchOptions,
    stop: &AtomicBool,
    on_event: &mut dyn FnMut(&SupervisorEvent),
) -> std::io::Result<LaunchReport> {
    std::fs::create_dir_all(&opts.out)?;
    crate::node::warn_if_unauthenticated(net);
    let mut nodes = plan(net, opts);
    let mut report = LaunchReport::default();
    let ids = net.consensus_writers(opts.host.as_deref());
    // A file of an earlier launch into the same directory would be shown
    // as this one's until its node truncates it.
    for id in &ids {
        match std::fs::remove_file(opts.out.join(format!("{id}.jsonl"))) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(e),
            _ => {}
        }
    }
    let mut tails: Vec<(&str, Tail)> = ids
        .iter()
        .map(|id| (id.as_str(), Tail::new(opts.out.join(format!("{id}.jsonl")))))
        .collect();
    let mut follow = |on_event: &mut dyn FnMut(&SupervisorEvent)| {
        for (node, tail) in &mut tails {
            for line in tail.poll() {
                on_event(&SupervisorEvent::Consensus { node, line: &line });
            }
        }
    };
    let mut tick = 0u32;
    loop {
        tick = tick.wrapping_add(1);
        if tick.is_multiple_of(10) {
            follow(on_event);
        }
        if stop.load(Ordering::SeqCst) && !report.interrupted {
            report.interrupted = true;
            info!("termination requested: stopping every node");
            on_event(&SupervisorEvent::Stopping);
            for n in &mut nodes {
                n.restart_at = None;
                if let Some(c) = n.child.as_mut() {
                    terminate(c);
                }
            }
        }
        for n in &mut nodes {
            start_if_due(n, on_event);
            reap(n, net, report.interrupted, on_event)?;
        }
        let running = |n: &Managed| n.child.is_some() || n.restart_at.is_some();
        let fusion_running = nodes.iter().any(|n| n.is_fusion && running(n));
        let sensors = || nodes.iter().filter(|n| !n.is_fusion && !n.is_bridge);
        // On a split network the fusion nodes have sensors elsewhere; a host
        // without fusion nodes is done when its sensors are.
        let sensors_gone = opts.host.is_none()
            && !report.interrupted
            && sensors().all(|n| n.child.is_none() && n.restart_at.is_none() && !n.record.succeeded);
        let has_fusion = nodes.iter().any(|n| n.is_fusion);
        let done = if has_fusion {
            !fusion_running
        } else {
            !sensors().any(running)
        };
        if fusion_running && sensors_gone {
            report.sensors_gone = true;
            warn!("every sensor failed with no restart left: stopping the fusion nodes");
            on_event(&SupervisorEvent::SensorsGone);
        }
        if done || sensors_gone {
            stop_remaining(&mut nodes)?;
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    follow(on_event);
    report.nodes = nodes.into_iter().map(|n| n.record).collect();
    Ok(report)
}
