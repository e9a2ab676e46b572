//! The view's model without a browser: the 2σ ellipse against its
//! definition, the replay reader on every line format, and the hub that
//! feeds the pages.
#![allow(clippy::unwrap_used)] // test code: an unwrap is the assertion

use labelfuse_view::live::{HISTORY_SCANS, Hub, InputTimes};
use labelfuse_view::replay::{ParseError, Run};
use labelfuse_view::scene::{DrawnTrack, Ellipse, Frame};

/// Points of the ellipse lie at Mahalanobis distance 2, by the inverse
/// computed independently, and its area is π·4·√det P.
#[test]
fn the_ellipse_is_the_two_sigma_contour() {
    for &(p, q, s) in &[
        (4.0, 0.0, 1.0),
        (1.0, 0.0, 9.0),
        (2.0, 1.5, 3.0),
        (5.0, -2.0, 1.0),
        (3.0, 0.0, 3.0),
    ] {
        let e = Ellipse::two_sigma(p, q, s).unwrap();
        assert!(e.a >= e.b);
        let det: f64 = p * s - q * q;
        let inv = [[s / det, -q / det], [-q / det, p / det]];
        for k in 0..16 {
            let t = k as f64 * std::f64::consts::PI / 8.0;
            let (u, v) = (e.a * t.cos(), e.b * t.sin());
            let (c, sn) = (e.angle.cos(), e.angle.sin());
            let d = [c * u - sn * v, sn * u + c * v];
            let m = d[0] * (inv[0][0] * d[0] + inv[0][1] * d[1]) + d[1] * (inv[1][0] * d[0] + inv[1][1] * d[1]);
            assert!((m - 4.0).abs() < 1e-9, "{p} {q} {s}: distance² {m}");
        }
        let area = std::f64::consts::PI * e.a * e.b;
        assert!((area - 4.0 * std::f64::consts::PI * det.sqrt()).abs() < 1e-9);
    }
}

#[test]
fn a_singular_or_broken_covariance_has_no_ellipse() {
    assert!(Ellipse::two_sigma(1.0, 1.0, 1.0).is_none());
    assert!(Ellipse::two_sigma(1.0, 0.0, -1.0).is_none());
    assert!(Ellipse::two_sigma(f64::NAN, 0.0, 1.0).is_none());
    assert!(Ellipse::two_sigma(f64::INFINITY, 0.0, 1.0).is_none());
}

#[test]
fn non_finite_tracks_never_reach_the_page() {
    let good = DrawnTrack::new(Some([1, 0]), 0.9, [1.0, 2.0, 0.0, 0.0], None);
    let bad = DrawnTrack::new(Some([1, 1]), 0.9, [f64::NAN, 2.0, 0.0, 0.0], None);
    let frame = Frame {
        source: "fusion/a".into(),
        scan: 3,
        time: 3.0,
        tracks: vec![good.clone(), bad],
        contributors: vec![],
        ages: vec![],
        gap: false,
        sent_ns: 0,
    };
    let (f, dropped) = frame.finite_only();
    assert_eq!((f.tracks, dropped), (vec![good], 1));
}

