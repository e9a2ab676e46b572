//! Write the truth and every sensor's measurements of one simulated run
//! as CSV (scan,sensor,kind,id,x,y,vx,vy,time; range,bearing for a range–bearing sensor).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use labelfuse::io::recording;

use super::load;

#[derive(clap::Args)]
pub struct Args {
    /// Scenario file whose run is simulated.
    #[arg(long)]
    config: PathBuf,
    /// Run index (selects the random streams).
    #[arg(long, default_value_t = 0)]
    run: u64,
    /// Scenario seed (default: the scenario's `seed`).
    #[arg(long)]
    seed: Option<u64>,
    /// Output CSV file.
    #[arg(long)]
    out: PathBuf,
}

pub fn run(args: Args) -> Result<()> {
    export(&args.config, args.run, args.seed, &args.out)
}

fn export(config: &Path, run: u64, seed: Option<u64>, out: &Path) -> Result<()> {
    let scenario = load(config, seed, None)?;
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    }
    let file = std::fs::File::create(out).with_context(|| format!("{}: cannot create", out.display()))?;
    recording::write_simulated_run(
        &scenario,
        run,
        std::io::BufWriter::new(file),
        &out.display().to_string(),
    )?;
    println!("run {run} of {} written to {}", scenario.name, out.display());
    Ok(())
}
