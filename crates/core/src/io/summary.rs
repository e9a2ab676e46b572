//! `summary.json`: what an evaluation ran on and what it found, as
//! docs/formats.md documents it. Read by [`super::report`], which writes it,
//! and by `report.html`.

use std::borrow::Cow;

use serde::Serialize;

use crate::eval::{Evaluation, MethodSummary, Scenario};

/// Where an evaluation's data came from.
#[derive(Serialize)]
#[serde(rename_all = "snake_case")]
pub enum DataSource<'a> {
    /// Monte Carlo runs simulated from the scenario with this seed.
    Simulated { seed: u64 },
    /// One recording (the file as given on the command line).
    Recorded { measurements: &'a str },
}

/// The OSPA's parameters, as the figures were computed.
#[derive(Serialize)]
pub struct OspaParams {
    /// p, the order.
    pub p: f64,
    /// c, the cut-off (m).
    pub c: f64,
    /// The OSPA(2) window (scans).
    pub ospa2_window: usize,
}

/// `summary.json`, as docs/formats.md documents it.
#[derive(Serialize)]
pub struct Summary<'a> {
    pub scenario: &'a str,
    /// The labelfuse version and the git revision it was built from.
    pub labelfuse: &'static str,
    pub revision: &'static str,
    pub data: DataSource<'a>,
    /// The seed of simulated data (absent for recorded data).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    pub runs: usize,
    pub scans: usize,
    /// Δ, the scan period (s).
    pub period_s: f64,
    pub wall_s: f64,
    pub ospa: OspaParams,
    pub truth_cardinality: Option<&'a [usize]>,
    /// Per method, in the order the methods ran (that of the CSV columns).
    #[serde(serialize_with = "in_order")]
    pub methods: Vec<(Cow<'static, str>, &'a MethodSummary)>,
    /// `estimate.lag`: scans each lagged estimate waited for (0: none).
    pub lag: usize,
    /// With a lag, the labeled methods' figures from their fixed-lag
    /// estimates (docs/math.md section 14), in the same form.
    #[serde(serialize_with = "in_order", skip_serializing_if = "Vec::is_empty")]
    pub lagged: Vec<(Cow<'static, str>, &'a MethodSummary)>,
    /// What a large run's estimate outputs leave out
    /// ([`OutputPlan`](super::outputs::OutputPlan)); absent when they hold
    /// all of run 0.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub outputs: Option<String>,
    /// With `consensus`: the network's figures over its nodes.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub consensus: Option<ConsensusSummary<'a>>,
}

/// A consensus network's figures: every node is a `consensus:N` method
/// above; these are over the nodes.
#[derive(Clone, Debug, Serialize)]
pub struct ConsensusSummary<'a> {
    pub nodes: usize,
    /// The mean over the nodes of their mean OSPA (m), with the truth.
    pub mean_ospa_over_nodes: Option<f64>,
    /// Round by round (1 to L): the mean OSPA between every two nodes'
    /// estimates, over the scans and runs (m).
    pub disagreement: &'a [f64],
}

impl<'a> ConsensusSummary<'a> {
    pub fn of(eval: &'a Evaluation) -> Option<Self> {
        let nodes: Vec<&MethodSummary> = eval
            .methods
            .iter()
            .filter(|(m, _)| matches!(m, crate::eval::Method::Consensus(_)))
            .map(|(_, s)| s)
            .collect();
        if nodes.is_empty() {
            return None;
        }
        let means: Option<Vec<f64>> = nodes.iter().map(|s| s.mean_ospa).collect();
        Some(Self {
            nodes: nodes.len(),
            mean_ospa_over_nodes: means.map(|m| m.iter().sum::<f64>() / m.len() as f64),
            disagreement: &eval.disagreement,
        })
    }
}

/// A JSON object whose keys keep the given order.
#[allow(clippy::ptr_arg)] // serde's `skip_serializing_if` above takes the Vec
fn in_order<S: serde::Serializer>(methods: &Vec<(Cow<'static, str>, &MethodSummary)>, s: S) -> Result<S::Ok, S::Error> {
    s.collect_map(methods.iter().map(|(k, v)| (k.as_ref(), *v)))
}

impl<'a> Summary<'a> {
    pub fn new(scenario: &'a Scenario, data: DataSource<'a>, wall_s: f64, eval: &'a Evaluation) -> Self {
        let m = &scenario.metrics;
        Self {
            scenario: &scenario.name,
            labelfuse: env!("CARGO_PKG_VERSION"),
            revision: env!("LABELFUSE_GIT_REVISION"),
            seed: match data {
                DataSource::Simulated { seed } => Some(seed),
                DataSource::Recorded { .. } => None,
            },
            data,
            runs: eval.runs,
            scans: eval.scans,
            period_s: scenario.motion.period,
            wall_s,
            ospa: OspaParams {
                p: m.ospa_order,
                c: m.ospa_cutoff,
                ospa2_window: m.ospa2_window,
            },
            truth_cardinality: eval.truth_cardinality.as_deref(),
            methods: eval.methods.iter().map(|(m, s)| (m.name(), s)).collect(),
            lag: eval.lag,
            lagged: eval.lagged.iter().map(|(m, s)| (m.name(), s)).collect(),
            outputs: super::outputs::OutputPlan::of(eval).describe(),
            consensus: ConsensusSummary::of(eval),
        }
    }
}
