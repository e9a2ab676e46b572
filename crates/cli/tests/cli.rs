//! The `labelfuse` binary: bad configurations, determinism across thread
//! counts, and the export → track round trip.
#![allow(clippy::unwrap_used)] // test code: an unwrap is the assertion

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use labelfuse_testkit::{assert_refused, output_text as text};

const LABELFUSE: &str = env!("CARGO_BIN_EXE_labelfuse");

fn labelfuse(args: &[&str]) -> Output {
    Command::new(LABELFUSE)
        .args(args)
        .env("RUST_LOG", "warn")
        .output()
        .expect("the binary runs")
}

fn bundled(name: &str) -> PathBuf {
    labelfuse_testkit::bundled("config/scenarios").join(name)
}

/// Writes the bundled scenario 2 with `edit` applied to its text.
fn edited_config(dir: &Path, edit: impl Fn(String) -> String) -> PathBuf {
    let base = std::fs::read_to_string(bundled("scenario2.toml")).unwrap();
    let path = dir.join("edited.toml");
    std::fs::write(&path, edit(base)).unwrap();
    path
}

#[test]
fn bundled_configs_pass_check() {
    for name in [
        "scenario1-abp.toml",
        "scenario1-pbp.toml",
        "scenario2.toml",
        "scenario2-pbp.toml",
        "radars.toml",
        "async.toml",
        "ring8.toml",
    ] {
        let o = labelfuse(&["check", "--config", bundled(name).to_str().unwrap()]);
        assert!(o.status.success(), "{name}: {}", text(&o));
    }
}

/// `check` accepts the ring's cycle and prints its graph, every edge.
#[test]
fn check_prints_a_consensus_graph_with_its_cycle() {
    let o = labelfuse(&["check", "--config", bundled("ring8.toml").to_str().unwrap()]);
    let out = text(&o);
    assert!(
        out.contains("consensus: 3 round(s) of gci-lsm with metropolis weights")
            && out.contains("8 nodes, 8 edges, 1 independent cycle(s), connected: 1–2 1–8 2–3"),
        "{out}"
    );
}

/// `simulate --rounds` and `--down` change the [consensus] table: node 3
/// dead over scans 5 to 7 scores the cut-off there (it reports nothing)
/// and its own figures elsewhere; a bad value or a scenario without the
/// table is refused with the reason.
#[test]
fn simulate_takes_the_rounds_and_a_node_down_from_the_command_line() {
    let dir = tempfile::tempdir().unwrap();
    let ring = bundled("ring8.toml");
    let ring = ring.to_str().unwrap();
    let out = dir.path().join("out");
    let o = labelfuse(&[
        "simulate",
        "--config",
        ring,
        "--runs",
        "1",
        "--rounds",
        "2",
        "--down",
        "3@5..8",
        "--methods",
        "consensus:3",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("disagreement by round (m): "), "{}", text(&o));
    let rounds = text(&o)
        .split("disagreement by round (m): ")
        .nth(1)
        .unwrap()
        .lines()
        .next()
        .unwrap()
        .to_string();
    assert_eq!(rounds.split(", ").count(), 2, "two rounds: {rounds}");
    let csv = std::fs::read_to_string(out.join("ospa.csv")).unwrap();
    let node3: Vec<f64> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
        .collect();
    for (k, v) in node3.iter().enumerate() {
        assert_eq!((5..8).contains(&k), *v == 100.0, "scan {k}: {v}");
    }
    for (args, needle) in [
        (vec!["--down", "3@x"], "expected NODE@FROM or NODE@FROM..UNTIL"),
        (
            vec!["--down", "9@1"],
            "consensus.down: node 9 is not one of the sensors",
        ),
        (vec!["--rounds", "0"], "consensus.rounds"),
    ] {
        let o = labelfuse(
            &[
                &[
                    "simulate",
                    "--config",
                    ring,
                    "--runs",
                    "1",
                    "--out",
                    out.to_str().unwrap(),
                ][..],
                &args,
            ]
            .concat(),
        );
        assert!(
            !o.status.success() && text(&o).contains(needle),
            "{args:?}: {}",
            text(&o)
        );
    }
    let s2 = bundled("scenario2.toml");
    let o = labelfuse(&[
        "simulate",
        "--config",
        s2.to_str().unwrap(),
        "--runs",
        "1",
        "--rounds",
        "2",
    ]);
    assert!(!o.status.success() && text(&o).contains("has none"), "{}", text(&o));
}

#[test]
fn unknown_key_is_refused_with_its_path() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = edited_config(dir.path(), |t| {
        t.replace("max_hypotheses = 100", "max_hypotheses = 100\nmax_hypothesis = 3")
    });
    for cmd in ["check", "simulate"] {
        let o =
            labelfuse(&[cmd, "--config", cfg.to_str().unwrap(), "--runs", "1"][..if cmd == "check" { 3 } else { 5 }]);
        assert_refused(&o, &["edited.toml", "filter.max_hypothesis", "unknown field"]);
    }
}

