"""The flight node's private parameters, validated, and its controller (no ROS master needed).

:data:`PARAMS` declares every parameter once (default, type, unit, doc): here, or on its
:class:`gate_policy.flight.FlightParams` field. ``config/gate_policy.yaml`` and the table in
docs/flight.md "Flight node parameters" are generated from it (``scripts/gen_params.py``; print
them with ``python -m gate_policy.node_params --yaml`` / ``--markdown``).
"""
from __future__ import annotations

import math
import os

import numpy as np

from gate_sim.core import spec
from gate_sim.core.course_file import CourseError, load_course
from gate_sim.ros import interface, param_decl
from gate_sim.ros.interface import ParamError
from gate_sim.ros.param_decl import Param, Section

from .controllers import ControllerError, load_controller
from .flight import FlightParams, flight_task
from .tflite_policy import PolicyLoadError

#: ``~policy`` when empty: the trainer's latest export.
DEFAULT_POLICY = "~/.ros/gate_td3/latest/actor.tflite"
CONTROLLERS = ("tflite", "pd", "racer")
TRIGGERS = ("pose", "timer")
#: mavros's velocity setpoint frame parameter (absent: mavros's default LOCAL_NED).
MAV_FRAME_PARAM = interface.MAV_FRAME_PARAM
#: The global e-stop (``std_msgs/Empty``), besides the node's own ``~estop``.
ESTOP_TOPIC = interface.ESTOP_TOPIC
#: FlightParams fields that are not ROS parameters (the node takes them from the controller).
NOT_PARAMS = ("action_repeat", "start_region")
#: The gate pose parameters; on the vehicle (``~sim`` false) each must be given (no default).
GATE_PARAMS = ("gate_x", "gate_y", "gate_z", "gate_yaw")


def _flight(*names):
    return tuple(param_decl.from_field(FlightParams, n) for n in names)


#: Every private parameter of the node, in the order of config/gate_policy.yaml.
PARAMS = (
    Section("controller"),
    Param("controller", "tflite",
          "tflite (the trained actor) | pd (gate_policy.pd.PDController baseline) | racer "
          "(gate_policy.racer.Racer, the course preset's demonstrator; courses only)"),
    Param("policy", "", "actor.tflite path (its actor.json beside it); \"\" = %s; missing / "
          "corrupt / sha256 mismatch: the node exits (status 3) before it advertises anything, "
          "so nothing is ever armed or switched" % DEFAULT_POLICY),
    Param("action_repeat", 0, "setpoint periods each actor decision is held; 0 = actor.json "
          "training_config.action_repeat (missing: 1, with a warning; malformed: the node exits, "
          "status 3); the PD decides every period"),
    Param("pd_gains", {}, "PD gain overrides (gate_policy.pd.PDGains: kp_x, kp_y, kd_y, kp_z, "
          "kd_z, kp_yaw, kd_yaw, v_forward_max, v_forward_min, align_m; "
          "config/pd_gains.yaml)"),
    Section("race course (issue 11; docs/flight.md \"Flying a course\")"),
    Param("course", "", "\"\": the single gate below; else a shipped course name (single, "
          "slalom, hairpin) or a course file (docs/course.md): the gates in order (~gate_index), "
          "the course's flight volume as the geofence, the course generator's start rules before "
          "FLY, max_fly_s per gate; the gate_* params are then ignored (logged). A bad course: "
          "exit status 2, naming the key or gates[i], before anything is advertised"),
    Section("gate (world ENU): the observation is the drone's state in this gate's frame",
            "Not set here on purpose: in the simulation (sim: true) they default to 0 (the gate "
            "at the origin); on the vehicle (sim: false) each must be given (the node exits with "
            "status 2 naming the missing ones; flight.launch sim:=false stops before anything "
            "starts)."),
) + tuple(Param(p.name, p.default, p.doc, p.unit, yaml="comment")
          for p in interface.gate_pose_params()) + (
    Section("topics and timing"),
    Param("body", "drone", "mocap body: pose topic /vrpn_client_node/<body>/pose"),
    Param("pose_topic", "", "\"\" = /vrpn_client_node/<body>/pose"),
    Param("velocity_topic", "", "\"\" = %s" % interface.VELOCITY_TOPIC),
    Param("rate", 1.0 / spec.TS_S, "setpoint rate on %s (the policy's 1/Ts), 1 to 500"
          % interface.CMD_TOPIC, unit="Hz"),
    Param("trigger", "pose", "pose: compute each setpoint in the pose callback (lowest latency; "
          "a fallback timer keeps zero / hold setpoints flowing without poses); timer: compute "
          "on a fixed-rate timer from the latest pose"),
    Param("frame_id", interface.MAVROS_FRAME, "header.frame_id of the setpoints (mavros's local "
          "frame)"),
) + _flight("velocity_source", "pose_diff_tau_s") + (
    Section("simulator or vehicle"),
) + _flight("sim") + (
    Section("sequence"),
) + _flight("stream_zero_s", "auto_offboard", "auto_arm", "request_interval_s", "passed_hover_s",
            "stop_mode", "max_fly_s", "hold_mode") + (
    Section("safety: any of these while in control -> HOLD (zero velocity + hold_mode), final"),
) + _flight("stale_pose_s", "max_pose_jump_m", "max_yaw_jump_rad", "frozen_pose_frames",
            "stale_velocity_s", "stale_fcu_state_s", "stale_battery_s", "geofence_gate",
            "geofence_world", "world_floor_z_m",
            "world_ceiling_z_m", "fence_brake_tau_s", "fence_latency_s", "min_battery_fraction",
            "min_battery_voltage_v", "frame_yaw_tol_rad", "frame_velocity_tol_mps",
            "start_max_speed_mps", "start_max_yaw_rate_rad_s") + (
    Section("gate poses in flight (~gate_poses, geometry_msgs/PoseArray, world ENU)"),
) + _flight("gate_max_jump_m", "gate_max_tilt_rad")
#: Node-only parameter defaults (the FlightParams ones: their fields).
DEFAULTS = param_decl.defaults(PARAMS)

