//! The SVG figures of an evaluation (feature `plots`): the paper's OSPA and
//! cardinality curves, and run 0 in the plane.
//!
//! Made to be read at a glance: the legend sits outside the plot area, the
//! OSPA axis is logarithmic (methods a few metres apart stay apart next to
//! the 100 m cut-off) with the 10–90 % band over the runs, counts have
//! integer ticks, the truth is drawn dashed on top, and tracks are coloured
//! by label, the same label in the same colour in every panel. A method has
//! one colour in every figure whatever the method list, and a marker of its
//! own, placed apart from the others', so that curves that coincide both
//! show, and the legend says which lies on which.

use std::collections::BTreeMap;
use std::path::Path;

use plotters::coord::CoordTranslate;
use plotters::prelude::*;

use crate::eval::Evaluation;
use crate::models::FieldOfView;
use crate::types::{Estimate, Label, RunData};

/// A drawing failure, with its cause.
pub type PlotError = Box<dyn std::error::Error + Send + Sync>;

const FONT: &str = "sans-serif";
const LEGEND_WIDTH: u32 = 180;

/// A method's colour, from its name alone (a lagged method, `name@lagL`,
/// its method's): the same in every figure whatever the method list.
/// The paper's methods have their own; another name (`local:3`) one of
/// the rest, picked by its bytes.
fn method_color(name: &str) -> RGBColor {
    // In the order of METHOD_ORDER.
    const OWN: [RGBColor; 6] = [
        RGBColor(31, 119, 180),
        RGBColor(214, 39, 40),
        RGBColor(44, 160, 44),
        RGBColor(255, 127, 14),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
    ];
    const OTHERS: [RGBColor; 3] = [RGBColor(227, 119, 194), RGBColor(23, 190, 207), RGBColor(188, 189, 34)];
    let base = name.split('@').next().unwrap_or(name);
    // Each consensus node its own, from the label hues past the six above
    // (the same hues in another order): eight nodes in one figure apart.
    if let Some(n) = base.strip_prefix("consensus:").and_then(|n| n.parse::<usize>().ok()) {
        let own = super::colour::LABEL_PALETTE.len() - OWN.len();
        let [r, g, b] = super::colour::LABEL_PALETTE[OWN.len() + n.saturating_sub(1) % own];
        return RGBColor(r, g, b);
    }
    METHOD_ORDER.iter().position(|n| *n == base).map_or_else(
        || OTHERS[base.bytes().map(usize::from).sum::<usize>() % OTHERS.len()],
        |i| OWN[i],
    )
}

/// The methods with a colour and marker of their own, in that order.
const METHOD_ORDER: [&str; 6] = ["gci-lsm", "gci-lmb", "gci-gmb", "gci-phd", "local", "local-phd"];

/// A method's marker: with its colour, how a curve is told from one it
/// lies on (their markers also sit at different scans).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Marker {
    Dot,
    Ring,
    Triangle,
    Cross,
    Square,
}

impl Marker {
    /// A method's marker, from its name as its colour is.
    fn of(name: &str) -> Self {
        let base = name.split('@').next().unwrap_or(name);
        let i = METHOD_ORDER
            .iter()
            .position(|n| *n == base)
            .unwrap_or_else(|| base.bytes().map(usize::from).sum());
        // In METHOD_ORDER: no two of the paper's five share a shape.
        [
            Marker::Ring,
            Marker::Cross,
            Marker::Triangle,
            Marker::Dot,
            Marker::Square,
        ][i % 5]
    }
}

/// Draws `marker` at every point of `points` on a chart.
fn draw_markers<CT>(
    chart: &mut ChartContext<'_, SVGBackend<'_>, CT>,
    points: &[(f64, f64)],
    marker: Marker,
    color: RGBColor,
) -> Result<(), PlotError>
where
    CT: CoordTranslate<From = (f64, f64)>,
{
    let at = points.iter().copied();
    match marker {
        Marker::Dot => chart.draw_series(at.map(|p| Circle::new(p, 4, color.filled())))?,
        Marker::Ring => chart.draw_series(at.map(|p| Circle::new(p, 4, color.stroke_width(2))))?,
        Marker::Triangle => chart.draw_series(at.map(|p| TriangleMarker::new(p, 5, color.filled())))?,
        Marker::Cross => chart.draw_series(at.map(|p| Cross::new(p, 4, color.stroke_width(2))))?,
        Marker::Square => {
            chart.draw_series(at.map(|p| EmptyElement::at(p) + Rectangle::new([(-4, -4), (4, 4)], color.filled())))?
        }
    };
    Ok(())
}

