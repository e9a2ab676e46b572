//! Per-scan statistics in constant space: a node that runs for days keeps
//! the same memory as one that ran a minute: the latency histogram, the
//! clock of the once-a-second statistics and the resident set size. The
//! record itself is a wire record ([`crate::wire::NodeStats`]).

/// Buckets per decade: each spans a factor of 10^(1/20) ≈ 1.122, so a
/// quantile is known to within 12 %.
use crate::wire::NodeStats;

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

/// The memory page size (KiB): 4 on most Linux hosts, 16 or 64 on some.
fn page_kib() -> u64 {
    // SAFETY: sysconf only reads a system constant.
    let bytes = unsafe { libc::sysconf(libc::_SC_PAGESIZE) };
    if bytes > 0 { bytes as u64 / 1024 } else { 4 }
}

/// This process's resident set size (KiB), from /proc; 0 where unknown.
pub fn rss_kib() -> u64 {
    std::fs::read_to_string("/proc/self/statm")
        .ok()
        .and_then(|s| s.split_whitespace().nth(1)?.parse::<u64>().ok())
        .map_or(0, |pages| pages * page_kib())
}

/// Paces a node's statistics: due once a second, and the rate of scans
/// over each interval.
#[derive(Debug)]
pub struct StatsClock {
    start: std::time::Instant,
    last: std::time::Instant,
    scans_at_last: u64,
}

impl Default for StatsClock {
    fn default() -> Self {
        let now = std::time::Instant::now();
        Self {
            start: now,
            last: now,
            scans_at_last: 0,
        }
    }
}

impl StatsClock {
    pub const PERIOD: std::time::Duration = std::time::Duration::from_secs(1);

    pub fn due(&self) -> bool {
        self.last.elapsed() >= Self::PERIOD
    }

    /// Stamps `stats` with the uptime, the rate since the last call, the
    /// pid and RSS, and starts the next interval.
    pub fn stamp(&mut self, stats: &mut NodeStats) {
        let dt = self.last.elapsed().as_secs_f64();
        stats.scan_rate_hz = if dt > 0.0 {
            stats.published.saturating_sub(self.scans_at_last) as f64 / dt
        } else {
            0.0
        };
        stats.uptime_ms = self.start.elapsed().as_millis() as u64;
        stats.pid = u64::from(std::process::id());
        stats.rss_kib = rss_kib();
        self.last = std::time::Instant::now();
        self.scans_at_last = stats.published;
    }
}
