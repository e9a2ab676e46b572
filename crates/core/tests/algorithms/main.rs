//! The algorithm tests, one binary (one link): every formula against an
//! independent computation (brute force, numerical integration, closed
//! forms), the file formats, and end-to-end properties of the filters.
//! Test code: it unwraps what a test would fail on.
#![allow(clippy::unwrap_used)]

mod common;

mod assignment;
mod clocks;
mod consensus;
mod coverage;
mod formats;
mod fusion;
mod gaussian;
mod generate;
mod kalman;
mod lag;
mod lmb_update;
mod metrics;
mod sensors;
mod spatial;
mod time;
mod tracking;
