//! Real TurtleBot3s over ROS 2, with no ROS installation: a pure-Rust client (ros2-client on
//! RustDDS). One node for the run; per robot, under its namespace, geometry_msgs/Twist (or
//! TwistStamped) out on /<ns>/cmd_vel, geometry_msgs/PoseStamped in on /<ns>/pose (where poses
//! come that way) and nav_msgs/Odometry in on /<ns>/odom, each with the scenario's QoS. DDS only
//! uses the interfaces the scenario names (loopback by default).

pub mod msgs;

use robots::ros2_config::{CmdVelType, Durability, Reliability, Ros2Config, TopicQos};
use robots::{Received, RobotLink, Twist};
use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::qos::{self, History, WhenFull};
use ros2_client::{
    Context, MessageTypeName, Name, Node, NodeName, NodeOptions, Publisher, QosProfile,
    Subscription,
};
use std::time::Duration;

#[derive(Debug, thiserror::Error)]
pub enum Ros2Error {
    #[error("ROS 2: {0}")]
    Setting(String),
    #[error("ROS 2: cannot start DDS on domain {domain}: {why}")]
    Start { domain: u16, why: String },
    #[error("ROS 2: `{name}` is not a usable ROS name: {why}")]
    Name { name: String, why: String },
    #[error("ROS 2: cannot create {what}: {why}")]
    Create { what: String, why: String },
}

/// The run's ROS 2 node: robots' links are made from it, and it must outlive them.
pub struct Session {
    node: Node,
    context: Context,
    config: Ros2Config,
    domain: u16,
}

fn profile(q: &TopicQos) -> QosProfile {
    let reliability = match q.reliability {
        // A full send window waits a little, not a whole base period.
        Reliability::Reliable => qos::Reliability::Reliable {
            when_full: WhenFull::Wait(Duration::from_millis(2)),
        },
        Reliability::BestEffort => qos::Reliability::BestEffort,
    };
    let durability = match q.durability {
        Durability::Volatile => qos::Durability::Volatile,
        Durability::TransientLocal => qos::Durability::TransientLocal,
    };
    QosProfile::publisher_default()
        .reliability(reliability)
        .durability(durability)
        .history(History::KeepLast {
            depth: q.depth.max(1),
        })
}

/// `/ns/topic` as ROS names it.
pub fn topic_name(namespace: &str, topic: &str) -> String {
    format!("/{}/{topic}", namespace.trim_matches('/'))
}

impl Session {
    /// Starts DDS on the configured domain (ROS_DOMAIN_ID when the scenario names none), on the
    /// configured interfaces only.
    pub fn open(config: &Ros2Config) -> Result<Self, Ros2Error> {
        let env = std::env::var("ROS_DOMAIN_ID").ok();
        let domain = config.domain(env.as_deref()).map_err(Ros2Error::Setting)?;
        if config.networks.is_empty() {
            return Err(Ros2Error::Setting(
                "`ros2.networks` names no interface".into(),
            ));
        }
        let start = |why: String| Ros2Error::Start { domain, why };
        let participant = DomainParticipantBuilder::new(domain)
            .with_only_networks(config.networks.iter().copied())
            .build()
            .map_err(|e| start(e.to_string()))?;
        let context =
            Context::from_domain_participant(participant).map_err(|e| start(e.to_string()))?;
        let name = NodeName::new("/", "acoustobots").map_err(|e| start(format!("{e:?}")))?;
        let node = context
            .new_node(name, NodeOptions::new().enable_rosout(false))
            .map_err(|e| start(format!("{e:?}")))?;
        Ok(Self {
            node,
            context,
            config: config.clone(),
            domain,
        })
    }

    pub fn domain(&self) -> u16 {
        self.domain
    }

    fn topic(
        &mut self,
        namespace: &str,
        topic: &str,
        (package, ty): (&str, &str),
        q: &TopicQos,
    ) -> Result<(ros2_client::dds::rustdds::Topic, QosProfile), Ros2Error> {
        let ns = format!("/{}", namespace.trim_matches('/'));
        let name = Name::new(&ns, topic).map_err(|e| Ros2Error::Name {
            name: topic_name(namespace, topic),
            why: format!("{e:?}"),
        })?;
        let qos = profile(q);
        let t = self
            .node
            .create_topic(&name, MessageTypeName::new(package, ty), &qos)
            .map_err(|e| Ros2Error::Create {
                what: format!("topic {}", topic_name(namespace, topic)),
                why: format!("{e:?}"),
            })?;
        Ok((t, qos))
    }

