//! When a fusion node fuses fusion instant `t_i`, for sensors on their own
//! clocks (docs/math.md section 18): the pure policy, with the wall clock
//! passed in (no clock, no I/O), so that every case is a unit test.
//!
//! Inputs publish posteriors at their own scan times `τ`. Instant `t_i` is
//! fused from every input's latest posterior with `τ ≤ t_i` (the fold
//! predicts it to `t_i`). It is *due*
//!
//! - when every input has published a posterior with `τ ≥ t_i` (so the one
//!   at or before `t_i` is final: inputs are forward in time), or
//! - when its deadline has passed: `t_i`'s own time on the network's clock
//!   plus `deadline`. The network's clock is the only anchor, so no input's
//!   message, early, forged or in a burst, can move the schedule.
//!
//! An unpaced network ([`InstantScheduler::unpaced`]: sensors fed by their
//! producers, which set the pace) has no clock to anchor to: there the
//! deadline runs from the moment `t_i` is the next instant and two inputs
//! (the one, for a one-input node) have passed it, so a single input
//! running ahead cannot start it either.
//!
//! Instants are fused in order. A posterior older than one already taken
//! from its input is refused as not forward; one that arrives after its
//! instant was fused is kept for the next instant (it is then that input's
//! latest); an input that publishes twice before an instant is taken at its
//! latest. What is stored is bounded: per input the latest posterior at or
//! before the next instant and at most `window` after it.
//!
//! With a tolerance ε (`fusion.tolerance`, [`InstantScheduler::tolerant`])
//! every "at or before t_i" above reads "at or before t_i + ε", and the
//! deadline runs from t_i + ε: a posterior stamped just after the instant
//! (a jittered scan) is taken for it.

use std::collections::VecDeque;
use std::time::Duration;

/// What [`InstantScheduler::accept`] did with a posterior.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Taken {
    /// Kept for the instants it can serve.
    Stored,
    /// Not after the last posterior of this input: dropped.
    NotForward,
    /// More than `window` posteriors of this input after the next instant,
    /// or a time that is not finite: dropped.
    OutOfWindow,
}

/// An instant ready to fuse: each input's latest posterior at or before it.
#[derive(Clone, Debug, PartialEq)]
pub struct ReadyInstant<M> {
    /// Its index `i` and time `t_i` (s).
    pub index: u32,
    pub time: f64,
    /// `(input index, posterior time τ, message)`, in input order; an input
    /// with nothing at or before `t_i` (plus the tolerance) is absent.
    pub latest: Vec<(usize, f64, M)>,
    /// Whether every input had published at or after `t_i` (false: its
    /// deadline passed).
    pub complete: bool,
}

/// The scheduling state of one fusion node at instants. Wall times are
/// durations since an origin the caller picks once; scenario times are
/// seconds.
#[derive(Clone, Debug)]
pub struct InstantScheduler<M> {
    instants: Vec<f64>,
    next: usize,
    /// Instant time 0 on the wall clock, and wall time per scenario second.
    origin: Duration,
    per_second: Duration,
    deadline: Duration,
    /// Whether deadlines are anchored to the network's clock (else to the
    /// inputs, `started`).
    paced: bool,
    /// Unpaced: when the next instant's deadline began to run.
    started: Option<Duration>,
    window: usize,
    /// ε (s): how long after an instant a posterior may be and serve it.
    tolerance: f64,
    /// Per input: its posteriors in time order, the first possibly at or
    /// before the next instant and the rest after it.
    held: Vec<VecDeque<(f64, M)>>,
    last: Vec<Option<f64>>,
}

impl<M: Clone> InstantScheduler<M> {
    /// A node with `inputs` inputs fusing at `instants` (s, increasing);
    /// time `0` is at `origin` on the wall clock and a scenario second
    /// lasts `per_second` there; each instant waits `deadline` past its
    /// wall time; at most `window` (at least 1) posteriors per input are
    /// kept ahead of the next instant.
    pub fn new(
        inputs: usize,
        instants: Vec<f64>,
        origin: Duration,
        per_second: Duration,
        deadline: Duration,
        window: usize,
    ) -> Self {
        Self {
            instants,
            next: 0,
            origin,
            per_second,
            deadline,
            paced: true,
            started: None,
            window: window.max(1),
            tolerance: 0.0,
            held: vec![VecDeque::new(); inputs],
            last: vec![None; inputs],
        }
    }

    /// The scheduler with a tolerance of `epsilon` s (at least 0): a
    /// posterior up to `epsilon` after an instant serves it.
    #[must_use]
    pub fn tolerant(mut self, epsilon: f64) -> Self {
        self.tolerance = epsilon.max(0.0);
        self
    }

