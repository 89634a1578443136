//! One servo drive and its motor: the block diagram of eq. 14 (speed loop), the torque-mode
//! current loop, the disabled drive (holding brake or coasting rotor) and the quick-stop ramp,
//! each stepped exactly (zero-order hold) over one sub-step with the load torque held.
//!
//! State `x = (theta [rad], w [rad/s], i [A], xi [A s])`; `xi` is the torque-mode PI
//! integrator and is zero in the other regimes. Inputs held over a sub-step:
//! `(command, T_load [N m], d [rad/s^3])`.
//!
//! | input | regime | command | model |
//! |---|---|---|---|
//! | [`DriveInput::Velocity`] | speed loop (CSV, PV) | `u = Kv w_ref` | eq. 14 block diagram |
//! | [`DriveInput::Torque`] | current loop (CST, PT) | `T_ref` | PI current loop, `i_ref = T_ref / Kt_nominal` |
//! | [`DriveInput::QuickStop`] | speed loop on a ramp | `u = Kv r(t)` | `r` ramps from the speed at entry to 0 |
//! | [`DriveInput::Disabled`] | brake or coast | - | `i = 0`; rotor locked, or free under `T_load` |
//!
//! The disturbance `d(t)` of eq. 16 is added to `theta'''`. With the load torque held,
//! `theta'' = (Kt i - T_load) / J`, so `theta''' = Kt (di/dt) / J` and `d` enters as the
//! additive term `(J / Kt) d` on `di/dt` (true `J` and `Kt = 1.5 Ktp`). In the speed loop this
//! is exactly eq. 16's `+ d(t)`; in the torque loop the PI rejects it; a disabled drive has no
//! current, so no `d`.
//!
//! The drive electronics (speed-loop gains, the torque-to-current scaling and the current PI)
//! are tuned for the *nominal* motor, the physics is that of the *actual* one: see
//! [`DriveMotorParams`].

use mechanism::nalgebra::{Matrix3, Matrix4, Matrix4x3, SMatrix, Vector3, Vector4};
use mechanism::{CurrentLoop, MotorError, MotorParam, MotorParams, Quantity};

use crate::plant::PlantError;

/// What the CANopen drive emulation asks of a drive, held until changed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DriveInput {
    /// Power stage off (CiA 402 states other than operation enabled and quick stop active):
    /// no current, no torque. The rotor is locked by the holding brake when
    /// `simulation.drive.brake_when_disabled` is set, otherwise it coasts under its load.
    Disabled,
    /// Velocity mode (CSV, PV): the speed loop of eq. 14 with `u = Kv * rad_s`.
    Velocity {
        /// Target velocity `w_ref` (rad/s at the motor).
        rad_s: f64,
    },
    /// Torque mode (CST, PT): the current loop with `i_ref = nm / Kt_nominal`.
    Torque {
        /// Target torque `T_ref` (N m at the motor).
        nm: f64,
    },
    /// Quick stop active: the speed loop follows a reference that ramps from the speed at
    /// entry to zero at `simulation.drive.quick_stop_decel_rad_s2`, then holds zero.
    QuickStop,
}

impl DriveInput {
    /// Whether the targets are finite.
    #[must_use]
    pub fn is_finite(&self) -> bool {
        match *self {
            Self::Velocity { rad_s } => rad_s.is_finite(),
            Self::Torque { nm } => nm.is_finite(),
            Self::Disabled | Self::QuickStop => true,
        }
    }
}

/// The regime a drive runs in (from its input and the brake setting).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DriveRegime {
    /// Disabled, holding brake engaged: rotor locked, no current.
    Braked,
    /// Disabled, no brake: the rotor coasts under the load torque, no current.
    Coasting,
    /// Speed loop of eq. 14 on the target velocity.
    SpeedLoop,
    /// Current loop on the target torque.
    TorqueLoop,
    /// Speed loop on the quick-stop ramp.
    QuickStop,
}

