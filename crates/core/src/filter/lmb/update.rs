//! The LMB measurement update (docs/math.md section 2), in four phases that
//! can each be checked on their own: [`gate`] the track–measurement pairs,
//! split them into independent [`groups`], compute the association
//! [`marginals`] of every group from its K best joint associations, and form
//! the [`posterior`] tracks. [`update`] runs the four in order.
//!
//! With `η_i(j) = r_i P_D q_ij / κ` for a detection and `η_i(∅) = 1 − r_i P_D`
//! for "no measurement", every joint association θ has weight `Π_i η_i(θ(i))`.
//! "No measurement" is the union of the two outcomes *absent* (weight
//! `1 − r_i`) and *missed* (`r_i (1 − P_D)`): no other track can tell them
//! apart, so merging them into one column is exact and halves the matrix, and
//! within it the track exists with probability `ρ_i = r_i (1 − P_D) / (1 − r_i P_D)`.

use std::f64::consts::{PI, TAU};
use std::ops::Range;

use crate::models::{MeasurementKind, SensorModel};
use crate::numerics::assignment::murty_within;
use crate::numerics::gaussian::{Component, Mixture, NumericError, log_sum_exp};
use crate::numerics::groups::bipartite_components;
use crate::numerics::kalman::{Innovation, UpdateTerms};

use crate::numerics::partial::miss_matrix;
use crate::numerics::spatial::{Aabb, BoxIndex};
use crate::types::{Measurement, Track};

use super::LmbParams;

/// Existence probabilities are kept just below one so that `ln(1 − r P_D)`
/// stays finite when P_D = 1.
const MAX_EXISTENCE: f64 = 1.0 - 1e-12;

/// The output of one LMB measurement update.
#[derive(Clone, Debug)]
pub struct UpdateOutput {
    /// Updated tracks, in the order of the predicted tracks, before mixture
    /// management and truncation.
    pub tracks: Vec<Track>,
    /// `r_U(z_j)`: the probability that measurement j was assigned to a track.
    pub assigned: Vec<f64>,
}

/// A gated (track, measurement) pair.
#[derive(Clone, Debug)]
pub struct Pair {
    pub track: usize,
    pub meas: usize,
    /// `ln q_ij = ln Σ_c w_c N(z_j; H m_c, S_c)`.
    pub log_q: f64,
    /// Where the pair's `ln N(z_j; H m_c, S_c)` per component start in
    /// [`Gated::component_ll`].
    ll_start: usize,
}

/// The pairs inside the gate, with the measurement-independent Kalman terms
/// of every component (computed once per component, used again by
/// [`posterior`]).
#[derive(Clone, Debug)]
pub struct Gated {
    /// Kalman terms per track, per component (none for a track without a
    /// gated pair: nothing updates it).
    pub terms: Vec<Vec<UpdateTerms<4, 2>>>,
    pub pairs: Vec<Pair>,
    /// Every track's pairs: a range of `pairs`, which are in track order.
    pub pairs_of_track: Vec<Range<usize>>,
    /// Every pair's per-component log likelihoods, one flat array.
    component_ll: Vec<f64>,
    /// Detection per track: uniform (the scalar P_D), or per component
    /// under a field of view.
    pub detection: Detection,
    /// `ln κ(z_j)` of every measurement.
    pub ln_clutter: Vec<f64>,
}

/// P_D as the update uses it (docs/math.md section 15). Without a field of
/// view it is the sensor's scalar and every formula is the paper's; with
/// one, a component's P_D is that of its mean, a track's is the
/// mixture's average `P̄_i = Σ_c w_c P_D(m_c)`, and `q_ij` carries the
/// components' P_D: `q_ij = Σ_c w_c P_D(m_c) N(z_j; ẑ_c, S_c) / P̄_i`,
/// stored (as `log_q`) multiplied by `P̄_i`.
#[derive(Clone, Debug)]
pub enum Detection {
    Uniform(f64),
    /// `(P̄_i, [P_D(m_c)])` per track.
    PerComponent(Vec<(f64, Vec<f64>)>),
}

impl Detection {
    fn of(predicted: &[Track], sensor: &SensorModel) -> Self {
        if sensor.uniform_detection() {
            return Self::Uniform(sensor.detection_probability);
        }
        Self::PerComponent(
            predicted
                .iter()
                .map(|t| {
                    let pd: Vec<f64> = t
                        .density
                        .components
                        .iter()
                        .map(|c| sensor.detection_probability_at(&c.mean))
                        .collect();
                    let total: f64 = t.density.components.iter().map(|c| c.weight).sum();
                    let mean = t
                        .density
                        .components
                        .iter()
                        .zip(&pd)
                        .map(|(c, p)| c.weight * p)
                        .sum::<f64>()
                        / total;
                    (if mean.is_finite() { mean.clamp(0.0, 1.0) } else { 0.0 }, pd)
                })
                .collect(),
        )
    }

