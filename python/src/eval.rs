//! `simulate` and `track`, the evaluation of `labelfuse simulate` and
//! `labelfuse track`, and `read_consensus`. They return what the command
//! writes (summary.json, tracks.csv, estimates.jsonl) as text, for the
//! Python side to turn into dicts and DataFrames; with `out`, the same
//! files are written there too.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use labelfuse::eval::{self, DEFAULT_METHODS, Evaluation, Method, Scenario};
use labelfuse::io::report::{self, DataSource, Summary};
use labelfuse::io::{consensus_log, recording};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray2};
use pyo3::exceptions::{PyFileNotFoundError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{chain, value_error};
use crate::scenario::scenario_of;

fn methods_of(methods: Option<&Bound<'_, PyAny>>) -> PyResult<Vec<Method>> {
    let text = match methods {
        None => DEFAULT_METHODS.to_string(),
        Some(m) => match m.extract::<String>() {
            Ok(s) => s,
            Err(_) => m.extract::<Vec<String>>()?.join(","),
        },
    };
    Method::parse_list(&text).map_err(|e| PyValueError::new_err(format!("methods: {e}")))
}

/// The scenario with `seed` and `lag` laid over it.
fn scenario_with(config: &Bound<'_, PyAny>, seed: Option<u64>, lag: Option<usize>) -> PyResult<Scenario> {
    let (scenario, _) = scenario_of(config)?;
    let mut scenario = Arc::unwrap_or_clone(scenario);
    if let Some(s) = seed {
        scenario.seed = s;
    }
    if let Some(l) = lag {
        scenario.set_lag(l).map_err(|e| PyValueError::new_err(e.to_string()))?;
    }
    Ok(scenario)
}

/// What the Python side turns into the result: the texts of summary.json,
/// tracks.csv and estimates.jsonl.
fn outputs<'py>(
    py: Python<'py>,
    scenario: &Scenario,
    data: DataSource,
    evaluation: &Evaluation,
    wall_s: f64,
    out: Option<PathBuf>,
) -> PyResult<Bound<'py, PyDict>> {
    let summary = Summary::new(scenario, data, wall_s, evaluation);
    if let Some(dir) = out {
        report::write_all(&dir, &summary, evaluation, scenario).map_err(|e| value_error(&e))?;
    }
    let json = serde_json::to_string(&summary).map_err(|e| value_error(&e))?;
    let period = scenario.motion.period;
    let mut tracks = Vec::new();
    report::write_tracks_csv(&mut tracks, evaluation, period).map_err(|e| value_error(&e))?;
    let mut estimates = Vec::new();
    report::write_estimates_to(&mut estimates, evaluation, period).map_err(|e| value_error(&e))?;
    let d = PyDict::new(py);
    d.set_item("summary", json)?;
    d.set_item("tracks_csv", String::from_utf8_lossy(&tracks).into_owned())?;
    d.set_item("estimates_jsonl", String::from_utf8_lossy(&estimates).into_owned())?;
    Ok(d)
}

/// The Monte Carlo evaluation of `labelfuse simulate`.
#[pyfunction]
#[pyo3(signature = (config, methods = None, runs = None, seed = None, lag = None, out = None))]
pub fn _simulate<'py>(
    py: Python<'py>,
    config: &Bound<'py, PyAny>,
    methods: Option<&Bound<'py, PyAny>>,
    runs: Option<usize>,
    seed: Option<u64>,
    lag: Option<usize>,
    out: Option<PathBuf>,
) -> PyResult<Bound<'py, PyDict>> {
    let scenario = scenario_with(config, seed, lag)?;
    let methods = methods_of(methods)?;
    let runs = runs.unwrap_or(scenario.runs);
    if runs == 0 {
        return Err(PyValueError::new_err("runs must be at least 1"));
    }
    let start = Instant::now();
    let evaluation = py
        .detach(|| eval::evaluate(&scenario, runs, &methods, &|| ()))
        .map_err(|e| value_error(&e))?;
    let wall_s = start.elapsed().as_secs_f64();
    let data = DataSource::Simulated { seed: scenario.seed };
    outputs(py, &scenario, data, &evaluation, wall_s, out)
}

