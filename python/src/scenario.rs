//! `Scenario`: a scenario file (or its text) with settings laid over it as
//! keyword arguments, built by the library's one TOML parser.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use labelfuse::eval::Scenario;
use labelfuse::io::config::{self, ConfigError};
use pyo3::exceptions::{PyFileNotFoundError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{chain, merge, to_toml};

/// A scenario: models, filter and fusion parameters, targets and seed.
#[pyclass(module = "labelfuse._native", name = "Scenario", frozen)]
pub struct PyScenario {
    pub inner: Arc<Scenario>,
    /// The file it was read from ("<text>" for a text).
    pub file: PathBuf,
}

/// Where the TOML comes from: a file, or the text itself.
fn source_text(source: &Bound<'_, PyAny>) -> PyResult<(String, PathBuf)> {
    if let Ok(path) = source.extract::<PathBuf>() {
        let text = source.extract::<String>().ok();
        // A string with a newline or an `=` is a file's text, not its name.
        if let Some(text) = text.filter(|t| t.contains('\n') || t.contains('=')) {
            return Ok((text, PathBuf::from("<text>")));
        }
        if !path.exists() {
            return Err(PyFileNotFoundError::new_err(format!(
                "{}: no such file (pass a scenario file's path, or its TOML text)",
                path.display()
            )));
        }
        let text = config::read_file(&path).map_err(|e| PyValueError::new_err(chain(&e)))?;
        return Ok((text, path));
    }
    Err(PyTypeError::new_err("source must be a path or a TOML text"))
}

fn config_error(e: &ConfigError) -> PyErr {
    PyValueError::new_err(chain(e))
}

/// The scenario of `text` with `overrides` laid over its top-level keys.
pub fn build(text: &str, file: &Path, overrides: Option<&Bound<'_, PyDict>>) -> PyResult<Scenario> {
    let Some(overrides) = overrides.filter(|o| !o.is_empty()) else {
        return config::parse_scenario(text, file).map_err(|e| config_error(&e));
    };
    let mut table: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| PyValueError::new_err(format!("{}: {}", file.display(), e.message())))?;
    let mut over = toml::Table::new();
    for (k, v) in overrides.iter() {
        let k: String = k.extract()?;
        let value = to_toml(&k, &v)?;
        over.insert(k, value);
    }
    merge(&mut table, over);
    let text = toml::to_string(&table).map_err(|e| PyValueError::new_err(e.to_string()))?;
    config::parse_scenario(&text, file).map_err(|e| {
        // The lines the library names are those of the merged text, not
        // the file's: say the key alone.
        let keys: Vec<String> = overrides.keys().iter().map(|k| k.to_string()).collect();
        let problems: Vec<String> = e
            .problems()
            .iter()
            .map(|p| {
                let message = p.message.rfind(" (line ").map_or(&p.message[..], |i| &p.message[..i]);
                format!("  {}: {message}", p.path)
            })
            .collect();
        PyValueError::new_err(format!(
            "{} with {}: {} problem(s):\n{}",
            file.display(),
            keys.join(", "),
            problems.len(),
            problems.join("\n")
        ))
    })
}

#[pymethods]
impl PyScenario {
    /// A scenario from a file's path or its TOML text; every keyword
    /// argument replaces (a dict: is laid over) the top-level key of that
    /// name, e.g. `sensor={"noise_std": 2.0}`, `motion={...}`,
    /// `birth={...}`, `scans=30`, `seed=1`. Errors name the key.
    #[staticmethod]
    #[pyo3(signature = (source, **overrides))]
    fn from_toml(source: &Bound<'_, PyAny>, overrides: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let (text, file) = source_text(source)?;
        let scenario = build(&text, &file, overrides)?;
        Ok(Self {
            inner: Arc::new(scenario),
            file,
        })
    }

    #[getter]
    fn name(&self) -> &str {
        &self.inner.name
    }

    /// Scans per run.
    #[getter]
    fn scans(&self) -> u32 {
        self.inner.scans
    }

    #[getter]
    fn seed(&self) -> u64 {
        self.inner.seed
    }

    /// The default number of Monte Carlo runs.
    #[getter]
    fn runs(&self) -> usize {
        self.inner.runs
    }

    /// Δ, the motion model's period (s).
    #[getter]
    fn period(&self) -> f64 {
        self.inner.motion.period
    }

