//! labelfuse: distributed multi-object tracking with labeled multi-Bernoulli
//! filters and GCI fusion via label-space matching (GCI-LSM).
//!
//! Dependencies point one way: numerics ([`gaussian`], [`kalman`],
//! [`assignment`]) ← filters ([`lmb`], [`phd`], [`birth`]) ← simulation and
//! metrics ([`sim`], [`metrics`], [`eval`]) ← file formats ([`config`],
//! [`recording`], [`report`], [`wire`]) ← the daemons ([`ipc`], the only
//! module that touches iceoryx2; [`network`], [`nodes`], [`launch`]), with
//! fusion ([`gci`], [`fusion`]) between the filters and the evaluation.
//! Algorithm modules do no I/O and read no clock.

pub mod assignment;
pub mod birth;
pub mod config;
pub mod eval;
pub mod fusion;
pub mod gaussian;
pub mod gci;
pub mod ipc;
pub mod kalman;
pub mod launch;
pub mod lmb;
pub mod metrics;
pub mod models;
pub mod network;
pub mod nodes;
pub mod phd;
pub mod recording;
pub mod report;
pub mod sim;
pub mod wire;
