//! A map in the browser: a running network live (`--config`: the
//! region, the sensors, the consensus tracks with their 2σ ellipses and
//! tails, each sensor's local tracks, node health), or a finished run
//! with a scan slider (`--replay`). Read-only; serves on loopback.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use anyhow::{Context, Result};
use labelfuse::eval::Scenario;
use labelfuse::io::config as scenario_file;
use labelfuse_daemon::network::Network;
use labelfuse_daemon::transport;

#[derive(clap::Args)]
#[command(group(clap::ArgGroup::new("what").required(true).multiple(true).args(["config", "replay"])))]
pub struct Args {
    /// Network file to follow live; with --replay, a scenario or network
    /// file that gives the region, the sensors and the truth.
    #[arg(long)]
    config: Option<PathBuf>,
    /// A finished run to show instead: estimates.jsonl (simulate,
    /// track), a fusion node's consensus file, a `listen --out` file, or a
    /// recording (`record`, `launch --record`: a `.mcap` file, every
    /// sensor's posterior and every consensus).
    #[arg(long)]
    replay: Option<PathBuf>,
    /// With --replay and a scenario file: the measurements the run was
    /// made from (a recording as `export` writes it; `export --config S`
    /// writes run 0, the run of simulate's estimates.jsonl), drawn on
    /// request. A network file brings its sensors' own.
    #[arg(long, requires = "replay")]
    measurements: Option<PathBuf>,
    /// Address and port to serve on (port 0: any free port).
    #[arg(long, default_value = "127.0.0.1:8080")]
    listen: std::net::SocketAddr,
    /// Allow an address other than loopback: the page is then open to
    /// every host that reaches it.
    #[arg(long)]
    allow_remote: bool,
    /// On a network split over hosts: the host this runs on. It shows
    /// what reaches that host (its own nodes' messages, and what the
    /// bridges carry to its fusion nodes), and the other hosts' nodes'
    /// health from the statistics their bridges carry.
    #[arg(long)]
    host: Option<String>,
    /// Also serve each fusion node's consensus to Foxglove as it runs (in
    /// Foxglove: Open connection, Foxglove WebSocket, ws://127.0.0.1:8765),
    /// drawn as a recording's scene draws it. Live only.
    #[arg(long, conflicts_with = "replay")]
    foxglove: bool,
    /// Where --foxglove serves; loopback unless --allow-remote.
    #[arg(long, default_value = labelfuse_view::foxglove::DEFAULT_ADDR, requires = "foxglove")]
    foxglove_listen: std::net::SocketAddr,
}

pub fn run(args: Args) -> Result<()> {
    let foxglove = args.foxglove.then_some(args.foxglove_listen);
    if let Some(addr) = foxglove
        && !addr.ip().is_loopback()
        && !args.allow_remote
    {
        return Err(labelfuse_view::server::ServeError::NotLoopback(addr).into());
    }
    view(
        args.config.as_deref(),
        args.replay.as_deref().map(|r| (r, args.measurements.as_deref())),
        args.listen,
        args.allow_remote,
        args.host.as_deref(),
        foxglove,
    )
}

/// `--foxglove`'s server on its own thread, stopped with the view; its
/// end (a port taken, say) stops the view too, so that its error is seen.
fn start_foxglove(
    net: &Network,
    addr: std::net::SocketAddr,
    allow_remote: bool,
    scenes: Arc<labelfuse_view::live::SceneHub>,
    ended: Arc<AtomicBool>,
) -> std::thread::JoinHandle<Result<(), labelfuse_view::server::ServeError>> {
    use labelfuse_view::foxglove;
    let hello = (
        foxglove::server_info(&net.config.name),
        foxglove::advertise(&foxglove::channels(net)),
    );
    std::thread::spawn(move || {
        let flag = transport::termination_flag();
        let r = foxglove::serve(
            addr,
            allow_remote,
            scenes,
            hello,
            |bound| {
                println!("view: Foxglove WebSocket on ws://{bound}");
                let _ = std::io::stdout().flush();
            },
            move || flag.load(std::sync::atomic::Ordering::SeqCst),
        );
        ended.store(true, std::sync::atomic::Ordering::SeqCst);
        r
    })
}

