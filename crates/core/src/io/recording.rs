//! The measurement recording format of `labelfuse export` and `track`:
//! CSV with header `scan,sensor,kind,id,x,y,vx,vy,time`, and
//! `...,time,range,bearing` when some sensor measures range and bearing
//! (docs/formats.md): its report rows leave `x,y` empty and give `range`
//! (m) and `bearing` (rad, in (−π, π]).
//!
//! Kinds: `truth` (sensor empty, id = target id, full state), `target` (a
//! detection, id = target id), `clutter` (id empty) and `measurement` (a report
//! of unknown origin, as in any real recording). Measurement rows leave
//! `vx,vy` empty. Sensors are numbered from 1, scans from 0. The `time`
//! column (s) is optional; when given, every row of a scan has the same time
//! and times increase with the scan.

use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::path::Path;

use serde::Serialize;

use crate::models::MeasurementKind;
use crate::types::{Measurement, Origin, RunData, ScanReports, State, Truth, TruthPoint};

/// A row as written when every sensor measures positions: the full row
/// without `range` and `bearing`.
#[derive(Debug, Serialize)]
struct Row {
    scan: u32,
    sensor: Option<u32>,
    kind: String,
    id: Option<u32>,
    x: Option<f64>,
    y: Option<f64>,
    vx: Option<f64>,
    vy: Option<f64>,
    time: Option<f64>,
}

impl From<FullRow> for Row {
    fn from(r: FullRow) -> Self {
        Self {
            scan: r.scan,
            sensor: r.sensor,
            kind: r.kind,
            id: r.id,
            x: r.x,
            y: r.y,
            vx: r.vx,
            vy: r.vy,
            time: r.time,
        }
    }
}

/// A row as read, and as written when some sensor measures range and bearing.
#[derive(Debug, Serialize)]
struct FullRow {
    scan: u32,
    sensor: Option<u32>,
    kind: String,
    id: Option<u32>,
    x: Option<f64>,
    y: Option<f64>,
    vx: Option<f64>,
    vy: Option<f64>,
    time: Option<f64>,
    range: Option<f64>,
    bearing: Option<f64>,
}

/// Where each column of a recording is, by its header.
struct Columns {
    index: Vec<(&'static str, Option<usize>)>,
}

/// The columns a recording may have; `scan` and `kind` it must.
const COLUMNS: [&str; 11] = [
    "scan", "sensor", "kind", "id", "x", "y", "vx", "vy", "time", "range", "bearing",
];

impl Columns {
    fn of(headers: &csv::StringRecord) -> Result<Self, String> {
        let index: Vec<(&'static str, Option<usize>)> = COLUMNS
            .iter()
            .map(|&c| (c, headers.iter().position(|h| h == c)))
            .collect();
        for required in ["scan", "kind"] {
            if index.iter().any(|&(c, i)| c == required && i.is_none()) {
                let found: Vec<&str> = headers.iter().collect();
                return Err(format!(
                    "no `{required}` column (the header is `{}`; expected `scan,sensor,kind,id,x,y,vx,vy` with optional `time`, `range`, `bearing`)",
                    found.join(",")
                ));
            }
        }
        Ok(Self { index })
    }

    /// The text of `column` in `record`, None when the column is absent or
    /// the cell empty.
    fn text<'r>(&self, record: &'r csv::StringRecord, column: &str) -> Option<&'r str> {
        let (_, i) = self.index.iter().find(|(c, _)| *c == column)?;
        record.get((*i)?).filter(|t| !t.is_empty())
    }

    /// One row, each cell parsed with the column it is in named on error.
    fn row(&self, record: &csv::StringRecord) -> Result<FullRow, RowProblem> {
        let int = |c: &'static str| self.text(record, c).map(|t| integer(c, t)).transpose();
        let real = |c: &'static str| self.text(record, c).map(|t| number(c, t)).transpose();
        Ok(FullRow {
            scan: int("scan")?.ok_or(RowProblem::Missing("scan"))?,
            sensor: int("sensor")?,
            kind: self
                .text(record, "kind")
                .ok_or(RowProblem::Missing("kind"))?
                .to_string(),
            id: int("id")?,
            x: real("x")?,
            y: real("y")?,
            vx: real("vx")?,
            vy: real("vy")?,
            time: self.text(record, "time").map(time_seconds).transpose()?,
            range: real("range")?,
            bearing: real("bearing")?,
        })
    }
}

