//! Kalman prediction and update against independent closed forms.

use crate::common;

use approx::assert_relative_eq;
use common::{normal_pdf, random_spd, random_vector, rng};
use labelfuse::models::MotionModel;
use labelfuse::numerics::kalman::{predict, update};
use nalgebra::{Matrix2, Matrix2x4, Matrix4, Vector2};
use rand::RngExt;

/// The update agrees with the information form
/// `P'⁻¹ = P⁻¹ + Hᵀ R⁻¹ H`, `m' = P' (P⁻¹ m + Hᵀ R⁻¹ z)`, and the likelihood
/// with `N(z; H m, H P Hᵀ + R)` from the explicit determinant formula.
#[test]
fn update_matches_information_form_on_random_inputs() {
    let mut r = rng(1);
    for _ in 0..500 {
        let p = random_spd::<4>(&mut r, 3.0);
        let m = random_vector::<4>(&mut r, 10.0);
        let h = Matrix2x4::from_fn(|_, _| r.random_range(-1.0..1.0));
        let rr = random_spd::<2>(&mut r, 1.5);
        let z = random_vector::<2>(&mut r, 10.0);
        let u = update(&m, &p, &z, &h, &rr).expect("SPD inputs");

        let p_inv = p.try_inverse().unwrap();
        let r_inv = rr.try_inverse().unwrap();
        let info = p_inv + h.transpose() * r_inv * h;
        let cov = info.try_inverse().unwrap();
        let mean = cov * (p_inv * m + h.transpose() * r_inv * z);
        assert_relative_eq!(u.cov, cov, epsilon = 1e-8, max_relative = 1e-7);
        assert_relative_eq!(u.mean, mean, epsilon = 1e-8, max_relative = 1e-7);

        let s = h * p * h.transpose() + rr;
        let lik = normal_pdf(&z, &(h * m), &s);
        assert_relative_eq!(u.log_likelihood, lik.ln(), epsilon = 1e-9, max_relative = 1e-9);
        let nu = z - h * m;
        assert_relative_eq!(
            u.mahalanobis2,
            (nu.transpose() * s.try_inverse().unwrap() * nu)[0],
            max_relative = 1e-9
        );
    }
}

/// The constant-velocity prediction written out entry by entry (x axis):
/// `P⁺_xx = P_xx + 2Δ P_xvx + Δ² P_vxvx + σv² Δ⁴/4`, and so on.
#[test]
fn cv_prediction_matches_scalar_formulas() {
    let mut r = rng(2);
    let dt = 0.7;
    let sv = 3.0;
    let model = MotionModel::constant_velocity(dt, sv, 0.99);
    for _ in 0..100 {
        let p = random_spd::<4>(&mut r, 5.0);
        let m = random_vector::<4>(&mut r, 100.0);
        let (mp, pp) = predict(&m, &p, &model.f, &model.q);
        let q = sv * sv;
        assert_relative_eq!(mp[0], m[0] + dt * m[2], max_relative = 1e-12);
        assert_relative_eq!(mp[1], m[1] + dt * m[3], max_relative = 1e-12);
        assert_eq!((mp[2], mp[3]), (m[2], m[3]));
        let pxx = p[(0, 0)] + 2.0 * dt * p[(0, 2)] + dt * dt * p[(2, 2)] + q * dt.powi(4) / 4.0;
        let pxv = p[(0, 2)] + dt * p[(2, 2)] + q * dt.powi(3) / 2.0;
        let pvv = p[(2, 2)] + q * dt * dt;
        let pxy = p[(0, 1)] + dt * (p[(0, 3)] + p[(2, 1)]) + dt * dt * p[(2, 3)];
        assert_relative_eq!(pp[(0, 0)], pxx, max_relative = 1e-10);
        assert_relative_eq!(pp[(0, 2)], pxv, max_relative = 1e-10);
        assert_relative_eq!(pp[(2, 2)], pvv, max_relative = 1e-10);
        assert_relative_eq!(pp[(0, 1)], pxy, epsilon = 1e-9, max_relative = 1e-10);
    }
}

/// 10⁴ random predict/update steps with the paper's models: the covariance
/// stays exactly symmetric and positive definite.
#[test]
fn covariance_stays_symmetric_positive_definite_over_many_steps() {
    let mut r = rng(3);
    let model = MotionModel::constant_velocity(1.0, 5.0, 0.99);
    #[rustfmt::skip]
    let h = Matrix2x4::new(1.0, 0.0, 0.0, 0.0,
                           0.0, 1.0, 0.0, 0.0);
    // A very precise sensor stresses the Joseph form the most.
    let rr = Matrix2::identity() * 1e-6;
    let mut m = random_vector::<4>(&mut r, 100.0);
    let mut p = Matrix4::identity() * 1e4;
    for step in 0..10_000 {
        (m, p) = predict(&m, &p, &model.f, &model.q);
        let z = Vector2::new(m[0], m[1]) + random_vector::<2>(&mut r, 1e-3);
        let u = update(&m, &p, &z, &h, &rr).unwrap_or_else(|e| panic!("step {step}: {e}"));
        (m, p) = (u.mean, u.cov);
        assert_eq!(p, p.transpose(), "step {step}: asymmetric");
        let eig = p.symmetric_eigenvalues();
        assert!(eig.min() > 0.0, "step {step}: eigenvalues {eig}");
    }
}
