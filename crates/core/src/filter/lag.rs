//! How a labeled posterior is reported (docs/math.md section 14): the
//! fixed-lag estimates, the report of scan k made after scan k + L from each
//! label's history over the lag, and the rule that reports a target split
//! over co-located tracks once ([`one_report`]).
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

use std::collections::{BTreeMap, BTreeSet, VecDeque};

use crate::models::{MotionModel, Transition};
use crate::numerics::gaussian::{inverse_spd, symmetrise};
use crate::types::{Estimate, Label, State, StateCov, Track, extract_estimates};

/// The longest lag accepted: a reporter holds lag + 1 scans of tracks.
pub const MAX_LAG: usize = 100;

/// A lag longer than [`MAX_LAG`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("lag must be at most {MAX_LAG} scans, found {0}")]
pub struct LagTooLong(pub usize);

/// How estimates are reported (the scenario's `[estimate]` table).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EstimateParams {
    /// Scans after scan k that its estimates wait for (0: the filtering
    /// estimates, the paper's).
    #[serde(default)]
    pub lag: usize,
    /// Report a target whose existence is split over co-located tracks
    /// once (see [`one_report`]); off by default, as in the paper.
    #[serde(default)]
    pub one_report: bool,
}

/// Squared Mahalanobis distance within which two tracks' positions are one
/// target's: the 99 % quantile of χ² with 2 degrees of freedom.
pub const ONE_REPORT_GATE: f64 = 9.21;

/// The estimates of one scan from every track's candidate (label,
/// existence, state, covariance), one target once.
///
/// A target whose existence is split over co-located tracks (a missed
/// birth scan leaves the previous birth track beside the new one, each
/// under 0.5) is reported by none of them. The rule: tracks whose positions
/// lie within [`ONE_REPORT_GATE`] of each other (Mahalanobis, under the sum
/// of their position covariances) form groups; a group none of whose
/// tracks is reported on its own is reported once, at its most likely
/// track, with the probability that at least one of them exists,
/// `1 − Π (1 − r_i)` (the LMB's independent existences), when that reaches
/// the threshold. A track near a reported one adds nothing. It only ever
/// adds reports: two confirmed tracks, however close, are both reported.
pub fn one_report(candidates: Vec<Estimate>, threshold: f64) -> Vec<Estimate> {
    let n = candidates.len();
    let pos = |e: &Estimate| (e.state[0], e.state[1]);
    // Sweep along x: a pair within the gate is within √(gate·(tr Pi + tr Pj))
    // along x.
    let trace = |e: &Estimate| e.covariance[(0, 0)] + e.covariance[(1, 1)];
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| pos(&candidates[a]).0.total_cmp(&pos(&candidates[b]).0));
    let max_trace = candidates.iter().map(trace).fold(0.0, f64::max);
    let mut parent: Vec<usize> = (0..n).collect();
    fn root(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    for (a, &i) in order.iter().enumerate() {
        let ei = &candidates[i];
        let reach = (ONE_REPORT_GATE * (trace(ei) + max_trace)).sqrt();
        for &j in &order[a + 1..] {
            let ej = &candidates[j];
            if pos(ej).0 - pos(ei).0 > reach {
                break;
            }
            if gated(ei, ej) {
                let (ri, rj) = (root(&mut parent, i), root(&mut parent, j));
                parent[ri] = rj;
            }
        }
    }
    let mut groups: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    for i in 0..n {
        groups.entry(root(&mut parent, i)).or_default().push(i);
    }
    let mut out: Vec<Estimate> = candidates
        .iter()
        .filter(|e| e.existence >= threshold)
        .cloned()
        .collect();
    for members in groups.values() {
        if members.len() < 2 || members.iter().any(|&i| candidates[i].existence >= threshold) {
            continue;
        }
        let absent: f64 = members.iter().map(|&i| 1.0 - candidates[i].existence).product();
        let best = members
            .iter()
            .copied()
            .max_by(|&a, &b| candidates[a].existence.total_cmp(&candidates[b].existence))
            .expect("a group has members");
        if 1.0 - absent >= threshold {
            out.push(Estimate {
                existence: 1.0 - absent,
                ..candidates[best].clone()
            });
        }
    }
    out
}

