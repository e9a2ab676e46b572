//! Monte Carlo evaluation of a scenario: OSPA, cardinality and OSPA(2)
//! per method, averaged over runs, with CSV tables and SVG figures.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Result, bail};
use labelfuse::eval;
use labelfuse::io::report;

use super::{EvaluationArgs, finish, load, parse_methods, progress, threads, with_consensus};

#[derive(clap::Args)]
pub struct Args {
    /// Scenario file (e.g. config/scenarios/scenario2.toml).
    #[arg(long)]
    config: PathBuf,
    /// Monte Carlo runs (default: the scenario's `runs`).
    #[arg(long)]
    runs: Option<usize>,
    /// Scenario seed (default: the scenario's `seed`).
    #[arg(long)]
    seed: Option<u64>,
    #[command(flatten)]
    evaluation: EvaluationArgs,
}

pub fn run(args: Args) -> Result<()> {
    let e = &args.evaluation;
    threads(e.threads)?;
    simulate(&args.config, args.runs, args.seed, e)
}

fn simulate(config: &Path, runs: Option<usize>, seed: Option<u64>, e: &EvaluationArgs) -> Result<()> {
    let scenario = with_consensus(load(config, seed, e.lag)?, e)?;
    let (methods, out) = (parse_methods(e.methods.as_deref())?, &e.out);
    let runs = runs.unwrap_or(scenario.runs);
    if runs == 0 {
        bail!("--runs must be at least 1");
    }
    let bar = progress(runs as u64, "{msg} [{bar:40}] {pos}/{len} runs, {elapsed} (eta {eta})");
    bar.set_message(scenario.name.clone());
    let start = Instant::now();
    let evaluation = eval::evaluate(&scenario, runs, &methods, &|| bar.inc(1))?;
    let wall_s = start.elapsed().as_secs_f64();
    bar.finish_and_clear();
    let data = report::DataSource::Simulated { seed: scenario.seed };
    finish(&scenario, data, &evaluation, wall_s, out)
}
