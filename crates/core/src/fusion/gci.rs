//! Generalized covariance intersection (GCI) of Gaussian mixtures and of
//! Bernoulli tracks (docs/math.md sections 5 and 6), and the Rényi-divergence cost
//! between two tracks (section 7).
//!
//! The power of a mixture uses the approximation of Battistelli et al.:
//! `(Σ_c w_c N(x; m_c, P_c))^ω ≈ Σ_c w_c^ω ρ(P_c, ω) N(x; m_c, P_c/ω)`, with
//! `ρ(P, ω) = sqrt(det(2π P/ω) / det(2π P)^ω)`, exact for one component.
//! The product of two powered components is a scaled Gaussian (covariance
//! intersection), so `p1^ω1 · p2^ω2` is again a mixture with one component
//! per pair and total weight `K(ω1, ω2) ≈ ∫ p1^ω1 p2^ω2 dx`.

use nalgebra::{SMatrix, SVector};

use crate::numerics::gaussian::{
    Component, LN_2PI, Mixture, NumericError, inverse_spd, log_det_spd, log_normal_pdf, log_sum_exp, symmetrise,
};
use crate::numerics::spatial::{Aabb, BoxIndex};
use crate::types::Track;

/// `ln ρ(P, ω) = ½ [(1 − ω)(D ln 2π + ln det P) − D ln ω]`.
pub fn log_rho(log_det_p: f64, dim: usize, omega: f64) -> f64 {
    let d = dim as f64;
    0.5 * ((1.0 - omega) * (d * LN_2PI + log_det_p) - d * omega.ln())
}

/// The approximate power `p^ω` of a mixture (unnormalised: its weights are
/// `w_c^ω ρ(P_c, ω)`).
pub fn power<const D: usize>(p: &Mixture<D>, omega: f64) -> Result<Mixture<D>, NumericError> {
    let comps = p
        .components
        .iter()
        .map(|c| {
            let lr = log_rho(log_det_spd(&c.cov)?, D, omega);
            Ok(Component::new(
                (omega * c.weight.ln() + lr).exp(),
                c.mean,
                c.cov / omega,
            ))
        })
        .collect::<Result<_, NumericError>>()?;
    Ok(Mixture::new(comps))
}

/// A mixture with the per-component quantities every pairing needs (log
/// weight, inverse covariance, log determinant), computed once so that a
/// track can be paired with many others cheaply.
#[derive(Clone, Debug)]
pub struct Prepared<const D: usize> {
    components: Vec<PreparedComponent<D>>,
    /// `ln Σ_c w_c`.
    log_mass: f64,
    /// `ln n`, n the number of components.
    log_count: f64,
}

#[derive(Clone, Debug)]
struct PreparedComponent<const D: usize> {
    log_weight: f64,
    mean: SVector<f64, D>,
    cov: SMatrix<f64, D, D>,
    inv: SMatrix<f64, D, D>,
    log_det: f64,
}

impl<const D: usize> Prepared<D> {
    pub fn new(p: &Mixture<D>) -> Result<Self, NumericError> {
        let components: Vec<PreparedComponent<D>> = p
            .components
            .iter()
            .map(|c| {
                Ok(PreparedComponent {
                    log_weight: c.weight.ln(),
                    mean: c.mean,
                    cov: c.cov,
                    inv: inverse_spd(&c.cov)?,
                    log_det: log_det_spd(&c.cov)?,
                })
            })
            .collect::<Result<_, NumericError>>()?;
        Ok(Self {
            log_count: (components.len() as f64).ln(),
            components,
            log_mass: p.total_weight().ln(),
        })
    }
}

/// `ln w̃_ab = ω1 ln w1a + ω2 ln w2b + ln ρ(P1a, ω1) + ln ρ(P2b, ω2) + ln N(m1a − m2b; 0, P1a/ω1 + P2b/ω2)`.
fn pair_log_weight<const D: usize>(
    a: &PreparedComponent<D>,
    b: &PreparedComponent<D>,
    w1: f64,
    w2: f64,
) -> Result<f64, NumericError> {
    let (ln_n, _) = log_normal_pdf(&(a.mean - b.mean), &(a.cov / w1 + b.cov / w2))?;
    Ok(w1 * a.log_weight + w2 * b.log_weight + log_rho(a.log_det, D, w1) + log_rho(b.log_det, D, w2) + ln_n)
}

