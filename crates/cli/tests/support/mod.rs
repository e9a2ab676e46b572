//! The process tests' own helper: a rogue publisher (the shared ones are in
//! `labelfuse-testkit`).

pub mod rogue;
