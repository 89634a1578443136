//! The servo drive and motor of one chain (paper eq. 14-15), in speed mode (as the paper) and
//! in torque mode (CiA 402 cyclic synchronous torque, an extension), with exact zero-order-hold
//! discretisations.
//!
//! # Speed mode (eq. 14)
//!
//! The block diagram (amplifier, winding with back-EMF, rotor):
//!
//! ```text
//! Lp di/dt  = Ka (Kpre (u - Kv w) - Ki i) - Rp i - Ktp w
//! J  dw/dt  = 1.5 Ktp i - T_load
//!    dth/dt = w
//! ```
//!
//! With `T_load = 0` its transfer function is exactly eq. 14:
//! `theta/U = 1.5 Ktp Ka Kpre / (Lp J s^3 + (Rp + Ka Ki) J s^2 + 1.5 Ktp (Ktp + Ka Kv Kpre) s)`,
//! and in the states `(theta, theta', theta'')` it is eq. 15 with `a1`, `a2`, `b` below.
//!
//! State order: `x = (theta [rad], w [rad/s], i [A])`, inputs `(u, T_load [N m])`.
//!
//! Units given to the printed parameters (the paper states only `Ktp`, `Rp`, `Lp`, `J`):
//! `u` in V (a speed command scaled by `Kv`: the loop settles at `w = u / Kv` approximately),
//! `Kv` in V s/rad, `Kpre`, `Ka` in V/V, `Ki` in V/A, `Ktp` in N m/A (= V s/rad, the
//! back-EMF constant), `Rp` in ohm, `Lp` in H, `J` in kg m^2.
//!
//! # Torque mode (extension, not in the paper)
//!
//! The speed loop is opened; the drive's current controller is a PI acting on the winding
//! voltage, designed by pole-zero cancellation for a bandwidth `wc`:
//! `v = Kp (i_ref - i) + Kic xi`, `dxi/dt = i_ref - i`, `Kp = Lp wc`, `Kic = Rp wc`, so that
//! without back-EMF `i / i_ref = wc / (s + wc)`. Back-EMF stays in the plant:
//!
//! ```text
//! Lp di/dt  = Kp (i_ref - i) + Kic xi - Rp i - Ktp w
//!    dxi/dt = i_ref - i
//! J  dw/dt  = 1.5 Ktp i - T_load
//!    dth/dt = w,              i_ref = T_ref / (1.5 Ktp)
//! ```
//!
//! State order: `x = (theta [rad], w [rad/s], i [A], xi [A s])`, inputs
//! `(T_ref [N m], T_load [N m])`. The integral action makes the steady-state current equal
//! the reference at any constant speed.

use nalgebra::{
    Complex, Matrix3, Matrix3x2, Matrix4, Matrix4x2, SMatrix, Vector2, Vector3, Vector4,
};

use crate::error::{MotorError, MotorParam, Quantity};

/// Parameters of a speed-mode servo drive and motor (eq. 14). Units: see the module doc.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotorParams {
    /// Speed-loop gain `Kpre` (V/V).
    pub k_pre: f64,
    /// Velocity feedback coefficient `Kv` (V s/rad).
    pub k_v: f64,
    /// Power amplifier gain `Ka` (V/V).
    pub k_a: f64,
    /// Current feedback gain `Ki` (V/A).
    pub k_i: f64,
    /// Torque constant `Ktp` (N m/A); the torque is `1.5 Ktp i`, the back-EMF `Ktp w`.
    pub k_tp: f64,
    /// Winding resistance `Rp` (ohm).
    pub r_p: f64,
    /// Winding inductance `Lp` (H).
    pub l_p: f64,
    /// Total rotational inertia on the motor axis `J` (kg m^2).
    pub j: f64,
}

impl Default for MotorParams {
    fn default() -> Self {
        Self::paper()
    }
}

/// State of a speed-mode motor: `x = (theta, w, i)`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MotorState {
    /// Rotor angle `theta` (rad).
    pub theta: f64,
    /// Rotor speed `w` (rad/s).
    pub omega: f64,
    /// Winding current `i` (A).
    pub current: f64,
}