/// The parameters of one emulated drive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveMotorParams {
    /// The nominal motor the drive electronics are tuned for: `Kv` scales the velocity
    /// target, `Kt = 1.5 Ktp` converts the torque target to a current reference, `Lp` and
    /// `Rp` set the current PI (`Kp = Lp wc`, `Kic = Rp wc`).
    pub nominal: MotorParams,
    /// The actual motor (physics of the block diagram). Its loop gains `Kpre`, `Kv`, `Ka`,
    /// `Ki` are those of the speed loop; normally only `Rp`, `Lp`, `Ktp`, `J` differ from
    /// `nominal`.
    pub actual: MotorParams,
    /// Bandwidth of the torque-mode current loop.
    pub current_loop: CurrentLoop,
    /// Disabled: brake (rotor locked) or coast.
    pub brake_when_disabled: bool,
    /// Quick-stop ramp deceleration (rad/s^2, positive).
    pub quick_stop_decel_rad_s2: f64,
}

/// An exact zero-order-hold step `x+ = ad x + bd (command, T_load, d)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Zoh {
    /// State matrix `exp(A dt)`.
    pub ad: Matrix4<f64>,
    /// Input matrix, columns command, `T_load`, `d`.
    pub bd: Matrix4x3<f64>,
}

impl Zoh {
    /// `ad x + bd (command, t_load, d)`.
    #[must_use]
    #[inline]
    pub fn apply(&self, x: &Vector4<f64>, command: f64, t_load: f64, d: f64) -> Vector4<f64> {
        self.ad * x + self.bd * Vector3::new(command, t_load, d)
    }

    /// [`Zoh::apply`] for a model whose fourth state stays zero (speed loop): the 3x3 blocks.
    #[must_use]
    #[inline]
    fn apply3(&self, x: &Vector4<f64>, command: f64, t_load: f64, d: f64) -> Vector4<f64> {
        let ad = self.ad.fixed_view::<3, 3>(0, 0);
        let bd = self.bd.fixed_view::<3, 3>(0, 0);
        let y = ad * x.fixed_rows::<3>(0) + bd * Vector3::new(command, t_load, d);
        Vector4::new(y[0], y[1], y[2], 0.0)
    }
}

/// `exp([[A, B], [0, 0]] dt)` split into `(Ad, Bd)` for a 3-state, 3-input system.
fn zoh3(a: &Matrix3<f64>, b: &Matrix3<f64>, dt: f64) -> (Matrix3<f64>, Matrix3<f64>) {
    let mut aug = SMatrix::<f64, 6, 6>::zeros();
    aug.fixed_view_mut::<3, 3>(0, 0).copy_from(&(a * dt));
    aug.fixed_view_mut::<3, 3>(0, 3).copy_from(&(b * dt));
    let e = aug.exp();
    (
        e.fixed_view::<3, 3>(0, 0).into_owned(),
        e.fixed_view::<3, 3>(0, 3).into_owned(),
    )
}

/// `exp([[A, B], [0, 0]] dt)` split into `(Ad, Bd)` for a 4-state, 3-input system.
fn zoh4(a: &Matrix4<f64>, b: &Matrix4x3<f64>, dt: f64) -> (Matrix4<f64>, Matrix4x3<f64>) {
    let mut aug = SMatrix::<f64, 7, 7>::zeros();
    aug.fixed_view_mut::<4, 4>(0, 0).copy_from(&(a * dt));
    aug.fixed_view_mut::<4, 3>(0, 4).copy_from(&(b * dt));
    let e = aug.exp();
    (
        e.fixed_view::<4, 4>(0, 0).into_owned(),
        e.fixed_view::<4, 3>(0, 4).into_owned(),
    )
}

