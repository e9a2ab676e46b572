//! Per-scan statistics in constant space: a node that runs for days keeps
//! the same memory as one that ran a minute.

/// Buckets per decade: each spans a factor of 10^(1/20) ≈ 1.122, so a
/// quantile is known to within 12 %.
const PER_DECADE: f64 = 20.0;
/// Decades covered from 1 ns: up to 10^11 ns (100 s); larger values fall
/// in the last bucket.
const DECADES: usize = 11;
const BUCKETS: usize = DECADES * PER_DECADE as usize + 1;

/// A histogram of durations on log-spaced buckets.
#[derive(Clone, Debug, PartialEq)]
pub struct Histogram {
    counts: Vec<u64>,
    total: u64,
}

impl Default for Histogram {
    fn default() -> Self {
        Self {
            counts: vec![0; BUCKETS],
            total: 0,
        }
    }
}

impl Histogram {
    fn bucket(ns: u64) -> usize {
        if ns <= 1 {
            return 0;
        }
        ((ns as f64).log10() * PER_DECADE).floor().min((BUCKETS - 1) as f64) as usize
    }

    /// The upper edge of bucket `b` (ns).
    fn upper(b: usize) -> f64 {
        10f64.powf((b + 1) as f64 / PER_DECADE)
    }

    pub fn record(&mut self, ns: u64) {
        self.counts[Self::bucket(ns)] += 1;
        self.total += 1;
    }

    pub fn count(&self) -> u64 {
        self.total
    }

    /// The q-quantile (ns), as the upper edge of its bucket: at least the
    /// true quantile and less than 1.122 times it. None when empty.
    pub fn quantile(&self, q: f64) -> Option<f64> {
        if self.total == 0 {
            return None;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.total as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (b, &c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                return Some(Self::upper(b));
            }
        }
        Some(Self::upper(BUCKETS - 1))
    }
}
