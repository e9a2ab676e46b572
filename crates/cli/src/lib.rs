//! What the three binaries (`labelfuse`, `sensor-node`, `fusion-node`)
//! share beyond `labelfuse_daemon::process`: the default SIGPIPE of a tool
//! that prints, and loading a node's network file.

/// Output piped into a reader that stops early (`labelfuse simulate | head
/// -1`) ends the process quietly, as it does any Unix tool, instead of a
/// panic in `println!`: Rust ignores SIGPIPE, this restores its default
/// (not for a process that writes to sockets, such as `labelfuse-bridge`).
pub fn default_sigpipe() {
    // SAFETY: called at the start of main, before any thread starts;
    // setting a signal's disposition to its default has no other effect.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

/// Loads the network file and runs `node` on it; errors keep their context.
pub fn with_network<R, E: Into<anyhow::Error>>(
    config: &std::path::Path,
    node: impl FnOnce(&labelfuse_daemon::network::Network) -> Result<R, E>,
) -> anyhow::Result<R> {
    let net = labelfuse_daemon::network::Network::load(config)?;
    let result = node(&net).map_err(Into::into);
    // The node is gone: if it was the domain's last, leave nothing behind.
    labelfuse_daemon::transport::remove_leftovers();
    result
}

/// A command stopped by SIGINT or SIGTERM: not a fault. The binaries exit
/// with 130, as a shell reports an interrupted command.
#[derive(Debug)]
pub struct Interrupted(pub String);

impl std::fmt::Display for Interrupted {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "interrupted: {}", self.0)
    }
}

impl std::error::Error for Interrupted {}
