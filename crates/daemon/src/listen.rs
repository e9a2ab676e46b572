//! Reading a network's messages: `labelfuse listen` (subscribe to a
//! consensus or a sensor's posterior and hand every message to a callback)
//! and the table `launch` prints from a fusion node's JSONL output.

use std::path::Path;
use std::time::{Duration, Instant};

use tracing::warn;

use labelfuse::eval::generate_truth;
use labelfuse::eval::metrics::{self, Position};
use labelfuse::types::Track;

use crate::network::Network;
use crate::node::NodeError;
use crate::transport as ipc;
use crate::wire::{AuthKey, Header};
use labelfuse::io::consensus_log::{self, ConsensusLine, LogError};

/// Tracks shown per scan by [`consensus_table`]; a terminal line, not a dump.
const TRACKS_LISTED: usize = 8;
/// Contributors named per scan; past this many, only their number.
const CONTRIBUTORS_LISTED: usize = 4;

/// Scores consensus lines against the truth when the network simulates
/// its data (recorded or fed measurements come with no truth the scenario
/// knows).
pub struct Scorer<'n> {
    net: &'n Network,
    truth: Option<labelfuse::types::Truth>,
}

impl<'n> Scorer<'n> {
    pub fn new(net: &'n Network) -> Self {
        let sc = &net.scenario;
        let simulated = net
            .config
            .sensors
            .iter()
            .all(|s| s.measurements.is_none() && s.source == crate::network::MeasurementSource::Scenario);
        let truth = simulated.then(|| generate_truth(&sc.targets, net.scans().max(sc.scans), &sc.motion));
        Self { net, truth }
    }

    /// The number of true targets at the line's scan and the OSPA of its
    /// tracks against them, when the truth is known.
    /// With sensors on their own clocks a line is a fusion instant, scored
    /// against the truth at its time.
    pub fn score(&self, line: &ConsensusLine) -> Option<(usize, f64)> {
        let sc = &self.net.scenario;
        let at_instant;
        let present = if sc.synchronous() {
            self.truth.as_ref()?.scans.get(line.scan as usize)?
        } else {
            self.truth.as_ref()?;
            at_instant = labelfuse::eval::truth_at(sc, line.time);
            &at_instant
        };
        let m = &sc.metrics;
        let positions: Vec<Position> = line.tracks.iter().map(|t| Position::new(t.x[0], t.x[1])).collect();
        let tk: Vec<Position> = present.iter().map(|p| Position::new(p.state[0], p.state[1])).collect();
        Some((tk.len(), metrics::ospa(&positions, &tk, m.ospa_order, m.ospa_cutoff)))
    }

    /// One compact line per fused scan, as `launch` prints them while the
    /// network runs: `center  scan 12  3/3 inputs  5 tracks  OSPA 1.02 m  180 µs`.
    pub fn live_line(&self, node: &str, line: &ConsensusLine) -> String {
        // A fusion node's inputs, or a consensus node's: itself and its
        // neighbours.
        let consensus_node = node
            .parse::<u32>()
            .ok()
            .filter(|&id| self.net.config.consensus.is_some() && self.net.sensor_node(id).is_some());
        let inputs = match (self.net.fusion_node(node), consensus_node) {
            (Some(f), _) => f.sensors.len() + f.fusion_inputs.len(),
            (None, Some(id)) => 1 + self.net.consensus_neighbours(id).len(),
            (None, None) => {
                return format!("{node:<10} scan {:>4}  (not a fusion node of the network)", line.scan);
            }
        };
        if line.gap {
            return format!("{node:<10} scan {:>4}  not fused (the node was down)", line.scan);
        }
        let mut text = if self.net.scenario.synchronous() {
            format!("{node:<10} scan {:>4}", line.scan)
        } else {
            format!("{node:<10} instant {:>4} ({:.1} s)", line.scan, line.time)
        };
        text.push_str(&format!("  {}/{inputs} inputs", line.contributors.len()));
        if !line.ages.is_empty() {
            let ages: Vec<String> = line.ages.iter().map(|a| format!("{a:.2}")).collect();
            text.push_str(&format!(" (ages {} s)", ages.join("/")));
        }
        text.push_str(&format!("  {:>3} tracks", line.tracks.len()));
        if let Some((_, d)) = self.score(line) {
            text.push_str(&format!("  OSPA {d:>6.2} m"));
        }
        if let Some(us) = line.latency_us {
            text.push_str(&format!("  {us:>6} µs"));
        }
        text
    }
}