/// A whole number: `12`, or `12.0` as pandas writes an integer column that
/// has empty cells.
fn integer(column: &'static str, text: &str) -> Result<u32, RowProblem> {
    let bad = || RowProblem::Field {
        column,
        value: text.to_string(),
        expected: "a whole number ≥ 0",
    };
    if let Ok(n) = text.parse::<u32>() {
        return Ok(n);
    }
    match text.parse::<f64>() {
        Ok(v) if v.fract() == 0.0 && (0.0..=f64::from(u32::MAX)).contains(&v) => Ok(v as u32),
        _ => Err(bad()),
    }
}

fn number(column: &'static str, text: &str) -> Result<f64, RowProblem> {
    text.parse::<f64>().map_err(|_| RowProblem::Field {
        column,
        value: text.to_string(),
        expected: "a number",
    })
}

/// A `time` cell: seconds, or an ISO 8601 date and time (UTC unless it
/// gives an offset) as seconds since 1970-01-01T00:00:00Z.
fn time_seconds(text: &str) -> Result<f64, RowProblem> {
    text.parse::<f64>()
        .ok()
        .or_else(|| iso8601_seconds(text))
        .ok_or_else(|| RowProblem::Field {
            column: "time",
            value: text.to_string(),
            expected: "seconds, or an ISO 8601 time such as 2026-12-18T10:00:00.25Z",
        })
}

/// `YYYY-MM-DD[T| ]hh:mm:ss[.fff][Z|±hh:mm|±hhmm]` as seconds since the Unix
/// epoch (no offset: UTC).
pub fn iso8601_seconds(text: &str) -> Option<f64> {
    let b = text.as_bytes();
    let digits = |r: std::ops::Range<usize>| -> Option<i64> {
        let s = text.get(r)?;
        s.bytes().all(|c| c.is_ascii_digit()).then(|| s.parse().ok())?
    };
    if b.len() < 19
        || b[4] != b'-'
        || b[7] != b'-'
        || !matches!(b[10], b'T' | b't' | b' ')
        || b[13] != b':'
        || b[16] != b':'
    {
        return None;
    }
    let (year, month, day) = (digits(0..4)?, digits(5..7)?, digits(8..10)?);
    let (hour, minute, second) = (digits(11..13)?, digits(14..16)?, digits(17..19)?);
    if !(1..=12).contains(&month)
        || day < 1
        || day > days_in_month(year, month)
        || hour > 23
        || minute > 59
        || second > 60
    {
        return None;
    }
    let mut rest = &text[19..];
    let mut fraction = 0.0;
    if let Some(f) = rest.strip_prefix('.') {
        let n = f.bytes().take_while(u8::is_ascii_digit).count();
        if n == 0 {
            return None;
        }
        fraction = format!("0.{}", &f[..n]).parse().ok()?;
        rest = &f[n..];
    }
    let offset = match rest {
        "" | "Z" | "z" => 0,
        _ => {
            let sign = match rest.as_bytes()[0] {
                b'+' => 1,
                b'-' => -1,
                _ => return None,
            };
            let hm = rest[1..].replace(':', "");
            if hm.len() != 4 || !hm.bytes().all(|c| c.is_ascii_digit()) {
                return None;
            }
            let (h, m): (i64, i64) = (hm[..2].parse().ok()?, hm[2..].parse().ok()?);
            if h > 23 || m > 59 {
                return None;
            }
            sign * (h * 3600 + m * 60)
        }
    };
    let days = days_from_civil(year, month, day);
    let whole = days * 86_400 + hour * 3600 + minute * 60 + second - offset;
    Some(whole as f64 + fraction)
}

fn days_in_month(year: i64, month: i64) -> i64 {
    let leap = (year % 4 == 0 && year % 100 != 0) || year % 400 == 0;
    match month {
        2 if leap => 29,
        2 => 28,
        4 | 6 | 9 | 11 => 30,
        _ => 31,
    }
}

