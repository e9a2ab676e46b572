//! What the page draws, as plain data: the scene (region, sensors, truth,
//! nodes) once, then frames (one source's tracks at one scan) and node
//! health as they come. Serialised to JSON for the page; no I/O here.

use serde::{Deserialize, Serialize};

use labelfuse::eval::Scenario;
use labelfuse::eval::sim::generate_truth;
use labelfuse::io::colour::label_hex;
use labelfuse::models::FieldOfView;
pub use labelfuse::types::Ellipse;
use labelfuse::types::Estimate;

/// The fixed part of the picture.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Scene {
    /// Network or file name, for the title.
    pub name: String,
    /// `live` or `replay`.
    pub mode: &'static str,
    /// `[x_min, x_max, y_min, y_max]` (m).
    pub region: [f64; 4],
    pub sensors: Vec<SceneSensor>,
    /// Each target's positions `[x, y]` over its life, one per scan, when
    /// the truth is known.
    pub truth: Vec<Vec<[f64; 2]>>,
    /// The scan of each truth path's first position (where the page marks
    /// the target at the scan it shows).
    pub truth_from: Vec<u32>,
    /// Fusion nodes (live) or methods (replay), the one drawn first first.
    pub sources: Vec<String>,
    /// Scan period (s).
    pub period_s: f64,
}

/// A sensor, where it stands (if the scenario says) and what it sees.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SceneSensor {
    pub id: u32,
    pub position: Option<[f64; 2]>,
    /// Drawn as a sector from `position`; none: the whole region.
    pub field_of_view: Option<FieldOfView>,
}

impl Scene {
    /// The scene of `scenario` over `scans` scans.
    pub fn of_scenario(name: &str, mode: &'static str, scenario: &Scenario, scans: u32, sources: Vec<String>) -> Self {
        let r = &scenario.region;
        let truth = generate_truth(&scenario.targets, scans, &scenario.motion);
        let mut paths: Vec<(u32, Vec<[f64; 2]>)> = vec![(0, Vec::new()); scenario.targets.len()];
        for (k, scan) in truth.scans.iter().enumerate() {
            for p in scan {
                if let Some((from, path)) = paths.get_mut(p.id as usize - 1) {
                    if path.is_empty() {
                        *from = k as u32;
                    }
                    path.push([p.state[0], p.state[1]]);
                }
            }
        }
        paths.retain(|(_, p)| !p.is_empty());
        let (truth_from, paths) = paths.into_iter().unzip();
        Self {
            name: name.to_string(),
            mode,
            region: [r.x[0], r.x[1], r.y[0], r.y[1]],
            sensors: scenario
                .sensors
                .iter()
                .map(|s| SceneSensor {
                    id: s.id,
                    position: s.position,
                    field_of_view: s.model.field_of_view,
                })
                .collect(),
            truth: paths,
            truth_from,
            sources,
            period_s: scenario.motion.period,
        }
    }
}

/// One drawn track.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DrawnTrack {
    /// `k:i`; None for an unlabeled (PHD) estimate.
    pub label: Option<String>,
    /// Existence probability, or a PHD weight.
    pub r: f64,
    /// `[px, py, vx, vy]`.
    pub x: [f64; 4],
    /// None when the covariance is unknown or not positive definite.
    pub ellipse: Option<Ellipse>,
    /// `#rrggbb` from the label itself (`labelfuse::io::colour`): the same
    /// on every load, in `tracks.svg` and in a recording's scene; none
    /// for an unlabeled estimate.
    #[serde(default)]
    pub colour: Option<String>,
}

impl DrawnTrack {
    pub fn new(label: Option<[u32; 2]>, r: f64, x: [f64; 4], cov: Option<&[[f64; 4]; 4]>) -> Self {
        Self {
            label: label.map(|[k, i]| format!("{k}:{i}")),
            r,
            x,
            ellipse: cov.and_then(|c| Ellipse::two_sigma(c[0][0], 0.5 * (c[0][1] + c[1][0]), c[1][1])),
            colour: label.map(label_hex),
        }
    }

    pub fn of_estimate(e: &Estimate) -> Self {
        Self {
            label: e.label.map(|l| format!("{}:{}", l.birth_scan, l.index)),
            r: e.existence,
            x: [e.state[0], e.state[1], e.state[2], e.state[3]],
            ellipse: Ellipse::of_state_cov(&e.covariance),
            colour: e.label.map(|l| label_hex([l.birth_scan, l.index])),
        }
    }

    fn finite(&self) -> bool {
        self.r.is_finite()
            && self.x.iter().all(|v| v.is_finite())
            && self
                .ellipse
                .is_none_or(|e| e.a.is_finite() && e.b.is_finite() && e.angle.is_finite())
    }
}

/// One source's tracks at one scan: a fusion node's consensus or a method's
/// estimates (`fusion/<id>`, or the method name in a replay), or a sensor's
/// local estimates (`sensor/<id>`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    pub source: String,
    pub scan: u32,
    /// Scan time (s).
    pub time: f64,
    pub tracks: Vec<DrawnTrack>,
    /// Inputs of a consensus.
    #[serde(default)]
    pub contributors: Vec<String>,
    /// At a fusion instant: each contributor's age (s), in the order of
    /// `contributors`; empty otherwise.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub ages: Vec<f64>,
    /// The scan was not fused.
    #[serde(default)]
    pub gap: bool,
    /// When the sender published it (ns since the Unix epoch); 0 in a replay.
    #[serde(default)]
    pub sent_ns: u64,
}

impl Frame {
    /// The frame with every track that has a non-finite number dropped; the
    /// count dropped is returned so that the caller can say so. JSON has
    /// no NaN, and a page must never draw one.
    pub fn finite_only(mut self) -> (Self, usize) {
        let before = self.tracks.len();
        self.tracks.retain(DrawnTrack::finite);
        let dropped = before - self.tracks.len();
        (self, dropped)
    }
}

/// One node as the side panel shows it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct NodeHealth {
    /// `sensor/<id>` or `fusion/<id>`.
    pub name: String,
    /// `running`, `ended`, `silent` or `dead`.
    pub state: &'static str,
    pub pid: Option<u64>,
    pub scans: u64,
    pub rate_hz: f64,
    /// Consensus latency quantiles (µs), fusion nodes only.
    pub p50_us: Option<f64>,
    pub p99_us: Option<f64>,
    pub refused: u64,
    pub late: u64,
    pub early: u64,
    pub deadline_misses: u64,
    pub gaps: u64,
    pub restarts_seen: u64,
}
