//! The data of one run: ground truth, when known, and each sensor's reports.

use serde::{Deserialize, Serialize};

use super::{Measurement, State};

/// A true target at one scan.
#[derive(Clone, Debug, PartialEq)]
pub struct TruthPoint {
    /// Target id: its position in the scenario's target list, from 1.
    pub id: u32,
    pub state: State,
}

/// Ground truth: the targets present at every scan.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Truth {
    pub scans: Vec<Vec<TruthPoint>>,
}

impl Truth {
    /// Targets present per scan.
    pub fn cardinality(&self) -> Vec<usize> {
        self.scans.iter().map(Vec::len).collect()
    }
}

/// Where a measurement came from (known in simulation, unknown in a recording).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Origin {
    /// A detection of the target with this id.
    Target(u32),
    Clutter,
    Unknown,
}

/// One sensor's reports of one scan.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ScanReports {
    pub measurements: Vec<Measurement>,
    pub origins: Vec<Origin>,
}

/// The data of one run: the truth, when known, and each sensor's reports.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunData {
    pub scans: usize,
    pub truth: Option<Truth>,
    /// `(sensor id, reports per scan)`, in the scenario's sensor order.
    pub sensors: Vec<(u32, Vec<ScanReports>)>,
    /// Each scan's time (s) when a recording gives it; otherwise scan k is
    /// at k·Δ.
    pub times: Option<Vec<f64>>,
    /// The first scan with a row, in a recording (0 for a simulated run);
    /// the scans before it are empty ([`crate::io::recording::from_first_scan`]).
    pub first_scan: u32,
    /// With sensors on their own clocks, each sensor's scan times (s), in
    /// the order of `sensors`: its reports are then of its own scans, and
    /// `truth` (when present) is at the reference scans k·Δ. None: every
    /// sensor's scan k is at [`RunData::time`].
    pub clocks: Option<Vec<Vec<f64>>>,
}

impl RunData {
    /// The time of scan k (s): the recorded one, else k·Δ for the period Δ.
    pub fn time(&self, k: usize, period: f64) -> f64 {
        self.times
            .as_ref()
            .and_then(|t| t.get(k).copied())
            .unwrap_or(k as f64 * period)
    }

    /// The time of sensor `id`'s scan k (s): its own clock's, when the
    /// sensors keep their own, else [`RunData::time`].
    pub fn sensor_time(&self, id: u32, k: usize, period: f64) -> f64 {
        let own = self.clocks.as_ref().and_then(|clocks| {
            let s = self.sensors.iter().position(|(s, _)| *s == id)?;
            clocks.get(s)?.get(k).copied()
        });
        own.unwrap_or_else(|| self.time(k, period))
    }

    /// The reports of sensor `id`, if the data has it.
    pub fn reports(&self, id: u32) -> Option<&[ScanReports]> {
        self.sensors.iter().find(|(s, _)| *s == id).map(|(_, r)| r.as_slice())
    }
}

/// One target of a scenario: it exists at scan k when `born ≤ k < dies`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TargetSpec {
    /// First scan at which the target exists.
    pub born: u32,
    /// First scan at which it no longer exists.
    pub dies: u32,
    /// State `[px, py, vx, vy]` at the birth scan (m, m/s).
    pub state: [f64; 4],
}
