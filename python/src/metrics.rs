//! `ospa` and `ospa2` on numpy arrays.

use labelfuse::eval::metrics::{self, Position, TrackHistory};
use numpy::ndarray::Array1;
use numpy::{IntoPyArray, PyArray1, PyReadonlyArray3, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

use crate::convert::rows;

/// p ≥ 1 and c > 0, both finite.
fn check_params(p: f64, c: f64) -> PyResult<()> {
    if !(p.is_finite() && p >= 1.0) {
        return Err(PyValueError::new_err(format!(
            "p must be finite and at least 1, found {p}"
        )));
    }
    if !(c.is_finite() && c > 0.0) {
        return Err(PyValueError::new_err(format!(
            "c must be finite and positive, found {c}"
        )));
    }
    Ok(())
}

fn positions(what: &str, obj: &Bound<'_, PyAny>) -> PyResult<Vec<Position>> {
    Ok(rows::<2>(what, obj)?
        .into_iter()
        .map(|[x, y]| Position::new(x, y))
        .collect())
}

/// The OSPA distance of order `p` and cut-off `c` (m) between two sets of
/// positions, float64 arrays of shape (n, 2) and (m, 2):
/// `(min_π (1/n) Σ min(c, ‖x_i − y_π(i)‖)^p + c^p |n − m| / n)^(1/p)`
/// with n the larger size; 0 for two empty sets.
#[pyfunction]
#[pyo3(signature = (x, y, p = 1.0, c = 100.0))]
pub fn ospa(x: &Bound<'_, PyAny>, y: &Bound<'_, PyAny>, p: f64, c: f64) -> PyResult<f64> {
    check_params(p, c)?;
    Ok(metrics::ospa(&positions("x", x)?, &positions("y", y)?, p, c))
}

/// Track histories from (scans, tracks, 2), NaN where a track is absent.
fn histories(what: &str, obj: &Bound<'_, PyAny>) -> PyResult<(usize, Vec<TrackHistory>)> {
    let Ok(array) = obj.extract::<PyReadonlyArray3<'_, f64>>() else {
        return Err(PyTypeError::new_err(format!(
            "{what} must be a float64 numpy array of shape (scans, tracks, 2), NaN where a track is absent"
        )));
    };
    let shape = array.shape();
    if shape[2] != 2 {
        return Err(PyValueError::new_err(format!(
            "{what} must have shape (scans, tracks, 2), found {shape:?}"
        )));
    }
    let a = array.as_array();
    let mut tracks = vec![TrackHistory::new(); shape[1]];
    for k in 0..shape[0] {
        for (i, track) in tracks.iter_mut().enumerate() {
            let (px, py) = (a[[k, i, 0]], a[[k, i, 1]]);
            match (px.is_nan(), py.is_nan()) {
                (true, true) => {}
                (false, false) if px.is_finite() && py.is_finite() => {
                    track.insert(k, Position::new(px, py));
                }
                _ => {
                    return Err(PyValueError::new_err(format!(
                        "{what}[{k}, {i}] is ({px}, {py}): give both coordinates finite, or both NaN (absent)"
                    )));
                }
            }
        }
    }
    Ok((shape[0], tracks))
}

/// OSPA(2) at every scan (Beard et al. 2017) over a window of `window`
/// scans ending there, between estimated and true tracks, each a float64
/// array of shape (scans, tracks, 2) with NaN where a track is absent.
/// Returns an array of shape (scans,).
#[pyfunction]
#[pyo3(signature = (x, y, window = 10, p = 1.0, c = 100.0))]
pub fn ospa2<'py>(
    py: Python<'py>,
    x: &Bound<'py, PyAny>,
    y: &Bound<'py, PyAny>,
    window: usize,
    p: f64,
    c: f64,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    check_params(p, c)?;
    if window == 0 {
        return Err(PyValueError::new_err("window must be at least 1 scan"));
    }
    let (scans, est) = histories("x", x)?;
    let (scans_y, truth) = histories("y", y)?;
    if scans != scans_y {
        return Err(PyValueError::new_err(format!(
            "x has {scans} scans and y {scans_y}: both must cover the same scans"
        )));
    }
    let series = metrics::ospa2_series(&est, &truth, scans, window, p, c);
    Ok(Array1::from_vec(series).into_pyarray(py))
}