    /// `P̄_i`, the probability that track i is detected if it exists.
    pub fn track(&self, i: usize) -> f64 {
        match self {
            Self::Uniform(pd) => *pd,
            Self::PerComponent(v) => v[i].0,
        }
    }

    /// The term `ln P_D` of the detection cost: `ln P_D` when uniform, 0
    /// when `log_q` already carries the components' P_D.
    fn ln_factor(&self) -> f64 {
        match self {
            Self::Uniform(pd) => pd.ln(),
            Self::PerComponent(_) => 0.0,
        }
    }

    /// `ln P_D(m_c)` of the components of track i, when per component.
    fn ln_components(&self, i: usize) -> Option<impl Iterator<Item = f64> + '_> {
        match self {
            Self::Uniform(_) => None,
            Self::PerComponent(v) => Some(v[i].1.iter().map(|p| p.ln())),
        }
    }
}

impl Gated {
    /// `ln N(z_j; H m_c, S_c)` of each component c of the pair's track.
    pub fn component_ll(&self, pair: &Pair) -> &[f64] {
        // A paired track has its terms, one per component.
        &self.component_ll[pair.ll_start..pair.ll_start + self.terms[pair.track].len()]
    }
}

/// Phase 1: the pairs whose innovation lies inside the ellipsoidal gate for
/// at least one component, with their predicted likelihoods
/// `q_ij = Σ_c w_c N(z_j; H m_c, H P_c Hᵀ + R)` (for a nonlinear sensor,
/// `ẑ_c` and `S_c` from [`SensorModel::innovation`]; gating is in
/// measurement space, a bearing's box searched across ±π). A track that
/// lies wholly outside the field of view (`P̄_i = 0`) is gated with nothing.
///
/// The gate `νᵀ S⁻¹ ν ≤ γ` implies `ν_x² ≤ γ S_xx` and `ν_y² ≤ γ S_yy`
/// (a marginal of the quadratic form), so every gated measurement lies in
/// the box `H m_c ± √(γ diag S)` of some component: a spatial index over the
/// measurements hands each track the ones in the union of its boxes, and
/// only those are tested exactly. The pairs are those of the all-pairs loop,
/// in the same order, at a cost that grows with the pairs found rather than
/// with tracks × measurements.
pub fn gate(
    predicted: &[Track],
    measurements: &[Measurement],
    sensor: &SensorModel,
    params: &LmbParams,
) -> Result<Gated, NumericError> {
    let threshold = params.gate_threshold();
    let innovations: Vec<Vec<Innovation<4, 2>>> = predicted
        .iter()
        .map(|t| {
            t.density
                .components
                .iter()
                .map(|c| sensor.innovation(&c.mean, &c.cov))
                .collect::<Result<Vec<_>, _>>()
        })
        .collect::<Result<_, _>>()?;
    let detection = Detection::of(predicted, sensor);
    let bearing = sensor.kind == MeasurementKind::RangeBearing;
    let mut pairs = Vec::new();
    let mut pairs_of_track = vec![0..0; predicted.len()];
    let mut scratch: Vec<f64> = Vec::new();
    let mut component_ll: Vec<f64> = Vec::new();
    let index = BoxIndex::new(measurements.iter().map(|z| Aabb::point([z.x, z.y])).collect());
    let mut candidates = Vec::new();
    for (i, track) in predicted.iter().enumerate() {
        let first = pairs.len();
        let reach = gate_box(&innovations[i], threshold).filter(|_| detection.track(i) > 0.0);
        let Some(reach) = reach else {
            pairs_of_track[i] = first..first;
            continue;
        };
        search(&index, &reach.padded(), bearing, &mut candidates);
        let ln_pd: Option<Vec<f64>> = detection.ln_components(i).map(Iterator::collect);
        for &j in &candidates {
            let z = &measurements[j];
            let mut inside = false;
            scratch.clear();
            scratch.extend(innovations[i].iter().map(|t| {
                let (ll, maha2) = t.log_likelihood(z);
                inside |= maha2 <= threshold;
                ll
            }));
            if inside {
                let weighted = track.density.components.iter().zip(&scratch);
                let log_q = match &ln_pd {
                    None => log_sum_exp(weighted.map(|(c, ll)| c.weight.ln() + ll)),
                    Some(ln_pd) => log_sum_exp(weighted.zip(ln_pd).map(|((c, ll), p)| c.weight.ln() + p + ll)),
                };
                pairs.push(Pair {
                    track: i,
                    meas: j,
                    log_q,
                    ll_start: component_ll.len(),
                });
                component_ll.extend_from_slice(&scratch);
            }
        }
        pairs_of_track[i] = first..pairs.len();
    }
    // Gains and updated covariances only for tracks that some measurement updates.
    let terms = predicted
        .iter()
        .zip(innovations)
        .zip(&pairs_of_track)
        .map(|((t, inn), pairs)| {
            if pairs.is_empty() {
                return Vec::new();
            }
            t.density
                .components
                .iter()
                .zip(inn)
                .map(|(c, inn)| sensor.complete(inn, &c.mean, &c.cov))
                .collect()
        })
        .collect();
    Ok(Gated {
        terms,
        pairs,
        pairs_of_track,
        component_ll,
        detection,
        ln_clutter: measurements.iter().map(|z| sensor.clutter_density(z).ln()).collect(),
    })
}

