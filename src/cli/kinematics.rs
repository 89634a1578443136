//! `hilgate kinematics ik|fk`: the mechanism's kinematics from the command line, for checking
//! a calibration on site. Lengths in mm and angles in degrees at this edge; the mechanism crate
//! works in SI units.

use std::path::PathBuf;

use clap::{Args, Subcommand};
use mechanism::nalgebra::Vector3;
use mechanism::{Geometry, Pose};
use serde_json::json;

use super::CliError;
use super::config_cmd;

#[derive(Debug, Subcommand)]
pub(crate) enum KinematicsCmd {
    /// Inverse kinematics: slider positions, motor angles, Jacobian and its condition for a pose.
    Ik {
        /// The platform pose as Y_MM,Z_MM,BETA_DEG, e.g. `--pose 30,-30,0`.
        #[arg(long, allow_hyphen_values = true, value_name = "Y_MM,Z_MM,BETA_DEG")]
        pose: String,
        #[command(flatten)]
        common: Common,
    },
    /// Forward kinematics: the pose for the three non-redundant slider positions.
    Fk {
        /// Slider positions as Z1_MM,Z2_MM,Z3_MM, e.g. `--sliders 262.5,185.4,259.8`.
        #[arg(long, allow_hyphen_values = true, value_name = "Z1_MM,Z2_MM,Z3_MM")]
        sliders: String,
        #[command(flatten)]
        common: Common,
    },
}

#[derive(Debug, Args)]
pub(crate) struct Common {
    /// Configuration file (default: the embedded config/default.toml).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

pub(crate) fn run(cmd: KinematicsCmd) -> Result<(), CliError> {
    match cmd {
        KinematicsCmd::Ik { pose, common } => {
            let [y, z, beta] = parse_triple(&pose, "--pose", "Y_MM,Z_MM,BETA_DEG")?;
            let geometry = config_cmd::load(common.config.as_deref())?.geometry_si();
            ik(&geometry, Pose::from_mm_deg(y, z, beta), common.json)
        }
        KinematicsCmd::Fk { sliders, common } => {
            let z = parse_triple(&sliders, "--sliders", "Z1_MM,Z2_MM,Z3_MM")?;
            let geometry = config_cmd::load(common.config.as_deref())?.geometry_si();
            fk(&geometry, Vector3::from(z) * 1e-3, common.json)
        }
    }
}

/// Three comma-separated finite numbers.
fn parse_triple(text: &str, flag: &str, shape: &str) -> Result<[f64; 3], CliError> {
    let bad = |why: String| {
        CliError::bad_input(format!(
            "{flag} `{text}`: {why}; expected {shape}, e.g. 30,-30,0"
        ))
    };
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(bad(format!("{} value(s) given, 3 needed", parts.len())));
    }
    let mut out = [0.0; 3];
    for (slot, part) in out.iter_mut().zip(&parts) {
        *slot = match part.parse::<f64>() {
            Ok(v) if v.is_finite() => v,
            _ => return Err(bad(format!("`{part}` is not a finite number"))),
        };
    }
    Ok(out)
}

fn ik(geometry: &Geometry, pose: Pose, json: bool) -> Result<(), CliError> {
    let conf = geometry
        .configure(&pose)
        .map_err(|e| CliError::bad_input(format!("pose is outside the workspace: {e}")))?;
    let sliders_mm: Vec<f64> = conf.sliders().iter().map(|z| z * 1e3).collect();
    let motor_rad: Vec<f64> = geometry
        .motor_angles(&conf.sliders())
        .map_err(|e| CliError::bad_input(format!("motor angles: {e}")))?
        .iter()
        .copied()
        .collect();
    let j = conf.jacobian();
    // Rows: slider i; columns: d/dy (mm/mm), d/dz (mm/mm), d/dbeta (mm/rad).
    let jacobian: Vec<[f64; 3]> = (0..4)
        .map(|i| [j[(i, 0)], j[(i, 1)], j[(i, 2)] * 1e3])
        .collect();
    let condition = geometry.condition(&j);
    if json {
        let out = json!({
            "pose": {"y_mm": pose.y * 1e3, "z_mm": pose.z * 1e3, "beta_deg": pose.beta.to_degrees()},
            "geometry": geometry_json(geometry),
            "slider_mm": sliders_mm,
            "motor_rad": motor_rad,
            "jacobian": jacobian,
            "condition": condition,
        });
        say!("{out}");
        return Ok(());
    }
    say!(
        "pose y = {:.4} mm, z = {:.4} mm, beta = {:.4} deg",
        pose.y * 1e3,
        pose.z * 1e3,
        pose.beta.to_degrees()
    );
    say!("chain  slider (mm)    motor (rad)   dz/dy (mm/mm)  dz/dz (mm/mm)  dz/dbeta (mm/rad)");
    for i in 0..4 {
        say!(
            "{:>5}  {:>11.4}  {:>13.4}  {:>13.6}  {:>13.6}  {:>17.4}",
            i + 1,
            sliders_mm[i],
            motor_rad[i],
            jacobian[i][0],
            jacobian[i][1],
            jacobian[i][2]
        );
    }
    say!("condition number (beta column scaled by r3) = {condition:.4}");
    Ok(())
}

fn fk(geometry: &Geometry, sliders: Vector3<f64>, json: bool) -> Result<(), CliError> {
    let pose = geometry
        .forward_kinematics(&sliders)
        .map_err(|e| CliError::bad_input(format!("no pose for these sliders: {e}")))?;
    let (y, z, beta) = (pose.y * 1e3, pose.z * 1e3, pose.beta.to_degrees());
    if json {
        say!(
            "{}",
            json!({"pose": {"y_mm": y, "z_mm": z, "beta_deg": beta}})
        );
    } else {
        say!("pose y = {y:.6} mm, z = {z:.6} mm, beta = {beta:.6} deg");
    }
    Ok(())
}

fn geometry_json(g: &Geometry) -> serde_json::Value {
    json!({
        "R_mm": g.big_r * 1e3, "r_mm": g.r * 1e3, "R3_mm": g.big_r3 * 1e3, "r3_mm": g.r3 * 1e3,
        "L1_mm": g.l1 * 1e3, "L2_mm": g.l2 * 1e3, "L3_mm": g.l3 * 1e3, "pitch_mm": g.pitch * 1e3,
    })
}
