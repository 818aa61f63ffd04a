//! TurtleBot3 robots: profiles, base_ctrl (velocity, acceleration and jerk limits), the backend
//! trait and the fleet trait that every controller and the run loop are written against, and the
//! simulated fleet on rapier2d.
//! Knows nothing of maps or acoustics: obstacles arrive as plain boxes.

pub mod backend;
pub mod base_ctrl;
pub mod fleet;
pub mod lab_fleet;
pub mod phasespace;
pub mod profile;
pub mod ros2_config;
pub mod shadow;
pub mod sim_backend;
pub mod watchdog;

pub use backend::{BackendError, Health, Odometry, Pose2, PoseSample, RobotBackend, Twist};
pub use base_ctrl::{AxisLimits, AxisState, BaseCtrl};
pub use fleet::{estimate, DriveState, Fleet, FleetEvent, RobotView, Truth};
pub use lab_fleet::{LabFleet, LabRobot, PoseFeed, PoseSource, Received, RobotLink};
pub use profile::{ProfileError, ProfileOverrides, RobotProfile};
pub use shadow::{ShadowConfig, ShadowFleet};
pub use sim_backend::{
    ContactEvent, ContactKind, MocapConfig, OdometryNoise, SimRobotConfig, SimWorld,
    SimWorldConfig, StepMotion, WorldError,
};
pub use watchdog::{StopReason, WatchdogConfig};
