//! Scenario files: the only module that parses TOML (network files use its
//! [`parse_toml_lenient`] and [`Checker`]).
//!
//! Every key has a default (docs/math.md, table of defaults), unknown keys
//! are errors, and a bad file is reported with the file, the key path and
//! what was expected. A valid file becomes an [`eval::Scenario`](Scenario).

use std::fmt;
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::eval::metrics::MetricParams;
use crate::eval::{Scenario, Sensor};
use crate::filter::lag::EstimateParams;
use crate::filter::{LmbParams, PhdParams};
use crate::fusion::network::ConsensusParams;
use crate::fusion::{FusionParams, WeightRule};
use crate::models::{
    AdaptiveBirth, BirthKind, BirthModel, Clock, FieldOfView, MeasurementKind, MotionModel, Region, SensorModel,
};
use crate::numerics::gaussian::GmParams;
use crate::types::TargetSpec;

/// The motion model's parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotionParams {
    /// Δ, the sampling period (s).
    pub period: f64,
    /// σv, the standard deviation of the white-noise acceleration (m/s²).
    pub acceleration_std: f64,
    /// P_S, the probability that a target survives one scan.
    pub survival_probability: f64,
}

impl Default for MotionParams {
    fn default() -> Self {
        Self {
            period: 1.0,
            acceleration_std: 5.0,
            survival_probability: 0.99,
        }
    }
}

/// Sensor parameters shared by every sensor unless a sensor overrides them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorParams {
    /// P_D, the probability of detecting a present target.
    pub detection_probability: f64,
    /// σε, the measurement noise standard deviation per axis (m).
    pub noise_std: f64,
    /// λc, the mean number of clutter reports per scan (over the field of
    /// view, when the sensor has one).
    pub clutter_rate: f64,
    /// What the sensors measure: `position` (the paper's) or `range_bearing`.
    pub model: MeasurementKind,
    /// σr, a range–bearing sensor's range noise standard deviation (m).
    pub range_std: f64,
    /// σθ, its bearing noise standard deviation (rad).
    pub bearing_std: f64,
}

impl Default for SensorParams {
    fn default() -> Self {
        Self {
            detection_probability: 0.99,
            noise_std: 1.4,
            clutter_rate: 10.0,
            model: MeasurementKind::Position,
            range_std: 10.0,
            bearing_std: 0.01,
        }
    }
}

/// One sensor: its id and optional overrides of `[sensor]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorEntry {
    /// Sensor id (from 1); also part of the sensor's random stream.
    pub id: u32,
    /// Sensor position `[x, y]` (m): the origin of a range–bearing
    /// sensor's reports and of a field of view (required by both); drawn on
    /// plots.
    #[serde(default)]
    pub position: Option<[f64; 2]>,
    pub detection_probability: Option<f64>,
    pub noise_std: Option<f64>,
    pub clutter_rate: Option<f64>,
    pub model: Option<MeasurementKind>,
    pub range_std: Option<f64>,
    pub bearing_std: Option<f64>,
    /// Where the sensor detects; none: the whole region.
    pub field_of_view: Option<FieldOfView>,
    /// Its own scan period (s; default `motion.period`).
    pub period: Option<f64>,
    /// The time of its scan 0 (s, in `[0, period)`; default 0).
    pub offset: Option<f64>,
    /// The standard deviation of a scan's time about its due time (s; at
    /// most a quarter period; default 0).
    pub jitter_std: Option<f64>,
}

/// A scenario file, as written.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioConfig {
    /// Name used in outputs.
    pub name: String,
    /// Number of scans (one every `motion.period` seconds).
    #[serde(default = "default_scans")]
    pub scans: u32,
    /// Scenario seed; every random stream derives from it.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Default number of Monte Carlo runs of `labelfuse simulate`.
    #[serde(default = "default_runs")]
    pub runs: usize,
    #[serde(default)]
    pub region: Region,
    #[serde(default)]
    pub motion: MotionParams,
    #[serde(default)]
    pub sensor: SensorParams,
    pub sensors: Vec<SensorEntry>,
    /// The simulated targets; none for a scenario that only runs `track` on
    /// recorded measurements.
    #[serde(default)]
    pub targets: Vec<TargetSpec>,
    #[serde(default)]
    pub birth: BirthModel,
    /// LMB filter parameters.
    #[serde(default)]
    pub filter: LmbParams,
    /// GM-PHD filter parameters.
    #[serde(default)]
    pub phd: PhdParams,
    #[serde(default)]
    pub metrics: MetricParams,
    /// Fusion methods' parameters.
    #[serde(default)]
    pub fusion: FusionParams,
    /// How estimates are reported: `lag` (docs/math.md section 14).
    #[serde(default)]
    pub estimate: EstimateParams,
    /// The centre-less consensus of `--methods consensus` (docs/math.md
    /// section 19).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub consensus: Option<ConsensusParams>,
}

