//! The fusion node's scheduler at fusion instants (sensors on their own
//! clocks), driven with an injected wall clock: every input on time, a
//! burst, a slow input, a stalled one, a clock step, a late posterior, two
//! posteriors within one instant, and the bounds on what is kept. Instants
//! every 1 s of scenario time, one scenario second 100 ms of wall time,
//! deadline 50 ms; messages are `(input, τ)` so tests see what was taken.

use std::time::Duration;

use labelfuse_daemon::instants::{InstantScheduler, ReadyInstant, Taken};

type Msg = (usize, f64);

fn ms(t: u64) -> Duration {
    Duration::from_millis(t)
}

/// `inputs` inputs, instants 0, 1, …, n − 1 s.
fn scheduler(inputs: usize, n: u32) -> InstantScheduler<Msg> {
    let instants = (0..n).map(f64::from).collect();
    InstantScheduler::new(inputs, instants, ms(0), ms(100), ms(50), 8)
}

fn send(s: &mut InstantScheduler<Msg>, input: usize, tau: f64) -> Taken {
    send_at(s, input, tau, ms(0))
}

/// [`send`], received at wall time `now` (what an unpaced node goes by).
fn send_at(s: &mut InstantScheduler<Msg>, input: usize, tau: f64, now: Duration) -> Taken {
    s.accept(input, tau, (input, tau), now)
}

/// `(input, τ)` of each input taken.
fn taken(ready: &ReadyInstant<Msg>) -> Vec<(usize, f64)> {
    ready
        .latest
        .iter()
        .map(|(i, tau, m)| {
            assert_eq!((*i, *tau), *m, "the message is the one of that input and time");
            (*i, *tau)
        })
        .collect()
}

#[test]
fn an_instant_is_due_once_every_input_has_passed_it() {
    let mut s = scheduler(2, 3);
    send(&mut s, 0, 0.0);
    send(&mut s, 1, -0.2);
    assert!(s.due(ms(0)).is_none(), "input 1 may still publish at or before 0");
    assert_eq!(s.wait_time(ms(10)), ms(40), "until instant 0's deadline");
    send(&mut s, 1, 0.3);
    let r = s.due(ms(30)).expect("both passed 0");
    assert_eq!((r.index, r.time, r.complete), (0, 0.0, true));
    assert_eq!(
        taken(&r),
        vec![(0, 0.0), (1, -0.2)],
        "a posterior exactly at the instant is taken"
    );
    assert!(s.due(ms(30)).is_none(), "instant 1 waits for input 0");
}

#[test]
fn a_burst_of_one_input_is_taken_at_its_latest_and_does_not_move_the_schedule() {
    let mut s = scheduler(2, 4);
    for tau in [0.1, 0.3, 0.5, 0.7, 0.9, 1.1, 1.3, 2.5] {
        assert_eq!(send(&mut s, 0, tau), Taken::Stored);
    }
    // Input 1 is silent: nothing before instant 0's deadline (50 ms), and
    // instant 1 is not fused before its own (150 ms) for all input 0 sent.
    assert!(s.due(ms(49)).is_none());
    let r0 = s.due(ms(50)).expect("deadline");
    assert_eq!((r0.index, r0.complete, taken(&r0)), (0, false, vec![]));
    assert!(s.due(ms(149)).is_none());
    let r1 = s.due(ms(150)).expect("deadline of instant 1");
    assert_eq!(taken(&r1), vec![(0, 0.9)], "the latest of the burst at or before 1 s");
    let r2 = s.due(ms(250)).expect("deadline of instant 2");
    assert_eq!(taken(&r2), vec![(0, 1.3)]);
}

#[test]
fn a_slow_input_is_used_at_every_instant_until_its_next_posterior() {
    // Input 1 scans every 1.3 s from 0.45 s.
    let mut s = scheduler(2, 4);
    // Each posterior reaches the node before the instant after its own
    // has passed (a scan in flight a moment).
    let mut slow = [0.45, 1.75, 3.05, 4.35].into_iter().peekable();
    let mut taken_slow = Vec::new();
    for k in 0..4u32 {
        let t = f64::from(k);
        send(&mut s, 0, t);
        while let Some(tau) = slow.next_if(|&tau| tau < t + 1.31) {
            send(&mut s, 1, tau);
        }
        let r = s.due(ms(100 * u64::from(k) + 10)).expect("both passed");
        assert!(r.complete);
        taken_slow.push(taken(&r).iter().find(|(i, _)| *i == 1).map(|(_, tau)| *tau));
    }
    assert_eq!(taken_slow, vec![None, Some(0.45), Some(1.75), Some(1.75)]);
}

