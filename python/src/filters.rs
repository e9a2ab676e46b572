//! `LmbFilter` and `PhdFilter`: one sensor's filter of a scenario, stepped
//! scan by scan with a numpy array of that scan's reports.

use std::sync::Arc;

use labelfuse::eval::Scenario;
use labelfuse::filter::{Filter, LmbFilter, PhdFilter};
use labelfuse::types::Source;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::convert::{chain, measurements, time};
use crate::scenario::scenario_of;
use crate::tracks::{Origin, Tracks};

fn no_sensor(scenario: &Scenario, id: u32) -> PyErr {
    let ids: Vec<u32> = scenario.sensors.iter().map(|s| s.id).collect();
    PyValueError::new_err(format!(
        "the scenario {:?} has no sensor {id} (its sensors: {ids:?})",
        scenario.name
    ))
}

/// What both filters keep beside the library's filter.
struct Stepping {
    scenario: Arc<Scenario>,
    sensor: u32,
    /// The next scan's number.
    scan: u32,
    /// The last step's time.
    time: Option<f64>,
}

impl Stepping {
    fn new(scenario: &Bound<'_, PyAny>, sensor: u32) -> PyResult<Self> {
        let (scenario, _) = scenario_of(scenario)?;
        if scenario.sensor(sensor).is_none() {
            return Err(no_sensor(&scenario, sensor));
        }
        Ok(Self {
            scenario,
            sensor,
            scan: 0,
            time: None,
        })
    }

    /// Sensor `sensor`'s filter as `make` builds it, and its stepping.
    fn filter<F>(
        scenario: &Bound<'_, PyAny>,
        sensor: u32,
        make: fn(&Scenario, u32) -> Option<F>,
    ) -> PyResult<(F, Self)> {
        let at = Self::new(scenario, sensor)?;
        let filter = make(&at.scenario, sensor).ok_or_else(|| no_sensor(&at.scenario, sensor))?;
        Ok((filter, at))
    }

    /// One step of `filter` at `time` with reports `z`, both checked
    /// first (a refused step steps nothing): its origin and posterior.
    fn step<F: Filter>(
        &mut self,
        filter: &mut F,
        time: f64,
        z: &Bound<'_, PyAny>,
    ) -> PyResult<(Origin, <F::Posterior as ToOwned>::Owned)> {
        let (scan, t) = self.next(time)?;
        let z = measurements(z)?;
        let posterior = filter
            .step(scan, t, &z)
            .map_err(|e| PyValueError::new_err(format!("sensor {}: {}", self.sensor, chain(&e))))?
            .to_owned();
        Ok((self.stepped(t), posterior))
    }

    /// The step's scan number and its checked time.
    fn next(&self, t: f64) -> PyResult<(u32, f64)> {
        let t = time(t)?;
        if let Some(last) = self.time.filter(|&last| t <= last) {
            return Err(PyValueError::new_err(format!(
                "scan {}: time {t} s is not after the previous scan's ({last} s)",
                self.scan
            )));
        }
        Ok((self.scan, t))
    }

    fn stepped(&mut self, t: f64) -> Origin {
        let origin = self.origin(self.scan, t);
        self.scan += 1;
        self.time = Some(t);
        origin
    }

    fn origin(&self, scan: u32, time: f64) -> Origin {
        let source = Source::Sensor(self.sensor);
        Origin {
            source,
            coverage: self.scenario.coverage(source),
            scenario: self.scenario.clone(),
            scan,
            time,
        }
    }

    /// The last step's scan and time (scan 0 at t = 0 before any).
    fn last(&self) -> (u32, f64) {
        (self.scan.saturating_sub(1), self.time.unwrap_or(0.0))
    }
}

/// Sensor `sensor`'s labeled multi-Bernoulli filter, with the scenario's
/// motion, sensor, birth and filter settings.
#[pyclass(module = "labelfuse._native", name = "LmbFilter")]
pub struct PyLmbFilter {
    filter: LmbFilter,
    at: Stepping,
}

#[pymethods]
impl PyLmbFilter {
    #[new]
    #[pyo3(signature = (scenario, sensor = 1))]
    fn new(scenario: &Bound<'_, PyAny>, sensor: u32) -> PyResult<Self> {
        let (filter, at) = Stepping::filter(scenario, sensor, Scenario::lmb_filter)?;
        Ok(Self { filter, at })
    }

    /// One scan at `time` (s, after the last) with its reports `z`, a
    /// float64 array of shape (n, 2): positions (x, y), or (range, bearing)
    /// for a range–bearing sensor. Returns the posterior.
    fn step(&mut self, time: f64, z: &Bound<'_, PyAny>) -> PyResult<Tracks> {
        let (origin, posterior) = self.at.step(&mut self.filter, time, z)?;
        Ok(Tracks::lmb(origin, posterior))
    }

