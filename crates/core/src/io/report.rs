//! Writing an evaluation's outputs (docs/formats.md): `summary.json`,
//! `ospa.csv`, `cardinality.csv`, `estimates.jsonl`, `tracks.csv` and (with
//! the `plots` feature) `ospa.svg`, `cardinality.svg`, `tracks.svg` and
//! `report.html`.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::eval::{Evaluation, Scenario};
use crate::types::Estimate;

use super::outputs::OutputPlan;
pub use super::summary::{DataSource, OspaParams, Summary};

/// Why an output could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("{file}: cannot write")]
    Write {
        file: PathBuf,
        #[source]
        cause: Box<dyn std::error::Error + Send + Sync>,
    },
}

fn write_err(file: &Path, e: impl Into<Box<dyn std::error::Error + Send + Sync>>) -> ReportError {
    ReportError::Write {
        file: file.to_path_buf(),
        cause: e.into(),
    }
}

/// One line of `estimates.jsonl`.
#[derive(Serialize)]
struct EstimateLine<'a> {
    method: &'a str,
    /// The sensor of a `sensor` line (a sensor's own local estimates).
    #[serde(skip_serializing_if = "Option::is_none")]
    sensor: Option<u32>,
    /// The node that sent it (`labelfuse listen`): `sensor/2`, `fusion/center`.
    #[serde(skip_serializing_if = "Option::is_none")]
    sender: Option<&'a str>,
    scan: usize,
    /// The scan's time (s).
    time: f64,
    tracks: Vec<TrackLine>,
    #[serde(skip_serializing_if = "Option::is_none")]
    contributors: Option<&'a [String]>,
}