fn default_scans() -> u32 {
    65
}
fn default_seed() -> u64 {
    1
}
fn default_runs() -> usize {
    200
}

/// One problem found in a configuration file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Problem {
    /// Dotted key path, e.g. `sensors[0].detection_probability`.
    pub path: String,
    pub message: String,
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.path, self.message)
    }
}

/// Why a configuration file was refused.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{file}: cannot read")]
    Io {
        file: PathBuf,
        #[source]
        cause: std::io::Error,
    },
    #[error("{file}: {path}: {message}")]
    Parse {
        file: PathBuf,
        path: String,
        message: String,
    },
    #[error("{file}: {} problem(s):\n{}", problems.len(), problems.iter().map(|p| format!("  {p}")).collect::<Vec<_>>().join("\n"))]
    Invalid { file: PathBuf, problems: Vec<Problem> },
}

impl ConfigError {
    /// Every problem as `(path, message)`.
    pub fn problems(&self) -> Vec<Problem> {
        match self {
            ConfigError::Io { cause, .. } => vec![Problem {
                path: String::new(),
                message: cause.to_string(),
            }],
            ConfigError::Parse { path, message, .. } => vec![Problem {
                path: path.clone(),
                message: message.clone(),
            }],
            ConfigError::Invalid { problems, .. } => problems.clone(),
        }
    }
}

/// Reads a configuration file, naming it in the error.
pub fn read_file(file: &Path) -> Result<String, ConfigError> {
    std::fs::read_to_string(file).map_err(|cause| ConfigError::Io {
        file: file.to_path_buf(),
        cause,
    })
}

/// Most problems of one file reported in one go: after each type error or
/// unknown key the offending key is dropped (its default then applies) and
/// the text parsed again, so a file with two typos names both. Returns the
/// value parsed without the dropped keys, when there is one, so that its
/// values can be checked too. A syntax error is reported alone: past it the
/// text has no structure.
pub fn parse_toml_lenient<T: DeserializeOwned>(
    text: &str,
    file: &Path,
) -> Result<(Option<T>, Vec<Problem>), ConfigError> {
    let syntax = |e: toml::de::Error| ConfigError::Parse {
        file: file.to_path_buf(),
        path: "(syntax)".into(),
        message: one_line(&e, text),
    };
    let de = toml::Deserializer::parse(text).map_err(syntax)?;
    let first = match serde_path_to_error::deserialize::<_, T>(de) {
        Ok(value) => return Ok((Some(value), Vec::new())),
        Err(e) => e,
    };
    let mut problems = vec![Problem {
        path: path_text(first.path()),
        message: one_line(first.inner(), text),
    }];
    let mut table: toml::Table = text.parse().map_err(syntax)?;
    let mut error = first.path().clone();
    // Each round removes one key, so the rounds are bounded by the keys.
    while remove_at(&mut table, &error) {
        match serde_path_to_error::deserialize::<_, T>(toml::Value::Table(table.clone())) {
            Ok(value) => return Ok((Some(value), problems)),
            Err(e) => {
                let path = path_text(e.path());
                if problems.iter().any(|p| p.path == path) {
                    break;
                }
                let message = e.inner().message().trim().to_string();
                let message = match locate(text, e.path()) {
                    Some(at) => format!("{message} ({at})"),
                    None => message,
                };
                problems.push(Problem { path, message });
                error = e.path().clone();
            }
        }
    }
    Ok((None, problems))
}

