"""Private parameters of the gate_sim node, each declared once (:data:`PARAMS`: default, type,
unit, doc; ``config/gate_sim.yaml`` and the docs/flight.md table are generated from it by
``scripts/gen_params.py``, or ``python -m gate_sim.sim_params --yaml | --markdown``): the set both
modes share (:func:`read_params`), the realtime mode's own (:func:`read_realtime_params`) and
``~mode`` before the node starts (:func:`read_mode`).

ROS-free: the readers take ``get(name, default)`` (``gate_sim.ros.interface.private_getter()`` in a
node, a dict's ``get`` in tests) and raise :class:`gate_sim.interface.ParamError` naming ``~name``.
"""
from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass, field
from typing import Any, List, Optional

from ..core.frames import GatePose
from ..core.sim_config import SimConfig
from . import interface, param_decl
from .interface import ParamError
from .param_decl import Section, param

MODES = ("lockstep", "realtime")


@dataclass
class NodeParams:
    """Parameters of both modes (the fields declared with :func:`param` are ROS parameters, see
    :data:`PARAMS`); ``gate`` is from ``gate_x/y/z/yaw``; ``config`` the resulting
    :class:`SimConfig`; ``course_source`` the ``~course``'s :class:`gate_sim.course.CourseSource`
    (None for the single gate; docs/course.md "ROS")."""

    mode: str = param("lockstep", doc="lockstep (one Ts per command, publishes /clock) | "
                      "realtime (the OptiTrack + PX4 stand-in, gate_sim/realtime_node.py)")
    body: str = param("drone", doc="pose topic /vrpn_client_node/<body>/pose")
    gate: GatePose = field(default_factory=GatePose)
    stochastic: bool = param(False, doc="the paper's stochastic model (tau per episode, "
                             "velocity/position noise)")
    seed: int = param(0, doc="the node's generator (start-up episode, resets with seed < 0); "
                      "< 0: random")
    sim_config: str = param("", doc="optional gate_sim YAML (SimConfig keys); ~stochastic "
                            "overrides its key")
    publish_clock: bool = param(True, doc="lockstep: publish /clock (sim time) for "
                                "/use_sim_time")
    frame_id: str = param(interface.WORLD_FRAME, doc="header.frame_id of pose and velocity")
    config: SimConfig = field(default_factory=SimConfig)
    course: str = param("", doc="race course (docs/course.md \"ROS\"): a shipped name, a course "
                        "YAML file or random:N (drawn from seed); empty: the single gate "
                        "(gate_x/y/z/yaw)")
    drones: int = param(1, doc="lockstep: drones flown in lockstep, 1-%d; 1: one drone on the "
                        "topics above; N > 1: drone i's topics below /drone_<i> (e.g. "
                        "/drone_3/mavros/setpoint_velocity/cmd_vel), its ~drone_<i>/reset and "
                        "~drone_<i>/outcome, ~reset resets all; the clock advances once all N "
                        "commands of a period arrived" % interface.MAX_DRONES)
    drone_timeout: float = param(1.0, unit="s", doc="lockstep, drones > 1: wall time after a "
                                 "period's first command before the node reports the drones "
                                 "whose command is missing (rosout error and ~fault)")
    course_source: Any = None

    @property
    def pose_topic(self):
        return interface.pose_topic(self.body)


