//! Forward kinematics: the pose from the three non-redundant sliders `z1, z2, z3`, closed form.
//!
//! 1. In the Y-Z plane, `O' = (y, z)` lies at distance `L1` from `(r - R, z1)` and at distance
//!    `L2` from `(R - r, z2)` (eq. 6, chains 1 and 2, after substituting `P1 = O' - (0, r, 0)`
//!    and `P2 = O' + (0, r, 0)`): the intersection of two circles. Of the two intersections,
//!    the lower one (platform below the sliders, the `+` signs of eq. 7) is taken.
//! 2. Chain 3 then gives `A cos(beta) + B sin(beta) = C` with `A = 2 R3 r3`,
//!    `B = 2 w r3`, `C = R3^2 + r3^2 + w^2 - L3^2` and `w = z3 - z`, so
//!    `beta = atan2(B, A) -+ acos(C / sqrt(A^2 + B^2))`. The branch with the minus sign is the
//!    one that contains `beta = 0` at the zero pose (`P3` below the line `O' B3`); the two
//!    branches only meet where leg 3 is aligned with `O' P3`, a singularity (`J[2,2] = 0`).

use core::f64::consts::PI;

use nalgebra::Vector3;

use crate::checks::positive;
use crate::error::{ForwardError, Quantity};
use crate::geometry::Geometry;
use crate::pose::Pose;

impl Geometry {
    /// The pose for the slider positions `z = (z1, z2, z3)` (m) of the non-redundant chains.
    ///
    /// Slider 4 is not needed (`y = -z4` only holds when the mechanism is assembled
    /// consistently). Closed form, no iteration, no allocation.
    ///
    /// # Errors
    /// [`ForwardError::NonFinite`] for non-finite input, [`ForwardError::ChainsDoNotMeet`]
    /// when legs 1 and 2 cannot reach a common `O'`, [`ForwardError::OrientationUnreachable`]
    /// when chain 3 cannot close, [`ForwardError::PlatformNotBelow`] when the solution is not
    /// in the assembly mode of eq. 7.
    pub fn forward_kinematics(&self, z: &Vector3<f64>) -> Result<Pose, ForwardError> {
        if !z.iter().all(|v| v.is_finite()) {
            return Err(ForwardError::NonFinite {
                quantity: Quantity::SliderPositions,
            });
        }
        let (z1, z2, z3) = (z[0], z[1], z[2]);
        let (l1, l2, l3) = (self.l1, self.l2, self.l3);

        // Circle centres for O': c1 = (-e, z1), c2 = (e, z2).
        let e = self.big_r - self.r;
        let (dy, dz) = (2.0 * e, z2 - z1);
        let dist = dy.hypot(dz);
        let min_reach = (l1 - l2).abs();
        let max_reach = l1 + l2;
        let meet_err = ForwardError::ChainsDoNotMeet {
            distance: dist,
            min_reach,
            max_reach,
        };
        if !(dist > 0.0 && dist.is_finite()) {
            return Err(meet_err);
        }
        // Distance from c1, along c1 -> c2, to the chord; half-chord h.
        let a = ((l1 - l2) * (l1 + l2) + dist * dist) / (2.0 * dist);
        let h2 = (l1 - a) * (l1 + a);
        if !positive(h2) {
            return Err(meet_err);
        }
        let h = h2.sqrt();
        let (uy, uz) = (dy / dist, dz / dist);
        // The perpendicular (-uz, uy) has z-component uy: step against it to go down.
        let sign = if uy >= 0.0 { -1.0 } else { 1.0 };
        let y = -e + a * uy - sign * h * uz;
        let zp = z1 + a * uz + sign * h * uy;
        for (chain, height) in [(1, z1 - zp), (2, z2 - zp)] {
            if !positive(height) {
                return Err(ForwardError::PlatformNotBelow { chain, height });
            }
        }

        // Chain 3: A cos(beta) + B sin(beta) = C.
        let (big_r3, r3) = (self.big_r3, self.r3);
        let w = z3 - zp;
        let ca = 2.0 * big_r3 * r3;
        let cb = 2.0 * w * r3;
        let cc = big_r3 * big_r3 + r3 * r3 + w * w - l3 * l3;
        let rho2 = ca * ca + cb * cb;
        let disc = rho2 - cc * cc;
        if !positive(disc) {
            let ratio = cc.abs() / rho2.sqrt();
            return Err(ForwardError::OrientationUnreachable {
                ratio: if ratio.is_finite() {
                    ratio
                } else {
                    f64::INFINITY
                },
            });
        }
        let mut beta = cb.atan2(ca) - disc.sqrt().atan2(cc);
        if beta > PI {
            beta -= 2.0 * PI;
        } else if beta <= -PI {
            beta += 2.0 * PI;
        }
        let height3 = w - r3 * beta.sin();
        if !positive(height3) {
            return Err(ForwardError::PlatformNotBelow {
                chain: 3,
                height: height3,
            });
        }
        let pose = Pose::new(y, zp, beta);
        if pose.is_finite() {
            Ok(pose)
        } else {
            Err(ForwardError::NonFinite {
                quantity: Quantity::Pose,
            })
        }
    }
}
