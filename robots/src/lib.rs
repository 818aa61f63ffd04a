//! TurtleBot3 robots: profiles, base_ctrl (velocity, acceleration and jerk limits), the backend
//! trait and the fleet trait that every controller and the run loop are written against, and the
//! simulated fleet on rapier2d.
//! Knows nothing of maps or acoustics: obstacles arrive as plain boxes.

pub mod backend;
pub mod base_ctrl;
pub mod fleet;
pub mod profile;
pub mod sim_backend;

pub use backend::{BackendError, Health, Odometry, Pose2, PoseSample, RobotBackend, Twist};
pub use base_ctrl::{AxisLimits, AxisState, BaseCtrl};
pub use fleet::{estimate, DriveState, Fleet, FleetEvent, RobotView, Truth};
pub use profile::{ProfileError, ProfileOverrides, RobotProfile};
pub use sim_backend::{
    ContactEvent, ContactKind, MocapConfig, OdometryNoise, SimRobotConfig, SimWorld,
    SimWorldConfig, StepMotion, WorldError,
};
