//! Where a fusion node's consensus goes besides its service: the JSONL
//! file of `--out` and, with a lag, the lagged consensus.

use std::io::Write;
use std::path::{Path, PathBuf};

use tracing::warn;

use labelfuse::filter::lag::FixedLag;
use labelfuse::io::consensus_log::ConsensusLine;
use labelfuse::types::{FusedTrack, Track};

use crate::network::Network;
use crate::node::NodeError;
use crate::transport::{self as ipc, IpcNode, Outlet};
use crate::wire::{self, SenderKind};

use super::inputs::Consensus;

/// Receives every published consensus (after it was sent).
pub trait ConsensusObserver {
    fn on_consensus(&mut self, consensus: &Consensus) -> Result<(), NodeError>;
    /// A scan this node could not fuse.
    fn on_gap(&mut self, scan: u32) -> Result<(), NodeError>;
    /// Called once when the node stops.
    fn finish(&mut self) -> Result<(), NodeError> {
        Ok(())
    }
}

/// Writes every consensus as a [`ConsensusLine`], flushed per line.
pub struct JsonlWriter {
    path: PathBuf,
    out: std::io::BufWriter<std::fs::File>,
    threshold: f64,
    period: f64,
}

impl JsonlWriter {
    /// Opens `path`, truncated or (a restart) appended to; the lines report
    /// the tracks with `r ≥ threshold`, scan k at time k·`period`.
    pub fn open(path: PathBuf, threshold: f64, period: f64, append: bool) -> Result<Self, NodeError> {
        let file = std::fs::OpenOptions::new()
            .create(true)
            .write(true)
            .append(append)
            .truncate(!append)
            .open(&path)
            .map_err(|cause| NodeError::Output {
                file: path.clone(),
                cause,
            })?;
        Ok(Self {
            path,
            out: std::io::BufWriter::new(file),
            threshold,
            period,
        })
    }

    fn write(&mut self, line: &ConsensusLine) -> Result<(), NodeError> {
        line.write(&mut self.out)
            .and_then(|_| self.out.flush())
            .map_err(|cause| NodeError::Output {
                file: self.path.clone(),
                cause,
            })
    }
}

impl ConsensusObserver for JsonlWriter {
    /// A scan no input contributed to is written as a gap.
    fn on_consensus(&mut self, c: &Consensus) -> Result<(), NodeError> {
        if c.contributors.is_empty() {
            return self.on_gap(c.scan);
        }
        let time = c.time_or(self.period);
        let mut line = ConsensusLine::new(c.scan, time, &c.tracks, &c.contributors, self.threshold);
        line.latency_us = Some(ipc::unix_ns().saturating_sub(c.last_sent_ns) / 1000);
        line.ages.clone_from(&c.ages);
        self.write(&line)
    }

    fn on_gap(&mut self, scan: u32) -> Result<(), NodeError> {
        self.write(&ConsensusLine::gap(scan, scan as f64 * self.period))
    }

    fn finish(&mut self) -> Result<(), NodeError> {
        self.out.flush().map_err(|cause| NodeError::Output {
            file: self.path.clone(),
            cause,
        })
    }
}

/// With `estimate.lag` L > 0, the lagged consensus (docs/math.md section
/// 14): scan k reported after scan k + L from the consensus tracks' label
/// histories, published on `labelfuse/<net>/fusion/<id>/consensus-lag` and,
/// with `--out`, written beside the live file (`<stem>.lag.jsonl`). The
/// live consensus is unchanged. A gap ends the lag window: the scans held
/// are reported with the lag they have, and the window starts afresh. A
/// restarted node starts with an empty window, so the last L scans before
/// a crash are not reported lagged.
pub struct LaggedConsensus {
    lag: FixedLag,
    /// Scan, time and contributors of each scan the window holds.
    held: std::collections::VecDeque<(u32, f64, Vec<String>)>,
    outlet: Outlet,
    file: Option<JsonlWriter>,
    max_len: u64,
    period: f64,
}

impl LaggedConsensus {
    pub(super) fn open(
        net: &Network,
        id: &str,
        node: &IpcNode,
        out: Option<&Path>,
        append: bool,
    ) -> Result<Self, NodeError> {
        let cfg = &net.config;
        let sc = &net.scenario;
        let outlet = Outlet::new(
            node,
            &ipc::fusion_lag_service(&cfg.name, id),
            &cfg.name,
            SenderKind::Fusion,
            id,
            cfg.initial_message_bytes(),
            net.auth_key,
        )?;
        let file = out
            .map(|p| JsonlWriter::open(p.with_extension("lag.jsonl"), 0.0, sc.fusion_period(), append))
            .transpose()?;
        Ok(Self {
            lag: sc.fixed_lag(),
            held: Default::default(),
            outlet,
            file,
            max_len: cfg.max_message_bytes,
            period: sc.fusion_period(),
        })
    }

    /// Publishes and writes the estimates of the oldest scan held.
    fn emit(&mut self, estimates: Vec<labelfuse::types::Estimate>) -> Result<(), NodeError> {
        let Some((scan, time, contributors)) = self.held.pop_front() else {
            return Ok(());
        };
        let tracks: Vec<FusedTrack> = estimates
            .into_iter()
            .filter_map(|e| {
                Some(FusedTrack {
                    track: Track {
                        label: e.label?,
                        existence: e.existence,
                        density: labelfuse::numerics::gaussian::Mixture::single(e.state, e.covariance),
                    },
                    sources: Vec::new(),
                })
            })
            .collect();
        let msg = wire::Consensus {
            tracks: &tracks,
            contributors: &contributors,
        };
        if let Err(e) = self.outlet.publish(scan, time, &msg, self.max_len) {
            warn!(scan, error = %e, "lagged consensus not published");
        }
        if let Some(f) = self.file.as_mut() {
            f.write(&ConsensusLine::new(scan, time, &tracks, &contributors, 0.0))?;
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<(), NodeError> {
        for estimates in self.lag.flush() {
            self.emit(estimates)?;
        }
        Ok(())
    }
}

impl ConsensusObserver for LaggedConsensus {
    fn on_consensus(&mut self, c: &Consensus) -> Result<(), NodeError> {
        if c.contributors.is_empty() {
            return self.on_gap(c.scan);
        }
        let time = c.time_or(self.period);
        self.held.push_back((c.scan, time, c.contributors.clone()));
        match self.lag.push(time, c.tracks.iter().map(|f| f.track.clone()).collect()) {
            Some(estimates) => self.emit(estimates),
            None => Ok(()),
        }
    }

    fn on_gap(&mut self, scan: u32) -> Result<(), NodeError> {
        self.flush()?;
        match self.file.as_mut() {
            Some(f) => f.on_gap(scan),
            None => Ok(()),
        }
    }

    fn finish(&mut self) -> Result<(), NodeError> {
        self.flush()?;
        match self.file.as_mut() {
            Some(f) => f.finish(),
            None => Ok(()),
        }
    }
}
