//! When a fusion node fuses scan k: the pure scheduling policy of
//! `fusion-node`, with time passed in (no clock, no I/O), so that every case
//! can be driven by a test in microseconds.
//!
//! Scans are fused in order. Scan k is *due* when every input has sent it,
//! or when the deadline has passed since the wait for it started. The wait
//! never starts before scan k − 1 was fused (so that a burst of early scans
//! from one input cannot use up the deadlines of the scans behind it), and
//! no single input's message for a later scan can start it early:
//!
//! Unpaced, the deadline is for inputs that are gone, not for slow ones: a
//! scan is not fused without an input that is alive (the caller says so,
//! [`Scheduler::set_alive`]), delivered scan k − 1 and has not gone past k,
//! so an unpaced network runs as fast as its slowest live node. An input
//! that never sent a scan, stopped at an earlier one, skipped k, or whose
//! process is gone is waited for only up to the deadline.
//!
//! - unpaced, it starts at the first message for scan k itself, or once
//!   two inputs (the input, for a one-input node) have gone past k: so a
//!   scan nobody sent cannot stall the node, but one early or forged
//!   message for scan 60 does not make the node fuse scans 15–59 as empty
//!   one deadline after another (nor a forged one before scan 0). Unpaced
//!   sensors never skip a scan, so a live input always sends scan k. A
//!   paced node started without its network's scan-0 time (by hand,
//!   without `--epoch-ms`; `launch` always gives it) follows this rule too:
//!   there, one live input of two that skips a scan, beside one that never
//!   spoke, holds that scan until another input passes it;
//! - paced ([`Scheduler::paced`]), at the first message of any scan at or
//!   after k (a live input may skip a scan), but never before scan k is due
//!   on the network's own clock (scan 0's time plus k periods), so no
//!   message can move the schedule ahead of it.
//!
//! What is stored is bounded: an input's scans must increase (a repeat or an
//! older scan is refused, so a replay or a second publisher under the same
//! name cannot overwrite what arrived), and only scans within `window` of
//! the next one to fuse are kept (a scan number from the far future cannot
//! occupy the store). With forward-only inputs that is at most `window`
//! messages per input.

use std::collections::BTreeMap;
use std::time::Duration;

/// What [`Scheduler::accept`] did with a message.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Accepted {
    /// Kept for its scan.
    Stored,
    /// Its scan was already fused: dropped.
    Late,
    /// Not after the last scan this input sent: dropped.
    NotForward,
    /// Too far ahead of the next scan to fuse: dropped.
    OutOfWindow,
}

/// A scan ready to fuse: the messages that arrived, by input index.
#[derive(Clone, Debug, PartialEq)]
pub struct ReadyScan<M> {
    pub scan: u32,
    /// `(input index, message)`, in input order.
    pub arrived: Vec<(usize, M)>,
    /// Whether every input sent it (false: its deadline passed).
    pub complete: bool,
}

/// The scheduling state of one fusion node. Times are durations since an
/// origin the caller picks once (a monotonic clock's start, or zero in tests).
#[derive(Clone, Debug)]
pub struct Scheduler<M> {
    inputs: usize,
    scans: u32,
    deadline: Duration,
    /// Scans `next..next + window` are accepted.
    window: u32,
    /// The last scan accepted from each input.
    last: Vec<Option<u32>>,
    /// The next scan to fuse.
    next: u32,
    /// When the node turned to `next` (scan `next − 1` was fused).
    turned_at: Duration,
    pending: BTreeMap<u32, BTreeMap<usize, M>>,
    first_arrival: BTreeMap<u32, Duration>,
    /// Per input, when it was first seen past `next` since the node turned
    /// to it: a message for a later scan, stored or refused as beyond the
    /// window (an input that outran the node must not make it idle for
    /// ever).
    past: Vec<Option<Duration>>,
    /// Paced: scan 0's due time (ms after the origin, negative if before)
    /// and the period (ms).
    clock: Option<(i64, u64)>,
    /// Per input, whether its sender is alive (unpaced only: see the module doc).
    alive: Vec<bool>,
}

impl<M> Scheduler<M> {
    /// A node with `inputs` inputs that fuses scans `0..scans`, waiting at
    /// most `deadline` per scan and keeping scans up to `window` ahead
    /// (at least 1); `now` is the time it starts.
    pub fn new(inputs: usize, scans: u32, deadline: Duration, window: u32, now: Duration) -> Self {
        Self {
            inputs,
            scans,
            deadline,
            window: window.max(1),
            last: vec![None; inputs],
            next: 0,
            turned_at: now,
            pending: BTreeMap::new(),
            first_arrival: BTreeMap::new(),
            past: vec![None; inputs],
            clock: None,
            alive: vec![false; inputs],
        }
    }

    /// A paced network's clock: scan k is due `scan0_ms + k · period_ms`
    /// after the origin (scan0_ms negative: before it), and no wait starts
    /// before its scan is due.
    #[must_use]
    pub fn paced(mut self, scan0_ms: i64, period_ms: u64) -> Self {
        self.clock = Some((scan0_ms, period_ms));
        self
    }

    /// Whether input `input`'s sender is alive now (unpaced: a live input
    /// that is delivering every scan holds a scan past its deadline).
    pub fn set_alive(&mut self, input: usize, alive: bool) {
        if let Some(a) = self.alive.get_mut(input) {
            *a = alive;
        }
    }

