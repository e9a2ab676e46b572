//! Who could see a track (docs/math.md section 16): an input and its
//! coverage, and one step of a fold with each track's fusing set.
//!
//! GCI is a geometric mean, so a sensor whose field of view does not cover
//! a track would vote "absent" with its silence. Instead a sensor is left
//! out of the fusion of every track it could not have seen: each fused
//! track carries the total weight `W_i` of the inputs that could see it
//! (its fusing set), and folding in input s of weight ω_s fuses it with the
//! weights `(W_i, ω_s) / (W_i + ω_s)` only when s covers it. A track that s
//! does not cover passes through unchanged; a track of s that no earlier
//! input covers enters unchanged with `W = ω_s`. With every input covering
//! everything, `W_i` is the running total and the fold is the paper's.

use crate::models::{FieldOfView, SensorModel};
use crate::types::{FusedTrack, Label, Source, Track};

use super::matching::SparseCosts;
use super::weights::fold_weights;

/// Where an input could have seen a target.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum Coverage {
    /// Everywhere (a sensor without a field of view, or another fusion
    /// node's consensus).
    #[default]
    Everywhere,
    /// The field of view of a sensor standing at `origin`.
    Sector { origin: [f64; 2], fov: FieldOfView },
}

impl Coverage {
    /// The coverage of a sensor.
    pub fn of(sensor: &SensorModel) -> Self {
        match sensor.field_of_view {
            None => Self::Everywhere,
            Some(fov) => Self::Sector {
                origin: sensor.origin,
                fov,
            },
        }
    }

    /// Whether it covers the position `p`.
    pub fn covers(&self, p: [f64; 2]) -> bool {
        match self {
            Self::Everywhere => true,
            Self::Sector { origin, fov } => fov.contains(*origin, p),
        }
    }

    /// Whether it covers the track's mean position (its mixture's mean).
    pub fn covers_track(&self, t: &Track) -> bool {
        match self {
            Self::Everywhere => true,
            Self::Sector { .. } => {
                let (mean, _) = t.density.moments();
                self.covers([mean[0], mean[1]])
            }
        }
    }
}

/// One sensor's posterior as the fusion sees it.
#[derive(Clone, Copy, Debug)]
pub struct SensorPosterior<'a> {
    pub source: Source,
    /// Fusion weight (the weights of all inputs sum to one).
    pub weight: f64,
    pub tracks: &'a [Track],
    /// Where the sensor could see: it is left out of the fusion of the
    /// tracks it does not cover (docs/math.md section 16).
    pub coverage: Coverage,
}

impl<'a> SensorPosterior<'a> {
    /// An input that could see everywhere (the paper's sensors).
    pub fn new(source: Source, weight: f64, tracks: &'a [Track]) -> Self {
        Self {
            source,
            weight,
            tracks,
            coverage: Coverage::Everywhere,
        }
    }

    /// The same input seeing only where `coverage` says.
    pub fn seeing(self, coverage: Coverage) -> Self {
        Self { coverage, ..self }
    }
}

/// A fused track with the total weight of its fusing set.
pub type Weighed = (FusedTrack, f64);

/// One step of a fold: the result so far, with each track's fusing-set
/// weight, and the next input.
pub struct Step<'a> {
    pub fused: &'a [FusedTrack],
    /// `W_i` of every fused track.
    pub shares: &'a [f64],
    pub next: &'a SensorPosterior<'a>,
    /// Whether `next` covers fused track i.
    pub seen: Vec<bool>,
    /// `(ω1, ω2) = (W_i, ω_s) / (W_i + ω_s)` of fused track i.
    pub weights: Vec<(f64, f64)>,
    /// Per track of `next`: the total weight of the earlier inputs that
    /// cover it (0: none could have seen it).
    pub before: Vec<f64>,
}

impl<'a> Step<'a> {
    /// The step folding `next` into `fused`, whose inputs so far are
    /// `earlier` (weight and coverage, in fold order).
    pub fn new(
        fused: &'a [FusedTrack],
        shares: &'a [f64],
        earlier: &[(f64, Coverage)],
        next: &'a SensorPosterior<'a>,
    ) -> Self {
        let seen: Vec<bool> = fused.iter().map(|f| next.coverage.covers_track(&f.track)).collect();
        let weights = shares.iter().map(|&w| fold_weights(w, next.weight)).collect();
        // Summed in fold order, as the running total is: with full coverage
        // `before` is bit for bit the total of the earlier weights.
        let before = next
            .tracks
            .iter()
            .map(|t| {
                earlier
                    .iter()
                    .filter(|(_, c)| c.covers_track(t))
                    .fold(0.0, |acc, (w, _)| acc + w)
            })
            .collect();
        Self {
            fused,
            shares,
            next,
            seen,
            weights,
            before,
        }
    }

    /// The weights `(ω_s, ω_before) / (ω_s + ω_before)` of track j of `next`.
    pub fn next_weights(&self, j: usize) -> (f64, f64) {
        let (w_before, w_next) = fold_weights(self.before[j], self.next.weight);
        (w_next, w_before)
    }

    /// Whether fused track i and track j of `next` may be paired: each side
    /// could have seen the other's target.
    pub fn may_pair(&self, i: usize, j: usize) -> bool {
        self.seen[i] && self.before[j] > 0.0
    }

    /// The costs of the pairs that may pair (all of them, with full coverage).
    pub fn restrict(&self, mut costs: SparseCosts) -> SparseCosts {
        for (i, row) in costs.rows.iter_mut().enumerate() {
            row.retain(|&(j, _)| self.may_pair(i, j));
        }
        costs
    }

    /// The fusing-set weight of a fused track after this step.
    pub fn share_after(&self, i: usize) -> f64 {
        self.shares[i] + self.next.weight
    }

    /// The fusing-set weight of track j of `next` after this step.
    pub fn next_share_after(&self, j: usize) -> f64 {
        self.before[j] + self.next.weight
    }

    /// Appends the tracks no other side could see: the fused tracks `next`
    /// does not cover, unchanged, and the tracks of `next` that no earlier
    /// input covers, unchanged, labelled by `label` (their index among them).
    pub fn pass_through(&self, out: &mut Vec<Weighed>, mut label: impl FnMut(&Track, u32) -> Label) {
        for (i, f) in self.fused.iter().enumerate().filter(|(i, _)| !self.seen[*i]) {
            out.push((f.clone(), self.shares[i]));
        }
        let alone = self.next.tracks.iter().zip(&self.before).filter(|(_, b)| **b <= 0.0);
        for (index, (t, _)) in alone.enumerate() {
            let mut track = t.clone();
            track.label = label(t, index as u32);
            out.push((
                FusedTrack {
                    track,
                    sources: vec![(self.next.source, t.label)],
                },
                self.next.weight,
            ));
        }
    }
}
