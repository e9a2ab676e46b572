//! A finished run as frames: `estimates.jsonl` of `simulate` and `track`, a
//! fusion node's consensus file, or what `listen --out` wrote. The three
//! share one line format (docs/formats.md), so one reader takes them all.

use std::path::Path;

use serde::{Deserialize, Serialize};

use labelfuse::eval::Scenario;
use labelfuse::types::extract_estimates;

use crate::scene::{DrawnTrack, Frame, Scene, SceneSensor};

#[derive(Deserialize)]
struct Line {
    method: String,
    #[serde(default)]
    sensor: Option<u32>,
    /// `fusion/<id>` or `sensor/<id>`, in `listen --out` files.
    #[serde(default)]
    sender: Option<String>,
    scan: u32,
    #[serde(default)]
    time: f64,
    tracks: Vec<LineTrack>,
    #[serde(default)]
    contributors: Vec<String>,
    /// A fusion instant's inputs' ages (s).
    #[serde(default)]
    ages: Vec<f64>,
    #[serde(default)]
    gap: bool,
}

#[derive(Deserialize)]
struct LineTrack {
    #[serde(default)]
    label: Option<[u32; 2]>,
    #[serde(default)]
    r: Option<f64>,
    #[serde(default)]
    weight: Option<f64>,
    x: [f64; 4],
    #[serde(default)]
    cov: Option<[[f64; 4]; 4]>,
    /// A consensus track's local tracks.
    #[serde(default)]
    sources: Vec<(labelfuse::types::Source, [u32; 2])>,
}

/// Every frame of a file.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Run {
    /// Methods or fusion nodes, in the order of their first line but
    /// `gci-lsm` first; the sensors when the file has nothing else.
    pub sources: Vec<String>,
    /// Sensors with local estimates in the file.
    pub sensors: Vec<u32>,
    /// First and last scan.
    pub scans: [u32; 2],
    pub frames: Vec<Frame>,
}

/// Why a file could not be replayed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error("{file}: {cause}")]
    Read { file: String, cause: std::io::Error },
    #[error(
        "{file}:{line}: expected a line of estimates.jsonl, a consensus file or `listen --out` (see docs/formats.md): {cause}"
    )]
    Line {
        file: String,
        line: usize,
        cause: serde_json::Error,
    },
    #[error("{file}: no estimates in the file")]
    Empty { file: String },
    #[error("{file}: not a recording labelfuse can replay: {cause}")]
    Recording { file: String, cause: String },
    #[error("sensor {sensor} of {file} is not in this scenario")]
    UnknownSensor { file: String, sensor: u32 },
}

