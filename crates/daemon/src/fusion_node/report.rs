//! What a fusion node is told (its options) and what it did (its report,
//! and the statistics record made from it).

use std::path::PathBuf;

use crate::node::Ending;
use crate::stats::Histogram;
use crate::wire::NodeStats;

/// Options of a fusion node.
#[derive(Clone, Debug, Default)]
pub struct FusionOptions {
    pub scans: Option<u32>,
    /// Write every consensus as a JSON line (the `estimates.jsonl` format,
    /// method `gci-lsm`, plus contributors and sources; see
    /// [`labelfuse::io::consensus_log`]).
    pub out: Option<PathBuf>,
    /// A restart: append to `out` and resume after its last scan, with its
    /// consensus labels (instead of truncating it and starting at scan 0).
    pub resume: bool,
    /// Wall-clock time of scan 0 (ms since the Unix epoch), shared with the
    /// sensors: a resuming node skips to the scan that is due.
    pub epoch_ms: Option<u64>,
}

/// What a fusion node did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FusionReport {
    pub published: u32,
    /// Messages refused by the decoder (bad version, checksum, length, values)
    /// or from an unexpected sender.
    pub rejected: u32,
    /// Messages for scans already fused (arrived after the deadline).
    pub late: u32,
    /// Messages for a scan not after the last one their input sent (a
    /// repeat, a replay, or a second publisher under the same name).
    pub not_forward: u32,
    /// Messages for a scan beyond the scan window or the last scan.
    pub out_of_window: u32,
    /// Authenticated messages whose sequence did not increase (replays).
    pub replayed: u32,
    /// Scans fused without every input (a deadline passed).
    pub deadline_misses: u32,
    /// Scans this node could not fuse (it was down, or no input sent them),
    /// marked as gaps.
    pub gaps: u32,
    /// Over the scans fused with every input: ns from the last input's
    /// publish to the consensus publish (the end-to-end latency).
    pub latency: Histogram,
    /// Messages taken in from the inputs (valid or not).
    pub received: u32,
    /// Inputs seen to restart: a message from a new incarnation of a sender.
    pub restarts_seen: u32,
    /// The last scan published, plus one.
    pub scans_done: u32,
    /// Contributors of the last consensus.
    pub contributors: u32,
    /// At fusion instants: inputs left out as older than `fusion.max_age`,
    /// summed over the instants.
    pub too_old: u32,
    /// At fusion instants: the age (s) of the oldest input of the last one.
    pub oldest_input_s: f64,
    pub ending: Option<Ending>,
}

impl FusionReport {
    /// The statistics record of the report so far (`last`: the node ends).
    pub fn stats(&self, last: bool) -> NodeStats {
        NodeStats {
            messages_in: u64::from(self.received),
            published: u64::from(self.published),
            refused: u64::from(self.rejected),
            late: u64::from(self.late),
            not_forward: u64::from(self.not_forward),
            early: u64::from(self.out_of_window),
            replayed: u64::from(self.replayed),
            deadline_misses: u64::from(self.deadline_misses),
            gaps: u64::from(self.gaps),
            restarts_seen: u64::from(self.restarts_seen),
            scans_done: u64::from(self.scans_done),
            contributors: u64::from(self.contributors),
            latency_p50_ns: self.latency.quantile(0.5).unwrap_or(0.0),
            latency_p99_ns: self.latency.quantile(0.99).unwrap_or(0.0),
            oldest_input_s: self.oldest_input_s,
            too_old: u64::from(self.too_old),
            last: u64::from(last),
            ..NodeStats::default()
        }
    }
}
