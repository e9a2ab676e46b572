//! Numerical building blocks with no tracking meaning of their own:
//! Gaussians and mixtures, the Kalman filter, and assignment (the best
//! assignment and Murty's K best). Uses nothing else in the crate.

pub mod assignment;
pub mod gaussian;
pub mod kalman;