/// One estimate: a labeled track with its existence `r`, or an unlabeled
/// PHD component with its `weight`.
#[derive(Serialize)]
struct TrackLine {
    #[serde(skip_serializing_if = "Option::is_none")]
    label: Option<[u32; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    r: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    weight: Option<f64>,
    x: [f64; 4],
    /// The state covariance, row by row.
    cov: [[f64; 4]; 4],
}

impl From<&Estimate> for TrackLine {
    fn from(e: &Estimate) -> Self {
        let labeled = e.label.is_some();
        Self {
            label: e.label.map(|l| [l.birth_scan, l.index]),
            r: labeled.then_some(e.existence),
            weight: (!labeled).then_some(e.existence),
            x: [e.state[0], e.state[1], e.state[2], e.state[3]],
            cov: std::array::from_fn(|i| std::array::from_fn(|j| e.covariance[(i, j)])),
        }
    }
}

/// Writes the line of a message heard on a network (`labelfuse listen`):
/// a sensor's posterior (method `sensor`, with its id) or a fusion node's
/// consensus (method `gci-lsm`, with its contributors), naming its sender.
pub fn write_heard_line(
    out: &mut impl Write,
    sender: &str,
    sensor: Option<u32>,
    scan: usize,
    time: f64,
    estimates: &[Estimate],
    contributors: &[String],
) -> std::io::Result<()> {
    let line = EstimateLine {
        method: if sensor.is_some() { "sensor" } else { "gci-lsm" },
        sensor,
        sender: Some(sender),
        scan,
        time,
        tracks: estimates.iter().map(TrackLine::from).collect(),
        contributors: sensor.is_none().then_some(contributors),
    };
    write_line(out, &line)
}

fn write_line(out: &mut impl Write, line: &EstimateLine) -> std::io::Result<()> {
    serde_json::to_writer(&mut *out, line)?;
    out.write_all(b"\n")
}

/// Writes one `estimates.jsonl` line per scan,
/// `{"method","scan","time","tracks":[..]}`: a method's estimates, or with
/// `sensor` a sensor's own local ones (method `sensor`, with its id).
pub fn write_estimate_lines(
    out: &mut impl Write,
    method: &str,
    sensor: Option<u32>,
    scans: &[Vec<Estimate>],
    time: impl Fn(usize) -> f64,
) -> std::io::Result<()> {
    write_kept_lines(out, method, sensor, scans, time, |_| true)
}

/// [`write_estimate_lines`] of the scans `keep` keeps.
fn write_kept_lines(
    out: &mut impl Write,
    method: &str,
    sensor: Option<u32>,
    scans: &[Vec<Estimate>],
    time: impl Fn(usize) -> f64,
    keep: impl Fn(usize) -> bool,
) -> std::io::Result<()> {
    for (scan, est) in scans.iter().enumerate().filter(|(k, _)| keep(*k)) {
        let line = EstimateLine {
            method,
            sensor,
            sender: None,
            scan,
            time: time(scan),
            tracks: est.iter().map(TrackLine::from).collect(),
            contributors: None,
        };
        write_line(out, &line)?;
    }
    Ok(())
}

/// The columns of `tracks.csv`.
pub const TRACKS_HEADER: [&str; 15] = [
    "method", "sensor", "run", "scan", "time", "label", "r", "weight", "x", "y", "vx", "vy", "pxx", "pxy", "pyy",
];

/// Writes `tracks.csv`: one row per estimate of run 0, every method's and
/// (method `sensor`, with the sensor's id) every sensor's local LMB
/// estimates, or of a large run the part [`OutputPlan`] keeps. Labels are
/// `k:i`; a PHD row has an empty label and `r` and its component weight in
/// `weight`.
pub fn write_tracks_csv(out: impl Write, eval: &Evaluation, period: f64) -> Result<(), csv::Error> {
    let eval = &*OutputPlan::of(eval).thin(eval);
    let mut w = csv::Writer::from_writer(out);
    w.write_record(TRACKS_HEADER)?;
    let data = &eval.first_data;
    let output = &eval.first_output;
    let methods = output.methods.iter().map(|(m, e)| (m.name(), Some(*m), None, e));
    let sensors = output
        .sensors
        .iter()
        .map(|(id, e)| ("sensor".into(), None, Some(*id), e));
    let num = |v: f64| format!("{v}");
    for (method, of, sensor, scans) in methods.chain(sensors) {
        for (k, estimates) in scans.iter().enumerate() {
            let time = match (of, sensor) {
                (Some(m), _) => output.time(m, k, data, period),
                (None, Some(id)) => data.sensor_time(id, k, period),
                (None, None) => data.time(k, period),
            };
            for e in estimates {
                let (label, r, weight) = match e.label {
                    Some(l) => (format!("{}:{}", l.birth_scan, l.index), num(e.existence), String::new()),
                    None => (String::new(), String::new(), num(e.existence)),
                };
                let p = &e.covariance;
                w.write_record([
                    method.to_string(),
                    sensor.map_or(String::new(), |s| s.to_string()),
                    "0".to_string(),
                    k.to_string(),
                    num(time),
                    label,
                    r,
                    weight,
                    num(e.state[0]),
                    num(e.state[1]),
                    num(e.state[2]),
                    num(e.state[3]),
                    num(p[(0, 0)]),
                    num(p[(0, 1)]),
                    num(p[(1, 1)]),
                ])?;
            }
        }
    }
    w.flush()?;
    Ok(())
}

/// Writes every output of an evaluation into `dir` (created if needed).
pub fn write_all(dir: &Path, summary: &Summary, eval: &Evaluation, scenario: &Scenario) -> Result<(), ReportError> {
    std::fs::create_dir_all(dir).map_err(|e| write_err(dir, e))?;
    let path = dir.join("summary.json");
    let text = serde_json::to_string_pretty(summary).map_err(|e| write_err(&path, e))?;
    std::fs::write(&path, text + "\n").map_err(|e| write_err(&path, e))?;

    let owned: Vec<_> = eval.methods.keys().map(|m| m.name()).collect();
    let names: Vec<&str> = owned.iter().map(|n| n.as_ref()).collect();
    let ospa: Vec<&[f64]> = eval.methods.values().map(|s| s.ospa.as_slice()).collect();
    let card: Vec<&[f64]> = eval.methods.values().map(|s| s.cardinality.as_slice()).collect();
    #[cfg(feature = "plots")]
    let (times, per) = figure_times(eval, scenario);
    if eval.truth_cardinality.is_some() {
        write_table(&dir.join("ospa.csv"), &names, &ospa, None)?;
        #[cfg(feature = "plots")]
        {
            let path = dir.join("ospa.svg");
            let band: Vec<(&[f64], &[f64])> = eval
                .methods
                .values()
                .map(|s| match eval.runs {
                    1 => (&[][..], &[][..]),
                    _ => (s.ospa_q10.as_slice(), s.ospa_q90.as_slice()),
                })
                .collect();
            let m = &scenario.metrics;
            let title = format!(
                "OSPA {per} (p = {}, c = {} m), mean over {} run(s)",
                m.ospa_order, m.ospa_cutoff, eval.runs
            );
            super::plots::ospa_plot(&path, &title, &names, &ospa, &band, m.ospa_cutoff, times.as_ref())
                .map_err(|e| write_err(&path, e))?;
        }
    }
    let truth: Option<Vec<f64>> = eval
        .truth_cardinality
        .as_ref()
        .map(|t| t.iter().map(|&n| n as f64).collect());
    write_table(&dir.join("cardinality.csv"), &names, &card, truth.as_deref())?;
    #[cfg(feature = "plots")]
    {
        let path = dir.join("cardinality.svg");
        let title = format!("Cardinality {per}, mean over {} run(s)", eval.runs);
        super::plots::cardinality_plot(&path, &title, &names, &card, truth.as_deref(), times.as_ref())
            .map_err(|e| write_err(&path, e))?;
        let path = dir.join("tracks.svg");
        let sensors: Vec<super::plots::SensorMark> = scenario
            .sensors
            .iter()
            .filter_map(|s| Some((s.id, s.position?, s.model.field_of_view)))
            .collect();
        // A large run's figure of what the outputs hold (OutputPlan).
        let plan = OutputPlan::of(eval);
        super::plots::track_plot(&path, &plan.thin(eval), &sensors, plan.describe().is_some())
            .map_err(|e| write_err(&path, e))?;
        let path = dir.join("report.html");
        let page = super::html::report_page(dir, summary, eval).map_err(|e| write_err(&path, e))?;
        std::fs::write(&path, page).map_err(|e| write_err(&path, e))?;
    }
    write_estimates(dir, eval, scenario.motion.period)?;
    let path = dir.join("tracks.csv");
    let file = File::create(&path).map_err(|e| write_err(&path, e))?;
    write_tracks_csv(BufWriter::new(file), eval, scenario.motion.period).map_err(|e| write_err(&path, e))
}

/// The figures' x axis: on own clocks in seconds, each method's rows at
/// run 0's times of them (None: scan numbers), and how titles say it.
#[cfg(feature = "plots")]
fn figure_times(eval: &Evaluation, scenario: &Scenario) -> (Option<super::plots::Times>, &'static str) {
    if scenario.synchronous() {
        return (None, "per scan");
    }
    let times = super::plots::Times {
        columns: eval
            .methods
            .keys()
            .map(|m| eval.first_output.times.get(m).cloned().unwrap_or_default())
            .collect(),
        truth: (0..eval.scans).map(|k| k as f64 * scenario.motion.period).collect(),
        end: scenario.horizon(),
    };
    (Some(times), "at each method's times")
}

/// `estimates.jsonl`: run 0's estimates of every method and sensor.
fn write_estimates(dir: &Path, eval: &Evaluation, period: f64) -> Result<(), ReportError> {
    let path = dir.join("estimates.jsonl");
    let mut out = BufWriter::new(File::create(&path).map_err(|e| write_err(&path, e))?);
    write_estimates_to(&mut out, eval, period)
        .and_then(|()| out.flush())
        .map_err(|e| write_err(&path, e))
}

/// Writes `estimates.jsonl`'s lines: run 0's estimates of every method,
/// then every sensor's local ones; of a large run, the part [`OutputPlan`]
/// keeps (a scan left out has no line).
pub fn write_estimates_to(out: &mut impl Write, eval: &Evaluation, period: f64) -> std::io::Result<()> {
    let plan = OutputPlan::of(eval);
    let (data, output) = (&eval.first_data, &eval.first_output);
    for (&m, scans) in &output.methods {
        write_kept_lines(
            out,
            &m.name(),
            None,
            scans,
            |k| output.time(m, k, data, period),
            |k| plan.keeps(k),
        )?;
    }
    for (&sensor, scans) in output.sensors.iter().filter(|_| plan.sensors) {
        write_estimate_lines(out, "sensor", Some(sensor), scans, |k| {
            data.sensor_time(sensor, k, period)
        })?;
    }
    Ok(())
}

/// One row per scan, one column per method (and `truth` when given).
fn write_table(path: &Path, names: &[&str], columns: &[&[f64]], truth: Option<&[f64]>) -> Result<(), ReportError> {
    let mut w = csv::Writer::from_path(path).map_err(|e| write_err(path, e))?;
    let mut header = vec!["scan".to_string()];
    if truth.is_some() {
        header.push("truth".into());
    }
    header.extend(names.iter().map(|s| s.to_string()));
    w.write_record(&header).map_err(|e| write_err(path, e))?;
    let scans = columns.iter().map(|c| c.len()).max().unwrap_or(0);
    for k in 0..scans {
        let mut row = vec![k.to_string()];
        if let Some(t) = truth {
            row.push(t.get(k).map_or(String::new(), |v| v.to_string()));
        }
        row.extend(
            columns
                .iter()
                .map(|c| c.get(k).map_or(String::new(), |v| format!("{v:.6}"))),
        );
        w.write_record(&row).map_err(|e| write_err(path, e))?;
    }
    w.flush().map_err(|e| write_err(path, e))
}