/// The methods of `labelfuse track` on a recording (docs/formats.md).
#[pyfunction]
#[pyo3(signature = (recording, config, methods = None, lag = None, out = None))]
pub fn _track<'py>(
    py: Python<'py>,
    recording: PathBuf,
    config: &Bound<'py, PyAny>,
    methods: Option<&Bound<'py, PyAny>>,
    lag: Option<usize>,
    out: Option<PathBuf>,
) -> PyResult<Bound<'py, PyDict>> {
    let scenario = scenario_with(config, None, lag)?;
    let methods = methods_of(methods)?;
    let data = read_recording(&recording, &scenario)?;
    let start = Instant::now();
    let evaluation = py
        .detach(|| eval::evaluate_recorded(&scenario, data, &methods))
        .map_err(|e| PyValueError::new_err(format!("{}: {}", recording.display(), chain(&e))))?;
    let wall_s = start.elapsed().as_secs_f64();
    let name = recording.display().to_string();
    let data = DataSource::Recorded { measurements: &name };
    outputs(py, &scenario, data, &evaluation, wall_s, out)
}

/// A recording read as `track` reads it.
fn read_recording(path: &Path, scenario: &Scenario) -> PyResult<labelfuse::types::RunData> {
    let file = std::fs::File::open(path)
        .map_err(|e| PyFileNotFoundError::new_err(format!("{}: cannot open: {e}", path.display())))?;
    let input = std::io::BufReader::new(file);
    recording::read_run_for_scenario(input, path, scenario)
        .map(|(data, _)| data)
        .map_err(|e| value_error(&e))
}

/// A consensus file's lines (`consensus.jsonl` of a fusion node) as JSON
/// text, one per line, checked by the library's reader.
#[pyfunction]
pub fn _read_consensus(path: PathBuf) -> PyResult<Vec<String>> {
    if !path.exists() {
        return Err(PyFileNotFoundError::new_err(format!(
            "{}: no such file",
            path.display()
        )));
    }
    let lines = consensus_log::read(&path).map_err(|e| value_error(&e))?;
    lines
        .iter()
        .map(|l| serde_json::to_string(l).map_err(|e| value_error(&e)))
        .collect()
}

/// Run `run` of the scenario simulated and written as a recording to
/// `out`, as `labelfuse export` writes it (the same numbers for the same
/// seed).
#[pyfunction]
#[pyo3(signature = (config, out, run = 0, seed = None))]
pub fn export(config: &Bound<'_, PyAny>, out: PathBuf, run: u64, seed: Option<u64>) -> PyResult<()> {
    let scenario = scenario_with(config, seed, None)?;
    let file = std::fs::File::create(&out)
        .map_err(|e| PyFileNotFoundError::new_err(format!("{}: cannot create: {e}", out.display())))?;
    recording::write_simulated_run(
        &scenario,
        run,
        std::io::BufWriter::new(file),
        &out.display().to_string(),
    )
    .map_err(|e| value_error(&e))
}

/// One sensor's scans of a recording as `track` reads them: `(time, z)`
/// per scan, `z` of shape (n, 2) as the sensor measures (positions, or
/// range and bearing), an empty scan (0, 2).
#[pyfunction]
#[pyo3(signature = (recording, config, sensor = 1))]
pub fn read_scans<'py>(
    py: Python<'py>,
    recording: PathBuf,
    config: &Bound<'py, PyAny>,
    sensor: u32,
) -> PyResult<Vec<(f64, Bound<'py, PyArray2<f64>>)>> {
    let (scenario, _) = scenario_of(config)?;
    let data = read_recording(&recording, &scenario)?;
    let Some(reports) = data.reports(sensor) else {
        let ids: Vec<u32> = data.sensors.iter().map(|(id, _)| *id).collect();
        return Err(PyValueError::new_err(format!(
            "{}: no report of sensor {sensor} (its sensors: {ids:?})",
            recording.display()
        )));
    };
    let period = scenario.motion.period;
    Ok(reports
        .iter()
        .enumerate()
        .map(|(k, scan)| {
            let z = &scan.measurements;
            let flat: Vec<f64> = z.iter().flat_map(|m| [m.x, m.y]).collect();
            let array = Array2::from_shape_vec((z.len(), 2), flat).unwrap_or_default();
            (data.sensor_time(sensor, k, period), array.into_pyarray(py))
        })
        .collect())
}
