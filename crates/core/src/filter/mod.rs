//! The local filters of one sensor behind one interface, [`Filter`]:
//! `step(scan, measurements) -> posterior`. The LMB filter ([`lmb`]) is the
//! local filter of every labeled fusion method; the GM-PHD filter ([`phd`])
//! that of the GCI-PHD baseline. [`lag`] makes the fixed-lag estimates of
//! any labeled posterior. Uses [`crate::numerics`], [`crate::types`]
//! and [`crate::models`].

pub mod lag;
pub mod lmb;
pub mod phd;

pub use lmb::{LmbFilter, LmbParams};
pub use phd::{PhdFilter, PhdParams};

use crate::numerics::gaussian::NumericError;
use crate::types::{Estimate, Measurement};

/// A filter of one sensor's measurements, scan by scan.
pub trait Filter {
    /// What the filter believes after a step: tracks, or an intensity.
    type Posterior: ?Sized + ToOwned;

    /// Processes the measurements of scan `scan` and returns the posterior.
    fn step(&mut self, scan: u32, measurements: &[Measurement]) -> Result<&Self::Posterior, FilterError>;

    /// The posterior after the last step (empty before the first).
    fn posterior(&self) -> &Self::Posterior;

    /// Replaces the posterior, e.g. with a fused one fed back as the prior of
    /// the next scan.
    fn set_posterior(&mut self, posterior: <Self::Posterior as ToOwned>::Owned);

    /// The targets reported after the last step.
    fn estimates(&self) -> Vec<Estimate>;
}

/// Failure of one filter step.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FilterError {
    #[error("scan {scan}")]
    Numeric {
        scan: u32,
        #[source]
        cause: NumericError,
    },
}
