//! `labelfuse status`: every node of a network with its state and figures,
//! from the statistics each node publishes once a second
//! ([`NodeStats`]) and iceoryx2's list of live nodes.
//!
//! A node is *ended* when its last message said so, *dead* when no live
//! iceoryx2 node has its name (killed) while others of the network live,
//! *not started* when no node of the network lives and none has said
//! anything (a network never launched, or long over), *running* when its
//! statistics came within [`STALE`], and *silent* when its process is alive
//! but has said nothing for that long (paused, or stuck). On a network
//! split over hosts, a node of another host is known by its statistics
//! alone (the bridge carries them): *unreachable* when none came for that
//! long (dead, or its host cut off).

use std::fmt::Write as _;
use std::time::{Duration, Instant};

use crate::network::Network;
use crate::node::NodeError;
use crate::transport::{self as ipc, Inlet};
use crate::wire::NodeStats;

/// Statistics older than this mark a node as no longer running.
pub const STALE: Duration = Duration::from_millis(2500);

/// What is known of one node.
#[derive(Clone, Debug, PartialEq)]
pub enum State {
    Running,
    Ended,
    Silent,
    Dead,
    /// No node of the network alive, and nothing heard from any.
    NotStarted,
    /// On another host, and nothing heard from it within [`STALE`].
    Unreachable,
}

impl State {
    pub fn as_str(&self) -> &'static str {
        match self {
            State::Running => "running",
            State::Ended => "ended",
            State::Silent => "silent",
            State::Dead => "dead",
            State::NotStarted => "not started",
            State::Unreachable => "unreachable",
        }
    }
}

/// Follows the statistics of every node of a network.
pub struct Watcher {
    node: ipc::IpcNode,
    /// `(display name, iceoryx2 node name, inlet, on this host)` per node,
    /// sensors first.
    inlets: Vec<(String, String, Inlet, bool)>,
    latest: Vec<Option<(Instant, NodeStats)>>,
    key: Option<crate::wire::AuthKey>,
    refused: u64,
}

impl Watcher {
    /// Follows every node, seen from `host` (None: a network on one host).
    pub fn open(net: &Network, host: Option<&str>) -> Result<Self, NodeError> {
        let cfg = &net.config;
        let node = ipc::create_node(&cfg.domain, &format!("status-{}", std::process::id()))?;
        let here = |h: &Option<String>| crate::network::hosts::runs_on(h.as_deref(), host);
        let mut inlets = Vec::new();
        for s in &cfg.sensors {
            let id = s.id.to_string();
            let service = ipc::stats_service(&cfg.name, "sensor", &id);
            inlets.push((
                format!("sensor/{id}"),
                format!("sensor-{id}"),
                Inlet::new(&node, &service)?,
                here(&s.host),
            ));
        }
        for f in &cfg.fusion {
            let service = ipc::stats_service(&cfg.name, "fusion", &f.id);
            inlets.push((
                format!("fusion/{}", f.id),
                format!("fusion-{}", f.id),
                Inlet::new(&node, &service)?,
                here(&f.host),
            ));
        }
        Ok(Self {
            node,
            latest: vec![None; inlets.len()],
            inlets,
            key: net.auth_key,
            refused: 0,
        })
    }

    /// Takes every statistics message waiting.
    pub fn poll(&mut self) -> Result<(), NodeError> {
        for ((_, _, inlet, _), latest) in self.inlets.iter().zip(&mut self.latest) {
            let refused = &mut self.refused;
            inlet.receive_stats(self.key.as_ref(), |_, stats| match stats {
                Ok(s) => *latest = Some((Instant::now(), s)),
                Err(_) => *refused += 1,
            })?;
        }
        Ok(())
    }

    /// Polls for `d`, sleeping between polls; false on a termination request.
    pub fn gather(&mut self, d: Duration) -> Result<bool, NodeError> {
        let end = Instant::now() + d;
        loop {
            self.poll()?;
            if Instant::now() >= end {
                return Ok(true);
            }
            if !ipc::sleep(&self.node, Duration::from_millis(50).min(end - Instant::now())) {
                return Ok(false);
            }
        }
    }

