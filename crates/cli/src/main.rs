//! `labelfuse`: the command line. `main` parses, dispatches to one
//! subcommand's `run` (a module each, in `commands/`, with its `Args`) and
//! maps an error to the exit status, once, here. The top of the workspace:
//! it uses `labelfuse-view`, `labelfuse-record`, `labelfuse-daemon` and `labelfuse`, and runs
//! `labelfuse-bridge` (a binary of its own) without linking it.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod commands;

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

#[derive(Subcommand)]
enum Command {
    /// Monte Carlo evaluation of a scenario: OSPA, cardinality and OSPA(2)
    /// per method, averaged over runs, with CSV tables and SVG figures.
    Simulate(commands::simulate::Args),
    /// Write the truth and every sensor's measurements of one simulated run
    /// as CSV (scan,sensor,kind,id,x,y,vx,vy,time; range,bearing for a
    /// range–bearing sensor).
    Export(commands::export::Args),
    /// Run the methods on recorded measurements (CSV as written by
    /// `export`); truth rows, when present, are used for scoring.
    Track(commands::track::Args),
    /// Write a random scenario file of any size: straight-line targets in a
    /// square region whose side (2000·√(N/5) m) keeps scenario 2's target
    /// density, sensors around its border, and (prior birth) one birth
    /// location at every target's birth point. The same seed gives the same
    /// file; run it with `simulate --config <file>`.
    Generate(commands::generate::Args),
    /// Validate a scenario or network file and print every problem with its
    /// key path.
    Check(commands::check::Args),
    /// Start every node of a network (config/networks/*.toml) as its own
    /// process, supervise them, and print the consensus tracks and, where the
    /// truth is known, the OSPA per scan.
    Launch(commands::launch::Args),
    /// Carry the services that cross from this host to the others of a split
    /// network over Zenoh: runs `labelfuse-bridge`, its own binary (started
    /// by `launch --host`).
    Bridge(commands::bridge::Args),
    /// Publish a recording to the sensor nodes of a network that take their
    /// measurements from their service (`source = "service"`), paced by the
    /// recording's scan times. Start the network first (`launch`).
    Replay(commands::replay::Args),
    /// A map in the browser: a running network live (`--config`: the
    /// region, the sensors, the consensus tracks with their 2σ ellipses and
    /// tails, each sensor's local tracks, node health), or a finished run
    /// with a scan slider (`--replay`). Read-only; serves on loopback.
    View(commands::view::Args),
    /// Every node of a running network: pid, running / ended / silent /
    /// dead / not started, scan rate, scans done, contributors, latency p50 / p99, refused,
    /// late and early messages, RSS; from the statistics each node
    /// publishes once a second.
    Status(commands::status::Args),
    /// Subscribe to a fusion node's consensus (or a sensor's posterior) and
    /// print every message as a JSON line (the `estimates.jsonl` line, with
    /// its sender and covariances).
    Listen(commands::listen::Args),
    /// Record every message of a running network (measurements, every
    /// posterior, every consensus, statistics) into an MCAP file, one JSON
    /// channel per service with its schema and a Foxglove scene of each
    /// consensus: open it in Foxglove, read it with any MCAP reader, or
    /// replay it (`replay --mcap`). A reader: no node waits for it.
    Record(commands::record::Args),
}

fn main() -> ExitCode {
    labelfuse_cli::default_sigpipe();
    labelfuse_daemon::process::init_logging();
    labelfuse_daemon::process::termination_signals();
    let cli = Cli::parse();
    let result = run(cli);
    // Its nodes are gone: if it was the last of a domain, leave nothing.
    labelfuse_daemon::transport::remove_leftovers();
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) if e.downcast_ref::<labelfuse_cli::Interrupted>().is_some() => {
            eprintln!("{e:#}");
            ExitCode::from(130)
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    use commands::*;
    match cli.command {
        Command::Simulate(args) => simulate::run(args),
        Command::Export(args) => export::run(args),
        Command::Track(args) => track::run(args),
        Command::Generate(args) => generate::run(args),
        Command::Check(args) => check::run(args),
        Command::Launch(args) => launch::run(args),
        Command::Bridge(args) => bridge::run(args),
        Command::Replay(args) => replay::run(args),
        Command::View(args) => view::run(args),
        Command::Status(args) => status::run(args),
        Command::Listen(args) => listen::run(args),
        Command::Record(args) => record::run(args),
    }
}
