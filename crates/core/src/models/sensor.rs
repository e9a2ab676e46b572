//! The sensors and the surveillance region (docs/math.md sections 1 and 15):
//! the paper's position sensor `z = H x + v`, the range–bearing radar
//! `z = (‖p − s‖, atan2(p_y − s_y, p_x − s_x)) + v`, and a sensor's field of
//! view, which sets where it detects (P_D(x)) and where its clutter falls (κ(z)).

use std::f64::consts::PI;

use nalgebra::{Cholesky, Matrix2, Matrix2x4, Matrix4x2, Vector2, Vector4};
use serde::{Deserialize, Serialize};

use crate::numerics::gaussian::{NumericError, symmetrise};
use crate::numerics::kalman::{Innovation, UpdateTerms, wrap_angle};
use crate::types::{Measurement, State, StateCov};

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

/// What a sensor measures.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MeasurementKind {
    /// `z = [p_x, p_y] + v` (the paper's sensor).
    #[default]
    Position,
    /// `z = [range, bearing] + v` from the sensor's position: range in m,
    /// bearing in rad counter-clockwise from +x, in (−π, π].
    RangeBearing,
}

/// How a nonlinear measurement updates a Gaussian component.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Nonlinear {
    /// The unscented transform (docs/math.md section 15).
    #[default]
    Ukf,
    /// First-order linearisation at the component's mean.
    Ekf,
}

/// A sensor's field of view: the annular sector of ranges
/// `[min_range, max_range]` around the direction `orientation`, within
/// `±half_angle` of it (`half_angle = π`: all around). Edges included.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FieldOfView {
    /// m, at least 0.
    #[serde(default)]
    pub min_range: f64,
    /// m, above `min_range`.
    pub max_range: f64,
    /// rad, counter-clockwise from +x.
    #[serde(default)]
    pub orientation: f64,
    /// rad, in (0, π].
    #[serde(default = "all_around")]
    pub half_angle: f64,
}

fn all_around() -> f64 {
    PI
}

impl FieldOfView {
    /// Whether the point `p` is inside, seen from `origin`.
    pub fn contains(&self, origin: [f64; 2], p: [f64; 2]) -> bool {
        let (dx, dy) = (p[0] - origin[0], p[1] - origin[1]);
        let range = dx.hypot(dy);
        self.contains_polar(range, dy.atan2(dx))
    }

    /// Whether the range and bearing `(range, bearing)` are inside.
    pub fn contains_polar(&self, range: f64, bearing: f64) -> bool {
        (self.min_range..=self.max_range).contains(&range)
            && (self.half_angle >= PI || wrap_angle(bearing - self.orientation).abs() <= self.half_angle)
    }

    /// The area of the sector, `half_angle (max² − min²)` (m²).
    pub fn area(&self) -> f64 {
        self.half_angle * (self.max_range.powi(2) - self.min_range.powi(2))
    }

    /// The sector's extent in range and bearing, `2 half_angle (max − min)` (m rad).
    pub fn polar_extent(&self) -> f64 {
        2.0 * self.half_angle * (self.max_range - self.min_range)
    }
}

/// A sensor: what it measures and with what noise, where it detects and with
/// what probability, and its Poisson clutter.
#[derive(Clone, Debug, PartialEq)]
pub struct SensorModel {
    pub kind: MeasurementKind,
    /// `H = [I₂, 0]` (position sensors; unused by a range–bearing one).
    pub h: Matrix2x4<f64>,
    /// `R`: `σε² I₂`, or `diag(σr², σθ²)` for range–bearing.
    pub r: Matrix2<f64>,
    /// P_D, the probability that a present target inside the field of view
    /// is detected.
    pub detection_probability: f64,
    /// λc, the mean number of clutter reports per scan.
    pub clutter_rate: f64,
    pub region: Region,
    /// Where the sensor stands `[x, y]` (m): the origin of range and bearing
    /// and of the field of view.
    pub origin: [f64; 2],
    /// Where it detects and where its clutter falls; `None`: the region.
    pub field_of_view: Option<FieldOfView>,
    /// How a range–bearing report updates a component.
    pub nonlinear: Nonlinear,
}

