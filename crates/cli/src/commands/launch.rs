//! Start every node of a network (config/networks/*.toml) as its own
//! process, supervise them, and print the consensus tracks and, where the
//! truth is known, the OSPA per scan.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use labelfuse::io::consensus_log;
use labelfuse_daemon::listen as consensus;
use labelfuse_daemon::network::Network;
use labelfuse_daemon::supervisor::{self, SupervisorEvent};

use super::{beside_me, my_dir};

#[derive(clap::Args)]
pub struct Args {
    /// Network file.
    #[arg(long)]
    config: PathBuf,
    /// Scans to run (default: the network's).
    #[arg(long)]
    scans: Option<u32>,
    /// Write every fusion node's consensus to DIR/<fusion id>.jsonl.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print only the final report: no line per fused scan, no node
    /// exits and restarts as they happen.
    #[arg(long)]
    quiet: bool,
    /// On a network split over hosts (`[[hosts]]`): start this host's
    /// nodes and its bridge only. Run it on every host.
    #[arg(long)]
    host: Option<String>,
    /// Scan 0's wall-clock time in ms since the Unix epoch. Every host of
    /// a split, paced network needs the same (default: 300 ms from now).
    #[arg(long)]
    epoch_ms: Option<u64>,
    /// Also record every message of the network into this MCAP file
    /// (`labelfuse record`, started before the nodes and stopped after
    /// them). On a split network, this host's messages.
    #[arg(long, value_name = "FILE.mcap")]
    record: Option<PathBuf>,
}

pub fn run(args: Args) -> Result<()> {
    let recorder = match &args.record {
        // The network's own errors first, before a second process says them.
        Some(file) => {
            Network::load(&args.config)?;
            Some(Recorder::start(&args.config, file)?)
        }
        None => None,
    };
    let result = launch(&args.config, args.scans, args.out, args.quiet, args.host, args.epoch_ms);
    match (recorder.map(Recorder::finish), result) {
        (_, Err(e)) => Err(e),
        (Some(Err(e)), Ok(())) => Err(e),
        _ => Ok(()),
    }
}

/// `labelfuse record` as a child of `launch`.
struct Recorder {
    child: std::process::Child,
    file: PathBuf,
}

impl Recorder {
    /// Starts the recorder and waits until it has subscribed to every
    /// service, so that it misses none of the first messages.
    fn start(config: &Path, file: &Path) -> Result<Self> {
        let ready = std::env::temp_dir().join(format!("labelfuse-record-ready-{}", std::process::id()));
        let _ = std::fs::remove_file(&ready);
        let exe = std::env::current_exe().context("locating this executable")?;
        let mut child = std::process::Command::new(exe)
            .arg("record")
            .arg("--config")
            .arg(config)
            .arg("--out")
            .arg(file)
            .args(["--end-after", "0", "--ready-file"])
            .arg(&ready)
            .spawn()
            .context("starting `labelfuse record`")?;
        let deadline = Instant::now() + std::time::Duration::from_secs(20);
        while !ready.exists() {
            if let Some(status) = child.try_wait()? {
                bail!(
                    "`labelfuse record --out {}` ended before it was ready ({status})",
                    file.display()
                );
            }
            if Instant::now() > deadline {
                let _ = child.kill();
                bail!("`labelfuse record` was not ready within 20 s");
            }
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
        let _ = std::fs::remove_file(&ready);
        Ok(Self {
            child,
            file: file.to_path_buf(),
        })
    }

    /// Stops the recorder (SIGINT: it takes what is left, then writes the
    /// file's summary) and waits for it.
    fn finish(mut self) -> Result<()> {
        // SAFETY: kill(2) on our own child's pid, which it has until waited for.
        unsafe {
            libc::kill(self.child.id() as libc::pid_t, libc::SIGINT);
        }
        let status = self.child.wait().context("waiting for `labelfuse record`")?;
        if !status.success() {
            bail!("`labelfuse record --out {}` failed ({status})", self.file.display());
        }
        println!("recording written to {}", self.file.display());
        Ok(())
    }
}

/// A flag raised by SIGINT, SIGTERM or SIGHUP.
fn stop_on_signals() -> Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [
        signal_hook::consts::SIGINT,
        signal_hook::consts::SIGTERM,
        signal_hook::consts::SIGHUP,
    ] {
        signal_hook::flag::register(sig, Arc::clone(&stop)).context("installing the signal handler")?;
    }
    Ok(stop)
}

/// Fed sensors wait for their producer: says so, naming them, once.
fn say_who_feeds(net: &Network, config: &Path) {
    let fed = labelfuse_daemon::producer::fed_sensors(net);
    if !fed.is_empty() {
        eprintln!(
            "launch: sensors {fed:?} take their measurements from their services: feed them with \
             `labelfuse replay --config {} --recording <file.csv>` or a driver",
            config.display()
        );
    }
}

