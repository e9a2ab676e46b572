//! Fixed-lag estimates (docs/math.md section 14): the report of scan k made
//! after scan k + L, from each label's history over the lag.
//!
//! Labels persist, so whether track ℓ existed at scan k is known far better
//! once the next scans are in: a track still there at k + 1 existed at k,
//! and one that vanished tells little. With `e_j` the event that ℓ exists
//! at scan j and `r_j` its filtered existence, e_{j+1} implies e_j, and
//! given ¬e_{j+1} the later scans say nothing of ℓ, so
//!
//! `P(e_j | Z_{1:k+L}) = s_{j+1} + (1 − s_{j+1}) ρ_j`, with
//! `ρ_j = P(e_j | ¬e_{j+1}, Z_{1:j}) = r_j (1 − P_S) / (1 − r_j P_S)`,
//!
//! run backwards from `s_{k+L} = r_{k+L}` (0 once the label is gone). The
//! state is smoothed the same way: a Rauch–Tung–Striebel step from the
//! density at j + 1 given e_{j+1}, mixed with the filtered density at j
//! (the target died after j) by `a_j = s_{j+1} / s_j`, and moment-matched.
//! Lag 0 is the filtering estimate of [`extract_estimates`], exactly.

use std::collections::{BTreeMap, VecDeque};

use crate::models::MotionModel;
use crate::numerics::gaussian::{inverse_spd, symmetrise};
use crate::types::{Estimate, Label, State, StateCov, Track, extract_estimates};

/// The longest lag accepted: a reporter holds lag + 1 scans of tracks.
pub const MAX_LAG: usize = 100;

/// How estimates are reported (the scenario's `[estimate]` table).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EstimateParams {
    /// Scans after scan k that its estimates wait for (0: the filtering
    /// estimates, the paper's).
    #[serde(default)]
    pub lag: usize,
}

/// `P(e_j | ¬e_{j+1}, Z_{1:j})`: the chance that a label with existence
/// `r` existed at a scan, given it does not at the next one.
pub fn existed_given_gone(r: f64, survival: f64) -> f64 {
    let denominator = 1.0 - r * survival;
    if denominator <= 0.0 {
        1.0
    } else {
        r * (1.0 - survival) / denominator
    }
}

/// The existence of a label at the first scan of its history
/// `r[0..=L]` (its filtered existence per scan, 0 once it is gone), given
/// every scan of the history.
pub fn smoothed_existence(r: &[f64], survival: f64) -> f64 {
    let Some((&last, earlier)) = r.split_last() else {
        return 0.0;
    };
    earlier
        .iter()
        .rev()
        .fold(last, |s, &rj| s + (1.0 - s) * existed_given_gone(rj, survival))
}

/// One scan of a label's filtered history: existence and the heaviest
/// component of its density.
#[derive(Clone, Copy, Debug)]
struct Filtered {
    r: f64,
    mean: State,
    cov: StateCov,
}

/// The estimate of label ℓ at the first scan of `history` (one entry per
/// scan, None once ℓ is gone): smoothed existence, mean and covariance.
fn smooth(history: &[Option<Filtered>], motion: &MotionModel) -> Option<(f64, State, StateCov)> {
    let last = history.iter().rposition(Option::is_some)?;
    let f0 = history[last]?;
    let (mut s, mut mean, mut cov) = (f0.r, f0.mean, f0.cov);
    for j in (0..last).rev() {
        let fj = history[j]?;
        let s_next = s;
        s = s_next + (1.0 - s_next) * existed_given_gone(fj.r, motion.survival_probability);
        // Given e_{j+1}: one RTS step back from (mean, cov) at j + 1.
        let pred_cov = symmetrise(&(motion.f * fj.cov * motion.f.transpose() + motion.q));
        // A prediction that cannot be inverted carries nothing back.
        let gain = inverse_spd(&pred_cov).map_or(StateCov::zeros(), |inv| fj.cov * motion.f.transpose() * inv);
        let rts_mean = fj.mean + gain * (mean - motion.f * fj.mean);
        let rts_cov = fj.cov + gain * (cov - pred_cov) * gain.transpose();
        // Mixed with the filtered density (the target died after j).
        let a = if s > 0.0 { (s_next / s).clamp(0.0, 1.0) } else { 0.0 };
        let m = rts_mean * a + fj.mean * (1.0 - a);
        let (d1, d2) = (rts_mean - m, fj.mean - m);
        cov = symmetrise(&((rts_cov + d1 * d1.transpose()) * a + (fj.cov + d2 * d2.transpose()) * (1.0 - a)));
        mean = m;
    }
    Some((s, mean, cov))
}

