"""The flight node's private parameters, validated, and its controller (no ROS master needed).

Defaults and comments: ``config/gate_policy.yaml``; the table: docs/flight.md "Flight node
parameters".
"""
from __future__ import annotations

import math
import os

import numpy as np

from gate_sim import interface, spec
from gate_sim.course import CourseError, load_course
from gate_sim.interface import ParamError

from .controllers import ControllerError, load_controller
from .flight import FlightParams, flight_task
from .tflite_policy import PolicyLoadError

#: ``~policy`` when empty: the trainer's latest export.
DEFAULT_POLICY = "~/.ros/gate_td3/latest/actor.tflite"
CONTROLLERS = ("tflite", "pd")
TRIGGERS = ("pose", "timer")
#: mavros's velocity setpoint frame parameter (absent: mavros's default LOCAL_NED).
MAV_FRAME_PARAM = interface.MAV_FRAME_PARAM
#: The global e-stop (``std_msgs/Empty``), besides the node's own ``~estop``.
ESTOP_TOPIC = interface.ESTOP_TOPIC
#: FlightParams fields that are not ROS parameters (the node takes them from the controller).
NOT_PARAMS = ("action_repeat", "start_region")
#: The gate pose parameters; on the vehicle (``~sim`` false) each must be given (no default).
GATE_PARAMS = ("gate_x", "gate_y", "gate_z", "gate_yaw")


def read_params(get):
    """Validated node settings from ``get(name, default)`` (private names without ``~``).

    :return: dict with ``controller``, ``policy``, ``pd_gains``, ``course`` (a
        :class:`gate_sim.course.Course` or None), ``ignored`` (gate params a course overrides),
        ``gate`` (on a course: its gate 0), ``pose_topic``,
        ``velocity_topic``, ``rate``, ``trigger``, ``frame_id``, ``action_repeat`` (None = from
        the policy metadata), ``flight`` (a dict of :class:`FlightParams` keys; ``sim`` None when
        ``~sim`` is unset or "": :func:`require_sim` refuses that).
    :raises ParamError: naming the bad parameter; on the vehicle (``~sim`` false) also a missing
        gate parameter (:data:`GATE_PARAMS`: the gate pose has no default there) unless a
        ``~course`` is given; a bad course file (the key or gate it names), or a course whose
        gates the vehicle fence (world floor / ceiling) cuts off.
    """
    out = {"controller": interface.choice("controller", get("controller", "tflite"), CONTROLLERS)}
    policy = interface.path("policy", get("policy", "") or DEFAULT_POLICY) or DEFAULT_POLICY
    out["policy"] = os.path.abspath(os.path.expanduser(policy))
    gains = get("pd_gains", {}) or {}
    if not isinstance(gains, dict):
        raise ParamError("~pd_gains must be a mapping of PD gains, got %r" % (gains,))
    out["pd_gains"] = gains
    course_arg = get("course", "") or ""
    if not isinstance(course_arg, str):
        raise ParamError("~course must be a course name (%s) or a course file path, got %r"
                         % (", ".join(sorted(_named())), course_arg))
    out["course"] = None
    if course_arg.strip():
        if course_arg.strip().startswith("random:"):
            raise ParamError("~course: %r: flights need a fixed course (a name or a file); "
                             "random:N is for training and evaluation" % course_arg)
        try:
            out["course"] = load_course(os.path.expanduser(course_arg.strip()))
        except CourseError as e:
            raise ParamError("~course: %s" % e)
    out["ignored"] = ([n for n in GATE_PARAMS if get(n, None) not in (None, "")]
                      if out["course"] is not None else [])
    sim = get("sim", "")
    if out["course"] is None and sim not in ("", None) and not interface.boolean("sim", sim):
        missing = [name for name in GATE_PARAMS if get(name, None) in (None, "")]
        if missing:
            raise ParamError(
                "%s not set: on the vehicle (~sim false) the gate pose has no default; give "
                "all of %s (world ENU, m and rad; flight.launch sim:=false gate_x:=... "
                "gate_y:=... gate_z:=... gate_yaw:=...)" % (", ".join("~" + n for n in missing),
                                                            ", ".join(GATE_PARAMS)))
    if out["course"] is not None:
        out["gate"] = out["course"].gates[0]
    else:
        out["gate"] = interface.gate_pose(get)
        if not -math.pi <= out["gate"].yaw <= math.pi:
            raise ParamError("~gate_yaw must be in [-pi, pi] rad, got %r (degrees?)"
                             % out["gate"].yaw)
    body = interface.base_name("body", get("body", "drone"))
    out["pose_topic"] = get("pose_topic", "") or interface.pose_topic(body)
    out["velocity_topic"] = get("velocity_topic", "") or interface.VELOCITY_TOPIC
    out["rate"] = interface.number("rate", get("rate", 1.0 / spec.TS_S), minimum=1.0,
                                   maximum=500.0)
    out["trigger"] = interface.choice("trigger", get("trigger", "pose"), TRIGGERS)
    out["frame_id"] = get("frame_id", interface.MAVROS_FRAME) or interface.MAVROS_FRAME
    # 0 = the trained value from actor.json
    out["action_repeat"] = interface.integer("action_repeat", get("action_repeat", 0),
                                             minimum=0) or None
    flight = {}
    for key, default in FlightParams().to_dict().items():
        if key in NOT_PARAMS:
            continue
        if key == "sim":  # "" / unset: None, refused by require_sim
            v = get(key, "")
            v = None if v in ("", None) else interface.boolean(key, v)
        else:
            v = get(key, default)
            if isinstance(default, bool):
                v = interface.boolean(key, v)
            elif isinstance(default, float):
                v = interface.number(key, v)
            elif isinstance(default, int):
                v = interface.integer(key, v, minimum=1)
        if key == "geofence_world" and v in ("", [], None):
            v = None
        flight[key] = v
    try:
        params = FlightParams(**flight)
    except (TypeError, ValueError) as e:
        raise ParamError("flight parameter: %s" % e)
    if flight["sim"] is not None:
        try:  # only a course can fail (course_fence)
            flight_task(out["gate"], params, out["course"])
        except ValueError as e:
            raise ParamError("~course: %s" % e)
    out["flight"] = flight
    return out


