//! A sensor node of a consensus network (`[consensus]`, docs/math.md
//! section 19): after its filter's step it fuses with its graph neighbours
//! for L rounds, and writes its round-L result as its consensus.
//!
//! Round l of scan k takes each neighbour's round-(l − 1) density of scan
//! k: round 0 is the neighbour's posterior, round l its
//! `labelfuse/<net>/sensor/<id>/round/<l>`. The node publishes its own
//! round-l result there (round L included, with sources and contributors,
//! for readers), and steps each round through the same
//! [`node_round`] as the in-process consensus, so that with every density
//! in time the two agree.
//!
//! With `feedback` the round-L result, in the node's own label space, is
//! its filter's prior for the next scan, as in process.
//!
//! Faults: a neighbour whose density has not come within
//! `round_deadline_ms` of the round's start is left out of that round, its
//! weight going to the node itself; a dead or paused neighbour is so left
//! out of every round until its messages come again. A message of an older
//! scan is dropped; a later one is kept for its scan. A message from
//! another sender or network, or one that fails its checks, is refused and
//! counted.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use tracing::warn;

use labelfuse::fusion::consensus::as_local;
use labelfuse::fusion::network::{ConsensusParams, Graph, node_round};
use labelfuse::fusion::{ConsensusLabels, Coverage};
use labelfuse::types::{Source, Track};

use crate::fusion_node::{Consensus, ConsensusObserver, JsonlWriter};
use crate::network::Network;
use crate::node::{NodeError, linger, wait_for_subscribers};
use crate::transport::{self as ipc, Inlet, Outlet, PublishError, Waiter};
use crate::wire::{self, Posterior, SenderKind};

/// What a consensus node counts.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RoundCounts {
    /// Round messages published and taken (a network's scan has 2·|E|·L).
    pub published: u64,
    pub received: u64,
    /// Neighbours' densities that had not come by a round's deadline.
    pub missed: u64,
    /// Messages refused (checks, sender, network).
    pub refused: u64,
    /// Nodes the last consensus was fused from, itself included.
    pub contributors: u64,
}

/// The rounds' ports and state of one consensus node.
pub struct ConsensusPorts {
    graph: Graph,
    params: ConsensusParams,
    /// This node's index in the graph (its place in `[[sensors]]`).
    me: usize,
    ids: Vec<u32>,
    sources: Vec<Source>,
    coverage: Vec<Coverage>,
    /// Round l's outlet at `l − 1` (rounds 1 to L).
    outlets: Vec<Outlet>,
    /// Per round 0 to L − 1, each neighbour's (node index, inlet).
    inlets: Vec<Vec<(usize, Inlet)>>,
    waiter: Waiter,
    /// Densities that came, by (round, node), then scan.
    pending: BTreeMap<(usize, usize), BTreeMap<u32, Vec<Track>>>,
    labels: ConsensusLabels,
    file: Option<JsonlWriter>,
    pub counts: RoundCounts,
    /// With `feedback`: the last consensus in the node's own label space
    /// (`as_local`), for its filter to take as its prior; and how many
    /// fresh labels that has handed out, over the run.
    fed_back: Option<Vec<Track>>,
    fresh_fed: u32,
}

