//! The fusion node's scheduler, driven with an injected clock through every
//! case the process tests cover (all inputs on time, one late, one dead, a
//! restart, a burst of early scans, deadline chaining), and the fusion of a
//! ready scan. Times are milliseconds since the node started.

use std::time::Duration;

use approx::assert_relative_eq;
use labelfuse::fusion::gci::fuse_tracks;
use labelfuse::fusion::{ConsensusLabels, FusionParams};
use labelfuse::numerics::gaussian::Mixture;
use labelfuse::types::{FusedTrack, Label, Source, Track};
use labelfuse_daemon::fusion_node::{Arrival, FusionInput, Prefold, fuse_prefolded, fuse_ready};
use labelfuse_daemon::scheduler::{Accepted, ReadyScan, Scheduler};
use labelfuse_daemon::wire::SenderKind;
use nalgebra::{Matrix4, Vector4};

fn ms(t: u64) -> Duration {
    Duration::from_millis(t)
}

/// A scheduler of `inputs` inputs over `scans` scans, deadline `deadline` ms,
/// started at 0. Messages are `(input, scan)` so tests can see who arrived.
fn scheduler(inputs: usize, scans: u32, deadline: u64) -> Scheduler<(usize, u32)> {
    Scheduler::new(inputs, scans, ms(deadline), 16, ms(0))
}

fn send(s: &mut Scheduler<(usize, u32)>, input: usize, scan: u32, t: u64) -> Accepted {
    s.accept(input, scan, (input, scan), ms(t))
}

fn inputs_of(ready: &ReadyScan<(usize, u32)>) -> Vec<usize> {
    ready.arrived.iter().map(|(i, _)| *i).collect()
}

#[test]
fn all_inputs_on_time_fuse_each_scan_when_the_last_arrives() {
    let mut s = scheduler(3, 5, 500);
    assert_eq!(s.wait_time(ms(0)), None, "nothing pending: wait for a message");
    for k in 0..5u32 {
        let t = 100 * k as u64;
        send(&mut s, 0, k, t);
        send(&mut s, 2, k, t + 1);
        assert_eq!(s.due(ms(t + 1)), None, "scan {k} waits for input 1");
        assert_eq!(s.wait_time(ms(t + 1)), Some(ms(499)));
        send(&mut s, 1, k, t + 2);
        let ready = s.due(ms(t + 2)).expect("complete");
        assert_eq!(
            (ready.scan, ready.complete, inputs_of(&ready)),
            (k, true, vec![0, 1, 2])
        );
        assert_eq!(s.due(ms(t + 2)), None);
    }
    assert!(s.finished());
}

/// A node polls for the rest of a scan only while the scan is partly in:
/// not before its first message, not once it is complete, not for a later
/// scan's messages.
#[test]
fn a_scan_is_partly_in_between_its_first_and_last_message() {
    let mut s = scheduler(3, 3, 500);
    assert!(!s.partly_in(), "nothing has arrived");
    send(&mut s, 1, 1, 0);
    assert!(!s.partly_in(), "only a later scan has begun");
    let mut s = scheduler(3, 3, 500);
    send(&mut s, 0, 0, 1);
    assert!(s.partly_in());
    send(&mut s, 2, 0, 2);
    assert!(s.partly_in());
    send(&mut s, 1, 0, 3);
    assert!(!s.partly_in(), "complete");
    s.due(ms(3)).expect("complete");
    assert!(!s.partly_in(), "scan 1 has not begun");
    send(&mut s, 1, 1, 4);
    assert!(s.partly_in());
}

#[test]
fn a_late_input_is_left_out_at_the_deadline_and_its_message_dropped() {
    let mut s = scheduler(3, 2, 500);
    send(&mut s, 0, 0, 10);
    send(&mut s, 1, 0, 20);
    assert_eq!(s.due(ms(509)), None, "the deadline runs from the first message");
    let ready = s.due(ms(510)).expect("deadline passed");
    assert_eq!((ready.complete, inputs_of(&ready)), (false, vec![0, 1]));
    assert_eq!(send(&mut s, 2, 0, 600), Accepted::Late);
    assert_eq!(s.next_scan(), 1);
}

