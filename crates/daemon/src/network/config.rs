//! A network file as written: the nodes, who listens to whom, the pacing,
//! deadlines, message bounds and hosts. Plain data with its defaults; the
//! checks are in `network/check.rs`.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use labelfuse::fusion::WeightRule;

/// What `launch` does when a node exits with an error.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RestartPolicy {
    #[default]
    Never,
    OnFailure,
}

/// Where a sensor node gets its measurements.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MeasurementSource {
    /// Simulated from the sensor's own seeded stream, or read from the
    /// recording named by `measurements`.
    #[default]
    Scenario,
    /// Taken scan by scan from whatever process publishes on the sensor's
    /// measurement service (a driver, or `labelfuse replay`).
    Service,
}

/// A sensor process.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorNodeConfig {
    /// Sensor id, as in the scenario's `[[sensors]]`.
    pub id: u32,
    /// Replay this recording (CSV of `labelfuse export`, relative to the
    /// network file) instead of simulating.
    #[serde(default)]
    pub measurements: Option<PathBuf>,
    /// `scenario` (simulate, or read `measurements`) or `service` (take
    /// them from `labelfuse/<net>/sensor/<id>/measurements`).
    #[serde(default)]
    pub source: MeasurementSource,
    /// The `[[hosts]]` entry this node runs on (a network with hosts only).
    #[serde(default)]
    pub host: Option<String>,
}

/// A fusion process.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FusionNodeConfig {
    /// Node name (letters, digits, `-`, `_`).
    pub id: String,
    /// Sensors whose posteriors it fuses, in fusion order.
    #[serde(default)]
    pub sensors: Vec<u32>,
    /// Other fusion nodes whose consensus it also fuses (a chain or mesh).
    #[serde(default)]
    pub fusion_inputs: Vec<String>,
    /// `equal` or `metropolis` (from the network graph).
    #[serde(default)]
    pub weights: WeightRule,
    /// The `[[hosts]]` entry this node runs on (a network with hosts only).
    #[serde(default)]
    pub host: Option<String>,
}

/// A network file, as written.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetworkConfig {
    /// Network name, part of every service name.
    pub name: String,
    /// Scenario file, relative to the network file.
    pub scenario: PathBuf,
    /// Monte Carlo run whose data the sensors generate.
    #[serde(default)]
    pub run: u64,
    /// Scans to run (default: the scenario's).
    #[serde(default)]
    pub scans: Option<u32>,
    /// Real-time scan period (ms); 0 = as fast as the slowest node.
    #[serde(default)]
    pub scan_period_ms: u64,
    /// How long a fusion node waits for the rest of scan k after its first
    /// message of scan k, or after fusing scan k − 1 if that is later (ms).
    #[serde(default = "default_deadline")]
    pub deadline_ms: u64,
    /// Largest accepted payload (bytes).
    #[serde(default = "default_max_message")]
    pub max_message_bytes: u64,
    /// A fusion node keeps scans up to this many ahead of the next one it
    /// fuses, and refuses any further ahead (the bound of its store: at most
    /// this many messages per input).
    #[serde(default = "default_scan_window")]
    pub scan_window: u32,
    /// A 32-byte key file (relative to the network file, mode 0600): every
    /// message then carries a keyed MAC, and forged or replayed ones are
    /// refused. Without it, any process of the same user can publish.
    #[serde(default)]
    pub auth_key_file: Option<PathBuf>,
    /// iceoryx2 domain: the prefix of every shared-memory resource.
    #[serde(default = "default_domain")]
    pub domain: String,
    #[serde(default)]
    pub restart: RestartPolicy,
    /// Wait before restarting a failed node (ms).
    #[serde(default = "default_backoff")]
    pub restart_backoff_ms: u64,
    /// Restarts per node before `launch` gives up on it.
    #[serde(default = "default_max_restarts")]
    pub max_restarts: u32,
    pub sensors: Vec<SensorNodeConfig>,
    #[serde(default)]
    pub fusion: Vec<FusionNodeConfig>,
    /// A centre-less consensus over the sensor nodes (docs/math.md section
    /// 19): each fuses with its graph neighbours for L rounds per scan and
    /// writes its consensus; it takes the place of the scenario's.
    #[serde(default)]
    pub consensus: Option<labelfuse::fusion::network::ConsensusParams>,
    /// The machines of a network split over several (empty: one host).
    #[serde(default)]
    pub hosts: Vec<HostConfig>,
}