/// Where method `i` of `n` puts its markers on a curve of `len` points:
/// about ten, each method's shifted along, so that curves that coincide
/// show every marker.
fn marker_points(len: usize, i: usize, n: usize) -> impl Iterator<Item = usize> {
    let step = (len / 10).max(1);
    (i * step / n.max(1)..len).step_by(step)
}

/// For each curve, the first earlier one it lies on everywhere (equal to
/// 1e-9), if any: the legend says so, since only one of them is seen.
fn coinciding(columns: &[&[f64]]) -> Vec<Option<usize>> {
    let same = |a: &[f64], b: &[f64]| {
        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() <= 1e-9 * x.abs().max(1.0))
    };
    (0..columns.len())
        .map(|j| (0..j).find(|&i| same(columns[i], columns[j])))
        .collect()
}

/// Every label's colour ([`super::colour::label_rgb`]: from the label
/// itself, the same in every panel, on the live map and in Foxglove).
fn label_colors<'a>(layers: impl Iterator<Item = &'a [Vec<Estimate>]>) -> BTreeMap<Label, RGBColor> {
    let mut colors = BTreeMap::new();
    for e in layers.flatten().flatten() {
        if let Some(l) = e.label {
            colors.entry(l).or_insert_with(|| {
                let [r, g, b] = super::colour::label_rgb([l.birth_scan, l.index]);
                RGBColor(r, g, b)
            });
        }
    }
    colors
}

/// Integer tick positions from 0 to `max` (at most about 12 of them).
fn integer_ticks(max: f64) -> Vec<f64> {
    let top = max.ceil().max(1.0);
    let step = [1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0, 1000.0]
        .into_iter()
        .find(|s| top / s <= 12.0)
        .unwrap_or_else(|| (top / 10.0).ceil());
    (0..=(top / step) as usize).map(|i| i as f64 * step).collect()
}

/// One legend entry: a line or a dashed line, its marker, and its name.
struct Entry {
    name: String,
    color: RGBColor,
    dashed: bool,
    marker: Option<Marker>,
}

/// The frame of a per-scan figure: its title and axis areas.
fn per_scan_chart<'a, 'b>(
    plot: &'a DrawingArea<SVGBackend<'b>, plotters::coord::Shift>,
    title: &str,
) -> ChartBuilder<'a, 'b, SVGBackend<'b>> {
    let mut builder = ChartBuilder::on(plot);
    builder
        .caption(title, (FONT, 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60);
    builder
}

/// One legend entry per method, in the curves' colours and markers; a
/// curve hidden under an earlier one says which.
fn method_entries(names: &[&str], columns: &[&[f64]]) -> Vec<Entry> {
    let on = coinciding(columns);
    names
        .iter()
        .enumerate()
        .map(|(i, name)| Entry {
            name: match on.get(i).copied().flatten() {
                Some(j) => format!("{name} (= {})", names[j]),
                None => (*name).to_string(),
            },
            color: method_color(name),
            dashed: false,
            marker: Some(Marker::of(name)),
        })
        .collect()
}

/// A method's curve: the line, then its markers.
fn draw_curve<CT>(
    chart: &mut ChartContext<'_, SVGBackend<'_>, CT>,
    points: &[(f64, f64)],
    (i, n): (usize, usize),
    name: &str,
) -> Result<(), PlotError>
where
    CT: CoordTranslate<From = (f64, f64)>,
{
    let color = method_color(name);
    chart.draw_series(LineSeries::new(points.iter().copied(), color.stroke_width(2)))?;
    let marks: Vec<(f64, f64)> = marker_points(points.len(), i, n).map(|k| points[k]).collect();
    draw_markers(chart, &marks, Marker::of(name), color)
}

