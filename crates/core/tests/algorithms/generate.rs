//! `labelfuse generate`'s scenarios: the sizes asked for, targets that stay
//! in the region, births where the targets are born, and the same file for
//! the same seed.

use std::path::Path;

use labelfuse::eval::generate_truth;
use labelfuse::fusion::Unmatched;
use labelfuse::io::config::parse_scenario;
use labelfuse::io::generate::{GenerateSpec, region_side, scenario_toml};
use labelfuse::models::BirthKind;

fn spec(targets: usize, birth: BirthKind, seed: u64) -> GenerateSpec {
    GenerateSpec {
        targets,
        sensors: 4,
        clutter_rate: 25.0,
        birth,
        scans: 40,
        seed,
        sensor_view: Default::default(),
    }
}

#[test]
fn generated_scenarios_have_the_sizes_asked_for_and_stay_in_their_region() {
    for (n, birth, seed) in [
        (1, BirthKind::Prior, 1),
        (37, BirthKind::Adaptive, 2),
        (400, BirthKind::Prior, 3),
    ] {
        let s = spec(n, birth, seed);
        let sc = parse_scenario(&scenario_toml(&s), Path::new("generated")).expect("a generated scenario loads");
        assert_eq!((sc.targets.len(), sc.sensors.len(), sc.scans), (n, 4, 40));
        assert!(sc.sensors.iter().all(|x| x.model.clutter_rate == 25.0));
        assert_eq!(sc.birth.kind, birth);
        // A network of its own fuses with the rule that never loses a sensor's
        // track (the paper's scenario files pin theirs).
        assert_eq!(sc.fusion.unmatched, Unmatched::Floor);
        let half = region_side(n) / 2.0;
        assert_eq!(sc.region.x, [-half, half]);
        // Density is scenario 2's: five targets per 4 km².
        assert!((n as f64 / (4.0 * half * half) - 5.0 / 4e6).abs() < 1e-12);
        let truth = generate_truth(&sc.targets, sc.scans, &sc.motion);
        for (k, scan) in truth.scans.iter().enumerate() {
            for t in scan {
                let (x, y) = (t.state[0], t.state[1]);
                assert!(
                    x.abs() <= half && y.abs() <= half,
                    "target {} at scan {k} left the region",
                    t.id
                );
                let speed = t.state[2].hypot(t.state[3]);
                assert!(speed <= 25.0 + 1e-9, "speed {speed}");
            }
        }
        assert!(sc.targets.iter().all(|t| t.born < t.dies && t.dies <= sc.scans));
        // Some targets are present from the start, some are born later.
        if n > 10 {
            assert!(sc.targets.iter().any(|t| t.born == 0) && sc.targets.iter().any(|t| t.born > 0));
            assert!(sc.targets.iter().any(|t| t.dies < sc.scans));
        }
        if birth == BirthKind::Prior {
            assert_eq!(sc.birth.locations.len(), n);
            for (l, t) in sc.birth.locations.iter().zip(&sc.targets) {
                assert_eq!(l.position, [t.state[0], t.state[1]]);
            }
        }
    }
}

#[test]
fn the_same_seed_gives_the_same_file_and_another_seed_another() {
    let a = scenario_toml(&spec(50, BirthKind::Prior, 7));
    assert_eq!(a, scenario_toml(&spec(50, BirthKind::Prior, 7)));
    assert_ne!(a, scenario_toml(&spec(50, BirthKind::Prior, 8)));
}

#[test]
fn impossible_options_are_named() {
    let bad = GenerateSpec {
        targets: 0,
        sensors: 0,
        clutter_rate: f64::NAN,
        birth: BirthKind::Prior,
        scans: 0,
        seed: 1,
        sensor_view: labelfuse::io::generate::SensorView {
            fov_deg: Some(400.0),
            max_range: Some(-1.0),
            ..Default::default()
        },
    };
    let problems = bad.problems().join("\n");
    for option in [
        "--targets",
        "--sensors",
        "--clutter",
        "--scans",
        "--fov-deg",
        "--max-range",
    ] {
        assert!(problems.contains(option), "{option} not named in:\n{problems}");
    }
    assert!(spec(10, BirthKind::Adaptive, 1).problems().is_empty());
}

#[test]
fn generated_radars_face_the_centre_and_see_what_they_face() {
    let mut s = spec(20, BirthKind::Adaptive, 3);
    s.sensors = 4;
    s.sensor_view = labelfuse::io::generate::SensorView {
        model: labelfuse::models::MeasurementKind::RangeBearing,
        fov_deg: Some(90.0),
        max_range: Some(5000.0),
    };
    let text = scenario_toml(&s);
    assert!(text.contains("--sensor-model range-bearing --fov-deg 90 --max-range 5000"));
    let scenario = labelfuse::io::config::parse_scenario(&text, std::path::Path::new("g.toml")).unwrap();
    let centre = nalgebra::Vector4::new(0.0, 0.0, 0.0, 0.0);
    for sensor in &scenario.sensors {
        let m = &sensor.model;
        assert_eq!(m.kind, labelfuse::models::MeasurementKind::RangeBearing);
        let f = m.field_of_view.unwrap();
        assert!((f.half_angle - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
        // The centre is straight ahead; the point behind the sensor is not seen.
        assert!(
            m.detection_probability_at(&centre) > 0.0,
            "sensor {} at {:?}",
            sensor.id,
            m.origin
        );
        let behind = nalgebra::Vector4::new(2.0 * m.origin[0], 2.0 * m.origin[1], 0.0, 0.0);
        assert_eq!(m.detection_probability_at(&behind), 0.0);
        assert!((m.measure(&centre).y - f.orientation).abs() < 1e-9);
    }
}
