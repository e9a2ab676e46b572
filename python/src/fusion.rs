//! `fuse` (one scan, the four methods) and `Consensus` (scan after scan,
//! with the consensus labels that persist).

use labelfuse::eval::{Method, Scenario, fusion_weights};
use labelfuse::fusion::{ConsensusLabels, SensorIntensity, SensorPosterior, gci_gmb, gci_lmb, gci_lsm, gci_phd};
use labelfuse::numerics::gaussian::Mixture;
use labelfuse::types::{FusedTrack, Source};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

use crate::convert::chain;
use crate::tracks::{Origin, Posterior, Tracks};

/// The fusion methods by name.
const METHODS: &str = "gci-lsm, gci-lmb, gci-gmb, gci-phd";

/// A fusion method's name, checked.
fn method(name: &str) -> PyResult<Method> {
    let unknown = || PyValueError::new_err(format!("unknown fusion method {name:?}: expected one of {METHODS}"));
    match Method::parse_list(name).map_err(|_| unknown())?.as_slice() {
        [m @ (Method::GciLsm | Method::GciLmb | Method::GciGmb | Method::GciPhd)] => Ok(*m),
        _ => Err(unknown()),
    }
}

/// The inputs' weights: as given (positive, finite, summing to one), or the
/// scenario's rule (equal, or Metropolis over its graph).
fn weights(scenario: &Scenario, sources: &[Source], given: Option<Vec<f64>>) -> PyResult<Vec<f64>> {
    let Some(w) = given else {
        let ids: Vec<u32> = sources
            .iter()
            .map(|s| match s {
                Source::Sensor(id) | Source::Fusion(id) => *id,
            })
            .collect();
        return Ok(fusion_weights(scenario, &ids).into_iter().map(|(_, w)| w).collect());
    };
    if w.len() != sources.len() {
        return Err(PyValueError::new_err(format!(
            "weights: {} given for {} inputs",
            w.len(),
            sources.len()
        )));
    }
    if let Some((i, v)) = w.iter().enumerate().find(|(_, v)| !(v.is_finite() && **v > 0.0)) {
        return Err(PyValueError::new_err(format!(
            "weights[{i}] is {v}: weights must be positive and finite"
        )));
    }
    let sum: f64 = w.iter().sum();
    if (sum - 1.0).abs() > 1e-9 {
        return Err(PyValueError::new_err(format!("weights sum to {sum}, not 1")));
    }
    Ok(w)
}

