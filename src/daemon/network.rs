//! Network files: which sensor and fusion processes run, who listens to
//! whom, the pacing, deadlines and message bounds.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::eval::Scenario;
use crate::fusion::WeightRule;
use crate::io::config::{
    Checker, ConfigError, Problem, load_scenario, located, looks_like_scenario, parse_toml_lenient, read_file,
    with_value_problems, wrong_kind,
};
use crate::types::Source;

use super::wire::AuthKey;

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
    pub fusion: Vec<FusionNodeConfig>,
    /// The machines of a network split over several (empty: one host).
    #[serde(default)]
    pub hosts: Vec<super::hosts::HostConfig>,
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
    super::transport::SUBSCRIBER_BUFFER as u32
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

/// A validated network with its scenario (and key) loaded.
#[derive(Clone, Debug)]
pub struct Network {
    pub config: NetworkConfig,
    pub file: PathBuf,
    pub scenario: Scenario,
    /// The key of `auth_key_file`, when the network has one.
    pub auth_key: Option<AuthKey>,
}

/// Reads a network key: exactly 32 bytes, readable by its owner alone.
fn read_key(path: &Path) -> Result<AuthKey, String> {
    use std::os::unix::fs::PermissionsExt;
    let shown = path.display();
    let meta = std::fs::metadata(path).map_err(|e| format!("{shown}: {e}"))?;
    let mode = meta.permissions().mode() & 0o777;
    if mode & 0o077 != 0 {
        return Err(format!("{shown}: mode {mode:o} lets others read the key; expected 600"));
    }
    let bytes = std::fs::read(path).map_err(|e| format!("{shown}: {e}"))?;
    bytes
        .try_into()
        .map_err(|b: Vec<u8>| format!("{shown}: expected a 32-byte key, found {} bytes", b.len()))
}

/// Displays an error with its causes, `a: b: c`.
struct ErrorChain<'a>(&'a dyn std::error::Error);

impl std::fmt::Display for ErrorChain<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.0)?;
        let mut cause = self.0.source();
        while let Some(c) = cause {
            write!(f, ": {c}")?;
            cause = c.source();
        }
        Ok(())
    }
}

pub(crate) fn valid_name(s: &str) -> bool {
    !s.is_empty()
        && s.len() <= super::wire::NAME_LEN
        && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
}

impl NetworkConfig {
    /// The first sample size of a consensus publisher (a fusion node's, its
    /// lagged one, a bridge's): 256 KiB, or `max_message_bytes` if smaller.
    /// A larger message grows the segment.
    pub fn initial_message_bytes(&self) -> usize {
        (256 * 1024).min(self.max_message_bytes as usize)
    }

    /// Every problem of the values, given the scenario's sensor ids.
    pub fn check(&self, scenario_sensors: &[u32]) -> Vec<Problem> {
        let mut c = Checker::default();
        if !valid_name(&self.name) {
            c.fail(
                "name",
                format!("expected 1-32 letters, digits, '-' or '_', found {:?}", self.name),
            );
        }
        if !(self.domain.len() <= 32
            && self
                .domain
                .chars()
                .all(|ch| ch.is_ascii_alphanumeric() || ch == '-' || ch == '_')
            && !self.domain.is_empty())
        {
            c.fail(
                "domain",
                format!("expected 1-32 letters, digits, '-' or '_', found {:?}", self.domain),
            );
        }
        if let Some(s) = self.scans {
            c.count("scans", s as usize, 1, crate::io::config::ceilings::SCANS);
        }
        c.at_least("deadline_ms", self.deadline_ms as usize, 1);
        c.at_least("max_message_bytes", self.max_message_bytes as usize, 1024);
        c.at_least("scan_window", self.scan_window as usize, 1);
        if self.sensors.is_empty() {
            c.fail("sensors", "expected at least one [[sensors]] entry");
        }
        for (i, s) in self.sensors.iter().enumerate() {
            if !scenario_sensors.contains(&s.id) {
                c.fail(
                    format!("sensors[{i}].id"),
                    format!(
                        "sensor {} is not in the scenario's [[sensors]] (has {scenario_sensors:?})",
                        s.id
                    ),
                );
            }
            if self.sensors[..i].iter().any(|o| o.id == s.id) {
                c.fail(format!("sensors[{i}].id"), format!("duplicate sensor {}", s.id));
            }
            if s.source == MeasurementSource::Service && s.measurements.is_some() {
                c.fail(
                    format!("sensors[{i}].measurements"),
                    "a sensor with source = \"service\" takes its measurements from its service: remove `measurements`, or the source",
                );
            }
        }
        self.check_fusion(&mut c);
        super::hosts::check(self, &mut c);
        c.problems
    }

