//! `labelfuse view`: a live map of a running network in the browser, or a
//! finished run with a scan slider.
//!
//! [`scene`] is what the page draws, as plain data; [`replay`] reads a
//! finished run's file into it; [`live`] follows a network's services into
//! a [`live::Hub`]; [`server`] serves the page, the scene and the events
//! over HTTP; [`foxglove`] serves each consensus as a Foxglove scene over
//! Foxglove's WebSocket protocol. It uses `labelfuse` (formats) and `labelfuse-daemon` (the
//! services it reads, as one more reader that is never a node).

pub mod foxglove;
pub mod live;
pub mod replay;
pub mod scene;
pub mod server;
