//! The labeled multi-Bernoulli (LMB) filter of one sensor (math.md section 2).
//!
//! A posterior is a list of [`Track`]s, each a labeled Bernoulli component
//! `(ℓ, r, p)` with a Gaussian-mixture spatial density. One scan is
//! [`LmbFilter::step`]: predict the survivors, add the births, update through
//! the K best joint associations of every independent group, manage the
//! mixtures, truncate, and propose the adaptive births of the next scan.

use serde::{Deserialize, Serialize};

use crate::assignment::{CostMatrix, murty_within};
use crate::birth::{BirthKind, BirthModel};
use crate::gaussian::{Component, GmParams, Mixture, NumericError, log_sum_exp};
use crate::kalman::{UpdateTerms, predict};
use crate::models::{Measurement, MotionModel, SensorModel, State};

/// A track label `ℓ = (k, i)`: birth scan k and index i among the births of
/// that scan. Each sensor labels its own births.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Label {
    pub birth_scan: u32,
    pub index: u32,
}

impl Label {
    pub fn new(birth_scan: u32, index: u32) -> Self {
        Self { birth_scan, index }
    }
}

impl std::fmt::Display for Label {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "({},{})", self.birth_scan, self.index)
    }
}

/// A labeled Bernoulli component: label, existence probability `r` and the
/// spatial density `p` (a Gaussian mixture with unit weight).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Track {
    pub label: Label,
    /// Existence probability r ∈ [0, 1].
    pub existence: f64,
    /// Spatial density p(x) given existence.
    pub density: Mixture<4>,
}

/// A reported target: label (None for unlabeled filters such as the PHD),
/// existence probability (or PHD weight) and state.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    pub label: Option<Label>,
    pub existence: f64,
    pub state: State,
}

/// Tracks with `r ≥ threshold`, each reported at the mean of its heaviest
/// component.
pub fn extract_estimates(tracks: &[Track], threshold: f64) -> Vec<Estimate> {
    tracks
        .iter()
        .filter(|t| t.existence >= threshold)
        .filter_map(|t| {
            t.density.heaviest().map(|c| Estimate {
                label: Some(t.label),
                existence: t.existence,
                state: c.mean,
            })
        })
        .collect()
}

/// Parameters of the LMB filter.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LmbParams {
    /// Gaussian-mixture management of each track's density.
    pub mixture: GmParams,
    /// γt: tracks with an existence probability below this are dropped.
    pub truncation_threshold: f64,
    /// Tracks with an existence probability at or above this are reported.
    pub estimate_threshold: f64,
    /// K: joint associations kept per independent group (Murty).
    pub max_hypotheses: usize,
    /// Associations whose weight is below this fraction of the best one's are
    /// not enumerated (they could change no existence probability by more
    /// than K times this).
    pub min_hypothesis_weight: f64,
    /// Probability mass of the ellipsoidal gate; a pair whose innovation lies
    /// outside it for every component is treated as impossible.
    pub gate_probability: f64,
}

impl Default for LmbParams {
    fn default() -> Self {
        Self {
            mixture: GmParams::default(),
            truncation_threshold: 1e-4,
            estimate_threshold: 0.5,
            max_hypotheses: 100,
            min_hypothesis_weight: 1e-9,
            gate_probability: 0.9999,
        }
    }
}

impl LmbParams {
    /// Gate on the squared Mahalanobis distance: the χ² quantile with two
    /// degrees of freedom, `−2 ln(1 − P_G)` (closed form for 2-D measurements).
    pub fn gate_threshold(&self) -> f64 {
        if self.gate_probability >= 1.0 {
            f64::INFINITY
        } else {
            -2.0 * (1.0 - self.gate_probability).ln()
        }
    }
}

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
struct Pair {
    track: usize,
    meas: usize,
    /// `ln q_ij = ln Σ_c w_c N(z_j; H m_c, S_c)`.
    log_q: f64,
    /// `ln N(z_j; H m_c, S_c)` per component.
    component_ll: Vec<f64>,
}

/// Disjoint-set forest used to split the association problem into
/// independent groups.
struct DisjointSets(Vec<usize>);

