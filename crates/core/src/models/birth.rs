//! Birth models (docs/math.md section 3): adaptive birth (ABP), where every
//! measurement proposes a new track for the next scan, and prior-knowledge
//! birth (PBP), a fixed list of birth locations added every scan.

use nalgebra::Vector4;
use serde::{Deserialize, Serialize};

use crate::types::{Measurement, State, StateCov};

/// Which birth procedure a filter uses.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BirthKind {
    /// ABP: births proposed by the measurements of the previous scan.
    #[default]
    Adaptive,
    /// PBP: births at the configured locations, every scan.
    Prior,
}

/// Parameters of adaptive birth.
///
/// A measurement `z` of scan k proposes a track at scan k+1 with
/// `r_B(z) = min(r_Bmax, λB (1 − r_U(z)) / Σ_ξ (1 − r_U(ξ)))` and density
/// `N(x; [z, 0, 0], P_B)`, predicted one scan with the motion model (so the
/// birth's position spread covers the distance travelled in that scan).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdaptiveBirth {
    /// r_Bmax, the largest existence probability of one birth.
    pub max_existence: f64,
    /// λB, the expected number of births per scan.
    pub expected_births: f64,
    /// Position standard deviation of P_B (m).
    pub position_std: f64,
    /// Velocity standard deviation of P_B (m/s).
    pub velocity_std: f64,
}

impl Default for AdaptiveBirth {
    fn default() -> Self {
        // r_Bmax = 0.03 (docs/math.md section 11). λB = 0.3 lets r_B reach that cap with
        // the ~10 unexplained reports of a typical scan, so that a new target
        // is confirmed (r > 0.5) on its second detection; σp = 3σε, and
        // 30 m/s covers the scenarios' speeds (up to 25 m/s).
        Self {
            max_existence: 0.03,
            expected_births: 0.3,
            position_std: 4.2,
            velocity_std: 30.0,
        }
    }
}

impl AdaptiveBirth {
    /// `r_B(z)` for each measurement, given `r_U(z)`, the probability that the
    /// update assigned `z` to an existing track.
    pub fn existence(&self, assigned: &[f64]) -> Vec<f64> {
        let unexplained: f64 = assigned.iter().map(|r| (1.0 - r).max(0.0)).sum();
        assigned
            .iter()
            .map(|r| {
                if unexplained <= 0.0 {
                    0.0
                } else {
                    (self.expected_births * (1.0 - r).max(0.0) / unexplained).min(self.max_existence)
                }
            })
            .collect()
    }

    /// The birth density `N([z, 0, 0], P_B)` at the scan of `z`.
    pub fn density(&self, z: &Measurement) -> (State, StateCov) {
        let (sp, sv) = (self.position_std.powi(2), self.velocity_std.powi(2));
        (
            Vector4::new(z.x, z.y, 0.0, 0.0),
            StateCov::from_diagonal(&Vector4::new(sp, sp, sv, sv)),
        )
    }
}

/// One prior-knowledge birth location.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BirthLocation {
    /// Mean position `[x, y]` (m).
    pub position: [f64; 2],
    /// Mean velocity `[vx, vy]` (m/s).
    #[serde(default)]
    pub velocity: [f64; 2],
    /// Position standard deviation (m).
    #[serde(default = "default_location_position_std")]
    pub position_std: f64,
    /// Velocity standard deviation (m/s).
    #[serde(default = "default_location_velocity_std")]
    pub velocity_std: f64,
    /// r_B, the existence probability of a birth here (per scan).
    #[serde(default = "default_location_existence")]
    pub existence: f64,
}

fn default_location_position_std() -> f64 {
    10.0
}
fn default_location_velocity_std() -> f64 {
    10.0
}
fn default_location_existence() -> f64 {
    0.03
}

impl BirthLocation {
    /// A location at `position` with zero mean velocity and the default
    /// spreads and r_B (10 m, 10 m/s, 0.03).
    pub fn at(position: [f64; 2]) -> Self {
        Self {
            position,
            velocity: [0.0, 0.0],
            position_std: default_location_position_std(),
            velocity_std: default_location_velocity_std(),
            existence: default_location_existence(),
        }
    }

    /// The birth density `N([p, v], diag(σp², σp², σv², σv²))`.
    pub fn density(&self) -> (State, StateCov) {
        let (sp, sv) = (self.position_std.powi(2), self.velocity_std.powi(2));
        (
            Vector4::new(self.position[0], self.position[1], self.velocity[0], self.velocity[1]),
            StateCov::from_diagonal(&Vector4::new(sp, sp, sv, sv)),
        )
    }
}

/// The birth model of a filter: the procedure and its parameters.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BirthModel {
    /// `adaptive` (ABP) or `prior` (PBP).
    pub kind: BirthKind,
    /// Parameters used when `kind = "adaptive"`.
    pub adaptive: AdaptiveBirth,
    /// Birth locations used when `kind = "prior"`.
    pub locations: Vec<BirthLocation>,
}

impl BirthModel {
    /// Prior-knowledge birth (PBP) at the given locations.
    pub fn prior(locations: Vec<BirthLocation>) -> Self {
        Self {
            kind: BirthKind::Prior,
            adaptive: AdaptiveBirth::default(),
            locations,
        }
    }
}