/// Every input at one time, of one kind, none twice.
fn check_inputs(inputs: &[PyRef<'_, Tracks>], m: Method) -> PyResult<()> {
    let Some(first) = inputs.first() else {
        return Err(PyValueError::new_err("fuse: no inputs"));
    };
    for (i, t) in inputs.iter().enumerate() {
        let fits = matches!(
            (&t.posterior, m),
            (Posterior::Phd(_), Method::GciPhd) | (Posterior::Lmb(_), Method::GciLsm | Method::GciLmb | Method::GciGmb)
        );
        if !fits {
            let wanted = if m == Method::GciPhd {
                "a PhdFilter's intensity"
            } else {
                "an LmbFilter's posterior (or a fusion's)"
            };
            return Err(PyTypeError::new_err(format!(
                "inputs[{i}] is of kind {:?}: {} fuses {wanted}",
                t.kind_name(),
                m.name()
            )));
        }
        if (t.time - first.time).abs() > 1e-9 {
            return Err(PyValueError::new_err(format!(
                "inputs[{i}] is at t = {} s, inputs[0] at {} s: fuse posteriors of one time (LmbFilter.posterior_at)",
                t.time, first.time
            )));
        }
        if let Some(j) = inputs[..i].iter().position(|o| o.source == t.source) {
            return Err(PyValueError::new_err(format!(
                "inputs[{i}] and inputs[{j}] come from the same source"
            )));
        }
    }
    Ok(())
}

/// The fusion of one scan's inputs, with the scenario of the first.
fn fuse_inputs(inputs: &[PyRef<'_, Tracks>], m: Method, given: Option<Vec<f64>>) -> PyResult<Fused> {
    check_inputs(inputs, m)?;
    let scenario = inputs[0].scenario.clone();
    let sources: Vec<Source> = inputs.iter().map(|t| t.source).collect();
    let w = weights(&scenario, &sources, given)?;
    let err = |e: labelfuse::fusion::FusionError| PyValueError::new_err(format!("{}: {}", m.name(), chain(&e)));
    if m == Method::GciPhd {
        let intensities: Vec<SensorIntensity> = inputs
            .iter()
            .zip(&w)
            .filter_map(|(t, &weight)| match &t.posterior {
                Posterior::Phd(intensity) => Some(SensorIntensity {
                    source: t.source,
                    weight,
                    intensity,
                    coverage: t.coverage,
                }),
                _ => None,
            })
            .collect();
        return Ok(Fused::Phd(
            gci_phd(&intensities, &scenario.fusion.phd_mixture).map_err(err)?,
        ));
    }
    let posteriors: Vec<SensorPosterior> = inputs
        .iter()
        .zip(&w)
        .filter_map(|(t, &weight)| match &t.posterior {
            Posterior::Lmb(tracks) => Some(SensorPosterior::new(t.source, weight, tracks).seeing(t.coverage)),
            _ => None,
        })
        .collect();
    let fuse = match m {
        Method::GciLmb => gci_lmb,
        Method::GciGmb => gci_gmb,
        _ => gci_lsm,
    };
    Ok(Fused::Lmb(fuse(&posteriors, &scenario.fusion).map_err(err)?))
}

enum Fused {
    Lmb(Vec<FusedTrack>),
    Phd(Mixture<4>),
}

fn origin_of(inputs: &[PyRef<'_, Tracks>]) -> Origin {
    let first = inputs[0].origin();
    Origin {
        source: Source::Fusion(0),
        coverage: labelfuse::fusion::Coverage::Everywhere,
        ..first
    }
}

fn borrow<'py>(inputs: &'py [Bound<'py, Tracks>]) -> Vec<PyRef<'py, Tracks>> {
    inputs.iter().map(Bound::borrow).collect()
}

/// The fusion of one scan's posteriors by `method` (gci-lsm, gci-lmb,
/// gci-gmb on LMB posteriors; gci-phd on PHD intensities), with the
/// weights given or the scenario's. The sensors are folded in the order
/// given, as Algorithm 1 does; fused tracks carry their contributors in
/// `sources` and are labelled by their first contributor's label.
#[pyfunction]
#[pyo3(signature = (inputs, method = "gci-lsm", weights = None))]
pub fn fuse(inputs: Vec<Bound<'_, Tracks>>, method: &str, weights: Option<Vec<f64>>) -> PyResult<Tracks> {
    let m = self::method(method)?;
    let refs = borrow(&inputs);
    let fused = fuse_inputs(&refs, m, weights)?;
    let origin = origin_of(&refs);
    Ok(match fused {
        Fused::Lmb(tracks) => Tracks::fused(origin, tracks),
        Fused::Phd(intensity) => Tracks::phd(origin, intensity),
    })
}

/// A fusion run scan after scan: `step` fuses one scan's posteriors and
/// gives the fused tracks consensus labels that persist (a fused track
/// inherits the label of the previous scan's fused track it shares
/// contributors with), as `simulate`, `track` and the fusion node do.
#[pyclass(module = "labelfuse._native", name = "Consensus")]
pub struct PyConsensus {
    method: Method,
    weights: Option<Vec<f64>>,
    labels: ConsensusLabels,
}

#[pymethods]
impl PyConsensus {
    #[new]
    #[pyo3(signature = (method = "gci-lsm", weights = None))]
    fn new(method: &str, weights: Option<Vec<f64>>) -> PyResult<Self> {
        Ok(Self {
            method: self::method(method)?,
            weights,
            labels: ConsensusLabels::new(),
        })
    }

    /// Fuses one scan's inputs; returns the fused posterior with consensus
    /// labels (a PHD intensity for gci-phd); its `estimates()` are what
    /// `simulate` and `track` report for the method.
    fn step(&mut self, inputs: Vec<Bound<'_, Tracks>>) -> PyResult<Tracks> {
        let refs = borrow(&inputs);
        let fused = fuse_inputs(&refs, self.method, self.weights.clone())?;
        let origin = origin_of(&refs);
        Ok(match fused {
            Fused::Lmb(mut tracks) => {
                self.labels.assign(origin.scan, &mut tracks);
                Tracks::fused(origin, tracks)
            }
            Fused::Phd(intensity) => Tracks::phd(origin, intensity),
        })
    }

    #[getter]
    fn method(&self) -> String {
        self.method.name().into_owned()
    }
}
