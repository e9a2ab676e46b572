//! The models of the world the filters assume: constant-velocity motion
//! with survival, the position sensor with clutter over a region, and the
//! birth models. Uses [`crate::numerics`] and [`crate::types`].

pub mod birth;
pub mod motion;
pub mod sensor;

pub use birth::{AdaptiveBirth, BirthKind, BirthLocation, BirthModel};
pub use motion::MotionModel;
pub use sensor::{Region, SensorModel};