impl Run {
    /// Reads `path`.
    pub fn read(path: &Path) -> Result<Self, ReplayError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|cause| ReplayError::Read {
            file: file.clone(),
            cause,
        })?;
        Self::parse(&text).map_err(|e| match e {
            ParseError::Line(line, cause) => ReplayError::Line { file, line, cause },
            ParseError::Empty => ReplayError::Empty { file },
        })
    }

    /// Reads the text of a file.
    pub fn parse(text: &str) -> Result<Self, ParseError> {
        let mut run = Run {
            sources: Vec::new(),
            sensors: Vec::new(),
            scans: [u32::MAX, 0],
            frames: Vec::new(),
        };
        for (n, raw) in text.lines().enumerate() {
            if raw.trim().is_empty() {
                continue;
            }
            let line: Line = serde_json::from_str(raw).map_err(|e| ParseError::Line(n + 1, e))?;
            let sensor = line.sensor.or_else(|| {
                line.sender
                    .as_deref()
                    .and_then(|s| s.strip_prefix("sensor/"))
                    .and_then(|id| id.parse().ok())
            });
            let source = match (sensor, &line.sender) {
                (Some(id), _) => {
                    if !run.sensors.contains(&id) {
                        run.sensors.push(id);
                    }
                    format!("sensor/{id}")
                }
                (None, Some(sender)) => sender.clone(),
                (None, None) => line.method.clone(),
            };
            if sensor.is_none() && !run.sources.contains(&source) {
                run.sources.push(source.clone());
            }
            run.scans = [run.scans[0].min(line.scan), run.scans[1].max(line.scan)];
            let tracks = line
                .tracks
                .iter()
                .map(|t| {
                    DrawnTrack::new(t.label, t.r.or(t.weight).unwrap_or(1.0), t.x, t.cov.as_ref())
                        .with_sources(&t.sources)
                })
                .collect();
            run.frames.push(Frame {
                source,
                scan: line.scan,
                time: line.time,
                tracks,
                ages: if line.ages.len() == line.contributors.len() && line.ages.iter().all(|a| a.is_finite()) {
                    line.ages
                } else {
                    Vec::new()
                },
                contributors: line.contributors,
                gap: line.gap,
                sent_ns: 0,
            });
        }
        run.finish()
    }

    fn finish(mut self) -> Result<Self, ParseError> {
        if self.frames.is_empty() {
            return Err(ParseError::Empty);
        }
        self.sensors.sort_unstable();
        // A file of sensor posteriors alone (`listen --sensor`): those are
        // the tracks to show.
        if self.sources.is_empty() {
            self.sources = self.sensors.iter().map(|id| format!("sensor/{id}")).collect();
        }
        // The paper's method is the one to see first.
        if let Some(i) = self.sources.iter().position(|s| s == "gci-lsm") {
            self.sources[..=i].rotate_right(1);
        }
        Ok(self)
    }

    /// Reads a recording (`labelfuse record`, `launch --record`): every
    /// sensor's posterior and every fusion node's consensus, each message
    /// a frame of its tracks of existence at least `threshold` (the
    /// scenario's `estimate_threshold`, as the consensus file reports
    /// them), at the mean of the heaviest component.
    pub fn read_recording(path: &Path, threshold: f64) -> Result<Self, ReplayError> {
        let file = path.display().to_string();
        let rec = labelfuse_record::read(path).map_err(|e| ReplayError::Recording {
            file: file.clone(),
            cause: e.to_string(),
        })?;
        Self::from_recording(&rec, threshold).map_err(|e| match e {
            RecordingError::Message(index, cause) => ReplayError::Recording {
                file,
                cause: format!("message {index}: {cause}"),
            },
            RecordingError::Empty => ReplayError::Empty { file },
        })
    }

    /// [`Run::read_recording`] of a recording read already.
    pub fn from_recording(rec: &labelfuse_record::Recording, threshold: f64) -> Result<Self, RecordingError> {
        use labelfuse_daemon::wire::{self, SenderKind};
        let mut run = Run {
            sources: Vec::new(),
            sensors: Vec::new(),
            scans: [u32::MAX, 0],
            frames: Vec::new(),
        };
        for (index, m) in rec.messages.iter().enumerate() {
            // Posteriors and consensus, a consensus node's (its round L, the
            // one round recorded) included; not the lagged consensus.
            let shown = m.schema == "labelfuse.Tracks"
                && (m.topic.ends_with("/posterior") || m.topic.ends_with("/consensus") || m.topic.contains("/round/"));
            if !shown {
                continue;
            }
            let msg =
                labelfuse_record::message::parse(&m.data).map_err(|e| RecordingError::Message(index, e.to_string()))?;
            let header = msg.codec_header();
            // A message refused on the network is recorded, but not drawn.
            let Ok(payload) = wire::decode(&header, &msg.payload, u64::MAX) else {
                continue;
            };
            let source = match header.kind {
                Some(SenderKind::Sensor) => {
                    let Ok(id) = header.sender.as_str().parse::<u32>() else {
                        continue;
                    };
                    if !run.sensors.contains(&id) {
                        run.sensors.push(id);
                    }
                    format!("sensor/{id}")
                }
                _ => {
                    let source = format!("fusion/{}", header.sender);
                    if !run.sources.contains(&source) {
                        run.sources.push(source.clone());
                    }
                    source
                }
            };
            run.scans = [run.scans[0].min(header.scan), run.scans[1].max(header.scan)];
            let tracks: Vec<_> = payload.tracks.iter().map(|t| t.to_track()).collect();
            run.frames.push(Frame {
                source,
                scan: header.scan,
                time: header.scan_time,
                tracks: DrawnTrack::all_with_sources(&extract_estimates(&tracks, threshold), &payload.tracks),
                contributors: payload.contributors,
                ages: Vec::new(),
                gap: false,
                sent_ns: 0,
            });
        }
        run.finish().map_err(|_| RecordingError::Empty)
    }

    /// The run's scene from `scenario` over `scans` scans; every sensor of
    /// the run must be one of the scenario's.
    pub fn scene_of(&self, name: &str, scenario: &Scenario, scans: u32) -> Result<Scene, ReplayError> {
        if let Some(&sensor) = self.sensors.iter().find(|&&id| scenario.sensor(id).is_none()) {
            return Err(ReplayError::UnknownSensor {
                file: name.to_string(),
                sensor,
            });
        }
        Ok(Scene::of_scenario(
            name,
            "replay",
            scenario,
            scans,
            self.sources.clone(),
        ))
    }

    /// A scene for the run when no scenario is given: the tracks' bounding
    /// box with a margin, and its sensors without positions.
    pub fn bare_scene(&self, name: &str) -> Scene {
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for t in self.frames.iter().flat_map(|f| &f.tracks) {
            for d in 0..2 {
                lo[d] = lo[d].min(t.x[d]);
                hi[d] = hi[d].max(t.x[d]);
            }
        }
        if !lo[0].is_finite() {
            (lo, hi) = ([-1.0; 2], [1.0; 2]);
        }
        let margin = |d: usize| (0.1 * (hi[d] - lo[d])).max(10.0);
        let (mx, my) = (margin(0), margin(1));
        Scene {
            name: name.to_string(),
            mode: "replay",
            region: [lo[0] - mx, hi[0] + mx, lo[1] - my, hi[1] + my],
            sensors: self
                .sensors
                .iter()
                .map(|&id| SceneSensor {
                    id,
                    position: None,
                    field_of_view: None,
                })
                .collect(),
            truth: Vec::new(),
            truth_from: Vec::new(),
            sources: self.sources.clone(),
            period_s: 1.0,
            measurements: Vec::new(),
            measurements_note: Some(
                "measurements not shown: give --config (and --measurements run.csv with a scenario file)".into(),
            ),
        }
    }
}

/// Why a text is not a run: the line (from 1) that is not a line of the
/// format, or no line at all.
#[derive(Debug)]
pub enum ParseError {
    Line(usize, serde_json::Error),
    Empty,
}

/// Why a recording is not a run: a message (by its index) that is not a
/// recorded one, or no sensor posterior and no consensus at all.
#[derive(Debug)]
pub enum RecordingError {
    Message(usize, String),
    Empty,
}