/// Draws the legend in its own area, right of the plot.
fn draw_legend(area: &DrawingArea<SVGBackend, plotters::coord::Shift>, entries: &[Entry]) -> Result<(), PlotError> {
    for (i, e) in entries.iter().enumerate() {
        let y = 50 + 22 * i as i32;
        if e.dashed {
            for x in (4..28).step_by(8) {
                area.draw(&PathElement::new(vec![(x, y), (x + 4, y)], e.color.stroke_width(2)))?;
            }
        } else {
            area.draw(&PathElement::new(vec![(4, y), (28, y)], e.color.stroke_width(2)))?;
        }
        let at = (16, y);
        match e.marker {
            Some(Marker::Dot) => area.draw(&Circle::new(at, 4, e.color.filled()))?,
            Some(Marker::Ring) => area.draw(&Circle::new(at, 4, e.color.stroke_width(2)))?,
            Some(Marker::Triangle) => area.draw(&TriangleMarker::new(at, 5, e.color.filled()))?,
            Some(Marker::Cross) => area.draw(&Cross::new(at, 4, e.color.stroke_width(2)))?,
            Some(Marker::Square) => area.draw(&Rectangle::new([(12, y - 4), (20, y + 4)], e.color.filled()))?,
            None => {}
        }
        area.draw(&Text::new(e.name.clone(), (34, y - 7), (FONT, 14)))?;
    }
    Ok(())
}

/// The x axis of a per-scan figure: scan numbers, or (sensors on their own
/// clocks) seconds, each column's k-th value at its own k-th time.
#[derive(Clone, Debug, Default)]
pub struct Times {
    /// Per column, the time of each of its rows (s).
    pub columns: Vec<Vec<f64>>,
    /// The time of each truth row (s).
    pub truth: Vec<f64>,
    /// The run's span (s).
    pub end: f64,
}

impl Times {
    /// Column `i`'s k-th abscissa: its time, or k on scans.
    fn x(times: Option<&Self>, i: usize, k: usize) -> f64 {
        times
            .and_then(|t| t.columns.get(i)?.get(k).copied())
            .unwrap_or(k as f64)
    }

    /// The truth's k-th abscissa.
    fn truth_x(times: Option<&Self>, k: usize) -> f64 {
        times.and_then(|t| t.truth.get(k).copied()).unwrap_or(k as f64)
    }
}

/// The x range and description of a per-scan figure of `scans` rows.
fn x_range(times: Option<&Times>, scans: usize) -> (std::ops::Range<f64>, &'static str) {
    match times {
        Some(t) => (0.0..t.end, "time (s)"),
        None => (0.0..(scans - 1) as f64, "scan"),
    }
}

