//! `labelfuse`: the command-line front end. A thin shell: arguments are
//! parsed and validated here, everything else is a library call.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};

use std::io::Write;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use labelfuse::daemon::network::Network;
use labelfuse::daemon::supervisor::SupervisorEvent;
use labelfuse::daemon::{consensus_log, hosts, listen as consensus, producer, supervisor, transport};
use labelfuse::eval::{self, Evaluation, Method, Scenario};
use labelfuse::io::config::{self as scenario_file, ConfigError};
use labelfuse::io::{generate, recording, report};
use labelfuse::models::BirthKind;

const DEFAULT_METHODS: &str = "local,gci-lsm,gci-lmb,gci-gmb,gci-phd";

#[derive(Parser)]
#[command(
    name = "labelfuse",
    version,
    about = "Distributed multi-object tracking: LMB filters per sensor, fused by GCI with label-space matching (GCI-LSM).",
    long_about = None
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum GenerateBirth {
    Prior,
    Adaptive,
}

#[derive(Subcommand)]
enum Command {
    /// Monte Carlo evaluation of a scenario: OSPA, cardinality and OSPA(2)
    /// per method, averaged over runs, with CSV tables and SVG figures.
    Simulate {
        /// Scenario file (e.g. config/scenarios/scenario2.toml).
        #[arg(long)]
        config: PathBuf,
        /// Monte Carlo runs (default: the scenario's `runs`).
        #[arg(long)]
        runs: Option<usize>,
        /// Scenario seed (default: the scenario's `seed`).
        #[arg(long)]
        seed: Option<u64>,
        /// Comma-separated methods: local (sensor 1's LMB), local-phd
        /// (sensor 1's GM-PHD), gci-lsm (label-space matching, the paper's
        /// method), gci-lmb (label-wise GCI), gci-gmb (K best fusion maps),
        /// gci-phd (GCI of GM-PHDs).
        #[arg(long, default_value = DEFAULT_METHODS)]
        methods: String,
        /// Output directory.
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// Also report every labeled method's fixed-lag estimates: scan k
        /// reported after scan k + L (default: the scenario's
        /// `estimate.lag`; 0: none). Figures of both are written.
        #[arg(long)]
        lag: Option<usize>,
        /// Worker threads for the runs and methods (default: one per core).
        /// Results do not depend on it.
        #[arg(long)]
        threads: Option<usize>,
    },
    /// Write the truth and every sensor's measurements of one simulated run
    /// as CSV (scan,sensor,kind,id,x,y,vx,vy).
    Export {
        /// Scenario file whose run is simulated.
        #[arg(long)]
        config: PathBuf,
        /// Run index (selects the random streams).
        #[arg(long, default_value_t = 0)]
        run: u64,
        /// Scenario seed (default: the scenario's `seed`).
        #[arg(long)]
        seed: Option<u64>,
        /// Output CSV file.
        #[arg(long)]
        out: PathBuf,
    },
    /// Run the methods on recorded measurements (CSV as written by
    /// `export`); truth rows, when present, are used for scoring.
    Track {
        /// Scenario file giving the models and filter parameters (its
        /// `[[targets]]` are not needed; its sensors must cover the
        /// recording's).
        #[arg(long)]
        config: PathBuf,
        /// Measurements CSV (docs/formats.md).
        #[arg(long)]
        measurements: PathBuf,
        /// Comma-separated methods, as for `simulate`.
        #[arg(long, default_value = DEFAULT_METHODS)]
        methods: String,
        /// Output directory.
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// Also report every labeled method's fixed-lag estimates: scan k
        /// reported after scan k + L (default: the scenario's
        /// `estimate.lag`; 0: none). Figures of both are written.
        #[arg(long)]
        lag: Option<usize>,
        /// Worker threads for the runs and methods (default: one per core).
        /// Results do not depend on it.
        #[arg(long)]
        threads: Option<usize>,
    },
    /// Write a random scenario file of any size: straight-line targets in a
    /// square region whose side (2000·√(N/5) m) keeps scenario 2's target
    /// density, sensors around its border, and (prior birth) one birth
    /// location at every target's birth point. The same seed gives the same
    /// file; run it with `simulate --config <file>`.
    Generate {
        /// Number of targets N.
        #[arg(long, default_value_t = 100)]
        targets: usize,
        /// Number of sensors.
        #[arg(long, default_value_t = 3)]
        sensors: usize,
        /// λc, mean clutter reports per scan and sensor.
        #[arg(long, default_value_t = 10.0)]
        clutter: f64,
        /// Birth model of the filters: `prior` (a location per target birth
        /// point) or `adaptive` (births from unexplained measurements).
        #[arg(long, value_enum, default_value_t = GenerateBirth::Prior)]
        birth: GenerateBirth,
        /// Number of scans.
        #[arg(long, default_value_t = 30)]
        scans: u32,
        /// Seed of the targets (and the scenario's seed for its measurements).
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Output scenario file.
        #[arg(long)]
        out: PathBuf,
        /// Also write a network file running the scenario as processes (one
        /// sensor node per sensor, one fusion node), for `launch`.
        #[arg(long)]
        network: Option<PathBuf>,
        /// The network's real-time period per scan (ms).
        #[arg(long, default_value_t = 100, requires = "network")]
        period_ms: u64,
    },
    /// Validate a scenario or network file and print every problem with its
    /// key path.
    Check {
        /// Scenario or network file (which one is recognised from its keys).
        #[arg(long)]
        config: PathBuf,
    },
    /// Start every node of a network (config/networks/*.toml) as its own
    /// process, supervise them, and print the consensus tracks and, where the
    /// truth is known, the OSPA per scan.
    Launch {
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
    },
    /// Carry the services that cross from this host to the others of a split
    /// network over Zenoh (started by `launch --host`; needs the `hosts`
    /// feature, on by default).
    Bridge {
        /// Network file (its `[[hosts]]` give the endpoints).
        #[arg(long)]
        config: PathBuf,
        /// This host's name in `[[hosts]]`.
        #[arg(long)]
        host: String,
    },
    /// Publish a recording to the sensor nodes of a network that take their
    /// measurements from their service (`source = "service"`), paced by the
    /// recording's scan times. Start the network first (`launch`).
    Replay {
        /// Network file.
        #[arg(long)]
        config: PathBuf,
        /// Measurements CSV (docs/formats.md); it must have rows for every
        /// sensor fed by its service.
        #[arg(long)]
        recording: PathBuf,
        /// Replay speed: 1 is real time, 10 ten times faster.
        #[arg(long, default_value_t = 1.0)]
        speed: f64,
        /// Seconds to wait for the sensor nodes to subscribe.
        #[arg(long, default_value_t = 30)]
        connect_timeout_s: u64,
    },
    /// A map in the browser: a running network live (`--config`: the
    /// region, the sensors, the consensus tracks with their 2σ ellipses and
    /// tails, each sensor's local tracks, node health), or a finished run
    /// with a scan slider (`--replay`). Read-only; serves on loopback.
    #[command(group(clap::ArgGroup::new("what").required(true).multiple(true).args(["config", "replay"])))]
    View {
        /// Network file to follow live; with --replay, a scenario or network
        /// file that gives the region, the sensors and the truth.
        #[arg(long)]
        config: Option<PathBuf>,
        /// A finished run to show instead: estimates.jsonl (simulate,
        /// track), a fusion node's consensus file, or a `listen --out` file.
        #[arg(long)]
        replay: Option<PathBuf>,
        /// Address and port to serve on (port 0: any free port).
        #[arg(long, default_value = "127.0.0.1:8080")]
        listen: std::net::SocketAddr,
        /// Allow an address other than loopback: the page is then open to
        /// every host that reaches it.
        #[arg(long)]
        allow_remote: bool,
        /// On a network split over hosts: the host this runs on. It shows
        /// what reaches that host (its own nodes' messages, and what the
        /// bridges carry to its fusion nodes), and the other hosts' nodes'
        /// health from the statistics their bridges carry.
        #[arg(long)]
        host: Option<String>,
    },
    /// Every node of a running network: pid, running / ended / silent /
    /// dead, scan rate, scans done, contributors, latency p50 / p99, refused,
    /// late and early messages, RSS; from the statistics each node
    /// publishes once a second.
    Status {
        /// Network file.
        #[arg(long)]
        config: PathBuf,
        /// Refresh the table every second until Ctrl-C.
        #[arg(long)]
        watch: bool,
        /// On a network split over hosts: the host this runs on (the other
        /// hosts' nodes are known by the statistics their bridge carries).
        #[arg(long)]
        host: Option<String>,
    },
    /// Subscribe to a fusion node's consensus (or a sensor's posterior) and
    /// print every message as a JSON line (the `estimates.jsonl` line, with
    /// its sender and covariances).
    Listen {
        /// Network file (gives the iceoryx2 domain and the service names).
        #[arg(long)]
        config: PathBuf,
        /// Fusion node to listen to (default: the first in the file).
        #[arg(long, conflicts_with_all = ["sensor", "service"])]
        id: Option<String>,
        /// Listen to this sensor's posterior instead.
        #[arg(long, conflicts_with = "service")]
        sensor: Option<u32>,
        /// Full service name instead of a node of the network.
        #[arg(long)]
        service: Option<String>,
        /// The fusion node's lagged consensus (scan k after scan k + L, with
        /// the scenario's `estimate.lag` L > 0) instead of its live one.
        #[arg(long, conflicts_with_all = ["sensor", "service"])]
        lagged: bool,
        /// Also write the lines to this file.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Stop after this many messages (default: until Ctrl-C).
        #[arg(long)]
        count: Option<u32>,
        /// Stop when no message has come for this many seconds (an error if
        /// none came at all).
        #[arg(long)]
        timeout: Option<f64>,
    },
}