#[test]
fn the_three_line_formats_read_as_frames() {
    let text = concat!(
        r#"{"method":"gci-lsm","scan":0,"time":0.0,"tracks":[{"label":[0,1],"r":0.9,"x":[1,2,3,4]}]}"#,
        "\n",
        r#"{"method":"gm-phd","scan":0,"time":0.0,"tracks":[{"weight":0.7,"x":[1,2,3,4]}]}"#,
        "\n",
        r#"{"method":"sensor","sensor":2,"scan":0,"time":0.0,"tracks":[]}"#,
        "\n\n",
        r#"{"method":"gci-lsm","scan":1,"tracks":[],"contributors":[],"gap":true}"#,
        "\n",
        r#"{"method":"sensor","sender":"sensor/3","sensor":3,"scan":4,"time":4.0,"tracks":[]}"#,
        "\n",
        r#"{"method":"gci-lsm","sender":"fusion/c","scan":4,"time":4.0,"tracks":[],"contributors":["sensor/3"]}"#,
    );
    let run = Run::parse(text).unwrap();
    assert_eq!(run.sources, ["gci-lsm", "gm-phd", "fusion/c"]);
    let later = Run::parse(
        "{\"method\":\"local\",\"scan\":0,\"tracks\":[]}\n{\"method\":\"gci-lsm\",\"scan\":0,\"tracks\":[]}",
    )
    .unwrap();
    assert_eq!(later.sources, ["gci-lsm", "local"]);
    assert_eq!(run.sensors, [2, 3]);
    assert_eq!(run.scans, [0, 4]);
    assert_eq!(run.frames.len(), 6);
    assert_eq!(run.frames[0].tracks[0].label.as_deref(), Some("0:1"));
    assert_eq!(
        (run.frames[1].tracks[0].label.clone(), run.frames[1].tracks[0].r),
        (None, 0.7)
    );
    assert!(run.frames[3].gap);
    assert_eq!(run.frames[4].source, "sensor/3");
}