    /// Every node's display name, state and latest statistics.
    pub fn nodes(&self) -> Vec<(String, State, Option<NodeStats>)> {
        let live = ipc::live_node_names(&self.node);
        let started = self.latest.iter().any(Option::is_some)
            || self
                .inlets
                .iter()
                .any(|(_, node_name, _, _)| live.iter().any(|n| n == node_name));
        self.inlets
            .iter()
            .zip(&self.latest)
            .map(|((name, node_name, _, local), latest)| {
                let alive = live.iter().any(|n| n == node_name);
                let fresh = latest.is_some_and(|(at, _)| at.elapsed() < STALE);
                // The process list first: a killed node is dead at once,
                // however fresh its last statistics. Another host's
                // processes are not listed here.
                let state = match latest {
                    Some((_, s)) if s.last == 1 => State::Ended,
                    _ if !local && fresh => State::Running,
                    _ if !local => State::Unreachable,
                    _ if !started => State::NotStarted,
                    _ if !alive => State::Dead,
                    _ if fresh => State::Running,
                    _ => State::Silent,
                };
                (name.clone(), state, latest.map(|(_, s)| s))
            })
            .collect()
    }

    /// The table `labelfuse status` prints; on own clocks with each fusion
    /// node's oldest input at its last instant and the inputs it left out
    /// as too old.
    pub fn table(&self, net: &Network) -> String {
        let own = !net.scenario.synchronous();
        let mut out = format!(
            "network `{}` (domain `{}`)\n{:<16} {:>8} {:<11} {:>8} {:>6} {:>7} {:>10} {:>10} {:>8} {:>6} {:>6} {:>8}",
            net.config.name,
            net.config.domain,
            "node",
            "pid",
            "state",
            "scans/s",
            "scans",
            "inputs",
            "p50",
            "p99",
            "refused",
            "late",
            "early",
            "RSS MiB"
        );
        out.push_str(if own { "   oldest  too old\n" } else { "\n" });
        for (name, state, stats) in self.nodes() {
            let Some(s) = stats else {
                let _ = writeln!(out, "{name:<16} {:>8} {:<11}", "-", state.as_str());
                continue;
            };
            let fusion = name.starts_with("fusion/");
            // A consensus node fuses too: its inputs are its last consensus's.
            let fuses = fusion || net.config.consensus.is_some();
            let latency = |ns: f64| {
                if fusion && ns > 0.0 {
                    format!("{:.0} µs", ns / 1e3)
                } else {
                    "-".to_string()
                }
            };
            let _ = write!(
                out,
                "{name:<16} {:>8} {:<11} {:>8.1} {:>6} {:>7} {:>10} {:>10} {:>8} {:>6} {:>6} {:>8.1}",
                s.pid,
                state.as_str(),
                s.scan_rate_hz,
                s.scans_done,
                if fuses { s.contributors.to_string() } else { "-".into() },
                latency(s.latency_p50_ns),
                latency(s.latency_p99_ns),
                s.refused,
                s.late,
                s.early,
                s.rss_kib as f64 / 1024.0
            );
            if own && fusion {
                let _ = write!(out, " {:>6.2} s {:>8}", s.oldest_input_s, s.too_old);
            }
            out.push('\n');
        }
        if let Some(line) = self.round_messages(net) {
            out.push_str(&line);
        }
        if self.refused > 0 {
            let _ = writeln!(out, "({} statistics messages refused by their checks)", self.refused);
        }
        out
    }

    /// A consensus network's round messages taken per scan, over its
    /// nodes, beside what a network with every message in time takes
    /// (2·|E|·L: each node's posterior and rounds 1 to L − 1, taken by each
    /// neighbour).
    fn round_messages(&self, net: &Network) -> Option<String> {
        let c = net.config.consensus.as_ref()?;
        let edges = net.consensus_edges().len();
        let nodes: Vec<NodeStats> = self
            .nodes()
            .into_iter()
            .filter(|(name, _, _)| name.starts_with("sensor/"))
            .filter_map(|(_, _, s)| s)
            .collect();
        let taken: u64 = nodes.iter().map(|s| s.messages_in).sum();
        let scans = nodes.iter().map(|s| s.scans_done).max().filter(|&k| k > 0)?;
        Some(format!(
            "round messages taken: {taken} over {scans} scans, {:.1} per scan (2·|E|·L = {} with every one in time); {} missed at a round's deadline\n",
            taken as f64 / scans as f64,
            2 * edges * c.rounds,
            nodes.iter().map(|s| s.deadline_misses).sum::<u64>()
        ))
    }
}
