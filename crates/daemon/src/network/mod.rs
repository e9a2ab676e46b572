//! Network files: which sensor and fusion processes run, who listens to
//! whom, the pacing, deadlines and message bounds ([`config`]), their
//! checks (`check.rs`), and placement over several hosts ([`hosts`]).
//! [`Network`] is a file read, checked and with its scenario and key loaded.

mod check;
pub mod config;
pub mod hosts;

pub use config::{
    FusionNodeConfig, HostConfig, MeasurementSource, NetworkConfig, RestartPolicy, SensorNodeConfig, valid_name,
};

use std::path::{Path, PathBuf};

use labelfuse::eval::Scenario;
use labelfuse::fusion::WeightRule;
use labelfuse::fusion::network::{ConsensusParams, Graph, graph_of};
use labelfuse::io::config::{
    Checker, ConfigError, Problem, load_scenario, located, looks_like_scenario, parse_toml_lenient, read_file,
    with_value_problems, wrong_kind,
};
use labelfuse::types::Source;

use crate::transport as ipc;
use crate::wire::AuthKey;

/// A command's `--host` that does not fit the network.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum HostError {
    #[error("{}: no host {host:?} (its hosts: {})", .file.display(), list_or_none(.hosts))]
    Unknown {
        file: PathBuf,
        host: String,
        hosts: Vec<String>,
    },
    #[error("{}: the network is split over hosts ({}): give --host NAME, the host this runs on", .file.display(), .hosts.join(", "))]
    Missing { file: PathBuf, hosts: Vec<String> },
}

