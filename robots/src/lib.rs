//! TurtleBot3 robots: profiles, base_ctrl (velocity, acceleration and jerk limits), the backend
//! trait that every controller is written against, and the simulated backend on rapier2d.
//! Knows nothing of maps or acoustics: obstacles arrive as plain boxes.

pub mod backend;
pub mod base_ctrl;
pub mod profile;
pub mod sim_backend;

pub use backend::{BackendError, Health, Odometry, Pose2, PoseSample, RobotBackend, Twist};
pub use base_ctrl::{AxisLimits, AxisState, BaseCtrl};
pub use profile::{ProfileError, ProfileOverrides, RobotProfile};
pub use sim_backend::{
    ContactEvent, ContactKind, MocapConfig, OdometryNoise, SimRobotConfig, SimWorld,
    SimWorldConfig, StepMotion, WorldError,
};