mod common;

fn main() -> ExitCode {
    // A bridge writes to sockets: a peer that closes its end must give it
    // an error to handle (EPIPE), not kill it.
    if std::env::args().nth(1).as_deref() != Some("bridge") {
        common::default_sigpipe();
    }
    common::init_logging();
    common::termination_signals();
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// Sizes the global thread pool of `--threads`.
fn threads(n: Option<usize>) -> Result<()> {
    let Some(n) = n else { return Ok(()) };
    if n == 0 {
        bail!("--threads must be at least 1");
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build_global()
        .context("starting the thread pool")
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Simulate {
            config,
            runs,
            seed,
            methods,
            out,
            lag,
            threads: n,
        } => {
            threads(n)?;
            simulate(&config, runs, seed, lag, &methods, &out)
        }
        Command::Export { config, run, seed, out } => export(&config, run, seed, &out),
        Command::Track {
            config,
            measurements,
            methods,
            out,
            lag,
            threads: n,
        } => {
            threads(n)?;
            track(&config, &measurements, lag, &methods, &out)
        }
        Command::Generate {
            targets,
            sensors,
            clutter,
            birth,
            scans,
            seed,
            out,
            network,
            period_ms,
        } => {
            let spec = generate::GenerateSpec {
                targets,
                sensors,
                clutter_rate: clutter,
                birth: match birth {
                    GenerateBirth::Prior => BirthKind::Prior,
                    GenerateBirth::Adaptive => BirthKind::Adaptive,
                },
                scans,
                seed,
            };
            generate_scenario(&spec, &out)?;
            match network {
                Some(net) => generate_network(&spec, &out, &net, period_ms),
                None => Ok(()),
            }
        }
        Command::Check { config } => check(&config),
        Command::Launch {
            config,
            scans,
            out,
            quiet,
            host,
            epoch_ms,
        } => launch(&config, scans, out, quiet, host, epoch_ms),
        Command::Bridge { config, host } => bridge(&config, &host),
        Command::Status { config, watch, host } => status(&config, watch, host.as_deref()),
        Command::View {
            config,
            replay,
            listen,
            allow_remote,
            host,
        } => view(
            config.as_deref(),
            replay.as_deref(),
            listen,
            allow_remote,
            host.as_deref(),
        ),
        Command::Replay {
            config,
            recording,
            speed,
            connect_timeout_s,
        } => replay(&config, &recording, speed, connect_timeout_s),
        Command::Listen {
            config,
            id,
            service,
            sensor,
            lagged,
            out,
            count,
            timeout,
        } => listen(
            &config,
            Heard {
                id,
                sensor,
                service,
                lagged,
            },
            out,
            count,
            timeout,
        ),
    }
}

fn load(config: &Path, seed: Option<u64>, lag: Option<usize>) -> Result<Scenario> {
    let mut scenario = scenario_file::load_scenario(config)?;
    if let Some(s) = seed {
        scenario.seed = s;
    }
    if let Some(l) = lag {
        let max = labelfuse::filter::lag::MAX_LAG;
        if l > max {
            bail!("--lag must be at most {max} scans, found {l}");
        }
        scenario.estimate.lag = l;
    }
    Ok(scenario)
}

fn parse_methods(text: &str) -> Result<Vec<Method>> {
    Method::parse_list(text).map_err(|e| anyhow::anyhow!("--methods: {e}"))
}

fn simulate(
    config: &Path,
    runs: Option<usize>,
    seed: Option<u64>,
    lag: Option<usize>,
    methods: &str,
    out: &Path,
) -> Result<()> {
    let scenario = load(config, seed, lag)?;
    let methods = parse_methods(methods)?;
    let runs = runs.unwrap_or(scenario.runs);
    if runs == 0 {
        bail!("--runs must be at least 1");
    }
    let bar = ProgressBar::new(runs as u64).with_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} runs, {elapsed} (eta {eta})")
            .expect("a valid template")
            .progress_chars("=> "),
    );
    bar.set_message(scenario.name.clone());
    let start = Instant::now();
    let evaluation = eval::evaluate(&scenario, runs, &methods, &|| bar.inc(1))?;
    let wall_s = start.elapsed().as_secs_f64();
    bar.finish_and_clear();
    let data = report::DataSource::Simulated { seed: scenario.seed };
    finish(&scenario, data, &evaluation, wall_s, out)
}

