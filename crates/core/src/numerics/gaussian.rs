//! Gaussian densities and Gaussian mixtures, with the GM management the paper
//! uses (pruning γp, moment-preserving merging γm, capping Nmax).
//!
//! Everything is generic over the dimension `D` with nalgebra's stack-allocated
//! matrices; the filters use `D = 4` (`[px, py, vx, vy]`).

use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

/// ln(2π).
pub const LN_2PI: f64 = 1.837_877_066_409_345_5;

/// A numerical failure that the caller must handle (never a panic).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NumericError {
    /// A covariance (or innovation covariance) failed its Cholesky factorisation.
    #[error("matrix is not symmetric positive definite")]
    NotPositiveDefinite,
}

/// `(A + Aᵀ)/2`: removes the asymmetry that rounding adds to covariance updates.
pub fn symmetrise<const D: usize>(a: &SMatrix<f64, D, D>) -> SMatrix<f64, D, D> {
    (a + a.transpose()) * 0.5
}

/// `ln N(x; m, P)` evaluated at `diff = x − m`, together with the squared
/// Mahalanobis distance `diffᵀ P⁻¹ diff`. Computed through the Cholesky factor
/// `P = L Lᵀ`, so `ln det P = 2 Σ ln L_ii`.
pub fn log_normal_pdf<const D: usize>(
    diff: &SVector<f64, D>,
    cov: &SMatrix<f64, D, D>,
) -> Result<(f64, f64), NumericError> {
    let chol = nalgebra::Cholesky::new(*cov).ok_or(NumericError::NotPositiveDefinite)?;
    let l = chol.l_dirty();
    let y = l
        .solve_lower_triangular(diff)
        .ok_or(NumericError::NotPositiveDefinite)?;
    let maha2 = y.norm_squared();
    let log_det: f64 = (0..D).map(|i| l[(i, i)].ln()).sum::<f64>() * 2.0;
    Ok((-0.5 * (D as f64 * LN_2PI + log_det + maha2), maha2))
}

/// `ln det P` of a symmetric positive definite matrix.
pub fn log_det_spd<const D: usize>(cov: &SMatrix<f64, D, D>) -> Result<f64, NumericError> {
    let chol = nalgebra::Cholesky::new(*cov).ok_or(NumericError::NotPositiveDefinite)?;
    let l = chol.l_dirty();
    Ok((0..D).map(|i| l[(i, i)].ln()).sum::<f64>() * 2.0)
}

/// `P⁻¹` of a symmetric positive definite matrix, symmetrised.
pub fn inverse_spd<const D: usize>(cov: &SMatrix<f64, D, D>) -> Result<SMatrix<f64, D, D>, NumericError> {
    let chol = nalgebra::Cholesky::new(*cov).ok_or(NumericError::NotPositiveDefinite)?;
    Ok(symmetrise(&chol.inverse()))
}

/// `ln Σ exp(xᵢ)` without overflow; `-∞` for an empty or all `-∞` input.
pub fn log_sum_exp(values: impl IntoIterator<Item = f64> + Clone) -> f64 {
    let max = values.clone().into_iter().fold(f64::NEG_INFINITY, f64::max);
    if max == f64::NEG_INFINITY {
        return f64::NEG_INFINITY;
    }
    max + values.into_iter().map(|v| (v - max).exp()).sum::<f64>().ln()
}

/// One weighted Gaussian component `w · N(x; m, P)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Component<const D: usize> {
    pub weight: f64,
    pub mean: SVector<f64, D>,
    pub cov: SMatrix<f64, D, D>,
}

impl<const D: usize> Component<D> {
    pub fn new(weight: f64, mean: SVector<f64, D>, cov: SMatrix<f64, D, D>) -> Self {
        Self { weight, mean, cov }
    }
}

/// Parameters of Gaussian-mixture management (docs/math.md section 5).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GmParams {
    /// γp: components with a weight below this are dropped.
    pub prune_threshold: f64,
    /// γm: components within this squared Mahalanobis distance are merged.
    pub merge_threshold: f64,
    /// Nmax: at most this many components are kept (the heaviest).
    pub max_components: usize,
}

impl Default for GmParams {
    fn default() -> Self {
        Self {
            prune_threshold: 1e-5,
            merge_threshold: 4.0,
            max_components: 10,
        }
    }
}

/// A Gaussian mixture `Σ_c w_c N(x; m_c, P_c)`. As a spatial density its
/// weights sum to one; as a PHD intensity they sum to the expected number of
/// targets.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Mixture<const D: usize> {
    pub components: Vec<Component<D>>,
}

impl<const D: usize> Mixture<D> {
    pub fn new(components: Vec<Component<D>>) -> Self {
        Self { components }
    }

    /// A mixture of one component of weight one.
    pub fn single(mean: SVector<f64, D>, cov: SMatrix<f64, D, D>) -> Self {
        Self::new(vec![Component::new(1.0, mean, cov)])
    }

    pub fn len(&self) -> usize {
        self.components.len()
    }

    pub fn is_empty(&self) -> bool {
        self.components.is_empty()
    }

