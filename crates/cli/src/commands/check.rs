//! Validate a scenario or network file and print every problem with its
//! key path.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Result, bail};
use labelfuse::eval::Scenario;
use labelfuse::io::config::{self as scenario_file, ConfigError};
use labelfuse_daemon::network::{Network, hosts};
use labelfuse_daemon::producer;

#[derive(clap::Args)]
pub struct Args {
    /// Scenario or network file (which one is recognised from its keys).
    #[arg(long)]
    config: PathBuf,
}

pub fn run(args: Args) -> Result<()> {
    check(&args.config)
}

/// `check`'s line of a network: its nodes, its span and its pace, and its
/// hosts.
fn network_line(n: &Network) -> String {
    let fed = producer::fed_sensors(n);
    let pace = if fed.len() == n.config.sensors.len() {
        "paced by their producers".to_string()
    } else if n.config.scan_period_ms == 0 {
        "as fast as the slowest node".to_string()
    } else {
        format!("every {} ms", n.config.scan_period_ms)
    };
    // On own clocks the sensors' scans differ: the run's span.
    let span = if n.scenario.synchronous() {
        format!("{} scans", n.scans())
    } else {
        let seconds = f64::from(n.scans()) * n.scenario.motion.period;
        format!("{seconds} s of scans on the sensors' own clocks")
    };
    let mut line = format!(
        "network `{}`: {} sensor nodes ({} fed by their measurement service), {} fusion nodes, {span} {pace}",
        n.config.name,
        n.config.sensors.len(),
        fed.len(),
        n.config.fusion.len(),
    );
    if !n.config.hosts.is_empty() {
        let _ = write!(
            line,
            "; on {} hosts: {}",
            n.config.hosts.len(),
            hosts::placement(&n.config)
        );
        let crossing = n.crossings();
        let _ = write!(line, "; {} services cross hosts", crossing.len());
    }
    line
}

fn check(config: &Path) -> Result<()> {
    let text = scenario_file::read_file(config)?;
    let result = if scenario_file::looks_like_network(&text) {
        Network::from_toml(&text, config).map(|n| (network_line(&n), n.scenario))
    } else {
        scenario_file::parse_scenario(&text, config).map(|s: Scenario| {
            let line = format!(
                "scenario `{}`, {} sensors, {} targets, {} scans",
                s.name,
                s.sensors.len(),
                s.targets.len(),
                s.scans
            );
            (line, s)
        })
    };
    match result {
        Ok((summary, scenario)) => {
            println!("{}: ok ({summary})", config.display());
            // Own clocks: each sensor's, and the fusion's instants.
            let own = !scenario.synchronous();
            for s in &scenario.sensors {
                let clock = if own {
                    format!("; scans {}", s.clock.describe())
                } else {
                    String::new()
                };
                println!("  sensor {}: {}{clock}", s.id, s.model.describe());
            }
            if own {
                let period = scenario.fusion.period.unwrap_or(scenario.motion.period);
                let max_age = scenario
                    .fusion
                    .max_age
                    .map_or(String::new(), |a| format!(", an input older than {a} s left out"));
                let tolerance = scenario.fusion_tolerance();
                let implied = if scenario.fusion.tolerance.is_none() {
                    " (five times the jitter)"
                } else {
                    ""
                };
                let tolerance = if tolerance > 0.0 {
                    format!(", taking posteriors up to {tolerance} s after it{implied}")
                } else {
                    String::new()
                };
                println!("  fusion: an instant every {period} s{tolerance}{max_age}");
            }
            if let Some(c) = &scenario.consensus {
                let (ids, positions) = scenario.sensor_layout();
                // A checked file's graph builds.
                if let Ok(g) = labelfuse::fusion::network::graph_of(c, &ids, &positions) {
                    println!(
                        "  consensus: {} round(s) of {} with {} weights, over {}",
                        c.rounds,
                        c.method.as_str(),
                        c.weights.as_str(),
                        g.describe(&ids)
                    );
                }
            }
            Ok(())
        }
        Err(e @ ConfigError::Io { .. }) => Err(e.into()),
        Err(e) => {
            for p in e.problems() {
                println!("{}: {p}", config.display());
            }
            bail!("{}: invalid", config.display())
        }
    }
}
