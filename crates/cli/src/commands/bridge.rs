//! Carry the services that cross from this host to the others of a split
//! network over Zenoh (`launch --host` starts it).
//!
//! The bridge is its own binary, `labelfuse-bridge`, so that `labelfuse`
//! does not link Zenoh: this command replaces itself with the one beside
//! it (which ignores SIGPIPE, as a process writing to sockets must).

use std::os::unix::process::CommandExt;
use std::path::PathBuf;

use anyhow::{Context, Result};
use labelfuse_daemon::network::Network;

use super::beside_me;

#[derive(clap::Args)]
pub struct Args {
    /// Network file (its `[[hosts]]` give the endpoints).
    #[arg(long)]
    config: PathBuf,
    /// This host's name in `[[hosts]]`.
    #[arg(long)]
    host: String,
}

pub fn run(args: Args) -> Result<()> {
    // Checked here too, so that a bad file is named before anything runs.
    Network::load(&args.config)?;
    let bridge = beside_me("labelfuse-bridge", "-p labelfuse-bridge")?;
    let err = std::process::Command::new(&bridge)
        .arg("--config")
        .arg(&args.config)
        .arg("--host")
        .arg(&args.host)
        .exec();
    Err(err).with_context(|| format!("{}: cannot run", bridge.display()))
}
