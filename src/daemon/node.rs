//! What the node loops share: their error type, how a loop ended, the
//! sender-side checks, and staying up until subscribers have read.

use std::path::PathBuf;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use crate::filter::FilterError;
use crate::fusion::FusionError;
use crate::io::config::ConfigError;
use crate::io::recording::RecordingError;

use super::transport::{self as ipc, IpcError, Outlet};
use super::wire::{self, DecodeError, Payload};

/// Why a node stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    #[error(transparent)]
    Ipc(#[from] IpcError),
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
    Resume(#[from] super::consensus_log::LogError),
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

/// Wall-clock milliseconds since the Unix epoch (shared by all processes).
pub(crate) fn unix_ms_now() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64)
}

/// The checks a receiver applies to the payload, run before sending: valid
/// values and a size within the network's bound.
pub(crate) fn publishable(payload: &Payload, max_len: u64) -> Result<(), DecodeError> {
    wire::validate(payload)?;
    let len = wire::encoded_len(payload) as u64;
    if len > max_len {
        return Err(DecodeError::TooLong { len, max: max_len });
    }
    Ok(())
}

/// Waits until `outlet` has `expected` subscribers, at most `bound`; false
/// on SIGINT/SIGTERM. Samples sent before a subscriber connects are lost
/// (the services keep no history).
pub(crate) fn wait_for_subscribers(node: &ipc::IpcNode, outlet: &Outlet, expected: usize, bound: Duration) -> bool {
    let deadline = Instant::now() + bound;
    while outlet.subscribers() < expected && Instant::now() < deadline {
        if !ipc::sleep(node, Duration::from_millis(1)) {
            return false;
        }
    }
    true
}

/// Stays until every subscriber has gone (at most `bound`, or until a
/// signal): a sample lives in its publisher's shared memory, so a publisher
/// that exited at once could take its last messages with it.
pub(crate) fn linger(node: &ipc::IpcNode, outlet: &Outlet, bound: Duration) {
    let deadline = Instant::now() + bound;
    while outlet.subscribers() > 0 && Instant::now() < deadline {
        if !ipc::sleep(node, Duration::from_millis(5)) {
            break;
        }
    }
}
