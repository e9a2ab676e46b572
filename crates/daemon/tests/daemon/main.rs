//! The daemon library's tests, one binary, in process: the wire codec and
//! its checks, network files and host placement, the fusion scheduler, and
//! fuzzing of the decoders and the file parsers. The processes themselves
//! are tested in `labelfuse-cli` (its `tests/`), beside their binaries.
//! Test code: it unwraps what a test would fail on.
#![allow(clippy::unwrap_used)]

mod fuzz;
mod instants;
mod network;
mod pacing;
mod replay;
mod scheduler;
mod wire;
