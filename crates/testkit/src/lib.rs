//! What labelfuse's tests and benchmarks share: the repository's bundled
//! files, a network file of scenario 2, the reading of a consensus file and
//! its check against the in-process estimates, network namespaces for the
//! two-host tests and bench, and the posteriors the IPC benchmarks send.
//! Test code: it panics on what a test would fail on.
#![allow(clippy::unwrap_used, clippy::missing_panics_doc)]

pub mod netns;
pub mod posteriors;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};

/// The repository's root (where `config/` is).
pub fn repo_root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
}

/// A file of the repository, by its path from the root
/// (`config/scenarios/scenario2.toml`), made absolute.
pub fn bundled(path: &str) -> PathBuf {
    let p = repo_root().join(path);
    p.canonicalize().unwrap_or(p)
}

/// The text of a network file of the bundled scenario 2: three sensors, one
/// fusion node `center`, no restarts, in the iceoryx2 domain `domain`;
/// `extra` lines go at the top (`scans = 400`, a key file).
pub fn scenario2_network(domain: &str, period_ms: u64, deadline_ms: u64, extra: &str) -> String {
    let scenario = bundled("config/scenarios/scenario2.toml");
    format!(
        r#"name = "s2"
scenario = "{}"
scan_period_ms = {period_ms}
deadline_ms = {deadline_ms}
domain = "{domain}"
restart = "never"
{extra}

[[sensors]]
id = 1
[[sensors]]
id = 2
[[sensors]]
id = 3

[[fusion]]
id = "center"
sensors = [1, 2, 3]
"#,
        scenario.display()
    )
}

/// A consensus file's lines equal the in-process estimates, scan by scan:
/// the same labels in the same order, states to 1e-9.
pub fn assert_same_as_in_process(lines: &[serde_json::Value], expected: &[Vec<labelfuse::types::Estimate>]) {
    assert_eq!(lines.len(), expected.len());
    for (line, want) in lines.iter().zip(expected) {
        let scan = line["scan"].as_u64().unwrap();
        let got = line["tracks"].as_array().unwrap();
        assert_eq!(got.len(), want.len(), "scan {scan}");
        for (g, w) in got.iter().zip(want) {
            let l = w.label.unwrap();
            assert_eq!(g["label"], serde_json::json!([l.birth_scan, l.index]), "scan {scan}");
            for d in 0..4 {
                let x = g["x"][d].as_f64().unwrap();
                assert!((x - w.state[d]).abs() <= 1e-9, "scan {scan}: {x} vs {}", w.state[d]);
            }
        }
    }
}

/// The complete JSON lines of a consensus file (none when it is not there
/// yet). A node may be writing it: a last line without its newline is not
/// complete yet, and is left for the next read.
pub fn read_lines(path: &std::path::Path) -> Vec<serde_json::Value> {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let complete = text.rfind('\n').map_or("", |end| &text[..end]);
    complete.lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

/// A consensus line's contributors (`sensor/1`, `fusion/left`, …).
pub fn contributors(line: &serde_json::Value) -> Vec<String> {
    line["contributors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c.as_str().unwrap().to_string())
        .collect()
}

/// A consensus line's track labels as the view names them (`"3:1"`).
pub fn drawn_labels(line: &serde_json::Value) -> Vec<Option<String>> {
    line["tracks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| Some(format!("{}:{}", t["label"][0], t["label"][1])))
        .collect()
}

/// `labelfuse launch --config config --out out extra…` started with its
/// output piped and warnings logged (`labelfuse` the binary's path).
pub fn start_launch(labelfuse: &str, config: &Path, out: &Path, extra: &[&str]) -> Child {
    Command::new(labelfuse)
        .args([
            "launch",
            "--config",
            config.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .args(extra)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// A process's stdout then stderr, as text.
pub fn output_text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// A command refused what it was given: it failed, without a panic, and
/// its output names every one of `needles`.
pub fn assert_refused(o: &Output, needles: &[&str]) {
    let t = output_text(o);
    assert!(!o.status.success(), "accepted: {t}");
    assert!(!t.contains("panicked"), "panicked: {t}");
    for n in needles {
        assert!(t.contains(n), "missing `{n}` in: {t}");
    }
}

/// Pids of running node processes (`sensor-node`, `fusion-node`) whose
/// command line mentions every needle.
pub fn pids_with(needles: &[&str]) -> Vec<i32> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<i32>() else {
            continue;
        };
        let Ok(cmd) = std::fs::read(e.path().join("cmdline")) else {
            continue;
        };
        let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
        let state = std::fs::read_to_string(e.path().join("stat")).unwrap_or_default();
        let zombie = state.split(") ").nth(1).is_some_and(|s| s.starts_with('Z'));
        if needles.iter().all(|n| cmd.contains(n))
            && !zombie
            && (cmd.contains("sensor-node") || cmd.contains("fusion-node"))
        {
            out.push(pid);
        }
    }
    out
}
