//! `labelfuse view` in a real browser: headless Chromium driven over
//! WebDriver (chromedriver). What the page shows is read from its DOM and
//! compared with the files the same run wrote; nothing is read off a
//! screenshot.
//!
//! Needs Debian's `chromium` and `chromium-driver` (`.ci/run` installs
//! them); without them the tests fail and say so.
#![allow(clippy::unwrap_used)] // test code: an unwrap is the assertion

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use fantoccini::{Client, ClientBuilder};
use serde_json::{Value, json};

const LABELFUSE: &str = env!("CARGO_BIN_EXE_labelfuse");

/// One browser at a time: the live test's latencies should not pay for
/// another test's Chromium on a 2-core machine.
static BROWSER: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn scenario2() -> PathBuf {
    labelfuse_testkit::bundled("config/scenarios/scenario2.toml")
}

/// A child process, interrupted (then killed) and reaped on drop.
struct Reaped(Child);

impl Reaped {
    fn pid(&self) -> i32 {
        self.0.id() as i32
    }

    /// Sends SIGINT and waits up to `timeout` for the exit status.
    fn interrupt(&mut self, timeout: Duration) -> Option<std::process::ExitStatus> {
        unsafe { libc::kill(self.pid(), libc::SIGINT) };
        let end = Instant::now() + timeout;
        while Instant::now() < end {
            if let Some(s) = self.0.try_wait().unwrap() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        None
    }
}

impl Drop for Reaped {
    fn drop(&mut self) {
        if self.0.try_wait().ok().flatten().is_none() && self.interrupt(Duration::from_secs(3)).is_none() {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A headless Chromium session.
struct Browser {
    client: Option<Client>,
    rt: tokio::runtime::Runtime,
    _driver: Reaped,
}

impl Browser {
    fn start() -> Self {
        let port = free_port();
        let driver = Command::new("chromedriver")
            .arg(format!("--port={port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| {
                panic!("cannot start chromedriver ({e}): install Debian's chromium and chromium-driver (.ci/run does)")
            });
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        let caps = json!({
            "browserName": "chrome",
            "goog:chromeOptions": {
                "args": ["--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--window-size=1400,900"]
            }
        });
        let Value::Object(caps) = caps else { unreachable!() };
        let url = format!("http://127.0.0.1:{port}");
        let end = Instant::now() + Duration::from_secs(20);
        let client = loop {
            let connector = hyper_util::client::legacy::connect::HttpConnector::new();
            match rt.block_on(ClientBuilder::new(connector).capabilities(caps.clone()).connect(&url)) {
                Ok(c) => break c,
                Err(e) if Instant::now() > end => panic!("no WebDriver session from chromedriver: {e}"),
                Err(_) => std::thread::sleep(Duration::from_millis(100)),
            }
        };
        Self {
            client: Some(client),
            rt,
            _driver: Reaped(driver),
        }
    }

    fn client(&self) -> &Client {
        self.client.as_ref().unwrap()
    }

    fn goto(&self, url: &str) {
        self.rt.block_on(self.client().goto(url)).unwrap();
    }

    /// Runs `script` (a function body; `arguments[0]` is `arg`) in the page.
    fn eval(&self, script: &str, arg: Value) -> Value {
        self.rt
            .block_on(self.client().execute(script, vec![arg]))
            .unwrap_or_else(|e| panic!("{script}: {e}"))
    }

    /// Evaluates `script` every 10 ms until it returns something other than
    /// null or false; that value.
    fn wait_for(&self, script: &str, timeout: Duration) -> Value {
        let end = Instant::now() + timeout;
        loop {
            let v = self.eval(script, Value::Null);
            if !(v.is_null() || v == Value::Bool(false)) {
                return v;
            }
            assert!(Instant::now() < end, "timed out waiting for: {script}");
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    fn screenshot(&self, path: &Path) {
        let png = self.rt.block_on(self.client().screenshot()).unwrap();
        std::fs::write(path, png).unwrap();
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        if let Some(c) = self.client.take() {
            let _ = self.rt.block_on(c.close());
        }
    }
}

/// `labelfuse view <args> --listen 127.0.0.1:0`, and the URL it announced.
fn serve(args: &[&str]) -> (Reaped, String) {
    serve_with_files(args, None)
}

/// [`serve`] with at most `files` open file descriptors in the view.
fn serve_with_files(args: &[&str], files: Option<u64>) -> (Reaped, String) {
    use std::os::unix::process::CommandExt;
    let mut command = Command::new(LABELFUSE);
    command
        .arg("view")
        .args(args)
        .args(["--listen", "127.0.0.1:0"])
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit());
    if let Some(n) = files {
        let limit = libc::rlimit {
            rlim_cur: n,
            rlim_max: n,
        };
        // Safety: setrlimit is async-signal-safe and touches only the child.
        unsafe {
            command.pre_exec(move || match libc::setrlimit(libc::RLIMIT_NOFILE, &limit) {
                0 => Ok(()),
                _ => Err(std::io::Error::last_os_error()),
            });
        }
    }
    let mut child = command.spawn().unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let url = line
        .split_whitespace()
        .find(|w| w.starts_with("http://"))
        .unwrap_or_else(|| panic!("no URL in {line:?}"))
        .to_string();
    (Reaped(child), url)
}

/// The labels `k:i` of a line's tracks, sorted.
fn labels_of(line: &Value) -> Vec<String> {
    let mut v: Vec<String> = line["tracks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| format!("{}:{}", t["label"][0], t["label"][1]))
        .collect();
    v.sort();
    v
}

fn read_lines(path: &Path) -> Vec<Value> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

const SHOWN: &str = "return { scan: labelfuseView.scan, \
     labels: [...document.querySelectorAll('#tracks .track')].map(e => e.dataset.label).sort() }";

/// Moves the slider to `scan` as a user would, and returns what is shown.
const MOVE_SLIDER: &str = "const s = document.getElementById('scan'); s.value = arguments[0]; \
     s.dispatchEvent(new Event('input')); \
     return [...document.querySelectorAll('#tracks .track')].map(e => e.dataset.label).sort()";

#[test]
fn a_replay_shows_each_scan_as_the_file_has_it() {
    let _one = BROWSER.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let (estimates, csv) = simulated_run0(dir.path());
    let lines = read_lines(&estimates);
    let expected = |method: &str, scan: u64| -> Vec<String> {
        let line = lines
            .iter()
            .find(|l| l["method"] == method && l["scan"] == scan)
            .unwrap();
        labels_of(line)
    };
    let (_view, url) = serve(&[
        "--replay",
        estimates.to_str().unwrap(),
        "--config",
        scenario2().to_str().unwrap(),
        "--measurements",
        csv.to_str().unwrap(),
    ]);
    let browser = Browser::start();

    browser.goto(&format!("{url}?scan=30"));
    browser.wait_for("return labelfuseView.ready", Duration::from_secs(10));
    let shown = browser.eval(SHOWN, Value::Null);
    assert_eq!(shown["scan"], 30);
    let at30 = expected("gci-lsm", 30);
    assert!(!at30.is_empty(), "scan 30 of scenario 2 has targets");
    assert_eq!(shown["labels"], json!(at30), "the paper's method is shown first");
    // The scenario's five targets as true paths, its three sensors.
    assert_eq!(
        browser.eval(
            "return document.querySelectorAll('#truth polyline').length",
            Value::Null
        ),
        5
    );
    assert_eq!(
        browser.eval(
            "return document.querySelectorAll('#sensors polygon').length",
            Value::Null
        ),
        3
    );

    for scan in [0u64, 12, 47, 64] {
        assert_eq!(
            browser.eval(MOVE_SLIDER, json!(scan)),
            json!(expected("gci-lsm", scan)),
            "scan {scan}"
        );
    }

    // Another method, from the menu.
    let local = browser.eval(
        "const m = document.getElementById('source'); m.value = 'local'; m.dispatchEvent(new Event('change')); \
         return [...document.querySelectorAll('#tracks .track')].map(e => e.dataset.label).sort()",
        Value::Null,
    );
    assert_eq!(local, json!(expected("local", 64)));

    each_sensors_tracks_behind_the_toggle(&browser, &lines);

    the_map_on_new_loads(&browser, &url);
    sensors_apart_and_the_scans_measurements(&browser, &url, &lines, &csv);
    a_click_shows_the_tracks_details(&browser, &url, &lines);
}

/// Run 0 of scenario 2 simulated (`estimates.jsonl`) and exported (its
/// measurements), in `dir`.
fn simulated_run0(dir: &Path) -> (PathBuf, PathBuf) {
    let out = dir.join("run");
    let ok = Command::new(LABELFUSE)
        .args(["simulate", "--runs", "1", "--methods", "local,gci-lsm", "--out"])
        .arg(&out)
        .arg("--config")
        .arg(scenario2())
        .stdout(Stdio::null())
        .status()
        .unwrap();
    assert!(ok.success());
    let csv = dir.join("run0.csv");
    let exported = Command::new(LABELFUSE)
        .args([
            "export",
            "--config",
            scenario2().to_str().unwrap(),
            "--out",
            csv.to_str().unwrap(),
        ])
        .status()
        .unwrap();
    assert!(exported.success());
    (out.join("estimates.jsonl"), csv)
}

/// Each sensor's local tracks behind the toggle: as many as the sensors'
/// lines hold at the scan shown (64).
fn each_sensors_tracks_behind_the_toggle(browser: &Browser, lines: &[Value]) {
    let sensors_at = |scan: u64| -> usize {
        lines
            .iter()
            .filter(|l| l["method"] == "sensor" && l["scan"] == scan)
            .map(|l| l["tracks"].as_array().unwrap().len())
            .sum()
    };
    assert_eq!(
        browser.eval("return document.querySelectorAll('#local .mark').length", Value::Null),
        0
    );
    let drawn = browser.eval(
        "const c = document.getElementById('show-sensors'); c.checked = true; c.dispatchEvent(new Event('change')); \
         return document.querySelectorAll('#local .mark').length",
        Value::Null,
    );
    assert!(sensors_at(64) > 0 && drawn == json!(sensors_at(64)), "{drawn} drawn");
}

/// What the map does on a fresh load: its colours, its zoom.
fn the_map_on_new_loads(browser: &Browser, url: &str) {
    colours_are_the_labels_own(browser, url);
    zooming_in_shows_the_ellipses(browser, url);
}

/// Found from outside: the three sensors' tracks were concentric rings on
/// the consensus dot, not told apart. Each sensor's are in a shape of its
/// own, each sensor has a toggle of its own, and the scan's measurements
/// are the recording's rows of that scan, for the sensors shown.
fn sensors_apart_and_the_scans_measurements(browser: &Browser, url: &str, lines: &[Value], csv: &Path) {
    browser.goto(&format!("{url}?scan=30&sensors=1&measurements=1"));
    browser.wait_for("return labelfuseView.ready", Duration::from_secs(10));
    let groups = "return [...document.querySelectorAll('#local .local')]\
                  .map(g => [Number(g.dataset.sensor), g.dataset.shape, g.querySelectorAll('.mark').length])";
    let drawn: Vec<(u64, String, usize)> = serde_json::from_value(browser.eval(groups, Value::Null)).unwrap();
    let tracks_of = |id: u64| {
        lines
            .iter()
            .find(|l| l["method"] == "sensor" && l["sensor"] == id && l["scan"] == 30)
            .map_or(0, |l| l["tracks"].as_array().unwrap().len())
    };
    assert_eq!(drawn.iter().map(|d| d.0).collect::<Vec<_>>(), [1, 2, 3]);
    for (id, _, n) in &drawn {
        assert_eq!(*n, tracks_of(*id), "sensor {id}");
    }
    let shapes: std::collections::BTreeSet<&str> = drawn.iter().map(|d| d.1.as_str()).collect();
    assert_eq!(shapes.len(), 3, "a shape per sensor: {drawn:?}");
    // The recording's reports of scan 30 (every row but the truth's).
    let text = std::fs::read_to_string(csv).unwrap();
    let reports_of = |ids: &[&str]| {
        text.lines()
            .filter(|l| {
                let f: Vec<&str> = l.split(',').collect();
                f[0] == "30" && ids.contains(&f[1]) && f[2] != "truth"
            })
            .count()
    };
    let shown = browser.eval("return labelfuseView.measurementsDrawn", Value::Null);
    assert!(reports_of(&["1", "2", "3"]) > 0);
    assert_eq!(shown, json!(reports_of(&["1", "2", "3"])));
    let untick = "const b = document.querySelector('#sensor-legend input[data-sensor=\"2\"]'); \
                  b.checked = false; b.dispatchEvent(new Event('change')); \
                  return [[...document.querySelectorAll('#local .local')].map(g => Number(g.dataset.sensor)), \
                          labelfuseView.measurementsDrawn]";
    assert_eq!(
        browser.eval(untick, Value::Null),
        json!([[1, 3], reports_of(&["1", "3"])]),
        "sensor 2's tracks and reports hidden, the others kept"
    );
}

/// A click on a track shows its label, existence, position, velocity and
/// covariance as the file has them, and keeps them while the slider moves.
fn a_click_shows_the_tracks_details(browser: &Browser, url: &str, lines: &[Value]) {
    browser.goto(&format!("{url}?scan=40"));
    browser.wait_for("return labelfuseView.ready", Duration::from_secs(10));
    // Pointing shows the details until the pointer leaves the map.
    let hover = "const m = document.querySelector('#tracks .track circle.mark'); \
                 m.dispatchEvent(new MouseEvent('mouseover', { bubbles: true })); \
                 const shown = [labelfuseView.details?.label, document.getElementById('details-hint').textContent]; \
                 document.getElementById('map').dispatchEvent(new MouseEvent('mouseleave')); \
                 return [...shown, document.getElementById('details').hidden]";
    let pointed = browser.eval(hover, Value::Null);
    assert!(pointed[0].is_string() && pointed[1] == "click to keep", "{pointed}");
    assert_eq!(pointed[2], true, "gone when the pointer leaves: {pointed}");
    let click = "const m = document.querySelector('#tracks .track circle.mark'); \
                 const b = m.getBoundingClientRect(); \
                 m.dispatchEvent(new MouseEvent('click', { bubbles: true, clientX: b.x + b.width / 2, clientY: b.y + b.height / 2 })); \
                 return [labelfuseView.details, document.getElementById('details').hidden, \
                         document.getElementById('details-list').textContent]";
    let got = browser.eval(click, Value::Null);
    let details = &got[0];
    assert_eq!(got[1], false, "the details are shown");
    let label = details["label"].as_str().unwrap().to_string();
    let line = lines
        .iter()
        .find(|l| l["method"] == "gci-lsm" && l["scan"] == 40)
        .unwrap();
    let track = line["tracks"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| format!("{}:{}", t["label"][0], t["label"][1]) == label)
        .unwrap();
    assert_eq!(details["x"], track["x"]);
    assert_eq!(details["cov"], track["cov"]);
    assert_eq!(details["r"], track["r"]);
    let text = got[2].as_str().unwrap();
    assert!(
        text.contains("existence") && text.contains("velocity") && text.contains("σ position"),
        "{text}"
    );
    let shot = Path::new(env!("CARGO_TARGET_TMPDIR")).join("view-details.png");
    browser.screenshot(&shot);
    eprintln!("screenshot: {}", shot.display());
    // Kept on the next scan, for the same label.
    let next = browser.eval(MOVE_SLIDER, json!(41));
    assert!(next.as_array().unwrap().contains(&json!(label)), "{next}");
    assert_eq!(
        browser.eval("return labelfuseView.details?.label", Value::Null),
        json!(label)
    );
}

/// Found from outside: the 2σ ellipses, 1–3 m across in a 2 km view, were
/// never visible, with no zoom. Ten wheel steps in about a track make its
/// ellipse 1.25¹⁰ ≈ 9.3 times larger on screen while its mark keeps its
/// size; a drag moves the view; "reset view" shows the whole region again.
fn zooming_in_shows_the_ellipses(browser: &Browser, url: &str) {
    browser.goto(&format!("{url}?scan=40"));
    browser.wait_for("return labelfuseView.ready", Duration::from_secs(10));
    let sizes = "const g = document.querySelector('#tracks .track'); \
                 const e = g.querySelector('ellipse').getBoundingClientRect(); \
                 const m = g.querySelector('circle.mark').getBoundingClientRect(); \
                 return [e.width, m.width, labelfuseView.zoom, g.dataset.label]";
    let before = browser.eval(sizes, Value::Null);
    // Found from outside: the truth was drawn as whole paths with no mark
    // of where each target is now; each target present at scan 40 has one.
    let sc = labelfuse::io::config::load_scenario(&scenario2()).unwrap();
    let present = labelfuse::eval::generate_truth(&sc.targets, sc.scans, &sc.motion).scans[40].len();
    assert_eq!(
        browser.eval("return labelfuseView.truthMarked", Value::Null),
        json!(present)
    );
    let wheel = "const g = document.querySelector('#tracks .track circle.mark').getBoundingClientRect(); \
                 const map = document.getElementById('map'); \
                 for (let i = 0; i < 10; i++) map.dispatchEvent(new WheelEvent('wheel', \
                   { deltaY: -100, clientX: g.x + g.width / 2, clientY: g.y + g.height / 2, bubbles: true, cancelable: true })); \
                 return labelfuseView.zoom";
    let zoom = browser.eval(wheel, Value::Null).as_f64().unwrap();
    assert!((zoom - 1.25f64.powi(10)).abs() < 1e-6, "zoom {zoom}");
    let after = browser.eval(sizes, Value::Null);
    let shot = Path::new(env!("CARGO_TARGET_TMPDIR")).join("view-zoomed.png");
    browser.screenshot(&shot);
    eprintln!("screenshot: {}", shot.display());
    assert_eq!(after[3], before[3], "the same track, under the pointer");
    let grown = after[0].as_f64().unwrap() / before[0].as_f64().unwrap();
    assert!((grown / zoom - 1.0).abs() < 0.05, "ellipse {before} -> {after}");
    let mark = after[1].as_f64().unwrap() / before[1].as_f64().unwrap();
    assert!(
        (mark - 1.0).abs() < 0.05,
        "the mark keeps its size: {before} -> {after}"
    );
    let drag = "const map = document.getElementById('map'); const b0 = map.getAttribute('viewBox'); \
                const at = (type, x) => map.dispatchEvent(new PointerEvent(type, { pointerId: 1, clientX: x, clientY: 300, bubbles: true })); \
                at('pointerdown', 500); at('pointermove', 600); at('pointerup', 600); \
                return [b0, map.getAttribute('viewBox')]";
    let moved = browser.eval(drag, Value::Null);
    assert_ne!(moved[0], moved[1], "a drag pans");
    let reset = browser.eval(
        "document.getElementById('reset-view').click(); return labelfuseView.zoom",
        Value::Null,
    );
    assert_eq!(reset.as_f64(), Some(1.0));
    assert_eq!(
        browser.eval(sizes, Value::Null)[0],
        before[0],
        "back to the whole region"
    );
}

/// Found from outside: a label's colour changed from one load to the next.
/// Now each mark has its label's own colour (the one tracks.svg gives it),
/// on every load.
fn colours_are_the_labels_own(browser: &Browser, url: &str) {
    let fills = "return [...document.querySelectorAll('#tracks .track')]\
                 .map(g => [g.dataset.label, g.querySelector('circle.mark').getAttribute('fill')])";
    let mut loads = Vec::new();
    for _ in 0..2 {
        browser.goto(&format!("{url}?scan=40"));
        browser.wait_for("return labelfuseView.ready", Duration::from_secs(10));
        loads.push(browser.eval(fills, Value::Null));
    }
    assert_eq!(loads[0], loads[1], "the same colours on a second load");
    let marks = loads[0].as_array().unwrap();
    assert!(!marks.is_empty());
    for m in marks {
        let label = m[0].as_str().unwrap();
        let (k, i) = label.split_once(':').unwrap();
        let expected = labelfuse::io::colour::label_hex([k.parse().unwrap(), i.parse().unwrap()]);
        assert_eq!(m[1], json!(expected), "label {label}");
    }
}

/// A fusion node's consensus on own clocks: the page names each line a
/// fusion instant and gives each contributor the age of what it gave; a
/// line without ages (a scan) keeps its "scan".
#[test]
fn a_replay_at_fusion_instants_shows_each_inputs_age() {
    let _one = BROWSER.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("center.jsonl");
    std::fs::write(
        &file,
        concat!(
            r#"{"method":"gci-lsm","scan":11,"time":11.0,"tracks":[],"contributors":["sensor/1","sensor/3"],"ages":[-0.01,0.15]}"#,
            "\n",
            r#"{"method":"gci-lsm","scan":12,"time":12.0,"tracks":[],"contributors":["sensor/1","sensor/2","sensor/3"],"ages":[0.05,0.58,1.15]}"#,
            "\n",
            r#"{"method":"gci-lsm","scan":13,"time":13.0,"tracks":[],"contributors":["sensor/1","sensor/2"]}"#,
            "\n",
        ),
    )
    .unwrap();
    let scenario = labelfuse_testkit::bundled("config/scenarios/async.toml");
    let (_view, url) = serve(&[
        "--replay",
        file.to_str().unwrap(),
        "--config",
        scenario.to_str().unwrap(),
    ]);
    let browser = Browser::start();
    browser.goto(&format!("{url}?scan=12"));
    browser.wait_for("return labelfuseView.ready", Duration::from_secs(10));
    let panel = "return [document.getElementById('f-scan-label').textContent, \
                 document.getElementById('f-contributors').textContent]";
    assert_eq!(
        browser.eval(panel, Value::Null),
        json!([
            "instant",
            "sensor/1 (0.05 s old), sensor/2 (0.58 s old), sensor/3 (1.15 s old)"
        ])
    );
    browser.eval(MOVE_SLIDER, json!(11));
    assert_eq!(
        browser.eval(panel, Value::Null),
        json!(["instant", "sensor/1 (0.01 s after), sensor/3 (0.15 s old)"])
    );
    browser.eval(MOVE_SLIDER, json!(13));
    assert_eq!(browser.eval(panel, Value::Null), json!(["scan", "sensor/1, sensor/2"]));
    // The address follows the slider, so that it can be sent on.
    let search = browser.eval("return location.search", Value::Null);
    assert!(search.as_str().unwrap().contains("scan=13"), "{search}");

    // Found from outside: `?source=local` on a consensus file fell back to
    // the consensus without a word, and `&sensors=1` drew a legend and
    // nothing. Each is now a note.
    browser.goto(&format!("{url}?scan=12&source=local&sensors=1&measurements=1"));
    browser.wait_for("return labelfuseView.ready", Duration::from_secs(10));
    // Measurements asked for where the view cannot know them: said why.
    let why = browser.eval(
        "return document.getElementById('measurements-note').textContent",
        Value::Null,
    );
    assert!(why.as_str().unwrap().contains("give --measurements run.csv"), "{why}");
    let note = browser.eval("return document.getElementById('note').textContent", Value::Null);
    let note = note.as_str().unwrap();
    assert!(
        note.contains("no source “local”") && note.contains("showing gci-lsm"),
        "{note}"
    );
    assert!(note.contains("no sensors' local tracks"), "{note}");
    assert_eq!(
        browser.eval("return document.getElementById('sensor-legend').hidden", Value::Null),
        json!(true)
    );
}

/// A network file of scenario 2 at 10 Hz in a domain of its own, `scans` long.
fn live_network(dir: &Path, domain: &str, scans: u32) -> PathBuf {
    let text = labelfuse_testkit::scenario2_network(domain, 100, 50, &format!("scans = {scans}"));
    let file = dir.join("net.toml");
    std::fs::write(&file, text).unwrap();
    file
}

/// CPU time (user + system) of a process so far, from /proc.
fn cpu_seconds(pid: i32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
    // Fields after the command name, which is in parentheses.
    let fields: Vec<&str> = stat.rsplit_once(')').unwrap().1.split_whitespace().collect();
    let ticks: f64 = fields[11].parse::<f64>().unwrap() + fields[12].parse::<f64>().unwrap();
    ticks / unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    sorted[((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len()) - 1]
}

/// What the page draws is the consensus the fusion node wrote (in `out`)
/// for the scan it shows, each track with its tail.
fn assert_drawn_as_written(browser: &Browser, out: &Path) {
    let shown = browser.eval(
        "return { scan: labelfuseView.scan, \
         labels: [...document.querySelectorAll('#tracks .track')].map(e => e.dataset.label).sort(), \
         tails: document.querySelectorAll('#tails polyline').length }",
        Value::Null,
    );
    let scan = shown["scan"].as_u64().unwrap();
    let file = out.join("center.jsonl");
    let end = Instant::now() + Duration::from_secs(5);
    let line = loop {
        if let Some(l) = file
            .exists()
            .then(|| read_lines(&file))
            .and_then(|ls| ls.into_iter().find(|l| l["scan"] == scan))
        {
            break l;
        }
        assert!(Instant::now() < end, "scan {scan} never reached the consensus file");
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(!labels_of(&line).is_empty(), "scan {scan} has tracks");
    assert_eq!(shown["labels"], json!(labels_of(&line)), "scan {scan}");
    assert_eq!(
        shown["tails"],
        json!(labels_of(&line).len()),
        "scan {scan}: a tail per track"
    );
}

/// The map's latency (send of the consensus to drawn on the page) and the
/// view's CPU, over the next 200 scans at 10 Hz (not counting the frames
/// a screenshot held up), printed.
fn measure_the_map(browser: &Browser, view_pid: i32) {
    browser.eval("labelfuseView.latencies.length = 0", Value::Null);
    let cpu0 = (cpu_seconds(view_pid), Instant::now());
    browser.wait_for("return labelfuseView.latencies.length >= 200", Duration::from_secs(40));
    let cpu = (cpu_seconds(view_pid) - cpu0.0) / cpu0.1.elapsed().as_secs_f64();
    let mut latencies: Vec<f64> =
        serde_json::from_value(browser.eval("return labelfuseView.latencies", Value::Null)).unwrap();
    assert!(latencies.iter().all(|l| l.is_finite()));
    latencies.sort_by(f64::total_cmp);
    // Found from outside: the fusion node's latencies, the upper edges of
    // its histogram's buckets, read as exact values. They are bounds now.
    let fusion = browser.eval("return document.getElementById('f-latency').textContent", Value::Null);
    assert!(fusion.as_str().unwrap().starts_with("p50 < "), "{fusion}");
    eprintln!(
        "map latency over {} scans: p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms; view CPU {:.1} % of a core",
        latencies.len(),
        quantile(&latencies, 0.5),
        quantile(&latencies, 0.99),
        latencies[latencies.len() - 1],
        100.0 * cpu
    );
}

/// Found from outside: a page opened late showed only the latest frame.
/// A page loaded after scan 65 has every scan so far (fewer than the 600
/// kept), looks back 50 scans (to one with targets: scenario 2's are gone
/// by scan 65), shows that scan as the fusion node wrote it with
/// each track's sources on a click, stays there while the network goes on,
/// and follows the newest again on "back to live".
fn a_late_page_looks_back_and_follows_again(browser: &Browser, url: &str, out: &Path) {
    browser.goto(url);
    let newest = browser.wait_for(
        "return labelfuseView.ready && labelfuseView.following && labelfuseView.newest >= 65 && labelfuseView.newest",
        Duration::from_secs(10),
    );
    let newest = newest.as_u64().unwrap();
    let first = browser.eval("return Number(document.getElementById('scan').min)", Value::Null);
    assert_eq!(first, json!(0), "the whole run so far is kept");
    let back = newest - 50;
    browser.eval(MOVE_SLIDER, json!(back));
    std::thread::sleep(Duration::from_millis(500));
    let state = "return [labelfuseView.scan, labelfuseView.following, labelfuseView.newest, \
                 document.getElementById('to-live').hidden]";
    let looked = browser.eval(state, Value::Null);
    assert_eq!(looked[0], json!(back), "{looked}");
    assert_eq!(looked[1], false);
    assert!(looked[2].as_u64().unwrap() > newest, "the network went on: {looked}");
    assert_eq!(looked[3], false, "'back to live' is offered");
    assert_drawn_as_written(browser, out);
    let click = "const m = document.querySelector('#tracks .track circle.mark'); \
                 m.dispatchEvent(new MouseEvent('click', { bubbles: true })); \
                 return labelfuseView.details.sources";
    let sources = browser.eval(click, Value::Null);
    assert!(
        sources
            .as_array()
            .unwrap()
            .iter()
            .any(|s| s.as_str().unwrap().starts_with("sensor/")),
        "a consensus track's sources: {sources}"
    );
    let shot = Path::new(env!("CARGO_TARGET_TMPDIR")).join("view-looked-back.png");
    browser.screenshot(&shot);
    eprintln!("screenshot: {}", shot.display());
    browser.eval("document.getElementById('to-live').click()", Value::Null);
    browser.wait_for(
        "return labelfuseView.following && labelfuseView.scan === labelfuseView.newest && labelfuseView.scan",
        Duration::from_secs(5),
    );
}

/// Kill sensor 2: its row and its mark turn red within a second of the
/// kill, and the others carry on, the consensus without it.
fn a_killed_sensor_turns_red(browser: &Browser, shot: &Path) {
    let pid = browser.wait_for("return labelfuseView.nodes['sensor/2']?.pid", Duration::from_secs(5));
    let pid = pid.as_i64().unwrap() as i32;
    assert_eq!(
        browser.eval(
            "return document.querySelector('tr[data-node=\"sensor/2\"]').dataset.state",
            Value::Null
        ),
        "running"
    );
    // Timed from the kill to the page drawing the row red (the page's own
    // clock, the same as this one), not to when a poll here sees it.
    let killed = SystemTime::now().duration_since(UNIX_EPOCH).unwrap();
    unsafe { libc::kill(pid, libc::SIGKILL) };
    browser.wait_for(
        "return document.querySelector('tr[data-node=\"sensor/2\"]').dataset.state === 'dead'",
        Duration::from_secs(5),
    );
    let shown = browser.eval("return labelfuseView.nodes['sensor/2'].since", Value::Null);
    let red = Duration::from_millis(shown.as_u64().unwrap()).saturating_sub(killed);
    browser.screenshot(&shot.with_file_name("view-dead.png"));
    assert_eq!(
        browser.eval(
            "return [...document.querySelectorAll('#sensors polygon.dead')].map(p => p.dataset.sensor)",
            Value::Null
        ),
        json!(["2"]),
        "its mark on the map turns red too"
    );
    eprintln!("sensor 2 shown dead {} ms after its kill", red.as_millis());
    assert!(red < Duration::from_secs(1), "shown dead after {red:?}");
    // The others carry on, and the consensus goes on without it.
    browser.wait_for(
        "const c = document.getElementById('f-contributors').textContent; \
         return c.includes('sensor/1') && !c.includes('sensor/2')",
        Duration::from_secs(5),
    );
    assert_eq!(
        browser.eval(
            "return document.querySelector('tr[data-node=\"sensor/1\"]').dataset.state",
            Value::Null
        ),
        "running"
    );
}

#[test]
fn a_live_network_is_drawn_as_it_runs_and_a_killed_sensor_turns_red() {
    let _one = BROWSER.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let domain = format!("lfv{}_live", std::process::id());
    let net = live_network(dir.path(), &domain, 400);
    let out = dir.path().join("out");
    let mut launch = Reaped(
        Command::new(LABELFUSE)
            .args(["launch", "--quiet", "--config"])
            .arg(&net)
            .arg("--out")
            .arg(&out)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let (mut view, url) = serve(&["--config", net.to_str().unwrap()]);
    let browser = Browser::start();
    browser.goto(&url);
    // By scan 15 of scenario 2, two targets have been tracked for a while.
    browser.wait_for(
        "return labelfuseView.ready && labelfuseView.scan >= 15",
        Duration::from_secs(20),
    );

    assert_drawn_as_written(&browser, &out);

    // A look at the page while the targets are there.
    browser.wait_for("return labelfuseView.scan >= 35", Duration::from_secs(10));
    let shot = Path::new(env!("CARGO_TARGET_TMPDIR")).join("view-live.png");
    browser.screenshot(&shot);
    eprintln!("screenshot: {}", shot.display());

    a_late_page_looks_back_and_follows_again(&browser, &url, &out);
    measure_the_map(&browser, view.pid());
    a_killed_sensor_turns_red(&browser, &shot);

    // Ctrl-C ends the view cleanly; launch is stopped the same way.
    let status = view
        .interrupt(Duration::from_secs(5))
        .expect("view did not stop on SIGINT");
    assert!(status.success(), "{status:?}");
    drop(browser);
    launch.interrupt(Duration::from_secs(10));

    // The consensus file replays without a scenario: every scan as written.
    let file = out.join("center.jsonl");
    let lines = read_lines(&file);
    let (_replay, url) = serve(&["--replay", file.to_str().unwrap()]);
    let browser = Browser::start();
    let probe = lines.iter().rev().find(|l| !labels_of(l).is_empty()).unwrap();
    let scan = probe["scan"].as_u64().unwrap();
    browser.goto(&format!("{url}?scan={scan}"));
    browser.wait_for("return labelfuseView.ready", Duration::from_secs(10));
    assert_eq!(
        browser.eval(SHOWN, Value::Null),
        json!({"scan": scan, "labels": labels_of(probe)})
    );
    labelfuse_daemon::transport::remove_domain_leftovers(&domain);
}

/// Sends `request` on a new connection to `addr` and returns the first line
/// of the answer (within `timeout`), keeping the connection open.
fn ask(addr: &str, request: &str, timeout: Duration) -> (std::net::TcpStream, String) {
    use std::io::Write;
    let mut stream = std::net::TcpStream::connect(addr).unwrap();
    stream.set_read_timeout(Some(timeout)).unwrap();
    stream.write_all(request.as_bytes()).unwrap();
    let mut reader = BufReader::new(stream.try_clone().unwrap());
    let mut status = String::new();
    reader.read_line(&mut status).unwrap();
    (stream, status.trim_end().to_string())
}

/// Found by a slow HTTP client: with 200 file descriptors, 248 connections
/// that never finished their request made the view unreachable until they
/// were released. Now a new connection takes the place of the oldest
/// waiting one, and each has the head timeout to send its request.
#[test]
fn half_open_connections_do_not_starve_the_view() {
    use std::io::{Read, Write};
    let dir = tempfile::tempdir().unwrap();
    let net = live_network(dir.path(), &format!("lfv{}_starve", std::process::id()), 50);
    let (_view, url) = serve_with_files(&["--config", net.to_str().unwrap()], Some(200));
    let addr = url.trim_start_matches("http://").trim_end_matches('/').to_string();
    let target: std::net::SocketAddr = addr.parse().unwrap();

    let held: Vec<std::net::TcpStream> = (0..300)
        .map(|i| {
            let mut s = std::net::TcpStream::connect_timeout(&target, Duration::from_secs(2))
                .unwrap_or_else(|e| panic!("half-open connection {i}: {e} (the view stopped accepting)"));
            s.write_all(b"GET / HTTP/1.1\r\nHost: view\r\n").unwrap();
            s
        })
        .collect();
    let (_, status) = ask(&addr, "GET / HTTP/1.1\r\nHost: view\r\n\r\n", Duration::from_secs(5));
    assert_eq!(
        status, "HTTP/1.1 200 OK",
        "a whole request beside 300 half-open connections"
    );

    // Every half-open connection is closed by the view: the older ones as
    // newer ones took their places, the rest at the head timeout (5 s).
    for (i, mut s) in held.into_iter().enumerate() {
        s.set_read_timeout(Some(Duration::from_secs(15))).unwrap();
        let mut buf = [0u8; 256];
        match s.read(&mut buf) {
            Ok(_) => {}
            Err(e) if e.kind() == std::io::ErrorKind::ConnectionReset => {}
            Err(e) => panic!("half-open connection {i} is still open after 15 s: {e}"),
        }
    }
}

/// Event streams are capped (32 at once): the next is answered 503, and a
/// place is free again when a stream's client goes.
#[test]
fn event_streams_past_the_cap_are_answered_503() {
    let dir = tempfile::tempdir().unwrap();
    let net = live_network(dir.path(), &format!("lfv{}_streams", std::process::id()), 50);
    let (_view, url) = serve(&["--config", net.to_str().unwrap()]);
    let addr = url.trim_start_matches("http://").trim_end_matches('/').to_string();
    let events = "GET /events HTTP/1.1\r\nHost: view\r\nAccept: text/event-stream\r\n\r\n";
    let mut open: Vec<_> = (0..32)
        .map(|_| {
            let (s, status) = ask(&addr, events, Duration::from_secs(5));
            assert_eq!(status, "HTTP/1.1 200 OK");
            s
        })
        .collect();
    let (_, status) = ask(&addr, events, Duration::from_secs(5));
    assert_eq!(status, "HTTP/1.1 503 Service Unavailable", "the 33rd event stream");
    let (_, status) = ask(
        &addr,
        "GET /scene.json HTTP/1.1\r\nHost: view\r\n\r\n",
        Duration::from_secs(5),
    );
    assert_eq!(
        status, "HTTP/1.1 200 OK",
        "other requests are served beside the streams"
    );

    drop(open.pop());
    let end = Instant::now() + Duration::from_secs(40);
    loop {
        let (s, status) = ask(&addr, events, Duration::from_secs(5));
        if status == "HTTP/1.1 200 OK" {
            open.push(s);
            break;
        }
        assert!(
            Instant::now() < end,
            "the closed stream's place was not freed: {status}"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
}

/// The next text or binary message of a WebSocket, within 20 s.
async fn next_message<S>(ws: &mut S) -> tokio_tungstenite::tungstenite::Message
where
    S: futures_util::Stream<
            Item = Result<tokio_tungstenite::tungstenite::Message, tokio_tungstenite::tungstenite::Error>,
        > + Unpin,
{
    use futures_util::StreamExt;
    loop {
        let m = tokio::time::timeout(Duration::from_secs(20), ws.next())
            .await
            .expect("a message within 20 s")
            .expect("the socket open")
            .unwrap();
        if m.is_text() || m.is_binary() {
            return m;
        }
    }
}

/// `view --foxglove` (item 3 of the Foxglove issue): a client asking for
/// Foxglove's subprotocol completes the handshake, gets `serverInfo` and
/// the advertised scene channel of the fusion node, subscribes, and
/// receives its consensus as a `foxglove.SceneUpdate` while the network
/// runs, framed as the protocol says; a client without the subprotocol is
/// refused, and so is a non-loopback address without --allow-remote.
#[test]
fn foxglove_receives_the_scene_over_its_websocket_protocol() {
    let refused = Command::new(LABELFUSE)
        .args([
            "view",
            "--config",
            "x.toml",
            "--foxglove",
            "--foxglove-listen",
            "0.0.0.0:8765",
        ])
        .output()
        .unwrap();
    assert!(!refused.status.success());
    assert!(String::from_utf8_lossy(&refused.stderr).contains("--allow-remote"));

    let dir = tempfile::tempdir().unwrap();
    let domain = format!("lfv{}_fox", std::process::id());
    let net = live_network(dir.path(), &domain, 60);
    let mut view = Reaped(
        Command::new(LABELFUSE)
            .args(["view", "--config", net.to_str().unwrap(), "--listen", "127.0.0.1:0"])
            .args(["--foxglove", "--foxglove-listen", "127.0.0.1:0"])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let mut lines = BufReader::new(view.0.stdout.take().unwrap()).lines();
    let ws_url = loop {
        let line = lines.next().expect("the view's address lines").unwrap();
        if let Some(at) = line.find("ws://") {
            break line[at..].trim().to_string();
        }
    };
    let mut launch = Reaped(
        Command::new(LABELFUSE)
            .args(["launch", "--quiet", "--config"])
            .arg(&net)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(a_foxglove_session(&ws_url));
    launch.interrupt(Duration::from_secs(10));
    let status = view
        .interrupt(Duration::from_secs(5))
        .expect("view did not stop on SIGINT");
    assert!(status.success(), "{status:?}");
    labelfuse_daemon::transport::remove_domain_leftovers(&domain);
}

/// The client's side of the Foxglove test: a refused handshake, then one
/// that asks for the subprotocol, the server's two messages, a
/// subscription, and scenes until one draws a track.
async fn a_foxglove_session(ws_url: &str) {
    use futures_util::SinkExt;
    use tokio_tungstenite::tungstenite::Message;
    use tokio_tungstenite::tungstenite::client::IntoClientRequest;
    assert!(
        tokio_tungstenite::connect_async(ws_url).await.is_err(),
        "no subprotocol: refused"
    );
    let mut request = ws_url.into_client_request().unwrap();
    request
        .headers_mut()
        .insert("sec-websocket-protocol", "foxglove.websocket.v1".parse().unwrap());
    let (mut ws, response) = tokio_tungstenite::connect_async(request).await.unwrap();
    assert_eq!(response.headers()["sec-websocket-protocol"], "foxglove.websocket.v1");
    let info: Value = serde_json::from_str(next_message(&mut ws).await.to_text().unwrap()).unwrap();
    assert_eq!(info["op"], "serverInfo");
    let adv: Value = serde_json::from_str(next_message(&mut ws).await.to_text().unwrap()).unwrap();
    assert_eq!(adv["op"], "advertise");
    let channel = &adv["channels"][0];
    assert_eq!(channel["schemaName"], "foxglove.SceneUpdate");
    assert!(
        channel["topic"]
            .as_str()
            .unwrap()
            .ends_with("/fusion/center/consensus/scene")
    );
    let subscribe = json!({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": channel["id"]}]});
    ws.send(Message::text(subscribe.to_string())).await.unwrap();
    // Scenes until one draws a track (scenario 2's first target comes
    // within a few scans).
    loop {
        let m = next_message(&mut ws).await;
        let bytes = m.into_data();
        assert_eq!(bytes[0], 1, "a message-data frame");
        assert_eq!(u32::from_le_bytes(bytes[1..5].try_into().unwrap()), 7);
        let scene: Value = serde_json::from_slice(&bytes[13..]).unwrap();
        let ids: Vec<&str> = scene["entities"]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| e["id"].as_str().unwrap())
            .collect();
        assert!(ids.contains(&"sensors"), "{ids:?}");
        if ids.iter().any(|id| id.starts_with("track/")) {
            break;
        }
    }
}
