//! Shared by the binaries: logging from `RUST_LOG` (default `warn`), and
//! iceoryx2's own log level from `IOX2_LOG_LEVEL` (default: errors only);
//! loading the network file of a node.

/// SIGINT, SIGTERM and SIGHUP end a node cleanly, and no other signal does
/// (SIGCONT after SIGSTOP only wakes its waits). iceoryx2's own capture is
/// installed first, so that ours chains to it rather than being replaced.
pub fn termination_signals() {
    labelfuse::daemon::transport::prepare_signal_handling();
    let flag = labelfuse::daemon::transport::termination_flag();
    for sig in [
        signal_hook::consts::SIGINT,
        signal_hook::consts::SIGTERM,
        signal_hook::consts::SIGHUP,
    ] {
        if let Err(e) = signal_hook::flag::register(sig, std::sync::Arc::clone(&flag)) {
            tracing::warn!(signal = sig, error = %e, "cannot handle this signal");
        }
    }
}

/// Output piped into a reader that stops early (`labelfuse simulate | head
/// -1`) ends the process quietly, as it does any Unix tool, instead of a
/// panic in `println!`: Rust ignores SIGPIPE, this restores its default
/// (not for a process that writes to sockets, such as `labelfuse bridge`).
#[allow(dead_code)] // the nodes print nothing to a pipe
pub fn default_sigpipe() {
    // SAFETY: called at the start of main, before any thread starts;
    // setting a signal's disposition to its default has no other effect.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

pub fn init_logging() {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .with_writer(std::io::stderr)
        .init();
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
}

/// Loads the network file and runs `node` on it; errors keep their context.
#[allow(dead_code)] // `labelfuse` itself runs no node.
pub fn with_network<R, E: Into<anyhow::Error>>(
    config: &std::path::Path,
    node: impl FnOnce(&labelfuse::daemon::network::Network) -> Result<R, E>,
) -> anyhow::Result<R> {
    let net = labelfuse::daemon::network::Network::load(config)?;
    let result = node(&net).map_err(Into::into);
    // The node is gone: if it was the domain's last, leave nothing behind.
    labelfuse::daemon::transport::remove_domain_leftovers(&net.config.domain);
    result
}
