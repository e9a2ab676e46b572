//! Helpers shared by the integration tests: seeded random inputs.

use nalgebra::{SMatrix, SVector};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// A random symmetric positive definite matrix `A Aᵀ + εI`, entries of A in
/// [-scale, scale].
pub fn random_spd<const D: usize>(rng: &mut ChaCha8Rng, scale: f64) -> SMatrix<f64, D, D> {
    let a = SMatrix::<f64, D, D>::from_fn(|_, _| rng.random_range(-scale..scale));
    a * a.transpose() + SMatrix::<f64, D, D>::identity() * (0.1 * scale * scale)
}

pub fn random_vector<const D: usize>(rng: &mut ChaCha8Rng, scale: f64) -> SVector<f64, D> {
    SVector::<f64, D>::from_fn(|_, _| rng.random_range(-scale..scale))
}

/// `N(x; m, P)` from the textbook formula with an explicit inverse and
/// determinant (independent of the Cholesky path the library uses).
pub fn normal_pdf<const D: usize>(x: &SVector<f64, D>, m: &SVector<f64, D>, p: &SMatrix<f64, D, D>) -> f64
where
    nalgebra::Const<D>: nalgebra::DimMin<nalgebra::Const<D>, Output = nalgebra::Const<D>>,
{
    let d = x - m;
    let inv = p.try_inverse().expect("invertible");
    let det = p.determinant();
    let maha = (d.transpose() * inv * d)[0];
    (-0.5 * maha).exp() / ((2.0 * std::f64::consts::PI).powi(D as i32) * det).sqrt()
}
