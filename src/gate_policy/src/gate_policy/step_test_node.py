"""The step test's ROS node (``rosrun gate_policy step_test``): :mod:`gate_policy.step_test`.

Pose and ``/mavros/state`` in; setpoints (``~rate``, from the first tick), ``~status`` and FCU
requests out. Parameters: :data:`PARAMS` (the :class:`StepTestParams` fields plus ``body``,
``pose_topic``, ``rate``, ``frame_id``, ``exit_when_done``; the table in docs/sysid.md is generated
from it). Exit status: 0 done, 1 aborted, 2 a bad parameter.
"""
from __future__ import annotations

import sys
import threading
import time
from dataclasses import fields

from gate_sim.core import spec
from gate_sim.ros import interface, param_decl
from gate_sim.ros.interface import ParamError
from gate_sim.ros.param_decl import Param

from .fcu_requests import FcuRequests
from .step_test import ABORT, StepTestCore, StepTestParams

NODE_NAME = "step_test"
#: Exit status when the test ended in ABORT.
EXIT_ABORTED = 1

#: The node's parameters, each declared once (the test's on :class:`StepTestParams`).
PARAMS = tuple(param_decl.from_field(StepTestParams, n)
               for n in param_decl.field_params(StepTestParams)) + (
    Param("body", "drone", "rigid-body name: the pose topic is /vrpn_client_node/<body>/pose"),
    Param("pose_topic", "", "pose topic; empty: the body's OptiTrack topic"),
    Param("rate", 1.0 / spec.TS_S, "setpoint rate", unit="Hz"),
    Param("frame_id", interface.WORLD_FRAME, "frame_id of the setpoints"),
    Param("exit_when_done", True, "exit when the test is done and the FCU has left OFFBOARD"),
)
_DEFAULTS = param_decl.defaults(PARAMS)


def read_params(get):
    """``(StepTestParams, settings)`` from ``get(name, default)`` (private names without ``~``).

    ``settings``: ``pose_topic``, ``rate``, ``frame_id``, ``exit_when_done``.
    :raises ParamError: a bad parameter.
    """
    d = {}
    for f in fields(StepTestParams):
        v = get(f.name, None)
        if v is not None:
            d[f.name] = tuple(v) if isinstance(v, list) else v
    try:
        params = StepTestParams.from_dict(d)
    except (TypeError, ValueError) as e:
        raise ParamError(str(e))
    dflt = _DEFAULTS
    body = interface.base_name("body", get("body", dflt["body"]))
    settings = {
        "pose_topic": get("pose_topic", dflt["pose_topic"]) or interface.pose_topic(body),
        "rate": interface.number("rate", get("rate", dflt["rate"]), positive=True),
        "frame_id": str(get("frame_id", dflt["frame_id"])),
        "exit_when_done": interface.boolean("exit_when_done",
                                            get("exit_when_done", dflt["exit_when_done"])),
    }
    return params, settings


def main():
    """Run the node; returns the exit status."""
    import rospy
    from geometry_msgs.msg import PoseStamped, TwistStamped
    from mavros_msgs.msg import State
    from std_msgs.msg import String

    from gate_sim.ros.ros_conversions import command_to_twist_stamped, pose_to_numpy

    rospy.init_node(NODE_NAME)
    try:
        params, settings = read_params(interface.private_getter())
    except ParamError as e:
        rospy.logfatal("step_test: bad parameter: %s", e)
        return interface.EXIT_BAD_PARAM
    core = StepTestCore(params)
    lock = threading.Lock()

    def on_pose(msg):
        p, yaw = pose_to_numpy(msg)
        with lock:
            core.on_pose(p, yaw, time.monotonic())

    def on_state(msg):
        with lock:
            core.on_state(msg.armed, msg.mode, time.monotonic())

    pose_topic, frame_id = settings["pose_topic"], settings["frame_id"]
    pub = rospy.Publisher(interface.CMD_TOPIC, TwistStamped, queue_size=1, tcp_nodelay=True)
    status_pub = rospy.Publisher("~status", String, queue_size=10, latch=True)
    rospy.Subscriber(pose_topic, PoseStamped, on_pose, queue_size=1, tcp_nodelay=True)
    rospy.Subscriber(interface.STATE_TOPIC, State, on_state, queue_size=10, tcp_nodelay=True)
    requests = FcuRequests(NODE_NAME, maxsize=8)
    rospy.loginfo("step_test: axes %s, steps %s, %.1f s of test once armed + OFFBOARD; pose %s, "
                  "safety box +-%s m, auto_offboard %s, auto_arm %s", ",".join(params.axes),
                  list(params.step), core.total_s, pose_topic, list(params.box_m),
                  params.auto_offboard, params.auto_arm)
    msg = TwistStamped()
    status = None
    rate = rospy.Rate(settings["rate"])
    finished_t = None
    while not rospy.is_shutdown():
        with lock:
            out = core.tick(time.monotonic())
            events, core.events[:] = list(core.events), []
        for _, text in events:
            (rospy.logwarn if "ABORT" in text else rospy.loginfo)("step_test: %s", text)
        command_to_twist_stamped(out.command, rospy.Time.now(), frame_id, msg)
        pub.publish(msg)
        for kind, value in out.requests:
            requests.put(kind, value)
        s = "%s %s" % (out.state, out.segment or "")
        if s != status:
            status = s
            status_pub.publish(String(data=s.strip()))
        if out.finished and settings["exit_when_done"]:
            # a few more zero setpoints, then leave: the launch ends and the bag closes
            finished_t = finished_t or time.monotonic()
            if time.monotonic() - finished_t > 0.5:
                rospy.loginfo("step_test: finished (%s)%s; exiting", out.state,
                              ": " + core.reason if core.reason else "")
                break
        try:
            rate.sleep()
        except rospy.ROSInterruptException:
            break
    requests.stop()
    return EXIT_ABORTED if core.state == ABORT else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
