//! How much of run 0's estimates an evaluation's outputs hold
//! (`estimates.jsonl`, `tracks.csv`, `tracks.svg` and the `report.html`
//! that shows it): all of them for runs of the paper's size; for large
//! ones a part chosen so that the outputs stay proportionate (a
//! 1000-target, 16-sensor run held 420 000 sensor rows, 427 MB), said in
//! the report, in `summary.json` and on the terminal. No I/O here.

use std::borrow::Cow;
use std::collections::BTreeMap;

use serde::Serialize;

use crate::eval::{Evaluation, RunOutput};

/// Rows (one estimate at one scan, of a method or a sensor) of run 0 that
/// the outputs hold at most: about 35 MB over the three files and the
/// report. Past it the sensors' local tracks go first, then the methods'
/// scans are thinned.
pub const MAX_ROWS: usize = 50_000;

/// What of run 0 the outputs hold.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct OutputPlan {
    /// Run 0's rows: every method's and every sensor's estimates over its scans.
    pub rows: usize,
    /// Rows written.
    pub written: usize,
    /// Whether the sensors' local tracks are written.
    pub sensors: bool,
    /// Scans written: 0, `every`, 2·`every`, … (1: every scan).
    pub every: usize,
}

impl OutputPlan {
    /// Everything within [`MAX_ROWS`]; else the methods' alone; else the
    /// methods' at every `every`-th scan, the least `every` that fits.
    pub fn of(eval: &Evaluation) -> Self {
        let count = |scans: &[Vec<_>]| scans.iter().map(Vec::len).sum::<usize>();
        let out = &eval.first_output;
        let methods: usize = out.methods.values().map(|s| count(s)).sum();
        let sensors: usize = out.sensors.values().map(|s| count(s)).sum();
        let rows = methods + sensors;
        if rows <= MAX_ROWS {
            return Self {
                rows,
                written: rows,
                sensors: true,
                every: 1,
            };
        }
        let mut every = methods.div_ceil(MAX_ROWS).max(1);
        let written = |every: usize| -> usize {
            out.methods
                .values()
                .flat_map(|s| s.iter().step_by(every))
                .map(Vec::len)
                .sum()
        };
        // Rows need not spread evenly over scans: widen until it fits.
        while written(every) > MAX_ROWS {
            every += 1;
        }
        Self {
            rows,
            written: written(every),
            sensors: false,
            every,
        }
    }

    pub fn is_full(&self) -> bool {
        self.sensors && self.every == 1
    }

    /// Whether scan `k` is written.
    pub fn keeps(&self, k: usize) -> bool {
        k.is_multiple_of(self.every)
    }

    /// What was left out, in a sentence; none when nothing was.
    pub fn describe(&self) -> Option<String> {
        if self.is_full() {
            return None;
        }
        let scans = match self.every {
            1 => "at every scan".to_string(),
            2 => "at every second scan (0, 2, 4, …)".to_string(),
            n => format!("at every {} scan (0, {n}, {}, …)", ordinal(n), 2 * n),
        };
        Some(format!(
            "Run 0 has {} estimate rows, more than the {MAX_ROWS} the outputs hold: estimates.jsonl, tracks.csv \
             and tracks.svg hold the methods' estimates {scans}, {} rows, and not the sensors' local tracks.",
            self.rows, self.written
        ))
    }

    /// `eval` as the outputs show it: without the sensors' tracks when they
    /// are left out, and a scan not written empty. Only what is kept is
    /// copied (a large run's sensors' tracks are hundreds of MB).
    pub fn thin<'a>(&self, eval: &'a Evaluation) -> Cow<'a, Evaluation> {
        if self.is_full() {
            return Cow::Borrowed(eval);
        }
        let out = &eval.first_output;
        let methods = out
            .methods
            .iter()
            .map(|(&m, scans)| {
                let kept = scans
                    .iter()
                    .enumerate()
                    .map(|(k, s)| if self.keeps(k) { s.clone() } else { Vec::new() })
                    .collect();
                (m, kept)
            })
            .collect();
        Cow::Owned(Evaluation {
            first_output: RunOutput {
                methods,
                sensors: if self.sensors {
                    out.sensors.clone()
                } else {
                    BTreeMap::new()
                },
                lagged: out.lagged.clone(),
                times: out.times.clone(),
                left_out: out.left_out,
                disagreement: out.disagreement.clone(),
            },
            first_data: eval.first_data.clone(),
            methods: eval.methods.clone(),
            lagged: eval.lagged.clone(),
            truth_cardinality: eval.truth_cardinality.clone(),
            disagreement: eval.disagreement.clone(),
            ..*eval
        })
    }
}

/// `3rd`, `11th`, `22nd`.
fn ordinal(n: usize) -> String {
    let suffix = match (n % 10, n % 100) {
        (_, 11..=13) => "th",
        (1, _) => "st",
        (2, _) => "nd",
        (3, _) => "rd",
        _ => "th",
    };
    format!("{n}{suffix}")
}