/// The estimates of scan `window[0]` given the scans after it in `window`:
/// every track of that scan whose smoothed existence reaches `threshold`,
/// at its smoothed state. With `adaptive_births`, a track born at the next
/// scan was proposed by a measurement of this one, so it is a target here
/// too: it is reported with its smoothed existence at the next scan, its
/// state carried back one scan (`F⁻¹ m`, `F⁻¹ (P + Q) F⁻ᵀ`). A window of
/// one scan gives [`extract_estimates`] of it.
pub fn lagged_estimates(
    window: &[&[Track]],
    motion: &MotionModel,
    threshold: f64,
    adaptive_births: bool,
) -> Vec<Estimate> {
    let Some((first, later)) = window.split_first() else {
        return Vec::new();
    };
    if later.is_empty() {
        return extract_estimates(first, threshold);
    }
    let by_label: Vec<BTreeMap<Label, &Track>> = later
        .iter()
        .map(|scan| scan.iter().map(|t| (t.label, t)).collect())
        .collect();
    // ℓ's history from scan `from` of the window on.
    let history = |t: &Track, from: usize| -> Vec<Option<Filtered>> {
        let mut h = vec![filtered(t)];
        let mut gone = false;
        for scan in &by_label[from..] {
            // A label that vanished does not come back.
            gone = gone || !scan.contains_key(&t.label);
            h.push(if gone { None } else { filtered(scan[&t.label]) });
        }
        h
    };
    let report = |label, (r, state, covariance): (f64, State, StateCov)| {
        (r >= threshold).then_some(Estimate {
            label: Some(label),
            existence: r,
            state,
            covariance,
        })
    };
    let mut out: Vec<Estimate> = first
        .iter()
        .filter_map(|t| report(t.label, smooth(&history(t, 0), motion)?))
        .collect();
    if adaptive_births && let Some(back) = motion.f.try_inverse() {
        let here: BTreeMap<Label, ()> = first.iter().map(|t| (t.label, ())).collect();
        for t in later[0].iter().filter(|t| !here.contains_key(&t.label)) {
            let Some((r, m, p)) = smooth(&history(t, 1), motion) else {
                continue;
            };
            let cov = symmetrise(&(back * (p + motion.q) * back.transpose()));
            out.extend(report(t.label, (r, back * m, cov)));
        }
    }
    out
}

fn filtered(t: &Track) -> Option<Filtered> {
    t.density.heaviest().map(|c| Filtered {
        r: t.existence,
        mean: c.mean,
        cov: c.cov,
    })
}

/// The fixed-lag reporter of one method: takes each scan's tracks and gives
/// the estimates of the scan `lag` back; [`FixedLag::finish`] gives the
/// last scans with the lag that is left.
#[derive(Clone, Debug)]
pub struct FixedLag {
    lag: usize,
    motion: MotionModel,
    threshold: f64,
    adaptive_births: bool,
    window: VecDeque<Vec<Track>>,
}

impl FixedLag {
    /// `adaptive_births`: births are proposed by the previous scan's
    /// measurements (see [`lagged_estimates`]).
    pub fn new(lag: usize, motion: MotionModel, threshold: f64, adaptive_births: bool) -> Self {
        Self {
            lag,
            motion,
            threshold,
            adaptive_births,
            window: VecDeque::with_capacity(lag + 1),
        }
    }

    /// Takes the tracks of the next scan; the estimates of the scan `lag`
    /// scans back, once there is one.
    pub fn push(&mut self, tracks: Vec<Track>) -> Option<Vec<Estimate>> {
        self.window.push_back(tracks);
        if self.window.len() <= self.lag {
            return None;
        }
        let out = self.report();
        self.window.pop_front();
        Some(out)
    }

    /// The estimates of the scans still held, oldest first.
    pub fn finish(mut self) -> Vec<Vec<Estimate>> {
        let mut out = Vec::with_capacity(self.window.len());
        while !self.window.is_empty() {
            out.push(self.report());
            self.window.pop_front();
        }
        out
    }

    fn report(&self) -> Vec<Estimate> {
        let window: Vec<&[Track]> = self.window.iter().map(Vec::as_slice).collect();
        lagged_estimates(&window, &self.motion, self.threshold, self.adaptive_births)
    }
}