/// A cheap upper bound on `ln K(ω1, ω2)` from positions alone (the first two
/// state coordinates), to skip exact evaluation of pairs that are far apart:
/// `ln K ≤ ln Σ_a w1a^ω1 + ln Σ_b w2b^ω2 − ½ min_ab Δ_abᵀ S_ab⁻¹ Δ_ab`, with
/// `S_ab` the position block of `P1a/ω1 + P2b/ω2`. It holds because each
/// pair term is `w1a^ω1 w2b^ω2 ∫ N1^ω1 N2^ω2`, the integral is at most
/// `exp(−½ Δᵀ S⁻¹ Δ)` (Hölder bounds its value at Δ = 0 by one), and a
/// marginal Mahalanobis distance never exceeds the joint one. The power sums
/// are bounded in turn by `ln Σ w^ω ≤ (1 − ω) ln n + ω ln Σ w`.
pub fn log_normaliser_upper_bound(a: &Prepared<4>, b: &Prepared<4>, w1: f64, w2: f64) -> f64 {
    let mut min_d2 = f64::INFINITY;
    for ca in &a.components {
        for cb in &b.components {
            let s = ca.cov.fixed_view::<2, 2>(0, 0) / w1 + cb.cov.fixed_view::<2, 2>(0, 0) / w2;
            let (dx, dy) = (ca.mean[0] - cb.mean[0], ca.mean[1] - cb.mean[1]);
            // |Δ|² / tr S ≤ Δᵀ S⁻¹ Δ: skip the exact form when it cannot win.
            if (dx * dx + dy * dy) / (s[(0, 0)] + s[(1, 1)]) >= min_d2 {
                continue;
            }
            let det = s[(0, 0)] * s[(1, 1)] - s[(0, 1)] * s[(1, 0)];
            let d2 = (s[(1, 1)] * dx * dx - 2.0 * s[(0, 1)] * dx * dy + s[(0, 0)] * dy * dy) / det;
            min_d2 = min_d2.min(d2);
        }
    }
    a.log_mass_bound(w1) + b.log_mass_bound(w2) - 0.5 * min_d2
}

impl Prepared<4> {
    /// The bound `(1 − ω) ln n + ω ln Σ_c w_c ≥ ln Σ_c w_c^ω` used by
    /// [`log_normaliser_upper_bound`].
    pub fn log_mass_bound(&self, omega: f64) -> f64 {
        (1.0 - omega) * self.log_count + omega * self.log_mass
    }

    /// The union over components of the boxes `m_c ± √(2 G tr(P_c)/ω)`
    /// (position coordinates), None without components. Two tracks whose
    /// reaches for the same `G` do not meet cannot pass a gate
    /// `−ln K(ω1, ω2) ≤ g` when `G ≥ g + log_mass_bound(ω1) + log_mass_bound(ω2)`:
    /// by [`log_normaliser_upper_bound`] passing needs `½ Δᵀ S⁻¹ Δ ≤ G` for
    /// some component pair, `Δᵀ S⁻¹ Δ ≥ |Δ|² / tr S` and
    /// `tr S = tr P_a/ω1 + tr P_b/ω2`, so `|Δ| ≤ √(2G tr P_a/ω1) + √(2G tr P_b/ω2)`,
    /// and then the two boxes intersect.
    pub fn reach(&self, g: f64, omega: f64) -> Option<Aabb> {
        self.components
            .iter()
            .map(|c| {
                let radius = (2.0 * g.max(0.0) * (c.cov[(0, 0)] + c.cov[(1, 1)]) / omega).sqrt();
                Aabb::around([c.mean[0], c.mean[1]], [radius, radius])
            })
            .reduce(|a, b| a.union(&b))
    }
}

/// For each track of `a`, the tracks of `b` (ascending) that may pass the
/// spatial gate `−ln K(ω1, ω2) ≤ gate` with it: every pair that passes is
/// among them (see [`Prepared::reach`]), found through a spatial index
/// rather than by testing every pair.
pub fn gate_candidates(a: &[Prepared<4>], b: &[Prepared<4>], w1: f64, w2: f64, gate: f64) -> Vec<Vec<usize>> {
    let max_bound = |p: &[Prepared<4>], w: f64| p.iter().map(|t| t.log_mass_bound(w)).fold(f64::NEG_INFINITY, f64::max);
    let g = gate + max_bound(a, w1) + max_bound(b, w2);
    // A track without components reaches nothing; an empty box stands in.
    let nowhere = Aabb {
        lo: [f64::INFINITY; 2],
        hi: [f64::NEG_INFINITY; 2],
    };
    let index = BoxIndex::new(
        b.iter()
            .map(|t| t.reach(g, w2).map_or(nowhere, |r| r.padded()))
            .collect(),
    );
    let mut found = Vec::new();
    a.iter()
        .map(|t| match t.reach(g, w1) {
            Some(r) => {
                index.intersecting(&r.padded(), &mut found);
                found.clone()
            }
            None => Vec::new(),
        })
        .collect()
}

