//! `Tracks`: a posterior (or its estimates) as numpy arrays, with the
//! library's posterior kept inside for the fusion.

use std::sync::Arc;

use labelfuse::eval::Scenario;
use labelfuse::filter::phd::intensity_estimates;
use labelfuse::fusion::Coverage;
use labelfuse::numerics::gaussian::Mixture;
use labelfuse::types::{Estimate, FusedTrack, Label, Source, State, StateCov, Track};
use numpy::ndarray::{Array1, Array2, Array3};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3};
use pyo3::prelude::*;

/// One row of the arrays: a track at the mean of its heaviest component
/// (as every labelfuse output reports it), or one PHD component.
#[derive(Clone, Debug)]
pub struct Row {
    pub label: Option<Label>,
    /// Existence probability, or a PHD component's weight.
    pub r: f64,
    pub mean: State,
    pub cov: StateCov,
}

/// What the rows came from.
#[derive(Clone, Debug)]
pub enum Posterior {
    /// A labeled multi-Bernoulli posterior, every track's whole mixture.
    Lmb(Vec<Track>),
    /// A GM-PHD intensity.
    Phd(Mixture<4>),
    /// Reported estimates: not a posterior, nothing to fuse.
    Estimates,
}

/// A set of tracks at one scan: a filter's posterior, its estimates, or a
/// fusion's result.
#[pyclass(module = "labelfuse._native", name = "Tracks", frozen)]
pub struct Tracks {
    pub rows: Vec<Row>,
    pub posterior: Posterior,
    /// For a fusion's tracks: `(source, its label)` of every contributor.
    pub sources: Vec<Vec<(Source, Label)>>,
    pub source: Source,
    pub coverage: Coverage,
    pub scenario: Arc<Scenario>,
    pub scan: u32,
    pub time: f64,
}

/// Where these tracks were made, for building a `Tracks`.
pub struct Origin {
    pub source: Source,
    pub coverage: Coverage,
    pub scenario: Arc<Scenario>,
    pub scan: u32,
    pub time: f64,
}

impl Tracks {
    fn new(origin: Origin, rows: Vec<Row>, posterior: Posterior, sources: Vec<Vec<(Source, Label)>>) -> Self {
        Self {
            rows,
            posterior,
            sources,
            source: origin.source,
            coverage: origin.coverage,
            scenario: origin.scenario,
            scan: origin.scan,
            time: origin.time,
        }
    }

    /// A labeled posterior.
    pub fn lmb(origin: Origin, tracks: Vec<Track>) -> Self {
        let rows = tracks.iter().filter_map(track_row).collect();
        Self::new(origin, rows, Posterior::Lmb(tracks), Vec::new())
    }

    /// A fusion's labeled posterior, with each track's contributors.
    pub fn fused(origin: Origin, fused: Vec<FusedTrack>) -> Self {
        // A row and its sources together, so that they stay aligned.
        let (rows, sources) = fused
            .iter()
            .filter_map(|f| Some((track_row(&f.track)?, f.sources.clone())))
            .unzip();
        let tracks = fused.into_iter().map(|f| f.track).collect();
        Self::new(origin, rows, Posterior::Lmb(tracks), sources)
    }

    /// A PHD intensity, a row per component.
    pub fn phd(origin: Origin, intensity: Mixture<4>) -> Self {
        let rows = intensity
            .components
            .iter()
            .map(|c| Row {
                label: None,
                r: c.weight,
                mean: c.mean,
                cov: c.cov,
            })
            .collect();
        Self::new(origin, rows, Posterior::Phd(intensity), Vec::new())
    }

    /// Reported estimates.
    pub fn from_estimates(origin: Origin, estimates: &[Estimate]) -> Self {
        let rows = estimates
            .iter()
            .map(|e| Row {
                label: e.label,
                r: e.existence,
                mean: e.state,
                cov: e.covariance,
            })
            .collect();
        Self::new(origin, rows, Posterior::Estimates, Vec::new())
    }

    /// "lmb" (a labeled posterior), "phd" (an intensity) or "estimates".
    pub fn kind_name(&self) -> &'static str {
        match self.posterior {
            Posterior::Lmb(_) => "lmb",
            Posterior::Phd(_) => "phd",
            Posterior::Estimates => "estimates",
        }
    }

    /// Where these tracks were made.
    pub fn origin(&self) -> Origin {
        Origin {
            source: self.source,
            coverage: self.coverage,
            scenario: self.scenario.clone(),
            scan: self.scan,
            time: self.time,
        }
    }
}

/// A track's row: the mean and covariance of its heaviest component.
fn track_row(t: &Track) -> Option<Row> {
    let c = t.density.heaviest()?;
    Some(Row {
        label: Some(t.label),
        r: t.existence,
        mean: c.mean,
        cov: c.cov,
    })
}

