//! What a track's position uncertainty looks like drawn: its 2σ ellipse.

use super::StateCov;

/// The 2σ ellipse of a track's position: semi-axes `a ≥ b` (m) and the
/// angle of the major axis from +x, counter-clockwise (rad).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Ellipse {
    pub a: f64,
    pub b: f64,
    pub angle: f64,
}

impl Ellipse {
    /// The ellipse `{d : dᵀ P⁻¹ d = 4}` of the position block
    /// `P = [[p, q], [q, s]]`: its axes lie along P's eigenvectors, with
    /// semi-axes 2√λ. The eigenvalues of a symmetric 2 × 2 matrix in
    /// closed form are `(p + s)/2 ± √(((p − s)/2)² + q²)`, and the major axis
    /// makes the angle `½ atan2(2q, p − s)` with +x. None unless P is
    /// positive definite and finite.
    pub fn two_sigma(p: f64, q: f64, s: f64) -> Option<Self> {
        let mid = 0.5 * (p + s);
        let half = (0.25 * (p - s) * (p - s) + q * q).sqrt();
        let (l1, l2) = (mid + half, mid - half);
        if !(l1.is_finite() && l2 > 0.0) {
            return None;
        }
        Some(Self {
            a: 2.0 * l1.sqrt(),
            b: 2.0 * l2.sqrt(),
            angle: 0.5 * (2.0 * q).atan2(p - s),
        })
    }

    /// The ellipse of a 4 × 4 state covariance `[px, py, vx, vy]`.
    pub fn of_state_cov(cov: &StateCov) -> Option<Self> {
        Self::two_sigma(cov[(0, 0)], 0.5 * (cov[(0, 1)] + cov[(1, 0)]), cov[(1, 1)])
    }
}
