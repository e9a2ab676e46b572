//! Subscribe to a fusion node's consensus (or a sensor's posterior) and
//! print every message as a JSON line (the `estimates.jsonl` line, with
//! its sender and covariances).

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use labelfuse::io::report;
use labelfuse_daemon::listen as consensus;
use labelfuse_daemon::network::Network;
use labelfuse_daemon::transport;

#[derive(clap::Args)]
pub struct Args {
    /// Network file (gives the iceoryx2 domain and the service names).
    #[arg(long)]
    config: PathBuf,
    /// Fusion node to listen to (default: the first in the file); in a
    /// network with no centre (`[consensus]`), the sensor id of the node
    /// whose consensus (its round L) to listen to (default: the first).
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
}

pub fn run(args: Args) -> Result<()> {
    let heard = Heard {
        id: args.id,
        sensor: args.sensor,
        service: args.service,
        lagged: args.lagged,
    };
    listen(&args.config, heard, args.out, args.count, args.timeout)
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
    let service = service_of(&net, config, heard)?;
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

/// The service `heard` names in network `net` (read from `config`), or why
/// it names none.
fn service_of(net: &Network, config: &Path, heard: Heard) -> Result<String> {
    let name = &net.config.name;
    Ok(match heard {
        Heard { service: Some(s), .. } => s,
        Heard { sensor: Some(id), .. } => {
            if net.sensor_node(id).is_none() {
                let ids: Vec<String> = net.config.sensors.iter().map(|s| s.id.to_string()).collect();
                bail!("{}: no sensor {id} (its sensors: {})", config.display(), ids.join(", "));
            }
            transport::sensor_service(name, id)
        }
        Heard { id, lagged, .. } => {
            let outputs = net.outputs();
            let Some(o) = outputs.iter().find(|o| id.as_ref().is_none_or(|id| *id == o.id)) else {
                let ids: Vec<&str> = outputs.iter().map(|o| o.id.as_str()).collect();
                let what = if net.config.consensus.is_some() {
                    "fusion node or consensus node"
                } else {
                    "fusion node"
                };
                bail!(
                    "{}: no {what} `{}` (its {what}s: {})",
                    config.display(),
                    id.unwrap_or_default(),
                    ids.join(", ")
                );
            };
            let id = o.id.clone();
            if !lagged {
                o.service.clone()
            } else if !o.fusion_node {
                bail!(
                    "{}: consensus node {id} publishes no lagged consensus (only fusion nodes do)",
                    config.display()
                );
            } else if net.scenario.estimate.lag == 0 {
                bail!(
                    "{}: fusion node `{id}` publishes no lagged consensus: its scenario's estimate.lag is 0",
                    config.display()
                );
            } else {
                transport::fusion_lag_service(name, &id)
            }
        }
    })
}
