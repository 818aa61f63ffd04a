#!/usr/bin/env python3
"""A TurtleBot3 emulator on Cyclone DDS (PyPI `cyclonedds`), an independent peer for the
real-robot tests: no ROS and no code of the project. Per robot namespace it subscribes to
cmd_vel (geometry_msgs/Twist, or TwistStamped with --stamped) with the ROS 2 topic and type
names, integrates a unicycle, and publishes geometry_msgs/PoseStamped on /<ns>/pose (the true
pose, floor frame) and nav_msgs/Odometry on /<ns>/odom (its wheel odometry: the commanded
wheels, from where it started). --bias scales the right wheel's true speed (the odometry does
not see it, as encoders on a wheel of the wrong radius would not). Every command received is
logged as a JSON line with its wall-clock time (time.time()).

  tb3_emulator.py --domain 17 --robot tb3_1:0.9,0.8,90 --log cmds.jsonl [--stamped]
      [--bias 1.3] [--stop-poses-after 2.0] [--no-pose] [--duration 60]
"""
import argparse
import json
import math
import signal
import sys
import time
from dataclasses import dataclass, field

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, float64, int32, uint32
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

NS = "geometry_msgs::msg::dds_::"


@dataclass
class Vector3_(IdlStruct, typename=NS + "Vector3_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Twist_(IdlStruct, typename=NS + "Twist_"):
    linear: Vector3_ = field(default_factory=Vector3_)
    angular: Vector3_ = field(default_factory=Vector3_)


@dataclass
class Time_(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32 = 0
    nanosec: uint32 = 0


@dataclass
class Header_(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time_ = field(default_factory=Time_)
    frame_id: str = ""


@dataclass
class TwistStamped_(IdlStruct, typename=NS + "TwistStamped_"):
    header: Header_ = field(default_factory=Header_)
    twist: Twist_ = field(default_factory=Twist_)


@dataclass
class Point_(IdlStruct, typename=NS + "Point_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Quaternion_(IdlStruct, typename=NS + "Quaternion_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0
    w: float64 = 1.0


@dataclass
class Pose_(IdlStruct, typename=NS + "Pose_"):
    position: Point_ = field(default_factory=Point_)
    orientation: Quaternion_ = field(default_factory=Quaternion_)


@dataclass
class PoseStamped_(IdlStruct, typename=NS + "PoseStamped_"):
    header: Header_ = field(default_factory=Header_)
    pose: Pose_ = field(default_factory=Pose_)


@dataclass
class PoseWithCovariance_(IdlStruct, typename=NS + "PoseWithCovariance_"):
    pose: Pose_ = field(default_factory=Pose_)
    covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
class TwistWithCovariance_(IdlStruct, typename=NS + "TwistWithCovariance_"):
    twist: Twist_ = field(default_factory=Twist_)
    covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
class Odometry_(IdlStruct, typename="nav_msgs::msg::dds_::Odometry_"):
    header: Header_ = field(default_factory=Header_)
    child_frame_id: str = ""
    pose: PoseWithCovariance_ = field(default_factory=PoseWithCovariance_)
    twist: TwistWithCovariance_ = field(default_factory=TwistWithCovariance_)


WHEEL_SEPARATION = 0.160  # Burger


def quat(theta):
    return Quaternion_(0.0, 0.0, math.sin(theta / 2), math.cos(theta / 2))


def stamp():
    t = time.time()
    return Header_(Time_(int(t), int((t % 1) * 1e9)), "map")


class Robot:
    def __init__(self, dp, ns, start, args, qos):
        self.ns = ns
        self.true = list(start)
        self.odom = [0.0, 0.0, 0.0]
        self.cmd = (0.0, 0.0)
        self.stamped = args.stamped
        ty = TwistStamped_ if args.stamped else Twist_
        self.reader = DataReader(dp, Topic(dp, f"rt/{ns}/cmd_vel", ty), qos=qos)
        self.pose_w = DataWriter(dp, Topic(dp, f"rt/{ns}/pose", PoseStamped_), qos=qos)
        self.odom_w = DataWriter(dp, Topic(dp, f"rt/{ns}/odom", Odometry_), qos=qos)

    def take(self, log):
        for s in self.reader.take(N=100):
            tw = s.twist if self.stamped else s
            self.cmd = (tw.linear.x, tw.angular.z)
            log.write(json.dumps({"t": time.time(), "ns": self.ns, "v": self.cmd[0], "w": self.cmd[1]}) + "\n")
            log.flush()

    def integrate(self, dt, bias):
        v, w = self.cmd
        half = WHEEL_SEPARATION / 2
        left, right = v - w * half, (v + w * half) * bias
        tv, tw = (left + right) / 2, (right - left) / WHEEL_SEPARATION
        for p, (lv, lw) in ((self.true, (tv, tw)), (self.odom, (v, w))):
            p[0] += lv * dt * math.cos(p[2] + lw * dt / 2)
            p[1] += lv * dt * math.sin(p[2] + lw * dt / 2)
            p[2] += lw * dt

    def publish_pose(self):
        x, y, th = self.true
        self.pose_w.write(PoseStamped_(stamp(), Pose_(Point_(x, y, 0.0), quat(th))))

    def publish_odom(self):
        x, y, th = self.odom
        v, w = self.cmd
        tw = Twist_(Vector3_(v, 0, 0), Vector3_(0, 0, w))
        self.odom_w.write(Odometry_(Header_(stamp().stamp, "odom"), "base_footprint",
                                    PoseWithCovariance_(Pose_(Point_(x, y, 0.0), quat(th))),
                                    TwistWithCovariance_(tw)))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--domain", type=int, required=True)
    ap.add_argument("--robot", action="append", required=True, help="NS:x,y,heading_deg")
    ap.add_argument("--log", required=True)
    ap.add_argument("--stamped", action="store_true")
    ap.add_argument("--bias", type=float, default=1.0)
    ap.add_argument("--stop-poses-after", type=float, default=None,
                    help="stop publishing poses this many s after the first non-zero command")
    ap.add_argument("--no-pose", action="store_true")
    ap.add_argument("--duration", type=float, default=300.0)
    args = ap.parse_args()
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    qos = Qos(Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)), Policy.History.KeepLast(10),
              Policy.Durability.Volatile)
    dp = DomainParticipant(args.domain)
    robots = []
    for spec in args.robot:
        ns, pose = spec.split(":")
        x, y, h = (float(v) for v in pose.split(","))
        robots.append(Robot(dp, ns, (x, y, math.radians(h)), args, qos))
    log = open(args.log, "a")
    dt, k, started = 0.01, 0, None
    t0 = time.monotonic()
    poses_on = not args.no_pose
    while time.monotonic() - t0 < args.duration:
        for r in robots:
            r.take(log)
            r.integrate(dt, args.bias)
        if started is None and any(r.cmd != (0.0, 0.0) for r in robots):
            started = time.monotonic()
        if poses_on and args.stop_poses_after is not None and started is not None \
                and time.monotonic() - started > args.stop_poses_after:
            poses_on = False
            log.write(json.dumps({"t": time.time(), "poses_stopped": True}) + "\n")
            log.flush()
        for r in robots:
            if poses_on and k % 2 == 0:
                r.publish_pose()
            if k % 3 == 0:
                r.publish_odom()
        k += 1
        time.sleep(max(0.0, t0 + k * dt - time.monotonic()))


if __name__ == "__main__":
    main()