fn finish(
    scenario: &Scenario,
    data: report::DataSource,
    evaluation: &Evaluation,
    wall_s: f64,
    out: &Path,
) -> Result<()> {
    let summary = report::Summary::new(scenario, data, wall_s, evaluation);
    report::write_all(out, &summary, evaluation, scenario)?;
    println!(
        "{}: {} run(s) x {} scans in {:.2} s",
        scenario.name, evaluation.runs, evaluation.scans, wall_s
    );
    println!(
        "{:<12} {:>10} {:>10} {:>10}",
        "method", "OSPA (m)", "|card err|", "OSPA2 (m)"
    );
    let fmt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.3}"));
    let rows = evaluation.methods.iter().map(|(m, s)| (m.name().to_string(), s));
    let lag = evaluation.lag;
    let lagged = evaluation.lagged.iter().map(|(m, s)| (format!("{m}@lag{lag}"), s));
    for (name, s) in rows.chain(lagged) {
        println!(
            "{:<12} {:>10} {:>10} {:>10}",
            name,
            fmt(s.mean_ospa),
            fmt(s.mean_abs_cardinality_error),
            fmt(s.ospa2)
        );
    }
    println!("outputs in {}", out.display());
    Ok(())
}

fn generate_scenario(spec: &generate::GenerateSpec, out: &Path) -> Result<()> {
    let problems = spec.problems();
    if !problems.is_empty() {
        bail!("{}", problems.join("\n"));
    }
    let text = generate::scenario_toml(spec);
    // What was generated must load as it will be loaded.
    scenario_file::parse_scenario(&text, out)?;
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    }
    std::fs::write(out, text).with_context(|| format!("{}: cannot write", out.display()))?;
    println!(
        "{}: {} targets, {} sensors, {} scans written to {}",
        generate::scenario_name(spec),
        spec.targets,
        spec.sensors,
        spec.scans,
        out.display()
    );
    Ok(())
}