def read_params(get):
    """Read and validate the parameters both modes share; :raises ParamError: the first bad one."""
    d = NodeParams()
    mode = interface.choice("mode", get("mode", d.mode), MODES)
    body = interface.base_name("body", get("body", d.body))
    gate = interface.gate_pose(get)
    stochastic = interface.boolean("stochastic", get("stochastic", d.stochastic))
    seed = interface.integer("seed", get("seed", d.seed))
    sim_config = interface.path("sim_config", get("sim_config", d.sim_config), must_exist=True)
    config = SimConfig()
    if sim_config:
        try:
            config = SimConfig.from_yaml(sim_config)
        except Exception as e:  # yaml errors, unknown keys, validation
            raise ParamError("~sim_config %r is not a valid gate_sim config: %s" % (sim_config, e))
    config = SimConfig.from_dict({"stochastic": stochastic}, base=config)
    publish_clock = interface.boolean("publish_clock", get("publish_clock", d.publish_clock))
    frame_id = get("frame_id", d.frame_id)
    if not isinstance(frame_id, str) or not frame_id:
        raise ParamError("~frame_id must be a non-empty string, got %r" % (frame_id,))
    course, source = read_course(get)
    drones = get("drones", d.drones)  # an empty text is unset (a launch file's empty arg)
    drones = interface.integer("drones", d.drones if drones == "" else drones, minimum=1,
                               maximum=interface.MAX_DRONES)
    if drones > 1 and mode != "lockstep":
        raise ParamError("~drones is %d: more than one drone needs ~mode lockstep (the realtime "
                         "mode flies one)" % drones)
    drone_timeout = interface.number("drone_timeout", get("drone_timeout", d.drone_timeout),
                                     positive=True)
    return NodeParams(mode, body, gate, stochastic, seed, sim_config, publish_clock, frame_id,
                      config, course, drones=drones, drone_timeout=drone_timeout,
                      course_source=source)


def read_course(get):
    """``(~course string, CourseSource or None)``: empty (or unset) is the single gate; a bad
    course raises :class:`ParamError` naming ``~course`` and the course file's key or gate."""
    from ..core.course_file import CourseError
    from ..core.course_source import parse_course_arg

    value = get("course", NodeParams.course)
    if value is None:
        value = ""
    if not isinstance(value, str):
        raise ParamError("~course must be a course name, a course file or random:N (a string), "
                         "got %r" % (value,))
    value = value.strip()
    if not value:
        return "", None
    try:
        return value, parse_course_arg(os.path.expanduser(value))
    except CourseError as e:
        raise ParamError("~course %r: %s" % (value, e))


@dataclass
class RealtimeParams:
    """The realtime mode's own parameters (each field a ROS parameter, see :data:`PARAMS`);
    fault injection defaults to none (PX4's local frame against the mocap frame:
    :class:`gate_sim.ros.realtime_sim.LocalFrame`)."""

    start: Optional[List[float]] = param(
        None, type="list", unit="m, rad", yaml="example", example=[-5.0, 0.0, 0.5, 0.0],
        doc="world [x, y, z, yaw] (also a string \"x, y, z, yaw\"); unset: a seeded draw from "
        "the start region in front of the gate (gate_sim.launch start:=...)")
    pose_rate: float = param(100.0, unit="Hz", doc="/vrpn_client_node/<body>/pose (the VRPN "
                             "client's default)")
    state_rate: float = param(2.0, unit="Hz", doc="/mavros/state (also at once on every arming "
                              "/ mode change)")
    marker_rate: float = param(10.0, unit="Hz", doc="~markers (RViz)")
    floor_z: Optional[float] = param(
        None, type="float", unit="m", yaml="example", example=0.0,
        doc="world floor height; unset: the gate frame's ground (z = -1.5)")
    offboard_loss_timeout: float = param(
        1.0, unit="s", doc="without setpoints before the OFFBOARD failsafe (PX4 COM_OF_LOSS_T)")
    battery_start: float = param(1.0, doc="/mavros/battery: remaining fraction at start-up (0-1)")
    battery_drain_per_s: float = param(0.0, unit="1/s", doc="fraction lost per second while "
                                       "armed (0: never drains)")
    px4_frame_yaw: float = param(
        0.0, unit="rad", doc="in [-pi, pi]: PX4's local frame (/mavros/local_position/*) "
        "rotated against the mocap frame; the velocity setpoints are flown in that frame, as "
        "PX4 would")
    px4_frame_offset: List[float] = param(
        default_factory=lambda: [0.0, 0.0, 0.0], unit="m",
        doc="[x, y, z]: PX4's local frame shifted against the mocap frame")
    gate_offsets: bool = param(
        False, doc="course only: move each real gate off the course file, drawn from ~seed "
        "(gate_sim.core.survey.GateOffsets); false: the ~sim_config's gate_offsets")
    gate_offset_m: List[float] = param(
        default_factory=lambda: [0.15, 0.15, 0.15], unit="m",
        doc="[x, y, z] bounds of each real gate's offset, U(-b, b)")
    gate_offset_yaw_rad: float = param(
        0.2, unit="rad", doc="the same for the yaw error, in [0, pi]")
    gate_reveal_m: float = param(
        1.5, unit="m", doc="~gate_poses carries a gate's real pose once the drone is within this "
        "of it (a camera's), else its last seen (at first its surveyed) pose")
    gate_poses_rate_hz: float = param(
        10.0, unit="Hz", doc="~gate_poses (geometry_msgs/PoseArray, world; only with the gates "
        "off their survey, and only while a gate is revealed)")
    gate_poses_noise_m: float = param(
        0.02, unit="m", doc="Gaussian noise (sigma) on each revealed position")
    gate_poses_delay_s: float = param(
        0.1, unit="s", doc="a ~gate_poses message carries the poses seen this long before")


