//! Run the methods on recorded measurements (CSV as written by
//! `export`, or the fed sensors' measurements in a network's recording,
//! `--mcap`); truth rows, when present, are used for scoring.

use std::path::{Path, PathBuf};

use std::time::Instant;

use anyhow::{Context, Result, bail};
use labelfuse::eval::{self, Scenario};
use labelfuse::io::{recording, report};
use labelfuse::types::RunData;
use labelfuse_record::measurements::measurements_csv;

use super::{EvaluationArgs, finish, load, parse_methods, threads, with_consensus};

#[derive(clap::Args)]
pub struct Args {
    /// Scenario file giving the models and filter parameters (its
    /// `[[targets]]` are not needed; its sensors must cover the
    /// recording's).
    #[arg(long)]
    config: PathBuf,
    /// Measurements CSV (docs/formats.md).
    #[arg(long, required_unless_present = "mcap", conflicts_with = "mcap")]
    measurements: Option<PathBuf>,
    /// A network's recording (`record`, `launch --record`): the
    /// measurements its fed sensors (`source = "service"`) were sent.
    #[arg(long, value_name = "FILE.mcap")]
    mcap: Option<PathBuf>,
    #[command(flatten)]
    evaluation: EvaluationArgs,
}

pub fn run(args: Args) -> Result<()> {
    let e = &args.evaluation;
    threads(e.threads)?;
    let scenario = with_consensus(load(&args.config, None, e.lag)?, e)?;
    let methods = parse_methods(e.methods.as_deref())?;
    let (input, data) = match (&args.measurements, &args.mcap) {
        (Some(csv), _) => (csv, read_csv(csv, &scenario)?),
        (None, Some(mcap)) => (mcap, read_mcap(mcap, &scenario)?),
        (None, None) => bail!("give --measurements <file.csv> or --mcap <file.mcap>"),
    };
    let start = Instant::now();
    let evaluation = eval::evaluate_recorded(&scenario, data, &methods)
        .with_context(|| format!("{} with {}", input.display(), args.config.display()))?;
    let name = input.display().to_string();
    let data = report::DataSource::Recorded { measurements: &name };
    finish(&scenario, data, &evaluation, start.elapsed().as_secs_f64(), &e.out)
}

fn read_csv(csv: &Path, scenario: &Scenario) -> Result<RunData> {
    let file = std::fs::File::open(csv).with_context(|| format!("{}: cannot open", csv.display()))?;
    let (data, note) = recording::read_run_for_scenario(std::io::BufReader::new(file), csv, scenario)?;
    if let Some(note) = note {
        eprintln!("{note}");
    }
    Ok(data)
}

/// The fed sensors' measurements in a recording, read as the CSV of the
/// same rows would be (every check of a recording's rows applies).
fn read_mcap(mcap: &Path, scenario: &Scenario) -> Result<RunData> {
    let rec = labelfuse_record::read(mcap)?;
    let kind = |id| scenario.measurement_kind(id).unwrap_or_default();
    let (csv, taken) = measurements_csv(&rec, &kind).with_context(|| format!("{}", mcap.display()))?;
    eprintln!(
        "{}: measurements of sensor(s) {} over {} sensor scans{}{}",
        mcap.display(),
        taken.sensors.iter().map(u32::to_string).collect::<Vec<_>>().join(", "),
        taken.scans,
        if taken.refused > 0 {
            format!(", {} refused messages left out", taken.refused)
        } else {
            String::new()
        },
        if taken.repeated > 0 {
            format!(", {} repeated scans left out", taken.repeated)
        } else {
            String::new()
        },
    );
    let (data, note) = recording::read_run_for_scenario(csv.as_bytes(), mcap, scenario)?;
    if let Some(note) = note {
        eprintln!("{note}");
    }
    Ok(data)
}
