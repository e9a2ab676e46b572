//! Where a fused track came from.

use std::fmt;

use serde::{Deserialize, Serialize};

use super::{Label, Track};

/// An input of a fusion: a sensor's local filter, or another fusion node's
/// consensus (by its index in the network's `[[fusion]]` list). The two
/// spaces are distinct, so a sensor numbered like a fusion node never
/// collides with it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Source {
    Sensor(u32),
    Fusion(u32),
}

impl fmt::Display for Source {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Source::Sensor(id) => write!(f, "sensor {id}"),
            Source::Fusion(index) => write!(f, "fusion node #{index}"),
        }
    }
}

/// A fused track with the local tracks it came from.
#[derive(Clone, Debug, PartialEq)]
pub struct FusedTrack {
    pub track: Track,
    /// `(source, its label)` of every contributing track.
    pub sources: Vec<(Source, Label)>,
}