/// Days from 1970-01-01 to a date of the proleptic Gregorian calendar:
/// 365 a year, plus the leap days of the years before, plus the months
/// before in this year.
fn days_from_civil(year: i64, month: i64, day: i64) -> i64 {
    let leaps_before = |y: i64| (y - 1).div_euclid(4) - (y - 1).div_euclid(100) + (y - 1).div_euclid(400);
    let months: i64 = (1..month).map(|m| days_in_month(year, m)).sum();
    365 * (year - 1970) + leaps_before(year) - leaps_before(1970) + months + day - 1
}

/// Why a recording could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    #[error("{file}: line {line}")]
    Row {
        file: String,
        line: u64,
        #[source]
        problem: RowProblem,
    },
    #[error("{file}")]
    Csv {
        file: String,
        #[source]
        cause: csv::Error,
    },
    #[error("{file}: no measurement rows")]
    Empty { file: String },
    #[error("{file}: {why}")]
    Header { file: String, why: String },
    #[error("{file}: scan {later} has time {later_time} s, not after scan {earlier} at {earlier_time} s")]
    TimeOrder {
        file: String,
        earlier: usize,
        earlier_time: f64,
        later: usize,
        later_time: f64,
    },
}

/// What is wrong with one row.
#[derive(Debug, thiserror::Error)]
pub enum RowProblem {
    #[error("column `{column}`: `{value}` is not {expected}")]
    Field {
        column: &'static str,
        value: String,
        expected: &'static str,
    },
    #[error("no `{0}` given")]
    Missing(&'static str),
    #[error("x, y must be finite, found {0}, {1}")]
    NotFinite(f64, f64),
    #[error("a {0} row needs x and y")]
    Position(String),
    #[error("a report row needs x and y, or range and bearing (not both)")]
    Coordinates,
    #[error("range must be finite and non-negative, found {0}")]
    Range(f64),
    #[error("bearing must be in (−π, π] rad, found {0}")]
    Bearing(f64),
    #[error("sensor {sensor} measures {model}: its rows give {expected}")]
    Model {
        sensor: u32,
        model: &'static str,
        expected: &'static str,
    },
    #[error("a truth row needs id, vx and vy")]
    TruthFields,
    #[error("vx, vy must be finite")]
    VelocityNotFinite,
    #[error("a {0} row needs a sensor")]
    NoSensor(String),
    #[error("sensors are numbered from 1")]
    SensorZero,
    #[error("a target row needs an id")]
    TargetId,
    #[error("unknown kind `{0}` (expected truth, target, clutter or measurement)")]
    Kind(String),
    #[error("scan {0} is past the ceiling of {max} scans", max = crate::io::config::ceilings::SCANS)]
    ScanCeiling(u32),
    #[error("time must be finite, found {0}")]
    TimeNotFinite(f64),
    #[error(
        "scan {scan} has time {found} here but {first} on an earlier row: on one clock a scan's rows share its time; \
         sensors on clocks of their own say so in the scenario (a sensor's `period`, `offset` or `jitter_std`, \
         docs/formats.md)"
    )]
    TimeDiffers { scan: u32, first: f64, found: f64 },
    #[error("some rows have a time and others not: give every row a time or none")]
    TimeMissing,
    #[error("no `time`: the scenario keeps its sensors on their own clocks, so every row needs its time")]
    TimeRequired,
}

/// A recording as `labelfuse track` reads it for `scenario`, every report
/// checked against its sensor's model: on the reference clock from its
/// first scan with a row (with the note saying so, when it moved), on the
/// sensors' own clocks as it is.
pub fn read_run_for_scenario(
    input: impl Read,
    file: &Path,
    scenario: &crate::eval::Scenario,
) -> Result<(RunData, Option<String>), RecordingError> {
    let kind = |id| scenario.measurement_kind(id);
    if scenario.synchronous() {
        Ok(from_first_scan(read_run_for(input, file, &kind)?, file))
    } else {
        Ok((read_run_on_own_clocks(input, file, &kind)?, None))
    }
}