fn generate_network(spec: &generate::GenerateSpec, scenario: &Path, out: &Path, period_ms: u64) -> Result<()> {
    let dir = out
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let scenario_abs =
        std::path::absolute(scenario).with_context(|| format!("{}: cannot resolve", scenario.display()))?;
    let dir_abs = std::path::absolute(dir).with_context(|| format!("{}: cannot resolve", dir.display()))?;
    // Relative when the scenario is under the network's folder, else absolute.
    let path = scenario_abs.strip_prefix(&dir_abs).unwrap_or(&scenario_abs);
    let text = generate::network_toml(spec, &path.display().to_string(), period_ms);
    std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    std::fs::write(out, text).with_context(|| format!("{}: cannot write", out.display()))?;
    // What was written must load as `launch` will load it.
    Network::load(out)?;
    println!("network for it written to {}", out.display());
    Ok(())
}

fn export(config: &Path, run: u64, seed: Option<u64>, out: &Path) -> Result<()> {
    let scenario = load(config, seed, None)?;
    let data = eval::simulate_run(&scenario, run);
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    }
    let file = std::fs::File::create(out).with_context(|| format!("{}: cannot create", out.display()))?;
    recording::write_run(
        &data,
        scenario.motion.period,
        std::io::BufWriter::new(file),
        &out.display().to_string(),
    )?;
    println!("run {run} of {} written to {}", scenario.name, out.display());
    Ok(())
}