def _declared(cls):
    return tuple(param_decl.from_field(cls, n) for n in param_decl.field_params(cls))


#: Every private parameter of the node, in the order of config/gate_sim.yaml.
PARAMS = _declared(NodeParams)[:2] + interface.gate_pose_params() + _declared(NodeParams)[2:] + (
    Section("realtime mode only (the OptiTrack + PX4 stand-in, gate_sim/realtime_node.py)"),
) + _declared(RealtimeParams)[:6] + (
    Section("realtime fault injection (defaults: none; docs/flight.md \"Fault injection\")"),
) + _declared(RealtimeParams)[6:10] + (
    Section("gates off their survey (a course; defaults: off; docs/course.md)"),
) + _declared(RealtimeParams)[10:]
YAML_HEADER = """\
The gate_sim node's private parameters, GENERATED from gate_sim/sim_params.py PARAMS by
scripts/gen_params.py: edit that, not this file. Loaded by gate_bringup/launch/gate_sim.launch
with <rosparam>; the launch file's args override the ones it sets. Units: SI; world frame ENU."""


def read_realtime_params(get):
    """Read the realtime parameters; ``~start`` may also be a string: YAML (``"[x, y, z, yaw]"``,
    the text gate_sim.launch passes; ``""``: unset) or ``"x, y, z, yaw"``.

    :raises ValueError: (or :class:`ParamError`) naming the bad parameter.
    """
    d = RealtimeParams()
    start = get("start", [])
    if isinstance(start, str) and start.strip():
        import yaml  # local: only for a start given as text

        start = yaml.safe_load(start)
    if isinstance(start, str):
        start = [float(v) for v in start.replace(",", " ").split()] if start.strip() else []
    floor_z = get("floor_z", None)
    floor_z = None if floor_z in ("", None) else interface.number("floor_z", floor_z)
    rates = [interface.number(name, get(name, getattr(d, name)), positive=True)
             for name in ("pose_rate", "state_rate", "marker_rate", "offboard_loss_timeout")]
    faults = _fault_params(get, d)
    return RealtimeParams(start or None, rates[0], rates[1], rates[2], floor_z, rates[3], *faults,
                          *_survey_params(get, d))


def _is_number(text):
    try:
        float(text)
    except ValueError:
        return False
    return True