/// The measurements in `query`; for bearings (the second coordinate) also
/// those in its copies shifted by ±2π, so a box across ±π finds reports on
/// both sides. Ascending, each once.
fn search(index: &BoxIndex, query: &Aabb, bearing: bool, out: &mut Vec<usize>) {
    index.intersecting(query, out);
    if !bearing || (query.lo[1] >= -PI && query.hi[1] <= PI) {
        return;
    }
    let mut more = Vec::new();
    for shift in [-TAU, TAU] {
        let moved = Aabb {
            lo: [query.lo[0], query.lo[1] + shift],
            hi: [query.hi[0], query.hi[1] + shift],
        };
        index.intersecting(&moved, &mut more);
        out.extend_from_slice(&more);
    }
    out.sort_unstable();
    out.dedup();
}

/// The union over a track's components of their gate boxes
/// `H m_c ± √(γ diag S_c)`; None for a track without components.
fn gate_box(innovations: &[Innovation<4, 2>], threshold: f64) -> Option<Aabb> {
    innovations
        .iter()
        .map(|t| {
            let half = [
                (threshold * t.innovation_var[0]).sqrt(),
                (threshold * t.innovation_var[1]).sqrt(),
            ];
            Aabb::around([t.predicted[0], t.predicted[1]], half)
        })
        .reduce(|a, b| a.union(&b))
}

/// Tracks and measurements linked by gated pairs: no association in one
/// group changes the weight of any in another, so each is solved alone.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Group {
    /// Track indices, ascending.
    pub tracks: Vec<usize>,
    /// Measurement indices, ascending.
    pub measurements: Vec<usize>,
}

/// Phase 2: the connected components of the bipartite graph of gated pairs
/// over `n` tracks and `m` measurements. Every track is in exactly one group;
/// measurements that no track gates are in none. Groups are ordered by their
/// smallest track.
pub fn groups(n: usize, m: usize, pairs: &[Pair]) -> Vec<Group> {
    bipartite_components(n, m, pairs.iter().map(|p| (p.track, p.meas)))
        .into_iter()
        .map(|c| Group {
            tracks: c.left,
            measurements: c.right,
        })
        .collect()
}

/// Marginal association weights of every track and measurement.
#[derive(Clone, Debug, PartialEq)]
pub struct Marginals {
    /// Per gated pair: the probability that its track took its measurement.
    pub detection: Vec<f64>,
    /// Per track: the probability that it took no measurement.
    pub none: Vec<f64>,
    /// Per measurement: `r_U(z_j)`, the probability that some track took it.
    pub assigned: Vec<f64>,
}

/// Phase 3: the association marginals from the K best joint associations
/// of each group (Murty on the cost `−ln η`, one row per track, columns the
/// group's measurements and then one private "no measurement" column per
/// track), with their weights normalised over the associations kept.
pub fn marginals(predicted: &[Track], m: usize, gated: &Gated, groups: &[Group], params: &LmbParams) -> Marginals {
    let mut out = Marginals {
        detection: vec![0.0; gated.pairs.len()],
        none: vec![0.0; predicted.len()],
        assigned: vec![0.0; m],
    };
    for group in groups {
        group_marginals(predicted, gated, group, params, &mut out);
    }
    out
}