#[test]
fn a_dead_input_costs_one_deadline_per_scan_and_never_stalls() {
    let mut s = scheduler(3, 4, 200);
    let mut fused_at = Vec::new();
    let mut t = 0;
    for k in 0..4u32 {
        send(&mut s, 0, k, t);
        send(&mut s, 1, k, t);
        // The shell blocks for wait_time, then asks again.
        let wake = t + s.wait_time(ms(t)).expect("pending").as_millis() as u64;
        let ready = s.due(ms(wake)).expect("due at the deadline");
        assert_eq!((ready.scan, ready.complete, inputs_of(&ready)), (k, false, vec![0, 1]));
        fused_at.push(wake);
        t = wake + 10;
    }
    assert_eq!(fused_at, vec![200, 410, 620, 830]);
    assert!(s.finished());
    assert_eq!(s.due(ms(10_000)), None);
}

#[test]
fn a_restarted_input_rejoins_at_the_scan_it_sends() {
    let mut s = scheduler(2, 12, 100);
    let mut complete = Vec::new();
    for k in 0..12u32 {
        let t = 1000 * k as u64;
        send(&mut s, 0, k, t);
        // Input 1 is down for scans 4..8 and comes back at scan 8.
        if !(4..8).contains(&k) {
            send(&mut s, 1, k, t + 5);
        }
        let ready = s.due(ms(t + 100)).expect("complete or expired");
        assert_eq!(ready.scan, k);
        complete.push(ready.complete);
    }
    let expected: Vec<bool> = (0..12).map(|k| !(4..8).contains(&k)).collect();
    assert_eq!(complete, expected);
}

#[test]
fn a_burst_of_early_scans_does_not_use_up_later_deadlines() {
    // Input 0 sends scans 0..8 at once; inputs 1 and 2 send scan k at 100 k ms.
    // Were the deadline counted from the first message of each scan, scans
    // 3.. would expire at 250 ms, before the other inputs send them.
    let mut s = scheduler(3, 8, 250);
    for k in 0..8 {
        send(&mut s, 0, k, 0);
    }
    for k in 0..8u32 {
        let t = 100 * k as u64;
        assert_eq!(s.due(ms(t)), None, "scan {k} must wait for inputs 1 and 2");
        send(&mut s, 1, k, t);
        send(&mut s, 2, k, t);
        let ready = s.due(ms(t)).expect("complete");
        assert_eq!((ready.scan, ready.complete), (k, true));
    }
}

#[test]
fn deadlines_chain_from_when_the_previous_scan_was_fused() {
    // Inputs 0 and 1 are ahead (scans 0..3 at t = 0); input 2 is dead.
    let mut s = scheduler(3, 3, 100);
    for k in 0..3 {
        send(&mut s, 0, k, 0);
        send(&mut s, 1, k, 0);
    }
    assert_eq!(s.due(ms(99)), None);
    assert_eq!(s.due(ms(100)).map(|r| r.scan), Some(0));
    assert_eq!(s.due(ms(100)), None, "scan 1's deadline starts when scan 0 was fused");
    assert_eq!(s.wait_time(ms(150)), Some(ms(50)));
    assert_eq!(s.due(ms(199)), None);
    assert_eq!(s.due(ms(200)).map(|r| r.scan), Some(1));
    assert_eq!(s.due(ms(300)).map(|r| r.scan), Some(2));
}

#[test]
fn a_scan_nobody_sent_is_fused_empty_at_the_deadline_of_a_later_one() {
    let mut s = scheduler(2, 3, 100);
    send(&mut s, 0, 0, 0);
    send(&mut s, 1, 0, 0);
    assert!(s.due(ms(0)).is_some_and(|r| r.complete));
    // Scan 1 never comes; scan 2 does. The wait for scan 1 starts once both
    // inputs have gone past it (the second at 60 ms).
    send(&mut s, 0, 2, 50);
    assert_eq!(
        s.wait_time(ms(55)),
        None,
        "one input past scan 1 does not start its wait"
    );
    send(&mut s, 1, 2, 60);
    assert_eq!(s.due(ms(159)), None);
    let empty = s.due(ms(160)).expect("scan 1 expired");
    assert_eq!((empty.scan, empty.complete, empty.arrived.len()), (1, false, 0));
    assert!(s.due(ms(160)).is_some_and(|r| r.scan == 2 && r.complete));
}

