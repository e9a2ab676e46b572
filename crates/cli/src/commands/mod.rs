//! One module per subcommand, each with its `Args` and its `run`; what
//! several share (loading a scenario with the command line's overrides,
//! the method list, the thread pool, an evaluation's outputs) is here.

pub mod bridge;
pub mod check;
pub mod export;
pub mod generate;
pub mod launch;
pub mod listen;
pub mod record;
pub mod replay;
pub mod simulate;
pub mod status;
pub mod track;
pub mod view;

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use indicatif::{ProgressBar, ProgressStyle};
use labelfuse::eval::{DEFAULT_METHODS, Evaluation, Method, Scenario};
use labelfuse::fusion::network::Outage;
use labelfuse::io::config as scenario_file;
use labelfuse::io::report;

/// What `simulate` and `track` share: the methods, where the outputs go,
/// the lag and the threads.
#[derive(clap::Args)]
pub struct EvaluationArgs {
    /// Comma-separated methods: local (sensor 1's LMB), local:N (sensor
    /// N's LMB, to score each sensor), local-phd (sensor 1's GM-PHD), gci-lsm (label-space matching, the paper's
    /// method), gci-lmb (label-wise GCI), gci-gmb (K best fusion maps),
    /// gci-phd (GCI of GM-PHDs), consensus (every node of the scenario's
    /// [consensus] graph after L rounds with its neighbours, each scored as
    /// consensus:N; consensus:N one node). Default:
    /// local,gci-lsm,gci-lmb,gci-gmb,gci-phd.
    #[arg(long)]
    methods: Option<String>,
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
    /// Rounds L of the scenario's [consensus] (default: its `rounds`).
    #[arg(long)]
    rounds: Option<usize>,
    /// A consensus node dead over some scans, NODE@FROM (to the end) or
    /// NODE@FROM..UNTIL (UNTIL not included): it sends and reports nothing
    /// and its neighbours fuse without it. Repeatable; adds to the
    /// scenario's `consensus.down`.
    #[arg(long, value_parser = parse_outage)]
    down: Vec<Outage>,
}

/// `--down NODE@FROM[..UNTIL]`.
fn parse_outage(text: &str) -> std::result::Result<Outage, String> {
    let number = |s: &str, what: &str| {
        s.parse::<u32>()
            .map_err(|_| format!("expected NODE@FROM or NODE@FROM..UNTIL (whole numbers), found {what} {s:?}"))
    };
    let (node, scans) = text
        .split_once('@')
        .ok_or_else(|| format!("expected NODE@FROM or NODE@FROM..UNTIL, found {text:?}"))?;
    let (from, until) = match scans.split_once("..") {
        Some((a, b)) => (number(a, "FROM")?, Some(number(b, "UNTIL")?)),
        None => (number(scans, "FROM")?, None),
    };
    Ok(Outage {
        node: number(node, "NODE")?,
        from,
        until,
    })
}

/// The scenario with `--rounds` and `--down` applied to its [consensus],
/// checked as the table is.
fn with_consensus(mut scenario: Scenario, e: &EvaluationArgs) -> Result<Scenario> {
    if e.rounds.is_none() && e.down.is_empty() {
        return Ok(scenario);
    }
    let Some(c) = scenario.consensus.as_mut() else {
        bail!("--rounds and --down change the scenario's [consensus], and it has none (docs/formats.md)");
    };
    if let Some(l) = e.rounds {
        c.rounds = l;
    }
    c.down.extend(e.down.iter().copied());
    let (ids, positions) = scenario.sensor_layout();
    if let Some(c) = &scenario.consensus
        && let Some((key, message)) = c.problems(&ids, &positions).first()
    {
        bail!("--rounds/--down: {key}: {message}");
    }
    Ok(scenario)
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

fn load(config: &Path, seed: Option<u64>, lag: Option<usize>) -> Result<Scenario> {
    let mut scenario = scenario_file::load_scenario(config)?;
    if let Some(s) = seed {
        scenario.seed = s;
    }
    if let Some(l) = lag {
        scenario.set_lag(l).map_err(|e| anyhow::anyhow!("--{e}"))?;
    }
    Ok(scenario)
}

/// `--methods`, or the default.
fn parse_methods(text: Option<&str>) -> Result<Vec<Method>> {
    Method::parse_list(text.unwrap_or(DEFAULT_METHODS)).map_err(|e| anyhow::anyhow!("--methods: {e}"))
}

/// A progress bar on stderr: `template` with `{bar:40}`, `{pos}`, `{len}`.
fn progress(len: u64, template: &str) -> ProgressBar {
    let style = ProgressStyle::with_template(template).unwrap_or_else(|_| ProgressStyle::default_bar());
    ProgressBar::new(len).with_style(style.progress_chars("=> "))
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
    if let Some(c) = &summary.consensus {
        let rounds: Vec<String> = c.disagreement.iter().map(|d| format!("{d:.3}")).collect();
        println!(
            "consensus over {} nodes: mean OSPA {} m; disagreement by round (m): {}",
            c.nodes,
            fmt(c.mean_ospa_over_nodes),
            rounds.join(", ")
        );
    }
    if let Some(left_out) = &summary.outputs {
        println!("{left_out}");
    }
    println!("outputs in {}", out.display());
    Ok(())
}

/// The directory of this executable, where `launch` finds the binaries it
/// starts (`sensor-node`, `fusion-node`, `labelfuse-bridge`).
pub fn my_dir() -> Result<PathBuf> {
    std::env::current_exe()
        .context("locating this executable")?
        .parent()
        .map(Path::to_path_buf)
        .context("locating the node executables")
}

/// Binary `exe` beside this one, or an error saying how to build it
/// (`cargo build --release <package>`).
pub fn beside_me(exe: &str, package: &str) -> Result<PathBuf> {
    let path = my_dir()?.join(exe);
    if !path.is_file() {
        bail!(
            "{exe} not found in {} (it runs as a process of its own, found beside labelfuse): build it with `cargo build --release {package}`",
            path.parent().unwrap_or(Path::new(".")).display()
        );
    }
    Ok(path)
}