    /// The scheduler of an unpaced network: `origin` and `per_second` are
    /// not used, and each instant's deadline runs from the moment it is the
    /// next one and two inputs (one for a one-input node) have passed it.
    #[must_use]
    pub fn unpaced(mut self) -> Self {
        self.paced = false;
        self
    }

    /// Instant `i`'s cut: the latest time a posterior may have to serve it.
    fn cut(&self, i: usize) -> f64 {
        self.instants[i] + self.tolerance
    }

    /// The next instant to fuse, `(index, time)`.
    pub fn next_instant(&self) -> Option<(u32, f64)> {
        let t = *self.instants.get(self.next)?;
        Some((self.next as u32, t))
    }

    /// Whether every instant was fused.
    pub fn finished(&self) -> bool {
        self.next >= self.instants.len()
    }

    /// The wall time by which the next instant is fused whatever has
    /// arrived: `deadline` past its cut on the network's clock, or (unpaced)
    /// past the moment its deadline began to run; None: not yet begun.
    fn deadline_of_next(&self) -> Option<Duration> {
        if self.paced {
            let t = self.cut(self.next).max(0.0);
            Some(self.origin + self.per_second.mul_f64(t) + self.deadline)
        } else {
            self.started.map(|s| s + self.deadline)
        }
    }

    /// Unpaced: starts the next instant's deadline at `now` once two inputs
    /// (one for a one-input node) have passed it.
    fn arm(&mut self, now: Duration) {
        if self.paced || self.started.is_some() || self.finished() {
            return;
        }
        let t = self.cut(self.next);
        let passed = (0..self.held.len()).filter(|&i| self.passed(i, t)).count();
        if passed >= self.held.len().min(2) {
            self.started = Some(now);
        }
    }

    /// Takes input `input`'s posterior of scenario time `time`, received at
    /// wall time `now`.
    pub fn accept(&mut self, input: usize, time: f64, message: M, now: Duration) -> Taken {
        debug_assert!(input < self.held.len(), "input {input} of {}", self.held.len());
        if !time.is_finite() {
            return Taken::OutOfWindow;
        }
        if self.last[input].is_some_and(|last| time <= last) {
            return Taken::NotForward;
        }
        let next = if self.finished() {
            f64::INFINITY
        } else {
            self.cut(self.next)
        };
        let queue = &mut self.held[input];
        let ahead = queue.iter().filter(|(t, _)| *t > next).count();
        if time > next && ahead >= self.window {
            return Taken::OutOfWindow;
        }
        self.last[input] = Some(time);
        queue.push_back((time, message));
        // Only the latest at or before the next instant can still be used.
        while queue.len() > 1 && queue[1].0 <= next {
            queue.pop_front();
        }
        self.arm(now);
        Taken::Stored
    }

    /// Whether input `input` has published at or after `t`.
    fn passed(&self, input: usize, t: f64) -> bool {
        self.last[input].is_some_and(|last| last >= t)
    }

    /// How long the caller may block before [`due`](Self::due) can change
    /// without a new message.
    pub fn wait_time(&self, now: Duration) -> Duration {
        if self.finished() {
            return Duration::ZERO;
        }
        self.deadline_of_next().map_or(Duration::MAX, |d| d.saturating_sub(now))
    }

    /// The next instant, if every input has passed it or its deadline has
    /// passed at `now`. Call until it returns None: several may be due.
    pub fn due(&mut self, now: Duration) -> Option<ReadyInstant<M>> {
        let time = *self.instants.get(self.next)?;
        let t = self.cut(self.next);
        let complete = (0..self.held.len()).all(|i| self.passed(i, t));
        if !complete && self.deadline_of_next().is_none_or(|d| now < d) {
            return None;
        }
        let latest = self
            .held
            .iter_mut()
            .enumerate()
            .filter_map(|(i, queue)| {
                while queue.len() > 1 && queue[1].0 <= t {
                    queue.pop_front();
                }
                let (tau, m) = queue.front().filter(|(tau, _)| *tau <= t)?;
                Some((i, *tau, m.clone()))
            })
            .collect();
        let index = self.next as u32;
        self.next += 1;
        self.started = None;
        self.arm(now);
        Some(ReadyInstant {
            index,
            time,
            latest,
            complete,
        })
    }

    /// Moves on to instant `index` without fusing those before it (a
    /// restarted node resuming after its last published instant).
    pub fn skip_to(&mut self, index: u32) {
        let next = self.next.max(index as usize).min(self.instants.len());
        if next != self.next {
            self.started = None;
        }
        self.next = next;
    }
}
