//! The file formats of docs/formats.md: scenario and network files reported
//! in one go, recordings with and without times, and the output tables.

use std::path::Path;

use labelfuse::io::config::{ConfigError, parse_scenario};
use labelfuse::io::recording::{RecordingError, RowProblem, read_run, write_run};

fn bundled(name: &str) -> String {
    std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join(name)).unwrap()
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
    // The first is located in the text.
    assert!(found[0].contains("(line "), "{found:#?}");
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
    write_run(&data, 1.0, &mut out, "w.csv").unwrap();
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
    let cases: [(&str, fn(&RowProblem) -> bool); 3] = [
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
