//! labelfuse: distributed multi-object tracking with labeled multi-Bernoulli
//! (LMB) filters and GCI fusion via label-space matching (GCI-LSM), after
//! B. Wang, W. Yi, S. Li, L. Kong and X. Yang, *Distributed Fusion of Labeled
//! Multi-Object Densities Via Label Spaces Matching*. The maths, with the
//! paper's equation numbers and where the code departs from it, is in
//! `docs/math.md` in the repository.
//!
//! Folders by role; each uses only the folders listed before it:
//!
//! | folder | owns |
//! |---|---|
//! | [`numerics`] | Gaussians and mixtures, Kalman, assignment and Murty |
//! | [`types`] | plain data: states, labels, tracks, estimates, sources, run data |
//! | [`models`] | motion, sensor and birth models |
//! | [`filter`] | the [`Filter`](filter::Filter) trait, the LMB and GM-PHD filters |
//! | [`fusion`] | GCI, label-space matching, the fusion methods, weights, consensus labels |
//! | [`eval`] | scenarios, simulation, metrics, methods as runners, Monte Carlo |
//! | [`io`] | scenario files, recordings, consensus files, reports, figures and `report.html` |
//!
//! Algorithm folders (all but `io`) do no I/O, read no clock and take their
//! randomness as an argument. The crate has no IPC: the daemons
//! (`labelfuse-daemon`), the bridge between hosts (`labelfuse-bridge`), the
//! map in the browser (`labelfuse-view`) and the command line
//! (`labelfuse-cli`) are crates of their own above this one. Feature
//! `plots` (on by default) adds the SVG figures and `report.html`.
//!
//! Two sensors' LMB filters and one GCI-LSM fusion (`examples/two_sensors.rs`):
//!
#![doc = concat!("```rust\n", include_str!("../examples/two_sensors.rs"), "```")]

pub mod eval;
pub mod filter;
pub mod fusion;
pub mod io;
pub mod models;
pub mod numerics;
pub mod types;
