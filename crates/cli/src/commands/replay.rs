//! Publish a recording to the sensor nodes of a network that take their
//! measurements from their service (`source = "service"`), paced by the
//! recording's scan times. Start the network first (`launch`).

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
    #[arg(long)]
    recording: PathBuf,
    /// Replay speed: 1 is real time, 10 ten times faster.
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Seconds to wait for the sensor nodes to subscribe.
    #[arg(long, default_value_t = 30)]
    connect_timeout_s: u64,
}

pub fn run(args: Args) -> Result<()> {
    replay(&args.config, &args.recording, args.speed, args.connect_timeout_s)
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
    let bar = progress(u64::from(net.scans()), "replay [{bar:40}] scan {pos}/{len}, {elapsed}");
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
