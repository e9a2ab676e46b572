//! `sensor-node`: one sensor's LMB filter as its own process, publishing its
//! posterior over iceoryx2 after every scan.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use labelfuse_daemon::Ending;
use labelfuse_daemon::sensor_node::{BeforePublish, SensorOptions, run_sensor};

#[derive(Parser)]
#[command(
    version,
    about = "Run one sensor of a network: simulate its measurements, read them from a recording or take them from its measurement service (source = \"service\"), run its LMB filter, publish the posterior every scan."
)]
struct Args {
    /// Network file (e.g. config/networks/scenario2.toml).
    #[arg(long)]
    config: PathBuf,
    /// Sensor id, as in the network's `[[sensors]]`.
    #[arg(long)]
    id: u32,
    /// Scans to run (default: the network's).
    #[arg(long)]
    scans: Option<u32>,
    /// Wall-clock time of scan 0 in ms since the Unix epoch (set by `labelfuse
    /// launch` so that a restarted sensor resumes at the scan that is due).
    #[arg(long)]
    epoch_ms: Option<u64>,
    /// Fault injection for tests: delay scan SCAN by MS milliseconds
    /// (repeatable, `SCAN=MS`).
    #[arg(long, value_parser = parse_delay)]
    delay: Vec<(u32, u64)>,
    /// Seconds to wait for the fusion nodes to subscribe.
    #[arg(long, default_value_t = 10)]
    connect_timeout_s: u64,
    /// In a consensus network (`[consensus]`): write this node's consensus
    /// here, a line per scan as a fusion node's file.
    #[arg(long)]
    out: Option<std::path::PathBuf>,
}

fn parse_delay(s: &str) -> Result<(u32, u64), String> {
    let (a, b) = s.split_once('=').ok_or("expected SCAN=MS")?;
    Ok((
        a.parse().map_err(|e| format!("scan: {e}"))?,
        b.parse().map_err(|e| format!("ms: {e}"))?,
    ))
}

/// `--delay SCAN=MS`: scan SCAN waits MS more before it is published (a
/// slow or stalled sensor, for the tests); a termination request still ends
/// the wait.
fn injected_delays(delays: Vec<(u32, u64)>) -> Option<BeforePublish> {
    if delays.is_empty() {
        return None;
    }
    Some(Box::new(move |k, node| match delays.iter().find(|(s, _)| *s == k) {
        Some(&(_, ms)) => {
            tracing::debug!(scan = k, ms, "injected delay");
            labelfuse_daemon::transport::sleep(node, Duration::from_millis(ms))
        }
        None => true,
    }))
}

fn main() -> ExitCode {
    labelfuse_daemon::process::init_logging();
    labelfuse_daemon::process::termination_signals();
    let args = Args::parse();
    let opts = SensorOptions {
        scans: args.scans,
        epoch_ms: args.epoch_ms,
        connect_timeout: Some(Duration::from_secs(args.connect_timeout_s)),
        before_publish: injected_delays(args.delay.clone()),
        out: args.out.clone(),
    };
    let result = labelfuse_cli::with_network(&args.config, |net| run_sensor(net, args.id, opts));
    if let Ok(r) = &result
        && let Some(c) = &r.rounds
    {
        // One write: beside its neighbours' on launch's stderr, a line
        // written in pieces would interleave with theirs.
        let line = format!(
            "sensor-node {}: consensus over {} scans: {} round messages taken, {} published, \
             {} neighbours' densities missed at a round's deadline, {} refused\n",
            args.id, r.scans_done, c.received, c.published, c.missed, c.refused
        );
        let _ = std::io::Write::write_all(&mut std::io::stderr(), line.as_bytes());
    }
    match result {
        Ok(r) if r.ending == Some(Ending::Interrupted) => ExitCode::from(130),
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("sensor-node {}: error: {e:#}", args.id);
            ExitCode::FAILURE
        }
    }
}
