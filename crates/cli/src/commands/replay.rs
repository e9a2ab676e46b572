//! Publish a recording to the sensor nodes of a network that take their
//! measurements from their service (`source = "service"`), paced by the
//! recording's scan times (on own clocks, each sensor's scans in time
//! order). Start the network first (`launch`). Or (`--mcap`) publish what
//! `labelfuse record` recorded: the sensors' posteriors to the network's
//! fusion nodes, or the measurements to its fed sensors.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use anyhow::{Context, Result, bail};
use labelfuse::io::recording;
use labelfuse_daemon::network::Network;
use labelfuse_daemon::producer;

use super::progress;

#[derive(clap::Args)]
pub struct Args {
    /// Network file.
    #[arg(long)]
    config: PathBuf,
    /// Measurements CSV (docs/formats.md); it must have rows for every
    /// sensor fed by its service.
    #[arg(long, required_unless_present = "mcap", conflicts_with = "mcap")]
    recording: Option<PathBuf>,
    /// An MCAP recording (`labelfuse record`, `launch --record`): its
    /// messages are sent again, payloads unchanged, paced as recorded.
    #[arg(long)]
    mcap: Option<PathBuf>,
    /// With --mcap, what to send: `posteriors` (every sensor's, to the
    /// fusion nodes: run them alone, `fusion-node --config … --id …`) or
    /// `measurements` (to the sensor nodes fed by their service).
    #[arg(long, default_value = "posteriors", requires = "mcap")]
    feed: String,
    /// Replay speed: 1 is real time, 10 ten times faster.
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Seconds to wait for the sensor nodes to subscribe.
    #[arg(long, default_value_t = 30)]
    connect_timeout_s: u64,
}

pub fn run(args: Args) -> Result<()> {
    match (&args.mcap, &args.recording) {
        (Some(mcap), _) => replay_mcap(&args.config, mcap, &args.feed, args.speed, args.connect_timeout_s),
        (None, Some(csv)) => replay(&args.config, csv, args.speed, args.connect_timeout_s),
        (None, None) => bail!("give --recording <file.csv> or --mcap <file.mcap>"),
    }
}

fn stop_on_signals() -> Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop)).context("installing the signal handler")?;
    }
    Ok(stop)
}

fn replay_mcap(config: &Path, file: &Path, feed: &str, speed: f64, connect_timeout_s: u64) -> Result<()> {
    use labelfuse_record::replay::{self, Feed};
    let feed = match feed {
        "posteriors" => Feed::Posteriors,
        "measurements" => Feed::Measurements,
        other => bail!("--feed: `{other}` is not one of posteriors, measurements"),
    };
    if !(speed.is_finite() && speed > 0.0) {
        bail!("--speed must be a positive factor, found {speed}");
    }
    let net = Network::load(config)?;
    let rec = labelfuse_record::read(file)?;
    let plan = replay::plan(&net, &rec, feed).with_context(|| format!("{} to {}", file.display(), config.display()))?;
    let stop = stop_on_signals()?;
    eprintln!(
        "replay: {} messages of {}; waiting for the readers of `{}` to subscribe (at most {connect_timeout_s} s)",
        plan.len(),
        file.display(),
        net.config.name
    );
    let bar = progress(plan.len() as u64, "replay [{bar:40}] message {pos}/{len}, {elapsed}");
    let done = replay::replay(
        &net,
        &plan,
        feed,
        speed,
        std::time::Duration::from_secs(connect_timeout_s),
        &stop,
        |_| bar.inc(1),
    )
    .with_context(|| format!("{} to {}", file.display(), config.display()))?;
    bar.finish_and_clear();
    if done.interrupted {
        bail!("interrupted after {} messages", done.messages);
    }
    println!("replayed {} messages of {}", done.messages, file.display());
    Ok(())
}

fn replay(config: &Path, recording_file: &Path, speed: f64, connect_timeout_s: u64) -> Result<()> {
    let net = Network::load(config)?;
    let file =
        std::fs::File::open(recording_file).with_context(|| format!("{}: cannot open", recording_file.display()))?;
    let input = std::io::BufReader::new(file);
    let kind = |id| net.scenario.measurement_kind(id);
    // On own clocks each sensor's rows count and time its own scans.
    let data = if net.scenario.synchronous() {
        recording::read_run_for(input, recording_file, &kind)?
    } else {
        recording::read_run_on_own_clocks(input, recording_file, &kind)?
    };
    let plan = producer::replay_plan(&net, &data)
        .with_context(|| format!("{} to {}", recording_file.display(), config.display()))?;

    let stop = stop_on_signals()?;
    let sensors = producer::fed_sensors(&net);
    eprintln!(
        "replay: waiting for sensor nodes {sensors:?} of `{}` to subscribe (at most {connect_timeout_s} s)",
        net.config.name
    );
    let bar = progress(plan.len() as u64, "replay [{bar:40}] message {pos}/{len}, {elapsed}");
    let report = producer::replay(
        &net,
        &plan,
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
    let own = if net.scenario.synchronous() {
        ""
    } else {
        ", each sensor's on its own clock"
    };
    println!(
        "replayed {} scans ({} messages{own}) of {} to sensors {sensors:?}",
        report.scans,
        report.messages,
        recording_file.display()
    );
    Ok(())
}
