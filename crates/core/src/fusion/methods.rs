//! The fusion methods: GCI-LSM (the paper's Algorithm 1) and its baselines
//! GCI-LMB, GCI-GMB and GCI-PHD (docs/math.md sections 6–8).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::numerics::assignment::{Assignment, k_best_sums, murty};
use crate::numerics::gaussian::{Component, GmParams, Mixture, NumericError, log_sum_exp};
use crate::numerics::partial::miss_groups;
use crate::types::{FusedTrack, Label, Source, Track};

pub use super::coverage::SensorPosterior;
use super::coverage::{Coverage, Step, Weighed};
use super::gci::{self, Prepared, fuse_tracks, fuse_tracks_prepared};
use super::matching::{SparseCosts, match_sparse, match_sparse_by_existence, prepare, prepared_matching_costs};
use super::weights::{WeightRule, fold_weights};

/// Parameters of the fusion methods.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FusionParams {
    /// α of the Rényi divergence used as matching cost (β = 1 − α).
    pub alpha: f64,
    /// Γm, the LS-M threshold: a pair is matched only when its cost is below
    /// it. For confident tracks of one target the α = 0.5 cost is about half
    /// a χ²₄ variate (mean 2, 99.9 % quantile 9.2); for disjoint densities it
    /// saturates at `−2 ln √((1 − r1)(1 − r2))` (13.8 at r = 0.999).
    pub match_threshold: f64,
    /// Spatial gate (nats): a pair can be matched only when its densities
    /// overlap, `−ln K(α, β) ≤ gate`. Without it a track with r near 0.5 (one
    /// missed detection) is as "close" in Rényi divergence to any unlikely
    /// track anywhere as to its true partner, since the divergence of two
    /// Bernoullis is bounded by their existence terms. For one target seen by
    /// two sensors `−ln K` is about a quarter of a χ²₄ variate (mean 1).
    pub spatial_gate: f64,
    /// K, the fusion maps kept by GCI-GMB.
    pub gmb_hypotheses: usize,
    /// Mixture management of fused track densities.
    pub mixture: GmParams,
    /// Mixture management of the fused PHD intensity (GCI-PHD).
    pub phd_mixture: GmParams,
    /// Sensor weights.
    pub weights: WeightRule,
    /// Edges `[a, b]` of the sensor graph (sensor ids) for Metropolis weights;
    /// empty means fully connected.
    pub edges: Vec<[u32; 2]>,
    /// Feed the fused posterior back as every local filter's next prior.
    pub feedback: bool,
    /// What GCI-LSM does with a track that finds no match (docs/math.md
    /// section 7): `drop` it, as the paper does, or fuse it with a
    /// counterpart at the existence `floor`.
    pub unmatched: Unmatched,
    /// The existence of that counterpart: a track a sensor's LMB does not
    /// hold had r below the local filters' truncation threshold.
    pub unmatched_floor: f64,
    /// Time between fusion instants (s; default `motion.period`): with
    /// sensors on their own clocks, the fusion runs at `i · period`
    /// (docs/math.md section 18).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub period: Option<f64>,
    /// An input whose latest posterior is older than this at an instant
    /// (s) is left out of it (default: none is).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_age: Option<f64>,
    /// ε (s): a posterior up to this long after an instant serves it,
    /// predicted back to it (docs/math.md section 18; by default five times
    /// the sensors' largest jitter σ, at most a quarter of the period:
    /// `Scenario::fusion_tolerance`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tolerance: Option<f64>,
    /// What GCI-LSM's matching charges for a track left unmatched: Γm/2
    /// (the paper) or its divergence from no track (docs/math.md section 18).
    #[serde(skip_serializing_if = "MissCost::is_threshold")]
    pub miss_cost: MissCost,
}

/// The cost of an unmatched track in GCI-LSM's label-space matching.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MissCost {
    /// Γm/2 on each side, whatever the track (the paper).
    #[default]
    Threshold,
    /// The track's Rényi divergence from no track, at most Γm/2: cheap for
    /// an unlikely track, dear for a confident one.
    Existence,
}

