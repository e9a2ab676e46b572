//! The file formats of docs/formats.md: scenario and network files reported
//! in one go, recordings with and without times, and the output tables.

use std::path::Path;

use labelfuse::io::config::{ConfigError, parse_scenario};
use labelfuse::io::recording::{RecordingError, RowProblem, read_run, read_run_for, read_run_on_own_clocks, write_run};
use labelfuse::models::MeasurementKind;

fn bundled(name: &str) -> String {
    std::fs::read_to_string(Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../..")).join(name)).unwrap()
}

fn problems(text: &str) -> Vec<String> {
    match parse_scenario(text, Path::new("s.toml")) {
        Err(e @ ConfigError::Invalid { .. }) => e.problems().iter().map(|p| p.to_string()).collect(),
        Err(e) => panic!("not a list of problems: {e}"),
        Ok(_) => Vec::new(),
    }
}

#[test]
fn every_problem_of_a_scenario_is_reported_at_once() {
    let text = bundled("config/scenarios/scenario2.toml")
        .replacen("detection_probability =", "detection_probabilty =", 1)
        .replacen("noise_std =", "noise_sdt =", 1)
        .replacen("max_hypotheses = 100", "max_hypotheses = \"many\"", 1)
        .replacen("scans = 65", "scans = 0", 1);
    let found = problems(&text);
    for key in [
        "sensor.detection_probabilty: unknown field",
        "sensor.noise_sdt: unknown field",
        "filter.max_hypotheses: invalid type",
        "scans: expected 1 to",
    ] {
        assert!(found.iter().any(|p| p.starts_with(key)), "no `{key}` in {found:#?}");
    }
    // Parse problems are located in the text, the later ones too.
    for key in [
        "sensor.detection_probabilty",
        "sensor.noise_sdt",
        "filter.max_hypotheses",
    ] {
        let p = found.iter().find(|p| p.starts_with(key)).unwrap();
        assert!(p.contains("(line "), "{p}");
    }
    assert_eq!(found.len(), 4, "{found:#?}");
}

#[test]
fn a_value_problem_under_a_dropped_key_is_not_reported_twice() {
    // Dropping `birth` leaves the default prior birth, which has no
    // locations: a consequence of the first problem, not a second one.
    let found = problems("name = \"x\"\nbirth = 3\n[[sensors]]\nid = 1\n");
    assert_eq!(found.len(), 1, "{found:#?}");
    assert!(found[0].starts_with("birth: invalid type"), "{found:#?}");
}

#[test]
fn a_scenario_without_targets_is_accepted_for_recorded_data() {
    let text = "name = \"recorded\"\n[[sensors]]\nid = 1\n[birth]\nkind = \"adaptive\"\n";
    let s = parse_scenario(text, Path::new("s.toml")).expect("no [[targets]] needed");
    assert!(s.targets.is_empty());
}

#[test]
fn a_network_file_given_as_a_scenario_is_named_as_such() {
    let found = problems(&bundled("config/networks/scenario2.toml"));
    assert_eq!(found.len(), 1, "{found:#?}");
    assert!(found[0].contains("this is a network file"), "{found:#?}");
    assert!(found[0].contains("launch"), "{found:#?}");
}

fn recording(rows: &str) -> Result<labelfuse::types::RunData, RecordingError> {
    read_run(rows.as_bytes(), Path::new("r.csv"))
}

#[test]
fn recorded_times_are_read_and_written_back() {
    let text = "scan,sensor,kind,id,x,y,vx,vy,time\n\
                0,1,measurement,,1,2,,,10.0\n\
                0,2,measurement,,1,2,,,10.0\n\
                3,1,measurement,,1,2,,,10.9\n";
    let data = recording(text).unwrap();
    // Scans 1 and 2 have no row: their times lie on the line through 0 and 3.
    let times = data.times.clone().unwrap();
    let expect = [10.0, 10.3, 10.6, 10.9];
    for (t, e) in times.iter().zip(expect) {
        assert!((t - e).abs() < 1e-12, "{times:?}");
    }
    let mut out = Vec::new();
    write_run(&data, 1.0, &mut out, "w.csv", &|_| MeasurementKind::Position).unwrap();
    let again = recording(std::str::from_utf8(&out).unwrap()).unwrap();
    assert_eq!(again, data);
}

#[test]
fn without_a_time_column_scans_are_a_period_apart() {
    let data = recording("scan,sensor,kind,id,x,y,vx,vy\n0,1,measurement,,1,2,,\n2,1,measurement,,1,2,,\n").unwrap();
    assert!(data.times.is_none());
    assert_eq!(data.time(2, 0.5), 1.0);
}

#[test]
fn bad_times_are_refused_with_their_line() {
    let head = "scan,sensor,kind,id,x,y,vx,vy,time\n";
    type Expect = fn(&RowProblem) -> bool;
    let cases: [(&str, Expect); 3] = [
        ("0,1,measurement,,1,2,,,0\n0,2,measurement,,1,2,,,1\n", |p| {
            matches!(p, RowProblem::TimeDiffers { .. })
        }),
        ("0,1,measurement,,1,2,,,0\n1,1,measurement,,1,2,,,\n", |p| {
            matches!(p, RowProblem::TimeMissing)
        }),
        ("0,1,measurement,,1,2,,,inf\n", |p| {
            matches!(p, RowProblem::TimeNotFinite(_))
        }),
    ];
    for (rows, expected) in cases {
        match recording(&format!("{head}{rows}")) {
            Err(RecordingError::Row { line, problem, .. }) => {
                assert!(expected(&problem), "{rows}: {problem}");
                assert!(line >= 2, "{rows}: line {line}");
            }
            other => panic!("{rows}: {other:?}"),
        }
    }
    let backwards = "0,1,measurement,,1,2,,,5\n1,1,measurement,,1,2,,,4\n";
    assert!(matches!(
        recording(&format!("{head}{backwards}")),
        Err(RecordingError::TimeOrder {
            earlier: 0,
            later: 1,
            ..
        })
    ));
}

fn scenario2() -> labelfuse::eval::Scenario {
    labelfuse::io::config::load_scenario(
        &Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../..")).join("config/scenarios/scenario2.toml"),
    )
    .unwrap()
}

#[test]
fn tracks_csv_holds_every_estimate_of_run_0_with_its_covariance() {
    use labelfuse::eval::{Method, evaluate};
    let scenario = scenario2();
    let methods = [Method::Local, Method::GciLsm, Method::GciPhd];
    let eval = evaluate(&scenario, 1, &methods, &|| ()).unwrap();
    let mut out = Vec::new();
    labelfuse::io::report::write_tracks_csv(&mut out, &eval, scenario.motion.period).unwrap();
    let mut reader = csv::Reader::from_reader(out.as_slice());
    assert_eq!(
        reader.headers().unwrap(),
        &csv::StringRecord::from(labelfuse::io::report::TRACKS_HEADER.to_vec())
    );
    let rows: Vec<csv::StringRecord> = reader.records().map(Result::unwrap).collect();
    let expected: usize = eval
        .first_output
        .methods
        .values()
        .chain(eval.first_output.sensors.values())
        .flatten()
        .map(Vec::len)
        .sum();
    assert_eq!(rows.len(), expected);
    assert!(
        !eval.first_output.sensors.is_empty(),
        "the fusion methods keep each sensor's estimates"
    );
    let f = |r: &csv::StringRecord, i: usize| r[i].parse::<f64>().unwrap();
    // Every row is found among the estimates of its method (or sensor) and scan.
    for r in &rows {
        let scan: usize = r[3].parse().unwrap();
        let scans = match &r[0] {
            "sensor" => &eval.first_output.sensors[&r[1].parse::<u32>().unwrap()],
            m => &eval.first_output.methods[&Method::parse_list(m).unwrap()[0]],
        };
        assert_eq!(f(r, 4), scan as f64 * scenario.motion.period);
        let found = scans[scan].iter().any(|e| {
            let label = e
                .label
                .map_or(String::new(), |l| format!("{}:{}", l.birth_scan, l.index));
            label == r[5]
                && e.state[0] == f(r, 8)
                && e.state[3] == f(r, 11)
                && e.covariance[(0, 0)] == f(r, 12)
                && e.covariance[(0, 1)] == f(r, 13)
                && e.covariance[(1, 1)] == f(r, 14)
        });
        assert!(found, "{r:?}");
        // A PHD row has a weight and no label or r; an LMB row the reverse.
        let phd = &r[0] == "gci-phd";
        assert_eq!(
            (r[5].is_empty(), r[6].is_empty(), r[7].is_empty()),
            (phd, phd, !phd),
            "{r:?}"
        );
    }
}

#[test]
fn the_spread_over_runs_matches_a_direct_computation() {
    use labelfuse::eval::Spread;
    // 11 values: the quantiles at 10/50/90 % fall on order statistics 1, 5, 9.
    let values = [7.0, 1.0, 3.0, 10.0, 2.0, 8.0, 4.0, 6.0, 5.0, 9.0, 0.0];
    let s = Spread::of(&values);
    assert_eq!((s.q10, s.q50, s.q90), (1.0, 5.0, 9.0));
    // Sample standard deviation of 0..=10: sqrt(110 / 10).
    assert!((s.std - 11f64.sqrt()).abs() < 1e-12);
    // Between order statistics: 4 values, q = 0.5 sits halfway between the 2nd and 3rd.
    assert_eq!(Spread::of(&[4.0, 1.0, 2.0, 3.0]).q50, 2.5);
    assert_eq!(Spread::of(&[3.0]).std, 0.0);
}

#[test]
fn summary_lists_methods_in_run_order_with_parameters_and_spreads() {
    use labelfuse::eval::{Method, evaluate};
    use labelfuse::io::report::{DataSource, Summary};
    let scenario = scenario2();
    let methods = [Method::GciPhd, Method::Local, Method::GciLsm];
    let eval = evaluate(&scenario, 3, &methods, &|| ()).unwrap();
    let summary = Summary::new(&scenario, DataSource::Simulated { seed: scenario.seed }, 1.0, &eval);
    let text = serde_json::to_string(&summary).unwrap();
    let names: Vec<String> = eval.methods.keys().map(|m| m.name().into_owned()).collect();
    let at: Vec<usize> = names.iter().map(|n| text.find(&format!("\"{n}\":")).unwrap()).collect();
    assert!(at.windows(2).all(|w| w[0] < w[1]), "{names:?} out of order in the JSON");
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["ospa"]["c"], scenario.metrics.ospa_cutoff);
    assert_eq!(v["seed"], scenario.seed);
    assert!(v["revision"].as_str().is_some_and(|r| !r.is_empty()));
    let local = &v["methods"]["local"];
    assert!(local["ospa_spread"]["q10"].as_f64().unwrap() <= local["ospa_spread"]["q90"].as_f64().unwrap());
    assert_eq!(local["ospa_q10"].as_array().unwrap().len(), eval.scans);
    // Recorded data has no seed.
    let recorded = Summary::new(&scenario, DataSource::Recorded { measurements: "r.csv" }, 1.0, &eval);
    let v: serde_json::Value = serde_json::to_value(&recorded).unwrap();
    assert!(v.get("seed").is_none());
    assert_eq!(v["data"]["recorded"]["measurements"], "r.csv");
}

