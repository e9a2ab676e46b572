//! When a sensor scans: its own period and offset, with jitter
//! (docs/math.md section 18).

use rand::Rng;
use rand_distr::{Distribution, Normal};

/// A sensor's clock: scan j is due at `offset + j · period` and taken at
/// that time plus a Gaussian jitter `N(0, jitter_std²)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Clock {
    /// Time between scans (s).
    pub period: f64,
    /// Time of scan 0 (s), in `[0, period)`.
    pub offset: f64,
    /// Standard deviation of a scan's time about its due time (s).
    pub jitter_std: f64,
}

impl Clock {
    /// The scenario's own clock: a scan every `period`, from 0, exactly.
    pub fn reference(period: f64) -> Self {
        Self {
            period,
            offset: 0.0,
            jitter_std: 0.0,
        }
    }

    /// Whether this is the reference clock of period `period`.
    pub fn is_reference(&self, period: f64) -> bool {
        *self == Self::reference(period)
    }

    /// One phrase for `check`: "every 0.8 s from 0.2 s, jitter 0.02 s".
    pub fn describe(&self) -> String {
        let mut out = format!("every {} s from {} s", self.period, self.offset);
        if self.jitter_std > 0.0 {
            out += &format!(", jitter {} s", self.jitter_std);
        }
        out
    }

    /// How many scans are due before `horizon` (s).
    pub fn scans_before(&self, horizon: f64) -> usize {
        if self.offset >= horizon {
            return 0;
        }
        // The largest j with offset + j·period < horizon.
        let mut n = ((horizon - self.offset) / self.period).ceil() as usize;
        while n > 0 && self.due(n - 1) >= horizon {
            n -= 1;
        }
        n
    }

    /// The due time of scan j.
    pub fn due(&self, j: usize) -> f64 {
        self.offset + j as f64 * self.period
    }

    /// The times of the scans due before `horizon`: each due time plus its
    /// jitter, drawn from `rng` in scan order, and kept at least a hundredth
    /// of a period after the previous one and not before 0, so that the
    /// times strictly increase however large a draw (the checks bound the
    /// jitter to a quarter period, so this clamps a 4σ draw at most).
    pub fn times(&self, horizon: f64, rng: &mut impl Rng) -> Vec<f64> {
        let n = self.scans_before(horizon);
        let jitter = (self.jitter_std > 0.0).then(|| Normal::new(0.0, self.jitter_std).expect("a finite std"));
        let mut out: Vec<f64> = Vec::with_capacity(n);
        for j in 0..n {
            let drawn = self.due(j) + jitter.map_or(0.0, |d| d.sample(rng));
            let floor = out.last().map_or(0.0, |t| t + self.period / 100.0);
            out.push(drawn.max(floor));
        }
        out
    }
}
