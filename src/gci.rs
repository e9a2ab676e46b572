//! Generalized covariance intersection (GCI) of Gaussian mixtures and of
//! Bernoulli tracks (math.md sections 5 and 6), and the Rényi-divergence cost
//! between two tracks (section 7).
//!
//! The power of a mixture uses the approximation of Battistelli et al.:
//! `(Σ_c w_c N(x; m_c, P_c))^ω ≈ Σ_c w_c^ω ρ(P_c, ω) N(x; m_c, P_c/ω)`, with
//! `ρ(P, ω) = sqrt(det(2π P/ω) / det(2π P)^ω)`, exact for one component.
//! The product of two powered components is a scaled Gaussian (covariance
//! intersection), so `p1^ω1 · p2^ω2` is again a mixture with one component
//! per pair and total weight `K(ω1, ω2) ≈ ∫ p1^ω1 p2^ω2 dx`.

use nalgebra::{SMatrix, SVector};

use crate::gaussian::{Component, LN_2PI, Mixture, NumericError, inverse_spd, log_det_spd, log_normal_pdf, log_sum_exp, symmetrise};
use crate::lmb::Track;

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
            Ok(Component::new((omega * c.weight.ln() + lr).exp(), c.mean, c.cov / omega))
        })
        .collect::<Result<_, NumericError>>()?;
    Ok(Mixture::new(comps))
}

/// Per-component quantities reused by every pair.
struct Prepared<const D: usize> {
    log_weight: f64,
    mean: SVector<f64, D>,
    cov: SMatrix<f64, D, D>,
    inv: SMatrix<f64, D, D>,
    log_rho: f64,
}

fn prepare<const D: usize>(p: &Mixture<D>, omega: f64) -> Result<Vec<Prepared<D>>, NumericError> {
    p.components
        .iter()
        .map(|c| {
            Ok(Prepared {
                log_weight: c.weight.ln(),
                mean: c.mean,
                cov: c.cov,
                inv: inverse_spd(&c.cov)?,
                log_rho: log_rho(log_det_spd(&c.cov)?, D, omega),
            })
        })
        .collect()
}

/// `ln w̃_ab = ω1 ln w1a + ω2 ln w2b + ln ρ(P1a, ω1) + ln ρ(P2b, ω2) + ln N(m1a − m2b; 0, P1a/ω1 + P2b/ω2)`.
fn pair_log_weight<const D: usize>(a: &Prepared<D>, b: &Prepared<D>, w1: f64, w2: f64) -> Result<f64, NumericError> {
    let (ln_n, _) = log_normal_pdf(&(a.mean - b.mean), &(a.cov / w1 + b.cov / w2))?;
    Ok(w1 * a.log_weight + w2 * b.log_weight + a.log_rho + b.log_rho + ln_n)
}

/// `ln K(ω1, ω2) = ln Σ_ab w̃_ab ≈ ln ∫ p1^ω1 p2^ω2 dx`.
pub fn log_normaliser<const D: usize>(p1: &Mixture<D>, p2: &Mixture<D>, w1: f64, w2: f64) -> Result<f64, NumericError> {
    let (a, b) = (prepare(p1, w1)?, prepare(p2, w2)?);
    let mut terms = Vec::with_capacity(a.len() * b.len());
    for ca in &a {
        for cb in &b {
            terms.push(pair_log_weight(ca, cb, w1, w2)?);
        }
    }
    Ok(log_sum_exp(terms.iter().copied()))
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
    let (a, b) = (prepare(p1, w1)?, prepare(p2, w2)?);
    let mut logs = Vec::with_capacity(a.len() * b.len());
    let mut comps = Vec::with_capacity(a.len() * b.len());
    for ca in &a {
        for cb in &b {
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
    let (logs, mut comps) = product_log(p1, p2, w1, w2)?;
    let log_k = log_sum_exp(logs.iter().copied());
    comps.iter_mut().zip(&logs).for_each(|(c, l)| c.weight = (l - log_k).exp());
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
/// `r = a / (a + b)` and density `p1^ω1 p2^ω2 / K` (math.md section 6). The
/// label is `t1`'s. Also returns `ln(a + b)`, the pair's fusion likelihood
/// used by GCI-GMB.
pub fn fuse_tracks(t1: &Track, t2: &Track, w1: f64, w2: f64) -> Result<(Track, f64), NumericError> {
    let (log_k, density) = fuse_densities(&t1.density, &t2.density, w1, w2)?;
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
    let beta = 1.0 - alpha;
    let log_k = log_normaliser(&t1.density, &t2.density, alpha, beta)?;
    let (la, lb) = bernoulli_terms(t1.existence, t2.existence, log_k, alpha, beta);
    // Rounding can leave a hair below zero for identical tracks.
    Ok((-log_sum_exp([la, lb]) / beta).max(0.0))
}
