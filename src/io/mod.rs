//! Files in and out: scenario files ([`config`]), measurement recordings
//! ([`recording`]), and an evaluation's reports ([`report`]) and figures
//! (`plots`) and `report.html` (`html`, both feature `plots`). Above [`crate::eval`]: it builds its
//! scenarios and writes its results.

pub mod config;
pub mod generate;
#[cfg(feature = "plots")]
pub mod html;
#[cfg(feature = "plots")]
pub mod plots;
pub mod recording;
pub mod report;
