//! A fusion node's inputs, what each sent for a scan, and the consensus
//! of a scan: the plain data its fold, sinks and ports pass around.

use labelfuse::fusion::Coverage;
use labelfuse::types::{FusedTrack, Source, Track};

use crate::network::Network;
use crate::node::NodeError;
use crate::wire::SenderKind;

/// One input of a fusion node, as the fusion sees it.
#[derive(Clone, Debug, PartialEq)]
pub struct FusionInput {
    /// `sensor/<id>` or `fusion/<id>`, as listed in the contributors.
    pub name: String,
    pub source: Source,
    /// Fusion weight among all inputs (renormalised over those that arrive).
    pub weight: f64,
    /// The sender id and kind its messages must carry.
    pub sender: String,
    pub kind: SenderKind,
    /// Where the input could see (its sensor's field of view): it is left
    /// out of the fusion of the tracks it does not cover.
    pub coverage: Coverage,
}

/// What one input sent for one scan.
#[derive(Clone, Debug, PartialEq)]
pub struct Arrival {
    pub tracks: Vec<Track>,
    /// The sender's wall-clock send time (ns since the Unix epoch).
    pub sent_ns: u64,
    /// The scan's time as its sender gave it (s).
    pub scan_time: f64,
}

/// The consensus of one scan.
#[derive(Clone, Debug, PartialEq)]
pub struct Consensus {
    pub scan: u32,
    pub tracks: Vec<FusedTrack>,
    /// Names of the inputs that contributed.
    pub contributors: Vec<String>,
    /// Whether every input contributed.
    pub complete: bool,
    /// The latest send time of the contributions.
    pub last_sent_ns: u64,
    /// At a fusion instant, each contributor's age t − τ (s), in the
    /// order of `contributors`; empty for a scan.
    pub ages: Vec<f64>,
    /// The scan's time (s): that of its first input in input order (a
    /// recording's time when the sensors were fed one), None when no
    /// input arrived.
    pub time: Option<f64>,
}

impl Consensus {
    /// The scan's time: its inputs', or k·Δ when none arrived.
    pub fn time_or(&self, period: f64) -> f64 {
        self.time.unwrap_or(self.scan as f64 * period)
    }
}

/// The inputs of fusion node `id` in fusion order (sensors, then fusion
/// nodes), with their weights.
pub fn fusion_inputs(net: &Network, id: &str) -> Result<Vec<FusionInput>, NodeError> {
    let me = net.fusion_node(id).ok_or_else(|| NodeError::Unknown {
        kind: "fusion node",
        id: id.to_string(),
        file: net.file.clone(),
    })?;
    let weights = net.input_weights(id);
    let sensors = me.sensors.iter().map(|&s| FusionInput {
        name: format!("sensor/{s}"),
        source: Source::Sensor(s),
        weight: 0.0,
        sender: s.to_string(),
        kind: SenderKind::Sensor,
        coverage: net.scenario.coverage(Source::Sensor(s)),
    });
    let fusion = me.fusion_inputs.iter().map(|g| FusionInput {
        name: format!("fusion/{g}"),
        source: net.fusion_source(g).expect("checked when the network was loaded"),
        weight: 0.0,
        sender: g.clone(),
        kind: SenderKind::Fusion,
        coverage: Coverage::Everywhere,
    });
    Ok(sensors
        .chain(fusion)
        .zip(weights)
        .map(|(input, weight)| FusionInput { weight, ..input })
        .collect())
}