/// Below this range (m) a bearing is undefined: the Jacobian is taken at it.
const MIN_RANGE: f64 = 1e-3;

impl SensorModel {
    /// The paper's sensor with noise standard deviation `sigma` (m).
    pub fn position(sigma: f64, detection_probability: f64, clutter_rate: f64, region: Region) -> Self {
        #[rustfmt::skip]
        let h = Matrix2x4::new(
            1.0, 0.0, 0.0, 0.0,
            0.0, 1.0, 0.0, 0.0,
        );
        Self {
            kind: MeasurementKind::Position,
            h,
            r: Matrix2::identity() * sigma * sigma,
            detection_probability,
            clutter_rate,
            region,
            origin: [0.0, 0.0],
            field_of_view: None,
            nonlinear: Nonlinear::Ukf,
        }
    }

    /// A range–bearing sensor at `origin` with standard deviations
    /// `range_std` (m) and `bearing_std` (rad), seeing the whole region.
    pub fn range_bearing(
        origin: [f64; 2],
        (range_std, bearing_std): (f64, f64),
        detection_probability: f64,
        clutter_rate: f64,
        region: Region,
    ) -> Self {
        Self {
            kind: MeasurementKind::RangeBearing,
            r: Matrix2::new(range_std * range_std, 0.0, 0.0, bearing_std * bearing_std),
            origin,
            ..Self::position(1.0, detection_probability, clutter_rate, region)
        }
    }

    /// The same sensor limited to a field of view.
    pub fn with_field_of_view(mut self, fov: FieldOfView) -> Self {
        self.field_of_view = Some(fov);
        self
    }

    /// Whether P_D is the same everywhere (no field of view): the filters
    /// then use the scalar P_D, as the paper does.
    pub fn uniform_detection(&self) -> bool {
        self.field_of_view.is_none()
    }

    /// Whether the field of view covers the position `p` (always, without one).
    pub fn covers(&self, p: [f64; 2]) -> bool {
        self.field_of_view.is_none_or(|f| f.contains(self.origin, p))
    }

    /// `P_D(x)`: P_D inside the field of view, 0 outside.
    pub fn detection_probability_at(&self, x: &State) -> f64 {
        if self.covers([x[0], x[1]]) {
            self.detection_probability
        } else {
            0.0
        }
    }

    /// Clutter intensity κ(z) = λc / area (per m²), uniform over the region:
    /// the paper's sensor, and the scalar every position sensor without a
    /// field of view uses.
    ///
    /// A clutter-free sensor still gets a tiny floor (10⁻⁹ reports per scan):
    /// the association costs hold `ln κ`, which must stay finite.
    pub fn clutter_intensity(&self) -> f64 {
        self.clutter_rate.max(1e-9) / self.region.area()
    }

    /// κ(z), the clutter intensity at the report `z`, in the units of `z`
    /// (per m² for a position, per m rad for a range and bearing); exactly
    /// the density `simulate` draws clutter from (docs/math.md section 15).
    /// Outside the area clutter can fall in it is a floor: a detection just
    /// outside the field of view (noise at its edge) still has a finite cost.
    pub fn clutter_density(&self, z: &Measurement) -> f64 {
        let rate = self.clutter_rate.max(1e-9);
        let floor = 1e-9 * rate / self.region.area();
        match (self.kind, self.field_of_view) {
            (MeasurementKind::Position, None) => self.clutter_intensity(),
            (MeasurementKind::Position, Some(f)) => {
                if f.contains(self.origin, [z.x, z.y]) {
                    rate / f.area()
                } else {
                    floor
                }
            }
            (MeasurementKind::RangeBearing, Some(f)) => {
                if f.contains_polar(z.x, z.y) {
                    rate / f.polar_extent()
                } else {
                    floor
                }
            }
            // Uniform over the region in the plane: dx dy = ρ dρ dθ.
            (MeasurementKind::RangeBearing, None) => {
                if self.region.contains(&self.to_position(z)) {
                    rate * z.x / self.region.area()
                } else {
                    floor
                }
            }
        }
        .max(floor)
    }