impl MotorState {
    /// The state as the vector `(theta, w, i)`.
    #[must_use]
    pub fn to_vector(&self) -> Vector3<f64> {
        Vector3::new(self.theta, self.omega, self.current)
    }

    /// A state from the vector `(theta, w, i)`.
    #[must_use]
    pub fn from_vector(x: &Vector3<f64>) -> Self {
        Self {
            theta: x[0],
            omega: x[1],
            current: x[2],
        }
    }
}

/// Coefficients of eq. 14: `theta(s)/U(s) = numerator / (d[0] s^3 + d[1] s^2 + d[2] s + d[3])`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TransferFunction {
    /// `1.5 Ktp Ka Kpre`.
    pub numerator: f64,
    /// `[Lp J, (Rp + Ka Ki) J, 1.5 Ktp (Ktp + Ka Kv Kpre), 0]`, highest power first.
    pub denominator: [f64; 4],
}

/// The exact zero-order-hold discretisation of the speed-mode motor for a step `dt`:
/// `x[k+1] = ad x[k] + bd (u[k], T_load[k])` with `x = (theta, w, i)`, both inputs held over
/// the step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiscreteMotor {
    /// State matrix `exp(A dt)`.
    pub ad: Matrix3<f64>,
    /// Input matrix `int_0^dt exp(A s) ds B`, columns `u` and `T_load`.
    pub bd: Matrix3x2<f64>,
    /// Step (s).
    pub dt: f64,
}

/// The torque-mode current loop (extension, see the module doc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurrentLoop {
    /// Closed-loop current bandwidth `wc` (rad/s).
    pub bandwidth: f64,
}

impl CurrentLoop {
    /// Checks that the bandwidth is positive and finite.
    ///
    /// # Errors
    /// [`MotorError::InvalidParameter`] with [`MotorParam::Bandwidth`].
    pub fn validate(&self) -> Result<(), MotorError> {
        let bw = self.bandwidth;
        if bw.is_finite() && bw > 0.0 {
            Ok(())
        } else {
            Err(MotorError::InvalidParameter {
                param: MotorParam::Bandwidth,
                value: bw,
            })
        }
    }
}

impl Default for CurrentLoop {
    /// 2000 rad/s (about 320 Hz), a typical servo-drive current loop.
    fn default() -> Self {
        Self { bandwidth: 2000.0 }
    }
}

/// State of a torque-mode motor: `x = (theta, w, i, xi)`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TorqueMotorState {
    /// Rotor angle `theta` (rad).
    pub theta: f64,
    /// Rotor speed `w` (rad/s).
    pub omega: f64,
    /// Winding current `i` (A).
    pub current: f64,
    /// Current-error integral `xi` of the PI controller (A s).
    pub integral: f64,
}

impl TorqueMotorState {
    /// The state as the vector `(theta, w, i, xi)`.
    #[must_use]
    pub fn to_vector(&self) -> Vector4<f64> {
        Vector4::new(self.theta, self.omega, self.current, self.integral)
    }

    /// A state from the vector `(theta, w, i, xi)`.
    #[must_use]
    pub fn from_vector(x: &Vector4<f64>) -> Self {
        Self {
            theta: x[0],
            omega: x[1],
            current: x[2],
            integral: x[3],
        }
    }
}

/// The exact zero-order-hold discretisation of the torque-mode motor for a step `dt`:
/// `x[k+1] = ad x[k] + bd (T_ref[k], T_load[k])` with `x = (theta, w, i, xi)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiscreteTorqueMotor {
    /// State matrix `exp(A dt)`.
    pub ad: Matrix4<f64>,
    /// Input matrix, columns `T_ref` and `T_load`.
    pub bd: Matrix4x2<f64>,
    /// Step (s).
    pub dt: f64,
}

fn check_step(dt: f64) -> Result<(), MotorError> {
    if dt.is_finite() && dt > 0.0 {
        Ok(())
    } else {
        Err(MotorError::InvalidStep { dt })
    }
}

