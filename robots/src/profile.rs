//! TurtleBot3 profiles (ROBOTIS ROS 2 Humble packages and Nav2 parameters; see
//! shared/docs/physics.md §8) and user overrides.

use serde::{Deserialize, Serialize};

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ProfileError {
    #[error("unknown robot profile `{0}` (expected `burger` or `waffle_pi`)")]
    Unknown(String),
    #[error("profile `{profile}`: `{field}` must be a finite number > 0, got {value}")]
    NotPositive {
        profile: String,
        field: &'static str,
        value: f64,
    },
}

/// Physical and control limits of one robot. SI units: m, s, rad, kg.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotProfile {
    pub name: String,
    /// Max linear speed |v| (m/s).
    pub v_max: f64,
    /// Max turn rate |ω| (rad/s).
    pub w_max: f64,
    /// Max linear acceleration |dv/dt| (m/s²), Nav2 acc_lim_x (decel_lim_x is the same).
    pub lin_acc_max: f64,
    /// Max angular acceleration |dω/dt| (rad/s²), Nav2 acc_lim_theta.
    pub ang_acc_max: f64,
    /// Max linear jerk (m/s³): the project's choice, see `DEFAULT_LIN_JERK`.
    pub lin_jerk_max: f64,
    /// Max angular jerk (rad/s³): the project's choice, see `DEFAULT_ANG_JERK`.
    pub ang_jerk_max: f64,
    pub wheel_separation: f64,
    pub wheel_radius: f64,
    pub mass: f64,
    /// Radius of the circle that bounds the robot (Nav2 robot_radius).
    pub footprint_radius: f64,
}

/// No jerk limit is published for TurtleBot3. 10 m/s³ ramps the Nav2 acceleration limit
/// (2.5 m/s²) in 0.25 s, two or three steps of the 10 Hz Nav2 controller: gentle enough that a
/// start or stop is no step in force on a levitated bead, quick enough not to change the
/// robot's route timing (a full stop from 0.22 m/s takes 0.34 s instead of 0.09 s).
pub const DEFAULT_LIN_JERK: f64 = 10.0;
/// 16 rad/s³ ramps the angular limit (3.2 rad/s²) in 0.2 s, on the same reasoning.
pub const DEFAULT_ANG_JERK: f64 = 16.0;

impl RobotProfile {
    pub fn burger() -> Self {
        Self {
            name: "burger".into(),
            v_max: 0.22,
            w_max: 2.84,
            lin_acc_max: 2.5,
            ang_acc_max: 3.2,
            lin_jerk_max: DEFAULT_LIN_JERK,
            ang_jerk_max: DEFAULT_ANG_JERK,
            wheel_separation: 0.160,
            wheel_radius: 0.033,
            mass: 1.0,
            footprint_radius: 0.10,
        }
    }

    pub fn waffle_pi() -> Self {
        Self {
            name: "waffle_pi".into(),
            v_max: 0.26,
            w_max: 1.82,
            lin_acc_max: 2.5,
            ang_acc_max: 3.2,
            lin_jerk_max: DEFAULT_LIN_JERK,
            ang_jerk_max: DEFAULT_ANG_JERK,
            wheel_separation: 0.287,
            wheel_radius: 0.033,
            mass: 1.8,
            footprint_radius: 0.22,
        }
    }

    pub fn preset(name: &str) -> Result<Self, ProfileError> {
        match name.to_ascii_lowercase().replace('-', "_").as_str() {
            "burger" => Ok(Self::burger()),
            "waffle_pi" | "wafflepi" | "waffle" => Ok(Self::waffle_pi()),
            _ => Err(ProfileError::Unknown(name.into())),
        }
    }

    /// Every figure must be finite and positive.
    pub fn validate(&self) -> Result<(), ProfileError> {
        for (field, value) in self.fields() {
            if !(value.is_finite() && value > 0.0) {
                return Err(ProfileError::NotPositive {
                    profile: self.name.clone(),
                    field,
                    value,
                });
            }
        }
        Ok(())
    }

    fn fields(&self) -> [(&'static str, f64); 10] {
        [
            ("v_max", self.v_max),
            ("w_max", self.w_max),
            ("lin_acc_max", self.lin_acc_max),
            ("ang_acc_max", self.ang_acc_max),
            ("lin_jerk_max", self.lin_jerk_max),
            ("ang_jerk_max", self.ang_jerk_max),
            ("wheel_separation", self.wheel_separation),
            ("wheel_radius", self.wheel_radius),
            ("mass", self.mass),
            ("footprint_radius", self.footprint_radius),
        ]
    }

    /// This profile with the given overrides applied, validated.
    pub fn with(mut self, o: &ProfileOverrides) -> Result<Self, ProfileError> {
        let pairs: [(&mut f64, Option<f64>); 10] = [
            (&mut self.v_max, o.v_max),
            (&mut self.w_max, o.w_max),
            (&mut self.lin_acc_max, o.lin_acc_max),
            (&mut self.ang_acc_max, o.ang_acc_max),
            (&mut self.lin_jerk_max, o.lin_jerk_max),
            (&mut self.ang_jerk_max, o.ang_jerk_max),
            (&mut self.wheel_separation, o.wheel_separation),
            (&mut self.wheel_radius, o.wheel_radius),
            (&mut self.mass, o.mass),
            (&mut self.footprint_radius, o.footprint_radius),
        ];
        for (slot, value) in pairs {
            if let Some(v) = value {
                *slot = v;
            }
        }
        self.validate()?;
        Ok(self)
    }
}

/// Per-field overrides of a profile, as written in a scenario file.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProfileOverrides {
    pub v_max: Option<f64>,
    pub w_max: Option<f64>,
    pub lin_acc_max: Option<f64>,
    pub ang_acc_max: Option<f64>,
    pub lin_jerk_max: Option<f64>,
    pub ang_jerk_max: Option<f64>,
    pub wheel_separation: Option<f64>,
    pub wheel_radius: Option<f64>,
    pub mass: Option<f64>,
    pub footprint_radius: Option<f64>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_match_the_published_figures() {
        let b = RobotProfile::preset("Burger").unwrap();
        assert_eq!((b.v_max, b.w_max, b.wheel_separation), (0.22, 2.84, 0.160));
        let w = RobotProfile::preset("waffle-pi").unwrap();
        assert_eq!((w.v_max, w.w_max, w.footprint_radius), (0.26, 1.82, 0.22));
        assert!(matches!(
            RobotProfile::preset("roomba"),
            Err(ProfileError::Unknown(_))
        ));
    }

    #[test]
    fn overrides_apply_and_are_validated() {
        let o = ProfileOverrides {
            v_max: Some(0.1),
            ..Default::default()
        };
        assert_eq!(RobotProfile::burger().with(&o).unwrap().v_max, 0.1);
        let bad = ProfileOverrides {
            lin_jerk_max: Some(-1.0),
            ..Default::default()
        };
        let err = RobotProfile::burger().with(&bad).unwrap_err();
        assert!(err.to_string().contains("lin_jerk_max"), "{err}");
        let nan = ProfileOverrides {
            mass: Some(f64::NAN),
            ..Default::default()
        };
        assert!(RobotProfile::burger().with(&nan).is_err());
    }
}
