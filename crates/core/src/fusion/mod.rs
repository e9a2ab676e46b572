//! Fusion of the sensors' posteriors: GCI of Gaussian mixtures and of
//! Bernoulli tracks ([`gci`]), label-space matching ([`matching`]), the
//! methods ([`gci_lsm`], the paper's Algorithm 1, and the baselines
//! [`gci_lmb`], [`gci_gmb`], [`gci_phd`]), weights ([`weights`]) and
//! consensus labels ([`consensus`]). Uses [`crate::numerics`] and
//! [`crate::types`]; knows nothing of filters, files or processes.

pub mod consensus;
pub mod coverage;
pub mod gci;
pub mod matching;
pub mod methods;
pub mod network;
pub mod weights;

pub use consensus::ConsensusLabels;
pub use coverage::Coverage;
pub use matching::{
    SparseCosts, match_label_spaces, match_sparse, match_sparse_by_existence, matching_costs, sparse_matching_costs,
};
pub use methods::{
    Fold, FusionError, FusionParams, MissCost, SensorIntensity, SensorPosterior, Unmatched, fused_with_floor, gci_gmb,
    gci_lmb, gci_lsm, gci_phd,
};
pub use weights::{WeightRule, fold_weights, metropolis_weights};
