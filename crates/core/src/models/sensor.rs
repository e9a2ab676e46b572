//! The position sensor and the surveillance region (docs/math.md section 1).

use nalgebra::{Matrix2, Matrix2x4};
use serde::{Deserialize, Serialize};

use crate::types::Measurement;

/// An axis-aligned rectangle, the surveillance region (m).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Region {
    /// `[min, max]` along x (m).
    pub x: [f64; 2],
    /// `[min, max]` along y (m).
    pub y: [f64; 2],
}

impl Default for Region {
    fn default() -> Self {
        Self {
            x: [-1000.0, 1000.0],
            y: [-1000.0, 1000.0],
        }
    }
}

impl Region {
    /// Area in m².
    pub fn area(&self) -> f64 {
        (self.x[1] - self.x[0]) * (self.y[1] - self.y[0])
    }

    pub fn contains(&self, p: &Measurement) -> bool {
        (self.x[0]..=self.x[1]).contains(&p.x) && (self.y[0]..=self.y[1]).contains(&p.y)
    }
}

/// A position sensor `z = H x + v`, `v ~ N(0, R)`, with detection probability
/// and Poisson clutter uniform over the region.
#[derive(Clone, Debug, PartialEq)]
pub struct SensorModel {
    /// `H = [I₂, 0]`.
    pub h: Matrix2x4<f64>,
    /// `R = σε² I₂`.
    pub r: Matrix2<f64>,
    /// P_D, the probability that a present target is detected.
    pub detection_probability: f64,
    /// λc, the mean number of clutter reports per scan.
    pub clutter_rate: f64,
    pub region: Region,
}

impl SensorModel {
    /// The paper's sensor with noise standard deviation `sigma` (m).
    pub fn position(sigma: f64, detection_probability: f64, clutter_rate: f64, region: Region) -> Self {
        #[rustfmt::skip]
        let h = Matrix2x4::new(
            1.0, 0.0, 0.0, 0.0,
            0.0, 1.0, 0.0, 0.0,
        );
        Self {
            h,
            r: Matrix2::identity() * sigma * sigma,
            detection_probability,
            clutter_rate,
            region,
        }
    }

    /// Clutter intensity κ(z) = λc / area (per m²), uniform over the region.
    ///
    /// A clutter-free sensor still gets a tiny floor (10⁻⁹ reports per scan):
    /// the association costs hold `ln κ`, which must stay finite.
    pub fn clutter_intensity(&self) -> f64 {
        self.clutter_rate.max(1e-9) / self.region.area()
    }
}
