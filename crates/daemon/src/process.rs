//! What a labelfuse process sets up at its start, for the binaries to call
//! first thing in `main` (the library itself installs nothing): logging to
//! stderr from `RUST_LOG`, and the termination signals that end a node
//! cleanly.

/// Logging to stderr from `RUST_LOG` (default `warn`), with colours only
/// when stderr is a terminal; iceoryx2's own log level from
/// `IOX2_LOG_LEVEL` (default: errors only). Feature `logging` (default).
#[cfg(feature = "logging")]
pub fn init_logging() {
    use std::io::IsTerminal;
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr)
        .init();
    crate::transport::set_log_level_from_env();
}

/// Whether the `n`-th refusal of a kind is logged: the first ten, then
/// powers of two, so that a flood of 10⁵ costs 27 lines (each with its
/// running total), not 10⁵.
pub fn worth_logging(n: impl Into<u64>) -> bool {
    let n = n.into();
    n <= 10 || n.is_power_of_two()
}

/// SIGINT, SIGTERM and SIGHUP end a node cleanly, and no other signal does
/// (SIGCONT after SIGSTOP only wakes its waits). iceoryx2's own capture is
/// installed first, so that ours chains to it rather than being replaced.
pub fn termination_signals() {
    crate::transport::prepare_signal_handling();
    let flag = crate::transport::termination_flag();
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