    /// The `[[fusion]]` nodes: names, connections, and no cycle.
    fn check_fusion(&self, c: &mut Checker) {
        if self.fusion.is_empty() {
            c.fail("fusion", "expected at least one [[fusion]] node");
        }
        for (i, f) in self.fusion.iter().enumerate() {
            let p = format!("fusion[{i}]");
            if !valid_name(&f.id) {
                c.fail(
                    format!("{p}.id"),
                    format!("expected 1-32 letters, digits, '-' or '_', found {:?}", f.id),
                );
            }
            if self.fusion[..i].iter().any(|o| o.id == f.id) {
                c.fail(format!("{p}.id"), format!("duplicate fusion node {:?}", f.id));
            }
            if f.sensors.is_empty() && f.fusion_inputs.is_empty() {
                c.fail(
                    p.clone(),
                    format!(
                        "fusion node {:?} is not connected: it lists no sensors and no fusion_inputs",
                        f.id
                    ),
                );
            }
            for (j, s) in f.sensors.iter().enumerate() {
                if !self.sensors.iter().any(|n| n.id == *s) {
                    c.fail(
                        format!("{p}.sensors[{j}]"),
                        format!("unknown sensor {s} (not in [[sensors]])"),
                    );
                }
            }
            for (j, g) in f.fusion_inputs.iter().enumerate() {
                if g == &f.id {
                    c.fail(
                        format!("{p}.fusion_inputs[{j}]"),
                        "a fusion node cannot take its own consensus",
                    );
                } else if !self.fusion.iter().any(|n| &n.id == g) {
                    c.fail(format!("{p}.fusion_inputs[{j}]"), format!("unknown fusion node {g:?}"));
                }
            }
        }
        if self.fusion_cycle() {
            c.fail(
                "fusion",
                "fusion_inputs form a cycle: each node would wait for the other",
            );
        }
    }

    fn fusion_cycle(&self) -> bool {
        // Depth-first search over fusion_inputs edges.
        fn visit(cfg: &NetworkConfig, i: usize, state: &mut [u8]) -> bool {
            state[i] = 1;
            for g in &cfg.fusion[i].fusion_inputs {
                if let Some(j) = cfg.fusion.iter().position(|n| &n.id == g)
                    && (state[j] == 1 || (state[j] == 0 && visit(cfg, j, state)))
                {
                    return true;
                }
            }
            state[i] = 2;
            false
        }
        let mut state = vec![0u8; self.fusion.len()];
        (0..self.fusion.len()).any(|i| state[i] == 0 && visit(self, i, &mut state))
    }
}

impl Network {
    /// Reads and validates a network file and the scenario it names.
    pub fn load(file: &Path) -> Result<Self, ConfigError> {
        Self::from_toml(&read_file(file)?, file)
    }