/// The consensus a fusion node wrote (`<id>.jsonl`) as a printable table:
/// per scan the contributors, the reported tracks and, when the network
/// simulates its data, the OSPA against the truth (gaps are listed, and
/// left out of the mean).
pub fn consensus_table(scorer: &Scorer, path: &Path) -> Result<String, LogError> {
    use std::fmt::Write as _;
    let lines = consensus_log::read(path)?;
    let name = path
        .file_stem()
        .map_or_else(String::new, |s| s.to_string_lossy().into_owned());
    let mut out = format!("consensus of {name}:\n");
    let _ = writeln!(
        out,
        "  {:>4}  {:>6}  {:>9}  {:<28}  tracks [label] (x, y)",
        "scan", "truth", "OSPA (m)", "contributors"
    );
    let (mut total, mut n) = (0.0, 0usize);
    for line in &lines {
        let scan = line.scan;
        if line.gap {
            let _ = writeln!(out, "  {scan:>4}  {:>6}  {:>9}  (not fused)", "-", "-");
            continue;
        }
        let (truth_n, ospa) = match scorer.score(line) {
            Some((present, d)) => {
                total += d;
                n += 1;
                (present.to_string(), format!("{d:.2}"))
            }
            None => ("-".into(), "-".into()),
        };
        let mut listed: Vec<String> = line
            .tracks
            .iter()
            .take(TRACKS_LISTED)
            .map(|t| format!("[{},{}] ({:.0}, {:.0})", t.label[0], t.label[1], t.x[0], t.x[1]))
            .collect();
        if line.tracks.len() > TRACKS_LISTED {
            listed.push(format!(
                "... {} tracks in all (the consensus file has them)",
                line.tracks.len()
            ));
        }
        let contributors = if line.contributors.len() > CONTRIBUTORS_LISTED {
            format!("{} inputs", line.contributors.len())
        } else if line.ages.len() == line.contributors.len() && !line.ages.is_empty() {
            // At an instant, each input with the age of what it gave.
            let aged: Vec<String> = (line.contributors.iter().zip(&line.ages))
                .map(|(c, a)| format!("{c} {a:.2}s"))
                .collect();
            aged.join(",")
        } else {
            line.contributors.join(",")
        };
        let _ = writeln!(
            out,
            "  {scan:>4}  {truth_n:>6}  {ospa:>9}  {contributors:<28}  {}",
            listed.join(" ")
        );
    }
    if n > 0 {
        let what = if scorer.net.scenario.synchronous() {
            "scans"
        } else {
            "fusion instants"
        };
        let _ = writeln!(out, "  mean OSPA over {n} {what}: {:.3} m", total / n as f64);
    }
    Ok(out)
}

/// How [`listen`] ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ListenEnd {
    /// The callback asked to stop (its count was reached).
    Done,
    /// A termination signal.
    Interrupted,
    /// No valid message for the given timeout.
    Silent,
}

/// Subscribes to `service` in `domain` and calls `on_message(header,
/// tracks, contributors)` for every valid message (a consensus, or a
/// sensor's posterior) until it returns false, a signal arrives, or no valid
/// message has come for `timeout`. Rejected messages are logged and skipped.
pub fn listen(
    domain: &str,
    service: &str,
    max_len: u64,
    key: Option<&AuthKey>,
    timeout: Option<Duration>,
    mut on_message: impl FnMut(&Header, &[Track], &[String]) -> std::io::Result<bool>,
) -> Result<ListenEnd, NodeError> {
    let node = ipc::create_node(domain, &format!("listen-{}", std::process::id()))?;
    let inlet = ipc::Inlet::new(&node, service)?;
    let waiter = ipc::Waiter::new()?;
    let _guard = waiter.attach(&[&inlet])?;
    let mut last = Instant::now();
    loop {
        let wait = timeout.map_or(Duration::from_millis(500), |t| {
            t.saturating_sub(last.elapsed()).min(Duration::from_millis(500))
        });
        if !waiter.wait(wait)? {
            return Ok(ListenEnd::Interrupted);
        }
        let mut outcome = Ok(true);
        inlet.receive(max_len, key, |header, checked| match checked {
            Ok(_) if !matches!(outcome, Ok(true)) => {}
            Ok(p) => {
                last = Instant::now();
                outcome = on_message(header, &p.to_tracks(), &p.contributor_names());
            }
            Err(e) => warn!(scan = header.scan, error = %e, "message rejected"),
        })?;
        match outcome {
            Ok(true) => {}
            Ok(false) => return Ok(ListenEnd::Done),
            Err(cause) => {
                return Err(NodeError::Output {
                    file: "stdout".into(),
                    cause,
                });
            }
        }
        if timeout.is_some_and(|t| last.elapsed() >= t) {
            return Ok(ListenEnd::Silent);
        }
    }
}