impl MissCost {
    fn is_threshold(&self) -> bool {
        *self == MissCost::Threshold
    }
}

/// GCI-LSM's treatment of a track without a match in a step of the fold.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Unmatched {
    /// Left out of the fused density (the paper; its scenarios pin it).
    Drop,
    /// Fused with the other side's counterpart: a Bernoulli at the existence
    /// floor with the track's own density. The default: with it, an added
    /// sensor never makes the fusion worse (docs/results.md, "More sensors never
    /// hurt").
    #[default]
    Floor,
}

impl Default for FusionParams {
    fn default() -> Self {
        Self {
            alpha: 0.5,
            match_threshold: 10.0,
            spatial_gate: 10.0,
            gmb_hypotheses: 10,
            mixture: GmParams::default(),
            phd_mixture: GmParams {
                max_components: 100,
                ..GmParams::default()
            },
            weights: WeightRule::Equal,
            edges: Vec::new(),
            feedback: false,
            unmatched: Unmatched::Floor,
            unmatched_floor: 1e-4,
            period: None,
            max_age: None,
            tolerance: None,
            miss_cost: MissCost::Threshold,
        }
    }
}

/// Failure of a fusion step.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FusionError {
    #[error("fusing {input}")]
    Numeric {
        input: Source,
        #[source]
        cause: NumericError,
    },
    #[error("fusion weights must be positive and finite, found {0}")]
    BadWeight(f64),
}

fn start(first: &SensorPosterior) -> Vec<FusedTrack> {
    first
        .tracks
        .iter()
        .map(|t| FusedTrack {
            track: t.clone(),
            sources: vec![(first.source, t.label)],
        })
        .collect()
}

fn check_weights(inputs: &[SensorPosterior]) -> Result<(), FusionError> {
    match inputs.iter().find(|s| !(s.weight.is_finite() && s.weight > 0.0)) {
        Some(s) => Err(FusionError::BadWeight(s.weight)),
        None => Ok(()),
    }
}

/// GCI fusion of the given pairs of `fused` and `next` tracks, each with
/// its fused track's weights; unpaired tracks vanish (they fuse with an
/// empty Bernoulli). `prepared` holds both sides' densities when the caller
/// prepared them already (for matching); otherwise only the paired tracks
/// are prepared.
fn fuse_pairs(
    step: &Step,
    prepared: Option<(&[Prepared<4>], &[Prepared<4>])>,
    pairs: &[(usize, usize)],
    mixture: &GmParams,
) -> Result<Vec<Weighed>, FusionError> {
    let (fused, next) = (step.fused, step.next);
    pairs
        .iter()
        .map(|&(i, j)| {
            let (w1, w2) = step.weights[i];
            let (t1, t2) = (&fused[i].track, &next.tracks[j]);
            let (mut track, _) = match prepared {
                Some((p1, p2)) => fuse_tracks_prepared((t1, &p1[i]), (t2, &p2[j]), w1, w2),
                None => fuse_tracks(t1, t2, w1, w2),
            }
            .map_err(|cause| FusionError::Numeric {
                input: next.source,
                cause,
            })?;
            track.density.manage_density(mixture);
            let mut sources = fused[i].sources.clone();
            sources.push((next.source, next.tracks[j].label));
            Ok((FusedTrack { track, sources }, step.share_after(i)))
        })
        .collect()
}

/// Algorithm 1's loop as a value: the result so far, each track with the
/// total weight of the inputs that could see it (its fusing set,
/// [`super::coverage`]). Start from sensor 1, then fold the others in one
/// at a time and in order with a step on the result so far and the next
/// sensor, the weights keeping every sensor's overall share equal to its
/// input weight. A caller that receives the sensors one by one (a fusion
/// node) folds each in as it comes, with the same arithmetic as one call
/// with all of them.
#[derive(Clone, Debug)]
pub struct Fold {
    fused: Vec<FusedTrack>,
    /// `W_i` of every fused track.
    shares: Vec<f64>,
    /// The weight and coverage of every input so far, in order.
    inputs: Vec<(f64, Coverage)>,
}