#[test]
fn an_input_only_moves_forward() {
    let mut s = scheduler(2, 10, 100);
    assert_eq!(send(&mut s, 0, 3, 0), Accepted::Stored);
    assert_eq!(send(&mut s, 0, 3, 1), Accepted::NotForward, "a repeat");
    assert_eq!(send(&mut s, 0, 1, 2), Accepted::NotForward, "an older scan");
    assert_eq!(send(&mut s, 1, 1, 3), Accepted::Stored, "another input is not affected");
    assert_eq!(send(&mut s, 0, 4, 4), Accepted::Stored);
}

#[test]
fn scans_outside_the_window_are_refused() {
    // A window of 16 scans past the next to fuse, and never past the last scan.
    let mut s = scheduler(2, 100, 100);
    assert_eq!(send(&mut s, 0, u32::MAX, 0), Accepted::OutOfWindow);
    assert_eq!(send(&mut s, 0, 100, 0), Accepted::OutOfWindow);
    assert_eq!(s.wait_time(ms(0)), None, "a scan past the run starts no deadline");
    assert_eq!(s.due(ms(1_000_000)), None, "nothing was fused");
    // The refused messages did not count as the inputs' last scans.
    assert_eq!(send(&mut s, 0, 0, 10), Accepted::Stored);
    assert_eq!(send(&mut s, 1, 15, 10), Accepted::Stored);
}

#[test]
fn inputs_that_outran_the_window_cannot_stall_the_node() {
    // Both inputs are 20 scans ahead and nothing is stored: each scan still
    // ends at one deadline from when both had gone past it (or from the
    // previous scan).
    let mut s = scheduler(2, 100, 100);
    assert_eq!(send(&mut s, 0, 20, 0), Accepted::OutOfWindow);
    assert_eq!(s.wait_time(ms(1)), None, "one input alone does not start the wait");
    assert_eq!(send(&mut s, 1, 20, 5), Accepted::OutOfWindow);
    assert_eq!(s.wait_time(ms(10)), Some(ms(95)));
    assert!(s.due(ms(105)).is_some_and(|r| r.scan == 0 && r.arrived.is_empty()));
    assert!(s.due(ms(150)).is_none(), "scan 1 waits its own deadline");
    assert_eq!(send(&mut s, 0, 21, 150), Accepted::OutOfWindow);
    assert_eq!(send(&mut s, 1, 21, 152), Accepted::OutOfWindow);
    assert!(s.due(ms(251)).is_none());
    assert!(s.due(ms(252)).is_some_and(|r| r.scan == 1));
}

/// One early (or forged) message for scan 60 from one input, unpaced: it
/// starts no wait, so the node does not fuse scan after scan as empty one
/// deadline apart (it used to, from scan 15 to 59); the next scan is fused
/// when the other inputs send it, one deadline after (the early input is
/// left out).
#[test]
fn one_early_message_does_not_make_the_node_race_ahead() {
    let mut s = scheduler(3, 65, 200);
    for k in 0..3u32 {
        for i in 0..3 {
            send(&mut s, i, k, 100 * u64::from(k));
        }
        assert!(s.due(ms(100 * u64::from(k))).is_some_and(|r| r.complete));
    }
    assert_eq!(send(&mut s, 1, 60, 250), Accepted::OutOfWindow);
    assert_eq!(s.wait_time(ms(260)), None, "no wait started");
    assert_eq!(s.due(ms(10_000)), None, "nothing fused by the early message alone");
    send(&mut s, 0, 3, 10_100);
    send(&mut s, 2, 3, 10_101);
    assert_eq!(s.due(ms(10_299)), None);
    let ready = s.due(ms(10_300)).expect("scan 3 at its deadline");
    assert_eq!((ready.scan, inputs_of(&ready)), (3, vec![0, 2]));
    // A one-input node: its input alone going past a scan starts the wait.
    let mut one = scheduler(1, 10, 100);
    send(&mut one, 0, 2, 0);
    assert_eq!(one.wait_time(ms(0)), Some(ms(100)));
}