/// Speed loop of eq. 14 with the disturbance column, from [`MotorParams::state_space`].
fn speed_zoh(actual: &MotorParams, dt: f64) -> Result<Zoh, MotorError> {
    let (a3, b2) = actual.state_space()?;
    let mut b = Matrix3::zeros();
    b.fixed_view_mut::<3, 2>(0, 0).copy_from(&b2);
    b[(2, 2)] = actual.j / actual.torque_constant()?;
    let (ad3, bd3) = zoh3(&a3, &b, dt);
    let mut ad = Matrix4::zeros();
    ad.fixed_view_mut::<3, 3>(0, 0).copy_from(&ad3);
    let mut bd = Matrix4x3::zeros();
    bd.fixed_view_mut::<3, 3>(0, 0).copy_from(&bd3);
    Ok(Zoh { ad, bd })
}

/// Torque loop from [`MotorParams::torque_mode_state_space`] of the actual motor, with the PI
/// gains and the torque-to-current scaling of the nominal one, plus the disturbance column.
fn torque_zoh(p: &DriveMotorParams, dt: f64) -> Result<Zoh, MotorError> {
    let act = &p.actual;
    let (mut a, b2) = act.torque_mode_state_space(&p.current_loop)?;
    let (kp, kic) = p.nominal.current_loop_gains(&p.current_loop)?;
    let kt_nominal = p.nominal.torque_constant()?;
    let l = act.l_p;
    // The entries of the mechanism crate's matrix that hold the PI gains and 1/Kt.
    a[(2, 2)] = -(kp + act.r_p) / l;
    a[(2, 3)] = kic / l;
    let mut b = Matrix4x3::zeros();
    b.fixed_view_mut::<4, 2>(0, 0).copy_from(&b2);
    b[(2, 0)] = kp / (l * kt_nominal);
    b[(3, 0)] = 1.0 / kt_nominal;
    b[(2, 2)] = act.j / act.torque_constant()?;
    let (ad, bd) = zoh4(&a, &b, dt);
    Ok(Zoh { ad, bd })
}

/// Rotor coasting with no current: `theta' = w`, `J w' = -T_load` (exact).
fn coast_zoh(actual: &MotorParams, dt: f64) -> Zoh {
    let mut ad = Matrix4::zeros();
    ad[(0, 0)] = 1.0;
    ad[(0, 1)] = dt;
    ad[(1, 1)] = 1.0;
    let mut bd = Matrix4x3::zeros();
    bd[(0, 1)] = -0.5 * dt * dt / actual.j;
    bd[(1, 1)] = -dt / actual.j;
    Zoh { ad, bd }
}

/// One emulated drive and its motor, stepped in fixed sub-steps.
#[derive(Debug, Clone, PartialEq)]
pub struct DriveMotor {
    params: DriveMotorParams,
    dt: f64,
    /// `1.5 Ktp` of the actual motor (N m/A).
    kt: f64,
    /// Integral gain of the current PI (V/(A s)).
    kic: f64,
    speed: Zoh,
    torque: Zoh,
    coast: Zoh,
    x: Vector4<f64>,
    input: DriveInput,
    regime: DriveRegime,
    /// Quick-stop ramp reference (rad/s).
    ramp: f64,
}

/// Speed below which a finished quick-stop ramp counts as standstill (rad/s).
pub const QUICK_STOP_STANDSTILL_RAD_S: f64 = 0.1;

