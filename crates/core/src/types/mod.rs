//! Plain data shared by every layer: states and measurements, labels,
//! tracks and estimates, where a fused track came from, and the data of a
//! run (truth and reports). No behaviour beyond constructors and accessors;
//! uses only [`crate::numerics`] (a track's density is a Gaussian mixture).

mod ellipse;
mod run;
mod source;
mod state;
mod track;

pub use ellipse::Ellipse;
pub use run::{Origin, RunData, ScanReports, TargetSpec, Truth, TruthPoint};
pub use source::{FusedTrack, Source};
pub use state::{Measurement, State, StateCov};
pub use track::{Estimate, Label, Track, extract_estimates};