/// Run `run` of `scenario` simulated and written as a recording, as
/// `labelfuse export` writes it.
pub fn write_simulated_run(
    scenario: &crate::eval::Scenario,
    run: u64,
    out: impl Write,
    file: &str,
) -> Result<(), RecordingError> {
    let data = crate::eval::simulate_run(scenario, run);
    write_run(&data, scenario.motion.period, out, file, &|id| {
        scenario.measurement_kind(id).unwrap_or_default()
    })
}

/// Writes a run's truth and every sensor's reports, with each scan's time
/// (`period` Δ apart unless the run has recorded times). With sensors on
/// their own clocks (`data.clocks`) each sensor's rows carry its own scan
/// numbers and times, the truth's the reference scans, all in time order. `models` names
/// the sensors that measure range and bearing (their reports go to the
/// `range` and `bearing` columns, which exist only when some sensor does).
pub fn write_run(
    data: &RunData,
    period: f64,
    out: impl Write,
    file: &str,
    models: &dyn Fn(u32) -> MeasurementKind,
) -> Result<(), RecordingError> {
    // The paper's recordings keep their columns: `range` and `bearing` only
    // when some sensor measures them.
    let positions_only = data
        .sensors
        .iter()
        .all(|(id, _)| models(*id) == MeasurementKind::Position);
    let csv_err = |cause| RecordingError::Csv {
        file: file.to_string(),
        cause,
    };
    let mut w = csv::Writer::from_writer(out);
    let mut write = |row: FullRow| {
        if positions_only {
            w.serialize(Row::from(row))
        } else {
            w.serialize(row)
        }
        .map_err(csv_err)
    };
    // Rows in time order: the truth at each reference scan, then each
    // sensor's scans (on their own clocks, numbered and timed by its own).
    let mut blocks: Vec<(f64, Option<usize>, usize)> = (0..data.scans)
        .filter(|_| data.truth.is_some())
        .map(|k| (data.time(k, period), None, k))
        .collect();
    for (s, (id, scans)) in data.sensors.iter().enumerate() {
        blocks.extend((0..scans.len()).map(|j| (data.sensor_time(*id, j, period), Some(s), j)));
    }
    if data.clocks.is_some() {
        blocks.sort_by(|a, b| a.0.total_cmp(&b.0));
    } else {
        // One numbering: scan by scan, the truth then the sensors, as always.
        blocks.sort_by_key(|b| (b.2, b.1.map_or(0, |s| s + 1)));
    }
    for (time, who, k) in blocks {
        let row = |sensor, kind: &str, id, p: Option<[f64; 4]>, rb: Option<[f64; 2]>| FullRow {
            scan: k as u32,
            sensor,
            kind: kind.into(),
            id,
            x: p.map(|p| p[0]),
            y: p.map(|p| p[1]),
            vx: p.map(|p| p[2]).filter(|_| sensor.is_none()),
            vy: p.map(|p| p[3]).filter(|_| sensor.is_none()),
            time: Some(time),
            range: rb.map(|z| z[0]),
            bearing: rb.map(|z| z[1]),
        };
        let Some(s) = who else {
            for t in data.truth.as_ref().map_or(&[][..], |t| &t.scans[k]) {
                let s = t.state;
                write(row(None, "truth", Some(t.id), Some([s[0], s[1], s[2], s[3]]), None))?;
            }
            continue;
        };
        let (sensor, scans) = &data.sensors[s];
        let scan = &scans[k];
        let bearing = models(*sensor) == MeasurementKind::RangeBearing;
        for (z, origin) in scan.measurements.iter().zip(&scan.origins) {
            let (kind, id) = kind_of(origin);
            let (p, rb) = if bearing {
                (None, Some([z.x, z.y]))
            } else {
                (Some([z.x, z.y, 0.0, 0.0]), None)
            };
            write(row(Some(*sensor), kind, id, p, rb))?;
        }
    }
    w.flush().map_err(|e| csv_err(e.into()))
}

fn kind_of(origin: &Origin) -> (&'static str, Option<u32>) {
    match origin {
        Origin::Target(id) => ("target", Some(*id)),
        Origin::Clutter => ("clutter", None),
        Origin::Unknown => ("measurement", None),
    }
}

/// One row, checked.
enum Parsed {
    Truth(u32, TruthPoint),
    Report(u32, u32, Measurement, Origin),
}