#[test]
fn a_stalled_input_is_fused_without_at_each_deadline_and_picked_up_when_it_returns() {
    let mut s = scheduler(2, 6);
    send(&mut s, 1, 0.0);
    for k in 0..6u32 {
        send(&mut s, 0, f64::from(k));
    }
    let r0 = s.due(ms(1)).expect("both at 0");
    assert!(r0.complete);
    // Input 1 stalls after 0 s: each later instant waits its deadline and
    // takes input 1's last posterior (the fold decides on its age).
    assert!(s.due(ms(149)).is_none());
    let r1 = s.due(ms(150)).expect("deadline");
    assert_eq!((r1.complete, taken(&r1)), (false, vec![(0, 1.0), (1, 0.0)]));
    // Its next posterior is of 2.4 s: it has passed instant 2, whose
    // latest from it is still that of 0 s, so instant 2 is due at once.
    send(&mut s, 1, 2.4);
    let r2 = s.due(ms(201)).expect("both past 2 s");
    assert_eq!((r2.complete, taken(&r2)), (true, vec![(0, 2.0), (1, 0.0)]));
    assert!(s.due(ms(301)).is_none(), "instant 3 waits for input 1 to pass 3 s");
    send(&mut s, 1, 3.1);
    let r3 = s.due(ms(301)).expect("both past 3 s");
    assert_eq!((r3.complete, taken(&r3)), (true, vec![(0, 3.0), (1, 2.4)]));
}

#[test]
fn a_clock_step_fuses_every_instant_it_passed_in_order() {
    let mut s = scheduler(2, 5);
    for tau in [0.0, 1.0, 2.0] {
        send(&mut s, 0, tau);
    }
    send(&mut s, 1, 0.5);
    // The wall clock steps from 0 to 10 s (a paused machine, a clock step):
    // every instant is past its deadline; they come out in order, each with
    // what it would have had.
    let steps: Vec<(u32, Vec<(usize, f64)>)> = std::iter::from_fn(|| s.due(ms(10_000)))
        .map(|r| (r.index, taken(&r)))
        .collect();
    assert_eq!(
        steps,
        vec![
            (0, vec![(0, 0.0)]),
            (1, vec![(0, 1.0), (1, 0.5)]),
            (2, vec![(0, 2.0), (1, 0.5)]),
            (3, vec![(0, 2.0), (1, 0.5)]),
            (4, vec![(0, 2.0), (1, 0.5)]),
        ]
    );
    assert!(s.finished());
    assert_eq!(s.wait_time(ms(10_000)), Duration::ZERO);
}

#[test]
fn a_posterior_arriving_after_its_instant_is_used_at_the_next() {
    let mut s = scheduler(2, 3);
    send(&mut s, 0, 0.0);
    send(&mut s, 0, 1.0);
    let r0 = s.due(ms(50)).expect("deadline");
    assert_eq!(taken(&r0), vec![(0, 0.0)]);
    // Input 1's scan of 0.0 s comes in late, after instant 0 was fused.
    assert_eq!(send(&mut s, 1, 0.0), Taken::Stored);
    send(&mut s, 1, 1.2);
    let r1 = s.due(ms(60)).expect("both past 1 s");
    assert_eq!(taken(&r1), vec![(0, 1.0), (1, 0.0)]);
}

#[test]
fn two_posteriors_within_one_instant_are_taken_at_the_latest() {
    let mut s = scheduler(1, 2);
    send(&mut s, 0, 0.1);
    send(&mut s, 0, 0.6);
    send(&mut s, 0, 0.9);
    send(&mut s, 0, 1.0);
    let r0 = s.due(ms(50)).expect("deadline of instant 0");
    assert_eq!(taken(&r0), vec![]);
    let r1 = s.due(ms(60)).expect("passed 1 s");
    assert_eq!(taken(&r1), vec![(0, 1.0)], "0.1, 0.6 and 0.9 were superseded");
}

#[test]
fn backward_repeated_non_finite_and_far_posteriors_are_refused() {
    let mut s = scheduler(1, 100);
    assert_eq!(send(&mut s, 0, 1.0), Taken::Stored);
    assert_eq!(send(&mut s, 0, 1.0), Taken::NotForward, "a repeat");
    assert_eq!(send(&mut s, 0, 0.5), Taken::NotForward, "backwards");
    assert_eq!(send(&mut s, 0, f64::NAN), Taken::OutOfWindow);
    for k in 2..9 {
        assert_eq!(send(&mut s, 0, f64::from(k)), Taken::Stored);
    }
    assert_eq!(
        send(&mut s, 0, 50.0),
        Taken::OutOfWindow,
        "a ninth one ahead of instant 0"
    );
}

