//! Write a random scenario file of any size: straight-line targets in a
//! square region whose side (2000·√(N/5) m) keeps scenario 2's target
//! density, sensors around its border, and (prior birth) one birth
//! location at every target's birth point. The same seed gives the same
//! file; run it with `simulate --config <file>`.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use labelfuse::io::config as scenario_file;
use labelfuse::io::generate;
use labelfuse::models::{BirthKind, MeasurementKind};
use labelfuse_daemon::network::Network;

/// The filters' birth model, as `--birth` names it.
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum GenerateBirth {
    Prior,
    Adaptive,
}

/// The sensors' model, as `--sensor-model` names it.
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum GenerateModel {
    Position,
    RangeBearing,
}

#[derive(clap::Args)]
pub struct Args {
    /// Number of targets N.
    #[arg(long, default_value_t = 100)]
    targets: usize,
    /// Number of sensors.
    #[arg(long, default_value_t = 3)]
    sensors: usize,
    /// λc, mean clutter reports per scan and sensor.
    #[arg(long, default_value_t = 10.0)]
    clutter: f64,
    /// Birth model of the filters: `prior` (a location per target birth
    /// point) or `adaptive` (births from unexplained measurements).
    #[arg(long, value_enum, default_value_t = GenerateBirth::Prior)]
    birth: GenerateBirth,
    /// Number of scans.
    #[arg(long, default_value_t = 30)]
    scans: u32,
    /// Seed of the targets (and the scenario's seed for its measurements).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Output scenario file.
    #[arg(long)]
    out: PathBuf,
    /// Also write a network file running the scenario as processes (one
    /// sensor node per sensor, one fusion node), for `launch`.
    #[arg(long)]
    network: Option<PathBuf>,
    /// What the sensors measure: `position` (the paper's sensor) or
    /// `range-bearing` (σr 10 m, σθ 0.01 rad, from the sensor's position).
    #[arg(long, value_enum, default_value_t = GenerateModel::Position)]
    sensor_model: GenerateModel,
    /// Each sensor's field of view, full angle in degrees, facing the
    /// region's centre (default: the whole region).
    #[arg(long)]
    fov_deg: Option<f64>,
    /// Each sensor's field of view's range, m (default with --fov-deg: the
    /// region's diagonal).
    #[arg(long)]
    max_range: Option<f64>,
    /// The network's real-time period per scan (ms).
    #[arg(long, default_value_t = 100, requires = "network")]
    period_ms: u64,
    /// The network's iceoryx2 domain, the prefix of its shared memory (1–32
    /// letters, digits, '-' or '_'; default: one of its own,
    /// `lf_gen_n<N>_s<S>_`, so that it shares nothing with other networks).
    #[arg(long, requires = "network", value_parser = domain)]
    domain: Option<String>,
}

fn domain(s: &str) -> Result<String, String> {
    if labelfuse_daemon::network::valid_name(s) {
        Ok(s.to_string())
    } else {
        Err(format!("expected 1-32 letters, digits, '-' or '_', found {s:?}"))
    }
}

pub fn run(args: Args) -> Result<()> {
    let spec = generate::GenerateSpec {
        targets: args.targets,
        sensors: args.sensors,
        clutter_rate: args.clutter,
        birth: match args.birth {
            GenerateBirth::Prior => BirthKind::Prior,
            GenerateBirth::Adaptive => BirthKind::Adaptive,
        },
        scans: args.scans,
        seed: args.seed,
        sensor_view: generate::SensorView {
            model: match args.sensor_model {
                GenerateModel::Position => MeasurementKind::Position,
                GenerateModel::RangeBearing => MeasurementKind::RangeBearing,
            },
            fov_deg: args.fov_deg,
            max_range: args.max_range,
        },
    };
    generate_scenario(&spec, &args.out)?;
    match args.network {
        Some(net) => {
            let domain = args
                .domain
                .unwrap_or_else(|| format!("lf_gen_n{}_s{}_", spec.targets, spec.sensors));
            generate_network(&spec, &args.out, &net, args.period_ms, &domain)
        }
        None => Ok(()),
    }
}

fn generate_scenario(spec: &generate::GenerateSpec, out: &Path) -> Result<()> {
    let problems = spec.problems();
    if !problems.is_empty() {
        bail!("{}", problems.join("\n"));
    }
    let text = generate::scenario_toml(spec);
    // What was generated must load as it will be loaded.
    scenario_file::parse_scenario(&text, out)?;
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    }
    std::fs::write(out, text).with_context(|| format!("{}: cannot write", out.display()))?;
    println!(
        "{}: {} targets, {} sensors, {} scans written to {}",
        generate::scenario_name(spec),
        spec.targets,
        spec.sensors,
        spec.scans,
        out.display()
    );
    Ok(())
}

fn generate_network(
    spec: &generate::GenerateSpec,
    scenario: &Path,
    out: &Path,
    period_ms: u64,
    domain: &str,
) -> Result<()> {
    let dir = out
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let scenario_abs =
        std::path::absolute(scenario).with_context(|| format!("{}: cannot resolve", scenario.display()))?;
    let dir_abs = std::path::absolute(dir).with_context(|| format!("{}: cannot resolve", dir.display()))?;
    // Relative when the scenario is under the network's folder, else absolute.
    let path = scenario_abs.strip_prefix(&dir_abs).unwrap_or(&scenario_abs);
    let text = generate::network_toml(spec, &path.display().to_string(), period_ms, domain);
    std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    std::fs::write(out, text).with_context(|| format!("{}: cannot write", out.display()))?;
    // What was written must load as `launch` will load it.
    Network::load(out)?;
    println!("network for it written to {}", out.display());
    Ok(())
}