/// Whether two tracks' positions are within the one-report gate.
fn gated(a: &Estimate, b: &Estimate) -> bool {
    let d = nalgebra::Vector2::new(a.state[0] - b.state[0], a.state[1] - b.state[1]);
    let s = a.covariance.fixed_view::<2, 2>(0, 0) + b.covariance.fixed_view::<2, 2>(0, 0);
    s.try_inverse()
        .is_some_and(|inv| (d.transpose() * inv * d)[0] <= ONE_REPORT_GATE)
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

/// One step back: `s_j = s_{j+1} + (1 − s_{j+1}) ρ_j`, from the smoothed
/// existence at j + 1 and the filtered one at j.
fn existence_back(s_next: f64, r: f64, survival: f64) -> f64 {
    s_next + (1.0 - s_next) * existed_given_gone(r, survival)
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
        .fold(last, |s, &rj| existence_back(s, rj, survival))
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
/// scan, None once ℓ is gone; `steps[j]` the motion from entry j to j + 1):
/// smoothed existence, mean and covariance.
fn smooth(history: &[Option<Filtered>], steps: &[Transition]) -> Option<(f64, State, StateCov)> {
    let last = history.iter().rposition(Option::is_some)?;
    let f0 = history[last]?;
    let (mut s, mut mean, mut cov) = (f0.r, f0.mean, f0.cov);
    for j in (0..last).rev() {
        let fj = history[j]?;
        let motion = &steps[j];
        let s_next = s;
        s = existence_back(s_next, fj.r, motion.survival);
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
    let mut out = lagged_candidates(window, motion, adaptive_births);
    out.retain(|e| e.existence >= threshold);
    out
}

/// What [`lagged_estimates`] reports before the threshold: every track of
/// scan `window[0]` (and, with `adaptive_births`, every birth of the next
/// scan) at its smoothed existence and state.
pub fn lagged_candidates(window: &[&[Track]], motion: &MotionModel, adaptive_births: bool) -> Vec<Estimate> {
    let steps = vec![motion.over(motion.period); window.len().saturating_sub(1)];
    lagged_candidates_over(window, &steps, adaptive_births)
}

/// [`lagged_candidates`] of scans at any times: `steps[j]` is the motion
/// from `window[j]` to `window[j + 1]` (docs/math.md section 17).
pub fn lagged_candidates_over(window: &[&[Track]], steps: &[Transition], adaptive_births: bool) -> Vec<Estimate> {
    debug_assert_eq!(steps.len() + 1, window.len().max(1));
    let Some((first, later)) = window.split_first() else {
        return Vec::new();
    };
    if later.is_empty() {
        return extract_estimates(first, 0.0);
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
    let estimate = |label, (existence, state, covariance): (f64, State, StateCov)| Estimate {
        label: Some(label),
        existence,
        state,
        covariance,
    };
    let mut out: Vec<Estimate> = first
        .iter()
        .filter_map(|t| Some(estimate(t.label, smooth(&history(t, 0), steps)?)))
        .collect();
    if adaptive_births && let Some(back) = steps[0].f.try_inverse() {
        let here: BTreeSet<Label> = first.iter().map(|t| t.label).collect();
        for t in later[0].iter().filter(|t| !here.contains(&t.label)) {
            if let Some((r, m, p)) = smooth(&history(t, 1), &steps[1..]) {
                let cov = symmetrise(&(back * (p + steps[0].q) * back.transpose()));
                out.push(estimate(t.label, (r, back * m, cov)));
            }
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

/// Which candidates are reported: those at or above the existence
/// threshold, and with `one_report` the split targets of [`one_report`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReportRule {
    pub threshold: f64,
    pub one_report: bool,
}

impl ReportRule {
    pub fn select(&self, mut candidates: Vec<Estimate>) -> Vec<Estimate> {
        if self.one_report {
            return one_report(candidates, self.threshold);
        }
        candidates.retain(|e| e.existence >= self.threshold);
        candidates
    }

    /// The estimates of one posterior at lag 0 (without the one-report
    /// rule, the tracks under the threshold are not even made candidates).
    pub fn estimates(&self, tracks: &[Track]) -> Vec<Estimate> {
        let floor = if self.one_report { 0.0 } else { self.threshold };
        self.select(extract_estimates(tracks, floor))
    }
}

/// The fixed-lag reporter of one method: takes each scan's tracks and gives
/// the estimates of the scan `lag` back; [`FixedLag::finish`] gives the
/// last scans with the lag that is left.
#[derive(Clone, Debug)]
pub struct FixedLag {
    lag: usize,
    motion: MotionModel,
    rule: ReportRule,
    adaptive_births: bool,
    /// Each held scan's time and tracks.
    window: VecDeque<(f64, Vec<Track>)>,
}

impl FixedLag {
    /// `adaptive_births`: births are proposed by the previous scan's
    /// measurements (see [`lagged_estimates`]).
    pub fn new(lag: usize, motion: MotionModel, rule: ReportRule, adaptive_births: bool) -> Self {
        Self {
            lag,
            motion,
            rule,
            adaptive_births,
            window: VecDeque::with_capacity(lag + 1),
        }
    }

    /// Takes the tracks of the next scan, at `time` (s); the estimates of
    /// the scan `lag` scans back, once there is one.
    pub fn push(&mut self, time: f64, tracks: Vec<Track>) -> Option<Vec<Estimate>> {
        self.window.push_back((time, tracks));
        if self.window.len() <= self.lag {
            return None;
        }
        let out = self.report();
        self.window.pop_front();
        Some(out)
    }

    /// The estimates of the scans still held, oldest first.
    pub fn finish(mut self) -> Vec<Vec<Estimate>> {
        self.flush()
    }

    /// The estimates of the scans held so far, oldest first, each with the
    /// lag that is left; the reporter then starts afresh (after a gap).
    pub fn flush(&mut self) -> Vec<Vec<Estimate>> {
        let mut out = Vec::with_capacity(self.window.len());
        while !self.window.is_empty() {
            out.push(self.report());
            self.window.pop_front();
        }
        out
    }

    fn report(&self) -> Vec<Estimate> {
        let window: Vec<&[Track]> = self.window.iter().map(|(_, t)| t.as_slice()).collect();
        let steps: Vec<Transition> = (1..self.window.len())
            .map(|j| self.motion.over(self.window[j].0 - self.window[j - 1].0))
            .collect();
        self.rule
            .select(lagged_candidates_over(&window, &steps, self.adaptive_births))
    }
}
