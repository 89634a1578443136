//! Kinematics, Jacobian, Lagrangian dynamics and motor model of the redundantly actuated 3-DOF parallel mechanism.