    fn subscribe<M: ros2_client::Message + 'static>(
        &mut self,
        namespace: &str,
        topic: &str,
        ty: (&str, &str),
        q: &TopicQos,
    ) -> Result<Subscription<M>, Ros2Error> {
        let (t, qos) = self.topic(namespace, topic, ty, q)?;
        self.node
            .create_subscription(&t, Some(qos))
            .map_err(|e| Ros2Error::Create {
                what: format!("subscription {}", topic_name(namespace, topic)),
                why: format!("{e:?}"),
            })
    }

    fn publish<M: ros2_client::Message>(
        &mut self,
        namespace: &str,
        ty: (&str, &str),
    ) -> Result<Publisher<M>, Ros2Error> {
        let q = self.config.qos.cmd_vel;
        let (t, qos) = self.topic(namespace, "cmd_vel", ty, &q)?;
        self.node
            .create_publisher(&t, Some(qos))
            .map_err(|e| Ros2Error::Create {
                what: format!("publisher {}", topic_name(namespace, "cmd_vel")),
                why: format!("{e:?}"),
            })
    }

    /// Robot `namespace`'s link; `poses`: take its poses from /<ns>/pose.
    pub fn link(&mut self, namespace: &str, poses: bool) -> Result<Ros2Link, Ros2Error> {
        let cmd = match self.config.cmd_vel_type() {
            CmdVelType::Twist => {
                CmdVel::Twist(self.publish(namespace, ("geometry_msgs", "Twist"))?)
            }
            CmdVelType::TwistStamped => {
                CmdVel::Stamped(self.publish(namespace, ("geometry_msgs", "TwistStamped"))?)
            }
        };
        let q = self.config.qos;
        let pose = if poses {
            Some(self.subscribe(namespace, "pose", ("geometry_msgs", "PoseStamped"), &q.pose)?)
        } else {
            None
        };
        let odom = self.subscribe(namespace, "odom", ("nav_msgs", "Odometry"), &q.odom)?;
        Ok(Ros2Link {
            cmd,
            pose,
            odom,
            received: (0, 0),
        })
    }

    /// Every endpoint DDS has discovered from others, as ROS names them.
    pub fn graph(&self) -> Vec<Endpoint> {
        let dp = self.context.domain_participant();
        let writers = dp.discovered_writers().into_iter().map(|w| Endpoint {
            writer: true,
            topic: ros_topic(&w.publication_topic_data.topic_name),
            type_name: ros_type(&w.publication_topic_data.type_name),
            reliable: w.publication_topic_data.qos().is_reliable(),
        });
        let readers = dp.discovered_readers().into_iter().map(|r| Endpoint {
            writer: false,
            topic: ros_topic(r.subscription_topic_data.topic_name()),
            type_name: ros_type(r.subscription_topic_data.type_name()),
            reliable: r.subscription_topic_data.qos().is_reliable(),
        });
        writers.chain(readers).collect()
    }
}

/// A publication or subscription someone else has on the network.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Endpoint {
    pub writer: bool,
    /// ROS form: /tb3_1/cmd_vel.
    pub topic: String,
    /// ROS form: geometry_msgs/msg/Twist.
    pub type_name: String,
    pub reliable: bool,
}

/// rt/tb3_1/cmd_vel → /tb3_1/cmd_vel.
fn ros_topic(dds: &str) -> String {
    dds.strip_prefix("rt").unwrap_or(dds).to_string()
}

/// geometry_msgs::msg::dds_::Twist_ → geometry_msgs/msg/Twist.
fn ros_type(dds: &str) -> String {
    dds.replace("::dds_::", "::")
        .trim_end_matches('_')
        .replace("::", "/")
}

enum CmdVel {
    Twist(Publisher<msgs::Twist>),
    Stamped(Publisher<msgs::TwistStamped>),
}

/// One robot's topics.
pub struct Ros2Link {
    cmd: CmdVel,
    pose: Option<Subscription<msgs::PoseStamped>>,
    odom: Subscription<msgs::Odometry>,
    /// Messages taken so far: poses, odometry.
    pub received: (u64, u64),
}

/// The newest of what a subscription holds (older samples are dropped), counting them.
fn newest<M: 'static + serde::de::DeserializeOwned>(
    sub: &Subscription<M>,
    count: &mut u64,
) -> Option<M> {
    let mut last = None;
    while let Ok(Some((m, _))) = sub.take() {
        *count += 1;
        last = Some(m);
    }
    last
}

impl RobotLink for Ros2Link {
    fn publish(&mut self, cmd: Twist) -> Result<(), String> {
        let twist = msgs::Twist {
            linear: msgs::Vector3 {
                x: cmd.v,
                y: 0.0,
                z: 0.0,
            },
            angular: msgs::Vector3 {
                x: 0.0,
                y: 0.0,
                z: cmd.w,
            },
        };
        match &self.cmd {
            CmdVel::Twist(p) => p.publish(twist).map_err(|e| format!("{e:?}")),
            CmdVel::Stamped(p) => p
                .publish(msgs::TwistStamped {
                    header: msgs::Header {
                        stamp: msgs::stamp_now(),
                        frame_id: "base_link".into(),
                    },
                    twist,
                })
                .map_err(|e| format!("{e:?}")),
        }
    }

    fn take(&mut self) -> Received {
        let (poses, odoms) = &mut self.received;
        let pose = self
            .pose
            .as_ref()
            .and_then(|s| newest(s, poses))
            .map(|m: msgs::PoseStamped| msgs::planar(&m.pose));
        let odometry = newest(&self.odom, odoms).map(|m: msgs::Odometry| {
            let t = m.twist.twist;
            (
                msgs::planar(&m.pose.pose),
                Twist {
                    v: t.linear.x,
                    w: t.angular.z,
                },
            )
        });
        Received { pose, odometry }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dds_names_read_back_the_ros_way() {
        assert_eq!(ros_topic("rt/tb3_1/cmd_vel"), "/tb3_1/cmd_vel");
        assert_eq!(
            ros_type("geometry_msgs::msg::dds_::TwistStamped_"),
            "geometry_msgs/msg/TwistStamped"
        );
        assert_eq!(topic_name("/tb3_1/", "odom"), "/tb3_1/odom");
    }
}
