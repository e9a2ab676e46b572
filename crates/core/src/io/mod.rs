//! Files in and out: scenario files ([`config`]), measurement recordings
//! ([`recording`]), a fusion node's consensus file ([`consensus_log`]), and
//! an evaluation's reports ([`report`]) and figures (`plots`) and
//! `report.html` (`html`, both feature `plots`). Above [`crate::eval`]: it
//! builds its scenarios and writes its results.

pub mod colour;
pub mod config;
pub mod consensus_log;
pub mod generate;
#[cfg(feature = "plots")]
pub mod html;
pub mod outputs;
#[cfg(feature = "plots")]
pub mod plots;
pub mod recording;
pub mod report;
pub mod summary;