/// Paced (scan k due at 100 k ms), an early message for a later scan from
/// one input cannot move the schedule: each scan's wait starts no earlier
/// than the scan is due, so scan 1 is fused at 100 + 50 ms, not one
/// deadline after scan 0 (at 100 ms, as the message alone used to make it),
/// and scan 2 at 250 ms.
#[test]
fn a_paced_schedule_is_anchored_to_the_networks_clock() {
    let mut s = scheduler(3, 20, 50).paced(0, 100);
    send(&mut s, 1, 10, 5);
    send(&mut s, 0, 0, 2);
    send(&mut s, 2, 0, 3);
    let first = s.due(ms(52)).expect("scan 0 at its deadline");
    assert_eq!((first.scan, inputs_of(&first)), (0, vec![0, 2]));
    assert_eq!(s.due(ms(149)), None);
    assert_eq!(s.due(ms(150)).map(|r| r.scan), Some(1));
    assert_eq!(s.due(ms(249)), None);
    assert_eq!(s.due(ms(250)).map(|r| r.scan), Some(2));
    // A restarted node whose scan 0 was long ago: the scans that are due
    // are not held back by the clock.
    let mut late = scheduler(2, 100, 50).paced(-10_000, 100);
    late.skip_to(100 - 1, ms(0));
    send(&mut late, 0, 99, 1);
    assert_eq!(late.due(ms(51)).map(|r| r.scan), Some(99));
}

/// Unpaced, a live input that delivers every scan is waited for however
/// slow it is (found from outside: a slow sensor was dropped at the
/// deadline in 34 of 65 scans); the deadline is for inputs that are gone,
/// never came, or skipped the scan.
#[test]
fn unpaced_a_live_slow_input_is_waited_for_and_a_dead_one_is_not() {
    let mut s = scheduler(3, 6, 50);
    for i in 0..3 {
        s.set_alive(i, true);
    }
    for i in 0..3 {
        send(&mut s, i, 0, 0);
    }
    assert!(s.due(ms(0)).expect("scan 0").complete);
    // Input 2 takes 400 ms per scan, eight deadlines.
    send(&mut s, 0, 1, 10);
    send(&mut s, 1, 1, 10);
    assert!(s.held());
    assert_eq!(s.due(ms(300)), None, "held for the live slow input");
    assert_eq!(s.wait_time(ms(300)), None, "only its message moves the node on");
    send(&mut s, 2, 1, 400);
    let ready = s.due(ms(400)).expect("scan 1");
    assert!(ready.complete, "{ready:?}");

    // Its process dies after scan 1: held until the caller sees it gone,
    // then the deadline (long passed) applies.
    send(&mut s, 0, 2, 410);
    send(&mut s, 1, 2, 410);
    assert_eq!(s.due(ms(900)), None);
    s.set_alive(2, false);
    let ready = s.due(ms(901)).expect("scan 2 once input 2 is gone");
    assert_eq!((ready.complete, inputs_of(&ready)), (false, vec![0, 1]));

    // Back, but it did not deliver scan 2: scan 3 waits one deadline only.
    s.set_alive(2, true);
    send(&mut s, 0, 3, 910);
    send(&mut s, 1, 3, 910);
    assert!(!s.held(), "input 2 did not deliver scan 2");
    assert!(s.due(ms(959)).is_none());
    assert_eq!(inputs_of(&s.due(ms(960)).expect("scan 3 at the deadline")), vec![0, 1]);

    // A live input that went past a scan cannot send it: not held.
    send(&mut s, 2, 4, 970);
    send(&mut s, 0, 4, 970);
    send(&mut s, 1, 4, 970);
    assert!(s.due(ms(970)).expect("scan 4").complete);
    send(&mut s, 0, 5, 980);
    send(&mut s, 1, 5, 980);
    send(&mut s, 2, 5, 980);
    assert!(s.due(ms(980)).expect("scan 5").complete);
    assert!(s.finished());
}