    pub fn from_toml(text: &str, file: &Path) -> Result<Self, ConfigError> {
        if looks_like_scenario(text) {
            return Err(wrong_kind(
                file,
                "this is a scenario file (it lists [[sensors]] and names no scenario), not a network: \
                 give it to `simulate`, `track`, `export` or `check`, or give `launch` and `listen` \
                 a network file (config/networks/) that names it",
            ));
        }
        let config: NetworkConfig = match parse_toml_lenient::<NetworkConfig>(text, file)? {
            (Some(config), problems) if problems.is_empty() => config,
            (config, problems) => {
                // The values can be checked against the sensors of the
                // scenario when it loads.
                let values = config.and_then(|c| {
                    let path = file.parent().unwrap_or(Path::new(".")).join(&c.scenario);
                    let ids: Vec<u32> = load_scenario(&path).ok()?.sensors.iter().map(|s| s.id).collect();
                    Some(c.check(&ids))
                });
                return Err(ConfigError::Invalid {
                    file: file.to_path_buf(),
                    problems: located(text, with_value_problems(problems, values)),
                });
            }
        };
        let scenario_path = file.parent().unwrap_or(Path::new(".")).join(&config.scenario);
        let scenario = load_scenario(&scenario_path)?;
        let ids: Vec<u32> = scenario.sensors.iter().map(|s| s.id).collect();
        let mut problems = config.check(&ids);
        let mut net = Self {
            config,
            file: file.to_path_buf(),
            scenario,
            auth_key: None,
        };
        if problems.is_empty() {
            problems.extend(net.check_recordings());
        }
        if let Some(key_file) = &net.config.auth_key_file {
            match read_key(&net.file.parent().unwrap_or(Path::new(".")).join(key_file)) {
                Ok(key) => net.auth_key = Some(key),
                Err(message) => problems.push(Problem {
                    path: "auth_key_file".into(),
                    message,
                }),
            }
        }
        if !problems.is_empty() {
            return Err(ConfigError::Invalid {
                file: file.to_path_buf(),
                problems: located(text, problems),
            });
        }
        Ok(net)
    }

    /// Every recording a sensor replays exists, parses, has rows for that
    /// sensor and covers the network's scans (a sensor that ran out of data
    /// would leave its fusion nodes waiting).
    fn check_recordings(&self) -> Vec<Problem> {
        let mut c = Checker::default();
        for (i, s) in self.config.sensors.iter().enumerate() {
            let Some(path) = self.recording(s.id) else {
                continue;
            };
            let key = format!("sensors[{i}].measurements");
            let data = std::fs::File::open(&path)
                .map_err(|e| format!("{}: cannot open: {e}", path.display()))
                .and_then(|f| {
                    crate::io::recording::read_run(std::io::BufReader::new(f), &path)
                        .map_err(|e| ErrorChain(&e).to_string())
                });
            match data {
                Err(message) => c.fail(key, message),
                Ok(d) if d.reports(s.id).is_none() => {
                    c.fail(key, format!("{}: no rows for sensor {}", path.display(), s.id));
                }
                Ok(d) if d.scans < self.scans() as usize => c.fail(
                    key,
                    format!(
                        "{}: {} scans, fewer than the network's {}",
                        path.display(),
                        d.scans,
                        self.scans()
                    ),
                ),
                Ok(_) => {}
            }
        }
        c.problems
    }

    /// The scans a node or launch runs: `requested` if given (it may not
    /// exceed the network's, for no sensor has data past them), else the
    /// network's.
    pub fn scans_to_run(&self, requested: Option<u32>) -> Result<u32, ConfigError> {
        match requested {
            Some(n) if n == 0 || n > self.scans() => Err(ConfigError::Invalid {
                file: self.file.clone(),
                problems: vec![Problem {
                    path: "--scans".into(),
                    message: format!("expected 1 to {} (the network's scans), found {n}", self.scans()),
                }],
            }),
            Some(n) => Ok(n),
            None => Ok(self.scans()),
        }
    }

    pub fn scans(&self) -> u32 {
        self.config.scans.unwrap_or(self.scenario.scans)
    }

    pub fn sensor_node(&self, id: u32) -> Option<&SensorNodeConfig> {
        self.config.sensors.iter().find(|s| s.id == id)
    }

