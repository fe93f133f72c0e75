"""The commanded velocity as an RViz arrow at the drone (``rosrun gate_bringup cmd_vel_marker``).

RViz (Noetic) has no TwistStamped display: each setpoint on ``~cmd_topic`` becomes a Marker ARROW
on ``~marker`` from the latest ``~pose_topic`` pose, ``~scale`` s of travel long (DELETE for a
zero command; ``~rate``, ``~lifetime``; :data:`PARAMS`). Used by ``rviz.launch``; docs/flight.md.
"""
from __future__ import annotations

import math
import sys

from gate_sim.ros import interface, param_decl
from gate_sim.ros.param_decl import Param

#: The node's parameters, each declared once (the table in docs/flight.md is generated from it).
PARAMS = (
    Param("body", "drone", "rigid-body name: the pose topic is /vrpn_client_node/<body>/pose"),
    Param("cmd_topic", interface.CMD_TOPIC, "the setpoints to draw"),
    Param("pose_topic", "", "pose the arrow starts at; empty: the body's OptiTrack topic"),
    Param("scale", 0.5, "arrow length per m/s of command (seconds of travel)", unit="s"),
    Param("rate", 20.0, "most markers per second (0: every setpoint)", unit="Hz"),
    Param("lifetime", 0.5, "marker lifetime in RViz", unit="s"),
)


def read_params(get):
    """``{name: value}`` of :data:`PARAMS` from ``get(name, default)``.

    :raises interface.ParamError: a bad parameter."""
    d = param_decl.defaults(PARAMS)
    body = interface.base_name("body", get("body", d["body"]))
    return {
        "cmd_topic": str(get("cmd_topic", d["cmd_topic"])),
        "pose_topic": get("pose_topic", d["pose_topic"]) or interface.pose_topic(body),
        "scale": interface.number("scale", get("scale", d["scale"]), positive=True),
        "rate": interface.number("rate", get("rate", d["rate"]), minimum=0.0),
        "lifetime": interface.number("lifetime", get("lifetime", d["lifetime"]),
                                    minimum=0.0),
    }

#: Arrow colour (RGBA 0-1): orange, unlike the drone (blue) and the gate (maroon).
ARROW_RGBA = (1.0, 0.55, 0.0, 1.0)
#: Commands slower than this (m/s) draw no arrow.
MIN_SPEED = 1e-3


def arrow_points(position, velocity, scale):
    """Start and end of the arrow: the drone position and ``position + scale * velocity``."""
    p = [float(v) for v in position]
    v = [float(x) for x in velocity]
    return p, [p[i] + scale * v[i] for i in range(3)]


def make_marker(pose_msg, twist_msg, scale=0.5, lifetime_s=0.5, marker_id=0):
    """visualization_msgs/Marker ARROW for one TwistStamped at one PoseStamped (or a DELETE)."""
    import rospy
    from geometry_msgs.msg import Point
    from visualization_msgs.msg import Marker

    m = Marker()
    m.header.frame_id = pose_msg.header.frame_id or interface.WORLD_FRAME
    m.header.stamp = twist_msg.header.stamp
    m.ns, m.id = "cmd_vel", marker_id
    lin = twist_msg.twist.linear
    speed = math.sqrt(lin.x ** 2 + lin.y ** 2 + lin.z ** 2)
    if not math.isfinite(speed) or speed < MIN_SPEED:
        m.action = Marker.DELETE
        return m
    pos = pose_msg.pose.position
    start, end = arrow_points((pos.x, pos.y, pos.z), (lin.x, lin.y, lin.z), scale)
    m.type, m.action = Marker.ARROW, Marker.ADD
    m.points = [Point(*start), Point(*end)]
    m.pose.orientation.w = 1.0
    m.scale.x, m.scale.y, m.scale.z = 0.04, 0.08, 0.1  # shaft diameter, head diameter, head length
    m.color.r, m.color.g, m.color.b, m.color.a = ARROW_RGBA
    m.lifetime = rospy.Duration(lifetime_s)
    return m


def main():
    import rospy
    from geometry_msgs.msg import PoseStamped, TwistStamped
    from visualization_msgs.msg import Marker

    rospy.init_node("cmd_vel_marker")
    try:
        p = read_params(interface.private_getter())
    except interface.ParamError as e:
        rospy.logfatal("cmd_vel_marker: bad parameter: %s", e)
        return interface.EXIT_BAD_PARAM
    cmd_topic, pose_topic, scale = p["cmd_topic"], p["pose_topic"], p["scale"]
    rate, lifetime = p["rate"], p["lifetime"]
    min_period = rospy.Duration(1.0 / rate) if rate > 0 else rospy.Duration(0)
    pub = rospy.Publisher("~marker", Marker, queue_size=1)
    state = {"pose": None, "last": None}

    def on_pose(msg):
        state["pose"] = msg

    def on_cmd(msg):
        pose = state["pose"]
        if pose is None:
            return
        now = rospy.Time.now()
        if state["last"] is not None and now - state["last"] < min_period:
            return
        state["last"] = now
        pub.publish(make_marker(pose, msg, scale, lifetime))

    rospy.Subscriber(pose_topic, PoseStamped, on_pose, queue_size=1, tcp_nodelay=True)
    rospy.Subscriber(cmd_topic, TwistStamped, on_cmd, queue_size=1, tcp_nodelay=True)
    rospy.loginfo("cmd_vel_marker: %s at %s -> %s", cmd_topic, pose_topic, pub.resolved_name)
    rospy.spin()
    return 0


if __name__ == "__main__":
    sys.exit(main())