fn track(config: &Path, measurements: &Path, lag: Option<usize>, methods: &str, out: &Path) -> Result<()> {
    let scenario = load(config, None, lag)?;
    let methods = parse_methods(methods)?;
    let file = std::fs::File::open(measurements).with_context(|| format!("{}: cannot open", measurements.display()))?;
    let data = recording::read_run(std::io::BufReader::new(file), measurements)?;
    let start = Instant::now();
    let evaluation = eval::evaluate_recorded(&scenario, data, &methods)
        .with_context(|| format!("{} with {}", measurements.display(), config.display()))?;
    let name = measurements.display().to_string();
    let data = report::DataSource::Recorded { measurements: &name };
    finish(&scenario, data, &evaluation, start.elapsed().as_secs_f64(), out)
}

fn check(config: &Path) -> Result<()> {
    let text = scenario_file::read_file(config)?;
    let result =
        if scenario_file::looks_like_network(&text) {
            Network::from_toml(&text, config).map(|n| {
            let fed = producer::fed_sensors(&n);
            let pace = if fed.len() == n.config.sensors.len() {
                "paced by their producers".to_string()
            } else if n.config.scan_period_ms == 0 {
                "as fast as the slowest node".to_string()
            } else {
                format!("every {} ms", n.config.scan_period_ms)
            };
            let mut line = format!(
                "network `{}`: {} sensor nodes ({} fed by their measurement service), {} fusion nodes, {} scans {pace}",
                n.config.name,
                n.config.sensors.len(),
                fed.len(),
                n.config.fusion.len(),
                n.scans(),
            );
            if !n.config.hosts.is_empty() {
                let _ = write!(line, "; on {} hosts: {}", n.config.hosts.len(), hosts::placement(&n.config));
                let crossing = hosts::crossings(&n.config);
                let _ = write!(line, "; {} services cross hosts", crossing.len());
            }
            line
        })
        } else {
            scenario_file::parse_scenario(&text, config).map(|s: Scenario| {
                format!(
                    "scenario `{}`, {} sensors, {} targets, {} scans",
                    s.name,
                    s.sensors.len(),
                    s.targets.len(),
                    s.scans
                )
            })
        };
    match result {
        Ok(summary) => {
            println!("{}: ok ({summary})", config.display());
            Ok(())
        }
        Err(e @ ConfigError::Io { .. }) => Err(e.into()),
        Err(e) => {
            for p in e.problems() {
                println!("{}: {p}", config.display());
            }
            bail!("{}: invalid", config.display())
        }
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
    net.check_host(host.as_deref()).map_err(anyhow::Error::msg)?;
    if host.is_some() && !cfg!(feature = "hosts") {
        bail!(
            "launch --host starts this host's bridge, and this labelfuse was built without it (feature `hosts`, on by default): build it with `cargo build --release --features hosts`"
        );
    }
    let role = host.as_ref().map_or("launch".to_string(), |h| format!("launch-{h}"));
    let _claim = labelfuse::daemon::node::claim(&net.config.domain, &net.config.name, &role)?;
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [
        signal_hook::consts::SIGINT,
        signal_hook::consts::SIGTERM,
        signal_hook::consts::SIGHUP,
    ] {
        signal_hook::flag::register(sig, Arc::clone(&stop)).context("installing the signal handler")?;
    }
    let (dir, temporary) = match out {
        Some(d) => (d, false),
        None => (
            std::env::temp_dir().join(format!("labelfuse-launch-{}", std::process::id())),
            true,
        ),
    };
    let bin_dir = std::env::current_exe()
        .context("locating this executable")?
        .parent()
        .map(Path::to_path_buf)
        .context("locating the node executables")?;
    let exes: &[&str] = if host.is_some() {
        &["sensor-node", "fusion-node", "labelfuse"]
    } else {
        &["sensor-node", "fusion-node"]
    };
    for exe in exes {
        if !bin_dir.join(exe).is_file() {
            bail!(
                "{exe} not found in {} (launch starts it as a process): build every binary with `cargo build --release`",
                bin_dir.display()
            );
        }
    }
    let opts = supervisor::LaunchOptions {
        scans,
        out: dir.clone(),
        bin_dir,
        extra_args: Default::default(),
        host: host.clone(),
        epoch_ms,
    };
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
        bail!("interrupted");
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
    Ok(())
}

fn replay(config: &Path, recording_file: &Path, speed: f64, connect_timeout_s: u64) -> Result<()> {
    let net = Network::load(config)?;
    let file =
        std::fs::File::open(recording_file).with_context(|| format!("{}: cannot open", recording_file.display()))?;
    let data = recording::read_run(std::io::BufReader::new(file), recording_file)?;
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop)).context("installing the signal handler")?;
    }
    let sensors = producer::fed_sensors(&net);
    eprintln!(
        "replay: waiting for sensor nodes {sensors:?} of `{}` to subscribe (at most {connect_timeout_s} s)",
        net.config.name
    );
    let bar = ProgressBar::new(u64::from(net.scans())).with_style(
        ProgressStyle::with_template("replay [{bar:40}] scan {pos}/{len}, {elapsed}")
            .expect("a valid template")
            .progress_chars("=> "),
    );
    let report = producer::replay(
        &net,
        &data,
        speed,
        std::time::Duration::from_secs(connect_timeout_s),
        &stop,
        |_| bar.inc(1),
    )
    .with_context(|| format!("{} to {}", recording_file.display(), config.display()))?;
    bar.finish_and_clear();
    if report.interrupted {
        bail!("interrupted after {} scans", report.scans);
    }
    println!(
        "replayed {} scans ({} messages) of {} to sensors {sensors:?}",
        report.scans,
        report.messages,
        recording_file.display()
    );
    Ok(())
}

