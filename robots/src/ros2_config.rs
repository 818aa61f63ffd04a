//! How real TurtleBot3s are reached over ROS 2: the DDS domain, the distribution's conventions,
//! the interfaces discovery may use, and QoS per topic. Plain settings (scenario `[ros2]`); the
//! DDS side lives in the `ros2_backend` crate, so builds without it need no DDS.

use serde::{Deserialize, Serialize};
use std::net::{IpAddr, Ipv4Addr};

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Distro {
    /// cmd_vel is geometry_msgs/Twist.
    #[default]
    Humble,
    /// cmd_vel is geometry_msgs/TwistStamped (Jazzy's TurtleBot3 packages and newer).
    Jazzy,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CmdVelType {
    Twist,
    TwistStamped,
}

impl CmdVelType {
    pub fn ros_name(self) -> &'static str {
        match self {
            CmdVelType::Twist => "geometry_msgs/msg/Twist",
            CmdVelType::TwistStamped => "geometry_msgs/msg/TwistStamped",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Reliability {
    Reliable,
    BestEffort,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Durability {
    Volatile,
    TransientLocal,
}

/// One topic's QoS: rclcpp's defaults (reliable, volatile, keep-last 10), which the TurtleBot3
/// packages use for cmd_vel and odom.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TopicQos {
    pub reliability: Reliability,
    pub durability: Durability,
    /// Keep-last depth.
    pub depth: usize,
}

impl Default for TopicQos {
    fn default() -> Self {
        Self {
            reliability: Reliability::Reliable,
            durability: Durability::Volatile,
            depth: 10,
        }
    }
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct QosSet {
    pub cmd_vel: TopicQos,
    pub pose: TopicQos,
    pub odom: TopicQos,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Ros2Config {
    /// The DDS domain; absent: ROS_DOMAIN_ID, else 0.
    pub domain_id: Option<u16>,
    pub distro: Distro,
    /// cmd_vel's type; absent: the distribution's.
    pub cmd_vel: Option<CmdVelType>,
    /// Addresses of the interfaces DDS may use (discovery and data); loopback unless the
    /// scenario names the lab's network.
    pub networks: Vec<IpAddr>,
    pub qos: QosSet,
}

impl Default for Ros2Config {
    fn default() -> Self {
        Self {
            domain_id: None,
            distro: Distro::Humble,
            cmd_vel: None,
            networks: vec![IpAddr::V4(Ipv4Addr::LOCALHOST)],
            qos: QosSet::default(),
        }
    }
}

/// ROS 2 allows domain ids 0–232 (rmw's limit for UDP ports).
pub const MAX_DOMAIN_ID: u16 = 232;

impl Ros2Config {
    pub fn cmd_vel_type(&self) -> CmdVelType {
        self.cmd_vel.unwrap_or(match self.distro {
            Distro::Humble => CmdVelType::Twist,
            Distro::Jazzy => CmdVelType::TwistStamped,
        })
    }

    /// The domain: the setting, else ROS_DOMAIN_ID (`env`), else 0.
    pub fn domain(&self, env: Option<&str>) -> Result<u16, String> {
        let id = match (self.domain_id, env) {
            (Some(d), _) => d,
            (None, Some(s)) if !s.trim().is_empty() => s.trim().parse().map_err(|_| {
                format!("ROS_DOMAIN_ID=`{s}` is not a domain id (0–{MAX_DOMAIN_ID})")
            })?,
            _ => 0,
        };
        if id > MAX_DOMAIN_ID {
            return Err(format!("domain id {id} is above ROS 2's {MAX_DOMAIN_ID}"));
        }
        Ok(id)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn domain_comes_from_the_setting_then_the_environment() {
        let c = Ros2Config::default();
        assert_eq!(c.domain(None), Ok(0));
        assert_eq!(c.domain(Some("42")), Ok(42));
        assert!(c.domain(Some("x")).unwrap_err().contains("ROS_DOMAIN_ID"));
        assert!(c.domain(Some("300")).unwrap_err().contains("232"));
        let set = Ros2Config {
            domain_id: Some(7),
            ..c
        };
        assert_eq!(set.domain(Some("42")), Ok(7));
    }

    #[test]
    fn jazzy_means_twist_stamped_unless_told() {
        let j = Ros2Config {
            distro: Distro::Jazzy,
            ..Default::default()
        };
        assert_eq!(j.cmd_vel_type(), CmdVelType::TwistStamped);
        let t = Ros2Config {
            cmd_vel: Some(CmdVelType::Twist),
            ..j
        };
        assert_eq!(t.cmd_vel_type(), CmdVelType::Twist);
    }
}