#[test]
fn wrong_type_is_refused_with_its_path() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = edited_config(dir.path(), |t| {
        t.replace("clutter_rate = 10.0", "clutter_rate = \"ten\"")
    });
    let o = labelfuse(&["check", "--config", cfg.to_str().unwrap()]);
    assert_refused(&o, &["sensor.clutter_rate", "invalid type"]);
}

#[test]
fn negative_probability_is_refused_with_its_path() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = edited_config(dir.path(), |t| {
        t.replace("id = 2\n", "id = 2\ndetection_probability = -0.5\n")
            .replace("survival_probability = 0.99", "survival_probability = 1.5")
    });
    let o = labelfuse(&["check", "--config", cfg.to_str().unwrap()]);
    // Every problem is listed, not only the first.
    assert_refused(
        &o,
        &[
            "sensors[1].detection_probability",
            "motion.survival_probability",
            "probability in [0, 1]",
        ],
    );
}

#[test]
fn missing_file_and_bad_arguments_are_refused() {
    let o = labelfuse(&["check", "--config", "/nonexistent/scenario.toml"]);
    assert_refused(&o, &["/nonexistent/scenario.toml", "cannot read"]);
    let cfg = bundled("scenario2.toml");
    let o = labelfuse(&[
        "simulate",
        "--config",
        cfg.to_str().unwrap(),
        "--methods",
        "local,bogus",
    ]);
    assert_refused(&o, &["--methods", "unknown method `bogus`"]);
    let o = labelfuse(&["simulate", "--config", cfg.to_str().unwrap(), "--runs", "0"]);
    assert_refused(&o, &["--runs"]);
}

fn summary_without_wall_time(dir: &Path) -> serde_json::Value {
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert!(v["wall_s"].as_f64().unwrap() >= 0.0);
    v.as_object_mut().unwrap().remove("wall_s");
    v
}

