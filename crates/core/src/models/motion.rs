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
    /// σv, the acceleration standard deviation (m/s²) that Q is made of.
    pub sigma_v: f64,
}

/// The motion over one interval Δt ([`MotionModel::over`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Transition {
    /// Δt / Δ, the interval in reference periods.
    pub periods: f64,
    pub f: Matrix4<f64>,
    pub q: Matrix4<f64>,
    /// P_S^(Δt/Δ): survival over Δt.
    pub survival: f64,
}

impl Transition {
    /// Kalman prediction of every component of a mixture over this interval
    /// (weights unchanged).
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

    /// A per-scan probability p of the reference period as a probability
    /// over this interval, for events that arrive at a constant rate
    /// (births): `1 − (1 − p)^(Δt/Δ)`. Exactly p at the reference period.
    pub fn per_interval(&self, p: f64) -> f64 {
        if self.periods == 1.0 {
            p
        } else {
            -(self.periods * (-p).ln_1p()).exp_m1()
        }
    }
}

impl MotionModel {
    /// The discretised white-noise-acceleration model with period `dt` (s)
    /// and acceleration standard deviation `sigma_v` (m/s²).
    pub fn constant_velocity(dt: f64, sigma_v: f64, survival_probability: f64) -> Self {
        let (f, q) = cv_matrices(dt, sigma_v);
        Self {
            period: dt,
            f,
            q,
            survival_probability,
            sigma_v,
        }
    }

    /// The motion over `dt` seconds (docs/math.md section 17): F(Δt), Q(Δt)
    /// and P_S^(Δt/Δ). Within 10⁻⁹ Δ of the reference period Δ it is the
    /// model's own F, Q and P_S, bit for bit, so that a sensor at the
    /// reference rate filters exactly as a scan-driven one (its times
    /// k·Δ differ from Δ in the last bits).
    ///
    /// Q(Δt) is σv² times the white-noise-acceleration matrix of Δt, the
    /// acceleration constant over the interval: two steps of Δt/2 give a
    /// smaller Q than one of Δt (their accelerations are independent),
    /// while F and P_S compose exactly.
    pub fn over(&self, dt: f64) -> Transition {
        if (dt - self.period).abs() <= 1e-9 * self.period {
            return Transition {
                periods: 1.0,
                f: self.f,
                q: self.q,
                survival: self.survival_probability,
            };
        }
        let (f, q) = cv_matrices(dt, self.sigma_v);
        let periods = dt / self.period;
        Transition {
            periods,
            f,
            q,
            survival: self.survival_probability.powf(periods),
        }
    }

    /// To a time `dt` away, ahead or back: [`over`](Self::over) for
    /// `dt > 0`; for `dt < 0` (a posterior a little after a fusion
    /// instant, docs/math.md section 18) the state moved back by F(dt),
    /// the covariance widened by Q(|dt|) (moving back does not make it
    /// surer), and the existence kept (survival 1).
    pub fn toward(&self, dt: f64) -> Transition {
        if dt >= 0.0 {
            return self.over(dt);
        }
        Transition {
            periods: 0.0,
            f: self.over(dt).f,
            q: self.over(-dt).q,
            survival: 1.0,
        }
    }
}

/// F and Q of the white-noise-acceleration model over `dt`.
fn cv_matrices(dt: f64, sigma_v: f64) -> (Matrix4<f64>, Matrix4<f64>) {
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
    (f, q)
}
