//! A sensor node's pacing: scan k due at the epoch plus k periods, no wait
//! once it is due, overdue past two periods late, and neither for scans a
//! producer feeds or an unpaced network.

use std::time::Duration;

use labelfuse_daemon::sensor_node::{OwnClock, Pacing};

const PACED: Pacing<'static> = Pacing {
    epoch_ms: 10_000,
    period_ms: 100,
    scheduled: true,
    own: None,
};

#[test]
fn scans_are_due_on_the_networks_clock() {
    for k in [0u32, 1, 7, 65, 1000] {
        let due = 10_000 + 100 * u64::from(k);
        assert_eq!(PACED.due_ms(k), due);
        // Before its time the wait is what remains; from its time on, none.
        assert_eq!(PACED.wait(k, due - 37), Duration::from_millis(37));
        assert_eq!(PACED.wait(k, due), Duration::ZERO);
        assert_eq!(PACED.wait(k, due + 500), Duration::ZERO);
    }
}

#[test]
fn a_scan_more_than_two_periods_late_is_overdue() {
    let due = PACED.due_ms(12);
    assert!(!PACED.overdue(12, due));
    assert!(!PACED.overdue(12, due + 200), "exactly two periods late is still sent");
    assert!(PACED.overdue(12, due + 201));
    // A restarted sensor at scan 3 while scan 40 is due skips 3 … 37.
    let now = PACED.due_ms(40);
    let skipped: Vec<u32> = (0..40).filter(|&k| PACED.overdue(k, now)).collect();
    assert_eq!(skipped, (0..38).collect::<Vec<_>>());
}

#[test]
fn fed_and_unpaced_scans_are_never_waited_for_nor_late() {
    let fed = Pacing {
        scheduled: false,
        ..PACED
    };
    let unpaced = Pacing { period_ms: 0, ..PACED };
    for k in [0u32, 5, 500] {
        assert_eq!(fed.wait(k, 0), Duration::ZERO);
        assert!(!fed.overdue(k, u64::MAX / 2));
        assert!(!unpaced.overdue(k, u64::MAX / 2));
        assert_eq!(unpaced.due_ms(k), 10_000);
    }
}

#[test]
fn far_scans_saturate_instead_of_overflowing() {
    let p = Pacing {
        epoch_ms: u64::MAX - 10,
        period_ms: u64::MAX / 2,
        scheduled: true,
        own: None,
    };
    assert_eq!(p.due_ms(u32::MAX), u64::MAX);
    assert!(!p.overdue(u32::MAX, u64::MAX));
}

/// A sensor on its own clock (period 0.8 s, offset 0.2 s on a network of
/// 100 ms per 1 s): scan k is due 20 + 80 k ms after the epoch, and overdue
/// two of its own periods later.
#[test]
fn a_sensor_on_its_own_clock_is_paced_by_it() {
    let p = Pacing {
        own: Some(OwnClock {
            offset_ms: 20.0,
            period_ms: 80.0,
            per_second: 100.0,
            recorded: None,
        }),
        ..PACED
    };
    for k in [0u32, 1, 7, 100] {
        assert_eq!(p.due_ms(k), 10_000 + 20 + 80 * u64::from(k));
    }
    assert_eq!(p.wait(3, 10_000), Duration::from_millis(260));
    assert!(!p.overdue(3, 10_260 + 160));
    assert!(p.overdue(3, 10_260 + 161));
}

/// A recorded sensor on its own clock is paced by its recording's times,
/// not by the clock the scenario states (here 0.8 s from 0.2 s, while the
/// recording scans at 0.5 s from 0.1 s, and once before 0 s).
#[test]
fn a_recorded_sensor_on_its_own_clock_is_paced_by_its_recorded_times() {
    let times = [-0.3, 0.1, 0.6, 1.1, 1.6];
    let clock = OwnClock {
        offset_ms: 20.0,
        period_ms: 80.0,
        per_second: 100.0,
        recorded: None,
    };
    let p = Pacing {
        own: Some(clock.recorded(&times)),
        ..PACED
    };
    let due: Vec<u64> = (0..5).map(|k| p.due_ms(k) - 10_000).collect();
    assert_eq!(due, vec![0, 10, 60, 110, 160]);
    // Past the recording, the stated clock.
    assert_eq!(p.due_ms(5), 10_000 + 20 + 400);
    assert_eq!(p.wait(2, 10_010), Duration::from_millis(50));
}
