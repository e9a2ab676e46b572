//! One run of the methods, in the data's setting: scan by scan when every
//! sensor keeps the reference clock ([`super::methods`]), at the fusion
//! instants when the sensors keep their own ([`super::instants`]).

use crate::types::RunData;

use super::methods::{EvalError, Method, RunOutput};
use super::scenario::Scenario;

/// Runs `methods` on one run's data. With `all_sensors`, every sensor's
/// local LMB is run and its estimates kept (for plots); otherwise only what
/// the methods need.
pub fn run_methods(
    scenario: &Scenario,
    data: &RunData,
    methods: &[Method],
    run: u64,
    all_sensors: bool,
) -> Result<RunOutput, EvalError> {
    match data.clocks {
        Some(_) => super::instants::run_methods_at_instants(scenario, data, methods, run, all_sensors),
        None => super::methods::run_methods_by_scan(scenario, data, methods, run, all_sensors),
    }
}