fn status(config: &Path, watch: bool, host: Option<&str>) -> Result<()> {
    let net = Network::load(config)?;
    net.check_host(host).map_err(anyhow::Error::msg)?;
    let mut watcher = labelfuse::daemon::status::Watcher::open(&net, host)?;
    // Every node publishes once a second: a little more hears each.
    let mut window = std::time::Duration::from_millis(1200);
    loop {
        if !watcher.gather(window)? {
            return Ok(());
        }
        print!("{}", watcher.table(&net));
        if !watch {
            return Ok(());
        }
        println!();
        window = std::time::Duration::from_secs(1);
    }
}

fn view(
    config: Option<&Path>,
    replay: Option<&Path>,
    addr: std::net::SocketAddr,
    allow_remote: bool,
    host: Option<&str>,
) -> Result<()> {
    use labelfuse::view::{live, replay::Run, server};
    let flag = transport::termination_flag();
    let stopped = move || flag.load(std::sync::atomic::Ordering::SeqCst);
    let announce = |what: String| {
        move |bound: std::net::SocketAddr| {
            println!("view: {what} on http://{bound}/ (Ctrl-C stops)");
            let _ = std::io::stdout().flush();
        }
    };
    if let Some(file) = replay {
        let run = Run::read(file)?;
        let name = file.display().to_string();
        let scene = match config {
            Some(c) => {
                let (scenario, scans) = scene_source(c)?;
                run.scene_of(&name, &scenario, scans)
                    .map_err(|e| anyhow::anyhow!("{}: {e}", c.display()))?
            }
            None => run.bare_scene(&name),
        };
        let what = format!("{} ({} frames)", name, run.frames.len());
        server::serve(
            server::Content::Replay { scene, run },
            addr,
            allow_remote,
            announce(what),
            stopped,
        )?;
        return Ok(());
    }
    let config = config.context("--config or --replay is required")?;
    let net = Network::load(config)?;
    net.check_host(host).map_err(anyhow::Error::msg)?;
    let cfg = &net.config;
    let scene = live::scene(&net);
    let hub = Arc::new(live::Hub::default());
    // The server stops with the follower too, so that its error is seen.
    let follower_ended = Arc::new(AtomicBool::new(false));
    let follower = {
        let (net, hub, ended) = (net.clone(), Arc::clone(&hub), Arc::clone(&follower_ended));
        let host = host.map(str::to_owned);
        std::thread::spawn(move || {
            let r = live::follow(&net, &hub, host.as_deref());
            ended.store(true, std::sync::atomic::Ordering::SeqCst);
            r
        })
    };
    let what = format!("network `{}` (domain `{}`)", cfg.name, cfg.domain);
    let stop = move || stopped() || follower_ended.load(std::sync::atomic::Ordering::SeqCst);
    let served = server::serve(
        server::Content::Live { scene, hub },
        addr,
        allow_remote,
        announce(what),
        stop,
    );
    transport::termination_flag().store(true, std::sync::atomic::Ordering::SeqCst);
    let followed = follower
        .join()
        .map_err(|_| anyhow::anyhow!("the network follower panicked"))?;
    served?;
    followed?;
    Ok(())
}