impl Fold {
    /// The fold of the first sensor alone.
    pub fn start(first: &SensorPosterior) -> Result<Self, FusionError> {
        check_weights(std::slice::from_ref(first))?;
        let fused = start(first);
        Ok(Self {
            shares: vec![first.weight; fused.len()],
            fused,
            inputs: vec![(first.weight, first.coverage)],
        })
    }

    fn push(
        &mut self,
        next: &SensorPosterior,
        step: impl FnOnce(&Step) -> Result<Vec<Weighed>, FusionError>,
    ) -> Result<(), FusionError> {
        check_weights(std::slice::from_ref(next))?;
        let out = step(&Step::new(&self.fused, &self.shares, &self.inputs, next))?;
        (self.fused, self.shares) = out.into_iter().unzip();
        self.inputs.push((next.weight, next.coverage));
        Ok(())
    }

    /// Folds `next` in with GCI-LSM's step (see [`gci_lsm`]).
    pub fn push_lsm(&mut self, next: &SensorPosterior, params: &FusionParams) -> Result<(), FusionError> {
        self.push(next, |step| lsm_step(step, params))
    }

    /// The fused tracks.
    pub fn into_tracks(self) -> Vec<FusedTrack> {
        self.fused
    }
}

/// The skeleton shared by the LMB fusion methods: [`Fold`] over all inputs
/// (their weights checked first, so a bad one costs no work).
fn fold_sensors(
    inputs: &[SensorPosterior],
    mut step: impl FnMut(&Step) -> Result<Vec<Weighed>, FusionError>,
) -> Result<Vec<FusedTrack>, FusionError> {
    check_weights(inputs)?;
    let Some((first, rest)) = inputs.split_first() else {
        return Ok(Vec::new());
    };
    let mut fold = Fold::start(first)?;
    for next in rest {
        fold.push(next, &mut step)?;
    }
    Ok(fold.into_tracks())
}

/// GCI-LSM, the paper's Algorithm 1.
///
/// Inputs: the posteriors π_s of sensors s = 1..N (LMB, so the set marginal
/// of each label, Step 1 / Proposition 1, is the track itself).
/// Initial: π_ω = π_1. For s = 2..N: (1) obtain the consensual label space of
/// π_ω and π_s by the assignment on the Rényi cost; (2) GCI-fuse π_ω and π_s
/// on it. Return π_ω.
pub fn gci_lsm(inputs: &[SensorPosterior], params: &FusionParams) -> Result<Vec<FusedTrack>, FusionError> {
    fold_sensors(inputs, |step| lsm_step(step, params))
}