/// With a tolerance of 0.1 s, a posterior up to 0.1 s after an instant
/// serves it: the instant waits until every input has passed t + 0.1 (or
/// its deadline, 50 ms past t + 0.1 on the wall clock), takes each input's
/// latest at or before t + 0.1, and is still fused at t.
#[test]
fn with_a_tolerance_a_posterior_just_after_the_instant_serves_it() {
    let messages = [(0, 0.5), (1, 0.98), (0, 1.02), (1, 1.05), (0, 1.5), (1, 1.3)];
    let mut s = scheduler(2, 3).tolerant(0.1);
    for &(i, tau) in &messages[..2] {
        send(&mut s, i, tau);
    }
    let r0 = s.due(ms(0)).expect("both passed 0.1");
    assert_eq!((r0.index, r0.time, r0.complete), (0, 0.0, true));
    assert!(taken(&r0).is_empty(), "nothing at or before 0.1");
    send(&mut s, 0, 1.02);
    assert!(s.due(ms(100)).is_none(), "input 1 may still publish before 1.1");
    send(&mut s, 1, 1.05);
    assert!(s.due(ms(105)).is_none(), "nobody has passed 1.1 yet");
    assert_eq!(s.wait_time(ms(150)), ms(10), "the deadline is 50 ms past 1.1 s");
    send(&mut s, 0, 1.5);
    assert!(s.due(ms(150)).is_none(), "input 1 has not passed 1.1");
    send(&mut s, 1, 1.3);
    let r1 = s.due(ms(151)).expect("both passed 1.1");
    assert_eq!((r1.index, r1.time, r1.complete), (1, 1.0, true));
    assert_eq!(taken(&r1), vec![(0, 1.02), (1, 1.05)], "the posteriors just after 1 s");
    // Without the tolerance the same messages give the ones before 1 s.
    let mut plain = scheduler(2, 3);
    for (i, tau) in messages {
        send(&mut plain, i, tau);
    }
    plain.due(ms(150)).expect("instant 0");
    let r = plain.due(ms(150)).expect("instant 1");
    assert_eq!(taken(&r), vec![(0, 0.5), (1, 0.98)]);
}

/// Unpaced (sensors fed by their producers): no instant has a deadline on a
/// clock; instant t's runs from the moment two inputs have passed it, so a
/// burst of one input moves nothing, and a stalled third input holds each
/// instant only `deadline` past the second input's arrival.
#[test]
fn unpaced_an_instant_s_deadline_runs_from_the_second_input_past_it() {
    let mut s = scheduler(3, 4).unpaced();
    // Input 0 far ahead: one input past every instant starts nothing.
    for tau in [0.0, 1.0, 2.0, 3.0] {
        send_at(&mut s, 0, tau, ms(5));
    }
    assert_eq!(s.wait_time(ms(10)), Duration::MAX, "no deadline is running");
    assert!(s.due(ms(10_000)).is_none(), "no clock: nothing is ever late by itself");
    // Input 1 passes instant 0 at 10 s of wall time: its deadline runs.
    send_at(&mut s, 1, 0.2, ms(10_000));
    assert_eq!(s.wait_time(ms(10_020)), ms(30));
    assert!(s.due(ms(10_049)).is_none());
    let r0 = s.due(ms(10_050)).expect("the deadline from input 1's arrival");
    assert_eq!((r0.index, r0.complete, taken(&r0)), (0, false, vec![(0, 0.0)]));
    // Instant 1: input 1 passes it at 10.05 s; its deadline runs from then.
    send_at(&mut s, 1, 1.4, ms(10_050));
    assert!(s.due(ms(10_099)).is_none());
    let r1 = s.due(ms(10_100)).expect("deadline");
    assert_eq!(taken(&r1), vec![(0, 1.0), (1, 0.2)]);
    // Input 2 comes back: instant 2 is due once every input has passed it,
    // at once, whatever the wall time.
    send_at(&mut s, 1, 2.0, ms(20_000));
    send_at(&mut s, 2, 2.5, ms(20_001));
    let r2 = s.due(ms(20_001)).expect("all three past 2 s");
    assert_eq!((r2.complete, taken(&r2)), (true, vec![(0, 2.0), (1, 2.0)]));
}

/// Unpaced with one input: each instant is fused once that input has passed
/// it, never by a deadline.
#[test]
fn unpaced_a_one_input_node_fuses_each_instant_once_its_input_passed_it() {
    let mut s = scheduler(1, 3).unpaced();
    assert!(s.due(ms(1_000_000)).is_none());
    send_at(&mut s, 0, 0.6, ms(1));
    let r0 = s.due(ms(1)).expect("passed 0");
    assert_eq!((r0.complete, taken(&r0)), (true, vec![]));
    assert!(s.due(ms(1_000_000)).is_none(), "instant 1 waits for its input");
    send_at(&mut s, 0, 1.0, ms(2));
    assert_eq!(taken(&s.due(ms(2)).expect("at 1 s")), vec![(0, 1.0)]);
}
