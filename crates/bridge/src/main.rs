//! `labelfuse-bridge`: this host's end of the services that cross between
//! the hosts of a split network, over Zenoh. `labelfuse launch --host H`
//! starts it beside the host's nodes (and restarts it like one); it can be
//! run by hand the same way.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use labelfuse_daemon::network::Network;

#[derive(Parser)]
#[command(
    name = "labelfuse-bridge",
    version,
    about = "Carry the services that cross from this host to the others of a split labelfuse network over Zenoh (started by `labelfuse launch --host`)."
)]
struct Args {
    /// Network file (its `[[hosts]]` give the endpoints).
    #[arg(long)]
    config: PathBuf,
    /// This host's name in `[[hosts]]`.
    #[arg(long)]
    host: String,
}

fn main() -> ExitCode {
    // A bridge writes to sockets: Rust's SIGPIPE-ignored stays, so that a
    // peer closing its end is an error to handle (EPIPE), not a kill.
    labelfuse_daemon::process::init_logging();
    labelfuse_daemon::process::termination_signals();
    let args = Args::parse();
    let run = || -> anyhow::Result<_> {
        let net = Network::load(&args.config)?;
        Ok(labelfuse_bridge::run(&net, &args.host)?)
    };
    let result = run();
    labelfuse_daemon::transport::remove_leftovers();
    match result {
        Ok(report) => {
            eprintln!("bridge {}: {report}", args.host);
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
