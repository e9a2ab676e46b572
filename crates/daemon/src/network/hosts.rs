//! Placement: a network whose nodes run on several hosts (`[[hosts]]`,
//! and a `host` per node). Within a host nothing changes (iceoryx2 shared
//! memory); each host's bridge (`labelfuse-bridge`) carries
//! the services that cross a host boundary over Zenoh. This module works
//! out which services those are from the network graph, and checks that
//! every crossing has a link to travel on.

use std::collections::{BTreeMap, BTreeSet};

use super::config::{HostConfig, NetworkConfig};
use crate::transport as ipc;
use labelfuse::io::config::Checker;

/// A service that crosses from one host to others: published on `from`
/// (by a node there), read on every host of `to`.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct Crossing {
    pub service: String,
    pub from: String,
    pub to: BTreeSet<String>,
    /// Whether a fusion node reads it elsewhere. If not, its only remote
    /// readers are unpaced sensors following the fusion node's progress,
    /// or `status`.
    pub to_fusion: bool,
    /// What it carries, and so how a message is checked on arrival.
    pub carries: Carries,
}

/// The messages of a crossing service.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Carries {
    /// A sensor's posterior or a fusion node's consensus.
    Tracks,
    /// A node's statistics record.
    Statistics,
}

/// Where one service published on one host goes: the hosts that read it,
/// whether a fusion node among them does, and what it carries.
struct Route {
    to: BTreeSet<String>,
    to_fusion: bool,
    carries: Carries,
}

/// Whether a node placed on `node_host` runs where `host` says: every node
/// when `host` is None (one host, or all of them), else those placed there.
pub fn runs_on(node_host: Option<&str>, host: Option<&str>) -> bool {
    host.is_none() || node_host == host
}

/// Subscribers a publisher on `host` waits for, out of readers placed on
/// `readers` (each a node's host): those on its own host, and one bridge
/// for all those elsewhere.
pub fn local_subscribers<'a>(host: Option<&str>, readers: impl Iterator<Item = Option<&'a str>>) -> usize {
    let (mut here, mut away) = (0, false);
    for r in readers {
        if r == host {
            here += 1;
        } else {
            away = true;
        }
    }
    here + usize::from(away)
}

/// Which nodes run where: `mast: sensors 1, 2; cabinet: sensor 3, fusion center`.
pub fn placement(cfg: &NetworkConfig) -> String {
    let mut parts = Vec::new();
    for h in &cfg.hosts {
        let here = |host: &Option<String>| runs_on(host.as_deref(), Some(&h.name));
        let sensors: Vec<String> = cfg
            .sensors
            .iter()
            .filter(|s| here(&s.host))
            .map(|s| s.id.to_string())
            .collect();
        let fusion: Vec<&str> = cfg
            .fusion
            .iter()
            .filter(|f| here(&f.host))
            .map(|f| f.id.as_str())
            .collect();
        let mut nodes = Vec::new();
        if !sensors.is_empty() {
            nodes.push(format!(
                "sensor{} {}",
                if sensors.len() > 1 { "s" } else { "" },
                sensors.join(", ")
            ));
        }
        if !fusion.is_empty() {
            nodes.push(format!("fusion {}", fusion.join(", ")));
        }
        if nodes.is_empty() {
            nodes.push("no node".into());
        }
        parts.push(format!("{}: {}", h.name, nodes.join(", ")));
    }
    parts.join("; ")
}

/// The host of sensor `id` and of fusion node `id` (None on one host).
fn sensor_host(cfg: &NetworkConfig, id: u32) -> Option<&str> {
    cfg.sensors.iter().find(|s| s.id == id)?.host.as_deref()
}

fn fusion_host<'a>(cfg: &'a NetworkConfig, id: &str) -> Option<&'a str> {
    cfg.fusion.iter().find(|f| f.id == id)?.host.as_deref()
}

