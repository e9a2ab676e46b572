//! The models of the world the filters assume: constant-velocity motion
//! with survival, each sensor's clock, the position and range–bearing sensors with their fields
//! of view and clutter, and the
//! birth models. Uses [`crate::numerics`] and [`crate::types`].

pub mod birth;
pub mod clock;
pub mod motion;
pub mod sensor;

pub use birth::{AdaptiveBirth, BirthKind, BirthLocation, BirthModel};
pub use clock::Clock;
pub use motion::{MotionModel, Transition};
pub use sensor::{FieldOfView, MeasurementKind, Nonlinear, Region, SensorModel};
