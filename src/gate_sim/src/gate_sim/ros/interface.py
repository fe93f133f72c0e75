"""The ROS interface of the workspace, in one place: topic and service names, frames, exit
codes, the private-parameter reader and its validators.

Every node (gate_sim's lockstep and realtime nodes, the flight node, the step test, the trainer's
bridge) imports names from here; see README "Layout". No rospy at import time.
"""
from __future__ import annotations

import math
import os
import re

#: Velocity setpoints to the autopilot (``geometry_msgs/TwistStamped``, world ENU, yaw rate in
#: ``angular.z``).
CMD_TOPIC = "/mavros/setpoint_velocity/cmd_vel"
#: The autopilot's velocity estimate (``geometry_msgs/TwistStamped``, world ENU).
VELOCITY_TOPIC = "/mavros/local_position/velocity_local"
#: The autopilot's local pose (``geometry_msgs/PoseStamped``).
LOCAL_POSE_TOPIC = "/mavros/local_position/pose"
#: FCU connection, arming and mode (``mavros_msgs/State``).
STATE_TOPIC = "/mavros/state"
#: Landed state (``mavros_msgs/ExtendedState``).
EXTENDED_STATE_TOPIC = "/mavros/extended_state"
#: Battery (``sensor_msgs/BatteryState``).
BATTERY_TOPIC = "/mavros/battery"
#: Sim time of the lockstep simulator (``rosgraph_msgs/Clock``).
CLOCK_TOPIC = "/clock"
#: Motion-capture pose of rigid body ``<body>`` (vrpn_client_ros, ``geometry_msgs/PoseStamped``).
POSE_TOPIC_FMT = "/vrpn_client_node/%s/pose"

#: The global e-stop (``std_msgs/Empty``); the flight node also listens on its ``~estop``.
ESTOP_TOPIC = "/estop"
#: mavros's frame for velocity setpoints (must be LOCAL_NED, its default, for world commands).
MAV_FRAME_PARAM = "/mavros/setpoint_velocity/mav_frame"

ARMING_SERVICE = "/mavros/cmd/arming"
SET_MODE_SERVICE = "/mavros/set_mode"

#: mavros's local frame id; the mocap / world frame id is a node parameter (default ``world``).
MAVROS_FRAME = "map"
WORLD_FRAME = "world"

#: Node names (the lockstep simulator's reset service is ``/<SIM_NODE_NAME>/reset``).
SIM_NODE_NAME = "gate_sim"
POLICY_NODE_NAME = "gate_policy"

#: Exit status of a node for a bad parameter (fatal before anything is advertised).
EXIT_BAD_PARAM = 2
#: Exit status of the flight node when its policy cannot be loaded.
EXIT_POLICY = 3


def pose_topic(body):
    """``/vrpn_client_node/<body>/pose``."""
    return POSE_TOPIC_FMT % body


#: The most drones one lockstep gate_sim node flies (``~drones``).
MAX_DRONES = 64


def drone_ns(i):
    """The namespace of drone ``i`` of a many-drone lockstep node: ``drone_<i>`` (its topics are
    the single vehicle's below ``/drone_<i>``, its reset and outcome below ``<node>/drone_<i>``;
    :func:`in_ns`)."""
    return "drone_%d" % int(i)


def in_ns(ns, name):
    """``name`` (a global name such as :data:`CMD_TOPIC`, or a node's private ``~x``) in namespace
    ``ns`` (:func:`drone_ns`): ``/<ns><name>`` or ``~<ns>/x``; ``ns`` empty: ``name`` unchanged
    (one drone: today's names)."""
    if not ns:
        return name
    if name.startswith("~"):
        return "~%s/%s" % (ns, name[1:])
    return "/%s/%s" % (ns, name.lstrip("/"))


class ParamError(ValueError):
    """An invalid node parameter; the message names it (``~name``)."""


