//! Writing an evaluation's outputs (design.md): `summary.json`, `ospa.csv`,
//! `cardinality.csv`, `ospa.svg`, `cardinality.svg`, `tracks.svg` and
//! `estimates.jsonl`.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use plotters::prelude::*;
use serde::Serialize;

use crate::eval::{Evaluation, MethodSummary};
use crate::lmb::Estimate;

/// Why an output could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("{file}: {message}")]
    Write { file: PathBuf, message: String },
}

fn write_err(file: &Path, e: impl std::fmt::Display) -> ReportError {
    ReportError::Write {
        file: file.to_path_buf(),
        message: e.to_string(),
    }
}

/// `summary.json` as design.md specifies it.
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
        line_plot(
            &dir.join("ospa.svg"),
            "OSPA (p = 1, c = 100 m)",
            "OSPA (m)",
            &names,
            &ospa,
            None,
        )?;
    }
    let truth: Option<Vec<f64>> = eval
        .truth_cardinality
        .as_ref()
        .map(|t| t.iter().map(|&n| n as f64).collect());
    write_table(&dir.join("cardinality.csv"), &names, &card, truth.as_deref())?;
    line_plot(
        &dir.join("cardinality.svg"),
        "Cardinality",
        "targets",
        &names,
        &card,
        truth.as_deref(),
    )?;
    track_plot(&dir.join("tracks.svg"), eval)?;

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

/// Draws the legend and writes the SVG.
fn finish_chart<'a, X: Ranged, Y: Ranged>(
    root: &DrawingArea<SVGBackend<'a>, plotters::coord::Shift>,
    chart: &mut ChartContext<'a, SVGBackend<'a>, Cartesian2d<X, Y>>,
) -> Result<(), Box<dyn std::error::Error + 'a>> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

fn series_color(i: usize) -> RGBColor {
    const COLORS: [RGBColor; 8] = [
        RGBColor(31, 119, 180),
        RGBColor(214, 39, 40),
        RGBColor(44, 160, 44),
        RGBColor(255, 127, 14),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(23, 190, 207),
    ];
    COLORS[i % COLORS.len()]
}

/// A per-scan line plot with one curve per method (and a dashed truth).
fn line_plot(
    path: &Path,
    title: &str,
    y_label: &str,
    names: &[&str],
    columns: &[&[f64]],
    truth: Option<&[f64]>,
) -> Result<(), ReportError> {
    let scans = columns.iter().map(|c| c.len()).max().unwrap_or(0).max(1);
    let y_max = columns
        .iter()
        .flat_map(|c| c.iter())
        .chain(truth.into_iter().flatten())
        .fold(1.0f64, |a, &b| a.max(b))
        * 1.1;
    let root = SVGBackend::new(path, (800, 480)).into_drawing_area();
    let draw = || -> Result<(), Box<dyn std::error::Error + '_>> {
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(56)
            .build_cartesian_2d(0f64..(scans - 1).max(1) as f64, 0f64..y_max)?;
        chart.configure_mesh().x_desc("scan").y_desc(y_label).draw()?;
        if let Some(t) = truth {
            chart
                .draw_series(LineSeries::new(
                    t.iter().enumerate().map(|(k, &v)| (k as f64, v)),
                    BLACK.stroke_width(1),
                ))?
                .label("truth")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
        }
        for (i, (name, col)) in names.iter().zip(columns).enumerate() {
            let color = series_color(i);
            chart
                .draw_series(LineSeries::new(
                    col.iter().enumerate().map(|(k, &v)| (k as f64, v)),
                    color.stroke_width(2),
                ))?
                .label(*name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
        }
        finish_chart(&root, &mut chart)
    };
    draw().map_err(|e| write_err(path, e))
}

/// Run 0 in the plane, one panel per sensor's local estimates and per
/// method's estimates, each over the truth (the paper's Fig. 4 a–c).
fn track_plot(path: &Path, eval: &Evaluation) -> Result<(), ReportError> {
    let data = &eval.first_data;
    let layers: Vec<(String, &Vec<Vec<Estimate>>)> = eval
        .first_output
        .sensors
        .iter()
        .map(|(id, est)| (format!("sensor {id} (local LMB)"), est))
        .chain(
            eval.first_output
                .methods
                .iter()
                .map(|(m, est)| (m.name().to_string(), est)),
        )
        .collect();
    let mut xs: Vec<f64> = Vec::new();
    let mut ys: Vec<f64> = Vec::new();
    let points = data
        .truth
        .iter()
        .flat_map(|t| t.scans.iter().flatten().map(|p| (p.state[0], p.state[1])))
        .chain(
            layers
                .iter()
                .flat_map(|(_, e)| e.iter().flatten().map(|e| (e.state[0], e.state[1]))),
        );
    for (x, y) in points {
        xs.push(x);
        ys.push(y);
    }
    let range = |v: &[f64]| {
        let (lo, hi) = v
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
        if lo.is_finite() {
            (lo - 50.0, hi + 50.0)
        } else {
            (-1000.0, 1000.0)
        }
    };
    let ((x0, x1), (y0, y1)) = (range(&xs), range(&ys));
    let mut truth_lines: BTreeMap<u32, Vec<(f64, f64)>> = BTreeMap::new();
    if let Some(t) = &data.truth {
        for p in t.scans.iter().flatten() {
            truth_lines.entry(p.id).or_default().push((p.state[0], p.state[1]));
        }
    }
    let cols = layers.len().clamp(1, 3);
    let rows = layers.len().div_ceil(cols).max(1);
    let root = SVGBackend::new(path, (420 * cols as u32, 420 * rows as u32 + 30)).into_drawing_area();
    let draw = || -> Result<(), Box<dyn std::error::Error + '_>> {
        root.fill(&WHITE)?;
        let root = root.titled("Run 0: estimates (dots) against the truth (lines)", ("sans-serif", 20))?;
        for (i, (panel, (name, est))) in root.split_evenly((rows, cols)).iter().zip(&layers).enumerate() {
            let mut chart = ChartBuilder::on(panel)
                .caption(name.as_str(), ("sans-serif", 16))
                .margin(8)
                .x_label_area_size(30)
                .y_label_area_size(44)
                .build_cartesian_2d(x0..x1, y0..y1)?;
            chart
                .configure_mesh()
                .x_desc("x (m)")
                .y_desc("y (m)")
                .light_line_style(WHITE)
                .draw()?;
            for line in truth_lines.values() {
                chart.draw_series(LineSeries::new(line.iter().copied(), BLACK.stroke_width(1)))?;
            }
            let color = series_color(i);
            chart.draw_series(
                est.iter()
                    .flatten()
                    .map(|e| Circle::new((e.state[0], e.state[1]), 2, color.filled())),
            )?;
        }
        root.present()?;
        Ok(())
    };
    draw().map_err(|e| write_err(path, e))
}