/// The texts an SVG draws, trimmed.
#[cfg(feature = "plots")]
fn svg_texts(svg: &str) -> Vec<String> {
    svg.split("<text")
        .skip(1)
        .filter_map(|t| Some(t.split_once('>')?.1.split_once("</text>")?.0.trim().to_string()))
        .collect()
}

/// The outputs of a recorded run without truth: every file is written, the
/// figures say that no truth is known and mark an empty panel, and the
/// report is one page with no external resource.
#[cfg(feature = "plots")]
#[test]
fn outputs_of_a_truthless_run_say_so_and_the_report_stands_alone() {
    use labelfuse::eval::{Method, evaluate_recorded, simulate_run};
    use labelfuse::io::report::{DataSource, Summary, write_all};
    let scenario = scenario2();
    let mut data = simulate_run(&scenario, 0);
    data.truth = None;
    // gci-lmb has no estimates on scenario 2 (its labels do not match).
    let eval = evaluate_recorded(&scenario, data, &[Method::Local, Method::GciLsm, Method::GciLmb]).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let summary = Summary::new(&scenario, DataSource::Recorded { measurements: "r.csv" }, 0.5, &eval);
    write_all(dir.path(), &summary, &eval, &scenario).unwrap();
    let read = |f: &str| std::fs::read_to_string(dir.path().join(f)).unwrap();
    assert!(!dir.path().join("ospa.svg").exists(), "an OSPA figure without truth");
    let tracks = read("tracks.svg");
    assert!(tracks.contains("no truth in the data") && !tracks.contains("over the truth"));
    // The `local` panel says whose tracks it repeats.
    assert!(svg_texts(&tracks).iter().any(|t| t == "local (the same as sensor 1)"));
    assert!(tracks.contains("no estimates"), "the empty gci-lmb panel has no note");
    // Sensors with positions are drawn and named.
    let texts = svg_texts(&tracks);
    assert!(
        texts.iter().any(|t| t == "S1") && texts.iter().any(|t| t == "S3"),
        "{texts:?}"
    );
    assert!(!svg_texts(&read("cardinality.svg")).iter().any(|t| t == "truth"));
    let page = read("report.html");
    assert_eq!(page.matches("<svg").count(), 2, "cardinality and tracks inline");
    for m in ["local", "gci-lsm", "gci-lmb"] {
        assert!(page.contains(&format!("<td>{m}</td>")), "{m} not in the table");
    }
    assert!(page.contains("not in the data: no OSPA"));
    for external in ["src=", "<link", "<script", "href=\"http", "url("] {
        assert!(!page.contains(external), "the page loads `{external}`");
    }
}