    /// The fusion nodes that run on `host` (all of them when None).
    pub fn fusion_on<'a>(&'a self, host: Option<&'a str>) -> impl Iterator<Item = &'a FusionNodeConfig> + 'a {
        self.config
            .fusion
            .iter()
            .filter(move |f| super::hosts::runs_on(f.host.as_deref(), host))
    }

    /// Checks the `--host` of a command: it names one of the network's
    /// hosts, and is given when the network is split over hosts.
    pub fn check_host(&self, host: Option<&str>) -> Result<(), String> {
        let names: Vec<&str> = self.config.hosts.iter().map(|x| x.name.as_str()).collect();
        let file = self.file.display();
        match host {
            Some(h) if !names.contains(&h) => Err(format!(
                "{file}: no host {h:?} (its hosts: {})",
                if names.is_empty() {
                    "none: it runs on one host".into()
                } else {
                    names.join(", ")
                }
            )),
            None if !names.is_empty() => Err(format!(
                "{file}: the network is split over hosts ({}): give --host NAME, the host this runs on",
                names.join(", ")
            )),
            _ => Ok(()),
        }
    }

    pub fn fusion_node(&self, id: &str) -> Option<&FusionNodeConfig> {
        self.config.fusion.iter().find(|f| f.id == id)
    }

    /// Fusion node `id` as a source of other fusion nodes: its index in
    /// `[[fusion]]`.
    pub fn fusion_source(&self, id: &str) -> Option<Source> {
        self.config
            .fusion
            .iter()
            .position(|f| f.id == id)
            .map(|i| Source::Fusion(i as u32))
    }

    /// Subscribers sensor `id` waits for: the fusion nodes of its host that
    /// fuse it, and its host's bridge if any on another host do.
    pub fn listeners_of_sensor(&self, id: u32) -> usize {
        let host = self.sensor_node(id).and_then(|s| s.host.as_deref());
        let listeners = self.config.fusion.iter().filter(|f| f.sensors.contains(&id));
        super::hosts::local_subscribers(host, listeners)
    }

    /// Subscribers fusion node `id` waits for: the fusion nodes of its host
    /// that fuse its consensus, and its host's bridge if any on another
    /// host do.
    pub fn listeners_of_fusion(&self, id: &str) -> usize {
        let host = self.fusion_node(id).and_then(|f| f.host.as_deref());
        let listeners = self
            .config
            .fusion
            .iter()
            .filter(|f| f.fusion_inputs.iter().any(|g| g == id));
        super::hosts::local_subscribers(host, listeners)
    }

    /// Recording path of a sensor, resolved against the network file.
    pub fn recording(&self, sensor: u32) -> Option<PathBuf> {
        let s = self.config.sensors.iter().find(|s| s.id == sensor)?;
        s.measurements
            .as_ref()
            .map(|m| self.file.parent().unwrap_or(Path::new(".")).join(m))
    }

    /// Fusion weights of node `id`'s inputs (in input order): equal, or the
    /// node's Metropolis row over the network graph (edges from every fusion
    /// node to its inputs), renormalised over its inputs since a fusion node
    /// has no posterior of its own.
    pub fn input_weights(&self, id: &str) -> Vec<f64> {
        let Some(f) = self.fusion_node(id) else {
            return Vec::new();
        };
        let n_inputs = f.sensors.len() + f.fusion_inputs.len();
        match f.weights {
            WeightRule::Equal => vec![1.0 / n_inputs as f64; n_inputs],
            WeightRule::Metropolis => {
                // Graph nodes: sensors, then fusion nodes.
                let ns = self.config.sensors.len();
                let sensor_index = |s: u32| self.config.sensors.iter().position(|x| x.id == s);
                let fusion_index = |g: &str| self.config.fusion.iter().position(|x| x.id == g).map(|i| ns + i);
                let mut edges = Vec::new();
                for (i, node) in self.config.fusion.iter().enumerate() {
                    edges.extend(
                        node.sensors
                            .iter()
                            .filter_map(|&s| sensor_index(s))
                            .map(|s| (ns + i, s)),
                    );
                    edges.extend(
                        node.fusion_inputs
                            .iter()
                            .filter_map(|g| fusion_index(g))
                            .map(|g| (ns + i, g)),
                    );
                }
                let w = crate::fusion::metropolis_weights(ns + self.config.fusion.len(), &edges);
                let me = fusion_index(id).expect("node exists");
                let row: Vec<f64> = f
                    .sensors
                    .iter()
                    .filter_map(|&s| sensor_index(s))
                    .chain(f.fusion_inputs.iter().filter_map(|g| fusion_index(g)))
                    .map(|j| w[me][j])
                    .collect();
                let total: f64 = row.iter().sum();
                row.iter().map(|x| x / total).collect()
            }
        }
    }
}