/// One step of Algorithm 1's loop: π_ω ← π_ω fused with π_s, on the tracks
/// that each side could have seen (all of them, in the paper).
fn lsm_step(step: &Step, params: &FusionParams) -> Result<Vec<Weighed>, FusionError> {
    let (fused, next) = (step.fused, step.next);
    let numeric = |cause| FusionError::Numeric {
        input: next.source,
        cause,
    };
    let tracks: Vec<&Track> = fused.iter().map(|f| &f.track).collect();
    let (p1, p2) = (
        prepare(tracks.iter().copied()).map_err(numeric)?,
        prepare(next.tracks).map_err(numeric)?,
    );
    // 1) The consensual label space.
    let costs = prepared_matching_costs((&tracks, &p1), (next.tracks, &p2), params.alpha, params.spatial_gate)
        .map_err(numeric)?;
    let costs = step.restrict(costs);
    let consensual = match params.miss_cost {
        MissCost::Threshold => match_sparse(&costs, params.match_threshold),
        MissCost::Existence => {
            let r1: Vec<f64> = tracks.iter().map(|t| t.existence).collect();
            let r2: Vec<f64> = next.tracks.iter().map(|t| t.existence).collect();
            match_sparse_by_existence(&costs, &r1, &r2, params.alpha, params.match_threshold)
        }
    };
    // 2) GCI fusion on it.
    let mut out = fuse_pairs(step, Some((&p1, &p2)), &consensual, &params.mixture)?;
    if params.unmatched == Unmatched::Floor {
        keep_unmatched(&mut out, step, &consensual, params.unmatched_floor);
    }
    let mut free = out
        .iter()
        .map(|(f, _)| &f.track)
        .chain(fused.iter().map(|f| &f.track))
        .filter(|t| t.label.birth_scan == u32::MAX)
        .map(|t| t.label.index + 1)
        .max()
        .unwrap_or(0);
    step.pass_through(&mut out, |_, _| {
        free += 1;
        Label::new(u32::MAX, free - 1)
    });
    Ok(out)
}

/// The existence of the GCI of a track (r, p) with weight `w_own` and a
/// counterpart (floor, p) with weight `w_other`: the densities are the
/// same, so `K = ∫ p^w_own p^w_other = 1` and the fused density is p.
pub fn fused_with_floor(r: f64, floor: f64, w_own: f64, w_other: f64) -> f64 {
    let (la, lb) = gci::bernoulli_terms(r, floor, 0.0, w_own, w_other);
    (la - log_sum_exp([la, lb])).exp()
}

/// `Unmatched::Floor`: every track of either side without a match is fused
/// with a counterpart at `floor`, and kept unless its existence falls below
/// the floor (which an LMB would not keep either). Tracks of `next` get
/// labels of their own, `(u32::MAX, i)`, distinct from every other in the
/// fold (consensus labels are assigned from the sources afterwards).
fn keep_unmatched(out: &mut Vec<Weighed>, step: &Step, pairs: &[(usize, usize)], floor: f64) {
    let (fused, next) = (step.fused, step.next);
    let (mut in1, mut in2) = (vec![false; fused.len()], vec![false; next.tracks.len()]);
    for &(i, j) in pairs {
        (in1[i], in2[j]) = (true, true);
    }
    // Only the tracks each side could have seen: the others pass through.
    for (i, f) in fused.iter().enumerate().filter(|&(i, _)| !in1[i] && step.seen[i]) {
        let (w1, w2) = step.weights[i];
        let r = fused_with_floor(f.track.existence, floor, w1, w2);
        if r >= floor {
            let mut track = f.track.clone();
            track.existence = r;
            let sources = f.sources.clone();
            out.push((FusedTrack { track, sources }, step.share_after(i)));
        }
    }
    let mut index = fused
        .iter()
        .filter(|f| f.track.label.birth_scan == u32::MAX)
        .map(|f| f.track.label.index + 1)
        .max()
        .unwrap_or(0);
    for (j, t) in next
        .tracks
        .iter()
        .enumerate()
        .filter(|&(j, _)| !in2[j] && step.before[j] > 0.0)
    {
        let (w_next, w_before) = step.next_weights(j);
        let r = fused_with_floor(t.existence, floor, w_next, w_before);
        if r >= floor {
            let track = Track {
                label: Label::new(u32::MAX, index),
                existence: r,
                density: t.density.clone(),
            };
            let sources = vec![(next.source, t.label)];
            out.push((FusedTrack { track, sources }, step.next_share_after(j)));
            index += 1;
        }
    }
}

