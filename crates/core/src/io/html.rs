//! `report.html` (feature `plots`): one self-contained page per `simulate`
//! or `track` run, with the run's parameters, the per-method table with its
//! spreads over the runs, and the figures inlined. No script, stylesheet,
//! font or image is fetched: the page reads offline and can be mailed.

use std::fmt::Write as _;
use std::path::Path;

use crate::eval::Evaluation;

use super::summary::{DataSource, Summary};

/// Escapes text for HTML.
pub fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

const STYLE: &str = "body{font-family:sans-serif;margin:2em auto;max-width:1400px;color:#222}\
table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;padding:4px 10px}\
th{background:#eee}td.n{text-align:right;font-variant-numeric:tabular-nums}\
figure{margin:1.5em 0}figcaption{color:#555;margin-top:.3em}svg{max-width:100%;height:auto}";

fn num(v: Option<f64>) -> String {
    v.map_or("–".to_string(), |v| format!("{v:.3}"))
}

/// The page, with the SVG figures already written in `dir`.
pub fn report_page(dir: &Path, summary: &Summary, eval: &Evaluation) -> std::io::Result<String> {
    let mut page = String::new();
    let title = format!("labelfuse: {}", summary.scenario);
    let _ = write!(
        page,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{}</title><style>{STYLE}</style></head><body>\n<h1>{}</h1>\n",
        escape(&title),
        escape(&title)
    );
    run_table(&mut page, summary, eval);
    methods_table(&mut page, summary);
    if let Some(c) = &summary.consensus {
        let rounds: Vec<String> = c.disagreement.iter().map(|d| format!("{d:.3}")).collect();
        let _ = writeln!(
            page,
            "<p>Consensus over {} nodes (the <em>consensus:N</em> rows): mean OSPA over the nodes {} m; \
             disagreement (the mean OSPA between every two nodes' estimates) by round: {} m.</p>",
            c.nodes,
            num(c.mean_ospa_over_nodes),
            rounds.join(", ")
        );
    }
    figures(&mut page, dir)?;
    page.push_str("</body></html>\n");
    Ok(page)
}

/// What ran: the data, its size, the OSPA's parameters, the build.
fn run_table(page: &mut String, summary: &Summary, eval: &Evaluation) {
    let data = match &summary.data {
        DataSource::Simulated { seed } => format!("simulated, seed {seed}"),
        DataSource::Recorded { measurements } => format!("recorded: {}", escape(measurements)),
    };
    let outputs = match &summary.outputs {
        Some(left_out) => escape(left_out),
        None => "run 0's estimates in full: every method's and every sensor's, at every scan".to_string(),
    };
    let params: [(&str, String); 9] = [
        ("data", data),
        ("runs", summary.runs.to_string()),
        ("scans", format!("{} (Δ = {} s)", summary.scans, summary.period_s)),
        (
            "OSPA",
            format!(
                "p = {}, c = {} m; OSPA(2) window {} scans",
                summary.ospa.p, summary.ospa.c, summary.ospa.ospa2_window
            ),
        ),
        (
            "truth",
            if eval.truth_cardinality.is_some() {
                "known: the figures are scored against it".to_string()
            } else {
                "not in the data: no OSPA".to_string()
            },
        ),
        ("outputs", outputs),
        ("wall time", format!("{:.2} s", summary.wall_s)),
        ("labelfuse", escape(summary.labelfuse)),
        ("revision", escape(summary.revision)),
    ];
    page.push_str("<h2>Run</h2>\n<table>\n");
    for (k, v) in params {
        let _ = writeln!(page, "<tr><th>{k}</th><td>{v}</td></tr>");
    }
}

/// One row per method (and per lagged method): the mean OSPA, its split and
/// spread, the cardinality error and OSPA(2).
fn methods_table(page: &mut String, summary: &Summary) {
    page.push_str(
        "</table>\n<h2>Methods</h2>\n<table>\n<tr><th>method</th><th>mean OSPA (m)</th>\
<th>localisation</th><th>missed</th><th>false</th>\
<th>std over runs</th><th>10 %</th><th>50 %</th><th>90 %</th><th>|card err|</th><th>OSPA(2) (m)</th></tr>\n",
    );
    let lagged = summary
        .lagged
        .iter()
        .map(|(name, s)| (format!("{name}, lag {}", summary.lag), *s));
    for (name, s) in summary.methods.iter().map(|(n, s)| (n.to_string(), *s)).chain(lagged) {
        let spread = s.ospa_spread.as_ref();
        let split = s.ospa_split.as_ref();
        let cells = [
            num(s.mean_ospa),
            num(split.map(|s| s.localisation)),
            num(split.map(|s| s.missed)),
            num(split.map(|s| s.false_tracks)),
            num(spread.map(|s| s.std)),
            num(spread.map(|s| s.q10)),
            num(spread.map(|s| s.q50)),
            num(spread.map(|s| s.q90)),
            num(s.mean_abs_cardinality_error),
            num(s.ospa2),
        ];
        let _ = write!(page, "<tr><td>{}</td>", escape(&name));
        for c in cells {
            let _ = write!(page, "<td class=\"n\">{c}</td>");
        }
        page.push_str("</tr>\n");
    }
    page.push_str(
        "</table>\n<p>Localisation, missed and false split the mean OSPA by cause and sum to it. \
The spread columns are over the runs' mean OSPA (10, 50 and 90 % quantiles). \
Rows <em>lag L</em> report scan k after scan k + L (fixed-lag estimates); the figures are of lag 0.</p>\n",
    );
}

/// The figures written in `dir`, inlined.
fn figures(page: &mut String, dir: &Path) -> std::io::Result<()> {
    let figures = [
        (
            "ospa.svg",
            "OSPA per scan, log scale; the band covers 10 to 90 % of the runs.",
        ),
        (
            "cardinality.svg",
            "Estimated cardinality per scan; the truth is dashed.",
        ),
        (
            "tracks.svg",
            "Run 0 in the plane: each label in its own colour, the same in every panel.",
        ),
    ];
    page.push_str("<h2>Figures</h2>\n");
    for (file, caption) in figures {
        let path = dir.join(file);
        if !path.is_file() {
            continue;
        }
        let svg = std::fs::read_to_string(&path)?;
        // The XML declaration is not allowed inside HTML.
        let svg = svg.trim_start_matches(|c| c != '<').trim_start();
        let svg = match svg.strip_prefix("<?xml") {
            Some(rest) => rest.split_once("?>").map_or(rest, |(_, r)| r).trim_start(),
            None => svg,
        };
        let _ = writeln!(
            page,
            "<figure id=\"{file}\">{svg}<figcaption>{} ({file})</figcaption></figure>",
            escape(caption)
        );
    }
    Ok(())
}