/// The scenario (and its scan count) of a scenario or network file.
fn scene_source(file: &Path) -> Result<(Scenario, u32)> {
    let text = std::fs::read_to_string(file).with_context(|| format!("{}: cannot read", file.display()))?;
    if scenario_file::looks_like_scenario(&text) {
        let s = scenario_file::load_scenario(file)?;
        let scans = s.scans;
        Ok((s, scans))
    } else {
        let net = Network::load(file)?;
        let scans = net.config.scans.unwrap_or(net.scenario.scans);
        Ok((net.scenario, scans))
    }
}

/// `labelfuse bridge`: this host's end of the services that cross hosts.
#[cfg(feature = "hosts")]
fn bridge(config: &Path, host: &str) -> Result<()> {
    let net = Network::load(config)?;
    let report = labelfuse::daemon::bridge::run(&net, host)?;
    let quantiles = |what: &str, q: Option<(f64, f64)>| {
        q.map_or(String::new(), |(p50, p99)| {
            format!("; {what} p50 {p50:.0} µs, p99 {p99:.0} µs")
        })
    };
    eprintln!(
        "bridge {host}: {} messages sent, {} received (largest {:.1} KiB), {} refused{}{}",
        report.sent,
        report.received,
        report.largest as f64 / 1024.0,
        report.refused,
        quantiles("send to put", report.pickup_us),
        quantiles("send to arrival", report.latency_us),
    );
    Ok(())
}