/// With truth, the figures draw the truth dashed (the cardinality's legend
/// names it) and the OSPA band over runs.
#[cfg(feature = "plots")]
#[test]
fn the_ospa_figure_has_a_band_over_runs_and_a_log_axis() {
    use labelfuse::eval::{Method, evaluate};
    use labelfuse::io::report::{DataSource, Summary, write_all};
    let scenario = scenario2();
    let eval = evaluate(&scenario, 3, &[Method::Local], &|| ()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let summary = Summary::new(&scenario, DataSource::Simulated { seed: 1 }, 0.5, &eval);
    write_all(dir.path(), &summary, &eval, &scenario).unwrap();
    let ospa = std::fs::read_to_string(dir.path().join("ospa.svg")).unwrap();
    assert!(ospa.contains("log scale") && ospa.contains("10-90 %"));
    assert!(ospa.contains("<polygon"), "no band");
    let cardinality = std::fs::read_to_string(dir.path().join("cardinality.svg")).unwrap();
    assert!(svg_texts(&cardinality).iter().any(|t| t == "truth"));
    let page = std::fs::read_to_string(dir.path().join("report.html")).unwrap();
    assert_eq!(page.matches("<svg").count(), 3);
}

/// Found from outside: a method's colour depended on the method list
/// (gci-gmb orange in one run, green in another), and a curve under
/// another was invisible while the legend named it. Now gci-gmb has its
/// colour in any list, each curve has markers of its own, and a curve equal
/// to an earlier one is named as lying on it.
#[cfg(feature = "plots")]
#[test]
fn a_methods_colour_is_its_own_and_a_hidden_curve_is_named() {
    use labelfuse::io::plots::cardinality_plot;
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = ([1.0, 2.0, 2.0, 3.0], [0.0, 0.0, 1.0, 1.0]);
    let three = dir.path().join("three.svg");
    let one = dir.path().join("one.svg");
    cardinality_plot(
        &three,
        "t",
        &["gci-lsm", "gci-gmb", "gci-lmb"],
        &[&a, &a, &b],
        None,
        None,
    )
    .unwrap();
    cardinality_plot(&one, "t", &["gci-gmb"], &[&a], None, None).unwrap();
    let (three, one) = (
        std::fs::read_to_string(three).unwrap().to_lowercase(),
        std::fs::read_to_string(one).unwrap().to_lowercase(),
    );
    // The colours of gci-gmb and gci-lsm (plots::method_color).
    let (gmb, lsm) = ("#2ca02c", "#1f77b4");
    assert!(one.contains(gmb) && three.contains(gmb));
    assert!(!one.contains(lsm) && three.contains(lsm));
    let texts = svg_texts(&three);
    assert!(texts.iter().any(|t| t == "gci-gmb (= gci-lsm)"), "{texts:?}");
    assert!(texts.iter().any(|t| t == "gci-lmb"), "{texts:?}");
    // Markers: rings for gci-lsm (plots::Marker::of).
    assert!(three.contains("<circle"), "no markers");
}

#[test]
fn value_problems_are_located_too() {
    let text = bundled("config/scenarios/scenario2.toml").replacen(
        "detection_probability = 0.99",
        "detection_probability = 1.5",
        1,
    );
    let line = text
        .lines()
        .position(|l| l.starts_with("detection_probability = 1.5"))
        .unwrap()
        + 1;
    let found = problems(&text);
    assert_eq!(found.len(), 1, "{found:#?}");
    assert!(found[0].ends_with(&format!("(line {line}, column 1)")), "{found:#?}");
}

/// The radars scenario: four range–bearing sensors.
fn radars() -> labelfuse::eval::Scenario {
    parse_scenario(&bundled("config/scenarios/radars.toml"), Path::new("radars.toml")).unwrap()
}

#[test]
fn a_range_bearing_recording_round_trips_through_its_own_columns() {
    let scenario = radars();
    let data = labelfuse::eval::simulate_run(&scenario, 3);
    let mut out = Vec::new();
    let kind = |id| scenario.measurement_kind(id).unwrap_or_default();
    write_run(&data, 1.0, &mut out, "w.csv", &kind).unwrap();
    let text = std::str::from_utf8(&out).unwrap();
    assert!(
        text.starts_with("scan,sensor,kind,id,x,y,vx,vy,time,range,bearing\n"),
        "{}",
        &text[..80]
    );
    // A report row leaves x and y empty.
    let report = text.lines().find(|l| l.contains(",clutter,")).unwrap();
    assert!(report.contains(",clutter,,,,,,"), "{report}");
    let again = read_run_for(text.as_bytes(), Path::new("w.csv"), &|id| scenario.measurement_kind(id)).unwrap();
    assert_eq!(again.sensors, data.sensors);
    assert_eq!(again.truth, data.truth);
    // Paper scenarios keep the columns they always had.
    let paper = parse_scenario(&bundled("config/scenarios/scenario2.toml"), Path::new("s2.toml")).unwrap();
    let mut out = Vec::new();
    let data = labelfuse::eval::simulate_run(&paper, 0);
    write_run(&data, 1.0, &mut out, "w.csv", &|_| MeasurementKind::Position).unwrap();
    assert!(out.starts_with(b"scan,sensor,kind,id,x,y,vx,vy,time\n"));
}

#[test]
fn bad_range_bearing_rows_are_named_with_their_line() {
    let head = "scan,sensor,kind,id,x,y,vx,vy,time,range,bearing\n";
    let model = |id: u32| {
        Some(if id == 1 {
            MeasurementKind::RangeBearing
        } else {
            MeasurementKind::Position
        })
    };
    type Expect = fn(&RowProblem) -> bool;
    let cases: [(&str, Expect); 5] = [
        // A range row for a position sensor, and x, y for a radar.
        ("0,2,measurement,,,,,,0,100,0.5\n", |p| {
            matches!(p, RowProblem::Model { sensor: 2, .. })
        }),
        ("0,1,measurement,,10,20,,,0,,\n", |p| {
            matches!(p, RowProblem::Model { sensor: 1, .. })
        }),
        ("0,1,measurement,,,,,,0,100,3.2\n", |p| {
            matches!(p, RowProblem::Bearing(_))
        }),
        ("0,1,measurement,,,,,,0,-5,0.1\n", |p| matches!(p, RowProblem::Range(_))),
        ("0,1,measurement,,1,2,,,0,100,0.1\n", |p| {
            matches!(p, RowProblem::Coordinates)
        }),
    ];
    for (rows, expected) in cases {
        let text = format!("{head}0,1,measurement,,,,,,0,50,0.1\n{rows}");
        match read_run_for(text.as_bytes(), Path::new("r.csv"), &model) {
            Err(RecordingError::Row { line, problem, .. }) => {
                assert_eq!(line, 3, "{rows}: {problem}");
                assert!(expected(&problem), "{rows}: {problem}");
            }
            other => panic!("{rows}: {other:?}"),
        }
    }
    // −π itself is outside (−π, π]; π is inside.
    let at = |b: &str| format!("{head}0,1,measurement,,,,,,0,50,{b}\n");
    assert!(read_run_for(at("3.141592653589793").as_bytes(), Path::new("r.csv"), &model).is_ok());
    assert!(read_run_for(at("-3.141592653589793").as_bytes(), Path::new("r.csv"), &model).is_err());
}

#[test]
fn bad_sensor_models_and_fields_of_view_are_named_with_their_key() {
    let base = "name = \"x\"\n[birth]\nkind = \"adaptive\"\n[[sensors]]\nid = 1\n";
    for (extra, key) in [
        (
            "model = \"range_bearing\"\nposition = [0.0, 0.0]\nrange_std = -1.0\n",
            "sensors[0].range_std",
        ),
        (
            "model = \"range_bearing\"\nposition = [0.0, 0.0]\nbearing_std = 0.0\n",
            "sensors[0].bearing_std",
        ),
        ("model = \"range_bearing\"\n", "sensors[0].position"),
        (
            "position = [0.0, 0.0]\nfield_of_view = { max_range = 100.0, half_angle = 3.5 }\n",
            "sensors[0].field_of_view.half_angle",
        ),
        (
            "position = [0.0, 0.0]\nfield_of_view = { min_range = 200.0, max_range = 100.0 }\n",
            "sensors[0].field_of_view.max_range",
        ),
        ("field_of_view = { max_range = 100.0 }\n", "sensors[0].position"),
        ("model = \"radar\"\n", "sensors[0].model"),
    ] {
        let found = problems(&format!("{base}{extra}"));
        assert!(found.iter().any(|p| p.starts_with(key)), "no `{key}` in {found:#?}");
    }
    assert!(
        problems(&format!(
            "{base}position = [1.0, 2.0]\nfield_of_view = {{ max_range = 100.0 }}\n"
        ))
        .is_empty()
    );
}

/// A recording written by pandas: integer columns as `1.0` (a column with
/// empty cells is float), ISO 8601 times, an index column of its own, and
/// scans counted from 1000: read as the same run as the plain recording
/// once `track` takes it from its first scan (with a note), rather than
/// with 1000 empty scans before it.
#[test]
fn a_recording_written_by_pandas_is_read_as_the_plain_one() {
    let plain = "scan,sensor,kind,id,x,y,vx,vy,time\n\
                 0,1,target,4,1,2,,,1766052000.0\n\
                 0,1,clutter,,5,6,,,1766052000.0\n\
                 1,2,measurement,,1.5,2.5,,,1766052000.5\n";
    let pandas = ",scan,sensor,kind,id,x,y,vx,vy,time\n\
                  0,1000.0,1.0,target,4.0,1.0,2.0,,,2025-12-18T10:00:00Z\n\
                  1,1000.0,1.0,clutter,,5.0,6.0,,,2025-12-18T11:00:00+01:00\n\
                  2,1001.0,2.0,measurement,,1.5,2.5,,,2025-12-18 10:00:00.5\n";
    use labelfuse::io::recording::from_first_scan;
    let (a, b) = (recording(plain).unwrap(), recording(pandas).unwrap());
    assert_eq!((b.first_scan, b.scans), (1000, 1002), "read as numbered");
    let (b, note) = from_first_scan(b, Path::new("r.csv"));
    assert_eq!((a.scans, &a.sensors, &a.times), (b.scans, &b.sensors, &b.times));
    assert!(note.unwrap().contains("starts at scan 1000"));
    assert_eq!(from_first_scan(a.clone(), Path::new("r.csv")), (a, None));
}

/// ISO 8601 times against a day count made by walking the calendar one day
/// at a time from 1970-01-01.
#[test]
fn iso_8601_times_are_seconds_since_the_epoch() {
    use labelfuse::io::recording::iso8601_seconds;
    let walk = |y: i64, m: i64, d: i64| -> i64 {
        let month_days = |y: i64, m: i64| match m {
            2 if (y % 4 == 0 && y % 100 != 0) || y % 400 == 0 => 29,
            2 => 28,
            4 | 6 | 9 | 11 => 30,
            _ => 31,
        };
        let (mut cy, mut cm, mut cd, mut n) = (1970, 1, 1, 0);
        while (cy, cm, cd) != (y, m, d) {
            n += 1;
            cd += 1;
            if cd > month_days(cy, cm) {
                (cd, cm) = (1, cm + 1);
                if cm > 12 {
                    (cm, cy) = (1, cy + 1);
                }
            }
        }
        n
    };
    for (y, m, d) in [(1970, 1, 1), (2000, 2, 29), (2024, 3, 1), (2026, 12, 18), (2100, 3, 1)] {
        let text = format!("{y:04}-{m:02}-{d:02}T06:30:15.25Z");
        let want = (walk(y, m, d) * 86_400 + 6 * 3600 + 30 * 60 + 15) as f64 + 0.25;
        assert_eq!(iso8601_seconds(&text), Some(want), "{text}");
    }
    assert_eq!(
        iso8601_seconds("2026-12-18T12:00:00+02:00"),
        iso8601_seconds("2026-12-18T10:00:00Z")
    );
    assert_eq!(
        iso8601_seconds("2026-12-18t05:00:00-0500"),
        iso8601_seconds("2026-12-18 10:00:00")
    );
    for bad in [
        "2026-02-29T00:00:00Z",
        "2026-13-01T00:00:00Z",
        "2026-12-18T24:00:00Z",
        "2026-12-18",
        "12:00:00",
        "2026-12-18T10:00:00+2",
    ] {
        assert_eq!(iso8601_seconds(bad), None, "{bad}");
    }
}

/// A cell that does not parse is named by its column, with its value and
/// what was expected, on its line; a missing column is named with the
/// header found.
#[test]
fn a_bad_cell_is_named_by_its_column() {
    let head = "scan,sensor,kind,id,x,y,vx,vy,time\n";
    let cases = [
        ("0,1,measurement,,1,abc,,,0\n", "column `y`: `abc` is not a number"),
        (
            "0,1.5,measurement,,1,2,,,0\n",
            "column `sensor`: `1.5` is not a whole number",
        ),
        ("x,1,measurement,,1,2,,,0\n", "column `scan`: `x` is not a whole number"),
        (
            "0,1,measurement,,1,2,,,yesterday\n",
            "column `time`: `yesterday` is not seconds, or an ISO 8601",
        ),
        (",1,measurement,,1,2,,,0\n", "no `scan` given"),
    ];
    for (rows, expected) in cases {
        let e = recording(&format!("{head}{rows}")).unwrap_err();
        let text = format!(
            "{e}: {}",
            std::error::Error::source(&e)
                .map(ToString::to_string)
                .unwrap_or_default()
        );
        assert!(text.contains(expected) && text.contains("line 2"), "{rows}: {text}");
    }
    let e = recording("sensor,kind,x,y\n1,measurement,1,2\n").unwrap_err();
    assert!(
        e.to_string()
            .contains("no `scan` column (the header is `sensor,kind,x,y`"),
        "{e}"
    );
}

/// On own clocks each sensor numbers and times its own scans: the same
/// scan number may have different times on two sensors, a sensor's scan
/// with no row is empty with its time between its neighbours', and a time
/// not after the sensor's previous one is refused naming the sensor.
#[test]
fn a_recording_on_own_clocks_is_read_per_sensor() {
    let own = |rows: &str| read_run_on_own_clocks(rows.as_bytes(), Path::new("r.csv"), &|_| None);
    let text = "scan,sensor,kind,id,x,y,vx,vy,time\n\
                0,,truth,1,0,0,1,0,0.0\n\
                0,1,measurement,,1,2,,,0.0\n\
                0,2,measurement,,1,2,,,0.2\n\
                1,1,measurement,,1,2,,,0.5\n\
                1,,truth,1,1,0,1,0,1.0\n\
                3,1,measurement,,1,2,,,1.5\n\
                1,2,measurement,,1,2,,,1.0\n";
    let data = own(text).unwrap();
    assert_eq!(data.scans, 2, "the truth's reference scans");
    let clocks = data.clocks.as_ref().unwrap();
    assert_eq!(data.sensors[0].1.len(), 4);
    assert_eq!(data.sensors[1].1.len(), 2);
    assert_eq!(
        clocks[0],
        vec![0.0, 0.5, 1.0, 1.5],
        "scan 2 of sensor 1, with no row, at 1.0 s"
    );
    assert_eq!(clocks[1], vec![0.2, 1.0]);
    assert!(data.sensors[0].1[2].measurements.is_empty());
    // The same file on one clock: scan 0 has two times, and the message
    // says how to state the sensors' own clocks.
    match recording(text) {
        Err(RecordingError::Row { line: 4, problem, .. }) => {
            assert!(matches!(problem, RowProblem::TimeDiffers { .. }), "{problem}");
            assert!(
                problem
                    .to_string()
                    .contains("a sensor's `period`, `offset` or `jitter_std`"),
                "{problem}"
            );
        }
        other => panic!("{other:?}"),
    }
    let backwards = text.replace("1,2,measurement,,1,2,,,1.0", "1,2,measurement,,1,2,,,0.1");
    let e = own(&backwards).unwrap_err().to_string();
    assert!(e.contains("sensor 2") && e.contains("not after scan 0 at 0.2"), "{e}");
    let untimed = "scan,sensor,kind,id,x,y,vx,vy\n0,1,measurement,,1,2,,\n";
    match own(untimed) {
        Err(RecordingError::Row { line: 2, problem, .. }) => {
            assert!(matches!(problem, RowProblem::TimeRequired), "{problem}");
            assert!(problem.to_string().contains("own clocks"), "{problem}");
        }
        other => panic!("{other:?}"),
    }
}

/// Scenario 2's run 0 with every estimate repeated `times` times: a run
/// past the outputs' row budget, with the same shape.
fn inflated(times: usize) -> labelfuse::eval::Evaluation {
    use labelfuse::eval::{Method, evaluate};
    let mut eval = evaluate(&scenario2(), 1, &[Method::Local, Method::GciLsm], &|| ()).unwrap();
    let out = &mut eval.first_output;
    for scans in out.methods.values_mut().chain(out.sensors.values_mut()) {
        for s in scans.iter_mut() {
            *s = s.iter().cycle().take(s.len() * times).cloned().collect();
        }
    }
    eval
}

/// Found from outside: a 1000-target, 16-sensor run wrote 427 MB. Past
/// MAX_ROWS rows the outputs leave out the sensors' tracks, then keep the
/// methods' at every k-th scan (the least k that fits), and say so; what
/// they hold is exactly that part, row for row.
#[test]
fn a_large_runs_outputs_hold_the_part_they_say() {
    use labelfuse::io::outputs::{MAX_ROWS, OutputPlan};
    let rows = |eval: &labelfuse::eval::Evaluation, every: usize, sensors: bool| -> usize {
        let out = &eval.first_output;
        let kept = |s: &Vec<Vec<_>>| s.iter().step_by(every).map(Vec::len).sum::<usize>();
        out.methods.values().map(kept).sum::<usize>()
            + if sensors {
                out.sensors.values().map(kept).sum()
            } else {
                0
            }
    };
    let small = inflated(1);
    assert!(OutputPlan::of(&small).is_full());
    assert!(OutputPlan::of(&small).describe().is_none());
    // About 1100 rows, half of them the sensors': past the budget with
    // the methods' alone within it, then with theirs past it too.
    for (times, thinned) in [(60, false), (200, true)] {
        let eval = inflated(times);
        let plan = OutputPlan::of(&eval);
        assert!(rows(&eval, 1, true) > MAX_ROWS);
        assert!(!plan.sensors, "the sensors' tracks go first");
        assert_eq!(plan.every > 1, thinned, "{plan:?}");
        // The least stride that fits.
        let fits = |k: usize| rows(&eval, k, false) <= MAX_ROWS;
        assert!(
            fits(plan.every) && (plan.every == 1 || !fits(plan.every - 1)),
            "{plan:?}"
        );
        assert_eq!(plan.written, rows(&eval, plan.every, false));
        assert!(plan.describe().unwrap().contains(&plan.written.to_string()));

        let mut csv_out = Vec::new();
        labelfuse::io::report::write_tracks_csv(&mut csv_out, &eval, 1.0).unwrap();
        let mut reader = csv::Reader::from_reader(csv_out.as_slice());
        let records: Vec<csv::StringRecord> = reader.records().map(Result::unwrap).collect();
        assert_eq!(records.len(), plan.written);
        assert!(
            records
                .iter()
                .all(|r| &r[0] != "sensor" && plan.keeps(r[3].parse().unwrap()))
        );

        let mut jsonl = Vec::new();
        labelfuse::io::report::write_estimates_to(&mut jsonl, &eval, 1.0).unwrap();
        let lines: Vec<serde_json::Value> = String::from_utf8(jsonl)
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        let scans = eval.scans.div_ceil(plan.every);
        assert_eq!(
            lines.len(),
            2 * scans,
            "a line per method and kept scan, none of a sensor"
        );
        let tracks: usize = lines.iter().map(|l| l["tracks"].as_array().unwrap().len()).sum();
        assert_eq!(tracks, plan.written);
        assert!(lines.iter().all(|l| plan.keeps(l["scan"].as_u64().unwrap() as usize)));
    }
}