#[test]
fn simulate_is_deterministic_across_thread_counts_and_writes_every_output() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = bundled("scenario2.toml");
    let mut summaries = Vec::new();
    for threads in ["1", "2"] {
        let out = dir.path().join(threads);
        let o = labelfuse(&[
            "simulate",
            "--threads",
            threads,
            "--config",
            cfg.to_str().unwrap(),
            "--runs",
            "4",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", text(&o));
        for f in [
            "summary.json",
            "ospa.csv",
            "cardinality.csv",
            "ospa.svg",
            "cardinality.svg",
            "tracks.svg",
            "estimates.jsonl",
            "tracks.csv",
            "report.html",
        ] {
            assert!(out.join(f).is_file(), "{f} missing");
        }
        summaries.push(summary_without_wall_time(&out));
    }
    assert_eq!(summaries[0], summaries[1]);
    let s = &summaries[0];
    assert_eq!(s["runs"], 4);
    assert_eq!(s["scans"], 65);
    assert_eq!(s["truth_cardinality"].as_array().unwrap().len(), 65);
    // All five default methods.
    assert_eq!(s["methods"].as_object().unwrap().len(), 5);
    for m in ["local", "gci-lsm", "gci-lmb", "gci-gmb", "gci-phd"] {
        assert_eq!(s["methods"][m]["ospa"].as_array().unwrap().len(), 65);
        assert!(s["methods"][m]["mean_ospa"].as_f64().unwrap() > 0.0);
    }
    assert!(s["methods"]["gci-phd"]["ospa2"].is_null(), "the PHD has no labels");
    assert!(s["methods"]["gci-lsm"]["ospa2"].as_f64().is_some());
    let jsonl = std::fs::read_to_string(dir.path().join("1/estimates.jsonl")).unwrap();
    // Five methods and the three sensors' local filters, 65 scans each.
    assert_eq!(jsonl.lines().count(), (5 + 3) * 65);
}

/// `export` of run 0 to `dir/run0.csv`, `simulate --runs 1` to `dir/sim`
/// and `track` of the CSV to `dir/track`, each checked to succeed; their
/// paths, in that order.
fn export_simulate_track(cfg: &Path, dir: &Path) -> (PathBuf, PathBuf, PathBuf) {
    let (csv, a, b) = (dir.join("run0.csv"), dir.join("sim"), dir.join("track"));
    let cfg = cfg.to_str().unwrap();
    let runs: [&[&str]; 3] = [
        &["export", "--config", cfg, "--run", "0", "--out", csv.to_str().unwrap()],
        &["simulate", "--config", cfg, "--runs", "1", "--out", a.to_str().unwrap()],
        &[
            "track",
            "--config",
            cfg,
            "--measurements",
            csv.to_str().unwrap(),
            "--out",
            b.to_str().unwrap(),
        ],
    ];
    for args in runs {
        let o = labelfuse(args);
        assert!(o.status.success(), "{args:?}: {}", text(&o));
    }
    (csv, a, b)
}

/// `export` then `track` on the CSV reproduces `simulate --runs 1` exactly.
#[test]
fn export_then_track_reproduces_simulate() {
    let dir = tempfile::tempdir().unwrap();
    let (csv, a, b) = export_simulate_track(&bundled("scenario1-abp.toml"), dir.path());
    let header = std::fs::read_to_string(&csv).unwrap();
    assert!(
        header.starts_with("scan,sensor,kind,id,x,y,vx,vy,time\n"),
        "{}",
        &header[..80]
    );
    let read = |d: &Path| std::fs::read_to_string(d.join("estimates.jsonl")).unwrap();
    assert_eq!(read(&a), read(&b));
    let (sa, sb) = (summary_without_wall_time(&a), summary_without_wall_time(&b));
    assert_eq!(sa["methods"], sb["methods"]);
}

#[test]
fn track_refuses_a_bad_recording_with_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("bad.csv");
    std::fs::write(
        &csv,
        "scan,sensor,kind,id,x,y,vx,vy\n0,1,measurement,,1.0,2.0,,\n1,1,radar,,1.0,2.0,,\n",
    )
    .unwrap();
    let cfg = bundled("scenario1-abp.toml");
    let o = labelfuse(&[
        "track",
        "--config",
        cfg.to_str().unwrap(),
        "--measurements",
        csv.to_str().unwrap(),
    ]);
    assert_refused(&o, &["bad.csv", "line 3", "unknown kind `radar`"]);
    std::fs::write(&csv, "scan,sensor,kind,id,x,y,vx,vy\n0,7,measurement,,1.0,2.0,,\n").unwrap();
    let o = labelfuse(&[
        "track",
        "--config",
        cfg.to_str().unwrap(),
        "--measurements",
        csv.to_str().unwrap(),
    ]);
    assert_refused(&o, &["sensor 7"]);
    std::fs::write(&csv, "scan,sensor,kind,id,x,y,vx,vy\n0,1,measurement,,abc,2.0,,\n").unwrap();
    let o = labelfuse(&[
        "track",
        "--config",
        cfg.to_str().unwrap(),
        "--measurements",
        csv.to_str().unwrap(),
    ]);
    assert_refused(&o, &["bad.csv", "line 2"]);
}

/// Sizes past the documented ceilings are refused by `check`, with the key,
/// before anything tries to allocate them; so is a recording with a scan
/// number past the ceiling, before its rows are laid out per scan.
#[test]
fn absurd_sizes_are_refused_up_front() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = edited_config(dir.path(), |t| {
        t.replace("scans = 65", "scans = 1000000000")
            .replace("clutter_rate = 10.0", "clutter_rate = 1e9")
            .replace("max_components = 10", "max_components = 100000000")
    });
    let o = labelfuse(&["check", "--config", cfg.to_str().unwrap()]);
    assert_refused(
        &o,
        &[
            "scans: expected 1 to 1000000, found 1000000000",
            "sensor.clutter_rate: expected a number from 0 to 100000",
            "filter.mixture.max_components: expected 1 to 10000",
        ],
    );
    let csv = dir.path().join("far.csv");
    std::fs::write(
        &csv,
        "scan,sensor,kind,id,x,y,vx,vy\n4294967295,1,measurement,,1.0,2.0,,\n",
    )
    .unwrap();
    let o = labelfuse(&[
        "track",
        "--config",
        bundled("scenario2.toml").to_str().unwrap(),
        "--measurements",
        csv.to_str().unwrap(),
    ]);
    assert_refused(&o, &["far.csv", "line 2", "scan 4294967295 is past the ceiling"]);
}