impl ConsensusPorts {
    /// The ports of sensor `id`'s consensus node, on its iceoryx2 node;
    /// `out` is its consensus file. None outside a consensus network.
    pub fn open(net: &Network, id: u32, node: &ipc::IpcNode, out: Option<PathBuf>) -> Result<Option<Self>, NodeError> {
        let (Some(params), Some(graph)) = (net.config.consensus.clone(), net.consensus_graph()) else {
            return Ok(None);
        };
        let cfg = &net.config;
        let ids: Vec<u32> = cfg.sensors.iter().map(|s| s.id).collect();
        let me = ids.iter().position(|&s| s == id).ok_or_else(|| NodeError::Unknown {
            kind: "sensor",
            id: id.to_string(),
            file: net.file.clone(),
        })?;
        let initial = (64 * 1024).min(cfg.max_message_bytes as usize);
        let outlets = (1..=params.rounds)
            .map(|l| {
                let kind = if l == params.rounds {
                    SenderKind::Fusion
                } else {
                    SenderKind::Sensor
                };
                let service = ipc::round_service(&cfg.name, id, l);
                Outlet::new(node, &service, &cfg.name, kind, &id.to_string(), initial, net.auth_key)
            })
            .collect::<Result<Vec<_>, _>>()?;
        let inlets = (0..params.rounds)
            .map(|l| {
                graph
                    .neighbours(me)
                    .iter()
                    .map(|&j| {
                        let service = match l {
                            0 => ipc::sensor_service(&cfg.name, ids[j]),
                            l => ipc::round_service(&cfg.name, ids[j], l),
                        };
                        Ok((j, Inlet::new(node, &service)?))
                    })
                    .collect::<Result<Vec<_>, NodeError>>()
            })
            .collect::<Result<Vec<_>, _>>()?;
        let coverage = ids
            .iter()
            .map(|&s| {
                net.scenario
                    .sensor(s)
                    .map_or(Coverage::Everywhere, |s| Coverage::of(&s.model))
            })
            .collect();
        let threshold = net.scenario.filter.estimate_threshold;
        let file = out
            .map(|path| JsonlWriter::open(path, threshold, net.scenario.motion.period, false))
            .transpose()?;
        Ok(Some(Self {
            sources: ids.iter().map(|&s| Source::Sensor(s)).collect(),
            ids,
            coverage,
            graph,
            params,
            me,
            outlets,
            inlets,
            waiter: Waiter::new()?,
            pending: BTreeMap::new(),
            labels: ConsensusLabels::new(),
            file,
            counts: RoundCounts::default(),
            fed_back: None,
            fresh_fed: 0,
        }))
    }

    /// Waits (within `bound`) until every neighbour (or, for those on
    /// other hosts, the bridge) subscribes to each round the neighbours take
    /// (1 to L − 1); false on a termination request.
    pub fn connect(&self, node: &ipc::IpcNode, net: &Network, bound: Duration) -> bool {
        let readers = net.listeners_of_rounds(self.ids[self.me]);
        let needed = self.outlets.len().saturating_sub(1);
        self.outlets[..needed]
            .iter()
            .all(|o| wait_for_subscribers(node, o, readers, bound))
    }

    /// Scan `k`'s L rounds from the node's posterior; false on a
    /// termination request.
    pub fn rounds(&mut self, k: u32, time: f64, posterior: &[Track], net: &Network) -> Result<bool, NodeError> {
        // Its file's latency is then the L rounds' wall time.
        let started_ns = ipc::unix_ns();
        let mut own = posterior.to_vec();
        let mut fresh = 0;
        let max = net.config.max_message_bytes;
        for l in 1..=self.params.rounds {
            let Some(heard) = self.gather(l - 1, k, net)? else {
                return Ok(false);
            };
            let me = self.me;
            let density = |j: usize| {
                if j == me {
                    Some(own.as_slice())
                } else {
                    heard.get(&j).map(Vec::as_slice)
                }
            };
            let (mut fused, next) = node_round(
                &self.graph,
                &self.params,
                &net.scenario.fusion,
                me,
                density,
                &self.sources,
                &self.coverage,
                &mut fresh,
            )
            .map_err(|cause| NodeError::Consensus {
                sensor: self.ids[me],
                scan: k,
                cause,
            })?;
            let outlet = &self.outlets[l - 1];
            let sent = if l < self.params.rounds {
                outlet.publish(k, time, &Posterior(&next), max)
            } else {
                self.labels.assign(k, &mut fused);
                let mut contributors: Vec<usize> = heard.keys().copied().chain([me]).collect();
                self.counts.contributors = contributors.len() as u64;
                contributors.sort_unstable();
                let names: Vec<String> = contributors
                    .iter()
                    .map(|&j| format!("sensor/{}", self.ids[j]))
                    .collect();
                let consensus = Consensus {
                    scan: k,
                    complete: heard.len() == self.graph.degree(me),
                    last_sent_ns: started_ns,
                    ages: Vec::new(),
                    time: Some(time),
                    contributors: names,
                    tracks: fused,
                };
                if let Some(file) = self.file.as_mut() {
                    file.on_consensus(&consensus)?;
                }
                if self.params.feedback {
                    let source = self.sources[me];
                    self.fed_back = Some(as_local(&consensus.tracks, source, &mut self.fresh_fed));
                }
                let payload = wire::Consensus {
                    tracks: &consensus.tracks,
                    contributors: &consensus.contributors,
                };
                outlet.publish(k, time, &payload, max)
            };
            match sent {
                Ok(()) => self.counts.published += 1,
                Err(PublishError::Refused(e)) => {
                    warn!(sensor = self.ids[me], scan = k, round = l, error = %e, "round not published")
                }
                Err(PublishError::Ipc(e)) => return Err(e.into()),
            }
            own = next;
        }
        Ok(true)
    }