#[test]
fn a_file_of_one_sensor_shows_that_sensor() {
    let run = Run::parse(r#"{"method":"sensor","sender":"sensor/2","sensor":2,"scan":0,"tracks":[]}"#).unwrap();
    assert_eq!(run.sources, ["sensor/2"]);
}

#[test]
fn a_bad_line_is_named_by_its_number() {
    let text = "{\"method\":\"a\",\"scan\":0,\"tracks\":[]}\n{\"method\":\"a\",\"scan\":\"x\"}\n";
    assert!(matches!(Run::parse(text), Err(ParseError::Line(2, _))));
    assert!(matches!(Run::parse("\n \n"), Err(ParseError::Empty)));
}

#[test]
fn a_bare_scene_holds_every_track() {
    let text = r#"{"method":"a","scan":0,"tracks":[{"x":[100,-50,0,0]},{"x":[300,50,0,0]}]}"#;
    let run = Run::parse(text).unwrap();
    let [x0, x1, y0, y1] = run.bare_scene("f").region;
    assert!(x0 < 100.0 && x1 > 300.0 && y0 < -50.0 && y1 > 50.0);
}

fn frame(source: &str, scan: u32) -> Frame {
    Frame {
        source: source.into(),
        scan,
        time: scan as f64,
        tracks: vec![],
        contributors: vec![],
        ages: vec![],
        gap: false,
        sent_ns: 0,
    }
}

/// A page that connects late gets every source's kept frames in scan
/// order and the latest health, then every later event, none twice.
#[test]
fn a_late_page_starts_from_every_kept_frame() {
    let hub = Hub::default();
    hub.frame(frame("fusion/a", 1));
    hub.frame(frame("fusion/a", 2));
    hub.frame(frame("sensor/1", 2));
    hub.health(&[]);
    let (now, mut rx) = hub.subscribe();
    let kinds: Vec<_> = now.iter().map(|e| (e.kind, scan_of(&e.json))).collect();
    assert_eq!(
        kinds,
        [
            ("frame", Some(1)),
            ("frame", Some(2)),
            ("frame", Some(2)),
            ("health", None)
        ]
    );
    hub.frame(frame("fusion/a", 3));
    assert_eq!(scan_of(&rx.try_recv().unwrap().json), Some(3));
    assert!(rx.try_recv().is_err());
}

fn scan_of(json: &str) -> Option<u64> {
    serde_json::from_str::<serde_json::Value>(json).unwrap()["scan"].as_u64()
}

fn kept_scans(hub: &Hub, source: &str) -> Vec<u64> {
    let (now, _) = hub.subscribe();
    now.iter()
        .filter(|e| e.json.contains(&format!("\"source\":\"{source}\"")))
        .filter_map(|e| scan_of(&e.json))
        .collect()
}

/// The hub keeps each source's last HISTORY_SCANS frames, and forgets a
/// source's frames when it starts again (a scan not after its last).
#[test]
fn the_hub_keeps_the_last_scans_of_each_source_and_forgets_a_restarted_one() {
    let hub = Hub::default();
    let n = HISTORY_SCANS as u32;
    for k in 0..n + 50 {
        hub.frame(frame("fusion/a", k));
    }
    hub.frame(frame("sensor/1", 0));
    let expected: Vec<u64> = (50..u64::from(n) + 50).collect();
    assert_eq!(kept_scans(&hub, "fusion/a"), expected);
    assert_eq!(kept_scans(&hub, "sensor/1"), [0]);
    hub.frame(frame("fusion/a", 3));
    assert_eq!(kept_scans(&hub, "fusion/a"), [3]);

    // Past the byte budget the oldest frames of the source added to go
    // first, and every source keeps at least its latest.
    let size = serde_json::to_string(&frame("fusion/a", 10)).unwrap().len();
    let hub = Hub::with_history_bytes(5 * size + size / 2);
    hub.frame(frame("sensor/1", 0));
    for k in 10..20 {
        hub.frame(frame("fusion/a", k));
    }
    assert_eq!(kept_scans(&hub, "sensor/1"), [0]);
    assert_eq!(kept_scans(&hub, "fusion/a"), [16, 17, 18, 19]);
}

#[test]
fn a_chain_is_drawn_from_its_top() {
    let file = labelfuse_testkit::bundled("config/networks/scenario2-chain.toml");
    let net = labelfuse_daemon::network::Network::load(&file).unwrap();
    let scene = labelfuse_view::live::scene(&net);
    // `left` feeds `top`: the consensus of the whole chain is top's.
    assert_eq!(scene.sources, ["fusion/top", "fusion/left"]);
    assert_eq!(scene.mode, "live");
    assert_eq!(scene.sensors.len(), 3);
    assert_eq!(scene.truth.len(), 5, "scenario 2's five targets");
}

/// A network with no centre is drawn from each node's consensus (its round
/// L, `fusion/<id>`), with a Foxglove scene channel for each.
#[test]
fn a_ring_is_drawn_from_every_nodes_consensus() {
    let file = labelfuse_testkit::bundled("config/networks/ring8.toml");
    let net = labelfuse_daemon::network::Network::load(&file).unwrap();
    let scene = labelfuse_view::live::scene(&net);
    let nodes: Vec<String> = (1..=8).map(|id| format!("fusion/{id}")).collect();
    assert_eq!(scene.sources, nodes);
    let topics: Vec<String> = labelfuse_view::foxglove::channels(&net)
        .into_iter()
        .map(|c| c.topic)
        .collect();
    assert_eq!(topics[2], "/labelfuse/ring8/sensor/3/round/3/scene");
    assert_eq!(topics.len(), 8);
}

/// A fusion instant's inputs' ages, as the view saw their messages: each
/// input's latest time at or before the instant, a later one (already in)
/// not counted; nothing when an input was never seen.
#[test]
fn an_instants_inputs_are_aged_by_their_latest_message_before_it() {
    let mut seen = InputTimes::default();
    for t in [9.5, 10.0, 10.5] {
        seen.saw("sensor/1", t);
    }
    seen.saw("sensor/2", 9.8);
    seen.saw("sensor/3", 8.25);
    let inputs = |names: &[&str]| names.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let ages = seen.ages(&inputs(&["sensor/1", "sensor/2", "sensor/3"]), 10.0, 0.0);
    let expected = [0.0, 0.2, 1.75];
    assert_eq!(ages.len(), 3);
    for (a, e) in ages.iter().zip(expected) {
        assert!((a - e).abs() < 1e-12, "{ages:?}");
    }
    assert!(seen.ages(&inputs(&["sensor/1", "sensor/4"]), 10.0, 0.0).is_empty());
    assert!(seen.ages(&inputs(&["sensor/2"]), 9.0, 0.0).is_empty());
    // With a tolerance, a message just after the instant is the one.
    seen.saw("sensor/2", 10.04);
    let after = seen.ages(&inputs(&["sensor/2"]), 10.0, 0.1);
    assert!((after[0] + 0.04).abs() < 1e-12, "{after:?}");
    // Only the last 64 messages of a source are kept.
    for k in 0..100 {
        seen.saw("sensor/5", f64::from(k));
    }
    assert!(seen.ages(&inputs(&["sensor/5"]), 20.5, 0.0).is_empty());
    assert_eq!(seen.ages(&inputs(&["sensor/5"]), 50.5, 0.0), vec![0.5]);
}

/// A fusion node's consensus line at an instant gives its frame the
/// inputs' ages; ages that do not match the contributors are not shown.
#[test]
fn a_consensus_line_at_an_instant_keeps_its_ages() {
    let text = concat!(
        r#"{"method":"gci-lsm","scan":3,"time":3.0,"tracks":[],"contributors":["sensor/1","sensor/2"],"ages":[0.02,0.41]}"#,
        "\n",
        r#"{"method":"gci-lsm","scan":4,"time":4.0,"tracks":[],"contributors":["sensor/1","sensor/2"],"ages":[0.02]}"#,
    );
    let run = Run::parse(text).unwrap();
    assert_eq!(run.frames[0].ages, vec![0.02, 0.41]);
    assert!(run.frames[1].ages.is_empty());
}

/// A consensus line's sources reach the page named as it shows them.
#[test]
fn a_consensus_tracks_sources_are_named_for_the_page() {
    let text = r#"{"method":"gci-lsm","scan":3,"tracks":[{"label":[1,0],"r":0.9,"x":[0,0,0,0],
        "sources":[[{"sensor":2},[1,4]],[{"fusion":0},[2,1]]]}]}"#
        .replace('\n', "");
    let run = Run::parse(&text).unwrap();
    assert_eq!(run.frames[0].tracks[0].sources, ["sensor/2 1:4", "fusion #0 2:1"]);
}