/// Paced, the deadline holds for live inputs too: the network's clock
/// runs on, and a slow sensor's scans are fused without it.
#[test]
fn paced_a_live_slow_input_is_left_out_at_the_deadline() {
    let mut s = scheduler(2, 3, 50).paced(0, 100);
    s.set_alive(0, true);
    s.set_alive(1, true);
    send(&mut s, 0, 0, 0);
    send(&mut s, 1, 0, 0);
    assert!(s.due(ms(0)).expect("scan 0").complete);
    send(&mut s, 0, 1, 100);
    assert!(!s.held());
    let ready = s.due(ms(150)).expect("scan 1 at its deadline");
    assert_eq!(inputs_of(&ready), vec![0]);
}

#[test]
fn a_flood_keeps_at_most_a_window_of_messages_per_input() {
    let mut s = scheduler(2, 100_000, 100);
    let stored = (0..100_000u32)
        .filter(|&k| send(&mut s, 0, k, 0) == Accepted::Stored)
        .count();
    assert_eq!(stored, 16);
}

fn track(label: (u32, u32), x: f64, r: f64) -> Track {
    Track {
        label: Label::new(label.0, label.1),
        existence: r,
        density: Mixture::single(Vector4::new(x, 0.0, 1.0, 0.0), Matrix4::identity() * 4.0),
    }
}

fn input(name: &str, source: Source, weight: f64) -> FusionInput {
    FusionInput {
        name: name.into(),
        source,
        weight,
        sender: name.into(),
        kind: SenderKind::Sensor,
        coverage: labelfuse::fusion::Coverage::Everywhere,
    }
}

/// Sensors 1 to 3, weighing 0.2, 0.3 and 0.5.
fn three_inputs() -> [FusionInput; 3] {
    [
        input("sensor/1", Source::Sensor(1), 0.2),
        input("sensor/2", Source::Sensor(2), 0.3),
        input("sensor/3", Source::Sensor(3), 0.5),
    ]
}

#[test]
fn a_ready_scan_is_fused_with_weights_renormalised_over_what_arrived() {
    let inputs = three_inputs();
    let (a, c) = (track((0, 0), 0.0, 0.9), track((0, 4), 1.0, 0.8));
    let ready = ReadyScan {
        scan: 7,
        arrived: vec![
            (
                0,
                Arrival {
                    tracks: vec![a.clone()],
                    sent_ns: 5,
                    scan_time: 7.0,
                },
            ),
            (
                2,
                Arrival {
                    tracks: vec![c.clone()],
                    sent_ns: 9,
                    scan_time: 7.0,
                },
            ),
        ],
        complete: false,
    };
    let params = FusionParams::default();
    let out = fuse_ready(ready, &inputs, &params, &mut ConsensusLabels::new()).unwrap();
    assert_eq!(out.contributors, vec!["sensor/1", "sensor/3"]);
    assert_eq!((out.scan, out.complete, out.last_sent_ns), (7, false, 9));
    assert_eq!(out.tracks.len(), 1);
    // Sensor 2 is missing: the weights are 0.2 / 0.7 and 0.5 / 0.7.
    let (mut want, _) = fuse_tracks(&a, &c, 0.2 / 0.7, 0.5 / 0.7).unwrap();
    want.density.manage_density(&params.mixture);
    assert_relative_eq!(out.tracks[0].track.existence, want.existence, max_relative = 1e-12);
    assert_relative_eq!(
        out.tracks[0].track.density.moments().1,
        want.density.moments().1,
        max_relative = 1e-12
    );
    assert_eq!(
        out.tracks[0].sources,
        vec![
            (Source::Sensor(1), Label::new(0, 0)),
            (Source::Sensor(3), Label::new(0, 4))
        ]
    );
}

