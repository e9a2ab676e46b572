//! Kalman prediction and update: linear-Gaussian models, linearised ones
//! (EKF), and nonlinear ones from their unscented moments (UKF).
//!
//! The update uses the Joseph form `P' = (I − KH) P (I − KH)ᵀ + K R Kᵀ`
//! followed by explicit symmetrisation, so covariances stay symmetric positive
//! definite over long runs. The gain, the updated covariance and the
//! innovation factor do not depend on the measurement: [`UpdateTerms`] computes
//! them once per component and is then applied to every measurement.

use nalgebra::{Cholesky, Const, SMatrix, SVector};

use super::gaussian::{LN_2PI, NumericError, symmetrise};

/// `m⁺ = F m`, `P⁺ = F P Fᵀ + Q`.
pub fn predict<const D: usize>(
    mean: &SVector<f64, D>,
    cov: &SMatrix<f64, D, D>,
    f: &SMatrix<f64, D, D>,
    q: &SMatrix<f64, D, D>,
) -> (SVector<f64, D>, SMatrix<f64, D, D>) {
    (f * mean, symmetrise(&(f * cov * f.transpose() + q)))
}

/// The innovation of one Gaussian `N(x; m, P)` under `z = H x + v`,
/// `v ~ N(0, R)`: what the likelihood of a measurement needs, without the
/// gain and updated covariance (which [`Innovation::complete`] adds, for
/// the components that some measurement updates).
#[derive(Clone, Debug)]
pub struct Innovation<const D: usize, const M: usize> {
    /// Predicted measurement `H m`.
    pub predicted: SVector<f64, M>,
    /// The diagonal of the innovation covariance `S` (for gate boxes: an
    /// innovation with `νᵀ S⁻¹ ν ≤ γ` has `ν_i² ≤ γ S_ii`).
    pub innovation_var: SVector<f64, M>,
    /// Cholesky factor of the innovation covariance `S = H P Hᵀ + R`.
    s_chol: Cholesky<f64, Const<M>>,
    /// `−½ (M ln 2π + ln det S)`.
    log_norm: f64,
    /// The component of the measurement that is an angle: its innovation is
    /// wrapped to (−π, π] (a bearing), so that a target due west of a sensor
    /// measured at −π + ε against a prediction of π − ε differs by 2ε.
    angle: Option<usize>,
    /// The cross covariance `P_xz` of a nonlinear model's sigma points (the
    /// unscented update); `None` for a linear or linearised model, whose
    /// gain comes from `H`.
    cross: Option<SMatrix<f64, D, M>>,
}

impl<const D: usize, const M: usize> Innovation<D, M> {
    pub fn new(
        mean: &SVector<f64, D>,
        cov: &SMatrix<f64, D, D>,
        h: &SMatrix<f64, M, D>,
        r: &SMatrix<f64, M, M>,
    ) -> Result<Self, NumericError> {
        let s = symmetrise(&(h * cov * h.transpose() + r));
        Self::from_moments(h * mean, s, None, None)
    }

    /// The innovation of a nonlinear model from its moments: the predicted
    /// measurement `ẑ`, the innovation covariance `S` (symmetric), the
    /// component that is an angle, if any, and the cross covariance `P_xz`
    /// when the gain is to be `P_xz S⁻¹` (unscented) rather than `P Hᵀ S⁻¹`
    /// (a linearisation `H` given to [`Innovation::complete`]).
    pub fn from_moments(
        predicted: SVector<f64, M>,
        s: SMatrix<f64, M, M>,
        angle: Option<usize>,
        cross: Option<SMatrix<f64, D, M>>,
    ) -> Result<Self, NumericError> {
        let innovation_var = s.diagonal();
        let s_chol = Cholesky::new(s).ok_or(NumericError::NotPositiveDefinite)?;
        let l = s_chol.l_dirty();
        let log_det: f64 = (0..M).map(|i| l[(i, i)].ln()).sum::<f64>() * 2.0;
        Ok(Self {
            predicted,
            innovation_var,
            s_chol,
            log_norm: -0.5 * (M as f64 * LN_2PI + log_det),
            angle,
            cross,
        })
    }

    /// The innovation `ν = z − ẑ`, its angle wrapped to (−π, π].
    pub fn residual(&self, z: &SVector<f64, M>) -> SVector<f64, M> {
        let mut nu = z - self.predicted;
        if let Some(k) = self.angle {
            nu[k] = wrap_angle(nu[k]);
        }
        nu
    }

    /// `(ln N(z; ẑ, S), νᵀ S⁻¹ ν)` without forming the updated state.
    pub fn log_likelihood(&self, z: &SVector<f64, M>) -> (f64, f64) {
        let nu = self.residual(z);
        let y = self
            .s_chol
            .l_dirty()
            .solve_lower_triangular(&nu)
            .expect("the Cholesky factor has a positive diagonal");
        let maha2 = y.norm_squared();
        (self.log_norm - 0.5 * maha2, maha2)
    }

