//! The daemons (feature `daemon`): the wire codec ([`wire`]), the iceoryx2
//! transport ([`transport`], the only module that touches iceoryx2),
//! network files ([`network`]), the sensor node ([`sensor_node`]) and what
//! feeds it measurements ([`producer`]), the
//! fusion node as a pure [`scheduler`] inside a thin shell
//! ([`fusion_node`]), the supervisor of `labelfuse launch` ([`supervisor`])
//! `labelfuse listen` ([`listen`]) and `labelfuse status` ([`status`]),
//! placement over several hosts ([`hosts`]) and, with feature `hosts`,
//! the bridge that carries services between them (`bridge`). The top layer: uses all the others.
//! These modules read the clock: pacing and deadlines are wall-clock matters.

#[cfg(feature = "hosts")]
pub mod bridge;
pub mod consensus_log;
pub mod fusion_node;
pub mod hosts;
pub mod listen;
pub mod network;
pub mod node;
pub mod producer;
pub mod scheduler;
pub mod sensor_node;
pub mod stats;
pub mod status;
pub mod supervisor;
pub mod transport;
pub mod wire;

pub use node::{Ending, NodeError};
