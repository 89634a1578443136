//! The platform pose `q = (y, z, beta)` (paper section 2.1).

use nalgebra::Vector3;

/// Pose of the moving platform: the generalised coordinates `q = (y, z, beta)^T` of the paper.
///
/// `(0, y, z)` is the position of the platform centre `O'` (the midpoint of `P1 P2`) in the
/// base frame, and `beta` the platform's rotation about the `Y` axis (eq. 4). As a vector the
/// order is always `(y, z, beta)`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose {
    /// `y` (m): position of `O'` along `Y`.
    pub y: f64,
    /// `z` (m): position of `O'` along `Z` (up).
    pub z: f64,
    /// `beta` (rad): rotation of the platform about `Y` (eq. 4).
    pub beta: f64,
}

impl Pose {
    /// The zero pose `(0, 0, 0)`, the paper's initial pose.
    pub const ZERO: Self = Self::new(0.0, 0.0, 0.0);

    /// A pose from `y` (m), `z` (m) and `beta` (rad).
    #[must_use]
    pub const fn new(y: f64, z: f64, beta: f64) -> Self {
        Self { y, z, beta }
    }

    /// A pose from `y` (mm), `z` (mm) and `beta` (deg), the paper's display units.
    #[must_use]
    pub fn from_mm_deg(y_mm: f64, z_mm: f64, beta_deg: f64) -> Self {
        Self::new(y_mm * 1e-3, z_mm * 1e-3, beta_deg.to_radians())
    }

    /// The pose as the vector `q = (y, z, beta)`.
    #[must_use]
    pub fn to_vector(&self) -> Vector3<f64> {
        Vector3::new(self.y, self.z, self.beta)
    }

    /// A pose from the vector `q = (y, z, beta)`.
    #[must_use]
    pub fn from_vector(q: &Vector3<f64>) -> Self {
        Self::new(q[0], q[1], q[2])
    }

    /// Whether all three coordinates are finite.
    #[must_use]
    pub fn is_finite(&self) -> bool {
        self.y.is_finite() && self.z.is_finite() && self.beta.is_finite()
    }
}

impl From<Vector3<f64>> for Pose {
    fn from(q: Vector3<f64>) -> Self {
        Self::from_vector(&q)
    }
}

impl From<Pose> for Vector3<f64> {
    fn from(p: Pose) -> Self {
        p.to_vector()
    }
}