/// The OSPA per scan, one curve per method over its 10–90 % band across the
/// runs (no band for one run), on a logarithmic axis up to the cut-off.
pub fn ospa_plot(
    path: &Path,
    title: &str,
    names: &[&str],
    mean: &[&[f64]],
    band: &[(&[f64], &[f64])],
    cutoff: f64,
    times: Option<&Times>,
) -> Result<(), PlotError> {
    let scans = mean.iter().map(|c| c.len()).max().unwrap_or(0).max(2);
    // From the decade below the smallest positive value to the cut-off.
    let smallest = mean
        .iter()
        .copied()
        .chain(band.iter().map(|b| b.0))
        .flat_map(|c| c.iter().copied())
        .filter(|&v| v > 0.0)
        .fold(f64::INFINITY, f64::min);
    let lo = if smallest.is_finite() {
        10f64.powf(smallest.log10().floor()).max(cutoff * 1e-4)
    } else {
        cutoff * 1e-2
    };
    let hi = cutoff * 1.2;
    let clamp = move |v: f64| v.clamp(lo, hi);
    let root = SVGBackend::new(path, (900, 480)).into_drawing_area();
    root.fill(&WHITE)?;
    let (plot, legend) = root.split_horizontally(900 - LEGEND_WIDTH);
    let (xs, x_desc) = x_range(times, scans);
    let mut chart = per_scan_chart(&plot, title).build_cartesian_2d(xs, (lo..hi).log_scale())?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc("OSPA (m, log scale)")
        .x_labels(x_labels(scans))
        .x_label_formatter(&integer_label)
        .y_labels(12)
        .y_label_formatter(&|v| format!("{v}"))
        .draw()?;
    for (i, (q10, q90)) in band.iter().enumerate() {
        if q10.is_empty() {
            continue;
        }
        let points: Vec<(f64, f64)> = q10
            .iter()
            .enumerate()
            .map(|(k, &v)| (Times::x(times, i, k), clamp(v)))
            .chain(
                q90.iter()
                    .enumerate()
                    .rev()
                    .map(|(k, &v)| (Times::x(times, i, k), clamp(v))),
            )
            .collect();
        // Outlined as well as filled: two methods' bands mixed into one
        // colour where they overlap, and the outlines keep them apart.
        chart.draw_series(std::iter::once(Polygon::new(
            points.clone(),
            method_color(names[i]).mix(0.12).filled(),
        )))?;
        chart.draw_series(std::iter::once(PathElement::new(
            points,
            method_color(names[i]).mix(0.5).stroke_width(1),
        )))?;
    }
    for (i, col) in mean.iter().enumerate() {
        let points: Vec<(f64, f64)> = col
            .iter()
            .enumerate()
            .map(|(k, &v)| (Times::x(times, i, k), clamp(v)))
            .collect();
        draw_curve(&mut chart, &points, (i, mean.len()), names[i])?;
    }
    let mut entries = method_entries(names, mean);
    if band.iter().any(|b| !b.0.is_empty()) {
        entries.push(Entry {
            name: "band: 10-90 % of runs".into(),
            color: RGBColor(200, 200, 200),
            dashed: false,
            marker: None,
        });
    }
    draw_legend(&legend, &entries)?;
    root.present()?;
    Ok(())
}

/// How many scan ticks to ask for: with at most this many, the axis steps
/// by a whole number of scans.
fn x_labels(scans: usize) -> usize {
    integer_ticks((scans - 1) as f64).len()
}

/// A tick label for a count: the integer, or nothing between integers.
fn integer_label(v: &f64) -> String {
    if (v - v.round()).abs() < 1e-9 {
        format!("{v:.0}")
    } else {
        String::new()
    }
}

/// The mean estimated cardinality per scan, one curve per method, and the
/// true cardinality dashed on top; integer ticks on both axes.
pub fn cardinality_plot(
    path: &Path,
    title: &str,
    names: &[&str],
    columns: &[&[f64]],
    truth: Option<&[f64]>,
    times: Option<&Times>,
) -> Result<(), PlotError> {
    let scans = columns.iter().map(|c| c.len()).max().unwrap_or(0).max(2);
    let y_max = columns
        .iter()
        .flat_map(|c| c.iter())
        .chain(truth.into_iter().flatten())
        .fold(1.0f64, |a, &b| a.max(b));
    let y_ticks = integer_ticks(y_max * 1.1);
    let y_top = *y_ticks.last().expect("at least 0 and 1");
    let root = SVGBackend::new(path, (900, 480)).into_drawing_area();
    root.fill(&WHITE)?;
    let (plot, legend) = root.split_horizontally(900 - LEGEND_WIDTH);
    let (xs, x_desc) = x_range(times, scans);
    let mut chart = per_scan_chart(&plot, title).build_cartesian_2d(xs, 0f64..y_top)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc("targets (mean over runs)")
        .x_labels(x_labels(scans))
        .x_label_formatter(&integer_label)
        .y_labels(y_ticks.len())
        .y_label_formatter(&integer_label)
        .draw()?;
    for (i, col) in columns.iter().enumerate() {
        let points: Vec<(f64, f64)> = col
            .iter()
            .enumerate()
            .map(|(k, &v)| (Times::x(times, i, k), v))
            .collect();
        draw_curve(&mut chart, &points, (i, columns.len()), names[i])?;
    }
    let mut entries = method_entries(names, columns);
    if let Some(t) = truth {
        chart.draw_series(DashedLineSeries::new(
            t.iter().enumerate().map(|(k, &v)| (Times::truth_x(times, k), v)),
            6,
            4,
            BLACK.stroke_width(2),
        ))?;
        entries.push(Entry {
            name: "truth".into(),
            color: BLACK,
            dashed: true,
            marker: None,
        });
    }
    draw_legend(&legend, &entries)?;
    root.present()?;
    Ok(())
}

