//! labelfuse's recordings: every message of a running network in one MCAP
//! file (`labelfuse record`, `launch --record`), one JSON channel per
//! service with its JSON Schema, and a Foxglove `SceneUpdate` of each
//! consensus, so that any MCAP reader decodes it and Foxglove draws the
//! map; read back for replay (`labelfuse replay --mcap`).
//!
//! The layers, each usable alone: [`message`] (one message as JSON, and
//! back to its bytes), [`scene`] (what Foxglove draws of a consensus),
//! [`mcap_file`] (the file), [`recorder`] (the live reader). Only the last
//! does I/O on the network.

pub mod mcap_file;
pub mod measurements;
pub mod message;
pub mod recorder;
pub mod replay;
pub mod scene;

pub use mcap_file::{Recording, RecordingError, RecordingWriter, read};
pub use recorder::{RecordError, Stopping, Summary, record};