fn default_deadline() -> u64 {
    500
}
fn default_max_message() -> u64 {
    1 << 20
}
fn default_scan_window() -> u32 {
    // As many samples as a subscriber's buffer holds: scans further ahead
    // would be lost in the transport anyway.
    crate::transport::SUBSCRIBER_BUFFER as u32
}
fn default_domain() -> String {
    "labelfuse_".into()
}
fn default_backoff() -> u64 {
    200
}
fn default_max_restarts() -> u32 {
    3
}

/// One machine of a split network: the Zenoh endpoints its bridge listens
/// on and connects to.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HostConfig {
    /// Host name (letters, digits, `-`, `_`), as the nodes' `host` names it.
    pub name: String,
    /// Endpoints this host's bridge listens on (`tcp/<address>:<port>`, or
    /// `quic/…` or `tls/…` with certificates in `zenoh_config`).
    #[serde(default)]
    pub listen: Vec<String>,
    /// Endpoints of other hosts' bridges it connects to.
    #[serde(default)]
    pub connect: Vec<String>,
    /// A Zenoh configuration file (JSON5, relative to the network file) for
    /// what the keys here do not set: certificates, authentication,
    /// timeouts. The endpoints and scouting above override its own; the
    /// bridge's own settings (`bridge::DEFAULTS`) apply where it sets
    /// nothing.
    #[serde(default)]
    pub zenoh_config: Option<PathBuf>,
    /// Zenoh's multicast scouting (224.0.0.224:7446). Off: the bridge
    /// talks to the endpoints above and nothing else.
    #[serde(default)]
    pub multicast_scouting: bool,
}

/// A node or network name: 1 to 32 letters, digits, `-` or `_`.
pub fn valid_name(s: &str) -> bool {
    !s.is_empty()
        && s.len() <= crate::wire::NAME_LEN
        && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
}

impl NetworkConfig {
    /// The first sample size of a consensus publisher (a fusion node's, its
    /// lagged one, a bridge's): 256 KiB, or `max_message_bytes` if smaller.
    /// A larger message grows the segment.
    pub fn initial_message_bytes(&self) -> usize {
        (256 * 1024).min(self.max_message_bytes as usize)
    }

    /// Whether sensor `s` follows its fusion nodes' progress (flow control
    /// of an unpaced network): unpaced, and running its own scans (a sensor
    /// fed by a measurement service goes at its producer's pace).
    pub fn follows_progress(&self, s: &SensorNodeConfig) -> bool {
        self.scan_period_ms == 0 && s.source == MeasurementSource::Scenario
    }

    /// The fusion nodes downstream of sensor `id`: those that fuse it, and
    /// those that take any of theirs' consensus, at any depth. An unpaced
    /// sensor follows all of their progress, so that no node of a chain
    /// falls a subscriber buffer behind the one before it.
    pub fn downstream_of_sensor(&self, id: u32) -> Vec<&FusionNodeConfig> {
        let mut found: Vec<&FusionNodeConfig> = self.fusion.iter().filter(|f| f.sensors.contains(&id)).collect();
        let mut next = 0;
        while next < found.len() {
            let up = found[next].id.as_str();
            for f in &self.fusion {
                if f.fusion_inputs.iter().any(|g| g == up) && !found.iter().any(|h| h.id == f.id) {
                    found.push(f);
                }
            }
            next += 1;
        }
        found
    }
}
