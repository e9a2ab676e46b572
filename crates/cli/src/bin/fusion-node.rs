//! `fusion-node`: subscribes to its inputs, fuses every scan with GCI-LSM and
//! publishes consensus tracks over iceoryx2.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use labelfuse_daemon::Ending;
use labelfuse_daemon::fusion_node::{FusionOptions, run_fusion};

#[derive(Parser)]
#[command(
    version,
    about = "Run one fusion node of a network: wait for each scan from its inputs up to the deadline, fuse with GCI-LSM, publish the consensus."
)]
struct Args {
    /// Network file (e.g. config/networks/scenario2.toml).
    #[arg(long)]
    config: PathBuf,
    /// Fusion node id, as in the network's `[[fusion]]`.
    #[arg(long)]
    id: String,
    /// Scans to fuse (default: the network's).
    #[arg(long)]
    scans: Option<u32>,
    /// Also write every consensus as a JSON line to this file.
    #[arg(long)]
    out: Option<PathBuf>,
    /// A restart: append to --out and resume after its last scan, with its
    /// consensus labels; scans missed while down are marked as gaps.
    #[arg(long, requires = "out")]
    resume: bool,
    /// Wall-clock time of scan 0 in ms since the Unix epoch (set by
    /// `labelfuse launch`): a resuming node skips to the scan that is due.
    #[arg(long)]
    epoch_ms: Option<u64>,
}

fn main() -> ExitCode {
    labelfuse_daemon::process::init_logging();
    labelfuse_daemon::process::termination_signals();
    let args = Args::parse();
    let opts = FusionOptions {
        scans: args.scans,
        out: args.out.clone(),
        resume: args.resume,
        epoch_ms: args.epoch_ms,
    };
    let mut keyed = false;
    let result = labelfuse_cli::with_network(&args.config, |net| {
        keyed = net.auth_key.is_some();
        run_fusion(net, &args.id, &opts)
    });
    match result {
        Ok(r) => {
            let pct = |q: f64| r.latency.quantile(q).map_or(0.0, |ns| ns / 1e3);
            eprintln!(
                "fusion-node {}: published {} scans, rejected {} messages ({} not forward, {} outside the window, {} replayed), \
                 {} late, {} deadline misses, {} gaps; last input to consensus p50 < {:.0} us, p99 < {:.0} us",
                args.id,
                r.published,
                r.rejected + r.not_forward + r.out_of_window + r.replayed,
                r.not_forward,
                r.out_of_window,
                r.replayed,
                r.late,
                r.deadline_misses,
                r.gaps,
                pct(0.5),
                pct(0.99)
            );
            if r.ending == Some(Ending::Interrupted) {
                ExitCode::from(130)
            } else if r.not_forward > 0 {
                // An input's scans repeated or went back: a second publisher
                // speaks for it, and what it said may be in the consensus.
                let advice = if keyed {
                    "a node of the network runs twice, or a process outside it holds the network's key"
                } else {
                    "a node of the network runs twice, or another process publishes on its service: \
                     give the network an auth_key_file"
                };
                eprintln!(
                    "fusion-node {}: error: {} messages repeated or went back in an input's scans: \
                     two publishers speak for one input ({advice})",
                    args.id, r.not_forward
                );
                ExitCode::from(3)
            } else {
                ExitCode::SUCCESS
            }
        }
        Err(e) => {
            eprintln!("fusion-node {}: error: {e:#}", args.id);
            ExitCode::FAILURE
        }
    }
}