def _survey_params(get, d):
    """``(gate_offsets, gate_offset_m, gate_offset_yaw_rad, gate_reveal_m, gate_poses_rate_hz,
    gate_poses_noise_m, gate_poses_delay_s)``, validated (GateOffsets names a bad bound)."""
    from ..core.survey import GateOffsets

    on = get("gate_offsets", d.gate_offsets)
    on = d.gate_offsets if isinstance(on, str) and not on.strip() else interface.boolean(
        "gate_offsets", on)  # flight.launch's empty arg: unset
    offset = get("gate_offset_m", d.gate_offset_m)
    if isinstance(offset, str) and not offset.strip():  # flight.launch's empty arg: unset
        offset = d.gate_offset_m
    if isinstance(offset, str):
        offset = offset.replace(",", " ").replace("[", " ").replace("]", " ").split()
    try:
        offset = [float(v) for v in (offset if isinstance(offset, (list, tuple)) else [offset])]
    except (TypeError, ValueError):
        offset = None
    if offset is None or len(offset) not in (1, 3):
        raise ParamError("~gate_offset_m must be 3 numbers [x, y, z] (m) or one, got %r"
                         % (get("gate_offset_m", None),))
    yaw = get("gate_offset_yaw_rad", d.gate_offset_yaw_rad)
    if isinstance(yaw, str):  # flight.launch's arg: empty is unset
        yaw = float(yaw) if _is_number(yaw) else (d.gate_offset_yaw_rad if not yaw.strip()
                                                    else yaw)
    yaw = interface.number("gate_offset_yaw_rad", yaw, minimum=0.0, maximum=math.pi)
    reveal = interface.number("gate_reveal_m", get("gate_reveal_m", d.gate_reveal_m),
                              minimum=0.0)
    try:
        GateOffsets(offset if len(offset) == 3 else offset * 3, yaw, reveal)
    except ValueError as e:
        raise ParamError("~gate_offset_m: %s" % e)
    rate = interface.number("gate_poses_rate_hz", get("gate_poses_rate_hz", d.gate_poses_rate_hz),
                            positive=True)
    noise = interface.number("gate_poses_noise_m", get("gate_poses_noise_m", d.gate_poses_noise_m),
                             minimum=0.0)
    delay = interface.number("gate_poses_delay_s", get("gate_poses_delay_s", d.gate_poses_delay_s),
                             minimum=0.0)
    return on, (offset if len(offset) == 3 else offset * 3), yaw, reveal, rate, noise, delay


def _fault_params(get, d):
    """``(battery_start, battery_drain_per_s, px4_frame_yaw, px4_frame_offset)``, validated."""
    battery_start = interface.number("battery_start", get("battery_start", d.battery_start),
                                     minimum=0.0, maximum=1.0)
    drain = interface.number("battery_drain_per_s",
                             get("battery_drain_per_s", d.battery_drain_per_s), minimum=0.0)
    yaw = interface.number("px4_frame_yaw", get("px4_frame_yaw", d.px4_frame_yaw),
                           minimum=-math.pi, maximum=math.pi)
    offset = get("px4_frame_offset", d.px4_frame_offset)
    if isinstance(offset, str):
        offset = offset.replace(",", " ").split()
    try:
        offset = [float(v) for v in offset]
    except (TypeError, ValueError):
        offset = None
    if offset is None or len(offset) != 3 or not all(math.isfinite(v) for v in offset):
        raise ParamError("~px4_frame_offset must be 3 finite numbers [x, y, z] (m), got %r"
                         % (get("px4_frame_offset", None),))
    return battery_start, drain, yaw, offset


def read_mode(argv=None, node_name=interface.SIM_NODE_NAME):
    """``~mode`` before ``rospy.init_node``: a ``_mode:=...`` argument, else the parameter server
    (the node's name resolved from ``__name:=``, ``__ns:=``, ``ROS_NAMESPACE``); default lockstep.

    :raises ParamError: not one of :data:`MODES`.
    :raises RuntimeError: the master cannot be reached.
    """
    import rosgraph
    import rosgraph.names

    argv = sys.argv if argv is None else argv
    for arg in argv[1:]:
        if arg.startswith("_mode:="):
            return interface.choice("mode", arg.split(":=", 1)[1], MODES)
    mappings = rosgraph.names.load_mappings(argv)
    name = mappings.get("__name", node_name)
    full = rosgraph.names.ns_join(rosgraph.names.get_ros_namespace(argv=argv), name)
    master = rosgraph.Master(full)
    try:
        key = rosgraph.names.ns_join(full, "mode")
        mode = master.getParam(key) if master.hasParam(key) else "lockstep"
    except Exception as e:  # socket errors, master errors
        raise RuntimeError("cannot read %s/mode from the ROS master at %s: %s"
                           % (full, rosgraph.get_master_uri(), e))
    return interface.choice("mode", mode, MODES)


if __name__ == "__main__":
    param_decl.main(PARAMS, YAML_HEADER)
