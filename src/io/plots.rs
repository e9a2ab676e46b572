//! The SVG figures of an evaluation (feature `plots`): the paper's OSPA and
//! cardinality curves, and run 0 in the plane.

use std::collections::BTreeMap;
use std::path::Path;

use plotters::prelude::*;

use crate::eval::Evaluation;
use crate::types::Estimate;

/// A drawing failure, with its cause.
pub type PlotError = Box<dyn std::error::Error + Send + Sync>;

/// Draws the legend and writes the SVG.
fn finish_chart<'a, X: Ranged, Y: Ranged>(
    root: &DrawingArea<SVGBackend<'a>, plotters::coord::Shift>,
    chart: &mut ChartContext<'a, SVGBackend<'a>, Cartesian2d<X, Y>>,
) -> Result<(), PlotError> {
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
pub fn line_plot(
    path: &Path,
    title: &str,
    y_label: &str,
    names: &[&str],
    columns: &[&[f64]],
    truth: Option<&[f64]>,
) -> Result<(), PlotError> {
    let scans = columns.iter().map(|c| c.len()).max().unwrap_or(0).max(1);
    let y_max = columns
        .iter()
        .flat_map(|c| c.iter())
        .chain(truth.into_iter().flatten())
        .fold(1.0f64, |a, &b| a.max(b))
        * 1.1;
    let root = SVGBackend::new(path, (800, 480)).into_drawing_area();
    let draw = || -> Result<(), PlotError> {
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
    draw()
}

/// Run 0 in the plane, one panel per sensor's local estimates and per
/// method's estimates, each over the truth (the paper's Fig. 4 a–c).
pub fn track_plot(path: &Path, eval: &Evaluation) -> Result<(), PlotError> {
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
    let draw = || -> Result<(), PlotError> {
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
    draw()
}