/// GCI-LMB (Fantacci et al.): the same fold, pairing tracks that carry the
/// same label on both sides, with no matching. Labels on one side only
/// vanish; under label-space mismatch this loses targets.
pub fn gci_lmb(inputs: &[SensorPosterior], params: &FusionParams) -> Result<Vec<FusedTrack>, FusionError> {
    fold_sensors(inputs, |step| {
        let (fused, next) = (step.fused, step.next);
        // `next`'s labels sorted (stably, so the first track of a label
        // comes first): a lookup is a binary search, not a scan.
        let mut by_label: Vec<(Label, usize)> = next.tracks.iter().enumerate().map(|(j, t)| (t.label, j)).collect();
        by_label.sort_by_key(|e| e.0);
        let pairs: Vec<(usize, usize)> = fused
            .iter()
            .enumerate()
            .filter_map(|(i, f)| {
                let k = by_label.partition_point(|e| e.0 < f.track.label);
                by_label.get(k).filter(|e| e.0 == f.track.label).map(|e| (i, e.1))
            })
            .filter(|&(i, j)| step.may_pair(i, j))
            .collect();
        let mut out = fuse_pairs(step, None, &pairs, &params.mixture)?;
        step.pass_through(&mut out, |t, _| t.label);
        Ok(out)
    })
}

/// GCI-GMB: fusion over the K best fusion maps jointly, collapsed to an LMB.
///
/// A map τ has weight `W(τ) ∝ Π_{(i,j)∈τ} (a_ij + b_ij) · Π_{i unpaired} (1 − r1i)^ω1
/// · Π_{j unpaired} (1 − r2j)^ω2`; relative to the all-unpaired map, pairing
/// (i, j) multiplies W by `(a_ij + b_ij) / b_ij`, so the K best maps come from
/// Murty on `−ln(1 + a_ij / b_ij)` with unpaired options of cost 0. Each
/// sensor-1 track is then the W-weighted mixture of its fused Bernoulli over
/// the maps (an unpaired track has r = 0).
pub fn gci_gmb(inputs: &[SensorPosterior], params: &FusionParams) -> Result<Vec<FusedTrack>, FusionError> {
    fold_sensors(inputs, |step| {
        let mut out = gmb_fold(step, params)?;
        step.pass_through(&mut out, |t, _| t.label);
        Ok(out)
    })
}

/// The Murty costs of GCI-GMB: `−ln((a + b)/b)` of every pair within the
/// spatial gate (from [`gci::gated_pairs`]); "unpaired" costs
/// 0. Pairs whose gain is below 1e-9 are left out: pairing them would change
/// a map's weight by less than that, yet each would add a near-tied map to
/// the K best.
fn gmb_costs(
    step: &Step,
    (p1, p2): (&[Prepared<4>], &[Prepared<4>]),
    params: &FusionParams,
) -> Result<SparseCosts, NumericError> {
    let (fused, next) = (step.fused, step.next);
    // K(ω1, ω2) depends on the weights: the gated pairs once per distinct
    // pair of weights among the rows (one, with full coverage).
    let mut distinct: Vec<(f64, f64)> = Vec::new();
    for w in &step.weights {
        if !distinct
            .iter()
            .any(|d| d.0.to_bits() == w.0.to_bits() && d.1.to_bits() == w.1.to_bits())
        {
            distinct.push(*w);
        }
    }
    let mut gated: Vec<Vec<Vec<(usize, f64)>>> = distinct
        .iter()
        .map(|&(w1, w2)| gci::gated_pairs(p1, p2, w1, w2, params.spatial_gate))
        .collect::<Result<_, _>>()?;
    let rows = fused
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let (w1, w2) = step.weights[i];
            let d = distinct
                .iter()
                .position(|d| d.0.to_bits() == w1.to_bits() && d.1.to_bits() == w2.to_bits())
                .unwrap_or(0);
            std::mem::take(&mut gated[d][i])
                .into_iter()
                .filter(|&(j, _)| step.may_pair(i, j))
                .filter_map(|(j, log_k)| {
                    let (la, lb) = gci::bernoulli_terms(f.track.existence, next.tracks[j].existence, log_k, w1, w2);
                    // −ln(1 + a/b), never positive.
                    let cost = -(la - lb).exp().ln_1p();
                    (cost < -1e-9).then_some((j, cost))
                })
                .collect()
        })
        .collect();
    Ok(SparseCosts {
        cols: next.tracks.len(),
        rows,
    })
}

