//! Reading a network's consensus: `labelfuse listen` (subscribe and hand
//! every consensus to a callback) and the table `launch` prints from a
//! fusion node's JSONL output.

use std::path::{Path, PathBuf};
use std::time::Duration;

use tracing::warn;

use crate::eval::generate_truth;
use crate::types::Track;

use super::network::Network;
use super::node::NodeError;
use super::transport as ipc;

/// Why a consensus file could not be tabulated.
#[derive(Debug, thiserror::Error)]
pub enum TableError {
    #[error("{file}: cannot read")]
    Read {
        file: PathBuf,
        #[source]
        cause: std::io::Error,
    },
    #[error("{file}: line {line}")]
    Line {
        file: PathBuf,
        line: usize,
        #[source]
        cause: serde_json::Error,
    },
}

/// The consensus a fusion node wrote (`<id>.jsonl`) as a printable table:
/// per scan the contributors, the reported tracks and, when the network
/// simulates its data, the OSPA against the truth.
pub fn consensus_table(net: &Network, path: &Path) -> Result<String, TableError> {
    use std::fmt::Write as _;
    let text = std::fs::read_to_string(path).map_err(|cause| TableError::Read {
        file: path.to_path_buf(),
        cause,
    })?;
    let sc = &net.scenario;
    let simulated = net.config.sensors.iter().all(|s| s.measurements.is_none());
    let truth = simulated.then(|| generate_truth(&sc.targets, net.scans().max(sc.scans), &sc.motion));
    let mut out = String::new();
    let name = path
        .file_stem()
        .map_or_else(String::new, |s| s.to_string_lossy().into_owned());
    let _ = writeln!(out, "consensus of {name}:");
    let _ = writeln!(
        out,
        "  {:>4}  {:>6}  {:>9}  {:<28}  tracks [label] (x, y)",
        "scan", "truth", "OSPA (m)", "contributors"
    );
    let mut total = 0.0;
    let mut n = 0usize;
    for (index, line) in text.lines().enumerate() {
        let v: serde_json::Value = serde_json::from_str(line).map_err(|cause| TableError::Line {
            file: path.to_path_buf(),
            line: index + 1,
            cause,
        })?;
        let scan = v["scan"].as_u64().unwrap_or(0) as usize;
        let tracks = v["tracks"].as_array().cloned().unwrap_or_default();
        let positions: Vec<crate::eval::metrics::Position> = tracks
            .iter()
            .filter_map(|t| {
                Some(crate::eval::metrics::Position::new(
                    t["x"][0].as_f64()?,
                    t["x"][1].as_f64()?,
                ))
            })
            .collect();
        let contributors: Vec<String> = v["contributors"]
            .as_array()
            .map(|a| a.iter().filter_map(|c| c.as_str().map(String::from)).collect())
            .unwrap_or_default();
        let (truth_n, ospa) = match &truth {
            Some(t) => {
                let tk: Vec<crate::eval::metrics::Position> = t.scans.get(scan).map_or_else(Vec::new, |s| {
                    s.iter()
                        .map(|p| crate::eval::metrics::Position::new(p.state[0], p.state[1]))
                        .collect()
                });
                let d = crate::eval::metrics::ospa(&positions, &tk, sc.metrics.ospa_order, sc.metrics.ospa_cutoff);
                total += d;
                n += 1;
                (tk.len().to_string(), format!("{d:.2}"))
            }
            None => ("-".into(), "-".into()),
        };
        let listed: Vec<String> = tracks
            .iter()
            .map(|t| {
                format!(
                    "[{},{}] ({:.0}, {:.0})",
                    t["label"][0],
                    t["label"][1],
                    t["x"][0].as_f64().unwrap_or(f64::NAN),
                    t["x"][1].as_f64().unwrap_or(f64::NAN)
                )
            })
            .collect();
        let _ = writeln!(
            out,
            "  {scan:>4}  {truth_n:>6}  {ospa:>9}  {:<28}  {}",
            contributors.join(","),
            listed.join(" ")
        );
    }
    if n > 0 {
        let _ = writeln!(out, "  mean OSPA over {n} scans: {:.3} m", total / n as f64);
    }
    Ok(out)
}

/// Subscribes to `service` in `domain` and calls `on_message(scan, tracks,
/// contributors)` for every valid consensus until it returns false or a
/// signal arrives. Rejected messages are logged and skipped.
pub fn listen(
    domain: &str,
    service: &str,
    max_len: u64,
    mut on_message: impl FnMut(u32, &[Track], &[String]) -> std::io::Result<bool>,
) -> Result<(), NodeError> {
    let node = ipc::create_node(domain, &format!("listen-{}", std::process::id()))?;
    let inlet = ipc::Inlet::new(&node, service)?;
    let waiter = ipc::Waiter::new()?;
    let _guard = waiter.attach(&[&inlet])?;
    loop {
        if !waiter.wait(Duration::from_millis(500))? {
            return Ok(());
        }
        let (messages, _) = inlet.drain(max_len)?;
        for (header, decoded) in messages {
            match decoded {
                Ok(p) => {
                    let tracks: Vec<Track> = p.tracks.iter().map(|t| t.to_track()).collect();
                    let go_on =
                        on_message(header.scan, &tracks, &p.contributors).map_err(|cause| NodeError::Output {
                            file: "stdout".into(),
                            cause,
                        })?;
                    if !go_on {
                        return Ok(());
                    }
                }
                Err(e) => warn!(scan = header.scan, error = %e, "message rejected"),
            }
        }
    }
}
