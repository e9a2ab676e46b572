//! The statistics record: what every node publishes once a second on its
//! statistics service, a fixed `#[repr(C)]` record read in place.

use super::DecodeError;

/// A node's statistics, as it publishes them once a second and when it
/// ends, on `labelfuse/<net>/<sensor|fusion>/<id>/stats` (read by
/// `labelfuse status`). A fixed `#[repr(C)]` record: constant size and
/// memory however long the node runs. Counters count from the node's start.
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable, serde::Serialize)]
#[repr(C)]
pub struct NodeStats {
    pub pid: u64,
    /// Since the node started (ms).
    pub uptime_ms: u64,
    /// Messages taken in: inputs (fusion node) or measurement messages (fed sensor).
    pub messages_in: u64,
    /// Posteriors or consensus messages published.
    pub published: u64,
    /// Refused by their checks, or from an unexpected sender.
    pub refused: u64,
    /// For scans already fused (past their deadline).
    pub late: u64,
    /// Not after the last scan of their sender (repeats, stale scans).
    pub not_forward: u64,
    /// Too far ahead (past the scan window): early.
    pub early: u64,
    /// Replays on an authenticated network.
    pub replayed: u64,
    /// Scans fused without every input.
    pub deadline_misses: u64,
    /// Scans not fused, or skipped by a producer.
    pub gaps: u64,
    /// Inputs seen to restart (a new incarnation of a sender).
    pub restarts_seen: u64,
    /// The last scan published, plus one (0: none yet).
    pub scans_done: u64,
    /// Contributors of the last consensus (fusion node).
    pub contributors: u64,
    /// Scans published per second over the last interval.
    pub scan_rate_hz: f64,
    /// Last input's send to consensus (ns), over the scans fused whole;
    /// 0 when there are none.
    pub latency_p50_ns: f64,
    pub latency_p99_ns: f64,
    /// At fusion instants: the age (s) of the oldest input of the last
    /// instant, and the inputs left out as older than `fusion.max_age`,
    /// summed over the instants (0 for a node that fuses scans).
    pub oldest_input_s: f64,
    pub too_old: u64,
    /// Resident set size (KiB).
    pub rss_kib: u64,
    /// 1 in the message a node sends as it ends.
    pub last: u64,
}

// The size docs/formats.md gives.
const _: () = assert!(std::mem::size_of::<NodeStats>() == 168);

impl NodeStats {
    /// The record's size in bytes: the payload length of every statistics
    /// message.
    pub const LEN: u64 = std::mem::size_of::<NodeStats>() as u64;

    /// The record's bytes, as sent.
    pub fn as_bytes(&self) -> &[u8] {
        bytemuck::bytes_of(self)
    }

    /// A received record, checked: exactly its size, finite rates and
    /// latencies, `last` 0 or 1.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, DecodeError> {
        if bytes.len() != std::mem::size_of::<Self>() {
            return Err(DecodeError::Malformed(format!(
                "a statistics record is {} bytes, found {}",
                std::mem::size_of::<Self>(),
                bytes.len()
            )));
        }
        let s: Self = bytemuck::pod_read_unaligned(bytes);
        let rates = [s.scan_rate_hz, s.latency_p50_ns, s.latency_p99_ns, s.oldest_input_s];
        if rates.iter().any(|v| !(v.is_finite() && *v >= 0.0)) || s.last > 1 {
            return Err(DecodeError::Malformed(format!(
                "statistics out of range: {rates:?}, last {}",
                s.last
            )));
        }
        Ok(s)
    }
}