/// `line L, column C` of the key a path names in `text`, found on the
/// parsed text's spans (the re-parses work on a table without positions).
fn locate(text: &str, path: &serde_path_to_error::Path) -> Option<String> {
    use serde_path_to_error::Segment;
    let mut keys: Vec<(String, Option<usize>)> = Vec::new();
    for segment in path.iter() {
        match (segment, keys.last_mut()) {
            (Segment::Map { key }, _) => keys.push((key.clone(), None)),
            (Segment::Seq { index }, Some(last)) if last.1.is_none() => last.1 = Some(*index),
            _ => return None,
        }
    }
    locate_keys(text, &keys)
}

/// [`locate`] for a dotted key path as problems print it
/// (`sensors[0].noise_std`).
fn locate_dotted(text: &str, path: &str) -> Option<String> {
    let keys = path
        .split('.')
        .map(|part| match part.split_once('[') {
            Some((key, index)) => Some((key.to_string(), Some(index.strip_suffix(']')?.parse().ok()?))),
            None => Some((part.to_string(), None)),
        })
        .collect::<Option<Vec<_>>>()?;
    locate_keys(text, &keys)
}

/// Walks `(key, array index)` steps down the spanned parse of `text`.
fn locate_keys(text: &str, keys: &[(String, Option<usize>)]) -> Option<String> {
    use toml::de::{DeTable, DeValue};
    let root = DeTable::parse(text).ok()?;
    let mut table = root.get_ref();
    let mut span = None;
    for (i, (key, index)) in keys.iter().enumerate() {
        let (k, v) = table.iter().find(|(k, _)| k.get_ref().as_ref() == key.as_str())?;
        span = Some(k.span());
        let mut value = v.get_ref();
        if let (DeValue::Array(items), Some(index)) = (value, index) {
            let item = items.get(*index)?;
            span = Some(item.span());
            value = item.get_ref();
        }
        match value {
            DeValue::Table(t) => table = t,
            _ if i + 1 == keys.len() => break,
            _ => return None,
        }
    }
    let before = &text[..span?.start.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
    Some(format!("line {line}, column {column}"))
}

/// Adds `(line L, column C)` to every problem whose key is in `text` and
/// that does not say where it is yet.
pub fn located(text: &str, problems: Vec<Problem>) -> Vec<Problem> {
    problems
        .into_iter()
        .map(|p| match locate_dotted(text, &p.path) {
            Some(at) if !p.message.contains("(line ") => Problem {
                message: format!("{} ({at})", p.message),
                ..p
            },
            _ => p,
        })
        .collect()
}

fn path_text(path: &serde_path_to_error::Path) -> String {
    match path.to_string() {
        p if p == "." => "(top level)".to_string(),
        p => p,
    }
}

/// Removes the key an error points at; false when it is not a table key
/// (a missing field, an array element), which cannot be dropped.
fn remove_at(table: &mut toml::Table, path: &serde_path_to_error::Path) -> bool {
    use serde_path_to_error::Segment;
    let segments: Vec<&Segment> = path.iter().collect();
    let Some((Segment::Map { key }, parents)) = segments.split_last() else {
        return false;
    };
    let mut here = table;
    let mut rest = parents.iter().peekable();
    while let Some(segment) = rest.next() {
        let Segment::Map { key } = segment else {
            return false;
        };
        // A table's key, or an array of tables' element.
        let value = match (here.get_mut(key.as_str()), rest.peek()) {
            (Some(toml::Value::Array(items)), Some(Segment::Seq { index })) => {
                let index = *index;
                rest.next();
                items.get_mut(index)
            }
            (value, _) => value,
        };
        here = match value {
            Some(toml::Value::Table(t)) => t,
            _ => return false,
        };
    }
    here.remove(key.as_str()).is_some()
}

/// toml's messages carry a multi-line source excerpt; keep the explanation
/// and say where it is as `line L, column C`.
fn one_line(e: &toml::de::Error, text: &str) -> String {
    let message = e.message().trim().to_string();
    match e.span() {
        Some(span) => {
            let before = &text[..span.start.min(text.len())];
            let line = before.matches('\n').count() + 1;
            let column = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
            format!("{message} (line {line}, column {column})")
        }
        None => message,
    }
}

/// Whether a TOML text is a network file (it names a scenario, and has
/// fusion nodes or a consensus) rather than a scenario file.
pub fn looks_like_network(text: &str) -> bool {
    top_keys(text).is_some_and(|k| {
        k.contains(&"scenario".into()) && (k.contains(&"fusion".into()) || k.contains(&"consensus".into()))
    })
}

/// The top-level keys of a TOML text, read as the typed parsers read it
/// (`toml::Table` holds integers as i64 and would refuse one that a `u64`
/// key takes, so `check` and the commands could disagree on the file's kind).
fn top_keys(text: &str) -> Option<Vec<String>> {
    let table = toml::de::DeTable::parse(text).ok()?;
    Some(table.get_ref().keys().map(|k| k.get_ref().to_string()).collect())
}

/// Collects problems with their key paths.
#[derive(Default)]
pub struct Checker {
    pub problems: Vec<Problem>,
}

impl Checker {
    pub fn fail(&mut self, path: impl Into<String>, message: impl Into<String>) {
        self.problems.push(Problem {
            path: path.into(),
            message: message.into(),
        });
    }

    /// A probability in [0, 1] (or (0, 1] with `open_zero`).
    pub fn probability(&mut self, path: &str, v: f64, open_zero: bool) {
        let ok = v.is_finite() && v <= 1.0 && if open_zero { v > 0.0 } else { v >= 0.0 };
        if !ok {
            let range = if open_zero { "(0, 1]" } else { "[0, 1]" };
            self.fail(path, format!("expected a probability in {range}, found {v}"));
        }
    }

    pub fn positive(&mut self, path: &str, v: f64) {
        if !(v.is_finite() && v > 0.0) {
            self.fail(path, format!("expected a positive number, found {v}"));
        }
    }

    pub fn non_negative(&mut self, path: &str, v: f64) {
        if !(v.is_finite() && v >= 0.0) {
            self.fail(path, format!("expected a number >= 0, found {v}"));
        }
    }

    pub fn finite(&mut self, path: &str, values: &[f64]) {
        if values.iter().any(|v| !v.is_finite()) {
            self.fail(path, format!("expected finite numbers, found {values:?}"));
        }
    }

    pub fn at_least(&mut self, path: &str, v: usize, min: usize) {
        if v < min {
            self.fail(path, format!("expected at least {min}, found {v}"));
        }
    }

    /// A count in `[min, max]`.
    pub fn count(&mut self, path: &str, v: usize, min: usize, max: usize) {
        if v < min || v > max {
            self.fail(path, format!("expected {min} to {max}, found {v}"));
        }
    }

    /// A number in `[0, max]`.
    pub fn at_most(&mut self, path: &str, v: f64, max: f64) {
        if !(v.is_finite() && (0.0..=max).contains(&v)) {
            self.fail(path, format!("expected a number from 0 to {max}, found {v}"));
        }
    }
}

/// Ceilings of a scenario's sizes. Past them a run would take hours or
/// exhaust memory before it said anything, so `check` and every command
/// refuse them up front, naming the key.
pub mod ceilings {
    /// Scans of a scenario, a network or a recording.
    pub const SCANS: usize = 1_000_000;
    /// Monte Carlo runs.
    pub const RUNS: usize = 1_000_000;
    /// Sensors of a scenario.
    pub const SENSORS: usize = 256;
    /// Targets of a scenario.
    pub const TARGETS: usize = 100_000;
    /// Mean clutter reports per scan and sensor.
    pub const CLUTTER_RATE: f64 = 100_000.0;
    /// Components of one mixture (`max_components`).
    pub const COMPONENTS: usize = 10_000;
    /// Joint associations per group, and GCI-GMB fusion maps.
    pub const HYPOTHESES: usize = 100_000;
    /// Tracks of a group solved exactly (Murty's cost grows with its cube).
    pub const GROUP_TRACKS: usize = 1_000;
    /// Birth locations of prior-knowledge birth.
    pub const BIRTH_LOCATIONS: usize = 100_000;
    /// Every period of a scenario (s): an hour. A constant-velocity target
    /// is not a model over longer, and its `Q(Δ)` grows with `Δ³`.
    pub const PERIOD_S: f64 = 3600.0;
}

impl ScenarioConfig {
    /// Every problem of the values (the types were checked by parsing).
    pub fn check(&self) -> Vec<Problem> {
        let mut c = Checker::default();
        if self.name.trim().is_empty() {
            c.fail("name", "expected a non-empty name");
        }
        c.count("scans", self.scans as usize, 1, ceilings::SCANS);
        c.count("runs", self.runs, 1, ceilings::RUNS);
        c.count("targets", self.targets.len(), 0, ceilings::TARGETS);
        c.count(
            "birth.locations",
            self.birth.locations.len(),
            0,
            ceilings::BIRTH_LOCATIONS,
        );
        for (axis, r) in [("region.x", self.region.x), ("region.y", self.region.y)] {
            if !(r[0].is_finite() && r[1].is_finite() && r[0] < r[1]) {
                c.fail(axis, format!("expected [min, max] with min < max, found {r:?}"));
            }
        }
        c.positive("motion.period", self.motion.period);
        if self.motion.period > ceilings::PERIOD_S {
            c.fail(
                "motion.period",
                format!(
                    "expected at most {} s (an hour), found {}",
                    ceilings::PERIOD_S,
                    self.motion.period
                ),
            );
        }
        c.non_negative("motion.acceleration_std", self.motion.acceleration_std);
        c.probability("motion.survival_probability", self.motion.survival_probability, false);
        c.probability("sensor.detection_probability", self.sensor.detection_probability, false);
        c.positive("sensor.noise_std", self.sensor.noise_std);
        c.at_most("sensor.clutter_rate", self.sensor.clutter_rate, ceilings::CLUTTER_RATE);
        self.check_sensors(&mut c);
        for (i, t) in self.targets.iter().enumerate() {
            let p = format!("targets[{i}]");
            if t.born >= t.dies {
                c.fail(
                    format!("{p}.dies"),
                    format!("expected dies > born ({}), found {}", t.born, t.dies),
                );
            }
            c.finite(&format!("{p}.state"), &t.state);
        }
        self.check_birth(&mut c);
        let f = &self.filter;
        check_mixture(&mut c, "filter.mixture", &f.mixture);
        c.probability("filter.truncation_threshold", f.truncation_threshold, false);
        c.probability("filter.estimate_threshold", f.estimate_threshold, true);
        c.count("filter.max_hypotheses", f.max_hypotheses, 1, ceilings::HYPOTHESES);
        if !(0.0..1.0).contains(&f.min_hypothesis_weight) {
            c.fail(
                "filter.min_hypothesis_weight",
                format!("expected a fraction in [0, 1), found {}", f.min_hypothesis_weight),
            );
        }
        c.probability("filter.gate_probability", f.gate_probability, true);
        c.count(
            "filter.exact_group_limit",
            f.exact_group_limit,
            0,
            ceilings::GROUP_TRACKS,
        );
        check_mixture(&mut c, "phd.mixture", &self.phd.mixture);
        check_adaptive_birth(&mut c, "phd.birth", &self.phd.birth);
        self.check_fusion(&mut c);
        self.check_consensus(&mut c);
        let m = &self.metrics;
        if !(m.ospa_order.is_finite() && m.ospa_order >= 1.0) {
            c.fail(
                "metrics.ospa_order",
                format!("expected an order >= 1, found {}", m.ospa_order),
            );
        }
        c.positive("metrics.ospa_cutoff", m.ospa_cutoff);
        c.at_least("metrics.ospa2_window", m.ospa2_window, 1);
        c.count("estimate.lag", self.estimate.lag, 0, crate::filter::lag::MAX_LAG);
        c.problems
    }

    fn check_sensors(&self, c: &mut Checker) {
        if self.sensors.is_empty() {
            c.fail("sensors", "expected at least one [[sensors]] entry");
        }
        if self.sensors.len() > ceilings::SENSORS {
            c.fail(
                "sensors",
                format!(
                    "expected at most {} [[sensors]], found {}",
                    ceilings::SENSORS,
                    self.sensors.len()
                ),
            );
        }
        for (i, s) in self.sensors.iter().enumerate() {
            let p = format!("sensors[{i}]");
            if s.id == 0 {
                c.fail(format!("{p}.id"), "sensor ids start at 1");
            }
            if self.sensors[..i].iter().any(|o| o.id == s.id) {
                c.fail(format!("{p}.id"), format!("duplicate sensor id {}", s.id));
            }
            if let Some(v) = s.detection_probability {
                c.probability(&format!("{p}.detection_probability"), v, false);
            }
            if let Some(v) = s.noise_std {
                c.positive(&format!("{p}.noise_std"), v);
            }
            if let Some(v) = s.clutter_rate {
                c.at_most(&format!("{p}.clutter_rate"), v, ceilings::CLUTTER_RATE);
            }
            if let Some(pos) = s.position {
                c.finite(&format!("{p}.position"), &pos);
            }
            self.check_sensor_model(c, &p, s);
            self.check_clock(c, &p, s);
        }
    }

    /// A sensor's clock: a period within the ceiling, an offset within its
    /// period, a jitter of at most a quarter period (so that its scans stay
    /// in order but for a 4σ draw, which is clamped).
    fn check_clock(&self, c: &mut Checker, p: &str, s: &SensorEntry) {
        let period = s.period.unwrap_or(self.motion.period);
        if let Some(v) = s.period {
            c.positive(&format!("{p}.period"), v);
            self.check_scans_of(c, &format!("{p}.period"), v);
            if v > ceilings::PERIOD_S {
                c.fail(
                    format!("{p}.period"),
                    format!("expected at most {} s (an hour), found {v}", ceilings::PERIOD_S),
                );
            }
        }
        if let Some(v) = s.offset
            && !(v.is_finite() && (0.0..period).contains(&v))
        {
            c.fail(
                format!("{p}.offset"),
                format!("expected a time in [0, {period}) s (its period), found {v}"),
            );
        }
        if let Some(v) = s.jitter_std
            && !(v.is_finite() && (0.0..=period / 4.0).contains(&v))
        {
            c.fail(
                format!("{p}.jitter_std"),
                format!("expected 0 to {} s (a quarter of its period), found {v}", period / 4.0),
            );
        }
    }

    /// A clock of period `period` has at most `ceilings::SCANS` scans over
    /// the run's `scans · motion.period` seconds.
    fn check_scans_of(&self, c: &mut Checker, key: &str, period: f64) {
        let horizon = f64::from(self.scans) * self.motion.period;
        if period > 0.0 && horizon / period > ceilings::SCANS as f64 {
            c.fail(
                key,
                format!(
                    "expected at most {} scans over the run's {horizon} s, found a period of {period} s ({:.0} scans)",
                    ceilings::SCANS,
                    horizon / period
                ),
            );
        }
    }

    /// The keys of a range–bearing sensor and of a field of view.
    fn check_sensor_model(&self, c: &mut Checker, p: &str, s: &SensorEntry) {
        let kind = s.model.unwrap_or(self.sensor.model);
        if let Some(v) = s.range_std {
            c.positive(&format!("{p}.range_std"), v);
        }
        if let Some(v) = s.bearing_std {
            c.positive(&format!("{p}.bearing_std"), v);
        }
        let needs_position = kind == MeasurementKind::RangeBearing || s.field_of_view.is_some();
        if needs_position && s.position.is_none() {
            let why = if kind == MeasurementKind::RangeBearing {
                "a range_bearing sensor"
            } else {
                "a sensor with a field_of_view"
            };
            c.fail(format!("{p}.position"), format!("{why} needs its position [x, y] (m)"));
        }
        if let Some(f) = &s.field_of_view {
            let fp = format!("{p}.field_of_view");
            c.non_negative(&format!("{fp}.min_range"), f.min_range);
            if !(f.max_range.is_finite() && f.max_range > f.min_range) {
                c.fail(
                    format!("{fp}.max_range"),
                    format!(
                        "expected a range above min_range ({}), found {}",
                        f.min_range, f.max_range
                    ),
                );
            }
            c.finite(&format!("{fp}.orientation"), &[f.orientation]);
            if !(f.half_angle > 0.0 && f.half_angle <= std::f64::consts::PI) {
                c.fail(
                    format!("{fp}.half_angle"),
                    format!(
                        "expected an angle in (0, π] rad (π: all around), found {}",
                        f.half_angle
                    ),
                );
            }
        }
    }

    fn check_fusion(&self, c: &mut Checker) {
        let f = &self.fusion;
        if !(f.alpha > 0.0 && f.alpha < 1.0) {
            c.fail(
                "fusion.alpha",
                format!("expected an order in (0, 1), found {}", f.alpha),
            );
        }
        c.positive("fusion.match_threshold", f.match_threshold);
        c.positive("fusion.spatial_gate", f.spatial_gate);
        c.count("fusion.gmb_hypotheses", f.gmb_hypotheses, 1, ceilings::HYPOTHESES);
        if let Some(v) = f.period {
            self.check_scans_of(c, "fusion.period", v);
        }
        let half = f.period.unwrap_or(self.motion.period) / 2.0;
        if let Some(tolerance) = f.tolerance
            && !(tolerance >= 0.0 && tolerance < half)
        {
            c.fail(
                "fusion.tolerance",
                format!("expected seconds in [0, fusion.period / 2 = {half}), found {tolerance}"),
            );
        }
        for (key, v) in [("fusion.period", f.period), ("fusion.max_age", f.max_age)] {
            if let Some(v) = v {
                c.positive(key, v);
                if v > ceilings::PERIOD_S {
                    c.fail(
                        key,
                        format!("expected at most {} s (an hour), found {v}", ceilings::PERIOD_S),
                    );
                }
            }
        }
        if !(f.unmatched_floor > 0.0 && f.unmatched_floor < 0.5) {
            c.fail(
                "fusion.unmatched_floor",
                format!("expected an existence in (0, 0.5), found {}", f.unmatched_floor),
            );
        }
        check_mixture(c, "fusion.mixture", &f.mixture);
        check_mixture(c, "fusion.phd_mixture", &f.phd_mixture);
        for (i, e) in f.edges.iter().enumerate() {
            for id in e {
                if !self.sensors.iter().any(|s| s.id == *id) {
                    c.fail(
                        format!("fusion.edges[{i}]"),
                        format!("sensor {id} is not in [[sensors]]"),
                    );
                }
            }
        }
        if f.weights == WeightRule::Metropolis && !f.edges.is_empty() {
            let first = self.sensors.first().map(|s| s.id);
            if !f.edges.iter().any(|e| Some(e[0]) == first || Some(e[1]) == first) {
                c.fail(
                    "fusion.edges",
                    "the fusing sensor (the first in [[sensors]]) has no neighbour",
                );
            }
        }
    }

    fn check_consensus(&self, c: &mut Checker) {
        let Some(p) = &self.consensus else { return };
        let ids: Vec<u32> = self.sensors.iter().map(|s| s.id).collect();
        let positions: Vec<_> = self.sensors.iter().map(|s| s.position).collect();
        for (key, message) in p.problems(&ids, &positions) {
            c.fail(key, message);
        }
    }

    fn check_birth(&self, c: &mut Checker) {
        check_adaptive_birth(c, "birth.adaptive", &self.birth.adaptive);
        if self.birth.kind == BirthKind::Prior && self.birth.locations.is_empty() {
            c.fail(
                "birth.locations",
                "kind = \"prior\" needs at least one [[birth.locations]] entry",
            );
        }
        for (i, l) in self.birth.locations.iter().enumerate() {
            let p = format!("birth.locations[{i}]");
            c.finite(&format!("{p}.position"), &l.position);
            c.finite(&format!("{p}.velocity"), &l.velocity);
            c.positive(&format!("{p}.position_std"), l.position_std);
            c.positive(&format!("{p}.velocity_std"), l.velocity_std);
            c.probability(&format!("{p}.existence"), l.existence, false);
        }
    }
}

fn check_adaptive_birth(c: &mut Checker, path: &str, a: &AdaptiveBirth) {
    c.probability(&format!("{path}.max_existence"), a.max_existence, false);
    c.non_negative(&format!("{path}.expected_births"), a.expected_births);
    c.positive(&format!("{path}.position_std"), a.position_std);
    c.positive(&format!("{path}.velocity_std"), a.velocity_std);
}

fn check_mixture(c: &mut Checker, path: &str, m: &GmParams) {
    c.probability(&format!("{path}.prune_threshold"), m.prune_threshold, false);
    c.non_negative(&format!("{path}.merge_threshold"), m.merge_threshold);
    c.count(
        &format!("{path}.max_components"),
        m.max_components,
        1,
        ceilings::COMPONENTS,
    );
}

impl ScenarioConfig {
    /// A sensor's model: its keys, else `[sensor]`'s (checked already).
    fn sensor_model(&self, s: &SensorEntry) -> Sensor {
        let d = &self.sensor;
        let pd = s.detection_probability.unwrap_or(d.detection_probability);
        let clutter = s.clutter_rate.unwrap_or(d.clutter_rate);
        let mut model = match s.model.unwrap_or(d.model) {
            MeasurementKind::Position => {
                SensorModel::position(s.noise_std.unwrap_or(d.noise_std), pd, clutter, self.region)
            }
            MeasurementKind::RangeBearing => SensorModel::range_bearing(
                s.position.unwrap_or_default(),
                (
                    s.range_std.unwrap_or(d.range_std),
                    s.bearing_std.unwrap_or(d.bearing_std),
                ),
                pd,
                clutter,
                self.region,
            ),
        };
        if let Some(p) = s.position {
            model.origin = p;
        }
        model.field_of_view = s.field_of_view;
        model.nonlinear = self.filter.nonlinear;
        Sensor {
            id: s.id,
            position: s.position,
            model,
            clock: Clock {
                period: s.period.unwrap_or(self.motion.period),
                offset: s.offset.unwrap_or(0.0),
                jitter_std: s.jitter_std.unwrap_or(0.0),
            },
        }
    }

    /// Validates the values and builds the models (`file` names it in errors).
    pub fn build(self, file: &Path) -> Result<Scenario, ConfigError> {
        let problems = self.check();
        if !problems.is_empty() {
            return Err(ConfigError::Invalid {
                file: file.to_path_buf(),
                problems,
            });
        }
        let m = &self.motion;
        let motion = MotionModel::constant_velocity(m.period, m.acceleration_std, m.survival_probability);
        let sensors = self.sensors.iter().map(|s| self.sensor_model(s)).collect();
        Ok(Scenario {
            name: self.name,
            scans: self.scans,
            seed: self.seed,
            runs: self.runs,
            region: self.region,
            motion,
            sensors,
            targets: self.targets,
            birth: self.birth,
            filter: self.filter,
            phd: self.phd,
            metrics: self.metrics,
            fusion: self.fusion,
            estimate: self.estimate,
            consensus: self.consensus,
        })
    }
}

/// Parses and validates scenario TOML text (`file` names it in errors),
/// reporting every problem of the file at once.
pub fn parse_scenario(text: &str, file: &Path) -> Result<Scenario, ConfigError> {
    if looks_like_network(text) {
        return Err(wrong_kind(
            file,
            "this is a network file (it names a `scenario` and [[fusion]] nodes), not a scenario: \
             give it to `launch`, `listen` or `check`, or give `simulate`, `track` and `export` its scenario file",
        ));
    }
    let (config, problems) = parse_toml_lenient::<ScenarioConfig>(text, file)?;
    match config {
        Some(config) if problems.is_empty() => config.build(file).map_err(|e| match e {
            ConfigError::Invalid { file, problems } => ConfigError::Invalid {
                file,
                problems: located(text, problems),
            },
            e => e,
        }),
        config => Err(ConfigError::Invalid {
            file: file.to_path_buf(),
            problems: located(text, with_value_problems(problems, config.map(|c| c.check()))),
        }),
    }
}

/// The parse problems, then the value problems of keys not already named.
pub fn with_value_problems(mut problems: Vec<Problem>, values: Option<Vec<Problem>>) -> Vec<Problem> {
    for v in values.into_iter().flatten() {
        if !problems
            .iter()
            .any(|p| v.path.starts_with(&p.path) || p.path.starts_with(&v.path))
        {
            problems.push(v);
        }
    }
    problems
}

/// A file of the other kind (a network where a scenario was expected, or
/// the reverse), refused with one sentence that says which it is.
pub fn wrong_kind(file: &Path, message: &str) -> ConfigError {
    ConfigError::Invalid {
        file: file.to_path_buf(),
        problems: vec![Problem {
            path: "(top level)".into(),
            message: message.into(),
        }],
    }
}

/// Whether a TOML text is a scenario file: it lists sensors and names no
/// scenario.
pub fn looks_like_scenario(text: &str) -> bool {
    top_keys(text).is_some_and(|k| k.contains(&"sensors".into()) && !k.contains(&"scenario".into()))
}

/// Reads, parses and validates a scenario file.
pub fn load_scenario(file: &Path) -> Result<Scenario, ConfigError> {
    parse_scenario(&read_file(file)?, file)
}