/// Every service that crosses a host boundary, from the graph:
/// - a sensor's posterior, to the hosts of the fusion nodes that fuse it;
/// - a fusion node's consensus, to the hosts of the fusion nodes that take
///   it, and to the hosts of the sensors upstream of it at any depth that
///   follow its progress (unpaced, running their own scans);
/// - in a consensus network, each node's posterior (round 0) and rounds 1
///   to L − 1, to the hosts of its neighbours on `consensus` (edges between
///   sensor ids), which wait for them as fusion nodes do;
/// - every node's statistics, to every host linked to its own (for
///   `status` there), read from the start like that progress.
pub fn crossings(cfg: &NetworkConfig, consensus: &[(u32, u32)]) -> Vec<Crossing> {
    if cfg.hosts.is_empty() {
        return Vec::new();
    }
    let mut routes = Routes::default();
    let net = &cfg.name;
    consensus_routes(cfg, consensus, &mut routes);
    for f in &cfg.fusion {
        let to = f.host.as_deref();
        for &s in &f.sensors {
            routes.add(
                ipc::sensor_service(net, s),
                sensor_host(cfg, s),
                to,
                true,
                Carries::Tracks,
            );
        }
        for g in &f.fusion_inputs {
            routes.add(
                ipc::fusion_service(net, g),
                fusion_host(cfg, g),
                to,
                true,
                Carries::Tracks,
            );
        }
    }
    for s in cfg.sensors.iter().filter(|s| cfg.follows_progress(s)) {
        for f in cfg.downstream_of_sensor(s.id) {
            let service = ipc::fusion_service(net, &f.id);
            routes.add(service, f.host.as_deref(), s.host.as_deref(), false, Carries::Tracks);
        }
    }
    let stats = cfg
        .sensors
        .iter()
        .map(|s| (ipc::stats_service(net, "sensor", &s.id.to_string()), &s.host))
        .chain(
            cfg.fusion
                .iter()
                .map(|f| (ipc::stats_service(net, "fusion", &f.id), &f.host)),
        );
    for (service, from) in stats {
        let Some(own) = cfg.hosts.iter().find(|h| Some(&h.name) == from.as_ref()) else {
            continue;
        };
        for h in cfg.hosts.iter().filter(|h| linked(own, h)) {
            routes.add(
                service.clone(),
                Some(&own.name),
                Some(&h.name),
                false,
                Carries::Statistics,
            );
        }
    }
    routes
        .0
        .into_iter()
        .map(|((service, from), Route { to, to_fusion, carries })| Crossing {
            service,
            from,
            to,
            to_fusion,
            carries,
        })
        .collect()
}

/// A consensus network's routes: each end of an edge between hosts sends
/// the other its posterior (round 0) and rounds 1 to L − 1.
fn consensus_routes(cfg: &NetworkConfig, edges: &[(u32, u32)], routes: &mut Routes) {
    let net = &cfg.name;
    let rounds = cfg.consensus.as_ref().map_or(0, |c| c.rounds);
    for &(a, b) in edges {
        for (from, to) in [(a, b), (b, a)] {
            let services = std::iter::once(ipc::sensor_service(net, from))
                .chain((1..rounds).map(|l| ipc::round_service(net, from, l)));
            for service in services {
                routes.add(
                    service,
                    sensor_host(cfg, from),
                    sensor_host(cfg, to),
                    true,
                    Carries::Tracks,
                );
            }
        }
    }
}

/// Per (service, host it is published on): where it goes.
#[derive(Default)]
struct Routes(BTreeMap<(String, String), Route>);

impl Routes {
    /// `service`, published on `from`, is read on `to` (nothing when both
    /// are the same host, or either is not placed).
    fn add(&mut self, service: String, from: Option<&str>, to: Option<&str>, to_fusion: bool, carries: Carries) {
        if let (Some(from), Some(to)) = (from, to)
            && from != to
        {
            let route = self.0.entry((service, from.to_owned())).or_insert_with(|| Route {
                to: BTreeSet::new(),
                to_fusion: false,
                carries,
            });
            route.to.insert(to.to_owned());
            route.to_fusion |= to_fusion;
        }
    }
}

/// Whether host `a`'s bridge reaches host `b`'s: one connects to an
/// endpoint the other listens on.
pub fn linked(a: &HostConfig, b: &HostConfig) -> bool {
    a.connect.iter().any(|e| b.listen.contains(e)) || b.connect.iter().any(|e| a.listen.contains(e))
}