/// The K best fusion maps, as assignments of every row `i` to a column
/// (`j < n2` paired, `n2 + i` unpaired) with their costs: those Murty finds
/// on the dense `n1 × (n2 + n1)` matrix of GCI-GMB's costs, found group by
/// group. Rows of different connected groups of the pairs share no column,
/// so a map is one assignment per group and its cost the sum of theirs; the
/// K best maps are the K smallest sums of the groups' K best lists
/// ([`k_best_sums`]). Each map's cost is then summed row by row, as the
/// dense matrix's would be.
pub fn gmb_maps(costs: &SparseCosts, k: usize) -> Vec<Assignment> {
    let (n1, n2) = (costs.rows.len(), costs.cols);
    let pairs: Vec<(usize, usize, f64)> = costs
        .rows
        .iter()
        .enumerate()
        .flat_map(|(i, row)| row.iter().map(move |&(j, c)| (i, j, c)))
        .collect();
    let groups = miss_groups(n1, n2, &pairs, |_| 0.0);
    let best_of_group: Vec<Vec<Assignment>> = groups.iter().map(|g| murty(&g.costs, k)).collect();
    let lists: Vec<Vec<f64>> = best_of_group
        .iter()
        .map(|list| list.iter().map(|a| a.cost).collect())
        .collect();
    let list_refs: Vec<&[f64]> = lists.iter().map(Vec::as_slice).collect();
    let mut maps: Vec<Assignment> = k_best_sums(&list_refs, k)
        .into_iter()
        .map(|(_, picks)| {
            let mut cols: Vec<usize> = (0..n1).map(|i| n2 + i).collect();
            for ((g, group), &p) in groups.iter().enumerate().zip(&picks) {
                for (i, j) in group.matched(&best_of_group[g][p]) {
                    cols[i] = j;
                }
            }
            let cost = (0..n1)
                .map(|i| if cols[i] < n2 { costs.get(i, cols[i]) } else { 0.0 })
                .sum();
            Assignment { cols, cost }
        })
        .collect();
    maps.sort_by(|a, b| a.cost.total_cmp(&b.cost));
    maps
}

fn gmb_fold(step: &Step, params: &FusionParams) -> Result<Vec<Weighed>, FusionError> {
    let (fused, next) = (step.fused, step.next);
    let (n1, n2) = (fused.len(), next.tracks.len());
    if n1 == 0 || n2 == 0 {
        return Ok(Vec::new());
    }
    let numeric = |cause| FusionError::Numeric {
        input: next.source,
        cause,
    };
    let p1 = prepare(fused.iter().map(|f| &f.track)).map_err(numeric)?;
    let p2 = prepare(next.tracks).map_err(numeric)?;
    let costs = gmb_costs(step, (&p1, &p2), params).map_err(numeric)?;
    let maps = gmb_maps(&costs, params.gmb_hypotheses);
    let best = maps.first().map_or(0.0, |m| m.cost);
    let weights: Vec<f64> = maps.iter().map(|m| (best - m.cost).exp()).collect();
    let total: f64 = weights.iter().sum();
    let mut out = Vec::new();
    for (i, current) in fused.iter().enumerate().filter(|&(i, _)| step.seen[i]) {
        let (w1, w2) = step.weights[i];
        // Marginalise over maps: r_i = Σ_τ W(τ) r_iτ(i), p_i ∝ Σ_τ W(τ) r_iτ(i) p_iτ(i).
        let mut partners: BTreeMap<usize, f64> = BTreeMap::new();
        for (m, w) in maps.iter().zip(&weights) {
            if m.cols[i] < n2 {
                *partners.entry(m.cols[i]).or_default() += w / total;
            }
        }
        // The fused Bernoulli of each partner, computed only for pairs in some map.
        let pair_tracks: Vec<(Track, f64)> = partners
            .iter()
            .map(|(&j, &w)| {
                Ok((
                    fuse_tracks_prepared((&current.track, &p1[i]), (&next.tracks[j], &p2[j]), w1, w2)
                        .map_err(numeric)?
                        .0,
                    w,
                ))
            })
            .collect::<Result<_, FusionError>>()?;
        let existence: f64 = pair_tracks.iter().map(|(t, w)| w * t.existence).sum();
        if existence.is_nan() || existence <= 0.0 {
            continue;
        }
        let components = pair_tracks
            .iter()
            .flat_map(|(t, w)| {
                let share = w * t.existence / existence;
                t.density.components.iter().map(move |c| {
                    let mut c = c.clone();
                    c.weight *= share;
                    c
                })
            })
            .collect();
        let mut density = Mixture::new(components);
        density.rescale_to(1.0);
        density.manage_density(&params.mixture);
        let mut sources = current.sources.clone();
        // The most probable partner stands for the maps in the sources.
        if let Some((&j, _)) = partners.iter().max_by(|a, b| a.1.total_cmp(b.1)) {
            sources.push((next.source, next.tracks[j].label));
        }
        let track = Track {
            label: current.track.label,
            existence: existence.min(1.0),
            density,
        };
        out.push((FusedTrack { track, sources }, step.share_after(i)));
    }
    Ok(out)
}