def _named():
    from gate_sim.course import named_courses

    return named_courses()


def require_sim(settings):
    """``settings["flight"]["sim"]``, which must have been set (no guessing between the simulator
    and the vehicle).

    :raises ParamError: ``~sim`` unset or "".
    """
    sim = settings["flight"]["sim"]
    if sim is None:
        raise ParamError("~sim is not set: give _sim:=true (the realtime gate_sim) or _sim:=false "
                         "(the vehicle: strict checks); flight.launch sets it from its sim arg")
    return sim


def load_node_controller(settings):
    """The :class:`gate_policy.controllers.Controller` the settings name.

    :raises ParamError: bad ``~pd_gains`` (or a ``~policy`` that is no ``.tflite``).
    :raises gate_policy.tflite_policy.PolicyLoadError: missing, corrupt or mismatched policy files.
    """
    pd = settings["controller"] == "pd"
    try:
        return load_controller("pd" if pd else settings["policy"], pd_gains=settings["pd_gains"],
                               action_repeat=settings["action_repeat"])
    except ControllerError as e:
        raise ParamError("~%s: %s" % ("pd_gains" if pd else "policy", e))


def start_region_from_metadata(metadata):
    """The trained start region (4 rows x, y, z, yaw: [min, max], gate frame) of an actor.json
    dict: ``training_config.start_region`` or ``training_config.sim.start_region``; else
    :data:`gate_sim.spec.START_REGION`.

    :return: ``(region as a tuple of rows, source text)``.
    :raises ValueError: a malformed start region.
    """
    cfg = (metadata or {}).get("training_config") or {}
    for where, d in (("training_config", cfg), ("training_config.sim", cfg.get("sim") or {})):
        if isinstance(d, dict) and d.get("start_region") is not None:
            try:
                region = np.asarray(d["start_region"], dtype=np.float64)
            except (TypeError, ValueError):
                region = np.zeros(0)
            if region.shape != (4, 2) or not np.all(np.isfinite(region)) \
                    or np.any(region[:, 0] >= region[:, 1]):
                raise ValueError("actor.json %s.start_region must be 4 [min, max] rows "
                                 "(x, y, z, yaw), got %r" % (where, d["start_region"]))
            return tuple(tuple(r) for r in region.tolist()), "actor.json " + where
    return tuple(tuple(r) for r in spec.START_REGION.tolist()), "gate_sim.spec.START_REGION"


def controller_start_region(controller):
    """:func:`start_region_from_metadata` of a TFLite controller's actor.json (PD: the spec's).

    :raises gate_policy.tflite_policy.PolicyLoadError: a malformed start region.
    """
    metadata = getattr(controller.policy, "metadata", None) if controller.kind == "tflite" \
        else None
    try:
        return start_region_from_metadata(metadata)
    except ValueError as e:
        raise PolicyLoadError(str(e))