/// A report's coordinates: `x, y` or `range, bearing`, checked.
fn coordinates(row: &FullRow) -> Result<(Measurement, MeasurementKind), RowProblem> {
    match (row.x, row.y, row.range, row.bearing) {
        (Some(x), Some(y), None, None) => {
            if !(x.is_finite() && y.is_finite()) {
                return Err(RowProblem::NotFinite(x, y));
            }
            Ok((Measurement::new(x, y), MeasurementKind::Position))
        }
        (None, None, Some(range), Some(bearing)) => {
            if !(range.is_finite() && range >= 0.0) {
                return Err(RowProblem::Range(range));
            }
            if !(bearing > -std::f64::consts::PI && bearing <= std::f64::consts::PI) {
                return Err(RowProblem::Bearing(bearing));
            }
            Ok((Measurement::new(range, bearing), MeasurementKind::RangeBearing))
        }
        _ => Err(RowProblem::Coordinates),
    }
}

/// Checks one row: finite values, the fields its kind needs, a known kind,
/// and a report's coordinates those of its sensor's model (`models`; a
/// sensor it does not know is not checked).
fn parse_row(row: FullRow, models: &dyn Fn(u32) -> Option<MeasurementKind>) -> Result<Parsed, RowProblem> {
    // Every scan up to the largest is a filter step and a slot in memory.
    if row.scan as usize >= crate::io::config::ceilings::SCANS {
        return Err(RowProblem::ScanCeiling(row.scan));
    }
    if let Some(t) = row.time.filter(|t| !t.is_finite()) {
        return Err(RowProblem::TimeNotFinite(t));
    }
    match row.kind.as_str() {
        "truth" => {
            let (Some(x), Some(y)) = (row.x, row.y) else {
                return Err(RowProblem::Position("truth".into()));
            };
            if !(x.is_finite() && y.is_finite()) {
                return Err(RowProblem::NotFinite(x, y));
            }
            let (Some(id), Some(vx), Some(vy)) = (row.id, row.vx, row.vy) else {
                return Err(RowProblem::TruthFields);
            };
            if !(vx.is_finite() && vy.is_finite()) {
                return Err(RowProblem::VelocityNotFinite);
            }
            let state = State::new(x, y, vx, vy);
            Ok(Parsed::Truth(row.scan, TruthPoint { id, state }))
        }
        kind @ ("target" | "clutter" | "measurement") => {
            let Some(sensor) = row.sensor else {
                return Err(RowProblem::NoSensor(kind.to_string()));
            };
            if sensor == 0 {
                return Err(RowProblem::SensorZero);
            }
            let (z, found) = coordinates(&row)?;
            if let Some(model) = models(sensor).filter(|m| *m != found) {
                let (model, expected) = match model {
                    MeasurementKind::Position => ("positions", "x and y"),
                    MeasurementKind::RangeBearing => ("range and bearing", "range and bearing, not x and y"),
                };
                return Err(RowProblem::Model {
                    sensor,
                    model,
                    expected,
                });
            }
            let origin = match (kind, row.id) {
                ("target", Some(id)) => Origin::Target(id),
                ("target", None) => return Err(RowProblem::TargetId),
                ("clutter", _) => Origin::Clutter,
                _ => Origin::Unknown,
            };
            Ok(Parsed::Report(row.scan, sensor, z, origin))
        }
        other => Err(RowProblem::Kind(other.to_string())),
    }
}

/// Reads a recording. Sensors come out in increasing id order; a scan with
/// no row for a sensor is an empty scan for it. A report's coordinates are
/// not checked against a model (see [`read_run_for`]).
pub fn read_run(input: impl Read, file: &Path) -> Result<RunData, RecordingError> {
    read_run_for(input, file, &|_| None)
}

/// [`read_run`], every report row checked against its sensor's model
/// (`models(id)`; `None`: not checked), so that a `range` row of a position
/// sensor is named with its line.
pub fn read_run_for(
    input: impl Read,
    file: &Path,
    models: &dyn Fn(u32) -> Option<MeasurementKind>,
) -> Result<RunData, RecordingError> {
    read_rows(input, file, models, false)
}

