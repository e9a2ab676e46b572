//! labelfuse's daemons, over the algorithms of the `labelfuse` crate.
//!
//! | module | owns |
//! |---|---|
//! | [`wire`] | the message codec: header, records read in place, checks, MAC, statistics record |
//! | [`transport`] | the iceoryx2 ports, services and waits (the only module that touches iceoryx2) |
//! | [`network`] | network files, their checks, and placement over hosts |
//! | [`node`] | what every node shares: errors, claims, statistics publishing |
//! | [`scheduler`] | the fusion node's pure scan scheduler (the clock passed in) |
//! | [`instants`] | its pure scheduler at fusion instants, for sensors on their own clocks |
//! | [`sensor_node`], [`producer`] | a sensor node and what feeds it measurements |
//! | [`fusion_node`] | the fusion node: the pure fold, its sinks, its ports and its loop |
//! | [`supervisor`], [`listen`], [`status`], [`stats`] | the operator's side: `launch`, `listen`, `status` |
//! | [`process`] | what a binary sets up first: logging, termination signals |
//!
//! It uses `labelfuse` (types, filters, fusion, formats) and nothing above
//! it: the bridge between hosts (`labelfuse-bridge`), the view
//! (`labelfuse-view`) and the command line (`labelfuse-cli`) use it. These
//! modules read the clock: pacing and deadlines are wall-clock matters.

pub mod consensus_node;
pub mod fusion_node;
pub mod instants;
pub mod listen;
pub mod network;
pub mod node;
pub mod process;
pub mod producer;
pub mod scheduler;
pub mod sensor_node;
pub mod stats;
pub mod status;
pub mod supervisor;
pub mod transport;
pub mod wire;

pub use node::{Ending, NodeError};