fn group_marginals(predicted: &[Track], gated: &Gated, group: &Group, params: &LmbParams, out: &mut Marginals) {
    let (tracks, meas) = (&group.tracks, &group.measurements);
    if meas.is_empty() {
        // A lone track with no gated measurement: "no measurement" for sure.
        tracks.iter().for_each(|&i| out.none[i] = 1.0);
        return;
    }
    if tracks.len() > params.exact_group_limit {
        propagated_marginals(predicted, gated, group, out);
        return;
    }
    let ln_pd = gated.detection.ln_factor();
    // Row i: detection of measurement j at −ln(r P_D q_ij / κ_j), or no
    // measurement at −ln(1 − r P_D) (absent or missed, docs/math.md §2).
    let ln_detect = |i: usize, j: usize| predicted[i].existence.min(MAX_EXISTENCE).ln() + ln_pd - gated.ln_clutter[j];
    let costs = miss_matrix(
        tracks,
        meas,
        |i| {
            gated.pairs_of_track[i].clone().map(move |p| {
                let pair = &gated.pairs[p];
                (pair.meas, -(ln_detect(i, pair.meas) + pair.log_q))
            })
        },
        |i| -(1.0 - predicted[i].existence.min(MAX_EXISTENCE) * gated.detection.track(i)).ln(),
    );
    let max_excess = -params.min_hypothesis_weight.ln();
    let hypotheses = murty_within(&costs, params.max_hypotheses, max_excess);
    let Some(best) = hypotheses.first().map(|h| h.cost) else {
        // No feasible association (only possible with P_D = 1 and r = 1
        // rows that have no measurement): keep the tracks unchanged.
        tracks.iter().for_each(|&i| out.none[i] = 1.0);
        return;
    };
    let weights: Vec<f64> = hypotheses.iter().map(|h| (best - h.cost).exp()).collect();
    let total: f64 = weights.iter().sum();
    for (h, w) in hypotheses.iter().zip(&weights) {
        let w = w / total;
        for (row, &col) in h.cols.iter().enumerate() {
            let i = tracks[row];
            if col >= meas.len() {
                out.none[i] += w;
            } else {
                let j = meas[col];
                out.assigned[j] += w;
                let p = gated.pairs_of_track[i]
                    .clone()
                    .find(|&p| gated.pairs[p].meas == j)
                    .expect("finite cost implies a gated pair");
                out.detection[p] += w;
            }
        }
    }
}

/// Most sweeps of belief propagation; it converges in tens on association
/// problems, and a sweep costs one pass over the group's pairs.
const MAX_SWEEPS: usize = 200;

/// Convergence: the largest change of a measurement-to-track message.
const SWEEP_TOLERANCE: f64 = 1e-10;

/// The association marginals of a group by loopy belief propagation on the
/// bipartite association graph (Williams & Lau 2014). With
/// `ψ_ij = η_i(j) / η_i(∅)`, track i sends measurement j
/// `μ_ij = ψ_ij / (1 + Σ_{j'≠j} ψ_ij' ν_j'i)` and measurement j sends
/// track i `ν_ji = 1 / (1 + Σ_{i'≠i} μ_i'j)`, from `ν = 1`; at the fixed
/// point `P(θ(i) = j) = ψ_ij ν_ji / (1 + Σ_j' ψ_ij' ν_j'i)` and
/// `P(θ(i) = ∅) = 1 / (1 + Σ_j' ψ_ij' ν_j'i)`. The iteration converges on
/// this graph (Williams & Lau prove it), is exact when the graph is a forest,
/// and costs `O(pairs)` a sweep however large the group: deterministic, with
/// no sampling and no truncation to K associations.
fn propagated_marginals(predicted: &[Track], gated: &Gated, group: &Group, out: &mut Marginals) {
    let ln_pd = gated.detection.ln_factor();
    // Pairs by track (row); ψ in the log domain, capped so sums stay finite.
    let mut pair_ids: Vec<usize> = Vec::new();
    let mut row_start = vec![0];
    let mut psi: Vec<f64> = Vec::new();
    let mut col: Vec<usize> = Vec::new();
    for &i in &group.tracks {
        let r = predicted[i].existence.min(MAX_EXISTENCE);
        let ln_none = (1.0 - r * gated.detection.track(i)).ln();
        for p in gated.pairs_of_track[i].clone() {
            let pair = &gated.pairs[p];
            let ln_psi = r.ln() + ln_pd - gated.ln_clutter[pair.meas] - ln_none + pair.log_q;
            psi.push(if ln_psi.is_nan() { 0.0 } else { ln_psi.min(600.0).exp() });
            col.push(
                group
                    .measurements
                    .binary_search(&pair.meas)
                    .expect("a gated measurement is in its group"),
            );
            pair_ids.push(p);
        }
        row_start.push(psi.len());
    }
    let (mut nu, mut mu) = (vec![1.0; psi.len()], vec![0.0; psi.len()]);
    let mut col_sum = vec![0.0; group.measurements.len()];
    let rows = |t: usize| row_start[t]..row_start[t + 1];
    for _ in 0..MAX_SWEEPS {
        for t in 0..group.tracks.len() {
            let s: f64 = rows(t).map(|e| psi[e] * nu[e]).sum();
            rows(t).for_each(|e| mu[e] = psi[e] / (1.0 + (s - psi[e] * nu[e]).max(0.0)));
        }
        col_sum.fill(0.0);
        (0..psi.len()).for_each(|e| col_sum[col[e]] += mu[e]);
        let mut change = 0.0_f64;
        for e in 0..psi.len() {
            let next = 1.0 / (1.0 + (col_sum[col[e]] - mu[e]).max(0.0));
            change = change.max((next - nu[e]).abs());
            nu[e] = next;
        }
        if change < SWEEP_TOLERANCE {
            break;
        }
    }
    for (t, &i) in group.tracks.iter().enumerate() {
        let denom = 1.0 + rows(t).map(|e| psi[e] * nu[e]).sum::<f64>();
        out.none[i] = 1.0 / denom;
        for e in rows(t) {
            let w = psi[e] * nu[e] / denom;
            out.detection[pair_ids[e]] = w;
            out.assigned[gated.pairs[pair_ids[e]].meas] += w;
        }
    }
}

