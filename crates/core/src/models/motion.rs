//! The motion model of the paper (docs/math.md section 1).

use nalgebra::Matrix4;

use crate::numerics::gaussian::{Component, Mixture};
use crate::numerics::kalman::predict;

/// Nearly-constant-velocity motion with survival probability.
#[derive(Clone, Debug, PartialEq)]
pub struct MotionModel {
    /// Δ, the sampling period (s).
    pub period: f64,
    /// Transition matrix `F = [[I₂, Δ I₂], [0, I₂]]`.
    pub f: Matrix4<f64>,
    /// Process noise `Q = σv² [[Δ⁴/4 I₂, Δ³/2 I₂], [Δ³/2 I₂, Δ² I₂]]`.
    pub q: Matrix4<f64>,
    /// P_S, the probability that a target survives one scan.
    pub survival_probability: f64,
}

impl MotionModel {
    /// The discretised white-noise-acceleration model with period `dt` (s)
    /// and acceleration standard deviation `sigma_v` (m/s²).
    pub fn constant_velocity(dt: f64, sigma_v: f64, survival_probability: f64) -> Self {
        let mut f = Matrix4::identity();
        f[(0, 2)] = dt;
        f[(1, 3)] = dt;
        let (a, b, c) = (dt.powi(4) / 4.0, dt.powi(3) / 2.0, dt * dt);
        let s2 = sigma_v * sigma_v;
        #[rustfmt::skip]
        let q = Matrix4::new(
            a, 0.0, b, 0.0,
            0.0, a, 0.0, b,
            b, 0.0, c, 0.0,
            0.0, b, 0.0, c,
        ) * s2;
        Self {
            period: dt,
            f,
            q,
            survival_probability,
        }
    }
}

impl MotionModel {
    /// Kalman prediction of every component of a mixture (weights unchanged).
    pub fn predict_mixture(&self, density: &Mixture<4>) -> Mixture<4> {
        Mixture::new(
            density
                .components
                .iter()
                .map(|c| {
                    let (mean, cov) = predict(&c.mean, &c.cov, &self.f, &self.q);
                    Component::new(c.weight, mean, cov)
                })
                .collect(),
        )
    }
}
