//! A fusion node's output file (`--out`, `<id>.jsonl` under `launch`): one
//! JSON line per scan in the `estimates.jsonl` format (method `gci-lsm`),
//! plus the contributors of the scan, every track's sources, and `"gap":
//! true` for a scan the node could not fuse (it was down). A restarted node
//! reads it back to resume where it stopped, labels included.

use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::fusion::ConsensusLabels;
use crate::types::{FusedTrack, Label, Source};

/// One line of the file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ConsensusLine {
    pub method: String,
    pub scan: u32,
    /// The scan's time (s); 0 in files written before it was recorded.
    #[serde(default)]
    pub time: f64,
    pub tracks: Vec<ConsensusTrack>,
    pub contributors: Vec<String>,
    /// The node published nothing for this scan.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub gap: bool,
    /// From the send of the scan's last input to this line (µs), as the
    /// fusion node measured it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub latency_us: Option<u64>,
    /// At a fusion instant (sensors on their own clocks): each
    /// contributor's age t − τ (s), in the order of `contributors`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub ages: Vec<f64>,
}

/// A reported consensus track.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ConsensusTrack {
    pub label: [u32; 2],
    pub r: f64,
    /// The mean of the heaviest component, `[px, py, vx, vy]`.
    pub x: [f64; 4],
    /// Its covariance, row by row (absent in files written before it was).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cov: Option<[[f64; 4]; 4]>,
    /// `(source, its label)` of the tracks it was fused from.
    #[serde(default)]
    pub sources: Vec<(Source, [u32; 2])>,
}

impl ConsensusLine {
    /// The line of a published consensus of scan `scan` at `time` (s): the
    /// tracks with `r ≥ threshold`.
    pub fn new(scan: u32, time: f64, fused: &[FusedTrack], contributors: &[String], threshold: f64) -> Self {
        let tracks = fused
            .iter()
            .filter(|f| f.track.existence >= threshold)
            .filter_map(|f| {
                let c = f.track.density.heaviest()?;
                Some(ConsensusTrack {
                    label: [f.track.label.birth_scan, f.track.label.index],
                    r: f.track.existence,
                    x: [c.mean[0], c.mean[1], c.mean[2], c.mean[3]],
                    cov: Some(std::array::from_fn(|i| std::array::from_fn(|j| c.cov[(i, j)]))),
                    sources: f.sources.iter().map(|(s, l)| (*s, [l.birth_scan, l.index])).collect(),
                })
            })
            .collect();
        Self {
            method: "gci-lsm".into(),
            scan,
            time,
            tracks,
            contributors: contributors.to_vec(),
            gap: false,
            latency_us: None,
            ages: Vec::new(),
        }
    }

    /// The line of a scan (at `time`, s) that was not fused.
    pub fn gap(scan: u32, time: f64) -> Self {
        Self {
            method: "gci-lsm".into(),
            scan,
            time,
            tracks: Vec::new(),
            contributors: Vec::new(),
            gap: true,
            latency_us: None,
            ages: Vec::new(),
        }
    }

    /// Writes the line with one `write_all`, so that a reader of the file
    /// (a test, `tail -f`) never sees a line in part, even past a buffer.
    pub fn write(&self, out: &mut impl Write) -> std::io::Result<()> {
        let mut line = serde_json::to_vec(self)?;
        line.push(b'\n');
        out.write_all(&line)
    }
}

/// Why an output file could not be read back.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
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
    #[error("{file}: line {line}: scan {scan} does not follow scan {previous}")]
    Order {
        file: PathBuf,
        line: usize,
        scan: u32,
        previous: u32,
    },
}