YAML_HEADER = """\
The gate_policy node's private parameters, GENERATED from gate_policy/node_params.py PARAMS and
gate_policy/flight.py FlightParams by scripts/gen_params.py: edit those, not this file.
Loaded by gate_bringup/launch/flight.launch with <rosparam>, whose args override some of them.
Every value here is the node's own built-in default too, so the node is safe to start without
this file. Units: SI (m, s, rad, m/s, rad/s). World frame: ENU."""
YAML_FOOTER = """\
Before FLY the node also refuses: the drone outside the trained start region (actor.json
training_config start_region, else gate_sim.core.spec.START_REGION), another publisher of
/mavros/setpoint_velocity/cmd_vel, mavros setpoint_velocity/mav_frame other than LOCAL_NED
(absent: mavros's default LOCAL_NED; read at start-up and every second).
E-stop: publish std_msgs/Empty on ~estop (rostopic pub -1 /gate_policy/estop std_msgs/Empty)
or on the global /estop.
The FCU leaving OFFBOARD or disarming (pilot override) also holds, without a mode request."""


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
    def arg(name):  # a node-only parameter, its declared default when unset
        return get(name, DEFAULTS[name])

    out = {"controller": interface.choice("controller", arg("controller"), CONTROLLERS)}
    policy = interface.path("policy", arg("policy") or DEFAULT_POLICY) or DEFAULT_POLICY
    out["policy"] = os.path.abspath(os.path.expanduser(policy))
    gains = arg("pd_gains") or {}
    if not isinstance(gains, dict):
        raise ParamError("~pd_gains must be a mapping of PD gains, got %r" % (gains,))
    out["pd_gains"] = gains
    course_arg = arg("course") or ""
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
    body = interface.base_name("body", arg("body"))
    out["pose_topic"] = arg("pose_topic") or interface.pose_topic(body)
    out["velocity_topic"] = arg("velocity_topic") or interface.VELOCITY_TOPIC
    out["rate"] = interface.number("rate", arg("rate"), minimum=1.0,
                                   maximum=500.0)
    out["trigger"] = interface.choice("trigger", arg("trigger"), TRIGGERS)
    out["frame_id"] = arg("frame_id") or interface.MAVROS_FRAME
    # 0 = the trained value from actor.json
    out["action_repeat"] = interface.integer("action_repeat", arg("action_repeat"), minimum=0) \
        or None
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
    require_vehicle_fence(out)
    return out


def _named():
    from gate_sim.core.course_file import named_courses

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


def require_vehicle_fence(settings):
    """On the vehicle (``~sim`` false) the single gate needs ``~geofence_world`` (the room, less
    the braking room: docs/real_vehicle.md); a course's flight volume is its world geofence.

    :raises ParamError: the vehicle, no course and no ``~geofence_world``.
    """
    f = settings["flight"]
    if f["sim"] is False and settings.get("course") is None and not f.get("geofence_world"):
        raise ParamError("~geofence_world is not set: on the vehicle (~sim false) the node needs "
                         "the room's box, [[xmin, xmax], [ymin, ymax], [zmin, zmax]] m in the "
                         "world ENU frame (flight.launch geofence_world:=...; the gate box alone "
                         "is the simulator's bounds); a course's flight volume counts as one")
    return f.get("geofence_world")


def load_node_controller(settings):
    """The :class:`gate_policy.controllers.Controller` the settings name.

    :raises ParamError: bad ``~pd_gains`` (or a ``~policy`` that is no ``.tflite``).
    :raises gate_policy.tflite_policy.PolicyLoadError: missing, corrupt or mismatched policy files.
    """
    pd = settings["controller"] == "pd"
    builtin = settings["controller"] in ("pd", "racer")
    try:
        return load_controller(settings["controller"] if builtin else settings["policy"],
                               pd_gains=settings["pd_gains"],
                               action_repeat=settings["action_repeat"])
    except ControllerError as e:
        raise ParamError("~%s: %s" % ("pd_gains" if pd else "policy", e))


def start_region_from_metadata(metadata):
    """The trained start region (4 rows x, y, z, yaw: [min, max], gate frame) of an actor.json
    dict: ``training_config.start_region`` or ``training_config.sim.start_region``; else
    :data:`gate_sim.core.spec.START_REGION`.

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
    return tuple(tuple(r) for r in spec.START_REGION.tolist()), "gate_sim.core.spec.START_REGION"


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



if __name__ == "__main__":
    param_decl.main(PARAMS, YAML_HEADER, YAML_FOOTER)