/// A Zenoh endpoint as labelfuse accepts it: `tcp/<host>:<port>`, or
/// `quic/<host>:<port>` or `tls/<host>:<port>` (encrypted, with the
/// certificates in the host's `zenoh_config`).
fn valid_endpoint(e: &str) -> bool {
    ["tcp/", "quic/", "tls/"]
        .iter()
        .find_map(|p| e.strip_prefix(p))
        .and_then(|a| a.rsplit_once(':'))
        .is_some_and(|(host, port)| !host.is_empty() && port.parse::<u16>().is_ok_and(|p| p > 0))
}

/// The `[[hosts]]` table and every node's `host`: names, endpoints, a
/// host for every node once there are hosts, and a link under every
/// crossing.
pub fn check(cfg: &NetworkConfig, c: &mut Checker) {
    for (i, h) in cfg.hosts.iter().enumerate() {
        let p = format!("hosts[{i}]");
        if !super::config::valid_name(&h.name) {
            c.fail(
                format!("{p}.name"),
                format!("expected 1-32 letters, digits, '-' or '_', found {:?}", h.name),
            );
        }
        if cfg.hosts[..i].iter().any(|o| o.name == h.name) {
            c.fail(format!("{p}.name"), format!("duplicate host {:?}", h.name));
        }
        for (key, list) in [("listen", &h.listen), ("connect", &h.connect)] {
            for (j, e) in list.iter().enumerate() {
                if !valid_endpoint(e) {
                    c.fail(
                        format!("{p}.{key}[{j}]"),
                        format!(
                            "expected a Zenoh endpoint tcp/<address>:<port>, quic/<address>:<port> \
                             or tls/<address>:<port>, found {e:?}"
                        ),
                    );
                }
            }
        }
    }
    let known = |h: &str| cfg.hosts.iter().any(|x| x.name == h);
    let mut node_host = |path: String, host: &Option<String>, what: String| match host {
        None if !cfg.hosts.is_empty() => c.fail(
            path,
            format!("{what} names no host: with [[hosts]], every node says where it runs"),
        ),
        Some(h) if cfg.hosts.is_empty() => c.fail(
            path,
            format!("{what} runs on host {h:?}, but the network has no [[hosts]]"),
        ),
        Some(h) if !known(h) => c.fail(path, format!("unknown host {h:?} (not in [[hosts]])")),
        _ => {}
    };
    for (i, s) in cfg.sensors.iter().enumerate() {
        node_host(format!("sensors[{i}].host"), &s.host, format!("sensor {}", s.id));
    }
    for (i, f) in cfg.fusion.iter().enumerate() {
        node_host(format!("fusion[{i}].host"), &f.host, format!("fusion node {:?}", f.id));
    }
    if !c.problems.is_empty() {
        return;
    }
    // A consensus network's crossings need its graph, and so the
    // scenario: `Network::load` checks their links.
    for (path, message) in unlinked_crossings(cfg, &crossings(cfg, &[])) {
        c.fail(path, message);
    }
}

/// A problem for each pair of hosts that `crossings` cross between
/// without a link.
pub fn unlinked_crossings(cfg: &NetworkConfig, crossings: &[Crossing]) -> Vec<(&'static str, String)> {
    let host = |n: &str| cfg.hosts.iter().find(|h| h.name == n);
    let mut unlinked = BTreeSet::new();
    for x in crossings {
        for to in &x.to {
            let (a, b) = if x.from < *to { (&x.from, to) } else { (to, &x.from) };
            if let (Some(ha), Some(hb)) = (host(a), host(b))
                && !linked(ha, hb)
            {
                unlinked.insert((a.clone(), b.clone(), x.service.clone()));
            }
        }
    }
    let mut reported = BTreeSet::new();
    let mut out = Vec::new();
    for (a, b, service) in unlinked {
        if reported.insert((a.clone(), b.clone())) {
            out.push((
                "hosts",
                format!(
                    "{service} crosses between hosts {a:?} and {b:?}, but neither connects to an endpoint the other listens on"
                ),
            ));
        }
    }
    out
}