    /// Unpaced: whether the next scan waits past its deadline for a live
    /// input that delivered the scan before it and has not gone past it.
    pub fn held(&self) -> bool {
        let Some(previous) = self.next.checked_sub(1).filter(|_| self.clock.is_none()) else {
            return false;
        };
        let sent = self.pending.get(&self.next);
        (0..self.inputs)
            .any(|i| self.alive[i] && self.last[i] == Some(previous) && !sent.is_some_and(|m| m.contains_key(&i)))
    }

    /// When scan k is due on the network's clock (paced only).
    fn due_on_clock(&self, k: u32) -> Option<Duration> {
        let (scan0, period) = self.clock?;
        let at = i128::from(scan0) + i128::from(k) * i128::from(period);
        Some(Duration::from_millis(u64::try_from(at.max(0)).unwrap_or(u64::MAX)))
    }

    /// Turned to `next` at `now`: who is already past it.
    fn turned(&mut self, now: Duration) {
        self.turned_at = now;
        let next = self.next;
        for (past, last) in self.past.iter_mut().zip(&self.last) {
            *past = last.filter(|&l| l > next).map(|_| now);
        }
    }

    /// The next scan to fuse.
    pub fn next_scan(&self) -> u32 {
        self.next
    }

    /// Whether the next scan is partly in: some of its inputs sent it, and
    /// not all.
    pub fn partly_in(&self) -> bool {
        self.pending
            .get(&self.next)
            .is_some_and(|m| !m.is_empty() && m.len() < self.inputs)
    }

    /// What input `input` sent for `scan`, while it waits to be fused.
    pub fn message(&self, scan: u32, input: usize) -> Option<&M> {
        self.pending.get(&scan)?.get(&input)
    }

    /// Whether every scan was fused.
    pub fn finished(&self) -> bool {
        self.next >= self.scans
    }

    /// Moves on to `scan` without fusing the scans before it (a restarted
    /// node resuming after the last scan it published, or at the scan that
    /// is due); what is stored for them is dropped.
    pub fn skip_to(&mut self, scan: u32, now: Duration) {
        if scan > self.next {
            self.next = scan;
            self.pending = self.pending.split_off(&scan);
            self.first_arrival = self.first_arrival.split_off(&scan);
            self.turned(now);
        }
    }

    /// Takes `message` of `scan` from input `input` (an index below the
    /// number of inputs), received at `now`.
    pub fn accept(&mut self, input: usize, scan: u32, message: M, now: Duration) -> Accepted {
        debug_assert!(input < self.inputs, "input {input} of {}", self.inputs);
        if self.last[input].is_some_and(|last| scan <= last) {
            return Accepted::NotForward;
        }
        if scan < self.next {
            return Accepted::Late;
        }
        if scan >= self.scans {
            return Accepted::OutOfWindow;
        }
        if scan > self.next {
            self.past[input].get_or_insert(now);
        }
        if scan - self.next >= self.window {
            return Accepted::OutOfWindow;
        }
        self.last[input] = Some(scan);
        self.pending.entry(scan).or_default().insert(input, message);
        self.first_arrival.entry(scan).or_insert(now);
        Accepted::Stored
    }

    /// When the wait for the next scan started, if it has (module doc).
    fn wait_start(&self) -> Option<Duration> {
        let started = match self.due_on_clock(self.next) {
            Some(due) => self
                .first_arrival
                .range(self.next..)
                .map(|(_, t)| *t)
                .chain(self.past.iter().flatten().copied())
                .min()
                .map(|t| t.max(due)),
            None => {
                let mut past: Vec<Duration> = self.past.iter().flatten().copied().collect();
                past.sort_unstable();
                let crowd = past.get(self.inputs.min(2) - 1).copied();
                self.first_arrival
                    .get(&self.next)
                    .copied()
                    .into_iter()
                    .chain(crowd)
                    .min()
            }
        };
        started.map(|t| t.max(self.turned_at))
    }

    /// How long the caller may block before [`due`](Self::due) can change
    /// without a new message: the rest of the next scan's deadline, or None
    /// when no message is pending (wait for one).
    pub fn wait_time(&self, now: Duration) -> Option<Duration> {
        let left = self
            .wait_start()
            .map(|t0| self.deadline.saturating_sub(now.saturating_sub(t0)));
        // Held for a live input: only its message (or its death) moves on.
        left.filter(|left| !(left.is_zero() && self.held()))
    }

    /// The next scan, removed from the store, if it is complete or its
    /// deadline has passed at `now`. Call until it returns None: several
    /// scans may be due at once.
    pub fn due(&mut self, now: Duration) -> Option<ReadyScan<M>> {
        if self.finished() {
            return None;
        }
        let complete = self.pending.get(&self.next).is_some_and(|m| m.len() == self.inputs);
        let expired = self
            .wait_start()
            .is_some_and(|t0| now.saturating_sub(t0) >= self.deadline)
            && !self.held();
        if !(complete || expired) {
            return None;
        }
        let scan = self.next;
        let arrived = self.pending.remove(&scan).unwrap_or_default().into_iter().collect();
        self.first_arrival.remove(&scan);
        self.next += 1;
        self.turned(now);
        Some(ReadyScan {
            scan,
            arrived,
            complete,
        })
    }
}