/// A range–bearing report is drawn at its range along its bearing from
/// its sensor; a position report where it says; scan k at k·Δ without
/// recorded times.
#[test]
fn reports_are_drawn_where_they_say() {
    use labelfuse::types::{Measurement, ScanReports};
    use labelfuse_view::scene::SceneReports;
    let radars =
        labelfuse::io::config::load_scenario(&labelfuse_testkit::bundled("config/scenarios/radars.toml")).unwrap();
    let s = &radars.sensors[0];
    let [px, py] = s.position.unwrap();
    let (range, bearing) = (1500.0_f64, 0.6_f64);
    let scan = ScanReports {
        measurements: vec![Measurement::new(range, bearing)],
        origins: vec![],
    };
    let drawn = SceneReports::of(&radars, s.id, &[ScanReports::default(), scan], None);
    let [x, y] = drawn.points[1][0];
    // Back from the drawn point: its distance and direction from the sensor.
    assert!(((x - px).hypot(y - py) - range).abs() < 1e-9);
    assert!(((y - py).atan2(x - px) - bearing).abs() < 1e-12);
    assert_eq!(drawn.times, [0.0, radars.motion.period]);
    let scenario2 =
        labelfuse::io::config::load_scenario(&labelfuse_testkit::bundled("config/scenarios/scenario2.toml")).unwrap();
    let flat = SceneReports::of(
        &scenario2,
        1,
        &[ScanReports {
            measurements: vec![Measurement::new(-3.5, 7.25)],
            origins: vec![],
        }],
        Some(&[2.5]),
    );
    assert_eq!((flat.points[0][0], flat.times[0]), ([-3.5, 7.25], 2.5));
}
