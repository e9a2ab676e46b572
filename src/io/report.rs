//! Writing an evaluation's outputs: `summary.json`, `ospa.csv`,
//! `cardinality.csv`, `estimates.jsonl` and (with the `plots` feature)
//! `ospa.svg`, `cardinality.svg` and `tracks.svg`.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::eval::{Evaluation, MethodSummary};
use crate::types::Estimate;

/// Why an output could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("{file}: cannot write")]
    Write {
        file: PathBuf,
        #[source]
        cause: Box<dyn std::error::Error + Send + Sync>,
    },
}

fn write_err(file: &Path, e: impl Into<Box<dyn std::error::Error + Send + Sync>>) -> ReportError {
    ReportError::Write {
        file: file.to_path_buf(),
        cause: e.into(),
    }
}

/// `summary.json`, as the README documents it.
#[derive(Serialize)]
pub struct Summary<'a> {
    pub scenario: &'a str,
    pub runs: usize,
    pub scans: usize,
    pub seed: u64,
    pub wall_s: f64,
    pub truth_cardinality: Option<&'a [usize]>,
    pub methods: BTreeMap<&'static str, &'a MethodSummary>,
}

impl<'a> Summary<'a> {
    pub fn new(scenario: &'a str, seed: u64, wall_s: f64, eval: &'a Evaluation) -> Self {
        Self {
            scenario,
            runs: eval.runs,
            scans: eval.scans,
            seed,
            wall_s,
            truth_cardinality: eval.truth_cardinality.as_deref(),
            methods: eval.methods.iter().map(|(m, s)| (m.name(), s)).collect(),
        }
    }
}

/// One line of `estimates.jsonl`.
#[derive(Serialize)]
struct EstimateLine<'a> {
    method: &'a str,
    scan: usize,
    tracks: Vec<TrackLine>,
    #[serde(skip_serializing_if = "Option::is_none")]
    contributors: Option<&'a [String]>,
}

#[derive(Serialize)]
struct TrackLine {
    label: Option<[u32; 2]>,
    r: f64,
    x: [f64; 4],
}

/// Writes one `estimates.jsonl` line: `{"method","scan","tracks":[..]}`,
/// plus `"contributors"` when given (consensus of a fusion node).
pub fn write_estimate_line(
    out: &mut impl Write,
    method: &str,
    scan: usize,
    estimates: &[Estimate],
    contributors: Option<&[String]>,
) -> std::io::Result<()> {
    let line = EstimateLine {
        method,
        scan,
        tracks: estimates
            .iter()
            .map(|e| TrackLine {
                label: e.label.map(|l| [l.birth_scan, l.index]),
                r: e.existence,
                x: [e.state[0], e.state[1], e.state[2], e.state[3]],
            })
            .collect(),
        contributors,
    };
    serde_json::to_writer(&mut *out, &line)?;
    out.write_all(b"\n")
}

/// Writes one `estimates.jsonl` line per scan of one method.
pub fn write_estimate_lines(out: &mut impl Write, method: &str, scans: &[Vec<Estimate>]) -> std::io::Result<()> {
    for (scan, est) in scans.iter().enumerate() {
        write_estimate_line(out, method, scan, est, None)?;
    }
    Ok(())
}

/// Writes every output of an evaluation into `dir` (created if needed).
pub fn write_all(dir: &Path, summary: &Summary, eval: &Evaluation) -> Result<(), ReportError> {
    std::fs::create_dir_all(dir).map_err(|e| write_err(dir, e))?;
    let path = dir.join("summary.json");
    let text = serde_json::to_string_pretty(summary).map_err(|e| write_err(&path, e))?;
    std::fs::write(&path, text + "\n").map_err(|e| write_err(&path, e))?;

    let names: Vec<&str> = eval.methods.keys().map(|m| m.name()).collect();
    let ospa: Vec<&[f64]> = eval.methods.values().map(|s| s.ospa.as_slice()).collect();
    let card: Vec<&[f64]> = eval.methods.values().map(|s| s.cardinality.as_slice()).collect();
    if eval.truth_cardinality.is_some() {
        write_table(&dir.join("ospa.csv"), &names, &ospa, None)?;
        #[cfg(feature = "plots")]
        {
            let path = dir.join("ospa.svg");
            super::plots::line_plot(&path, "OSPA (p = 1, c = 100 m)", "OSPA (m)", &names, &ospa, None)
                .map_err(|e| write_err(&path, e))?;
        }
    }
    let truth: Option<Vec<f64>> = eval
        .truth_cardinality
        .as_ref()
        .map(|t| t.iter().map(|&n| n as f64).collect());
    write_table(&dir.join("cardinality.csv"), &names, &card, truth.as_deref())?;
    #[cfg(feature = "plots")]
    {
        let path = dir.join("cardinality.svg");
        super::plots::line_plot(&path, "Cardinality", "targets", &names, &card, truth.as_deref())
            .map_err(|e| write_err(&path, e))?;
        let path = dir.join("tracks.svg");
        super::plots::track_plot(&path, eval).map_err(|e| write_err(&path, e))?;
    }

    let path = dir.join("estimates.jsonl");
    let mut out = BufWriter::new(File::create(&path).map_err(|e| write_err(&path, e))?);
    for (m, scans) in &eval.first_output.methods {
        write_estimate_lines(&mut out, m.name(), scans).map_err(|e| write_err(&path, e))?;
    }
    out.flush().map_err(|e| write_err(&path, e))
}

/// One row per scan, one column per method (and `truth` when given).
fn write_table(path: &Path, names: &[&str], columns: &[&[f64]], truth: Option<&[f64]>) -> Result<(), ReportError> {
    let mut w = csv::Writer::from_path(path).map_err(|e| write_err(path, e))?;
    let mut header = vec!["scan".to_string()];
    if truth.is_some() {
        header.push("truth".into());
    }
    header.extend(names.iter().map(|s| s.to_string()));
    w.write_record(&header).map_err(|e| write_err(path, e))?;
    let scans = columns.iter().map(|c| c.len()).max().unwrap_or(0);
    for k in 0..scans {
        let mut row = vec![k.to_string()];
        if let Some(t) = truth {
            row.push(t.get(k).map_or(String::new(), |v| v.to_string()));
        }
        row.extend(
            columns
                .iter()
                .map(|c| c.get(k).map_or(String::new(), |v| format!("{v:.6}"))),
        );
        w.write_record(&row).map_err(|e| write_err(path, e))?;
    }
    w.flush().map_err(|e| write_err(path, e))
}