    /// The update terms of the same Gaussian (`mean` and `cov` as given to
    /// [`Innovation::new`]; `h` the model's matrix or its Jacobian at the
    /// mean). With a cross covariance (the unscented update) the gain is
    /// `K = P_xz S⁻¹` and `P' = P − K S Kᵀ`, and `h` is not used.
    pub fn complete(
        self,
        mean: &SVector<f64, D>,
        cov: &SMatrix<f64, D, D>,
        h: &SMatrix<f64, M, D>,
        r: &SMatrix<f64, M, M>,
    ) -> UpdateTerms<D, M> {
        if let Some(cross) = self.cross {
            // K = P_xz S⁻¹ = (S⁻¹ P_xzᵀ)ᵀ; K S Kᵀ = K P_xzᵀ.
            let gain = self.s_chol.solve(&cross.transpose()).transpose();
            let updated = cov - gain * cross.transpose();
            return UpdateTerms {
                innovation: self,
                gain,
                cov: symmetrise(&updated),
                mean: *mean,
            };
        }
        // K = P Hᵀ S⁻¹, computed as (S⁻¹ H P)ᵀ since S and P are symmetric.
        let gain = self.s_chol.solve(&(h * cov)).transpose();
        let i_kh = SMatrix::<f64, D, D>::identity() - gain * h;
        let updated = i_kh * cov * i_kh.transpose() + gain * r * gain.transpose();
        UpdateTerms {
            innovation: self,
            gain,
            cov: symmetrise(&updated),
            mean: *mean,
        }
    }
}

/// Measurement-independent part of the Kalman update of one Gaussian
/// `N(x; m, P)` with `z = H x + v`, `v ~ N(0, R)`.
#[derive(Clone, Debug)]
pub struct UpdateTerms<const D: usize, const M: usize> {
    pub innovation: Innovation<D, M>,
    /// Gain `K = P Hᵀ S⁻¹`.
    pub gain: SMatrix<f64, D, M>,
    /// Updated covariance (Joseph form, symmetrised).
    pub cov: SMatrix<f64, D, D>,
    mean: SVector<f64, D>,
}

/// The result of updating one Gaussian with one measurement.
#[derive(Clone, Debug)]
pub struct Updated<const D: usize> {
    pub mean: SVector<f64, D>,
    pub cov: SMatrix<f64, D, D>,
    /// `ln N(z; H m, S)`.
    pub log_likelihood: f64,
    /// Squared Mahalanobis distance of the innovation, `νᵀ S⁻¹ ν`.
    pub mahalanobis2: f64,
}

impl<const D: usize, const M: usize> UpdateTerms<D, M> {
    pub fn new(
        mean: &SVector<f64, D>,
        cov: &SMatrix<f64, D, D>,
        h: &SMatrix<f64, M, D>,
        r: &SMatrix<f64, M, M>,
    ) -> Result<Self, NumericError> {
        Ok(Innovation::new(mean, cov, h, r)?.complete(mean, cov, h, r))
    }

    /// `(ln N(z; ẑ, S), νᵀ S⁻¹ ν)` without forming the updated state.
    pub fn log_likelihood(&self, z: &SVector<f64, M>) -> (f64, f64) {
        self.innovation.log_likelihood(z)
    }

    /// The updated mean `m + K ν`.
    pub fn updated_mean(&self, z: &SVector<f64, M>) -> SVector<f64, D> {
        self.mean + self.gain * self.innovation.residual(z)
    }

    /// The full update with measurement `z`.
    pub fn apply(&self, z: &SVector<f64, M>) -> Updated<D> {
        let (log_likelihood, mahalanobis2) = self.log_likelihood(z);
        Updated {
            mean: self.updated_mean(z),
            cov: self.cov,
            log_likelihood,
            mahalanobis2,
        }
    }
}

/// An angle wrapped to (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    if a > -PI && a <= PI {
        return a;
    }
    let w = a - TAU * (a / TAU).round();
    if w <= -PI { w + TAU } else { w }
}

/// One Kalman update of `N(x; m, P)` with measurement `z`.
pub fn update<const D: usize, const M: usize>(
    mean: &SVector<f64, D>,
    cov: &SMatrix<f64, D, D>,
    z: &SVector<f64, M>,
    h: &SMatrix<f64, M, D>,
    r: &SMatrix<f64, M, M>,
) -> Result<Updated<D>, NumericError> {
    Ok(UpdateTerms::new(mean, cov, h, r)?.apply(z))
}
