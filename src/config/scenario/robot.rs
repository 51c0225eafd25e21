//! `[robot]`: the robot model, its drive limits and calibration, and how
//! its wheels are simulated.

use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// `[robot]`: the robot model and its drive. Every field has a default (the
/// shipped Husky on the default world), so `[robot]` may be left out.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RobotConfig {
    /// URDF file, relative to the scenario file's directory (default:
    /// `../assets/husky/husky.urdf`, the shipped Husky seen from `scenarios/`).
    pub urdf: PathBuf,
    /// Names of the four wheel joints (default: the URDF's continuous joints).
    pub wheel_joints: Option<Vec<String>>,
    /// Friction coefficient of the robot's colliders, wheels and chassis
    /// (default: 1.0).
    pub wheel_friction: f64,
    /// Linear damping of every link, 1/s (default: 0).
    pub linear_damping: f64,
    /// Angular damping of every link, 1/s (default: 0).
    pub angular_damping: f64,
    /// Multiplies every link's mass and inertia from the URDF (default: 1.0).
    pub mass_scale: f64,
    /// Torque limit of each wheel motor, N·m (default: 100). Only the
    /// `joints` model has motors: setting it selects that model where
    /// `wheel_model` is not given.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub motor_max_torque_nm: Option<f64>,
    /// Stiffness of rapier's velocity motor, its `factor` (default: 1e5,
    /// which holds the wheel speed within 0.5 %; 1e3 does not). Like
    /// `motor_max_torque_nm`, it selects the `joints` model.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub motor_factor: Option<f64>,
    /// Forward speed limit |v|, m/s; commands are saturated here (default: 1.0).
    pub max_speed_mps: f64,
    /// Yaw rate limit |ω|, rad/s; commands are saturated here (default: 2.0).
    pub max_yaw_rate_rps: f64,
    /// Effective track = URDF track × this factor, used in the diff-drive
    /// mapping to compensate for skid-steer scrubbing (default: the wheel
    /// model's calibration, [`JOINTS_EFFECTIVE_TRACK_FACTOR`] or
    /// [`CONTACT_EFFECTIVE_TRACK_FACTOR`], from `tests/sim_drive.rs`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub effective_track_factor: Option<f64>,
    /// How the wheels are simulated (default: `contact`, or `joints` where a
    /// motor field is set; see [`RobotConfig::wheel_model`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wheel_model: Option<WheelModel>,
}

/// `robot.wheel_model`: how the wheels drive the robot.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum WheelModel {
    /// The URDF as it is: five rigid bodies, each wheel on a revolute joint
    /// with a velocity motor (torque limit `motor_max_torque_nm`). About
    /// 2.2x the physics time of `contact`; the default until 2026-12-22.
    Joints,
    /// One rigid body carrying the chassis and wheel colliders (the URDF's
    /// shapes, masses and inertias combined); each wheel drives through its
    /// ground contacts' tangent velocity, its surface speed at the commanded
    /// wheel rate (a conveyor belt, friction-limited, no motor torque limit).
    /// No joints to solve: about 2.2x fewer physics seconds per step
    /// (docs/fleets.md); every trajectory differs from `joints`. The default.
    Contact,
}

/// `robot.motor_max_torque_nm` where it is not given, N·m.
pub const DEFAULT_MOTOR_MAX_TORQUE_NM: f64 = 100.0;
/// `robot.motor_factor` where it is not given.
pub const DEFAULT_MOTOR_FACTOR: f64 = 1e5;

impl RobotConfig {
    /// The wheel model: as given, else `joints` where a motor field is set
    /// (only that model has motors, so a motor setting asks for it), else
    /// `contact`, the faster model (docs/fleets.md).
    pub fn wheel_model(&self) -> WheelModel {
        self.wheel_model.unwrap_or(
            if self.motor_max_torque_nm.is_some() || self.motor_factor.is_some() {
                WheelModel::Joints
            } else {
                WheelModel::Contact
            },
        )
    }

    /// `motor_max_torque_nm`, or its default.
    pub fn motor_max_torque_nm(&self) -> f64 {
        self.motor_max_torque_nm
            .unwrap_or(DEFAULT_MOTOR_MAX_TORQUE_NM)
    }

    /// `motor_factor`, or its default.
    pub fn motor_factor(&self) -> f64 {
        self.motor_factor.unwrap_or(DEFAULT_MOTOR_FACTOR)
    }

    /// `effective_track_factor`, or the wheel model's calibrated default.
    pub fn effective_track_factor(&self) -> f64 {
        self.effective_track_factor
            .unwrap_or(match self.wheel_model() {
                WheelModel::Joints => JOINTS_EFFECTIVE_TRACK_FACTOR,
                WheelModel::Contact => CONTACT_EFFECTIVE_TRACK_FACTOR,
            })
    }
}

impl Default for RobotConfig {
    fn default() -> Self {
        Self {
            urdf: PathBuf::from("../assets/husky/husky.urdf"),
            wheel_joints: None,
            wheel_friction: 1.0,
            linear_damping: 0.0,
            angular_damping: 0.0,
            mass_scale: 1.0,
            motor_max_torque_nm: None,
            motor_factor: None,
            max_speed_mps: 1.0,
            max_yaw_rate_rps: 2.0,
            effective_track_factor: None,
            wheel_model: None,
        }
    }
}

/// The calibrated effective-track factor of `wheel_model = "joints"` for
/// the shipped URDF on the default world (cylinder wheels, friction 1.0,
/// `simplified` friction model, 2 substeps; 1.74 is best at 4 substeps).
/// `tests/sim_drive.rs` holds turn rates within 5 % with it and prints the
/// calibration sweep.
pub const JOINTS_EFFECTIVE_TRACK_FACTOR: f64 = 1.75;

/// The same calibration for `robot.wheel_model = "contact"`: its turn rate
/// is 0.48 x the commanded one per unit factor, nearly independent of the
/// rate and speed (`tests/sim_drive.rs` calibration sweep).
pub const CONTACT_EFFECTIVE_TRACK_FACTOR: f64 = 2.07;

#[cfg(test)]
mod tests {
    use super::*;

    fn robot(toml_text: &str) -> RobotConfig {
        toml::from_str(toml_text).unwrap()
    }

    /// Contact by default; a motor field asks for the only model with
    /// motors; a model given is kept, and with it its track calibration.
    #[test]
    fn the_wheel_model_is_contact_unless_a_motor_field_asks_for_joints() {
        let default = robot("");
        assert_eq!(default.wheel_model(), WheelModel::Contact);
        assert_eq!(
            default.effective_track_factor(),
            CONTACT_EFFECTIVE_TRACK_FACTOR
        );
        assert_eq!(default.motor_max_torque_nm(), DEFAULT_MOTOR_MAX_TORQUE_NM);
        for field in ["motor_max_torque_nm = 15.0", "motor_factor = 1000.0"] {
            let r = robot(field);
            assert_eq!(r.wheel_model(), WheelModel::Joints, "{field}");
            assert_eq!(r.effective_track_factor(), JOINTS_EFFECTIVE_TRACK_FACTOR);
        }
        assert_eq!(
            robot("motor_max_torque_nm = 15.0").motor_max_torque_nm(),
            15.0
        );
        assert_eq!(
            robot("wheel_model = \"joints\"").wheel_model(),
            WheelModel::Joints
        );
        assert_eq!(
            robot("wheel_model = \"contact\"\nmotor_factor = 1000.0").wheel_model(),
            WheelModel::Contact,
            "kept as given (validation then refuses the motor field)"
        );
    }
}