    /// With `feedback`, the last scan's consensus as the node's filter
    /// takes it back (once).
    pub fn take_feedback(&mut self) -> Option<Vec<Track>> {
        self.fed_back.take()
    }

    /// The neighbours' round-`l` densities of scan `k` that come by the
    /// round's deadline; None on a termination request.
    fn gather(&mut self, l: usize, k: u32, net: &Network) -> Result<Option<BTreeMap<usize, Vec<Track>>>, NodeError> {
        let deadline = Instant::now() + Duration::from_millis(self.params.round_deadline_ms);
        let want = self.graph.degree(self.me);
        loop {
            for (j, inlet) in &self.inlets[l] {
                let expected = self.ids[*j].to_string();
                let (pending, counts) = (&mut self.pending, &mut self.counts);
                inlet.receive(
                    net.config.max_message_bytes,
                    net.auth_key.as_ref(),
                    |header, checked| {
                        match checked {
                            Ok(_)
                                if header.sender.as_str() != expected || header.network.as_str() != net.config.name =>
                            {
                                counts.refused += 1;
                            }
                            Ok(p) if header.scan >= k => {
                                counts.received += 1;
                                pending.entry((l, *j)).or_default().insert(header.scan, p.to_tracks());
                            }
                            // An older scan's: its round is over.
                            Ok(_) => counts.received += 1,
                            Err(e) => {
                                counts.refused += 1;
                                warn!(from = %header.sender, round = l, error = %e, "round message refused");
                            }
                        }
                    },
                )?;
            }
            let here = self.inlets[l]
                .iter()
                .filter(|(j, _)| self.pending.get(&(l, *j)).is_some_and(|m| m.contains_key(&k)))
                .count();
            let left = deadline.saturating_duration_since(Instant::now());
            if here == want || left.is_zero() {
                break;
            }
            let inlets: Vec<&Inlet> = self.inlets[l].iter().map(|(_, i)| i).collect();
            let _guards = self.waiter.attach(&inlets)?;
            if !self.waiter.wait(left)? {
                return Ok(None);
            }
        }
        let mut heard = BTreeMap::new();
        for (j, _) in &self.inlets[l] {
            let Some(by_scan) = self.pending.get_mut(&(l, *j)) else {
                self.counts.missed += 1;
                continue;
            };
            // Older scans can no longer serve.
            *by_scan = by_scan.split_off(&k);
            match by_scan.remove(&k) {
                Some(tracks) => {
                    heard.insert(*j, tracks);
                }
                None => self.counts.missed += 1,
            }
        }
        Ok(Some(heard))
    }

    /// Stays until the neighbours have taken the last rounds (at most
    /// `bound` each), and flushes the file.
    pub fn finish(mut self, node: &ipc::IpcNode, bound: Duration) -> Result<(), NodeError> {
        // Its own reading is over: subscribed on, every two neighbours
        // would each wait for the other to go.
        self.inlets.clear();
        for o in &self.outlets {
            linger(node, o, bound);
        }
        if let Some(file) = self.file.as_mut() {
            file.finish()?;
        }
        Ok(())
    }
}