#[test]
fn a_sensor_numbered_like_a_fusion_node_is_another_source() {
    // With fusion nodes packed into the sensor ids (10 000 + index), sensor
    // 10 000 and fusion node 0 were one source: the consensus carried a label
    // over from one to the other.
    let local = Label::new(3, 0);
    let fused = |source| FusedTrack {
        track: track((0, 0), 0.0, 0.9),
        sources: vec![(source, local)],
    };
    let mut labels = ConsensusLabels::new();
    let mut first = vec![fused(Source::Sensor(10_000))];
    labels.assign(0, &mut first);
    let mut second = vec![fused(Source::Fusion(0))];
    labels.assign(1, &mut second);
    assert_eq!(first[0].track.label, Label::new(0, 0));
    assert_eq!(second[0].track.label, Label::new(1, 0), "a new consensus label");
    let mut third = vec![fused(Source::Fusion(0))];
    labels.assign(2, &mut third);
    assert_eq!(third[0].track.label, Label::new(1, 0), "kept while its source stays");
}

/// The latency histogram's quantiles against the exact ones of the sorted
/// values: never below, and less than one bucket (a factor 10^(1/20)) above.
#[test]
fn histogram_quantiles_bound_the_exact_ones() {
    use labelfuse_daemon::stats::Histogram;
    use rand::{RngExt, SeedableRng};
    let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    for case in 0..20 {
        let n = r.random_range(1..5000);
        let values: Vec<u64> = (0..n).map(|_| 10f64.powf(r.random_range(2.0..9.0)) as u64).collect();
        let mut h = Histogram::default();
        values.iter().for_each(|&v| h.record(v));
        let mut sorted = values.clone();
        sorted.sort_unstable();
        for q in [0.0, 0.5, 0.9, 0.99, 1.0] {
            let rank = ((q * n as f64).ceil() as usize).max(1);
            let exact = sorted[rank - 1] as f64;
            let got = h.quantile(q).unwrap();
            assert!(
                got >= exact && got < exact * 10f64.powf(1.0 / 20.0) * 1.000001,
                "case {case} q {q}: {got} vs {exact}"
            );
        }
    }
    assert_eq!(Histogram::default().quantile(0.5), None);
}

/// The fusion node's output read back: lines in order, a last line cut
/// short by a kill left out, an out-of-order line refused; the labels it
/// restores are inherited by the next scan's tracks with the same sources.
#[test]
fn the_output_is_read_back_to_resume() {
    use labelfuse::io::consensus_log::{self, ConsensusLine};
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("c.jsonl");
    let sources = vec![
        (Source::Sensor(1), Label::new(2, 0)),
        (Source::Fusion(0), Label::new(3, 1)),
    ];
    let mut fused = vec![FusedTrack {
        track: track((5, 0), 0.0, 0.9),
        sources: sources.clone(),
    }];
    let mut text = Vec::new();
    ConsensusLine::new(7, 7.0, &fused, &["sensor/1".into()], 0.5)
        .write(&mut text)
        .unwrap();
    ConsensusLine::gap(8, 8.0).write(&mut text).unwrap();
    text.extend_from_slice(b"{\"method\":\"gci-lsm\",\"sca");
    std::fs::write(&path, &text).unwrap();
    let lines = consensus_log::read(&path).unwrap();
    assert_eq!(
        lines.iter().map(|l| (l.scan, l.gap)).collect::<Vec<_>>(),
        vec![(7, false), (8, true)]
    );
    assert_eq!(
        consensus_log::unfused_scans(&lines, 10),
        vec![0, 1, 2, 3, 4, 5, 6, 8, 9]
    );
    assert_eq!(consensus_log::ranges(&[0, 1, 2, 5, 7, 8]), "0-2, 5, 7-8");

    let mut labels = consensus_log::labels_after(&lines[0]);
    fused[0].track.label = Label::new(99, 9);
    labels.assign(9, &mut fused);
    assert_eq!(fused[0].track.label, Label::new(5, 0), "the label was not restored");

    let mut text = Vec::new();
    ConsensusLine::gap(8, 8.0).write(&mut text).unwrap();
    ConsensusLine::gap(8, 8.0).write(&mut text).unwrap();
    std::fs::write(&path, &text).unwrap();
    assert!(consensus_log::read(&path).is_err(), "a repeated scan is refused");
}

