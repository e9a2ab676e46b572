//! What the node loops share: their error type, how a loop ended, the
//! sender-side checks, and staying up until subscribers have read.

use std::path::PathBuf;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use tracing::warn;

use labelfuse::filter::FilterError;
use labelfuse::fusion::FusionError;
use labelfuse::io::config::ConfigError;
use labelfuse::io::recording::RecordingError;

use crate::transport::{self as ipc, IpcError, Outlet};

/// Why a node stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error("sensor {sensor}, scan {scan}: a consensus round")]
    Consensus {
        sensor: u32,
        scan: u32,
        #[source]
        cause: labelfuse::fusion::FusionError,
    },
    #[error("unknown {kind} {id:?} in {file}")]
    Unknown {
        kind: &'static str,
        id: String,
        file: PathBuf,
    },
    #[error("{file}: cannot open")]
    Open {
        file: PathBuf,
        #[source]
        cause: std::io::Error,
    },
    #[error(transparent)]
    Recording(#[from] RecordingError),
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Resume(#[from] labelfuse::io::consensus_log::LogError),
    #[error("{file}: no rows for sensor {sensor}")]
    NoRows { file: PathBuf, sensor: u32 },
    #[error("sensor {sensor}")]
    Filter {
        sensor: u32,
        #[source]
        cause: FilterError,
    },
    #[error("scan {scan}")]
    Fusion {
        scan: u32,
        #[source]
        cause: FusionError,
    },
    #[error("{role} of network `{network}` is already running in domain `{domain}` (pid {pid}); stop it first")]
    AlreadyRunning {
        role: String,
        network: String,
        domain: String,
        pid: String,
    },
    #[error("{file}: cannot write")]
    Output {
        file: PathBuf,
        #[source]
        cause: std::io::Error,
    },
}

/// How a loop ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ending {
    /// Every scan was processed.
    Completed,
    /// SIGINT or SIGTERM arrived first.
    Interrupted,
}

/// Set in the environment of every node `launch` starts: `launch` has
/// given the network-wide warnings once, so the nodes do not repeat them.
pub const LAUNCHED: &str = "LABELFUSE_LAUNCHED";

/// Says, once at start, that an unauthenticated network trusts every
/// process of its user.
pub(crate) fn warn_if_unauthenticated(net: &crate::network::Network) {
    // Under `launch`, which warns once for the whole network.
    if std::env::var_os(LAUNCHED).is_some() {
        return;
    }
    if net.auth_key.is_none() {
        warn!(
            network = %net.config.name,
            "no auth_key_file: any process of the same user can publish on this network's services"
        );
    }
}

/// Wall-clock milliseconds since the Unix epoch (shared by all processes).
pub(crate) fn unix_ms_now() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64)
}

/// Waits until `outlet` has `expected` subscribers of the network, at
/// most `bound`; false on SIGINT/SIGTERM. Samples sent before a subscriber
/// connects are lost (the services keep no history). Readers from outside
/// the network (`listen`, `view`, `record`) are not counted: one started
/// early must not let a node start before its real readers are there.
pub fn wait_for_subscribers(node: &ipc::IpcNode, outlet: &Outlet, expected: usize, bound: Duration) -> bool {
    let deadline = Instant::now() + bound;
    // Naming the subscribers reads the domain's node list: only once the
    // plain count says they may all be there.
    while (outlet.subscribers() < expected || network_subscribers(node, outlet) < expected) && Instant::now() < deadline
    {
        if !ipc::sleep(node, Duration::from_millis(1)) {
            return false;
        }
    }
    true
}

/// The subscribers of `outlet` that are not readers from outside the
/// network ([`is_outside_reader`]).
pub fn network_subscribers(node: &ipc::IpcNode, outlet: &Outlet) -> usize {
    outlet.subscribers_of_nodes(node, |n| !is_outside_reader(n))
}

/// How long a publisher that is done stays for a recorder (`labelfuse
/// record`, a node named `record-…`) to take its last messages: it reads as
/// messages come, so this is ample, and it is the only wait a recorder
/// ever causes.
const RECORDER_GRACE: Duration = Duration::from_millis(200);

/// Stays until no node of the network subscribes any more (at most
/// `bound`, or until a signal): a sample lives in its publisher's shared
/// memory, so a publisher that exited at once could take its last messages
/// with it. Readers from outside the network (`labelfuse listen`, a
/// dashboard) do not hold it up: they read as messages come; a recorder
/// gets 200 ms more (`RECORDER_GRACE`).
pub fn linger(node: &ipc::IpcNode, outlet: &Outlet, bound: Duration) {
    let deadline = Instant::now() + bound;
    let members_subscribed =
        || outlet.subscribers() > 0 && outlet.subscriber_nodes(node).iter().any(|n| is_network_node(n));
    while Instant::now() < deadline && members_subscribed() {
        if !ipc::sleep(node, Duration::from_millis(5)) {
            return;
        }
    }
    if outlet.subscribers() > 0 && outlet.subscriber_nodes(node).iter().any(|n| is_recorder_node(n)) {
        ipc::sleep(
            node,
            RECORDER_GRACE.min(deadline.saturating_duration_since(Instant::now())),
        );
    }
}