/// One panel of the track plot: its title and its estimates per scan.
type Layer<'a> = (String, &'a [Vec<Estimate>]);

/// Run 0 in the plane (the paper's Fig. 4 a–c): one panel per sensor's
/// local estimates and per method's estimates, tracks coloured by label
/// (consensus labels for the fusion methods, PHD estimates in grey), over
/// the truth when it is known, with the sensors' positions.
pub fn track_plot(path: &Path, eval: &Evaluation, sensors: &[SensorMark], thinned: bool) -> Result<(), PlotError> {
    let data = &eval.first_data;
    let layers: Vec<Layer> = eval
        .first_output
        .sensors
        .iter()
        .map(|(id, est)| (format!("sensor {id} (local LMB)"), est.as_slice()))
        .chain(eval.first_output.methods.iter().map(|(m, est)| {
            // Found from outside: the `local` panel was an exact copy of
            // sensor 1's, unnamed as such.
            let copies = eval.first_output.sensors.iter().find(|(_, s)| *s == est);
            let name = match copies {
                Some((id, _)) => format!("{} (the same as sensor {id})", m.name()),
                None => m.name().to_string(),
            };
            (name, est.as_slice())
        }))
        .collect();
    let (x0, x1, y0, y1) = frame(data, &layers, sensors);
    let mut truth_lines: BTreeMap<u32, Vec<(f64, f64)>> = BTreeMap::new();
    if let Some(t) = &data.truth {
        for p in t.scans.iter().flatten() {
            truth_lines.entry(p.id).or_default().push((p.state[0], p.state[1]));
        }
    }
    let colors = label_colors(layers.iter().map(|(_, e)| *e));
    let title = format!(
        "Run 0: tracks coloured by label (dots, {}){}{}",
        if thinned {
            "a part of the scans, the methods only: see report.html"
        } else {
            "one per scan"
        },
        if data.truth.is_some() {
            " over the truth (grey lines)"
        } else {
            "; no truth in the data"
        },
        if sensors.is_empty() {
            ""
        } else {
            if sensors.iter().any(|s| s.2.is_some()) {
                "; sensors as triangles, fields of view outlined"
            } else {
                "; sensors as triangles"
            }
        }
    );
    let cols = layers.len().clamp(1, 3);
    let rows = layers.len().div_ceil(cols).max(1);
    let root = SVGBackend::new(path, (440 * cols as u32, 440 * rows as u32 + 36)).into_drawing_area();
    root.fill(&WHITE)?;
    let root = root.titled(&title, (FONT, 16))?;
    let plane = Plane {
        xs: x0..x1,
        ys: y0..y1,
        truth_lines: &truth_lines,
        colors: &colors,
        sensors,
    };
    for (panel, (name, est)) in root.split_evenly((rows, cols)).iter().zip(&layers) {
        track_panel(panel, name, est, &plane)?;
    }
    root.present()?;
    Ok(())
}

/// A sensor on the track plot: its id, position and field of view.
pub type SensorMark = (u32, [f64; 2], Option<FieldOfView>);

/// The outline of a field of view: the arc at its range from one edge to
/// the other, closed through the inner arc (or the sensor).
fn sector_outline(origin: [f64; 2], f: &FieldOfView) -> Vec<(f64, f64)> {
    let steps = 48;
    let at = |range: f64, k: usize| {
        let a = f.orientation - f.half_angle + 2.0 * f.half_angle * k as f64 / steps as f64;
        (origin[0] + range * a.cos(), origin[1] + range * a.sin())
    };
    let mut out: Vec<(f64, f64)> = (0..=steps).map(|k| at(f.max_range, k)).collect();
    if f.min_range > 0.0 {
        out.extend((0..=steps).rev().map(|k| at(f.min_range, k)));
    } else if f.half_angle < std::f64::consts::PI {
        out.push((origin[0], origin[1]));
    }
    out.push(out[0]);
    out
}

