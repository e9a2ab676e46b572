//! Run the methods on recorded measurements (CSV as written by
//! `export`); truth rows, when present, are used for scoring.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use labelfuse::eval;
use labelfuse::io::{recording, report};

use super::{EvaluationArgs, finish, load, parse_methods, threads};

#[derive(clap::Args)]
pub struct Args {
    /// Scenario file giving the models and filter parameters (its
    /// `[[targets]]` are not needed; its sensors must cover the
    /// recording's).
    #[arg(long)]
    config: PathBuf,
    /// Measurements CSV (docs/formats.md).
    #[arg(long)]
    measurements: PathBuf,
    #[command(flatten)]
    evaluation: EvaluationArgs,
}

pub fn run(args: Args) -> Result<()> {
    let e = &args.evaluation;
    threads(e.threads)?;
    track(&args.config, &args.measurements, e.lag, e.methods.as_deref(), &e.out)
}

fn track(config: &Path, measurements: &Path, lag: Option<usize>, methods: Option<&str>, out: &Path) -> Result<()> {
    let scenario = load(config, None, lag)?;
    let methods = parse_methods(methods)?;
    let file = std::fs::File::open(measurements).with_context(|| format!("{}: cannot open", measurements.display()))?;
    let input = std::io::BufReader::new(file);
    let (data, note) = recording::read_run_for_scenario(input, measurements, &scenario)?;
    if let Some(note) = note {
        eprintln!("{note}");
    }
    let start = Instant::now();
    let evaluation = eval::evaluate_recorded(&scenario, data, &methods)
        .with_context(|| format!("{} with {}", measurements.display(), config.display()))?;
    let name = measurements.display().to_string();
    let data = report::DataSource::Recorded { measurements: &name };
    finish(&scenario, data, &evaluation, start.elapsed().as_secs_f64(), out)
}