#[cfg(not(feature = "hosts"))]
fn bridge(config: &Path, _host: &str) -> Result<()> {
    Network::load(config)?;
    bail!(
        "this labelfuse was built without the bridge (feature `hosts`, on by default): \
         build it with `cargo build --release --features hosts`"
    )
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
    for f in net.fusion_on(host) {
        let path = dir.join(format!("{}.jsonl", f.id));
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
        println!(
            "fusion/{}: {fused} scans fused, {partial} without every input, gaps: {} \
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

/// `"<node> did not fuse scans 3-5"` for every fusion node whose output
/// lacks a scan of `0..scans` or marks it as a gap.
fn unfused(net: &Network, host: Option<&str>, dir: &Path, scans: u32) -> Vec<String> {
    net.fusion_on(host)
        .filter_map(|f| {
            let lines = consensus_log::read(&dir.join(format!("{}.jsonl", f.id))).unwrap_or_default();
            let missing = consensus_log::unfused_scans(&lines, scans);
            (!missing.is_empty()).then(|| format!("{} did not fuse scans {}", f.id, consensus_log::ranges(&missing)))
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

/// What `listen` listens to: a fusion node, a sensor, or a service by name.
struct Heard {
    id: Option<String>,
    sensor: Option<u32>,
    service: Option<String>,
    lagged: bool,
}

fn listen(config: &Path, heard: Heard, out: Option<PathBuf>, count: Option<u32>, timeout: Option<f64>) -> Result<()> {
    let net = Network::load(config)?;
    let name = &net.config.name;
    let service = match heard {
        Heard { service: Some(s), .. } => s,
        Heard { sensor: Some(id), .. } => {
            if net.sensor_node(id).is_none() {
                let ids: Vec<String> = net.config.sensors.iter().map(|s| s.id.to_string()).collect();
                bail!("{}: no sensor {id} (its sensors: {})", config.display(), ids.join(", "));
            }
            transport::sensor_service(name, id)
        }
        Heard { id, lagged, .. } => {
            let id = id.unwrap_or_else(|| net.config.fusion[0].id.clone());
            if net.fusion_node(&id).is_none() {
                let ids: Vec<&str> = net.config.fusion.iter().map(|f| f.id.as_str()).collect();
                bail!(
                    "{}: no fusion node `{id}` (its fusion nodes: {})",
                    config.display(),
                    ids.join(", ")
                );
            }
            if !lagged {
                transport::fusion_service(name, &id)
            } else if net.scenario.estimate.lag == 0 {
                bail!(
                    "{}: fusion node `{id}` publishes no lagged consensus: its scenario's estimate.lag is 0",
                    config.display()
                );
            } else {
                transport::fusion_lag_service(name, &id)
            }
        }
    };
    let timeout = match timeout {
        Some(t) if !(t.is_finite() && t > 0.0) => bail!("--timeout must be a positive number of seconds, found {t}"),
        t => t.map(std::time::Duration::from_secs_f64),
    };
    let mut file = match &out {
        Some(p) => Some(std::io::BufWriter::new(
            std::fs::File::create(p).with_context(|| format!("{}: cannot create", p.display()))?,
        )),
        None => None,
    };
    eprintln!(
        "listen: waiting on {service} (domain `{}`){}",
        net.config.domain,
        timeout.map_or(String::from("; Ctrl-C stops"), |t| format!(
            "; stops after {} s without a message",
            t.as_secs_f64()
        ))
    );
    let threshold = net.scenario.filter.estimate_threshold;
    let mut seen = 0u32;
    let end = consensus::listen(
        &net.config.domain,
        &service,
        net.config.max_message_bytes,
        net.auth_key.as_ref(),
        timeout,
        |header, tracks, contributors| {
            let estimates = labelfuse::types::extract_estimates(tracks, threshold);
            let (sender, sensor) = if header.sender_is_fusion() {
                (format!("fusion/{}", header.sender), None)
            } else {
                (format!("sensor/{}", header.sender), header.sender.as_str().parse().ok())
            };
            let mut line = Vec::new();
            let (scan, time) = (header.scan as usize, header.scan_time);
            report::write_heard_line(&mut line, &sender, sensor, scan, time, &estimates, contributors)?;
            std::io::stdout().write_all(&line)?;
            if let Some(f) = file.as_mut() {
                f.write_all(&line)?;
                f.flush()?;
            }
            seen += 1;
            Ok(count.is_none_or(|c| seen < c))
        },
    )?;
    match end {
        consensus::ListenEnd::Silent if seen == 0 => bail!(
            "no message on {service} within {} s: is the network running (labelfuse launch)?",
            timeout.map_or(0.0, |t| t.as_secs_f64())
        ),
        consensus::ListenEnd::Silent => {
            eprintln!("listen: no message for a while; stopping after {seen} messages");
            Ok(())
        }
        consensus::ListenEnd::Done | consensus::ListenEnd::Interrupted => Ok(()),
    }
}