    /// The noise-free measurement `h(x)` of a state.
    pub fn measure(&self, x: &State) -> Measurement {
        match self.kind {
            MeasurementKind::Position => self.h * x,
            MeasurementKind::RangeBearing => {
                let (dx, dy) = (x[0] - self.origin[0], x[1] - self.origin[1]);
                Measurement::new(dx.hypot(dy), dy.atan2(dx))
            }
        }
    }

    /// The Cartesian position of a report `[x, y]` (m).
    pub fn to_position(&self, z: &Measurement) -> Measurement {
        match self.kind {
            MeasurementKind::Position => *z,
            MeasurementKind::RangeBearing => {
                Measurement::new(self.origin[0] + z.x * z.y.cos(), self.origin[1] + z.x * z.y.sin())
            }
        }
    }

    /// The covariance of [`SensorModel::to_position`]'s error: `R`, or
    /// `J R Jᵀ` with `J = ∂(x, y)/∂(ρ, θ)` at the report.
    pub fn position_covariance(&self, z: &Measurement) -> Matrix2<f64> {
        match self.kind {
            MeasurementKind::Position => self.r,
            MeasurementKind::RangeBearing => {
                let (c, s) = (z.y.cos(), z.y.sin());
                let j = Matrix2::new(c, -z.x * s, s, z.x * c);
                symmetrise(&(j * self.r * j.transpose()))
            }
        }
    }

    /// The Jacobian `∂h/∂x` at `x`.
    pub fn jacobian(&self, x: &State) -> Matrix2x4<f64> {
        match self.kind {
            MeasurementKind::Position => self.h,
            MeasurementKind::RangeBearing => {
                let (dx, dy) = (x[0] - self.origin[0], x[1] - self.origin[1]);
                let r2 = (dx * dx + dy * dy).max(MIN_RANGE * MIN_RANGE);
                let r = r2.sqrt();
                #[rustfmt::skip]
                let j = Matrix2x4::new(
                    dx / r, dy / r, 0.0, 0.0,
                    -dy / r2, dx / r2, 0.0, 0.0,
                );
                j
            }
        }
    }

    /// The innovation of the component `N(x; m, P)`: linear, linearised
    /// (EKF) or unscented (UKF), the bearing's innovation wrapped.
    pub fn innovation(&self, mean: &State, cov: &StateCov) -> Result<Innovation<4, 2>, NumericError> {
        match (self.kind, self.nonlinear) {
            (MeasurementKind::Position, _) => Innovation::new(mean, cov, &self.h, &self.r),
            (MeasurementKind::RangeBearing, Nonlinear::Ekf) => {
                let j = self.jacobian(mean);
                let s = symmetrise(&(j * cov * j.transpose() + self.r));
                Innovation::from_moments(self.measure(mean), s, Some(1), None)
            }
            (MeasurementKind::RangeBearing, Nonlinear::Ukf) => {
                let (predicted, s, cross) = self.unscented(mean, cov)?;
                Innovation::from_moments(predicted, s, Some(1), Some(cross))
            }
        }
    }

    /// The update terms of a component whose [`SensorModel::innovation`] is `inn`.
    pub fn complete(&self, inn: Innovation<4, 2>, mean: &State, cov: &StateCov) -> UpdateTerms<4, 2> {
        inn.complete(mean, cov, &self.jacobian(mean), &self.r)
    }