/// Every line of an output file, checked to be in scan order. A last line
/// cut short (the node was killed while writing it) is left out.
pub fn read(path: &Path) -> Result<Vec<ConsensusLine>, LogError> {
    let file = std::fs::File::open(path).map_err(|cause| LogError::Read {
        file: path.to_path_buf(),
        cause,
    })?;
    let texts: Vec<String> = std::io::BufReader::new(file)
        .lines()
        .collect::<Result<_, _>>()
        .map_err(|cause| LogError::Read {
            file: path.to_path_buf(),
            cause,
        })?;
    let mut lines: Vec<ConsensusLine> = Vec::with_capacity(texts.len());
    for (i, text) in texts.iter().enumerate() {
        let line = match serde_json::from_str::<ConsensusLine>(text) {
            Ok(l) => l,
            Err(e) if i + 1 == texts.len() && e.is_eof() => break,
            Err(cause) => {
                return Err(LogError::Line {
                    file: path.to_path_buf(),
                    line: i + 1,
                    cause,
                });
            }
        };
        if let Some(prev) = lines.last()
            && line.scan <= prev.scan
        {
            return Err(LogError::Order {
                file: path.to_path_buf(),
                line: i + 1,
                scan: line.scan,
                previous: prev.scan,
            });
        }
        lines.push(line);
    }
    Ok(lines)
}

/// Follows a fusion node's output file as it grows (`launch`'s live
/// lines): each [`Tail::poll`] returns the lines completed since the last.
/// A line is written whole, but may be read before its newline: such a
/// remainder waits for the next poll. A file that shrank (recreated) is
/// read again from its start.
#[derive(Debug)]
pub struct Tail {
    path: PathBuf,
    offset: u64,
    partial: Vec<u8>,
}

impl Tail {
    pub fn new(path: PathBuf) -> Self {
        Self {
            path,
            offset: 0,
            partial: Vec::new(),
        }
    }

    /// The lines completed since the last poll (none while the file does
    /// not exist); a line that does not parse is skipped.
    pub fn poll(&mut self) -> Vec<ConsensusLine> {
        use std::io::{Read, Seek, SeekFrom};
        let Ok(mut file) = std::fs::File::open(&self.path) else {
            return Vec::new();
        };
        let len = file.metadata().map_or(0, |m| m.len());
        if len < self.offset {
            (self.offset, self.partial) = (0, Vec::new());
        }
        let mut bytes = Vec::new();
        if file.seek(SeekFrom::Start(self.offset)).is_err() || file.read_to_end(&mut bytes).is_err() {
            return Vec::new();
        }
        self.offset += bytes.len() as u64;
        self.partial.extend_from_slice(&bytes);
        let Some(end) = self.partial.iter().rposition(|&b| b == b'\n') else {
            return Vec::new();
        };
        let complete: Vec<u8> = self.partial.drain(..=end).collect();
        complete
            .split(|&b| b == b'\n')
            .filter(|l| !l.is_empty())
            .filter_map(|l| serde_json::from_slice(l).ok())
            .collect()
    }
}

/// The consensus labels as they were after `line`: each reported track's
/// label with its sources, so that the next scan's fused tracks inherit
/// them (tracks below the report threshold were not written and get new
/// labels).
pub fn labels_after(line: &ConsensusLine) -> ConsensusLabels {
    ConsensusLabels::restore(
        line.tracks
            .iter()
            .map(|t| {
                let sources = t.sources.iter().map(|(s, l)| (*s, Label::new(l[0], l[1]))).collect();
                (Label::new(t.label[0], t.label[1]), sources)
            })
            .collect(),
    )
}

/// The scans of `0..scans` that `lines` does not report as fused: missing
/// or marked as gaps.
pub fn unfused_scans(lines: &[ConsensusLine], scans: u32) -> Vec<u32> {
    let mut fused = vec![false; scans as usize];
    for l in lines.iter().filter(|l| !l.gap) {
        if let Some(f) = fused.get_mut(l.scan as usize) {
            *f = true;
        }
    }
    (0..scans).filter(|&k| !fused[k as usize]).collect()
}

/// Scan numbers as ranges: `3, 7-9, 12`.
pub fn ranges(scans: &[u32]) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut i = 0;
    while i < scans.len() {
        let mut j = i;
        while j + 1 < scans.len() && scans[j + 1] == scans[j] + 1 {
            j += 1;
        }
        parts.push(if i == j {
            scans[i].to_string()
        } else {
            format!("{}-{}", scans[i], scans[j])
        });
        i = j + 1;
    }
    parts.join(", ")
}