/// For each track of `a`, the tracks `j` of `b` (ascending) that pass the
/// spatial gate `−ln K(ω1, ω2) ≤ gate` with it, and their `ln K`: the
/// [`gate_candidates`], then the cheap [`log_normaliser_upper_bound`], then
/// the exact normaliser. What label-space matching and GCI-GMB both cost.
pub fn gated_pairs(
    a: &[Prepared<4>],
    b: &[Prepared<4>],
    w1: f64,
    w2: f64,
    gate: f64,
) -> Result<Vec<Vec<(usize, f64)>>, NumericError> {
    gate_candidates(a, b, w1, w2, gate)
        .into_iter()
        .zip(a)
        .map(|(cols, pa)| {
            let mut row = Vec::new();
            for j in cols {
                let pb = &b[j];
                if -log_normaliser_upper_bound(pa, pb, w1, w2) > gate {
                    continue;
                }
                let log_k = log_normaliser_prepared(pa, pb, w1, w2)?;
                if -log_k <= gate {
                    row.push((j, log_k));
                }
            }
            Ok(row)
        })
        .collect()
}

/// `ln K(ω1, ω2) = ln Σ_ab w̃_ab ≈ ln ∫ p1^ω1 p2^ω2 dx`, on prepared mixtures.
pub fn log_normaliser_prepared<const D: usize>(
    a: &Prepared<D>,
    b: &Prepared<D>,
    w1: f64,
    w2: f64,
) -> Result<f64, NumericError> {
    // Streaming log-sum-exp: no allocation on this hot path.
    let (mut max, mut sum) = (f64::NEG_INFINITY, 0.0);
    for ca in &a.components {
        for cb in &b.components {
            let t = pair_log_weight(ca, cb, w1, w2)?;
            if t > max {
                sum = sum * (max - t).exp() + 1.0;
                max = t;
            } else {
                sum += (t - max).exp();
            }
        }
    }
    Ok(if max == f64::NEG_INFINITY { max } else { max + sum.ln() })
}

/// `ln K(ω1, ω2) = ln Σ_ab w̃_ab ≈ ln ∫ p1^ω1 p2^ω2 dx`.
pub fn log_normaliser<const D: usize>(p1: &Mixture<D>, p2: &Mixture<D>, w1: f64, w2: f64) -> Result<f64, NumericError> {
    log_normaliser_prepared(&Prepared::new(p1)?, &Prepared::new(p2)?, w1, w2)
}

/// The components of `p1^ω1 · p2^ω2` with their log weights `ln w̃_ab` (the
/// stored weights are left at zero; callers exponentiate after rescaling, so
/// far pairs do not underflow before normalisation).
fn product_log<const D: usize>(
    p1: &Mixture<D>,
    p2: &Mixture<D>,
    w1: f64,
    w2: f64,
) -> Result<(Vec<f64>, Vec<Component<D>>), NumericError> {
    product_log_prepared(&Prepared::new(p1)?, &Prepared::new(p2)?, w1, w2)
}

fn product_log_prepared<const D: usize>(
    a: &Prepared<D>,
    b: &Prepared<D>,
    w1: f64,
    w2: f64,
) -> Result<(Vec<f64>, Vec<Component<D>>), NumericError> {
    let n = a.components.len() * b.components.len();
    let mut logs = Vec::with_capacity(n);
    let mut comps = Vec::with_capacity(n);
    for ca in &a.components {
        for cb in &b.components {
            logs.push(pair_log_weight(ca, cb, w1, w2)?);
            let info = ca.inv * w1 + cb.inv * w2;
            let cov = inverse_spd(&info)?;
            let mean = cov * (ca.inv * ca.mean * w1 + cb.inv * cb.mean * w2);
            comps.push(Component::new(0.0, mean, symmetrise(&cov)));
        }
    }
    Ok((logs, comps))
}

/// The unnormalised product `p1^ω1 · p2^ω2` as a mixture: one component per
/// pair with weight `w̃_ab`, covariance `P̄ = (ω1 P1a⁻¹ + ω2 P2b⁻¹)⁻¹` and
/// mean `m̄ = P̄ (ω1 P1a⁻¹ m1a + ω2 P2b⁻¹ m2b)`. Its total weight is `K`.
/// Works for densities and for PHD intensities alike.
pub fn product<const D: usize>(p1: &Mixture<D>, p2: &Mixture<D>, w1: f64, w2: f64) -> Result<Mixture<D>, NumericError> {
    let (logs, mut comps) = product_log(p1, p2, w1, w2)?;
    comps.iter_mut().zip(logs).for_each(|(c, l)| c.weight = l.exp());
    Ok(Mixture::new(comps))
}