fn list_or_none(hosts: &[String]) -> String {
    if hosts.is_empty() {
        "none: it runs on one host".into()
    } else {
        hosts.join(", ")
    }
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
        if !scenario.synchronous() {
            problems.extend(own_clock_problems(&config, &scenario_path));
        }
        // Sensor nodes run their filters on their own: nothing carries a
        // fused posterior back to them, so the network could not give the
        // in-process feedback result.
        if scenario.fusion.feedback {
            problems.push(Problem {
                path: "scenario".into(),
                message: format!(
                    "{} sets fusion.feedback, which only `simulate` and `track` run: a network's sensor nodes do not take the fused posterior back",
                    scenario_path.display()
                ),
            });
        }
        if let Some(c) = &config.consensus {
            problems.extend(consensus_problems(&config, c, &scenario));
        }
        let mut scenario = scenario;
        if config.consensus.is_some() {
            scenario.consensus.clone_from(&config.consensus);
        }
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
            let own_clocks = !self.scenario.synchronous();
            let data = std::fs::File::open(&path)
                .map_err(|e| format!("{}: cannot open: {e}", path.display()))
                .and_then(|f| {
                    let input = std::io::BufReader::new(f);
                    let kind = |id| self.scenario.measurement_kind(id);
                    let read = if own_clocks {
                        labelfuse::io::recording::read_run_on_own_clocks(input, &path, &kind)
                    } else {
                        labelfuse::io::recording::read_run_for(input, &path, &kind)
                    };
                    read.map_err(|e| ErrorChain(&e).to_string())
                });
            match data {
                Err(message) => c.fail(key, message),
                Ok(d) if d.reports(s.id).is_none() => {
                    c.fail(key, format!("{}: no rows for sensor {}", path.display(), s.id));
                }
                Ok(d) if own_clocks => {
                    if let Some(short) = self.short_of_the_run(&d, s.id) {
                        c.fail(key, format!("{}: {short}", path.display()));
                    }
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

    /// On own clocks, how sensor `id`'s recorded scans fall short of the
    /// run: their last is more than two of its periods before the run's
    /// end (the scans' span, `scans · Δ`).
    fn short_of_the_run(&self, data: &labelfuse::types::RunData, id: u32) -> Option<String> {
        let n = data.reports(id).map_or(0, <[_]>::len);
        let period = self.scenario.sensor(id)?.clock.period;
        let end = f64::from(self.scans()) * self.scenario.motion.period;
        let last = n.checked_sub(1).map(|j| data.sensor_time(id, j, period));
        match last {
            Some(t) if t >= end - 2.0 * period => None,
            Some(t) => Some(format!(
                "sensor {id}'s last scan is at {t} s, more than two of its periods ({period} s) before the run's end at {end} s"
            )),
            None => Some(format!("no scans for sensor {id}")),
        }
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
    /// Every consensus the network publishes, as `listen`, `view` and the
    /// recorder follow them: each fusion node's (in file order), then in a
    /// consensus network each node's round L.
    pub fn outputs(&self) -> Vec<Output> {
        let cfg = &self.config;
        let fusion = cfg.fusion.iter().map(|f| Output {
            id: f.id.clone(),
            service: ipc::fusion_service(&cfg.name, &f.id),
            members: self.listeners_of_fusion(&f.id),
            consumed: cfg.fusion.iter().any(|g| g.fusion_inputs.contains(&f.id)),
            fusion_node: true,
        });
        let rounds = cfg.consensus.as_ref().map(|c| c.rounds);
        let nodes = rounds.into_iter().flat_map(|l| {
            cfg.sensors.iter().map(move |s| Output {
                id: s.id.to_string(),
                service: ipc::round_service(&cfg.name, s.id, l),
                members: 0,
                consumed: false,
                fusion_node: false,
            })
        });
        fusion.chain(nodes).collect()
    }

    /// The nodes on `host` that write a consensus file (`<id>.jsonl`):
    /// its fusion nodes and, with no centre, its sensor nodes.
    pub fn consensus_writers(&self, host: Option<&str>) -> Vec<String> {
        let nodes = self.sensors_on(host).filter(|_| self.config.consensus.is_some());
        self.fusion_on(host)
            .map(|f| f.id.clone())
            .chain(nodes.map(|s| s.id.to_string()))
            .collect()
    }

    /// The sensor nodes that run on `host` (all of them for None).
    pub fn sensors_on<'a>(&'a self, host: Option<&'a str>) -> impl Iterator<Item = &'a SensorNodeConfig> + 'a {
        self.config
            .sensors
            .iter()
            .filter(move |s| hosts::runs_on(s.host.as_deref(), host))
    }

    pub fn fusion_on<'a>(&'a self, host: Option<&'a str>) -> impl Iterator<Item = &'a FusionNodeConfig> + 'a {
        self.config
            .fusion
            .iter()
            .filter(move |f| hosts::runs_on(f.host.as_deref(), host))
    }

    /// Checks the `--host` of a command: it names one of the network's
    /// hosts, and is given when the network is split over hosts.
    pub fn check_host(&self, host: Option<&str>) -> Result<(), HostError> {
        let hosts: Vec<String> = self.config.hosts.iter().map(|x| x.name.clone()).collect();
        let file = self.file.clone();
        match host {
            Some(h) if !hosts.iter().any(|n| n == h) => Err(HostError::Unknown {
                file,
                host: h.to_string(),
                hosts,
            }),
            None if !hosts.is_empty() => Err(HostError::Missing { file, hosts }),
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
    /// fuse it and its consensus neighbours there (they take its posterior
    /// as round 0), and its host's bridge if any elsewhere do.
    pub fn listeners_of_sensor(&self, id: u32) -> usize {
        let host = self.sensor_node(id).and_then(|s| s.host.as_deref());
        let fusion = self
            .config
            .fusion
            .iter()
            .filter(|f| f.sensors.contains(&id))
            .map(|f| f.host.as_deref());
        hosts::local_subscribers(host, fusion.chain(self.neighbour_hosts(id)))
    }

    /// Subscribers of consensus node `id`'s rounds 1 to L − 1: its
    /// neighbours on its host, and its host's bridge if any are elsewhere.
    pub fn listeners_of_rounds(&self, id: u32) -> usize {
        let host = self.sensor_node(id).and_then(|s| s.host.as_deref());
        hosts::local_subscribers(host, self.neighbour_hosts(id))
    }

    /// The host of each of consensus node `id`'s neighbours.
    fn neighbour_hosts(&self, id: u32) -> impl Iterator<Item = Option<&str>> {
        self.consensus_neighbours(id)
            .into_iter()
            .map(|n| self.sensor_node(n).and_then(|s| s.host.as_deref()))
    }

    /// The services that cross a host boundary
    /// ([`hosts::crossings`]), with a consensus network's graph.
    pub fn crossings(&self) -> Vec<hosts::Crossing> {
        hosts::crossings(&self.config, &self.consensus_edges())
    }

    /// A consensus network's edges, as pairs of sensor ids (none outside
    /// one).
    pub fn consensus_edges(&self) -> Vec<(u32, u32)> {
        let ids: Vec<u32> = self.config.sensors.iter().map(|s| s.id).collect();
        self.consensus_graph().map(|g| id_edges(&g, &ids)).unwrap_or_default()
    }

    /// A consensus network's graph over its sensor nodes, node i being the
    /// i-th of `[[sensors]]` (a checked network's graph builds).
    pub fn consensus_graph(&self) -> Option<Graph> {
        let c = self.config.consensus.as_ref()?;
        let ids: Vec<u32> = self.config.sensors.iter().map(|s| s.id).collect();
        let positions: Vec<_> = ids
            .iter()
            .map(|&id| self.scenario.sensor(id).and_then(|s| s.position))
            .collect();
        graph_of(c, &ids, &positions).ok()
    }

    /// The sensor ids of consensus node `id`'s neighbours (none outside a
    /// consensus network).
    pub fn consensus_neighbours(&self, id: u32) -> Vec<u32> {
        let Some(graph) = self.consensus_graph() else {
            return Vec::new();
        };
        let ids: Vec<u32> = self.config.sensors.iter().map(|s| s.id).collect();
        ids.iter()
            .position(|&s| s == id)
            .map_or_else(Vec::new, |i| graph.neighbours(i).iter().map(|&j| ids[j]).collect())
    }

    /// Subscribers fusion node `id` waits for: the fusion nodes that fuse
    /// its consensus and, unpaced, the sensors that follow its progress
    /// (upstream of it at any depth), those of its host and its host's
    /// bridge for those elsewhere. Counting the sensors matters: they
    /// subscribe too, and a count of the fusion readers alone would be
    /// met by them before the bridge is there.
    pub fn listeners_of_fusion(&self, id: &str) -> usize {
        let host = self.fusion_node(id).and_then(|f| f.host.as_deref());
        let cfg = &self.config;
        let fusion = cfg
            .fusion
            .iter()
            .filter(|f| f.fusion_inputs.iter().any(|g| g == id))
            .map(|f| f.host.as_deref());
        let followers = cfg
            .sensors
            .iter()
            .filter(|s| cfg.follows_progress(s) && cfg.downstream_of_sensor(s.id).iter().any(|f| f.id == id))
            .map(|s| s.host.as_deref());
        hosts::local_subscribers(host, fusion.chain(followers))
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
                let w = labelfuse::fusion::metropolis_weights(ns + self.config.fusion.len(), &edges);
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

/// A consensus a network publishes ([`Network::outputs`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Output {
    /// The fusion node's id, or the consensus node's sensor id: its
    /// source is `fusion/<id>` as its messages' sender kind says.
    pub id: String,
    pub service: String,
    /// Readers of the network's own that it waits for.
    pub members: usize,
    /// Whether another fusion node takes it as an input.
    pub consumed: bool,
    /// A `[[fusion]]` node's (else a consensus node's round L).
    pub fusion_node: bool,
}

/// What a network of sensors on their own clocks cannot have (docs/math.md
/// section 18, docs/daemons.md): a sensor node scans a simulated or
/// recorded sensor by its clock on the network's, so such a network must be
/// paced; only one whose every sensor is fed by its service (its producer
/// sets the pace) may be unpaced.
fn own_clock_problems(config: &NetworkConfig, path: &Path) -> Vec<Problem> {
    let why = format!("{} keeps its sensors on their own clocks", path.display());
    let scheduled: Vec<u32> = config
        .sensors
        .iter()
        .filter(|s| s.source == MeasurementSource::Scenario)
        .map(|s| s.id)
        .collect();
    if config.scan_period_ms == 0 && !scheduled.is_empty() {
        let ids = scheduled.iter().map(u32::to_string).collect::<Vec<_>>().join(", ");
        return vec![Problem {
            path: "scan_period_ms".into(),
            message: format!(
                "{why}: sensors {ids} scan by their own clocks on the network's, so the network must be paced \
                 (scan_period_ms > 0, the wall time of motion.period), unless every sensor is fed by its service \
                 (source = \"service\")"
            ),
        }];
    }
    Vec::new()
}

/// A graph's edges between node indices as pairs of the nodes' `ids`.
fn id_edges(graph: &Graph, ids: &[u32]) -> Vec<(u32, u32)> {
    graph.edges().into_iter().map(|(a, b)| (ids[a], ids[b])).collect()
}

/// A consensus network's problems: its graph over the sensor nodes (in
/// file order), one clock, and rounds a node can wait for.
fn consensus_problems(config: &NetworkConfig, c: &ConsensusParams, scenario: &Scenario) -> Vec<Problem> {
    let mut out = Vec::new();
    let mut fail = |path: &str, message: String| {
        out.push(Problem {
            path: path.into(),
            message,
        });
    };
    let ids: Vec<u32> = config.sensors.iter().map(|s| s.id).collect();
    let positions: Vec<_> = ids
        .iter()
        .map(|&id| scenario.sensor(id).and_then(|s| s.position))
        .collect();
    for (key, message) in c.problems(&ids, &positions) {
        fail(key, message);
    }
    if let Ok(graph) = graph_of(c, &ids, &positions) {
        let crossings = hosts::crossings(config, &id_edges(&graph, &ids));
        for (key, message) in hosts::unlinked_crossings(config, &crossings) {
            fail(key, message);
        }
    }
    if !c.down.is_empty() {
        fail(
            "consensus.down",
            "nodes are taken down in `simulate` only: in a network, stop or kill the node's process".into(),
        );
    }
    if !scenario.synchronous() {
        fail(
            "consensus",
            "consensus runs on one clock: the scenario's sensors keep their own".into(),
        );
    }
    out
}