/// One sensor's PHD intensity as the fusion sees it.
#[derive(Clone, Copy, Debug)]
pub struct SensorIntensity<'a> {
    pub source: Source,
    pub weight: f64,
    pub intensity: &'a Mixture<4>,
    pub coverage: Coverage,
}

/// GCI-PHD: the fused intensity `D1^ω1 · D2^ω2` (the GCI of Poisson
/// densities is Poisson with that intensity, no normalisation), folded over
/// the sensors like Algorithm 1 and managed as an intensity.
///
/// Under fields of view (docs/math.md section 16) the product is taken over
/// the components each side could have seen (the fused intensity's
/// components inside the next sensor's field of view, the next sensor's
/// inside some earlier one's), with the running weights; the others pass
/// through unchanged. A component carries no record of the sensors fused
/// into it, so unlike the labeled methods the shared part uses the total of
/// the earlier weights.
pub fn gci_phd(inputs: &[SensorIntensity], mixture: &GmParams) -> Result<Mixture<4>, FusionError> {
    let Some((first, rest)) = inputs.split_first() else {
        return Ok(Mixture::default());
    };
    let mut fused = first.intensity.clone();
    let mut acc = first.weight;
    let mut earlier = vec![first.coverage];
    for next in rest {
        if !(next.weight.is_finite() && next.weight > 0.0) {
            return Err(FusionError::BadWeight(next.weight));
        }
        let (w1, w2) = fold_weights(acc, next.weight);
        let at = |c: &Component<4>| [c.mean[0], c.mean[1]];
        let (in1, out1) = split(&fused, |c| next.coverage.covers(at(c)));
        let (in2, out2) = split(next.intensity, |c| earlier.iter().any(|e| e.covers(at(c))));
        let mut product = gci::product(&in1, &in2, w1, w2).map_err(|cause| FusionError::Numeric {
            input: next.source,
            cause,
        })?;
        product.components.extend(out1.into_iter().chain(out2));
        fused = product;
        fused.manage_intensity(mixture);
        acc += next.weight;
        earlier.push(next.coverage);
    }
    Ok(fused)
}

/// The components of `m` for which `inside` holds, as a mixture, and the others.
fn split(m: &Mixture<4>, inside: impl Fn(&Component<4>) -> bool) -> (Mixture<4>, Vec<Component<4>>) {
    let (a, b): (Vec<_>, Vec<_>) = m.components.iter().cloned().partition(|c| inside(c));
    (Mixture::new(a), b)
}