/// `generate` writes a scenario and a network that load, refuses impossible
/// options by name, and a generated scenario runs through `simulate`.
#[test]
fn generate_writes_a_scenario_and_network_that_run() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = dir.path().join("g.toml");
    let network = dir.path().join("nets/g-net.toml");
    let o = labelfuse(&[
        "generate",
        "--targets",
        "12",
        "--sensors",
        "2",
        "--scans",
        "8",
        "--seed",
        "3",
        "--out",
        scenario.to_str().unwrap(),
        "--network",
        network.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let o = labelfuse(&["check", "--config", scenario.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let o = labelfuse(&["check", "--config", network.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    // A domain of its own by default, or the one asked for.
    let written = std::fs::read_to_string(&network).unwrap();
    assert!(written.contains("domain = \"lf_gen_n12_s2_\""), "{written}");
    let args = |domain: &str| {
        labelfuse(&[
            "generate",
            "--targets",
            "12",
            "--out",
            scenario.to_str().unwrap(),
            "--network",
            network.to_str().unwrap(),
            "--domain",
            domain,
        ])
    };
    let o = args("site_7");
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        std::fs::read_to_string(&network)
            .unwrap()
            .contains("domain = \"site_7\"")
    );
    assert_refused(&args("no/slash"), &["--domain", "expected 1-32 letters"]);
    let out = dir.path().join("out");
    let o = labelfuse(&[
        "simulate",
        "--config",
        scenario.to_str().unwrap(),
        "--runs",
        "2",
        "--methods",
        "local,gci-lsm",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(out.join("summary.json").is_file());
    let o = labelfuse(&[
        "generate",
        "--sensors",
        "0",
        "--scans",
        "0",
        "--out",
        scenario.to_str().unwrap(),
    ]);
    assert_refused(&o, &["--sensors", "--scans"]);
}

const COMMANDS: [&str; 11] = [
    "simulate", "export", "track", "generate", "check", "launch", "listen", "status", "replay", "view", "bridge",
];

#[test]
fn every_option_of_every_command_is_described() {
    for cmd in COMMANDS {
        let o = labelfuse(&[cmd, "--help"]);
        let help = text(&o);
        let options: Vec<&str> = help
            .split("Options:")
            .nth(1)
            .expect("an options section")
            .lines()
            .collect();
        for (i, line) in options
            .iter()
            .enumerate()
            .filter(|(_, l)| l.trim_start().starts_with("--"))
        {
            // `--name <VALUE>  description`, or (clap's long layout, when a
            // description is long) the description on the next line.
            let words: Vec<&str> = line.split_whitespace().collect();
            let same_line = words.len() > 2 || (words.len() == 2 && !words[1].starts_with('<'));
            let next_line = options.get(i + 1).is_some_and(|n| {
                let t = n.trim_start();
                !t.is_empty() && !t.starts_with('-') && n.len() - t.len() > line.len() - line.trim_start().len()
            });
            assert!(same_line || next_line, "{cmd}: `{}` has no description", line.trim());
        }
    }
}

#[test]
fn threads_is_an_option_only_where_it_acts() {
    for cmd in COMMANDS {
        let o = labelfuse(&[cmd, "--help"]);
        let acts = matches!(cmd, "simulate" | "track");
        assert_eq!(text(&o).contains("--threads"), acts, "{cmd}");
    }
    let o = labelfuse(&[
        "check",
        "--threads",
        "2",
        "--config",
        bundled("scenario2.toml").to_str().unwrap(),
    ]);
    assert_refused(&o, &["--threads"]);
}

#[test]
fn a_file_of_the_other_kind_is_named_as_such() {
    let network = labelfuse_testkit::bundled("config/networks/scenario2.toml");
    let o = labelfuse(&["simulate", "--config", network.to_str().unwrap(), "--runs", "1"]);
    assert_refused(&o, &["this is a network file", "launch"]);
    let o = labelfuse(&["launch", "--config", bundled("scenario2.toml").to_str().unwrap()]);
    assert_refused(&o, &["this is a scenario file", "simulate"]);
    let o = labelfuse(&[
        "listen",
        "--config",
        bundled("scenario2.toml").to_str().unwrap(),
        "--count",
        "1",
    ]);
    assert_refused(&o, &["this is a scenario file"]);
}

#[test]
fn two_typos_in_one_file_are_both_reported() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = edited_config(dir.path(), |t| {
        t.replacen("detection_probability =", "detection_probabilty =", 1)
            .replacen("max_hypotheses = 100", "max_hypothesis = 100", 1)
    });
    let o = labelfuse(&["check", "--config", cfg.to_str().unwrap()]);
    assert_refused(&o, &["sensor.detection_probabilty", "filter.max_hypothesis"]);
}

/// A reader that stops early (`| head -1`) ends `simulate` quietly, not
/// with a panic about a broken pipe.
#[test]
fn a_closed_pipe_is_not_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_labelfuse"))
        .args(["simulate", "--runs", "20", "--config"])
        .arg(bundled("scenario2.toml"))
        .arg("--out")
        .arg(dir.path())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Closed long before the runs end and the first line is printed.
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("panicked") && !err.contains("Broken pipe"), "{err}");
}

#[test]
fn view_refuses_what_it_cannot_show_and_stays_on_loopback() {
    let dir = tempfile::tempdir().unwrap();
    let net = labelfuse_testkit::bundled("config/networks/scenario2.toml");
    let net = net.to_str().unwrap();
    // Another host could reach it: only with the flag that says so.
    let o = labelfuse(&["view", "--config", net, "--listen", "0.0.0.0:0"]);
    assert_refused(&o, &["0.0.0.0:0 is not a loopback address", "--allow-remote"]);
    // Neither a network nor a run.
    assert_refused(&labelfuse(&["view"]), &["--config", "--replay"]);
    // A replay file that is not one, named with its line.
    let bad = dir.path().join("bad.jsonl");
    std::fs::write(&bad, "{\"method\":\"gci-lsm\",\"scan\":0,\"tracks\":[]}\nnot json\n").unwrap();
    let o = labelfuse(&["view", "--replay", bad.to_str().unwrap()]);
    assert_refused(&o, &["bad.jsonl:2:", "estimates.jsonl"]);
    let empty = dir.path().join("empty.jsonl");
    std::fs::write(&empty, "\n").unwrap();
    assert_refused(
        &labelfuse(&["view", "--replay", empty.to_str().unwrap()]),
        &["empty.jsonl: no estimates"],
    );
    assert_refused(
        &labelfuse(&["view", "--replay", "/nonexistent/run.jsonl"]),
        &["/nonexistent/run.jsonl"],
    );
    // A run of sensors the scenario given has not.
    let run = dir.path().join("run.jsonl");
    std::fs::write(&run, "{\"method\":\"sensor\",\"sensor\":7,\"scan\":0,\"tracks\":[]}\n").unwrap();
    let o = labelfuse(&[
        "view",
        "--replay",
        run.to_str().unwrap(),
        "--config",
        bundled("scenario2.toml").to_str().unwrap(),
    ]);
    assert_refused(&o, &["sensor 7", "not in this scenario"]);
    // A port taken.
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap().to_string();
    let o = labelfuse(&["view", "--replay", run.to_str().unwrap(), "--listen", &addr]);
    assert_refused(&o, &[&format!("cannot listen on {addr}")]);
}

#[test]
fn lag_adds_the_fixed_lag_figures_of_the_labeled_methods() {
    let dir = tempfile::tempdir().unwrap();
    let config = bundled("scenario2.toml");
    // Two runs of three methods, one labeled method without labels.
    let simulate = |out: &Path, extra: &[&str]| {
        let (config, out) = (config.to_str().unwrap(), out.to_str().unwrap());
        let args = [
            "simulate",
            "--config",
            config,
            "--runs",
            "2",
            "--methods",
            "local,gci-lsm,gci-phd",
            "--out",
            out,
        ];
        let o = labelfuse(&[&args[..], extra].concat());
        assert!(o.status.success(), "{}", text(&o));
        o
    };
    let out = dir.path().join("out");
    let o = simulate(&out, &["--lag", "1"]);
    assert!(text(&o).contains("gci-lsm@lag1"));
    let page = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(page.contains("<td>gci-lsm, lag 1</td>") && page.contains("<th>localisation</th>"));
    assert!(!page.contains("gci-phd, lag 1"));
    let s = summary_without_wall_time(&out);
    assert_eq!(s["lag"], 1);
    let lagged: Vec<&String> = s["lagged"].as_object().unwrap().keys().collect();
    assert_eq!(
        lagged,
        ["gci-lsm", "local"],
        "labeled methods only (keys as serde_json sorts them)"
    );
    // The lag-0 figures are those of a run without a lag.
    let plain = dir.path().join("plain");
    simulate(&plain, &[]);
    let p = summary_without_wall_time(&plain);
    assert_eq!(s["methods"], p["methods"]);
    assert_eq!(p["lag"], 0);
    assert!(p.get("lagged").is_none());
    // Bounds, on the command line and in the file.
    let o = labelfuse(&["simulate", "--config", config.to_str().unwrap(), "--lag", "101"]);
    assert_refused(&o, &["--lag must be at most 100"]);
    let bad = edited_config(dir.path(), |t| format!("{t}\n[estimate]\nlag = 1000\n"));
    let o = labelfuse(&["check", "--config", bad.to_str().unwrap()]);
    assert_refused(&o, &["estimate.lag", "expected 0 to 100, found 1000"]);
}

#[test]
fn the_unmatched_rule_and_its_floor_are_checked() {
    let dir = tempfile::tempdir().unwrap();
    let base = std::fs::read_to_string(bundled("scenario2.toml")).unwrap();
    let pinned = base
        .lines()
        .find(|l| l.starts_with("unmatched = \"drop\""))
        .expect("the paper's scenario pins the paper's rule")
        .to_owned();
    let with = |line: &'static str| {
        let pinned = pinned.clone();
        edited_config(dir.path(), move |t| t.replace(&pinned, line))
    };
    let ok = with("unmatched = \"floor\"");
    assert!(labelfuse(&["check", "--config", ok.to_str().unwrap()]).status.success());
    let o = labelfuse(&["check", "--config", with("unmatched_floor = 0.7").to_str().unwrap()]);
    assert_refused(
        &o,
        &["fusion.unmatched_floor", "expected an existence in (0, 0.5), found 0.7"],
    );
    let o = labelfuse(&["check", "--config", with("unmatched = \"keep\"").to_str().unwrap()]);
    assert_refused(&o, &["fusion.unmatched", "keep"]);
}

/// `--host` is checked before anything starts: a split network needs it
/// (for `launch`, `status` and `view`), it must name one of the network's hosts,
/// and a one-host network has none; `check` shows the placement.
#[test]
fn the_host_of_a_split_network_is_checked() {
    let networks = labelfuse_testkit::bundled("config/networks");
    let split = networks.join("scenario2-hosts.toml");
    let split = split.to_str().unwrap();
    let one = networks.join("scenario2.toml");
    let one = one.to_str().unwrap();
    for command in ["launch", "status", "view"] {
        let o = labelfuse(&[command, "--config", split]);
        assert_refused(&o, &["split over hosts (mast, cabinet): give --host NAME"]);
        let o = labelfuse(&[command, "--config", split, "--host", "nowhere"]);
        assert_refused(&o, &["no host \"nowhere\" (its hosts: mast, cabinet)"]);
        let o = labelfuse(&[command, "--config", one, "--host", "mast"]);
        assert_refused(&o, &["no host \"mast\" (its hosts: none: it runs on one host)"]);
    }
    let o = labelfuse(&["check", "--config", split]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("on 2 hosts: mast: sensors 1, 2; cabinet: sensor 3, fusion center; 6 services cross hosts"),
        "{}",
        text(&o)
    );
}

/// The bridge is its own binary: a `labelfuse` without `labelfuse-bridge`
/// beside it says how to build it, for `bridge` and for `launch --host`.
#[test]
fn without_the_bridge_binary_it_says_how_to_build_it() {
    let dir = tempfile::tempdir().unwrap();
    let bin = |name: &str| {
        let from = Path::new(LABELFUSE).with_file_name(name);
        let to = dir.path().join(name);
        std::fs::copy(&from, &to).unwrap();
        to
    };
    let labelfuse_alone = bin("labelfuse");
    bin("sensor-node");
    bin("fusion-node");
    let split = labelfuse_testkit::bundled("config/networks/scenario2-hosts.toml");
    let run = |args: &[&str]| {
        Command::new(&labelfuse_alone)
            .args(args)
            .env("RUST_LOG", "warn")
            .output()
            .unwrap()
    };
    let o = run(&["bridge", "--config", split.to_str().unwrap(), "--host", "mast"]);
    assert_refused(
        &o,
        &[
            "labelfuse-bridge not found",
            "cargo build --release -p labelfuse-bridge",
        ],
    );
    let o = run(&["launch", "--config", split.to_str().unwrap(), "--host", "mast"]);
    assert_refused(
        &o,
        &[
            "labelfuse-bridge not found",
            "cargo build --release -p labelfuse-bridge",
        ],
    );
}

/// Found from outside: `scan_period_ms = 9223372036854775807` passed `check`
/// and `launch` hung; `18446744073709551615` was refused by `check` ("u64
/// value was too large", it read the file as a scenario) but taken by
/// `launch`. Every time of a network file has a ceiling, and `check` and
/// the loader every command uses (`Network::load`) agree on every value.
#[test]
fn check_and_launch_take_the_same_network_values_within_their_ceilings() {
    use labelfuse_daemon::network::Network;
    let dir = tempfile::tempdir().unwrap();
    let base = std::fs::read_to_string(labelfuse_testkit::bundled("config/networks/scenario2.toml"))
        .unwrap()
        .replace(
            "\"../scenarios/scenario2.toml\"",
            &format!("{:?}", bundled("scenario2.toml").to_str().unwrap()),
        );
    let values = [
        "0",
        "1",
        "3600000",
        "3600001",
        "9223372036854775807",
        "18446744073709551615",
        "18446744073709551616",
        "-1",
        "1.5",
        "\"100\"",
    ];
    for key in ["scan_period_ms", "deadline_ms", "restart_backoff_ms"] {
        for v in values {
            // The key goes before the first table, so that it is top-level.
            let mut lines: Vec<String> = base.lines().filter(|l| !l.starts_with(key)).map(String::from).collect();
            let at = lines.iter().position(|l| l.starts_with('[')).unwrap();
            lines.insert(at, format!("{key} = {v}"));
            let file = dir.path().join("net.toml");
            std::fs::write(&file, lines.join("\n")).unwrap();
            let checked = labelfuse(&["check", "--config", file.to_str().unwrap()]);
            let loaded = Network::load(&file);
            assert_eq!(
                checked.status.success(),
                loaded.is_ok(),
                "{key} = {v}: check says {}, the loader {:?}",
                text(&checked),
                loaded.err().map(|e| e.to_string())
            );
            let within = v
                .parse::<u64>()
                .is_ok_and(|n| n <= 3_600_000 && (n > 0 || key != "deadline_ms"));
            assert_eq!(checked.status.success(), within, "{key} = {v}: {}", text(&checked));
            if v.parse::<u64>().is_ok() && !within {
                assert!(
                    text(&checked).contains(&format!("{key}: expected")),
                    "{key} = {v}: {}",
                    text(&checked)
                );
            }
        }
    }
}

/// A scenario whose sensors keep their own clocks runs in `simulate`,
/// `export` and `track`: exported with each sensor's own scans and times
/// and tracked back, it gives `simulate`'s run 0 to the bit, for every
/// default method, GCI-PHD's instants included.
#[test]
fn own_clocks_run_in_simulate_export_and_track() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = bundled("async.toml");
    let (csv, simulated, tracked) = export_simulate_track(&scenario, dir.path());
    let recording = std::fs::read_to_string(&csv).unwrap();
    assert!(
        recording.lines().any(|l| l.starts_with("100,1,")),
        "sensor 1 scans twice a second"
    );
    assert!(
        !recording.lines().any(|l| l.starts_with("100,3,")),
        "sensor 3 has 50 scans"
    );
    let lines = std::fs::read_to_string(simulated.join("estimates.jsonl")).unwrap();
    assert!(
        lines.contains("\"method\":\"gci-phd\",\"scan\":64,\"time\":64.0"),
        "gci-phd runs at the instants"
    );
    assert_eq!(std::fs::read_to_string(tracked.join("estimates.jsonl")).unwrap(), lines);
    // On own clocks every row needs its time.
    let untimed: String = recording
        .lines()
        .map(|l| l.rsplit_once(',').map_or(l, |(head, _)| head).to_string() + "\n")
        .collect();
    std::fs::write(&csv, untimed).unwrap();
    let o = labelfuse(&[
        "track",
        "--config",
        scenario.to_str().unwrap(),
        "--measurements",
        csv.to_str().unwrap(),
    ]);
    assert_refused(&o, &["run0.csv", "line 2", "own clocks", "needs its time"]);
}

/// A network of sensors on their own clocks whose sensor nodes scan by
/// those clocks (simulated or recorded) is paced; an unpaced one is
/// refused by key, naming the sensors, unless every sensor is fed by its
/// service.
#[test]
fn own_clocks_networks_are_paced_unless_their_sensors_are_fed() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = bundled("async.toml");
    let net = dir.path().join("net.toml");
    let network = |head: &str, sensor: &str| one_sensor_network(&scenario, head, sensor);
    std::fs::write(&net, network("scan_period_ms = 100", "")).unwrap();
    let o = labelfuse(&["check", "--config", net.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    // `check` says each sensor's clock and the fusion's instants; the
    // scenario's own file, too.
    for o in [o, labelfuse(&["check", "--config", scenario.to_str().unwrap()])] {
        let out = text(&o);
        for clock in [
            "sensor 1: position, σε 1.4 m, P_D 0.99, λc 10 per scan; field of view: the whole region; scans every 0.5 s from 0 s, jitter 0.02 s",
            "scans every 0.8 s from 0.2 s, jitter 0.02 s",
            "scans every 1.3 s from 0.45 s, jitter 0.02 s",
            "fusion: an instant every 1 s, taking posteriors up to 0.1 s after it\n",
        ] {
            assert!(out.contains(clock), "{clock:?} in {out}");
        }
    }
    for sensor in ["", "measurements = \"rec.csv\""] {
        std::fs::write(&net, network("scan_period_ms = 0", sensor)).unwrap();
        let o = labelfuse(&["check", "--config", net.to_str().unwrap()]);
        assert_refused(
            &o,
            &[
                "scan_period_ms:",
                "sensors 1 scan by their own clocks",
                "must be paced",
                "own clocks",
            ],
        );
    }
    // A recorded sensor on a paced network, and fed sensors on an unpaced one.
    export_to(&scenario, &dir.path().join("rec.csv"));
    for (head, sensor) in [
        ("scan_period_ms = 100", "measurements = \"rec.csv\""),
        ("scan_period_ms = 0", "source = \"service\""),
    ] {
        std::fs::write(&net, network(head, sensor)).unwrap();
        let o = labelfuse(&["check", "--config", net.to_str().unwrap()]);
        assert!(o.status.success(), "{head} {sensor}: {}", text(&o));
        // The run's span, not a count of scans the sensors do not share.
        assert!(
            text(&o).contains("1 fusion nodes, 65 s of scans on the sensors' own clocks "),
            "{}",
            text(&o)
        );
    }
}

/// An own-clocks recording that stops half way would leave its fusion
/// nodes without that sensor: refused by `check`, with its last scan's time.
#[test]
fn an_own_clocks_recording_that_stops_short_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = bundled("async.toml");
    let (net, rec) = (dir.path().join("net.toml"), dir.path().join("rec.csv"));
    export_to(&scenario, &rec);
    let full = std::fs::read_to_string(&rec).unwrap();
    let half: Vec<&str> = full
        .lines()
        .filter(|l| {
            l.rsplit(',')
                .next()
                .unwrap()
                .parse::<f64>()
                .ok()
                .is_none_or(|t| t < 30.0)
        })
        .collect();
    std::fs::write(&rec, half.join("\n") + "\n").unwrap();
    std::fs::write(
        &net,
        one_sensor_network(&scenario, "scan_period_ms = 100", "measurements = \"rec.csv\""),
    )
    .unwrap();
    let o = labelfuse(&["check", "--config", net.to_str().unwrap()]);
    assert_refused(
        &o,
        &[
            "sensors[0].measurements",
            "sensor 1's last scan is at 29.",
            "before the run's end at 65 s",
        ],
    );
}

/// A network of sensor 1 of `scenario` with `head` among its keys and
/// `sensor` among its sensor's, fused by one node.
fn one_sensor_network(scenario: &Path, head: &str, sensor: &str) -> String {
    format!(
        "name = \"a\"\nscenario = {:?}\n{head}\n[[sensors]]\nid = 1\n{sensor}\n[[fusion]]\nid = \"c\"\nsensors = [1]\n",
        scenario.to_str().unwrap()
    )
}

/// `labelfuse export` of run 0 of `scenario` to `out`.
fn export_to(scenario: &Path, out: &Path) {
    let o = labelfuse(&[
        "export",
        "--config",
        scenario.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
}