/// GCI of two spatial densities: `(ln K, p1^ω1 p2^ω2 / K)`, normalised in
/// the log domain (for far-apart densities every `w̃_ab` underflows, yet the
/// normalised mixture is well defined).
pub fn fuse_densities<const D: usize>(
    p1: &Mixture<D>,
    p2: &Mixture<D>,
    w1: f64,
    w2: f64,
) -> Result<(f64, Mixture<D>), NumericError> {
    fuse_prepared(&Prepared::new(p1)?, &Prepared::new(p2)?, w1, w2)
}

/// [`fuse_densities`] on prepared mixtures.
pub fn fuse_prepared<const D: usize>(
    a: &Prepared<D>,
    b: &Prepared<D>,
    w1: f64,
    w2: f64,
) -> Result<(f64, Mixture<D>), NumericError> {
    let (logs, mut comps) = product_log_prepared(a, b, w1, w2)?;
    let log_k = log_sum_exp(logs.iter().copied());
    comps
        .iter_mut()
        .zip(&logs)
        .for_each(|(c, l)| c.weight = (l - log_k).exp());
    Ok((log_k, Mixture::new(comps)))
}

/// Existence probabilities are clipped to [ε, 1 − ε] before logs of r and 1 − r.
pub const EXISTENCE_EPS: f64 = 1e-12;

fn clip(r: f64) -> f64 {
    r.clamp(EXISTENCE_EPS, 1.0 - EXISTENCE_EPS)
}

/// `(ln a, ln b)` of the GCI of two Bernoulli tracks:
/// `a = r1^ω1 r2^ω2 K(ω1, ω2)`, `b = (1 − r1)^ω1 (1 − r2)^ω2`.
pub fn bernoulli_terms(r1: f64, r2: f64, log_k: f64, w1: f64, w2: f64) -> (f64, f64) {
    let (r1, r2) = (clip(r1), clip(r2));
    (
        w1 * r1.ln() + w2 * r2.ln() + log_k,
        w1 * (1.0 - r1).ln() + w2 * (1.0 - r2).ln(),
    )
}

/// The GCI of two Bernoulli tracks with weights ω1 + ω2 = 1: existence
/// `r = a / (a + b)` and density `p1^ω1 p2^ω2 / K` (docs/math.md section 6). The
/// label is `t1`'s. Also returns `ln(a + b)`, the pair's fusion likelihood
/// used by GCI-GMB.
pub fn fuse_tracks(t1: &Track, t2: &Track, w1: f64, w2: f64) -> Result<(Track, f64), NumericError> {
    fuse_tracks_prepared(
        (t1, &Prepared::new(&t1.density)?),
        (t2, &Prepared::new(&t2.density)?),
        w1,
        w2,
    )
}

/// [`fuse_tracks`] with each track's density already [`Prepared`] (as the
/// matching prepared it).
pub fn fuse_tracks_prepared(
    (t1, a): (&Track, &Prepared<4>),
    (t2, b): (&Track, &Prepared<4>),
    w1: f64,
    w2: f64,
) -> Result<(Track, f64), NumericError> {
    let (log_k, density) = fuse_prepared(a, b, w1, w2)?;
    let (la, lb) = bernoulli_terms(t1.existence, t2.existence, log_k, w1, w2);
    let log_ab = log_sum_exp([la, lb]);
    let existence = (la - log_ab).exp();
    Ok((
        Track {
            label: t1.label,
            existence: if existence.is_finite() { existence } else { 0.0 },
            density,
        },
        log_ab,
    ))
}

/// The Rényi divergence of order α between two Bernoulli tracks (β = 1 − α):
/// `C = −(1/β) ln((1 − r1)^α (1 − r2)^β + r1^α r2^β K(α, β))`. Zero for
/// identical tracks; for α = 0.5 it is `−2 ln(√((1−r1)(1−r2)) + √(r1 r2) BC)`.
pub fn renyi_cost(t1: &Track, t2: &Track, alpha: f64) -> Result<f64, NumericError> {
    let log_k = log_normaliser(&t1.density, &t2.density, alpha, 1.0 - alpha)?;
    Ok(renyi_from_log_k(t1.existence, t2.existence, log_k, alpha))
}

/// The Rényi cost of two tracks from their existences and `ln K(α, β)`.
pub fn renyi_from_log_k(r1: f64, r2: f64, log_k: f64, alpha: f64) -> f64 {
    let beta = 1.0 - alpha;
    let (la, lb) = bernoulli_terms(r1, r2, log_k, alpha, beta);
    // Rounding can leave a hair below zero for identical tracks.
    (-log_sum_exp([la, lb]) / beta).max(0.0)
}