    /// The unscented moments `(ẑ, S, P_xz)` of `h` under `N(m, P)`:
    /// 2n + 1 = 9 sigma points `m`, `m ± √n Lᵢ` (`P = L Lᵀ`), with
    /// α = 1, β = 2, κ = 0, so λ = 0, the mean weights are 0 at the centre
    /// and 1/2n elsewhere, and the centre's covariance weight is β = 2
    /// (docs/math.md section 15 gives the reason). Bearings are averaged
    /// as wrapped differences from the centre's.
    fn unscented(
        &self,
        mean: &State,
        cov: &StateCov,
    ) -> Result<(Measurement, Matrix2<f64>, Matrix4x2<f64>), NumericError> {
        const N: f64 = 4.0;
        let l = Cholesky::new(*cov).ok_or(NumericError::NotPositiveDefinite)?.unpack();
        let centre = self.measure(mean);
        let spread = N.sqrt();
        let points: Vec<(Vector4<f64>, Measurement)> = (0..4)
            .flat_map(|i| [1.0, -1.0].map(|sign| mean + l.column(i) * (sign * spread)))
            .map(|x| (x, self.measure(&x)))
            .collect();
        let w = 1.0 / (2.0 * N);
        let diff = |z: &Measurement, from: &Measurement| Vector2::new(z.x - from.x, wrap_angle(z.y - from.y));
        let mut offset = Vector2::zeros();
        points.iter().for_each(|(_, z)| offset += diff(z, &centre) * w);
        let predicted = Measurement::new(centre.x + offset.x, wrap_angle(centre.y + offset.y));
        let d0 = diff(&centre, &predicted);
        let mut s = d0 * d0.transpose() * 2.0 + self.r;
        let mut cross = Matrix4x2::zeros();
        for (x, z) in &points {
            let dz = diff(z, &predicted);
            s += dz * dz.transpose() * w;
            cross += (x - mean) * dz.transpose() * w;
        }
        Ok((predicted, symmetrise(&s), cross))
    }

    /// One line for `check`: the model, its noise, P_D, λc and the field of view.
    pub fn describe(&self) -> String {
        let model = match self.kind {
            MeasurementKind::Position => format!("position, σε {} m", self.r[(0, 0)].sqrt()),
            MeasurementKind::RangeBearing => format!(
                "range_bearing from [{}, {}] ({}), σr {} m, σθ {} rad",
                self.origin[0],
                self.origin[1],
                match self.nonlinear {
                    Nonlinear::Ukf => "ukf",
                    Nonlinear::Ekf => "ekf",
                },
                self.r[(0, 0)].sqrt(),
                self.r[(1, 1)].sqrt()
            ),
        };
        let view = match &self.field_of_view {
            None => "field of view: the whole region".to_string(),
            Some(f) => format!(
                "field of view: {}–{} m from [{}, {}], facing {:.1}° ± {:.1}°",
                f.min_range,
                f.max_range,
                self.origin[0],
                self.origin[1],
                f.orientation.to_degrees(),
                f.half_angle.to_degrees()
            ),
        };
        format!(
            "{model}, P_D {}, λc {} per scan; {view}",
            self.detection_probability, self.clutter_rate
        )
    }

    /// The adaptive birth density from the report `z`: its Cartesian
    /// position with the transformed covariance (`J R Jᵀ` for a range and
    /// bearing, `σp² I` for a position, as the paper), the velocity prior
    /// `σv² I`, zero mean velocity.
    pub fn birth_density(&self, birth: &super::AdaptiveBirth, z: &Measurement) -> (State, StateCov) {
        match self.kind {
            MeasurementKind::Position => birth.density(z),
            MeasurementKind::RangeBearing => {
                let p = self.to_position(z);
                let (mut mean, mut cov) = birth.density(&p);
                mean[0] = p.x;
                mean[1] = p.y;
                cov.fixed_view_mut::<2, 2>(0, 0).copy_from(&self.position_covariance(z));
                (mean, cov)
            }
        }
    }
}