/// A node folds each scan's inputs in as they arrive (`Prefold`); the
/// consensus it publishes is exactly (to the bit) the one of fusing the
/// whole scan at once, whatever the order the inputs come in, and a scan
/// that ends at its deadline is fused from the start with renormalised
/// weights.
#[test]
fn folding_inputs_as_they_arrive_gives_the_whole_scans_fusion_exactly() {
    let inputs = three_inputs();
    let params = FusionParams::default();
    // Sensor s sees targets near 0, 100 and 300 m with its own labels and
    // errors, and one clutter track of its own.
    let posterior = |s: u32, scan: u32| -> Vec<Track> {
        let mut t: Vec<Track> = [0.0, 100.0, 300.0]
            .iter()
            .enumerate()
            .map(|(k, &x)| {
                track(
                    (s, k as u32 + 10 * s),
                    x + 0.7 * s as f64 - 0.1 * scan as f64,
                    0.6 + 0.1 * s as f64,
                )
            })
            .collect();
        t.push(track((s, 99), 1000.0 * s as f64, 0.3));
        t
    };
    let orders = [[0, 1, 2], [0, 2, 1], [1, 0, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0]];
    let (mut labels, mut reference_labels) = (ConsensusLabels::new(), ConsensusLabels::new());
    let mut s = Scheduler::<Arrival>::new(3, 7, ms(50), 16, ms(0));
    let mut prefold = Prefold::default();
    for (scan, order) in orders.iter().chain(&[[2, 0, 1]]).enumerate() {
        let scan = scan as u32;
        let t = 100 * scan as u64;
        // The last scan loses input 1 and ends at its deadline.
        let arriving: Vec<usize> = order.iter().copied().filter(|&i| scan < 6 || i != 1).collect();
        let mut fused = Vec::new();
        for (k, &i) in arriving.iter().enumerate() {
            let a = Arrival {
                tracks: posterior(i as u32 + 1, scan),
                sent_ns: t + k as u64,
                scan_time: scan as f64,
            };
            assert_eq!(s.accept(i, scan, a, ms(t + k as u64)), Accepted::Stored);
            prefold.advance(&s, &inputs, &params);
            if let Some(ready) = s.due(ms(t + k as u64)) {
                fused.push(ready);
            }
        }
        if let Some(ready) = s.due(ms(t + 60)) {
            fused.push(ready);
        }
        let ready = fused.pop().expect("the scan is fused");
        assert!(fused.is_empty());
        assert_eq!(ready.complete, scan < 6);
        let want = fuse_ready(ready.clone(), &inputs, &params, &mut reference_labels).unwrap();
        let got = fuse_prefolded(ready, &mut prefold, &inputs, &params, &mut labels).unwrap();
        assert_eq!(got, want, "scan {scan}, order {order:?}");
        assert!(got.tracks.len() >= 3, "the three targets are fused");
    }
}

/// `launch`'s follower of an output file: a line read before its newline
/// waits for the next poll, a recreated (shorter) file is read from its
/// start, and a missing file is no lines.
#[test]
fn a_tail_returns_each_complete_line_once() {
    use labelfuse::io::consensus_log::{ConsensusLine, Tail};
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("center.jsonl");
    let mut tail = Tail::new(path.clone());
    assert!(tail.poll().is_empty());
    let line = |scan: u32| {
        let mut text = Vec::new();
        ConsensusLine::gap(scan, scan as f64).write(&mut text).unwrap();
        text
    };
    let (a, b) = (line(0), line(1));
    std::fs::write(&path, &a[..a.len() / 2]).unwrap();
    assert!(tail.poll().is_empty(), "half a line");
    std::fs::write(&path, [a.clone(), b.clone()].concat()).unwrap();
    let got: Vec<u32> = tail.poll().iter().map(|l| l.scan).collect();
    assert_eq!(got, [0, 1]);
    assert!(tail.poll().is_empty(), "each line once");
    std::fs::write(&path, line(5)).unwrap();
    let got: Vec<u32> = tail.poll().iter().map(|l| l.scan).collect();
    assert_eq!(got, [5], "a recreated file is read from its start");
}
