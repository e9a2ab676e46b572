//! labelfuse's Python module (`labelfuse._native`, wrapped by the package
//! `labelfuse`): the filters, the fusion methods, the metrics, the
//! evaluation and a measurement feed, numpy arrays in and out. Every input
//! is checked here, so that a wrong shape, dtype or value is a Python
//! exception with the library's message, never a panic.

use pyo3::prelude::*;

mod convert;
mod eval;
mod feed;
mod filters;
mod fusion;
mod metrics;
mod scenario;
mod tracks;

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<scenario::PyScenario>()?;
    m.add_class::<tracks::Tracks>()?;
    m.add_class::<filters::PyLmbFilter>()?;
    m.add_class::<filters::PyPhdFilter>()?;
    m.add_class::<fusion::PyConsensus>()?;
    m.add_class::<feed::PyMeasurementFeed>()?;
    m.add_function(wrap_pyfunction!(filters::_rust_step_seconds, m)?)?;
    m.add_function(wrap_pyfunction!(fusion::fuse, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::ospa, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::ospa2, m)?)?;
    m.add_function(wrap_pyfunction!(eval::_simulate, m)?)?;
    m.add_function(wrap_pyfunction!(eval::_track, m)?)?;
    m.add_function(wrap_pyfunction!(eval::_read_consensus, m)?)?;
    m.add_function(wrap_pyfunction!(eval::export, m)?)?;
    m.add_function(wrap_pyfunction!(eval::read_scans, m)?)?;
    Ok(())
}
