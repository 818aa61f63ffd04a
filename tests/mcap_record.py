"""Reads an MCAP file with the independent readers (PyPI mcap, mcap-ros2-support) and prints,
per topic, its schema, message encoding and every message's log time, header stamp and the
values tests/mcap_record.rs compares against telemetry.csv and events.csv. Usage:
mcap_record.py FILE."""
import json
import math
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def stamp(h):
    return h.stamp.sec * 1_000_000_000 + h.stamp.nanosec


def yaw(q):
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))


def values(schema, m):
    if schema == "geometry_msgs/msg/PoseStamped":
        p = m.pose
        return stamp(m.header), [p.position.x, p.position.y, yaw(p.orientation)]
    if schema == "nav_msgs/msg/Odometry":
        p, t = m.pose.pose, m.twist.twist
        return stamp(m.header), [p.position.x, p.position.y, yaw(p.orientation), t.linear.x, t.angular.z]
    if schema == "geometry_msgs/msg/Twist":
        return None, [m.linear.x, m.angular.z]
    if schema == "geometry_msgs/msg/PointStamped":
        return stamp(m.header), [m.point.x, m.point.y, m.point.z]
    if schema == "acoustobots_msgs/msg/BoardState":
        return stamp(m.header), [m.target_h, m.cmd_h, m.level, m.focus_z, m.pressure, m.flags, m.trap_h, m.margin]
    if schema == "rcl_interfaces/msg/Log":
        return m.stamp.sec * 1_000_000_000 + m.stamp.nanosec, [m.level, m.name, m.msg]
    raise SystemExit(f"unexpected schema {schema}")


topics = {}
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f, decoder_factories=[DecoderFactory()])
    profile = reader.get_header().profile
    for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
        t = topics.setdefault(channel.topic, {"schema": schema.name, "schema_encoding": schema.encoding,
                                              "encoding": channel.message_encoding, "messages": []})
        st, v = values(schema.name, decoded)
        t["messages"].append([message.log_time, st, v])
def finite(v):
    """NaN (a value the row did not have) as null: JSON has no NaN."""
    if isinstance(v, float) and math.isnan(v):
        return None
    if isinstance(v, list):
        return [finite(x) for x in v]
    return v


for t in topics.values():
    t["messages"] = [finite(m) for m in t["messages"]]
print(json.dumps({"profile": profile, "topics": topics}))
