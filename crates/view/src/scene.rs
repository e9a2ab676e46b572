//! What the page draws, as plain data: the scene (region, sensors, truth,
//! nodes) once, then frames (one source's tracks at one scan) and node
//! health as they come. Serialised to JSON for the page; no I/O here.

use serde::{Deserialize, Serialize};

use labelfuse::eval::Scenario;
use labelfuse::eval::sim::generate_truth;
use labelfuse::io::colour::label_hex;
use labelfuse::models::{FieldOfView, MeasurementKind};
pub use labelfuse::types::Ellipse;
use labelfuse::types::{Estimate, ScanReports, Source};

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
    /// Each sensor's reports as positions, scan by scan, where the view
    /// knows them (the page draws the current scan's on request).
    pub measurements: Vec<SceneReports>,
    /// Why some or all sensors' reports are not in `measurements`.
    pub measurements_note: Option<String>,
}

/// Reports drawn of a whole run at most: past it, none are (a 1000-target
/// run has millions, which no page draws in time).
pub const MAX_DRAWN_REPORTS: usize = 200_000;

/// One sensor's reports, at the positions they say.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SceneReports {
    pub sensor: u32,
    /// Each scan's time (s).
    pub times: Vec<f64>,
    /// Each scan's reports `[x, y]` (m): a range–bearing report at its
    /// range along its bearing from the sensor.
    pub points: Vec<Vec<[f64; 2]>>,
}

impl SceneReports {
    /// `reports` of `sensor` (scan k at `times[k]`, or k·Δ) as positions.
    pub fn of(scenario: &Scenario, sensor: u32, reports: &[ScanReports], times: Option<&[f64]>) -> Self {
        let s = scenario.sensor(sensor);
        let range_bearing = s.is_some_and(|s| s.model.kind == MeasurementKind::RangeBearing);
        let [px, py] = s.and_then(|s| s.position).unwrap_or([0.0, 0.0]);
        let at = |z: &labelfuse::types::Measurement| {
            if range_bearing {
                [px + z[0] * z[1].cos(), py + z[0] * z[1].sin()]
            } else {
                [z[0], z[1]]
            }
        };
        Self {
            sensor,
            times: (0..reports.len())
                .map(|k| {
                    times
                        .and_then(|t| t.get(k).copied())
                        .unwrap_or(k as f64 * scenario.motion.period)
                })
                .collect(),
            points: reports
                .iter()
                .map(|r| r.measurements.iter().map(at).collect())
                .collect(),
        }
    }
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
            measurements: Vec::new(),
            measurements_note: None,
        }
    }

    /// The scene with `reports` to draw, and `note` saying whose are
    /// missing and why; past [`MAX_DRAWN_REPORTS`] in all, none, and the
    /// note says so.
    pub fn with_measurements(mut self, reports: Vec<SceneReports>, note: Option<String>) -> Self {
        let total: usize = reports.iter().flat_map(|r| &r.points).map(Vec::len).sum();
        if total > MAX_DRAWN_REPORTS {
            self.measurements_note = Some(format!(
                "{total} reports in this run, more than the {MAX_DRAWN_REPORTS} a page draws: none are shown"
            ));
        } else {
            self.measurements = reports;
            self.measurements_note = note;
        }
        self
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
    /// The covariance of `x` (m², m²/s, m²/s²), shown with the track on a
    /// hover or a click; none when unknown.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cov: Option<[[f64; 4]; 4]>,
    /// The local tracks a consensus track was fused from (`sensor/1 3:0`,
    /// `fusion/left 2:1`); empty for a sensor's own track.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sources: Vec<String>,
}

impl DrawnTrack {
    pub fn new(label: Option<[u32; 2]>, r: f64, x: [f64; 4], cov: Option<&[[f64; 4]; 4]>) -> Self {
        Self {
            label: label.map(|[k, i]| format!("{k}:{i}")),
            r,
            x,
            ellipse: cov.and_then(|c| Ellipse::two_sigma(c[0][0], 0.5 * (c[0][1] + c[1][0]), c[1][1])),
            colour: label.map(label_hex),
            cov: cov.copied(),
            sources: Vec::new(),
        }
    }

    pub fn of_estimate(e: &Estimate) -> Self {
        Self {
            label: e.label.map(|l| format!("{}:{}", l.birth_scan, l.index)),
            r: e.existence,
            x: [e.state[0], e.state[1], e.state[2], e.state[3]],
            ellipse: Ellipse::of_state_cov(&e.covariance),
            colour: e.label.map(|l| label_hex([l.birth_scan, l.index])),
            cov: Some(std::array::from_fn(|i| std::array::from_fn(|j| e.covariance[(i, j)]))),
            sources: Vec::new(),
        }
    }

    /// The track with the local tracks it was fused from, named as the
    /// page shows them.
    pub fn with_sources(mut self, sources: &[(Source, [u32; 2])]) -> Self {
        self.sources = sources
            .iter()
            .map(|&(s, [k, i])| match s {
                Source::Sensor(id) => format!("sensor/{id} {k}:{i}"),
                Source::Fusion(n) => format!("fusion #{n} {k}:{i}"),
            })
            .collect();
        self
    }

    /// The tracks of `estimates`, each with its sources from `tracks` (a
    /// message's, by label).
    pub fn all_with_sources(estimates: &[Estimate], tracks: &[labelfuse_daemon::wire::WireTrack]) -> Vec<Self> {
        let by_label: std::collections::HashMap<[u32; 2], &[(Source, [u32; 2])]> =
            tracks.iter().map(|t| (t.label, t.sources.as_slice())).collect();
        estimates
            .iter()
            .map(|e| {
                let d = Self::of_estimate(e);
                match e.label.and_then(|l| by_label.get(&[l.birth_scan, l.index])) {
                    Some(s) => d.with_sources(s),
                    None => d,
                }
            })
            .collect()
    }

    fn finite(&self) -> bool {
        self.r.is_finite()
            && self.x.iter().all(|v| v.is_finite())
            && self
                .ellipse
                .is_none_or(|e| e.a.is_finite() && e.b.is_finite() && e.angle.is_finite())
            && self.cov.is_none_or(|c| c.iter().flatten().all(|v| v.is_finite()))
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
