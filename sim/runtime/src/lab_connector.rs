//! How a run reaches real robots: a [`LabConnector`] opens each robot's [`RobotLink`] for a
//! scenario (the ROS 2 backend gives one, where the build has it). Apart from the lab run itself
//! (`lab_run`) so that the twin can hold a connector without importing the run.

use robots::RobotLink;
use scenario::Scenario;

/// The robots' links, opened.
pub struct Connected {
    /// One per robot, in the scenario's order.
    pub links: Vec<Box<dyn RobotLink>>,
    pub domain: u16,
    /// Whatever must outlive the links (the DDS node).
    pub keep: Box<dyn Send>,
}

/// Opens the links of a scenario's real robots.
pub trait LabConnector: Send + Sync {
    fn connect(&self, scenario: &Scenario) -> Result<Connected, String>;
}
