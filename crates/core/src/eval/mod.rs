//! The evaluation: scenarios as built objects ([`scenario`]), simulation of
//! truth and measurements ([`sim`]), the metrics ([`metrics`]), the methods
//! as runners ([`methods`]) and the Monte Carlo driver ([`montecarlo`]).
//! Uses every algorithm layer; does no I/O and reads no clock.

pub mod consensus;
pub mod instants;
pub mod methods;
pub mod metrics;
pub mod montecarlo;
pub mod run;
pub mod scenario;
pub mod sim;

pub use methods::{DEFAULT_METHODS, EvalError, Method, MethodListError, RunOutput, fusion_weights};
pub use montecarlo::{Evaluation, MethodSummary, Scores, Spread, evaluate, evaluate_recorded, quantile, score};
pub use run::run_methods;
pub use scenario::{Scenario, Sensor};
pub use sim::{
    generate_truth, simulate_run, simulate_sensor, simulate_sensor_run, truth_at, truth_at_times, truth_rows_at_times,
};