/// A fused track's contributor as Python sees it: `(kind, id, (k, i))`.
type Contributor = (&'static str, u32, (u32, u32));

fn source_tuple(s: Source) -> (&'static str, u32) {
    match s {
        Source::Sensor(id) => ("sensor", id),
        Source::Fusion(i) => ("fusion", i),
    }
}

#[pymethods]
impl Tracks {
    fn __len__(&self) -> usize {
        self.rows.len()
    }

    /// Labels `(k, i)`, shape (n, 2), int64: birth scan and index (-1 for
    /// PHD components, which have none).
    #[getter]
    fn labels<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<i64>> {
        let flat: Vec<i64> = self
            .rows
            .iter()
            .flat_map(|r| match r.label {
                Some(l) => [i64::from(l.birth_scan), i64::from(l.index)],
                None => [-1, -1],
            })
            .collect();
        Array2::from_shape_vec((self.rows.len(), 2), flat)
            .unwrap_or_default()
            .into_pyarray(py)
    }

    /// Labels as `"k:i"` (the form of `tracks.csv`), `None` for PHD rows.
    #[getter]
    fn ids(&self) -> Vec<Option<String>> {
        self.rows
            .iter()
            .map(|r| r.label.map(|l| format!("{}:{}", l.birth_scan, l.index)))
            .collect()
    }

    /// Existence probabilities, shape (n,) (a PHD component's weight).
    #[getter]
    fn r<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        Array1::from_iter(self.rows.iter().map(|r| r.r)).into_pyarray(py)
    }

    /// States `[px, py, vx, vy]`, shape (n, 4): each track's heaviest
    /// component's mean.
    #[getter]
    fn mean<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let flat: Vec<f64> = self.rows.iter().flat_map(|r| r.mean.iter().copied()).collect();
        Array2::from_shape_vec((self.rows.len(), 4), flat)
            .unwrap_or_default()
            .into_pyarray(py)
    }

    /// Covariances of `mean`, shape (n, 4, 4).
    #[getter]
    fn cov<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        // nalgebra is column-major; rows of the numpy matrix are read off
        // row by row (the matrices are symmetric, but say what is meant).
        let flat: Vec<f64> = self
            .rows
            .iter()
            .flat_map(|r| (0..4).flat_map(move |i| (0..4).map(move |j| r.cov[(i, j)])))
            .collect();
        Array3::from_shape_vec((self.rows.len(), 4, 4), flat)
            .unwrap_or_default()
            .into_pyarray(py)
    }

    /// For a fusion's tracks, each track's contributors as
    /// `(kind, id, (k, i))`, kind "sensor" or "fusion"; empty lists
    /// otherwise.
    #[getter]
    fn sources(&self) -> Vec<Vec<Contributor>> {
        if self.sources.is_empty() {
            return vec![Vec::new(); self.rows.len()];
        }
        self.sources
            .iter()
            .map(|s| {
                s.iter()
                    .map(|(src, l)| {
                        let (kind, id) = source_tuple(*src);
                        (kind, id, (l.birth_scan, l.index))
                    })
                    .collect()
            })
            .collect()
    }

    /// The sensor whose filter made them (None for a fusion's).
    #[getter]
    fn sensor(&self) -> Option<u32> {
        match self.source {
            Source::Sensor(id) => Some(id),
            Source::Fusion(_) => None,
        }
    }

    /// The scan number (from 0).
    #[getter]
    fn scan(&self) -> u32 {
        self.scan
    }

    /// The time (s).
    #[getter]
    fn time(&self) -> f64 {
        self.time
    }

    /// "lmb" (a labeled posterior), "phd" (an intensity) or "estimates".
    #[getter]
    fn kind(&self) -> &'static str {
        self.kind_name()
    }

    /// What labelfuse reports of them: of a labeled posterior, the tracks
    /// with `r` at or above the scenario's `filter.estimate_threshold`
    /// (with its `one_report` rule), as `simulate` and `track` do; of an
    /// intensity, its `round(∫D)` heaviest components.
    fn estimates(&self) -> Tracks {
        let estimates = match &self.posterior {
            Posterior::Lmb(tracks) => self.scenario.report_rule().estimates(tracks),
            Posterior::Phd(intensity) => intensity_estimates(intensity),
            Posterior::Estimates => {
                return Self::new(
                    self.origin(),
                    self.rows.clone(),
                    Posterior::Estimates,
                    self.sources.clone(),
                );
            }
        };
        Self::from_estimates(self.origin(), &estimates)
    }

    fn __repr__(&self) -> String {
        let (kind, id) = source_tuple(self.source);
        format!(
            "Tracks({} rows, kind={:?}, {kind} {id}, scan={}, time={})",
            self.rows.len(),
            self.kind(),
            self.scan,
            self.time
        )
    }
}
