//! The four kinematic chains and the axial compliance of each one between its screw nut and
//! its slider.
//!
//! The nut of chain `i` sits at `s_i = theta_i p / (2 pi) + h_i`, where `h_i` is the nominal
//! slider position at the home (zero) pose, so that motor angle 0 is the nominal home. The
//! slider sits at `z_i(q) + err_i` (nominal inverse kinematics plus the chain's geometry
//! error). Between them a spring and a damper carry the chain force
//!
//! ```text
//! F_i = k (s_i - z_i(q) - err_i) + c (s_i' - z_i'(q)),     z_i' = (J qd)_i
//! ```
//!
//! which pushes the slider along `+z_i` (the mechanism sees `J^T F`) and loads the motor with
//! `T_i = F_i p / (2 pi eta)` through the screw.

use core::f64::consts::PI;
use core::fmt;

use mechanism::nalgebra::Vector4;

/// One of the four kinematic chains; chain 4 is the redundant one (`z4 = -y`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Chain {
    /// Chain 1 (slider 1, along `Z`).
    One,
    /// Chain 2 (slider 2, along `Z`).
    Two,
    /// Chain 3 (slider 3, along `Z`, on the `y`-carriage).
    Three,
    /// Chain 4, the redundant one: slider 4 drives the `y`-carriage, `z4 = -y`.
    Four,
}

impl Chain {
    /// All four chains in order.
    pub const ALL: [Self; 4] = [Self::One, Self::Two, Self::Three, Self::Four];

    /// The chain number, 1 to 4 (as in the paper and in `canopen.drive[].chain`).
    #[must_use]
    pub const fn number(self) -> u8 {
        match self {
            Self::One => 1,
            Self::Two => 2,
            Self::Three => 3,
            Self::Four => 4,
        }
    }

    /// The zero-based index, 0 to 3.
    #[must_use]
    pub const fn index(self) -> usize {
        self.number() as usize - 1
    }

    /// The chain with number `n` (1 to 4).
    #[must_use]
    pub const fn from_number(n: u8) -> Option<Self> {
        match n {
            1 => Some(Self::One),
            2 => Some(Self::Two),
            3 => Some(Self::Three),
            4 => Some(Self::Four),
            _ => None,
        }
    }
}

impl TryFrom<u8> for Chain {
    type Error = u8;

    /// The chain with number `n`; the error gives the number back.
    fn try_from(n: u8) -> Result<Self, u8> {
        Self::from_number(n).ok_or(n)
    }
}

impl fmt::Display for Chain {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "chain {}", self.number())
    }
}

/// The spring-damper of the four chains and the nut positions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChainCompliance {
    /// Axial stiffness `k` of every chain (N/m).
    pub stiffness: f64,
    /// Axial damping `c` of every chain (N s/m).
    pub damping: f64,
    /// Geometry errors `err_i` (m): true slider position minus the nominal one.
    pub geometry_error: Vector4<f64>,
    /// Nut position at motor angle 0 (m): the nominal home sliders `h_i`.
    pub home: Vector4<f64>,
    /// Screw lead `p` (m per revolution).
    pub pitch: f64,
}

impl ChainCompliance {
    /// Slider travel per radian of motor angle, `p / (2 pi)` (m/rad).
    #[must_use]
    pub fn lead_per_rad(&self) -> f64 {
        self.pitch / (2.0 * PI)
    }

    /// Nut position `s_i = theta_i p / (2 pi) + h_i` (m) of chain index `i` for the motor
    /// angle `theta` (rad).
    #[must_use]
    pub fn nut_position(&self, i: usize, theta: f64) -> f64 {
        theta * self.lead_per_rad() + self.home[i]
    }

    /// Motor angle (rad) that puts nut `i` at `s` (m), the inverse of
    /// [`ChainCompliance::nut_position`].
    #[must_use]
    pub fn motor_angle(&self, i: usize, s: f64) -> f64 {
        (s - self.home[i]) / self.lead_per_rad()
    }

    /// Chain force `F_i = k (s - z - err_i) + c (s' - z')` (N) of chain index `i`.
    #[must_use]
    #[inline]
    pub fn force(&self, i: usize, s: f64, s_dot: f64, z: f64, z_dot: f64) -> f64 {
        self.stiffness * (s - z - self.geometry_error[i]) + self.damping * (s_dot - z_dot)
    }

    /// The four chain forces (N) for nut positions and velocities and slider positions and
    /// velocities (m, m/s).
    #[must_use]
    #[inline]
    pub fn forces(
        &self,
        s: &Vector4<f64>,
        s_dot: &Vector4<f64>,
        z: &Vector4<f64>,
        z_dot: &Vector4<f64>,
    ) -> Vector4<f64> {
        (s - z - self.geometry_error) * self.stiffness + (s_dot - z_dot) * self.damping
    }

    /// The spring's deflection `s - z - err_i` (m) of chain index `i`.
    #[must_use]
    pub fn deflection(&self, i: usize, s: f64, z: f64) -> f64 {
        s - z - self.geometry_error[i]
    }
}