/// [`read_run_for`] for sensors on their own clocks: each sensor's `scan`
/// counts its own scans and its `time` (required) must increase with
/// them; the truth rows' `scan` is the reference scan. The run has each
/// sensor's scans and their times (`clocks`), as a simulated run on own
/// clocks has; a scan of a sensor with no row is empty, its time between
/// its neighbours'.
pub fn read_run_on_own_clocks(
    input: impl Read,
    file: &Path,
    models: &dyn Fn(u32) -> Option<MeasurementKind>,
) -> Result<RunData, RecordingError> {
    read_rows(input, file, models, true)
}

fn read_rows(
    input: impl Read,
    file: &Path,
    models: &dyn Fn(u32) -> Option<MeasurementKind>,
    own_clocks: bool,
) -> Result<RunData, RecordingError> {
    let name = file.display().to_string();
    let mut reader = csv::ReaderBuilder::new().trim(csv::Trim::All).from_reader(input);
    let mut truth_rows: Vec<(u32, TruthPoint)> = Vec::new();
    let mut reports: Vec<(u32, u32, Measurement, Origin)> = Vec::new();
    let csv_err = |cause| RecordingError::Csv {
        file: name.clone(),
        cause,
    };
    let headers = reader.headers().map_err(csv_err)?.clone();
    let columns = Columns::of(&headers).map_err(|why| RecordingError::Header {
        file: name.clone(),
        why,
    })?;
    let mut record = csv::StringRecord::new();
    // Each scan's time (on own clocks, per sensor: key None is the truth's
    // or, on one clock, every row's), and whether rows have times at all.
    let mut times: BTreeMap<Option<u32>, Vec<Option<f64>>> = BTreeMap::new();
    let mut timed: Option<bool> = None;
    while reader.read_record(&mut record).map_err(csv_err)? {
        let line = record.position().map_or(0, |p| p.line());
        let bad = |problem| RecordingError::Row {
            file: name.clone(),
            line,
            problem,
        };
        let row = columns.row(&record).map_err(bad)?;
        let (scan, time) = (row.scan, row.time);
        let parsed = parse_row(row, models).map_err(bad)?;
        if *timed.get_or_insert(time.is_some()) != time.is_some() {
            return Err(bad(RowProblem::TimeMissing));
        }
        if own_clocks && time.is_none() {
            return Err(bad(RowProblem::TimeRequired));
        }
        if let Some(t) = time {
            let key = match &parsed {
                Parsed::Report(_, sensor, _, _) if own_clocks => Some(*sensor),
                _ => None,
            };
            let times = times.entry(key).or_default();
            let k = scan as usize;
            if times.len() <= k {
                times.resize(k + 1, None);
            }
            match times[k] {
                Some(first) if first != t => return Err(bad(RowProblem::TimeDiffers { scan, first, found: t })),
                _ => times[k] = Some(t),
            }
        }
        match parsed {
            Parsed::Truth(scan, point) => truth_rows.push((scan, point)),
            Parsed::Report(scan, sensor, z, origin) => reports.push((scan, sensor, z, origin)),
        }
    }
    if reports.is_empty() {
        return Err(RecordingError::Empty { file: name });
    }
    let first = reports
        .iter()
        .map(|r| r.0)
        .chain(truth_rows.iter().map(|t| t.0))
        .min()
        .unwrap_or(0);
    let mut data = assemble(truth_rows, reports, own_clocks);
    data.first_scan = first;
    if own_clocks {
        let clocks = data
            .sensors
            .iter()
            .map(|(id, scans)| {
                let known = times.get(&Some(*id)).map_or(&[][..], Vec::as_slice);
                scan_times(known, scans.len(), &format!("{name} (sensor {id})"))
            })
            .collect::<Result<_, _>>()?;
        data.clocks = Some(clocks);
    } else if timed == Some(true) {
        let known = times.get(&None).map_or(&[][..], Vec::as_slice);
        data.times = Some(scan_times(known, data.scans, &name)?);
    }
    Ok(data)
}