    /// The sensors' ids, in the file's order.
    #[getter]
    fn sensors(&self) -> Vec<u32> {
        self.inner.sensors.iter().map(|s| s.id).collect()
    }

    /// What sensor `id` measures: "position" or "range_bearing".
    fn measurement(&self, id: u32) -> PyResult<&'static str> {
        match self.inner.measurement_kind(id) {
            Some(labelfuse::models::MeasurementKind::Position) => Ok("position"),
            Some(labelfuse::models::MeasurementKind::RangeBearing) => Ok("range_bearing"),
            None => Err(PyValueError::new_err(format!(
                "the scenario has no sensor {id} (its sensors: {:?})",
                self.sensors()
            ))),
        }
    }

    /// Sensor `id`'s model as a dict: `kind` ("position" or
    /// "range_bearing"), `noise_cov` (R, 2×2, in the order of z),
    /// `detection_probability`, `clutter_rate` (per scan), `position` (its
    /// origin, m), `field_of_view` (None, or `max_range`, `min_range`,
    /// `orientation`, `half_angle`), `region` (`x`, `y`: [min, max]).
    fn sensor_model<'py>(&self, py: Python<'py>, id: u32) -> PyResult<Bound<'py, PyDict>> {
        let kind = self.measurement(id)?;
        let Some(s) = self.inner.sensor(id) else {
            return Err(PyValueError::new_err(format!("the scenario has no sensor {id}")));
        };
        let m = &s.model;
        let d = PyDict::new(py);
        d.set_item("kind", kind)?;
        let r: Vec<[f64; 2]> = (0..2).map(|i| [m.r[(i, 0)], m.r[(i, 1)]]).collect();
        d.set_item("noise_cov", r)?;
        d.set_item("detection_probability", m.detection_probability)?;
        d.set_item("clutter_rate", m.clutter_rate)?;
        d.set_item("position", m.origin)?;
        match m.field_of_view {
            None => d.set_item("field_of_view", py.None())?,
            Some(f) => {
                let fov = PyDict::new(py);
                fov.set_item("min_range", f.min_range)?;
                fov.set_item("max_range", f.max_range)?;
                fov.set_item("orientation", f.orientation)?;
                fov.set_item("half_angle", f.half_angle)?;
                d.set_item("field_of_view", fov)?;
            }
        }
        let region = PyDict::new(py);
        region.set_item("x", m.region.x)?;
        region.set_item("y", m.region.y)?;
        d.set_item("region", region)?;
        Ok(d)
    }

    /// The motion model as a dict: `period` (Δ, s), `acceleration_std`
    /// (σv, m/s²), `survival_probability` (per Δ), `f` and `q` (4×4 over
    /// Δ, state order px, py, vx, vy).
    #[getter]
    fn motion<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let m = &self.inner.motion;
        let matrix = |a: &nalgebra::Matrix4<f64>| -> Vec<[f64; 4]> {
            (0..4).map(|i| std::array::from_fn(|j| a[(i, j)])).collect()
        };
        let d = PyDict::new(py);
        d.set_item("period", m.period)?;
        d.set_item("acceleration_std", m.sigma_v)?;
        d.set_item("survival_probability", m.survival_probability)?;
        d.set_item("f", matrix(&m.f))?;
        d.set_item("q", matrix(&m.q))?;
        Ok(d)
    }

    /// Whether every sensor scans on the reference clock (scan k at k·Δ).
    #[getter]
    fn synchronous(&self) -> bool {
        self.inner.synchronous()
    }

    fn __repr__(&self) -> String {
        format!(
            "Scenario(name={:?}, scans={}, sensors={:?}, seed={}, file={:?})",
            self.inner.name,
            self.inner.scans,
            self.sensors(),
            self.inner.seed,
            self.file.display().to_string()
        )
    }
}

/// A scenario given as a `Scenario`, a path or a TOML text.
pub fn scenario_of(obj: &Bound<'_, PyAny>) -> PyResult<(Arc<Scenario>, PathBuf)> {
    if let Ok(s) = obj.cast::<PyScenario>() {
        let s = s.get();
        return Ok((s.inner.clone(), s.file.clone()));
    }
    let (text, file) = source_text(obj)?;
    Ok((Arc::new(build(&text, &file, None)?), file))
}
