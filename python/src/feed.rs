//! `MeasurementFeed`: a Python sensor driver publishing each scan's reports
//! on the measurement services of a running network's sensor nodes
//! (`source = "service"`), as `examples/driver.rs` does in Rust.

use std::path::PathBuf;
use std::time::Duration;

use labelfuse_daemon::network::Network;
use labelfuse_daemon::producer::{self, MeasurementFeed};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

use crate::convert::{chain, rows, value_error};

/// Publishers on the measurement services of a network's fed sensors.
#[pyclass(module = "labelfuse._native", name = "MeasurementFeed", unsendable)]
pub struct PyMeasurementFeed {
    feed: Option<MeasurementFeed>,
    sensors: Vec<u32>,
    scans: u32,
}

fn seconds(what: &str, s: f64) -> PyResult<Duration> {
    Duration::try_from_secs_f64(s)
        .map_err(|_| PyValueError::new_err(format!("{what} must be a finite number of seconds ≥ 0, found {s}")))
}

impl PyMeasurementFeed {
    fn feed(&self) -> PyResult<&MeasurementFeed> {
        self.feed
            .as_ref()
            .ok_or_else(|| PyRuntimeError::new_err("the feed is finished"))
    }
}

#[pymethods]
impl PyMeasurementFeed {
    /// Opens the feed of `network_file`'s sensors fed by their service
    /// (all of them by default; `sensors` to name some), as the producer
    /// `name`.
    #[new]
    #[pyo3(signature = (network_file, sensors = None, name = "python"))]
    fn new(network_file: PathBuf, sensors: Option<Vec<u32>>, name: &str) -> PyResult<Self> {
        let net = Network::load(&network_file).map_err(|e| value_error(&e))?;
        let sensors = sensors.unwrap_or_else(|| producer::fed_sensors(&net));
        if sensors.is_empty() {
            return Err(PyValueError::new_err(format!(
                "{}: no sensor node takes its measurements from its service (source = \"service\")",
                network_file.display()
            )));
        }
        let feed = MeasurementFeed::open(&net, &sensors, name).map_err(|e| value_error(&e))?;
        Ok(Self {
            feed: Some(feed),
            sensors,
            scans: net.scans(),
        })
    }

    /// Waits until every fed sensor node has subscribed (a message sent
    /// before is lost). Raises naming the services nobody listens to after
    /// `timeout` s; False if the process was asked to stop.
    #[pyo3(signature = (timeout = 30.0))]
    fn wait_for_sensors(&self, timeout: f64) -> PyResult<bool> {
        let timeout = seconds("timeout", timeout)?;
        self.feed()?
            .wait_for_sensors(timeout)
            .map_err(|e| PyRuntimeError::new_err(chain(&e)))
    }

    /// Sends sensor `sensor` its reports `z` of scan `scan` taken at `time`
    /// (s): a float64 array of shape (n, 2), positions or (range, bearing)
    /// as the sensor measures. What the sensor node would refuse is refused
    /// here.
    fn publish(&self, sensor: u32, scan: u32, time: f64, z: &Bound<'_, PyAny>) -> PyResult<()> {
        let t = crate::convert::time(time)?;
        let reports = rows::<2>("z", z)?;
        if !self.sensors.contains(&sensor) {
            return Err(PyValueError::new_err(format!(
                "sensor {sensor} is not fed by this feed (its sensors: {:?})",
                self.sensors
            )));
        }
        self.feed()?
            .publish(sensor, scan, t, &reports)
            .map_err(|e| PyRuntimeError::new_err(chain(&e)))
    }

    /// Stays until the sensor nodes have read the last messages (at most
    /// `timeout` s); the feed is closed after.
    #[pyo3(signature = (timeout = 10.0))]
    fn finish(&mut self, timeout: f64) -> PyResult<()> {
        let bound = seconds("timeout", timeout)?;
        if let Some(feed) = self.feed.take() {
            feed.finish(bound);
        }
        Ok(())
    }

    /// The fed sensors' ids.
    #[getter]
    fn sensors(&self) -> Vec<u32> {
        self.sensors.clone()
    }

    /// The scans the network runs.
    #[getter]
    fn scans(&self) -> u32 {
        self.scans
    }

    fn __enter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    #[pyo3(signature = (*_args))]
    fn __exit__(&mut self, _args: &Bound<'_, pyo3::types::PyTuple>) -> PyResult<bool> {
        self.finish(10.0)?;
        Ok(false)
    }
}