impl DisjointSets {
    fn new(n: usize) -> Self {
        Self((0..n).collect())
    }
    fn find(&mut self, mut x: usize) -> usize {
        while self.0[x] != x {
            self.0[x] = self.0[self.0[x]];
            x = self.0[x];
        }
        x
    }
    fn union(&mut self, a: usize, b: usize) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            self.0[ra.max(rb)] = ra.min(rb);
        }
    }
}

/// Existence probabilities are kept just below one so that `ln(1 − r P_D)`
/// stays finite when P_D = 1.
const MAX_EXISTENCE: f64 = 1.0 - 1e-12;

/// The LMB measurement update.
///
/// With `η_i(j) = r_i P_D q_ij / κ` for a detection and `η_i(∅) = 1 − r_i P_D`
/// for "no measurement", every joint association θ has weight `Π_i η_i(θ(i))`.
/// "No measurement" is the union of the two outcomes *absent* (weight
/// `1 − r_i`) and *missed* (`r_i (1 − P_D)`): no other track can tell them
/// apart, so merging them into one column is exact and halves the matrix, and
/// within it the track exists with probability `ρ_i = r_i (1 − P_D) / (1 − r_i P_D)`.
/// The K best associations of each independent group come from Murty on the
/// cost `−ln η`; from their normalised weights w_θ:
/// `r'_i = Σ_θ w_θ ([θ(i) = j] + [θ(i) = ∅] ρ_i)` and `p'_i` the matching
/// mixture of the Kalman-updated and the predicted densities.
pub fn update(
    predicted: &[Track],
    measurements: &[Measurement],
    sensor: &SensorModel,
    params: &LmbParams,
) -> Result<UpdateOutput, NumericError> {
    let n = predicted.len();
    let m = measurements.len();
    let pd = sensor.detection_probability;
    let ln_kappa = sensor.clutter_intensity().ln();
    let gate = params.gate_threshold();

    // Measurement-independent Kalman terms, once per component.
    let terms: Vec<Vec<UpdateTerms<4, 2>>> = predicted
        .iter()
        .map(|t| {
            t.density
                .components
                .iter()
                .map(|c| UpdateTerms::new(&c.mean, &c.cov, &sensor.h, &sensor.r))
                .collect::<Result<Vec<_>, _>>()
        })
        .collect::<Result<_, _>>()?;

    // Gating and predicted likelihoods.
    let mut pairs: Vec<Pair> = Vec::new();
    let mut sets = DisjointSets::new(n + m);
    let mut scratch: Vec<f64> = Vec::new();
    for (i, track) in predicted.iter().enumerate() {
        for (j, z) in measurements.iter().enumerate() {
            let mut inside = false;
            scratch.clear();
            scratch.extend(terms[i].iter().map(|t| {
                let (ll, maha2) = t.log_likelihood(z);
                inside |= maha2 <= gate;
                ll
            }));
            if inside {
                let log_q = log_sum_exp(
                    track
                        .density
                        .components
                        .iter()
                        .zip(&scratch)
                        .map(|(c, ll)| c.weight.ln() + ll),
                );
                pairs.push(Pair {
                    track: i,
                    meas: j,
                    log_q,
                    component_ll: scratch.clone(),
                });
                sets.union(i, n + j);
            }
        }
    }

    // Marginal association weights: detection[p] for pair p, none[i] for
    // "no measurement" of track i, assigned[j] = r_U(z_j).
    let mut detection = vec![0.0; pairs.len()];
    let mut none = vec![0.0; n];
    let mut assigned = vec![0.0; m];

    let mut group_tracks: Vec<Vec<usize>> = vec![Vec::new(); n + m];
    let mut group_meas: Vec<Vec<usize>> = vec![Vec::new(); n + m];
    for i in 0..n {
        group_tracks[sets.find(i)].push(i);
    }
    for j in 0..m {
        group_meas[sets.find(n + j)].push(j);
    }
    let mut pairs_of_track: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (p, pair) in pairs.iter().enumerate() {
        pairs_of_track[pair.track].push(p);
    }

    for (tracks, meas) in group_tracks.iter().zip(&group_meas) {
        if tracks.is_empty() {
            continue;
        }
        if meas.is_empty() {
            // A lone track with no gated measurement: "no measurement" for sure.
            none[tracks[0]] = 1.0;
            continue;
        }
        let rows = tracks.len();
        let cols = meas.len() + rows;
        let mut costs = CostMatrix::forbidden(rows, cols).expect("rows never exceed columns");
        let mut col_of_meas = vec![usize::MAX; m];
        meas.iter().enumerate().for_each(|(c, &j)| col_of_meas[j] = c);
        for (row, &i) in tracks.iter().enumerate() {
            let r = predicted[i].existence.min(MAX_EXISTENCE);
            let ln_detect = r.ln() + pd.ln() - ln_kappa;
            for &p in &pairs_of_track[i] {
                let cost = -(ln_detect + pairs[p].log_q);
                set_cost(&mut costs, row, col_of_meas[pairs[p].meas], cost);
            }
            set_cost(&mut costs, row, meas.len() + row, -(1.0 - r * pd).ln());
        }
        let max_excess = -params.min_hypothesis_weight.ln();
        let hypotheses = murty_within(&costs, params.max_hypotheses, max_excess);
        let Some(best) = hypotheses.first().map(|h| h.cost) else {
            // No feasible association (only possible with P_D = 1 and r = 1
            // rows that have no measurement): keep the tracks unchanged.
            tracks.iter().for_each(|&i| none[i] = 1.0);
            continue;
        };
        let weights: Vec<f64> = hypotheses.iter().map(|h| (best - h.cost).exp()).collect();
        let total: f64 = weights.iter().sum();
        for (h, w) in hypotheses.iter().zip(&weights) {
            let w = w / total;
            for (row, &col) in h.cols.iter().enumerate() {
                let i = tracks[row];
                if col >= meas.len() {
                    none[i] += w;
                } else {
                    let j = meas[col];
                    assigned[j] += w;
                    let p = pairs_of_track[i]
                        .iter()
                        .copied()
                        .find(|&p| pairs[p].meas == j)
                        .expect("finite cost implies a gated pair");
                    detection[p] += w;
                }
            }
        }
    }

    // Posterior tracks.
    let tracks = predicted
        .iter()
        .enumerate()
        .map(|(i, track)| {
            let r = track.existence.min(MAX_EXISTENCE);
            let rho = r * (1.0 - pd) / (1.0 - r * pd);
            let missed = none[i] * rho;
            let mut existence = missed;
            let mut components: Vec<Component<4>> = Vec::new();
            if missed > 0.0 {
                components.extend(
                    track
                        .density
                        .components
                        .iter()
                        .map(|c| Component::new(missed * c.weight, c.mean, c.cov)),
                );
            }
            for &p in &pairs_of_track[i] {
                let w = detection[p];
                if w <= 0.0 {
                    continue;
                }
                existence += w;
                let pair = &pairs[p];
                let z = &measurements[pair.meas];
                for ((c, t), ll) in track.density.components.iter().zip(&terms[i]).zip(&pair.component_ll) {
                    let wc = w * (c.weight.ln() + ll - pair.log_q).exp();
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
        .collect();
    Ok(UpdateOutput { tracks, assigned })
}

fn set_cost(costs: &mut CostMatrix, row: usize, col: usize, value: f64) {
    // Costs built from finite logs of positive numbers; +∞ is a forbidden pair.
    let value = if value.is_nan() { f64::INFINITY } else { value };
    costs.set(row, col, value).expect("NaN mapped to +inf");
}

/// Failure of one filter step.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FilterError {
    #[error("scan {scan}: {cause}")]
    Numeric { scan: u32, cause: NumericError },
}

/// One sensor's LMB filter.
#[derive(Clone, Debug)]
pub struct LmbFilter {
    motion: MotionModel,
    sensor: SensorModel,
    params: LmbParams,
    birth: BirthModel,
    posterior: Vec<Track>,
    /// Adaptive births proposed by the last scan's measurements, already
    /// predicted to the next scan.
    proposed_births: Vec<Track>,
}

impl LmbFilter {
    pub fn new(motion: MotionModel, sensor: SensorModel, params: LmbParams, birth: BirthModel) -> Self {
        Self {
            motion,
            sensor,
            params,
            birth,
            posterior: Vec::new(),
            proposed_births: Vec::new(),
        }
    }

    pub fn posterior(&self) -> &[Track] {
        &self.posterior
    }

    pub fn params(&self) -> &LmbParams {
        &self.params
    }

    /// Replaces the posterior (e.g. with a fused one fed back as the prior of
    /// the next scan).
    pub fn set_posterior(&mut self, tracks: Vec<Track>) {
        self.posterior = tracks;
    }

    /// Tracks reported after the last step.
    pub fn estimates(&self) -> Vec<Estimate> {
        extract_estimates(&self.posterior, self.params.estimate_threshold)
    }

    /// Prediction to scan `scan`: surviving tracks (`r⁺ = P_S r`, Kalman
    /// prediction of every component) followed by the births of that scan.
    pub fn predict(&self, scan: u32) -> Vec<Track> {
        let ps = self.motion.survival_probability;
        let mut tracks: Vec<Track> = self
            .posterior
            .iter()
            .map(|t| Track {
                label: t.label,
                existence: ps * t.existence,
                density: predict_mixture(&t.density, &self.motion),
            })
            .collect();
        match self.birth.kind {
            BirthKind::Adaptive => tracks.extend(self.proposed_births.iter().cloned()),
            BirthKind::Prior => tracks.extend(self.birth.locations.iter().enumerate().map(|(i, loc)| {
                let (mean, cov) = loc.density();
                Track {
                    label: Label::new(scan, i as u32),
                    existence: loc.existence,
                    density: Mixture::single(mean, cov),
                }
            })),
        }
        tracks
    }

    /// One scan: predict, update with `measurements`, manage and truncate,
    /// and (adaptive birth) propose the births of scan `scan + 1`.
    pub fn step(&mut self, scan: u32, measurements: &[Measurement]) -> Result<&[Track], FilterError> {
        let predicted = self.predict(scan);
        let out = update(&predicted, measurements, &self.sensor, &self.params)
            .map_err(|cause| FilterError::Numeric { scan, cause })?;
        let gamma_t = self.params.truncation_threshold;
        self.posterior = out
            .tracks
            .into_iter()
            .filter(|t| t.existence >= gamma_t && !t.density.is_empty())
            .map(|mut t| {
                t.density.manage_density(&self.params.mixture);
                t
            })
            .collect();
        self.proposed_births = match self.birth.kind {
            BirthKind::Adaptive => self.propose_births(scan + 1, measurements, &out.assigned),
            BirthKind::Prior => Vec::new(),
        };
        Ok(&self.posterior)
    }

    /// Adaptive births for scan `next_scan` from this scan's measurements,
    /// predicted one scan; proposals with `r_B < γt` are not created.
    fn propose_births(&self, next_scan: u32, measurements: &[Measurement], assigned: &[f64]) -> Vec<Track> {
        let abp = &self.birth.adaptive;
        let existence = abp.existence(assigned);
        measurements
            .iter()
            .zip(existence)
            .filter(|(_, r)| *r >= self.params.truncation_threshold)
            .enumerate()
            .map(|(index, (z, r))| {
                let (mean, cov) = abp.density(z);
                let (mean, cov) = predict(&mean, &cov, &self.motion.f, &self.motion.q);
                Track {
                    label: Label::new(next_scan, index as u32),
                    existence: r,
                    density: Mixture::single(mean, cov),
                }
            })
            .collect()
    }
}

/// Kalman prediction of every component of a mixture.
pub fn predict_mixture(density: &Mixture<4>, motion: &MotionModel) -> Mixture<4> {
    Mixture::new(
        density
            .components
            .iter()
            .map(|c| {
                let (mean, cov) = predict(&c.mean, &c.cov, &motion.f, &motion.q);
                Component::new(c.weight, mean, cov)
            })
            .collect(),
    )
}