impl DriveMotor {
    /// A drive at rest (`theta = 0`), disabled, for sub-steps of `dt` seconds.
    ///
    /// # Errors
    /// [`PlantError::Motor`] (reported as chain 0) for invalid motor parameters, bandwidth
    /// or `dt`, [`PlantError::InvalidParameter`] for a bad quick-stop deceleration.
    pub fn new(params: &DriveMotorParams, dt: f64) -> Result<Self, PlantError> {
        let motor = |source| PlantError::Motor { chain: 0, source };
        params.nominal.validate().map_err(motor)?;
        params.actual.validate().map_err(motor)?;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(motor(MotorError::InvalidStep { dt }));
        }
        let bw = params.current_loop.bandwidth;
        if !(bw.is_finite() && bw > 0.0) {
            return Err(motor(MotorError::InvalidParameter {
                param: MotorParam::Bandwidth,
                value: bw,
            }));
        }
        let decel = params.quick_stop_decel_rad_s2;
        if !(decel.is_finite() && decel > 0.0) {
            return Err(PlantError::InvalidParameter {
                key: "simulation.drive.quick_stop_decel_rad_s2",
                value: decel,
                reason: "must be finite and greater than 0",
            });
        }
        let speed = speed_zoh(&params.actual, dt).map_err(motor)?;
        let torque = torque_zoh(params, dt).map_err(motor)?;
        let coast = coast_zoh(&params.actual, dt);
        let kt = params.actual.torque_constant().map_err(motor)?;
        let (_, kic) = params
            .nominal
            .current_loop_gains(&params.current_loop)
            .map_err(motor)?;
        let all_finite = [&speed, &torque, &coast]
            .iter()
            .all(|z| z.ad.iter().chain(z.bd.iter()).all(|v| v.is_finite()));
        if !all_finite {
            return Err(motor(MotorError::InvalidStep { dt }));
        }
        let regime = if params.brake_when_disabled {
            DriveRegime::Braked
        } else {
            DriveRegime::Coasting
        };
        Ok(Self {
            params: *params,
            dt,
            kt,
            kic,
            speed,
            torque,
            coast,
            x: Vector4::zeros(),
            input: DriveInput::Disabled,
            regime,
            ramp: 0.0,
        })
    }

    /// The parameters.
    #[must_use]
    pub fn params(&self) -> &DriveMotorParams {
        &self.params
    }

    /// The sub-step (s).
    #[must_use]
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The discrete models `(speed loop, torque loop, coasting)` for one sub-step.
    #[must_use]
    pub fn discrete_models(&self) -> (&Zoh, &Zoh, &Zoh) {
        (&self.speed, &self.torque, &self.coast)
    }

    /// Places the rotor at `theta` (rad) at rest with no current, keeping the input.
    pub fn place(&mut self, theta: f64) {
        self.x = Vector4::new(theta, 0.0, 0.0, 0.0);
        self.ramp = 0.0;
    }

    /// The dynamic state and the ramp, to undo a sub-step.
    pub(crate) fn save(&self) -> (Vector4<f64>, f64) {
        (self.x, self.ramp)
    }

    /// Undoes to a [`DriveMotor::save`]d state.
    pub(crate) fn restore(&mut self, saved: (Vector4<f64>, f64)) {
        (self.x, self.ramp) = saved;
    }

    /// The state `(theta, w, i, xi)`.
    #[must_use]
    pub fn state(&self) -> Vector4<f64> {
        self.x
    }

    /// The input in force.
    #[must_use]
    pub fn input(&self) -> DriveInput {
        self.input
    }

    /// The regime in force.
    #[must_use]
    pub fn regime(&self) -> DriveRegime {
        self.regime
    }

    /// Rotor angle `theta` (rad).
    #[must_use]
    pub fn theta(&self) -> f64 {
        self.x[0]
    }

    /// Rotor speed `w` (rad/s).
    #[must_use]
    pub fn omega(&self) -> f64 {
        self.x[1]
    }

    /// Winding current `i` (A).
    #[must_use]
    pub fn current(&self) -> f64 {
        self.x[2]
    }

    /// Motor torque `1.5 Ktp i` of the actual motor (N m).
    #[must_use]
    pub fn torque(&self) -> f64 {
        self.kt * self.x[2]
    }

    /// The quick-stop ramp reference (rad/s); zero outside quick stop.
    #[must_use]
    pub fn ramp_reference(&self) -> f64 {
        self.ramp
    }

    /// Quick stop active, the ramp finished and the rotor below
    /// [`QUICK_STOP_STANDSTILL_RAD_S`]: what a drive reports as "motion stopped".
    #[must_use]
    pub fn quick_stop_complete(&self) -> bool {
        self.regime == DriveRegime::QuickStop
            && self.ramp == 0.0
            && self.x[1].abs() < QUICK_STOP_STANDSTILL_RAD_S
    }

    /// Sets the input from the next sub-step on.
    ///
    /// Transitions: entering quick stop starts the ramp at the present speed (setting it
    /// again does not restart it); entering the torque loop starts the PI integrator at the
    /// voltage that holds the present current at the present speed (`Kic xi = Rp i + Ktp w`);
    /// disabling cuts the current (and, with the brake, stops the rotor at once).
    ///
    /// # Errors
    /// [`MotorError::NonFinite`] for a non-finite target (the input is left unchanged).
    pub fn set_input(&mut self, input: DriveInput) -> Result<(), MotorError> {
        if !input.is_finite() {
            let quantity = match input {
                DriveInput::Torque { .. } => Quantity::TorqueReference,
                _ => Quantity::MotorCommand,
            };
            return Err(MotorError::NonFinite { quantity });
        }
        let regime = match input {
            DriveInput::Disabled if self.params.brake_when_disabled => DriveRegime::Braked,
            DriveInput::Disabled => DriveRegime::Coasting,
            DriveInput::Velocity { .. } => DriveRegime::SpeedLoop,
            DriveInput::Torque { .. } => DriveRegime::TorqueLoop,
            DriveInput::QuickStop => DriveRegime::QuickStop,
        };
        if regime != self.regime {
            match regime {
                DriveRegime::Braked => {
                    self.x[1] = 0.0;
                    self.x[2] = 0.0;
                    self.x[3] = 0.0;
                }
                DriveRegime::Coasting => {
                    self.x[2] = 0.0;
                    self.x[3] = 0.0;
                }
                DriveRegime::TorqueLoop => {
                    let act = &self.params.actual;
                    self.x[3] = (act.r_p * self.x[2] + act.k_tp * self.x[1]) / self.kic;
                }
                DriveRegime::QuickStop => self.ramp = self.x[1],
                DriveRegime::SpeedLoop => {}
            }
            if regime != DriveRegime::TorqueLoop {
                self.x[3] = 0.0;
            }
            if regime != DriveRegime::QuickStop {
                self.ramp = 0.0;
            }
            self.regime = regime;
        }
        self.input = input;
        Ok(())
    }

    /// Advances one sub-step with the load torque `t_load` (N m) and the disturbance `d`
    /// (rad/s^3) held over it. On error the state is left unchanged.
    ///
    /// # Errors
    /// [`MotorError::NonFinite`] for non-finite inputs or a non-finite result.
    #[inline]
    pub fn step(&mut self, t_load: f64, d: f64) -> Result<(), MotorError> {
        if !t_load.is_finite() {
            return Err(MotorError::NonFinite {
                quantity: Quantity::LoadTorque,
            });
        }
        if !d.is_finite() {
            return Err(MotorError::NonFinite {
                quantity: Quantity::MotorCommand,
            });
        }
        let mut ramp = self.ramp;
        let next = match (self.regime, self.input) {
            (DriveRegime::SpeedLoop, DriveInput::Velocity { rad_s }) => {
                self.speed
                    .apply3(&self.x, self.params.nominal.k_v * rad_s, t_load, d)
            }
            (DriveRegime::TorqueLoop, DriveInput::Torque { nm }) => {
                self.torque.apply(&self.x, nm, t_load, d)
            }
            (DriveRegime::QuickStop, _) => {
                let dec = self.params.quick_stop_decel_rad_s2 * self.dt;
                ramp = if ramp.abs() <= dec {
                    0.0
                } else {
                    ramp - dec.copysign(ramp)
                };
                self.speed
                    .apply3(&self.x, self.params.nominal.k_v * self.ramp, t_load, d)
            }
            (DriveRegime::Coasting, _) => self.coast.apply(&self.x, 0.0, t_load, 0.0),
            // Braked (or an input that does not match the regime, which set_input prevents).
            _ => Vector4::new(self.x[0], 0.0, 0.0, 0.0),
        };
        if next.sum().is_finite() {
            self.x = next;
            self.ramp = ramp;
            Ok(())
        } else {
            Err(MotorError::NonFinite {
                quantity: Quantity::MotorState,
            })
        }
    }
}