/// A recording read for a standalone evaluation (`track`): from its first
/// scan with a row on, renumbered from 0, and the note that says so (None
/// when it starts at scan 0). A recording whose scans start at 1000 would
/// otherwise be tracked, and scored, with 1000 empty scans before it.
/// Within a network the numbering stays: scan k must be scan k of every
/// sensor.
pub fn from_first_scan(data: RunData, file: &Path) -> (RunData, Option<String>) {
    let first = data.first_scan;
    if first == 0 {
        return (data, None);
    }
    let note = format!(
        "note: {} starts at scan {first}: read from there, as scan 0 (scans {first}… are 0…)",
        file.display()
    );
    let skip = first as usize;
    let data = RunData {
        scans: data.scans - skip,
        truth: data.truth.map(|t| Truth {
            scans: t.scans.into_iter().skip(skip).collect(),
        }),
        sensors: data
            .sensors
            .into_iter()
            .map(|(id, r)| (id, r.into_iter().skip(skip).collect()))
            .collect(),
        times: data.times.map(|t| t.into_iter().skip(skip).collect()),
        first_scan: 0,
        clocks: None,
    };
    (data, Some(note))
}

/// Every scan's time from the scans that have rows. A scan with no row at
/// all (no report from any sensor) gets its time by linear interpolation
/// between the nearest scans with times, or extrapolation past the ends.
fn scan_times(times: &[Option<f64>], scans: usize, file: &str) -> Result<Vec<f64>, RecordingError> {
    let known: Vec<(usize, f64)> = times
        .iter()
        .enumerate()
        .filter_map(|(k, t)| t.map(|t| (k, t)))
        .collect();
    for w in known.windows(2) {
        if w[1].1 <= w[0].1 {
            return Err(RecordingError::TimeOrder {
                file: file.to_string(),
                earlier: w[0].0,
                earlier_time: w[0].1,
                later: w[1].0,
                later_time: w[1].1,
            });
        }
    }
    Ok((0..scans)
        .map(|k| {
            if let Some(Some(t)) = times.get(k) {
                return *t;
            }
            // The nearest known scans on each side (or the two nearest on one).
            let after = known.iter().position(|&(j, _)| j > k).unwrap_or(known.len());
            let (a, b) = match (after.checked_sub(1), known.get(after)) {
                (Some(i), Some(_)) => (known[i], known[after]),
                (Some(i), None) if i > 0 => (known[i - 1], known[i]),
                (None, Some(_)) if known.len() > 1 => (known[0], known[1]),
                _ => return known[0].1,
            };
            a.1 + (b.1 - a.1) * (k as f64 - a.0 as f64) / (b.0 - a.0) as f64
        })
        .collect())
}

/// The run of the checked rows: a scan per number up to the largest (on
/// own clocks, per sensor up to its own largest, and the truth's up to its).
fn assemble(
    truth_rows: Vec<(u32, TruthPoint)>,
    reports: Vec<(u32, u32, Measurement, Origin)>,
    own_clocks: bool,
) -> RunData {
    let count = |scans: &mut dyn Iterator<Item = u32>| scans.max().map_or(0, |k| k as usize + 1);
    let scans = if own_clocks {
        count(&mut truth_rows.iter().map(|t| t.0))
    } else {
        count(&mut reports.iter().map(|r| r.0).chain(truth_rows.iter().map(|t| t.0)))
    };
    let mut ids: Vec<u32> = reports.iter().map(|r| r.1).collect();
    ids.sort_unstable();
    ids.dedup();
    let mut sensors: Vec<(u32, Vec<ScanReports>)> = ids
        .iter()
        .map(|&id| {
            let own = count(&mut reports.iter().filter(|r| r.1 == id).map(|r| r.0));
            (id, vec![ScanReports::default(); if own_clocks { own } else { scans }])
        })
        .collect();
    for (scan, sensor, z, origin) in reports {
        let s = &mut sensors
            .iter_mut()
            .find(|(id, _)| *id == sensor)
            .expect("collected above")
            .1[scan as usize];
        s.measurements.push(z);
        s.origins.push(origin);
    }
    let truth = (!truth_rows.is_empty()).then(|| {
        let mut t = Truth {
            scans: vec![Vec::new(); scans],
        };
        for (scan, p) in truth_rows {
            t.scans[scan as usize].push(p);
        }
        t
    });
    RunData {
        scans,
        truth,
        sensors,
        times: None,
        first_scan: 0,
        clocks: None,
    }
}