fn view(
    config: Option<&Path>,
    replay: Option<(&Path, Option<&Path>)>,
    addr: std::net::SocketAddr,
    allow_remote: bool,
    host: Option<&str>,
    foxglove: Option<std::net::SocketAddr>,
) -> Result<()> {
    use labelfuse_view::{live, server};
    let flag = transport::termination_flag();
    let stopped = move || flag.load(std::sync::atomic::Ordering::SeqCst);
    let announce = |what: String| {
        move |bound: std::net::SocketAddr| {
            println!("view: {what} on http://{bound}/ (Ctrl-C stops)");
            let _ = std::io::stdout().flush();
        }
    };
    if let Some((file, measurements)) = replay {
        let run = read_run(file, config)?;
        let name = file.display().to_string();
        let scene = match config {
            Some(c) => replay_scene(&run, &name, c, measurements)?,
            None => run.bare_scene(&name),
        };
        let what = format!("{} ({} frames)", name, run.frames.len());
        server::serve(
            server::Content::Replay { scene, run },
            addr,
            allow_remote,
            server::Limits::default(),
            announce(what),
            stopped,
        )?;
        return Ok(());
    }
    let config = config.context("--config or --replay is required")?;
    let net = Network::load(config)?;
    net.check_host(host)?;
    let cfg = &net.config;
    let scene = live::scene(&net);
    // The server stops with the follower too, so that its error is seen.
    let follower_ended = Arc::new(AtomicBool::new(false));
    let (hub, fox) = match foxglove {
        Some(fox_addr) => {
            let scenes = Arc::new(live::SceneHub::default());
            let ended = Arc::clone(&follower_ended);
            let fox = start_foxglove(&net, fox_addr, allow_remote, Arc::clone(&scenes), ended);
            (Arc::new(live::Hub::with_scenes(scenes)), Some(fox))
        }
        None => (Arc::new(live::Hub::default()), None),
    };
    let follower = {
        let (net, hub, ended) = (net.clone(), Arc::clone(&hub), Arc::clone(&follower_ended));
        let host = host.map(str::to_owned);
        std::thread::spawn(move || {
            let r = live::follow(&net, &hub, host.as_deref());
            ended.store(true, std::sync::atomic::Ordering::SeqCst);
            r
        })
    };
    let what = format!("network `{}` (domain `{}`)", cfg.name, cfg.domain);
    let stop = move || stopped() || follower_ended.load(std::sync::atomic::Ordering::SeqCst);
    let served = server::serve(
        server::Content::Live { scene, hub },
        addr,
        allow_remote,
        server::Limits::default(),
        announce(what),
        stop,
    );
    transport::termination_flag().store(true, std::sync::atomic::Ordering::SeqCst);
    let followed = follower
        .join()
        .map_err(|_| anyhow::anyhow!("the network follower panicked"))?;
    if let Some(fox) = fox {
        fox.join()
            .map_err(|_| anyhow::anyhow!("the Foxglove server panicked"))??;
    }
    served?;
    followed?;
    Ok(())
}

/// A finished run's file, or a recording (`.mcap`), which holds every
/// track: those drawn are the ones the scenario reports.
fn read_run(file: &Path, config: Option<&Path>) -> Result<labelfuse_view::replay::Run> {
    use labelfuse_view::replay::Run;
    if file.extension().is_none_or(|e| e != "mcap") {
        return Ok(Run::read(file)?);
    }
    let threshold = match config {
        Some(c) => scene_source(c)?.0.filter.estimate_threshold,
        None => labelfuse::filter::LmbParams::default().estimate_threshold,
    };
    Ok(Run::read_recording(file, threshold)?)
}

/// A finished run's scene from a scenario or network file, with the
/// measurements the view can know: a given recording's, or the network's
/// sensors' own.
fn replay_scene(
    run: &labelfuse_view::replay::Run,
    name: &str,
    config: &Path,
    measurements: Option<&Path>,
) -> Result<labelfuse_view::scene::Scene> {
    let (scenario, scans, net) = scene_source(config)?;
    let (reports, note) = match (&net, measurements) {
        (_, Some(csv)) => (reports_of_file(csv, &scenario)?, None),
        (Some(net), None) => labelfuse_view::live::network_measurements(net),
        (None, None) => (Vec::new(), Some(NO_MEASUREMENTS.to_string())),
    };
    Ok(run
        .scene_of(name, &scenario, scans)
        .map_err(|e| anyhow::anyhow!("{}: {e}", config.display()))?
        .with_measurements(reports, note))
}

const NO_MEASUREMENTS: &str = "measurements not shown: a scenario file does not say which run this is \
    (give --measurements run.csv, the file the run was made from; `export --config S` writes run 0, \
    the run of simulate's estimates.jsonl)";

/// The scenario (and its scan count) of a scenario or network file, and
/// the network of a network file.
fn scene_source(file: &Path) -> Result<(Scenario, u32, Option<Network>)> {
    let text = std::fs::read_to_string(file).with_context(|| format!("{}: cannot read", file.display()))?;
    if scenario_file::looks_like_scenario(&text) {
        let s = scenario_file::load_scenario(file)?;
        let scans = s.scans;
        Ok((s, scans, None))
    } else {
        let net = Network::load(file)?;
        let scans = net.config.scans.unwrap_or(net.scenario.scans);
        Ok((net.scenario.clone(), scans, Some(net)))
    }
}

/// Every sensor's reports in a measurement recording, as the page draws them.
fn reports_of_file(csv: &Path, scenario: &Scenario) -> Result<Vec<labelfuse_view::scene::SceneReports>> {
    use labelfuse_view::scene::SceneReports;
    let file = std::fs::File::open(csv).with_context(|| format!("{}: cannot open", csv.display()))?;
    let (data, _) = labelfuse::io::recording::read_run_for_scenario(std::io::BufReader::new(file), csv, scenario)?;
    Ok(data
        .sensors
        .iter()
        .enumerate()
        .map(|(i, (id, reports))| {
            let own = data.clocks.as_ref().map(|c| c[i].as_slice());
            let times: Vec<f64> = (0..reports.len())
                .map(|k| data.time(k, scenario.motion.period))
                .collect();
            SceneReports::of(scenario, *id, reports, Some(own.unwrap_or(&times)))
        })
        .collect())
}
