//! The local filters of one sensor behind one interface, [`Filter`]:
//! `step(scan, measurements) -> posterior`. The LMB filter ([`lmb`]) is the
//! local filter of every labeled fusion method; the GM-PHD filter ([`phd`])
//! that of the GCI-PHD baseline. [`lag`] makes the fixed-lag estimates of
//! any labeled posterior. Uses [`crate::numerics`], [`crate::types`]
//! and [`crate::models`].

pub mod lag;
pub mod lmb;
pub mod phd;

pub use lmb::{LmbFilter, LmbParams, predict_tracks};
pub use phd::{PhdFilter, PhdParams};

use crate::models::{MotionModel, Transition};
use crate::numerics::gaussian::NumericError;
use crate::types::{Estimate, Measurement};

/// A filter of one sensor's measurements, scan by scan.
pub trait Filter {
    /// What the filter believes after a step: tracks, or an intensity.
    type Posterior: ?Sized + ToOwned;

    /// Processes the measurements of scan `scan`, taken at `time` (s), and
    /// returns the posterior. The filter predicts over the time since its
    /// last scan (docs/math.md section 17); a time that is not after it is
    /// refused.
    fn step(&mut self, scan: u32, time: f64, measurements: &[Measurement]) -> Result<&Self::Posterior, FilterError>;

    /// The posterior after the last step (empty before the first).
    fn posterior(&self) -> &Self::Posterior;

    /// Replaces the posterior, e.g. with a fused one fed back as the prior of
    /// the next scan.
    fn set_posterior(&mut self, posterior: <Self::Posterior as ToOwned>::Owned);

    /// Replaces the posterior with one at `time` (s), a fused posterior of
    /// a fusion instant fed back (docs/math.md section 18): the next scan
    /// predicts from `time`; the births the last scan proposed keep their
    /// rate, their densities moved to `time`, and the next scan's births
    /// are those of the interval since `time`.
    fn set_posterior_at(&mut self, posterior: <Self::Posterior as ToOwned>::Owned, time: f64);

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
    /// A scan's time is not after the last one's, or not finite.
    #[error("scan {scan} at t = {time} s is not after the previous scan (t = {})", previous.map_or("none".into(), |p| format!("{p} s")))]
    Time {
        scan: u32,
        previous: Option<f64>,
        time: f64,
    },
}

/// The motion from the last scan's time `previous` to scan `scan` at
/// `time`, or why `time` cannot follow it. Before the first scan there is
/// nothing to predict but births: they are taken as over one period.
pub(crate) fn interval(
    motion: &MotionModel,
    previous: Option<f64>,
    scan: u32,
    time: f64,
) -> Result<Transition, FilterError> {
    match previous {
        _ if !time.is_finite() => Err(FilterError::Time { scan, previous, time }),
        Some(p) if time <= p => Err(FilterError::Time { scan, previous, time }),
        Some(p) => Ok(motion.over(time - p)),
        None => Ok(motion.over(motion.period)),
    }
}