fn check_inputs(a: f64, qa: Quantity, t_load: f64) -> Result<(), MotorError> {
    if !a.is_finite() {
        return Err(MotorError::NonFinite { quantity: qa });
    }
    if !t_load.is_finite() {
        return Err(MotorError::NonFinite {
            quantity: Quantity::LoadTorque,
        });
    }
    Ok(())
}

impl MotorParams {
    /// The paper's printed values (section 4): `Kpre = 11`, `Kv = 2.6`, `Ka = 2`, `Ki = 2.6`,
    /// `Ktp = 0.67 N m/A`, `Rp = 3.7 ohm`, `Lp = 0.0099 H`, `J = 0.318 kg m^2`.
    ///
    /// Poles 0, -21.04 and -877.95 rad/s; DC speed gain 0.380 rad/s per unit of `u`.
    #[must_use]
    pub const fn paper() -> Self {
        Self {
            k_pre: 11.0,
            k_v: 2.6,
            k_a: 2.0,
            k_i: 2.6,
            k_tp: 0.67,
            r_p: 3.7,
            l_p: 0.0099,
            // The printed value, which happens to be close to 1/pi.
            #[allow(clippy::approx_constant)]
            j: 0.318,
        }
    }

    /// Checks that every parameter is positive and finite.
    ///
    /// # Errors
    /// [`MotorError::InvalidParameter`] naming the first offending parameter.
    pub fn validate(&self) -> Result<(), MotorError> {
        for (param, value) in [
            (MotorParam::Kpre, self.k_pre),
            (MotorParam::Kv, self.k_v),
            (MotorParam::Ka, self.k_a),
            (MotorParam::Ki, self.k_i),
            (MotorParam::Ktp, self.k_tp),
            (MotorParam::Rp, self.r_p),
            (MotorParam::Lp, self.l_p),
            (MotorParam::J, self.j),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(MotorError::InvalidParameter { param, value });
            }
        }
        Ok(())
    }

    /// Torque constant `Kt = 1.5 Ktp` (N m/A): torque per ampere of winding current.
    ///
    /// # Errors
    /// [`MotorError::InvalidParameter`] for invalid parameters (as for every accessor below:
    /// they validate first, so no NaN can come out).
    pub fn torque_constant(&self) -> Result<f64, MotorError> {
        self.validate()?;
        Ok(self.kt())
    }

    fn kt(&self) -> f64 {
        1.5 * self.k_tp
    }

    /// `a1 = -(Rp + Ka Ki) / Lp` (1/s), eq. 15 (the paper's `J/J` cancels).
    ///
    /// # Errors
    /// [`MotorError::InvalidParameter`] for invalid parameters.
    pub fn a1(&self) -> Result<f64, MotorError> {
        self.validate()?;
        Ok(self.raw_a1())
    }

    fn raw_a1(&self) -> f64 {
        -(self.r_p + self.k_a * self.k_i) / self.l_p
    }

    /// `a2 = -1.5 Ktp (Ktp + Ka Kv Kpre) / (Lp J)` (1/s^2), eq. 15.
    ///
    /// # Errors
    /// [`MotorError::InvalidParameter`] for invalid parameters.
    pub fn a2(&self) -> Result<f64, MotorError> {
        self.validate()?;
        Ok(self.raw_a2())
    }

    fn raw_a2(&self) -> f64 {
        -1.5 * self.k_tp * (self.k_tp + self.k_a * self.k_v * self.k_pre) / (self.l_p * self.j)
    }

    /// `b = 1.5 Ktp Ka Kpre / (Lp J)` (rad/s^3 per unit of `u`), eq. 15 (printed `a3` with a
    /// spurious minus sign in the paper).
    ///
    /// # Errors
    /// [`MotorError::InvalidParameter`] for invalid parameters.
    pub fn b(&self) -> Result<f64, MotorError> {
        self.validate()?;
        Ok(self.raw_b())
    }

    fn raw_b(&self) -> f64 {
        1.5 * self.k_tp * self.k_a * self.k_pre / (self.l_p * self.j)
    }

    /// The coefficients of eq. 14.
    ///
    /// # Errors
    /// [`MotorError::InvalidParameter`] for invalid parameters.
    pub fn transfer_function(&self) -> Result<TransferFunction, MotorError> {
        self.validate()?;
        Ok(TransferFunction {
            numerator: 1.5 * self.k_tp * self.k_a * self.k_pre,
            denominator: [
                self.l_p * self.j,
                (self.r_p + self.k_a * self.k_i) * self.j,
                1.5 * self.k_tp * (self.k_tp + self.k_a * self.k_v * self.k_pre),
                0.0,
            ],
        })
    }

    /// Poles of eq. 14 (rad/s): `0` and the roots of `s^2 - a1 s - a2`, the larger-magnitude
    /// real root last (computed in the cancellation-free form).
    ///
    /// # Errors
    /// [`MotorError::InvalidParameter`] for invalid parameters.
    pub fn poles(&self) -> Result<[Complex<f64>; 3], MotorError> {
        self.validate()?;
        let (a1, a2) = (self.raw_a1(), self.raw_a2());
        let disc = a1 * a1 + 4.0 * a2;
        let zero = Complex::new(0.0, 0.0);
        if disc >= 0.0 {
            // q has the sign of a1, so no cancellation; the roots are q and -a2/q.
            let q = 0.5 * (a1 + a1.signum() * disc.sqrt());
            let (p1, p2) = if q != 0.0 { (-a2 / q, q) } else { (0.0, 0.0) };
            let (slow, fast) = if p1.abs() <= p2.abs() {
                (p1, p2)
            } else {
                (p2, p1)
            };
            Ok([zero, Complex::new(slow, 0.0), Complex::new(fast, 0.0)])
        } else {
            let im = 0.5 * (-disc).sqrt();
            Ok([
                zero,
                Complex::new(0.5 * a1, im),
                Complex::new(0.5 * a1, -im),
            ])
        }
    }

    /// DC speed gain `b / (-a2)` (rad/s per unit of `u`): the speed the loop settles at for a
    /// constant `u`, about `1 / Kv`.
    ///
    /// # Errors
    /// [`MotorError::InvalidParameter`] for invalid parameters.
    pub fn dc_speed_gain(&self) -> Result<f64, MotorError> {
        self.validate()?;
        Ok(self.raw_b() / -self.raw_a2())
    }

    /// The continuous state space `xdot = A x + B (u, T_load)`, `x = (theta, w, i)`.
    ///
    /// # Errors
    /// [`MotorError::InvalidParameter`] for invalid parameters.
    pub fn state_space(&self) -> Result<(Matrix3<f64>, Matrix3x2<f64>), MotorError> {
        self.validate()?;
        let kt = self.kt();
        let a = Matrix3::new(
            0.0,
            1.0,
            0.0,
            0.0,
            0.0,
            kt / self.j,
            0.0,
            -(self.k_a * self.k_pre * self.k_v + self.k_tp) / self.l_p,
            -(self.k_a * self.k_i + self.r_p) / self.l_p,
        );
        let b = Matrix3x2::new(
            0.0,
            0.0,
            0.0,
            -1.0 / self.j,
            self.k_a * self.k_pre / self.l_p,
            0.0,
        );
        Ok((a, b))
    }

    /// The state derivative of the speed-mode motor, for simulators that integrate it together
    /// with the mechanism.
    ///
    /// # Errors
    /// [`MotorError::NonFinite`] for non-finite inputs or state.
    pub fn derivative(
        &self,
        x: &MotorState,
        u: f64,
        t_load: f64,
    ) -> Result<MotorState, MotorError> {
        check_inputs(u, Quantity::MotorCommand, t_load)?;
        let xv = x.to_vector();
        if !xv.iter().all(|v| v.is_finite()) {
            return Err(MotorError::NonFinite {
                quantity: Quantity::MotorState,
            });
        }
        let (a, b) = self.state_space()?;
        let dx = a * xv + b * Vector2::new(u, t_load);
        finite3(dx).map(|v| MotorState::from_vector(&v))
    }

    /// The states of eq. 15, `(theta, theta', theta'')`, of a physical state under the load
    /// torque `t_load` (N m): `theta'' = (1.5 Ktp i - T_load) / J`.
    ///
    /// # Errors
    /// [`MotorError::InvalidParameter`] for invalid parameters, [`MotorError::NonFinite`] for
    /// a non-finite state or load torque.
    pub fn canonical_state(&self, x: &MotorState, t_load: f64) -> Result<Vector3<f64>, MotorError> {
        self.validate()?;
        check_inputs(0.0, Quantity::MotorState, t_load)?;
        finite3(Vector3::new(
            x.theta,
            x.omega,
            (self.kt() * x.current - t_load) / self.j,
        ))
    }

    /// The physical state with the eq.-15 states `(theta, theta', theta'')` under the load
    /// torque `t_load`: `i = (J theta'' + T_load) / (1.5 Ktp)`.
    ///
    /// # Errors
    /// As [`MotorParams::canonical_state`].
    pub fn state_from_canonical(
        &self,
        x: &Vector3<f64>,
        t_load: f64,
    ) -> Result<MotorState, MotorError> {
        self.validate()?;
        check_inputs(0.0, Quantity::MotorState, t_load)?;
        let v = finite3(Vector3::new(
            x[0],
            x[1],
            (self.j * x[2] + t_load) / self.kt(),
        ))?;
        Ok(MotorState::from_vector(&v))
    }

    /// The exact zero-order-hold discretisation for the step `dt` (s), from the matrix
    /// exponential of the augmented matrix `[[A, B], [0, 0]] dt`.
    ///
    /// # Errors
    /// [`MotorError::InvalidParameter`] for invalid parameters, [`MotorError::InvalidStep`]
    /// for a non-positive or non-finite `dt`.
    pub fn discretize(&self, dt: f64) -> Result<DiscreteMotor, MotorError> {
        check_step(dt)?;
        let (a, b) = self.state_space()?;
        let mut aug = SMatrix::<f64, 5, 5>::zeros();
        aug.fixed_view_mut::<3, 3>(0, 0).copy_from(&(a * dt));
        aug.fixed_view_mut::<3, 2>(0, 3).copy_from(&(b * dt));
        let e = aug.exp();
        let ad: Matrix3<f64> = e.fixed_view::<3, 3>(0, 0).into_owned();
        let bd: Matrix3x2<f64> = e.fixed_view::<3, 2>(0, 3).into_owned();
        if ad.iter().chain(bd.iter()).all(|v| v.is_finite()) {
            Ok(DiscreteMotor { ad, bd, dt })
        } else {
            Err(MotorError::InvalidStep { dt })
        }
    }

    /// The PI gains `(Kp [V/A], Kic [V/(A s)]) = (Lp wc, Rp wc)` of the torque-mode current
    /// loop.
    ///
    /// # Errors
    /// [`MotorError::InvalidParameter`] for invalid parameters or bandwidth.
    pub fn current_loop_gains(&self, current_loop: &CurrentLoop) -> Result<(f64, f64), MotorError> {
        self.validate()?;
        current_loop.validate()?;
        Ok((
            self.l_p * current_loop.bandwidth,
            self.r_p * current_loop.bandwidth,
        ))
    }

    /// The continuous torque-mode state space `xdot = A x + B (T_ref, T_load)`,
    /// `x = (theta, w, i, xi)` (extension, see the module doc).
    ///
    /// # Errors
    /// [`MotorError::InvalidParameter`] for invalid parameters or bandwidth.
    pub fn torque_mode_state_space(
        &self,
        current_loop: &CurrentLoop,
    ) -> Result<(Matrix4<f64>, Matrix4x2<f64>), MotorError> {
        let (kp, kic) = self.current_loop_gains(current_loop)?;
        let kt = self.kt();
        let l = self.l_p;
        #[rustfmt::skip]
        let a = Matrix4::new(
            0.0, 1.0, 0.0, 0.0,
            0.0, 0.0, kt / self.j, 0.0,
            0.0, -self.k_tp / l, -(kp + self.r_p) / l, kic / l,
            0.0, 0.0, -1.0, 0.0,
        );
        #[rustfmt::skip]
        let b = Matrix4x2::new(
            0.0, 0.0,
            0.0, -1.0 / self.j,
            kp / (l * kt), 0.0,
            1.0 / kt, 0.0,
        );
        Ok((a, b))
    }

    /// The state derivative of the torque-mode motor for the torque reference `t_ref` and the
    /// load torque `t_load` (N m).
    ///
    /// # Errors
    /// [`MotorError::NonFinite`] for non-finite inputs or state.
    pub fn torque_mode_derivative(
        &self,
        current_loop: &CurrentLoop,
        x: &TorqueMotorState,
        t_ref: f64,
        t_load: f64,
    ) -> Result<TorqueMotorState, MotorError> {
        check_inputs(t_ref, Quantity::TorqueReference, t_load)?;
        let xv = x.to_vector();
        if !xv.iter().all(|v| v.is_finite()) {
            return Err(MotorError::NonFinite {
                quantity: Quantity::MotorState,
            });
        }
        let (a, b) = self.torque_mode_state_space(current_loop)?;
        let dx = a * xv + b * Vector2::new(t_ref, t_load);
        finite4(dx).map(|v| TorqueMotorState::from_vector(&v))
    }

    /// The exact zero-order-hold discretisation of the torque mode for the step `dt` (s).
    ///
    /// # Errors
    /// [`MotorError::InvalidParameter`] for invalid parameters or bandwidth,
    /// [`MotorError::InvalidStep`] for a non-positive or non-finite `dt`.
    pub fn discretize_torque_mode(
        &self,
        current_loop: &CurrentLoop,
        dt: f64,
    ) -> Result<DiscreteTorqueMotor, MotorError> {
        check_step(dt)?;
        let (a, b) = self.torque_mode_state_space(current_loop)?;
        let mut aug = SMatrix::<f64, 6, 6>::zeros();
        aug.fixed_view_mut::<4, 4>(0, 0).copy_from(&(a * dt));
        aug.fixed_view_mut::<4, 2>(0, 4).copy_from(&(b * dt));
        let e = aug.exp();
        let ad: Matrix4<f64> = e.fixed_view::<4, 4>(0, 0).into_owned();
        let bd: Matrix4x2<f64> = e.fixed_view::<4, 2>(0, 4).into_owned();
        if ad.iter().chain(bd.iter()).all(|v| v.is_finite()) {
            Ok(DiscreteTorqueMotor { ad, bd, dt })
        } else {
            Err(MotorError::InvalidStep { dt })
        }
    }
}

