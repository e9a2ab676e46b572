//! Every node of a running network: pid, running / ended / silent /
//! dead / not started, scan rate, scans done, contributors, latency p50 / p99, refused,
//! late and early messages, RSS; from the statistics each node
//! publishes once a second.

use std::path::{Path, PathBuf};

use anyhow::Result;
use labelfuse_daemon::network::Network;

#[derive(clap::Args)]
pub struct Args {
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
}

pub fn run(args: Args) -> Result<()> {
    status(&args.config, args.watch, args.host.as_deref())
}

fn status(config: &Path, watch: bool, host: Option<&str>) -> Result<()> {
    let net = Network::load(config)?;
    net.check_host(host)?;
    let mut watcher = labelfuse_daemon::status::Watcher::open(&net, host)?;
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