/// The plane the panels show: every truth point, estimate and sensor, with
/// a margin (a default square when there is none).
fn frame(data: &RunData, layers: &[Layer], sensors: &[SensorMark]) -> (f64, f64, f64, f64) {
    let points = data
        .truth
        .iter()
        .flat_map(|t| t.scans.iter().flatten().map(|p| (p.state[0], p.state[1])))
        .chain(
            layers
                .iter()
                .flat_map(|(_, e)| e.iter().flatten().map(|e| (e.state[0], e.state[1]))),
        )
        .chain(sensors.iter().map(|(_, p, _)| (p[0], p[1])));
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for (x, y) in points {
        (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
    }
    if !x0.is_finite() {
        (x0, x1, y0, y1) = (-1000.0, 1000.0, -1000.0, 1000.0);
    }
    let pad = 0.05 * (x1 - x0).max(y1 - y0).max(100.0);
    (x0 - pad, x1 + pad, y0 - pad, y1 + pad)
}

/// What every panel of the track plot shares: the plane's extent, the
/// truth's paths, the labels' colours and the sensors.
struct Plane<'a> {
    xs: std::ops::Range<f64>,
    ys: std::ops::Range<f64>,
    truth_lines: &'a BTreeMap<u32, Vec<(f64, f64)>>,
    colors: &'a BTreeMap<Label, RGBColor>,
    sensors: &'a [SensorMark],
}

/// One panel of the track plot: the truth in grey, each label's estimates
/// in its colour, unlabeled ones in dark grey, the sensors, or a note when
/// the layer has no estimates.
fn track_panel(
    panel: &DrawingArea<SVGBackend, plotters::coord::Shift>,
    name: &str,
    est: &[Vec<Estimate>],
    plane: &Plane,
) -> Result<(), PlotError> {
    let Plane {
        xs,
        ys,
        truth_lines,
        colors,
        sensors,
    } = plane;
    let mut chart = ChartBuilder::on(panel)
        .caption(name, (FONT, 16))
        .margin(8)
        .x_label_area_size(30)
        .y_label_area_size(48)
        .build_cartesian_2d(xs.clone(), ys.clone())?;
    chart
        .configure_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .x_labels(5)
        .y_labels(7)
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{v:.0}"))
        .light_line_style(WHITE)
        .draw()?;
    let grey = RGBColor(170, 170, 170);
    for line in truth_lines.values() {
        chart.draw_series(LineSeries::new(line.iter().copied(), grey.stroke_width(1)))?;
    }
    // Each label's estimates joined in scan order, then its dots.
    let mut by_label: BTreeMap<Label, Vec<(f64, f64)>> = BTreeMap::new();
    for e in est.iter().flatten() {
        if let Some(l) = e.label {
            by_label.entry(l).or_default().push((e.state[0], e.state[1]));
        }
    }
    for (label, track) in &by_label {
        let color = colors[label];
        chart.draw_series(LineSeries::new(track.iter().copied(), color.mix(0.6).stroke_width(1)))?;
        chart.draw_series(track.iter().map(|&p| Circle::new(p, 2, color.filled())))?;
    }
    let unlabeled = est.iter().flatten().filter(|e| e.label.is_none());
    chart.draw_series(unlabeled.map(|e| Circle::new((e.state[0], e.state[1]), 2, RGBColor(90, 90, 90).filled())))?;
    for (_, p, fov) in sensors.iter() {
        if let Some(f) = fov {
            chart.draw_series(std::iter::once(PathElement::new(
                sector_outline(*p, f),
                grey.stroke_width(1),
            )))?;
        }
    }
    for (id, p, _) in sensors.iter() {
        chart.draw_series(std::iter::once(TriangleMarker::new((p[0], p[1]), 7, BLACK.filled())))?;
        chart.draw_series(std::iter::once(
            EmptyElement::at((p[0], p[1])) + Text::new(format!("S{id}"), (9, -6), (FONT, 13).into_font()),
        ))?;
    }
    if est.iter().all(Vec::is_empty) {
        let (w, h) = panel.dim_in_pixel();
        panel.draw(&Text::new(
            "no estimates",
            (w as i32 / 2 - 40, h as i32 / 2),
            (FONT, 18).into_font().color(&RED),
        ))?;
    }
    Ok(())
}