fn finite3(v: Vector3<f64>) -> Result<Vector3<f64>, MotorError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(v)
    } else {
        Err(MotorError::NonFinite {
            quantity: Quantity::MotorState,
        })
    }
}

fn finite4(v: Vector4<f64>) -> Result<Vector4<f64>, MotorError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(v)
    } else {
        Err(MotorError::NonFinite {
            quantity: Quantity::MotorState,
        })
    }
}

impl DiscreteMotor {
    /// Advances `x` by one step with the command `u` and the load torque `t_load` (N m) held
    /// over the step. On error `x` is left unchanged.
    ///
    /// # Errors
    /// [`MotorError::NonFinite`] for non-finite inputs, state or result.
    pub fn step(&self, x: &mut MotorState, u: f64, t_load: f64) -> Result<(), MotorError> {
        check_inputs(u, Quantity::MotorCommand, t_load)?;
        let next = finite3(self.ad * x.to_vector() + self.bd * Vector2::new(u, t_load))?;
        *x = MotorState::from_vector(&next);
        Ok(())
    }
}

impl DiscreteTorqueMotor {
    /// Advances `x` by one step with the torque reference `t_ref` and the load torque
    /// `t_load` (N m) held over the step. On error `x` is left unchanged.
    ///
    /// # Errors
    /// [`MotorError::NonFinite`] for non-finite inputs, state or result.
    pub fn step(
        &self,
        x: &mut TorqueMotorState,
        t_ref: f64,
        t_load: f64,
    ) -> Result<(), MotorError> {
        check_inputs(t_ref, Quantity::TorqueReference, t_load)?;
        let next = finite4(self.ad * x.to_vector() + self.bd * Vector2::new(t_ref, t_load))?;
        *x = TorqueMotorState::from_vector(&next);
        Ok(())
    }
}