fn launch(
    config: &Path,
    scans: Option<u32>,
    out: Option<PathBuf>,
    quiet: bool,
    host: Option<String>,
    epoch_ms: Option<u64>,
) -> Result<()> {
    let net = Network::load(config)?;
    net.scans_to_run(scans)?;
    net.check_host(host.as_deref())?;
    let role = host.as_ref().map_or("launch".to_string(), |h| format!("launch-{h}"));
    let _claim = labelfuse_daemon::node::claim(&net.config.domain, &net.config.name, &role)?;
    let stop = stop_on_signals()?;
    let (dir, temporary) = match out {
        Some(d) => (d, false),
        None => (
            std::env::temp_dir().join(format!("labelfuse-launch-{}", std::process::id())),
            true,
        ),
    };
    // Every binary it starts, before anything starts.
    beside_me("sensor-node", "-p labelfuse-cli")?;
    beside_me("fusion-node", "-p labelfuse-cli")?;
    if host.is_some() {
        beside_me("labelfuse-bridge", "-p labelfuse-bridge")?;
    }
    let bin_dir = my_dir()?;
    let opts = supervisor::LaunchOptions {
        scans,
        out: dir.clone(),
        bin_dir,
        extra_args: Default::default(),
        host: host.clone(),
        epoch_ms,
    };
    if !quiet {
        say_who_feeds(&net, config);
    }
    let start = Instant::now();
    let scorer = consensus::Scorer::new(&net);
    let mut show = |event: &SupervisorEvent| {
        if !quiet {
            print_event(&scorer, event);
        }
    };
    let report = supervisor::launch(&net, &opts, &stop, &mut show)?;
    let wall = start.elapsed().as_secs_f64();
    print_launch(&net, host.as_deref(), &scorer, &report, &dir, wall);
    if !temporary {
        println!("consensus written to {}", dir.display());
    }
    let unfused = unfused(&net, host.as_deref(), &dir, net.scans_to_run(scans)?);
    if temporary {
        let _ = std::fs::remove_dir_all(&dir);
    }
    let failed = report.failed_fusion_nodes();
    if report.interrupted {
        return Err(labelfuse_cli::Interrupted("every node of the network was stopped".into()).into());
    }
    if report.sensors_gone {
        bail!(
            "every sensor failed with no restart left (see their exits above); fusion nodes stopped: {}",
            failed.join(", ")
        );
    }
    if !failed.is_empty() {
        bail!("fusion nodes that did not complete: {}", failed.join(", "));
    }
    if !unfused.is_empty() {
        bail!("{}", unfused.join("; "));
    }
    let failed_sensors = report.failed_sensors();
    if !failed_sensors.is_empty() {
        bail!(
            "sensors that failed for good, so every scan was fused without them: {}",
            failed_sensors.join(", ")
        );
    }
    // A restart does not undo a failure: what the node published before it
    // (or why it exited) may be in the consensus.
    let failures = report.failures();
    if !failures.is_empty() {
        bail!("nodes that failed during the run: {}", failures.join("; "));
    }
    Ok(())
}

/// Every node's exits and restarts, then every fusion node's consensus.
fn print_launch(
    net: &Network,
    host: Option<&str>,
    scorer: &consensus::Scorer,
    report: &supervisor::LaunchReport,
    dir: &Path,
    wall: f64,
) {
    println!("network `{}`: {:.2} s", net.config.name, wall);
    for n in &report.nodes {
        println!(
            "  {:<16} {} (restarts: {})",
            n.name,
            if n.exits.is_empty() {
                "never started".to_string()
            } else {
                n.exits.join(", then ")
            },
            n.restarts
        );
    }
    for path in consensus_files(net, host, dir) {
        match consensus::consensus_table(scorer, &path) {
            Ok(table) => print!("{table}"),
            Err(e) => println!("  {:#}", anyhow::Error::from(e)),
        }
    }
    for f in net.fusion_on(host) {
        let lines = consensus_log::read(&dir.join(format!("{}.jsonl", f.id))).unwrap_or_default();
        let inputs = f.sensors.len() + f.fusion_inputs.len();
        let fused = lines.iter().filter(|l| !l.gap).count();
        let partial = lines.iter().filter(|l| !l.gap && l.contributors.len() < inputs).count();
        let gaps: Vec<u32> = lines.iter().filter(|l| l.gap).map(|l| l.scan).collect();
        let what = if net.scenario.synchronous() {
            "scans"
        } else {
            "fusion instants"
        };
        println!(
            "fusion/{}: {fused} {what} fused, {partial} without every input, gaps: {} \
             (its own line above counts the messages it refused, by reason)",
            f.id,
            if gaps.is_empty() {
                "none".to_string()
            } else {
                consensus_log::ranges(&gaps)
            }
        );
    }
}

/// Every consensus file of the launch: each fusion node's, and in a
/// consensus network each sensor node's (those of `host`).
fn consensus_files(net: &Network, host: Option<&str>, dir: &Path) -> Vec<PathBuf> {
    net.consensus_writers(host)
        .iter()
        .map(|id| dir.join(format!("{id}.jsonl")))
        .collect()
}

/// `"<node> did not fuse scans 3-5"` for every node whose consensus file
/// lacks a scan of `0..scans` or marks it as a gap.
fn unfused(net: &Network, host: Option<&str>, dir: &Path, scans: u32) -> Vec<String> {
    consensus_files(net, host, dir)
        .into_iter()
        .filter_map(|path| {
            let lines = consensus_log::read(&path).unwrap_or_default();
            let missing = consensus_log::unfused_scans(&lines, scans);
            let id = path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            (!missing.is_empty()).then(|| format!("{id} did not fuse scans {}", consensus_log::ranges(&missing)))
        })
        .collect()
}

/// How `launch` shows its supervisor's events as they happen: a line per
/// fused scan on stdout, node exits and restarts on stderr.
fn print_event(scorer: &consensus::Scorer, event: &SupervisorEvent) {
    match event {
        SupervisorEvent::Consensus { node, line } => println!("{}", scorer.live_line(node, line)),
        SupervisorEvent::Exited { node, status } => eprintln!("launch: {node} exited ({status})"),
        SupervisorEvent::Restarting {
            node,
            backoff_ms,
            restart,
            max,
        } => eprintln!("launch: restarting {node} in {backoff_ms} ms ({restart} of {max})"),
        SupervisorEvent::CannotStart { node, error } => eprintln!("launch: cannot start {node}: {error}"),
        SupervisorEvent::SensorsGone => eprintln!("launch: every sensor failed with no restart left"),
        SupervisorEvent::Started { .. } | SupervisorEvent::Stopping => {}
    }
}
