//! Consensus labels: fused tracks keep one label from scan to scan.

use std::collections::HashMap;

use crate::types::{FusedTrack, Label, Source, Track};

/// The birth scan of the labels [`as_local`] gives the fused tracks a
/// filter did not hold (u32::MAX is the fold's own numbering).
pub const FED_BACK: u32 = u32::MAX - 1;

/// The birth scan of the labels a consensus round gives the tracks its node
/// did not hold ([`crate::fusion::network::node_round`]): apart from
/// [`FED_BACK`]'s, which a node's posterior holds with feedback.
pub const ROUND_FRESH: u32 = u32::MAX - 2;

/// The fused tracks as `source`'s filter takes them back (`fusion.feedback`):
/// each under the label that filter has for it (its source `(source, l)`),
/// so that the filter's label space, and the consensus labels kept by
/// sources, go on as without feedback; a track the filter did not hold
/// gets `(FED_BACK, n)`, `n` counting up in `fresh` (one per filter).
/// Under consensus labels instead, the next scan's sources would be labels
/// no earlier fused track had, and every track born since the first scan
/// would get a new consensus label at every scan.
pub fn as_local(fused: &[FusedTrack], source: Source, fresh: &mut u32) -> Vec<Track> {
    as_local_from(fused, source, fresh, FED_BACK)
}

/// [`as_local`], the labels of the tracks `source` did not hold born at
/// `birth` (`(birth, n)`).
pub fn as_local_from(fused: &[FusedTrack], source: Source, fresh: &mut u32, birth: u32) -> Vec<Track> {
    fused
        .iter()
        .map(|f| {
            // A round's label is the node's for that scan's rounds only:
            // a track fed back under it would clash with the next scan's.
            let own = f
                .sources
                .iter()
                .find(|(s, _)| *s == source)
                .map(|(_, l)| *l)
                .filter(|l| birth == ROUND_FRESH || l.birth_scan != ROUND_FRESH);
            let label = own.unwrap_or_else(|| {
                *fresh += 1;
                Label::new(birth, *fresh - 1)
            });
            Track {
                label,
                ..f.track.clone()
            }
        })
        .collect()
}

/// Keeps consensus labels stable from scan to scan: a fused track inherits
/// the consensus label of the previous scan's fused track with which it
/// shares the most sources `(sensor, local label)`; a track with no such
/// predecessor gets a new label `(scan, index)`.
#[derive(Clone, Debug, Default)]
pub struct ConsensusLabels {
    previous: Vec<(Label, Vec<(Source, Label)>)>,
}

impl ConsensusLabels {
    pub fn new() -> Self {
        Self::default()
    }

    /// The state after a scan whose fused tracks had these labels and
    /// sources (a restarted fusion node resuming from its output).
    pub fn restore(previous: Vec<(Label, Vec<(Source, Label)>)>) -> Self {
        Self { previous }
    }

    /// Relabels `fused` (in place) for scan `scan`.
    pub fn assign(&mut self, scan: u32, fused: &mut [FusedTrack]) {
        // The previous tracks of each source, so that a fused track meets
        // only the previous tracks it shares a source with.
        let mut holders: HashMap<(Source, Label), Vec<usize>> = HashMap::new();
        for (p, (_, sources)) in self.previous.iter().enumerate() {
            for s in sources {
                let list = holders.entry(*s).or_default();
                if list.last() != Some(&p) {
                    list.push(p);
                }
            }
        }
        // Candidate (shared sources, fused index, previous index), best first;
        // ties go to the lower indices so the result is deterministic.
        let mut candidates: Vec<(usize, usize, usize)> = Vec::new();
        let mut shared: Vec<(usize, usize)> = Vec::new();
        for (i, f) in fused.iter().enumerate() {
            shared.clear();
            for s in &f.sources {
                for &p in holders.get(s).map_or(&[][..], Vec::as_slice) {
                    match shared.iter_mut().find(|e| e.0 == p) {
                        Some(e) => e.1 += 1,
                        None => shared.push((p, 1)),
                    }
                }
            }
            candidates.extend(shared.iter().map(|&(p, n)| (n, i, p)));
        }
        candidates.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
        let mut label: Vec<Option<Label>> = vec![None; fused.len()];
        let mut taken = vec![false; self.previous.len()];
        for (_, i, p) in candidates {
            if label[i].is_none() && !taken[p] {
                label[i] = Some(self.previous[p].0);
                taken[p] = true;
            }
        }
        let mut next_index = 0;
        for (f, l) in fused.iter_mut().zip(label) {
            f.track.label = l.unwrap_or_else(|| {
                next_index += 1;
                Label::new(scan, next_index - 1)
            });
        }
        self.previous = fused.iter().map(|f| (f.track.label, f.sources.clone())).collect();
    }
}