/// Phase 4: the posterior tracks, `r'_i = Σ_θ w_θ ([θ(i) = j] + [θ(i) = ∅] ρ_i)`
/// and `p'_i` the matching mixture of the Kalman-updated densities
/// `p_i^(j)` (component weights ∝ `w_c N(z_j; H m_c, S_c)`) and the
/// predicted density, renormalised to one.
pub fn posterior(
    predicted: &[Track],
    measurements: &[Measurement],
    gated: &Gated,
    marginals: &Marginals,
) -> Vec<Track> {
    predicted
        .iter()
        .enumerate()
        .map(|(i, track)| {
            let pd = gated.detection.track(i);
            let r = track.existence.min(MAX_EXISTENCE);
            let rho = r * (1.0 - pd) / (1.0 - r * pd);
            let missed = marginals.none[i] * rho;
            let mut existence = missed;
            let mut components: Vec<Component<4>> = Vec::new();
            if missed > 0.0 {
                let cs = track.density.components.iter();
                match &gated.detection {
                    Detection::Uniform(_) => {
                        components.extend(cs.map(|c| Component::new(missed * c.weight, c.mean, c.cov)));
                    }
                    // The missed density ∝ Σ_c w_c (1 − P_D(m_c)) N_c.
                    Detection::PerComponent(v) => components.extend(
                        cs.zip(&v[i].1)
                            .map(|(c, p)| Component::new(missed * c.weight * (1.0 - p) / (1.0 - pd), c.mean, c.cov)),
                    ),
                }
            }
            for p in gated.pairs_of_track[i].clone() {
                let w = marginals.detection[p];
                if w <= 0.0 {
                    continue;
                }
                existence += w;
                let pair = &gated.pairs[p];
                let z = &measurements[pair.meas];
                let mut ln_pd = gated.detection.ln_components(i);
                for ((c, t), ll) in track
                    .density
                    .components
                    .iter()
                    .zip(&gated.terms[i])
                    .zip(gated.component_ll(pair))
                {
                    let ln_w = match ln_pd.as_mut().and_then(Iterator::next) {
                        None => c.weight.ln() + ll,
                        Some(p) => c.weight.ln() + p + ll,
                    };
                    let wc = w * (ln_w - pair.log_q).exp();
                    components.push(Component::new(wc, t.updated_mean(z), t.cov));
                }
            }
            let mut density = Mixture::new(components);
            density.rescale_to(1.0);
            Track {
                label: track.label,
                existence: existence.min(1.0),
                density,
            }
        })
        .collect()
}

/// The LMB measurement update: [`gate`], [`groups`], [`marginals`],
/// [`posterior`].
pub fn update(
    predicted: &[Track],
    measurements: &[Measurement],
    sensor: &SensorModel,
    params: &LmbParams,
) -> Result<UpdateOutput, NumericError> {
    let gated = gate(predicted, measurements, sensor, params)?;
    let groups = groups(predicted.len(), measurements.len(), &gated.pairs);
    let marginals = marginals(predicted, measurements.len(), &gated, &groups, params);
    let tracks = posterior(predicted, measurements, &gated, &marginals);
    Ok(UpdateOutput {
        tracks,
        assigned: marginals.assigned,
    })
}