/// The iceoryx2 node name of a recorder (see [`is_recorder_node`]).
pub fn recorder_node_name(pid: u32) -> String {
    format!("record-{pid}")
}

/// Whether an iceoryx2 node name is a recorder's.
pub fn is_recorder_node(name: &str) -> bool {
    name.starts_with("record-")
}

/// Whether an iceoryx2 node name is one of the readers from outside the
/// network, which no node waits for: `listen`, `status`, `view`, `record`.
pub fn is_outside_reader(name: &str) -> bool {
    ["listen-", "status-", "view-", "record-"]
        .iter()
        .any(|p| name.starts_with(p))
}

/// Whether an iceoryx2 node name is one of a network's own nodes (named
/// by [`crate::sensor_node`] and [`crate::fusion_node`]), or a host's
/// bridge, which subscribes only while a node on another host does.
pub fn is_network_node(name: &str) -> bool {
    name.starts_with("sensor-") || name.starts_with("fusion-") || name.starts_with("bridge-")
}

/// An exclusive claim on one role of a network in an iceoryx2 domain (its
/// launch, or one node), held for the life of the process: the kernel
/// releases it however the process ends, kill -9 included, so a restart
/// can claim it again while a second copy cannot.
#[derive(Debug)]
pub struct Claim {
    _file: std::fs::File,
}

/// Claims `role` (`launch`, `sensor-1`, `fusion-center`) of `network` in
/// `domain`, or names the process that holds it.
pub fn claim(domain: &str, network: &str, role: &str) -> Result<Claim, NodeError> {
    use std::io::{Read, Seek, Write};
    use std::os::unix::fs::OpenOptionsExt;
    let path = std::env::temp_dir().join(format!("labelfuse-{domain}-{network}-{role}.lock"));
    let io_err = |cause| NodeError::Output {
        file: path.clone(),
        cause,
    };
    let mut file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .mode(0o600)
        .open(&path)
        .map_err(io_err)?;
    // An exclusive lock that does not wait; the kernel drops it with the
    // process, however it ends.
    match file.try_lock() {
        Ok(()) => {}
        Err(std::fs::TryLockError::WouldBlock) => {
            let mut holder = String::new();
            let _ = file.read_to_string(&mut holder);
            return Err(NodeError::AlreadyRunning {
                role: role.to_string(),
                network: network.to_string(),
                domain: domain.to_string(),
                pid: holder.trim().to_string(),
            });
        }
        Err(std::fs::TryLockError::Error(cause)) => return Err(io_err(cause)),
    }
    file.set_len(0).map_err(io_err)?;
    file.rewind().map_err(io_err)?;
    write!(file, "{}", std::process::id()).map_err(io_err)?;
    Ok(Claim { _file: file })
}

/// A node's statistics publisher: once a second while it runs (when the
/// node asks, [`StatsPublisher::due`]) and once as it ends.
pub(crate) struct StatsPublisher {
    outlet: Outlet,
    clock: crate::stats::StatsClock,
}

impl StatsPublisher {
    /// On `labelfuse/<net>/<role>/<id>/stats`, sending as `kind` `id`.
    pub fn open(
        node: &ipc::IpcNode,
        net: &crate::network::Network,
        role: &str,
        id: &str,
        kind: crate::wire::SenderKind,
    ) -> Result<Self, NodeError> {
        let cfg = &net.config;
        let outlet = Outlet::new(
            node,
            &ipc::stats_service(&cfg.name, role, id),
            &cfg.name,
            kind,
            id,
            std::mem::size_of::<crate::wire::NodeStats>(),
            net.auth_key,
        )?;
        Ok(Self {
            outlet,
            clock: Default::default(),
        })
    }

    pub fn due(&self) -> bool {
        self.clock.due()
    }

    /// Stamps and sends `stats`. A failure is logged, never fatal: the
    /// statistics serve those who watch, not the tracking.
    pub fn publish(&mut self, mut stats: crate::wire::NodeStats) {
        self.clock.stamp(&mut stats);
        if let Err(e) = self.outlet.publish_stats(&stats) {
            tracing::debug!(error = %e, "statistics not published");
        }
    }
}