    pub fn total_weight(&self) -> f64 {
        self.components.iter().map(|c| c.weight).sum()
    }

    /// Scales the weights so that they sum to `total` (no-op on zero mass).
    pub fn rescale_to(&mut self, total: f64) {
        let sum = self.total_weight();
        if sum > 0.0 {
            let k = total / sum;
            self.components.iter_mut().for_each(|c| c.weight *= k);
        }
    }

    /// The heaviest component, the state estimate of a track.
    pub fn heaviest(&self) -> Option<&Component<D>> {
        self.components.iter().max_by(|a, b| a.weight.total_cmp(&b.weight))
    }

    /// Density value at `x` (components with a non-PD covariance count as zero).
    pub fn pdf(&self, x: &SVector<f64, D>) -> f64 {
        self.components
            .iter()
            .map(|c| {
                log_normal_pdf(&(x - c.mean), &c.cov)
                    .map(|(l, _)| c.weight * l.exp())
                    .unwrap_or(0.0)
            })
            .sum()
    }

    /// Mean and covariance of the (normalised) mixture.
    pub fn moments(&self) -> (SVector<f64, D>, SMatrix<f64, D, D>) {
        moments(self.components.iter())
    }

    /// Drops components lighter than `threshold`.
    pub fn prune(&mut self, threshold: f64) {
        self.components.retain(|c| c.weight >= threshold);
    }

    /// Moment-preserving merging (Vo and Ma's GM-PHD procedure): repeatedly
    /// take the heaviest remaining component j and merge every i with
    /// `(m_i − m_j)ᵀ P_i⁻¹ (m_i − m_j) ≤ threshold` into one component with
    /// the same total weight, mean and covariance.
    pub fn merge(&mut self, threshold: f64) {
        let n = self.components.len();
        if n < 2 {
            return;
        }
        let comps = std::mem::take(&mut self.components);
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&a, &b| comps[b].weight.total_cmp(&comps[a].weight));
        // Inverse covariances once per component, not once per pair.
        let inverses: Vec<Option<SMatrix<f64, D, D>>> = comps.iter().map(|c| inverse_spd(&c.cov).ok()).collect();
        let mut used = vec![false; n];
        for &j in &order {
            if used[j] {
                continue;
            }
            let group: Vec<usize> = order
                .iter()
                .copied()
                .filter(|&i| {
                    !used[i]
                        && (i == j
                            || inverses[i].as_ref().is_some_and(|inv| {
                                let d = comps[i].mean - comps[j].mean;
                                (d.transpose() * inv * d)[0] <= threshold
                            }))
                })
                .collect();
            group.iter().for_each(|&i| used[i] = true);
            self.components.push(if group.len() == 1 {
                comps[j].clone()
            } else {
                merge_moments(group.iter().map(|&i| &comps[i]))
            });
        }
    }

    /// Keeps the `max` heaviest components.
    pub fn cap(&mut self, max: usize) {
        if self.components.len() > max {
            self.components.sort_by(|a, b| b.weight.total_cmp(&a.weight));
            self.components.truncate(max);
        }
    }

    /// Prune, merge and cap, then renormalise to unit weight: the management
    /// applied to the spatial density of a track.
    pub fn manage_density(&mut self, params: &GmParams) {
        self.prune(params.prune_threshold * self.total_weight());
        self.merge(params.merge_threshold);
        self.cap(params.max_components);
        self.rescale_to(1.0);
    }

    /// Prune, merge and cap a PHD intensity; the mass lost to pruning and
    /// capping is redistributed so that the expected cardinality is kept.
    pub fn manage_intensity(&mut self, params: &GmParams) {
        let mass = self.total_weight();
        self.prune(params.prune_threshold);
        self.merge(params.merge_threshold);
        self.cap(params.max_components);
        if !self.components.is_empty() {
            self.rescale_to(mass);
        }
    }
}

/// Weight, mean and covariance of a group of components merged into one.
pub fn merge_moments<'a, const D: usize>(group: impl Iterator<Item = &'a Component<D>> + Clone) -> Component<D> {
    let weight: f64 = group.clone().map(|c| c.weight).sum();
    let (mean, cov) = moments(group);
    Component::new(weight, mean, cov)
}

/// Mean and covariance of the mixture formed by `components` (normalised by
/// their total weight): `m = Σ w m_c / W`, `P = Σ w (P_c + (m − m_c)(m − m_c)ᵀ) / W`.
pub fn moments<'a, const D: usize>(
    components: impl Iterator<Item = &'a Component<D>> + Clone,
) -> (SVector<f64, D>, SMatrix<f64, D, D>) {
    let weight: f64 = components.clone().map(|c| c.weight).sum();
    let mean = components
        .clone()
        .fold(SVector::<f64, D>::zeros(), |acc, c| acc + c.mean * c.weight)
        / weight;
    let cov = components.fold(SMatrix::<f64, D, D>::zeros(), |acc, c| {
        let d = c.mean - mean;
        acc + (c.cov + d * d.transpose()) * c.weight
    }) / weight;
    (mean, symmetrise(&cov))
}
