//! `labelfuse record`: every message of a running network into one MCAP
//! file, until Ctrl-C or the network's end.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use anyhow::{Result, bail};
use labelfuse_daemon::network::Network;
use labelfuse_record::recorder::{self, Stopping, Summary};

#[derive(clap::Args)]
pub struct Args {
    /// Network file (gives the iceoryx2 domain, the services and the key).
    #[arg(long)]
    config: PathBuf,
    /// The MCAP file to write (replaced if it exists).
    #[arg(long)]
    out: PathBuf,
    /// Stop once the network has ended: this many seconds after the last
    /// of its publishers went, once something was recorded (0: only on
    /// Ctrl-C).
    #[arg(long, default_value_t = 2.0)]
    end_after: f64,
    /// Written (empty) once every service is subscribed: how `launch
    /// --record` knows the recorder is ready before it starts the nodes.
    #[arg(long, hide = true)]
    ready_file: Option<PathBuf>,
}

pub fn run(args: Args) -> Result<()> {
    if !(args.end_after.is_finite() && args.end_after >= 0.0) {
        bail!(
            "--end-after must be a number of seconds, at least 0, found {}",
            args.end_after
        );
    }
    let net = Network::load(&args.config)?;
    let stopping = Stopping {
        after_network: (args.end_after > 0.0).then(|| Duration::from_secs_f64(args.end_after)),
    };
    let topics = recorder::streams(&net).len();
    let stop = AtomicBool::new(false);
    let ready_file = args.ready_file.clone();
    let mut ready_error = None;
    let summary = recorder::record(
        &net,
        &args.out,
        &stop,
        stopping,
        || {
            eprintln!(
                "record: {topics} services of network `{}` into {}; Ctrl-C stops",
                net.config.name,
                args.out.display()
            );
            if let Some(f) = &ready_file {
                ready_error = std::fs::write(f, b"").err().map(|e| (f.clone(), e));
            }
        },
        |p| {
            eprint!(
                "\rrecord: {} messages, {:.1} MB read, {} publishers, {:.0} s   ",
                p.messages,
                p.bytes_read as f64 / 1e6,
                p.publishers,
                p.elapsed.as_secs_f64()
            );
        },
    )?;
    eprintln!();
    if let Some((f, e)) = ready_error {
        bail!("{}: cannot write the ready file: {e}", f.display());
    }
    print_summary(&summary, &args.out);
    Ok(())
}

/// CPU time of this process so far (user + system, s).
fn cpu_seconds() -> f64 {
    // SAFETY: getrusage writes the struct it is given and nothing else.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) } != 0 {
        return f64::NAN;
    }
    let t = |v: libc::timeval| v.tv_sec as f64 + v.tv_usec as f64 * 1e-6;
    t(usage.ru_utime) + t(usage.ru_stime)
}

fn print_summary(s: &Summary, out: &Path) {
    let size = std::fs::metadata(out).map_or(0, |m| m.len());
    let minutes = (s.wall_s / 60.0).max(1e-9);
    println!(
        "recorded {} messages ({} refused by their checks, {} missed, {} dropped with the writer behind) in {:.1} s ({}): {}, {:.2} MB ({:.2} MB/min); {:.1} MB read from shared memory; {:.1} % of a core; at most {} waiting to be written",
        s.messages(),
        s.refused(),
        s.missed(),
        s.behind(),
        s.wall_s,
        s.ended,
        out.display(),
        size as f64 / 1e6,
        size as f64 / 1e6 / minutes,
        s.bytes_read as f64 / 1e6,
        100.0 * cpu_seconds() / s.wall_s.max(1e-9),
        s.max_backlog,
    );
    for (service, why) in &s.unrecorded {
        println!("  not recorded: {service}: {why}");
    }
    for (topic, c) in &s.topics {
        let mut line = format!("  {topic:<48} {:>7}", c.messages);
        if c.refused > 0 {
            line.push_str(&format!("  {} refused", c.refused));
        }
        if c.missed > 0 {
            line.push_str(&format!("  {} missed", c.missed));
        }
        if c.behind > 0 {
            line.push_str(&format!("  {} dropped, the writer behind", c.behind));
        }
        println!("{line}");
    }
}
