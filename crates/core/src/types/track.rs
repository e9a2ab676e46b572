//! Labeled Bernoulli tracks and the estimates reported from them.

use serde::{Deserialize, Serialize};

use super::{State, StateCov};
use crate::numerics::gaussian::Mixture;

/// A track label `ℓ = (k, i)`: birth scan k and index i among the births of
/// that scan. Each sensor labels its own births.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Label {
    pub birth_scan: u32,
    pub index: u32,
}

impl Label {
    pub fn new(birth_scan: u32, index: u32) -> Self {
        Self { birth_scan, index }
    }
}

impl std::fmt::Display for Label {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "({},{})", self.birth_scan, self.index)
    }
}

/// A labeled Bernoulli component: label, existence probability `r` and the
/// spatial density `p` (a Gaussian mixture with unit weight).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Track {
    pub label: Label,
    /// Existence probability r ∈ [0, 1].
    pub existence: f64,
    /// Spatial density p(x) given existence.
    pub density: Mixture<4>,
}

/// A reported target: label (None for unlabeled filters such as the PHD),
/// existence probability (or PHD weight, capped at 1), state and its
/// covariance (of the component the state is the mean of).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    pub label: Option<Label>,
    pub existence: f64,
    pub state: State,
    pub covariance: StateCov,
}

/// Tracks with `r ≥ threshold`, each reported at the mean of its heaviest
/// component.
pub fn extract_estimates(tracks: &[Track], threshold: f64) -> Vec<Estimate> {
    tracks
        .iter()
        .filter(|t| t.existence >= threshold)
        .filter_map(|t| {
            t.density.heaviest().map(|c| Estimate {
                label: Some(t.label),
                existence: t.existence,
                state: c.mean,
                covariance: c.cov,
            })
        })
        .collect()
}
