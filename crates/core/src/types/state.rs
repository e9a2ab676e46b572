//! States and measurements of the paper's models (docs/math.md section 1).

use nalgebra::{Matrix4, Vector2, Vector4};

/// Target state `[px, py, vx, vy]` (m, m, m/s, m/s).
pub type State = Vector4<f64>;
/// Covariance of a [`State`].
pub type StateCov = Matrix4<f64>;
/// A position measurement `[x, y]` (m).
pub type Measurement = Vector2<f64>;