    /// The last posterior.
    fn posterior(&self) -> Tracks {
        let (scan, t) = self.at.last();
        Tracks::lmb(self.at.origin(scan, t), self.filter.posterior().to_vec())
    }

    /// The last posterior predicted to `time` (s), with no births: what
    /// the fusion of an instant takes from a sensor that scanned before it.
    fn posterior_at(&self, time: f64) -> PyResult<Tracks> {
        let t = crate::convert::time(time)?;
        Ok(Tracks::lmb(
            self.at.origin(self.at.last().0, t),
            self.filter.posterior_at(t),
        ))
    }

    /// What the last step reports: tracks with `r` at or above the
    /// scenario's `filter.estimate_threshold` (and the `one_report` rule),
    /// as `simulate` and `track` report the local filter.
    fn estimates(&self) -> Tracks {
        let (scan, t) = self.at.last();
        let estimates = self.at.scenario.report_rule().estimates(self.filter.posterior());
        Tracks::from_estimates(self.at.origin(scan, t), &estimates)
    }

    /// The next step's scan number.
    #[getter]
    fn scan(&self) -> u32 {
        self.at.scan
    }

    #[getter]
    fn sensor(&self) -> u32 {
        self.at.sensor
    }

    fn __repr__(&self) -> String {
        format!("LmbFilter(sensor={}, scans stepped={})", self.at.sensor, self.at.scan)
    }
}

/// Sensor `sensor`'s GM-PHD filter (the local filter of GCI-PHD).
#[pyclass(module = "labelfuse._native", name = "PhdFilter")]
pub struct PyPhdFilter {
    filter: PhdFilter,
    at: Stepping,
}

#[pymethods]
impl PyPhdFilter {
    #[new]
    #[pyo3(signature = (scenario, sensor = 1))]
    fn new(scenario: &Bound<'_, PyAny>, sensor: u32) -> PyResult<Self> {
        let (filter, at) = Stepping::filter(scenario, sensor, Scenario::phd_filter)?;
        Ok(Self { filter, at })
    }

    /// One scan at `time` (s) with its reports `z` (n, 2). Returns the
    /// intensity, a row per component (`r` is its weight).
    fn step(&mut self, time: f64, z: &Bound<'_, PyAny>) -> PyResult<Tracks> {
        let (origin, intensity) = self.at.step(&mut self.filter, time, z)?;
        Ok(Tracks::phd(origin, intensity))
    }

    /// The `round(∫D)` heaviest components of the last intensity.
    fn estimates(&self) -> Tracks {
        let (scan, t) = self.at.last();
        Tracks::from_estimates(self.at.origin(scan, t), &self.filter.estimates())
    }

    #[getter]
    fn scan(&self) -> u32 {
        self.at.scan
    }

    #[getter]
    fn sensor(&self) -> u32 {
        self.at.sensor
    }
}

/// Benchmark support (`examples/bench_step.py`): the mean wall time (s) of
/// one step of sensor `sensor`'s LMB filter over `scans`, `(time, z)` each,
/// run `repeats` times from a fresh filter, all in Rust: what a step costs
/// without Python, to set beside `LmbFilter.step`'s in the same process.
#[pyfunction]
pub fn _rust_step_seconds(
    py: Python<'_>,
    scenario: &Bound<'_, PyAny>,
    sensor: u32,
    scans: Vec<(f64, Bound<'_, PyAny>)>,
    repeats: usize,
) -> PyResult<f64> {
    let at = Stepping::new(scenario, sensor)?;
    let scans: Vec<(f64, Vec<labelfuse::types::Measurement>)> = scans
        .iter()
        .map(|(t, z)| Ok((time(*t)?, measurements(z)?)))
        .collect::<PyResult<_>>()?;
    if scans.is_empty() || repeats == 0 {
        return Err(PyValueError::new_err("give at least one scan and one repeat"));
    }
    let scenario = at.scenario.clone();
    py.detach(|| {
        let start = std::time::Instant::now();
        for _ in 0..repeats {
            let mut f = scenario.lmb_filter(sensor).ok_or(())?;
            for (k, (t, z)) in scans.iter().enumerate() {
                std::hint::black_box(f.step(k as u32, *t, z).map_err(|_| ())?);
            }
        }
        Ok(start.elapsed().as_secs_f64() / (repeats * scans.len()) as f64)
    })
    .map_err(|()| PyValueError::new_err("a step failed"))
}