def private_getter():
    """``get(name, default)`` over rospy's private parameters (``~name``); needs an initialised
    node."""
    import rospy

    def get(name, default=None):
        return rospy.get_param("~" + name, default)

    return get


# -- validators (each raises ParamError naming ~name) ----------------------------------------------


def number(name, value, positive=False, minimum=None, maximum=None):
    """A finite float; optionally > 0 and within [minimum, maximum]."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParamError("~%s must be a number, got %r" % (name, value))
    v = float(value)
    if not math.isfinite(v):
        raise ParamError("~%s must be finite, got %r" % (name, value))
    if positive and v <= 0.0:
        raise ParamError("~%s must be a positive number, got %r" % (name, value))
    if (minimum is not None and v < minimum) or (maximum is not None and v > maximum):
        raise ParamError("~%s must be in [%s, %s], got %r" % (name, minimum, maximum, value))
    return v


def boolean(name, value):
    """True / False, also from the strings "true" / "false"."""
    if isinstance(value, bool):
        return value
    if isinstance(value, str) and value.strip().lower() in ("true", "false"):
        return value.strip().lower() == "true"
    raise ParamError("~%s must be true or false, got %r" % (name, value))


def integer(name, value, minimum=None, maximum=None):
    """An int (an integral float is accepted); optionally >= minimum and <= maximum."""
    if isinstance(value, bool) or not isinstance(value, int):
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        else:
            raise ParamError("~%s must be an integer, got %r" % (name, value))
    if minimum is not None and value < minimum:
        raise ParamError("~%s must be an integer >= %d, got %r" % (name, minimum, value))
    if maximum is not None and value > maximum:
        raise ParamError("~%s must be an integer <= %d, got %r" % (name, maximum, value))
    return int(value)


def choice(name, value, options):
    """One of ``options``."""
    if value not in options:
        raise ParamError("~%s must be one of %s, got %r" % (name, "|".join(options), value))
    return value


#: A legal ROS base name (rosgraph.names.is_legal_base_name's rule, without needing rosgraph).
_BASE_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


def base_name(name, value):
    """A non-empty legal ROS base name (a letter, then letters, digits, ``_``), e.g. a mocap
    body."""
    if not isinstance(value, str) or not _BASE_NAME.match(value):
        raise ParamError("~%s must be a non-empty ROS base name (letters, digits, _), got %r"
                         % (name, value))
    return value


def path(name, value, must_exist=False):
    """A path string (``~`` expanded; empty or None gives ""); optionally an existing file."""
    if value is None:
        return ""
    if not isinstance(value, str):
        raise ParamError("~%s must be a path (string), got %r" % (name, value))
    p = os.path.expanduser(value.strip())
    if p and must_exist and not os.path.isfile(p):
        raise ParamError("~%s: no such file %r" % (name, p))
    return p


def gate_pose_params():
    """The declarations (:class:`gate_sim.ros.param_decl.Param`) of ``~gate_x/y/z/yaw``."""
    from .param_decl import Param

    return tuple(Param("gate_" + k, 0.0, "gate position, world ENU", unit="m")
                 for k in ("x", "y", "z")) + (
        Param("gate_yaw", 0.0, "gate normal (direction of passage), counter-clockwise from east, "
              "in [-pi, pi] (a value outside is an error: degrees are a common slip)",
              unit="rad"),)


def gate_pose(get, prefix="gate_"):
    """``GatePose`` from the ``~gate_x/y/z/yaw`` parameters (:func:`gate_pose_params`); an empty
    text is unset (the declared default: a launch file passes its empty arg through)."""
    from ..core.frames import GatePose

    names = [(prefix + p.name[len("gate_"):], p.default) for p in gate_pose_params()]
    values = []
    for name, default in names:
        v = get(name, default)
        values.append(number(name, default if v == "" else v))
    try:
        return GatePose(*values)
    except ValueError as e:
        raise ParamError(str(e))
