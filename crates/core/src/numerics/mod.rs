//! Numerical building blocks with no tracking meaning of their own:
//! Gaussians and mixtures, the Kalman filter, assignment (the best
//! assignment and Murty's K best), partial assignment with a miss per row
//! split into its connected groups, connected components and a spatial
//! index of boxes. Uses nothing else in the crate.

pub mod assignment;
pub mod gaussian;
pub mod groups;
pub mod kalman;
pub mod partial;
pub mod spatial;
