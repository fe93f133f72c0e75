"""Flight safety (issue 10) without ROS: edge-triggered takeover, pilot-first auto_offboard, the
FCU request slots, pre-flight checks (start region, battery, frames, mav_frame, cmd_vel
publishers), pose quality, mission limits, and the node's pure helpers.

The loop is a vehicle stand-in: a PX4Model and a first-order drone, fed to FlightCore like the
policy node feeds it (``tests/test_flight_core.py`` has the closed-loop flights).
"""
import math

import numpy as np
import pytest
from flight_helpers import Heartbeat, PointMass, world_start

from gate_policy import node_params, policy_node
from gate_policy.fcu_requests import LatestRequests
from gate_policy.flight import (
    FLY,
    HOLD,
    LANDED_STATE_IN_AIR,
    STOP,
    WAIT_OFFBOARD,
    WAIT_POSE,
    FlightCore,
    FlightParams,
    quaternion_fault,
    sample_time,
)
from gate_policy.pd import PDController
from gate_policy.tflite_policy import PolicyLoadError
from gate_sim.core import spec
from gate_sim.core.frames import GatePose
from gate_sim.ros import interface
from gate_sim.ros.interface import ParamError
from gate_sim.ros.px4_model import AUTO_LOITER, OFFBOARD, POSCTL

DT = spec.TS_S
LANDED_STATE_ON_GROUND = 1
#: A vehicle gate 1.5 m above the floor (the default world floor is 0.3 m).
GATE = GatePose(0.0, 0.0, 1.5, 0.0)
#: The vehicle tests' room (the world geofence the vehicle needs), m.
ROOM = ((-12.0, 4.0), (-4.0, 4.0), (0.0, 3.5))


class Vehicle(PointMass):
    """FlightCore fed like the node feeds it: mocap + mavros pose, velocity, state, extended
    state, battery, mav_frame, cmd_vel publishers."""

    def __init__(self, start_gate=(-4.0, 0.2, 0.0, 0.1), gate=GATE, controller=None,
                 battery=(15.8, 0.9), heartbeat=None, pose_jitter_s=0.0, **params):
        params.setdefault("sim", False)
        if not params["sim"]:
            params.setdefault("geofence_world", ROOM)
        self.gate = gate
        self.core = FlightCore(controller or PDController(), gate, FlightParams(**params))
        PointMass.__init__(self, *world_start(start_gate, gate))
        self.battery = battery
        self.local_yaw_offset = 0.0
        self.velocity_offset = np.zeros(3)
        self.mav_frame = None
        self.publishers = []
        self.landed = None  # None: IN_AIR when armed, like the realtime sim
        self.apply_requests = True
        self.pose_fn = None  # (t, pos, yaw) -> (pos, yaw, quaternion) override
        self.all_requests = []
        self.pose_on = True  # False: no mocap pose reaches the node
        self.mavros_dead = False  # True: nothing from mavros (state, battery, velocity, pose)
        self.fcu_fn = None  # (connected, armed, mode) -> what mavros publishes, override
        self.heartbeat = heartbeat  # None: /mavros/state on every step; else a Heartbeat
        self.pose_jitter_s = pose_jitter_s  # pose stamps up to this much before the step
        self._rng = np.random.default_rng(7)

    def step(self):
        t, core = self.t, self.core
        pos, yaw, quat = self.pos, self.yaw, None
        if self.pose_fn is not None:
            pos, yaw, quat = self.pose_fn(t, pos, yaw)
        stamp = t - float(self._rng.uniform(0.0, self.pose_jitter_s)) if self.pose_jitter_s else t
        if self.pose_on:
            core.on_pose(stamp, pos, yaw, quaternion=quat)
        if self.mavros_dead:
            return self._step_core(t)
        core.on_local_pose(t, self.pos, self.yaw + self.local_yaw_offset)
        core.on_velocity(t, self.vel + self.velocity_offset, self.rate)
        if self.heartbeat is None or self.heartbeat.due(t):
            fcu = (self.px4.connected, self.px4.armed, self.px4.mode)
            core.on_fcu_state(t, *(fcu if self.fcu_fn is None else self.fcu_fn(*fcu)))
        landed = self.landed
        if landed is None:
            landed = LANDED_STATE_IN_AIR if self.px4.armed else LANDED_STATE_ON_GROUND
        core.on_extended_state(t, landed)
        if self.battery is not None:
            core.on_battery(t, *self.battery)
        return self._step_core(t)

    def _step_core(self, t):
        core = self.core
        core.on_mav_frame(t, self.mav_frame)
        core.on_cmd_publishers(t, self.publishers)
        out = core.step(t)
        self.all_requests.extend(out.requests)
        self.fly(out, t, self.apply_requests)
        return out

    def steps(self, n):
        out = None
        for _ in range(n):
            out = self.step()
        return out

    def run_until(self, state, timeout_s=10.0):
        end = self.t + timeout_s
        while self.t < end:
            out = self.step()
            if out.state == state:
                return out
        raise AssertionError("state %s not reached; now %s (%s)"
                             % (state, self.core.state, self.core.status))

    def pilot(self, mode=None, arm=None):
        if arm is not None:
            assert self.px4.arm(arm, self.t)
        if mode is not None:
            assert self.px4.set_mode(mode, self.t)


def to_wait_offboard(v):
    return v.run_until(WAIT_OFFBOARD, timeout_s=3.0)


def pilot_takes_over(v):
    """The pilot arms, then switches to OFFBOARD: returns the state a few steps later."""
    v.pilot(arm=True)
    v.step()
    v.pilot(mode=OFFBOARD)
    return v.steps(2).state


# -- bug 1: edge-triggered takeover ------------------------------------------------------------


def test_already_armed_offboard_on_arrival_streams_zeros_until_a_fresh_edge():
    v = Vehicle()
    v.steps(10)  # STREAM_ZERO: the FCU gets setpoints
    v.steps(60)
    v.pilot(arm=True)
    v.pilot(mode=OFFBOARD)  # switched while the node is still streaming zeros
    for _ in range(150):
        out = v.step()
        assert out.state != FLY and np.all(out.command == 0)
    assert v.core.state == WAIT_OFFBOARD
    assert "before the node was ready" in out.status and out.status.startswith(WAIT_OFFBOARD)
    v.pilot(mode=POSCTL)  # the pilot leaves OFFBOARD ...
    v.steps(5)
    assert v.core.state == WAIT_OFFBOARD
    v.pilot(mode=OFFBOARD)  # ... and re-enters: the edge hands over
    assert v.steps(2).state == FLY
    assert "switched to OFFBOARD" in v.core.reason


def test_status_says_why_and_state_keeps_the_name():
    v = Vehicle()
    out = to_wait_offboard(v)
    assert out.state == WAIT_OFFBOARD
    out = v.step()
    assert out.status.startswith("WAIT_OFFBOARD: ") and "waiting for the pilot" in out.status
    assert pilot_takes_over(v) == FLY
    assert v.core.status.startswith("FLY: ")


def test_auto_offboard_edge_is_the_mode_change_after_the_request():
    v = Vehicle(auto_offboard=True, auto_arm=True)
    out = v.run_until(FLY, timeout_s=5.0)
    assert out.state == FLY
    assert ("arm", True) in v.all_requests and ("mode", OFFBOARD) in v.all_requests
    # arming came first, OFFBOARD only once armed
    assert v.all_requests.index(("arm", True)) < v.all_requests.index(("mode", OFFBOARD))


# -- bug 3: pilot-first auto_offboard ------------------------------------------------------------


def test_auto_offboard_not_requested_while_disarmed():
    v = Vehicle(auto_offboard=True)
    to_wait_offboard(v)
    for _ in range(150):
        assert ("mode", OFFBOARD) not in v.step().requests
    assert "waits for arming" in v.core.status
    # a pilot who arms in the mode the node requested earlier does not start a flight: there was
    # no request; the mode stays as the pilot left it
    assert v.px4.mode != OFFBOARD


def test_auto_offboard_on_the_vehicle_waits_for_in_air():
    v = Vehicle(auto_offboard=True)
    v.landed = LANDED_STATE_ON_GROUND
    to_wait_offboard(v)
    v.pilot(arm=True)
    for _ in range(100):
        assert ("mode", OFFBOARD) not in v.step().requests
    assert "IN_AIR" in v.core.status
    v.landed = LANDED_STATE_IN_AIR
    assert v.run_until(FLY, timeout_s=3.0).state == FLY


def test_auto_offboard_in_sim_needs_only_arming():
    v = Vehicle(auto_offboard=True, sim=True)
    v.landed = LANDED_STATE_ON_GROUND
    to_wait_offboard(v)
    v.pilot(arm=True)
    assert v.run_until(FLY, timeout_s=3.0).state == FLY


def test_auto_offboard_never_again_after_the_pilot_left_offboard():
    v = Vehicle(auto_offboard=True)
    v.steps(60)  # the pilot switches early (the node streams zeros)
    v.pilot(arm=True, mode=OFFBOARD)
    v.steps(30)
    assert v.core.state == WAIT_OFFBOARD
    v.pilot(mode=POSCTL)  # and takes the vehicle back
    for _ in range(200):
        assert ("mode", OFFBOARD) not in v.step().requests
    assert v.core.state == WAIT_OFFBOARD and "auto_offboard off" in v.core.status
    assert v.px4.mode == POSCTL


# -- bug 4: the request slots ----------------------------------------------------------------------


def test_request_slots_keep_only_the_newest_per_kind():
    r = LatestRequests()
    r.put("mode", OFFBOARD)
    r.put("arm", True)
    r.put("set_mode", AUTO_LOITER)  # the step test's name for the same slot
    assert len(r) == 2
    assert r.take(0)[:2] == ("arm", True)  # oldest first; the newest mode replaced OFFBOARD
    assert r.take(0)[:2] == ("mode", AUTO_LOITER)
    assert r.take(0.01) is None


def test_a_state_change_drops_waiting_requests():
    r = LatestRequests()
    r.put("mode", OFFBOARD)
    assert r.invalidate() == [("mode", OFFBOARD)]
    assert r.take(0.01) is None
    r.put("mode", OFFBOARD)
    kind, value, gen = r.take(0)
    assert r.current(gen)
    r.invalidate()  # e.g. the pilot switched while the worker waited for the service
    assert not r.current(gen)


# -- gap 5: gate yaw, start region, floor / ceiling -----------------------------------------------


#: The gate parameters a vehicle node needs (no defaults with ~sim false).
VEHICLE_GATE = {"gate_x": 0.0, "gate_y": 0.0, "gate_z": 1.5, "gate_yaw": 0.0}
#: The vehicle's params: the gate pose and the room (issue 19: the vehicle needs a world fence).
VEHICLE = dict(VEHICLE_GATE, geofence_world=[list(r) for r in ROOM])


def test_vehicle_gate_pose_has_no_default():
    for missing in node_params.GATE_PARAMS:
        get = {k: v for k, v in VEHICLE_GATE.items() if k != missing}
        with pytest.raises(ParamError, match="~%s not set" % missing):
            node_params.read_params(dict(get, sim=False).get)
        with pytest.raises(ParamError, match=missing):  # an empty launch arg is missing too
            node_params.read_params(dict(get, sim="false", **{missing: ""}).get)
    s = node_params.read_params(dict(VEHICLE, sim=False).get)
    assert s["gate"].z == 1.5 and s["flight"]["sim"] is False
    assert node_params.read_params({"sim": True}.get)["gate"].z == 0.0  # sim: the origin


def test_gate_yaw_outside_pi_is_an_error():
    with pytest.raises(ParamError, match="gate_yaw"):
        node_params.read_params({"gate_yaw": 90.0}.get)
    assert node_params.read_params({"gate_yaw": -math.pi}.get)["gate"].yaw == -math.pi


def test_outside_the_start_region_refuses_fly():
    v = Vehicle(start_gate=(-2.0, 0.2, 0.0, 0.1))  # x -2.0: the trained region ends at -3.0
    to_wait_offboard(v)
    assert pilot_takes_over(v) == WAIT_OFFBOARD
    assert "start region" in v.core.status and "x -2.000" in v.core.status
    v = Vehicle(start_gate=(-4.0, 0.2, 0.0, 1.2))  # yaw beyond pi/4
    to_wait_offboard(v)
    assert pilot_takes_over(v) == WAIT_OFFBOARD and "yaw 1.200" in v.core.status
    # a start region from actor.json widens it
    v = Vehicle(start_gate=(-2.0, 0.2, 0.0, 0.1),
                start_region=[[-9.5, -1.0], [-2.5, 2.5], [-1.0, 2.0], [-1.0, 1.0]])
    to_wait_offboard(v)
    assert pilot_takes_over(v) == FLY


def test_start_region_from_actor_json():
    region, source = node_params.start_region_from_metadata({})
    assert np.allclose(region, spec.START_REGION) and "spec" in source
    r = [[-8, -4], [-1, 1], [0, 1], [-0.5, 0.5]]
    region, source = node_params.start_region_from_metadata(
        {"training_config": {"sim": {"start_region": r}}})
    assert np.allclose(region, r) and source == "actor.json training_config.sim"
    with pytest.raises(ValueError, match="start_region"):
        node_params.start_region_from_metadata({"training_config": {"start_region": [[0, 1]]}})
    ctrl = node_params.load_node_controller(node_params.read_params({"controller": "pd"}.get))
    assert np.allclose(node_params.controller_start_region(ctrl)[0], spec.START_REGION)

    class Bad(object):
        kind, policy = "tflite", type("P", (), {"metadata": {"training_config": {
            "start_region": "x"}}})()

    with pytest.raises(PolicyLoadError, match="start_region"):
        node_params.controller_start_region(Bad())


def test_world_floor_with_braking_margin_holds_on_the_vehicle():
    # the gate 0.9 m above the floor: flying down towards z 0.6 m ... the fence is 0.3 m
    core = FlightCore(PDController(), GATE, FlightParams())
    obs = np.zeros(8)
    assert core.geofence_fault(obs, np.array([0.0, 0.0, 0.5]), np.zeros(3)) is None
    text = core.geofence_fault(obs, np.array([0.0, 0.0, 0.5]), np.array([0.0, 0.0, -0.5]))
    assert text is not None and "floor" in text  # 0.5 - 0.5 * (0.4 + 0.1) < 0.3
    assert "ceiling" in core.geofence_fault(obs, np.array([0.0, 0.0, 2.6]), np.zeros(3))
    sim = FlightCore(PDController(), GATE, FlightParams(sim=True))
    assert sim.geofence_fault(obs, np.array([0.0, 0.0, 0.1]), np.zeros(3)) is None
    v = Vehicle(gate=GatePose(0.0, 0.0, 0.0, 0.0), start_gate=(-4.0, 0.0, 0.1, 0.0))
    to_wait_offboard(v)
    for _ in range(20):  # outside the fence: no takeover (the FCU in OFFBOARD: HOLD)
        assert v.step().state != FLY
    assert pilot_takes_over(v) == HOLD and "floor" in v.core.reason


# -- gap 6: pose quality ---------------------------------------------------------------------------


def test_zero_quaternion_is_rejected():
    assert quaternion_fault(0, 0, 0, 1) is None
    assert "normalisable" in quaternion_fault(0, 0, 0, 0)
    assert "NaN" in quaternion_fault(0, float("nan"), 0, 1)
    v = Vehicle()
    to_wait_offboard(v)
    assert pilot_takes_over(v) == FLY
    v.pose_fn = lambda t, p, y: (p, y, (0.0, 0.0, 0.0, 0.0))
    out = v.step()
    assert out.state == HOLD and "quaternion" in v.core.reason


def test_yaw_jump_holds():
    v = Vehicle()
    to_wait_offboard(v)
    pilot_takes_over(v)
    v.pose_fn = lambda t, p, y: (p, y + 1.0, None)
    assert v.step().state == HOLD and "yaw jumped" in v.core.reason


def test_position_jump_limit_scales_with_the_time_between_poses():
    core = FlightCore(PDController(), GATE,
                      FlightParams(max_pose_jump_m=0.5, velocity_source="pose_diff"))
    core.on_pose(0.0, [-5.0, 0, 1.5], 0.0)
    core.on_pose(1.0, [-3.0, 0, 1.5], 0.0)  # 2 m in 1 s: limit max(0.5, 1.5 * 3 * 1) = 4.5 m
    assert core.step(1.0).fault is None
    core.on_pose(1.02, [-3.7, 0, 1.5], 0.0)  # 0.7 m in 20 ms: limit 0.5 m
    assert "jumped" in core.step(1.02).fault


def test_frozen_pose_while_commanded_to_move_holds():
    v = Vehicle(frozen_pose_frames=10)
    to_wait_offboard(v)
    v.pose_fn = lambda t, p, y: (np.array([0.0, 0.0, 1.5]) + [-4.0, 0.2, 0.0], 0.1, None)
    v.steps(50)  # identical poses while hovering (zero command): no fault
    assert v.core.state == WAIT_OFFBOARD
    v.pose_fn = None
    assert pilot_takes_over(v) == FLY
    frozen = (v.pos.copy(), v.yaw)
    v.pose_fn = lambda t, p, y: (frozen[0], frozen[1], None)
    out = v.run_until(HOLD, timeout_s=1.0)
    assert "frozen" in v.core.reason and np.all(out.command == 0)


def test_sample_time_from_header_stamps():
    assert sample_time(100.0, 50.0, 49.99) == (pytest.approx(99.99), "stamp")
    assert sample_time(100.0, 50.0, 0.0) == (100.0, "arrival")
    assert sample_time(100.0, 50.0, 51.0) == (100.0, "arrival")  # in the future


# -- gap 7: mission limits ---------------------------------------------------------------------


def test_max_fly_time_holds():
    v = Vehicle(controller=lambda obs: np.array([0.01, 0.0, 0.0, 0.0]), max_fly_s=1.0)
    to_wait_offboard(v)
    assert pilot_takes_over(v) == FLY
    out = v.run_until(HOLD, timeout_s=2.0)
    assert "not passed within 1.0 s" in v.core.reason and np.all(out.command == 0)
    assert FlightParams().max_fly_s == pytest.approx(40.0)


def test_stop_retries_the_stop_mode_when_refused_and_logs():
    v = Vehicle(auto_offboard=True, auto_arm=True, passed_hover_s=1.0,
                start_gate=(-3.2, 0.0, 0.0, 0.0))
    v.run_until("PASSED", timeout_s=20.0)
    v.apply_requests = False  # the FCU refuses every mode change
    asked, events = 0, []
    for _ in range(int(3.5 / DT)):
        out = v.step()
        asked += out.requests.count(("mode", AUTO_LOITER))
        events += out.events
    assert asked >= 3 and v.core.state == STOP
    assert any("requested again" in e for e in events)


# -- gap 8: battery ----------------------------------------------------------------------------


def test_low_battery_refuses_fly_and_holds_when_flying():
    v = Vehicle(battery=(15.0, 0.1))
    to_wait_offboard(v)
    assert pilot_takes_over(v) == WAIT_OFFBOARD and "battery low: 10 %" in v.core.status
    v = Vehicle(battery=(13.0, float("nan")), min_battery_voltage_v=14.0)
    to_wait_offboard(v)
    assert pilot_takes_over(v) == WAIT_OFFBOARD and "13.00 V" in v.core.status
    v = Vehicle()
    to_wait_offboard(v)
    assert pilot_takes_over(v) == FLY
    v.battery = (14.0, 0.2)
    assert v.step().state == HOLD and "battery low" in v.core.reason


def test_no_battery_refuses_on_the_vehicle_and_warns_in_sim():
    v = Vehicle(battery=None)
    to_wait_offboard(v)
    assert pilot_takes_over(v) == WAIT_OFFBOARD and "no battery" in v.core.status
    v = Vehicle(battery=None, sim=True)
    out = to_wait_offboard(v)
    assert any("warning (sim): no battery" in e for e in out.events)
    assert pilot_takes_over(v) == FLY


# -- gap 9: frames agree -------------------------------------------------------------------------


def test_frames_disagree_refuses_fly():
    v = Vehicle()
    v.local_yaw_offset = math.radians(8.0)
    to_wait_offboard(v)
    assert pilot_takes_over(v) == WAIT_OFFBOARD
    assert "mocap yaw and mavros local yaw differ by 8.0 deg" in v.core.status
    v = Vehicle()
    v.velocity_offset = np.array([0.4, 0.0, 0.0])
    to_wait_offboard(v)
    assert pilot_takes_over(v) == WAIT_OFFBOARD and "velocity" in v.core.status
    v = Vehicle()
    v.local_yaw_offset = math.radians(3.0)
    to_wait_offboard(v)
    assert pilot_takes_over(v) == FLY


# -- gap 10: one controller on cmd_vel -------------------------------------------------------------


def test_other_cmd_vel_publisher_refuses_requests_and_takeover():
    pubs = [["/rosout", ["/a"]], [interface.CMD_TOPIC, ["/gate_policy", "/teleop"]]]
    assert policy_node.other_publishers(pubs, interface.CMD_TOPIC, "/gate_policy") == ["/teleop"]
    assert policy_node.other_publishers(pubs[:1], interface.CMD_TOPIC, "/gate_policy") == []
    v = Vehicle(auto_offboard=True, auto_arm=True)
    v.publishers = ["/teleop"]
    to_wait_offboard(v)
    for _ in range(100):
        assert v.step().requests == []
    assert "/teleop" in v.core.status
    assert pilot_takes_over(v) == WAIT_OFFBOARD


def test_estop_topics():
    assert node_params.ESTOP_TOPIC == "/estop"


# -- gap 11: zero setpoints on shutdown ------------------------------------------------------------


@pytest.mark.parametrize("flying", [False, True])
def test_shutdown_sends_zero_setpoints_and_logs(flying):
    from geometry_msgs.msg import TwistStamped

    class FakeRospy(object):
        class Time(object):
            @staticmethod
            def now():
                return None

        def __init__(self):
            self.logs = []

        def loginfo(self, fmt, *args):
            self.logs.append(fmt % args)

        logwarn = loginfo

    class FakePub(object):
        def __init__(self):
            self.sent = []

        def publish(self, msg):
            self.sent.append([msg.twist.linear.x, msg.twist.linear.y, msg.twist.linear.z,
                              msg.twist.angular.z])

    class FakeRequests(object):
        def __init__(self):
            self.sent = []

        def stop(self):
            pass

        def send_now(self, kind, value, timeout=1.0):
            self.sent.append((kind, value))

    settings = node_params.read_params({"controller": "pd"}.get)
    settings["flight"]["sim"] = True
    ctrl = node_params.load_node_controller(settings)
    node = policy_node.PolicyNode(settings, ctrl, 1)
    node._rospy, node._cmd_pub, node._cmd_msg = FakeRospy(), FakePub(), TwistStamped()
    node._cmd_msg.twist.linear.x = 1.0
    node._requests = FakeRequests()
    if flying:  # the core flies, the FCU is armed in OFFBOARD
        node.core.on_fcu_state(0.0, True, True, OFFBOARD)
        node.core.state = FLY
    node._on_shutdown()
    assert node._cmd_pub.sent == [[0.0] * 4] * policy_node.SHUTDOWN_ZEROS
    assert any("zero setpoint" in text for text in node._rospy.logs)
    # defect 8: Ctrl-C in FLY asks for hold_mode (not PX4's offboard-loss action); else nothing
    assert node._requests.sent == ([("mode", "AUTO.LOITER")] if flying else [])


# -- gap 12: mav_frame ---------------------------------------------------------------------------


def test_mav_frame_other_than_local_ned_refuses_fly():
    v = Vehicle()
    v.mav_frame = "BODY_NED"
    to_wait_offboard(v)
    assert pilot_takes_over(v) == WAIT_OFFBOARD and "BODY_NED" in v.core.status
    v.mav_frame = "LOCAL_NED"  # changed back: a fresh edge flies
    v.pilot(mode=POSCTL)
    v.step()
    v.pilot(mode=OFFBOARD)
    assert v.steps(2).state == FLY
    assert node_params.MAV_FRAME_PARAM == "/mavros/setpoint_velocity/mav_frame"


def test_mav_frame_never_read_refuses_fly():
    core = FlightCore(PDController(), GATE, FlightParams(sim=True))
    refuse, _ = core.preflight_checks(0.0, np.array([-4.0, 0, 0, 0, 0, 0, 0, 0]))
    assert any("mav_frame not read" in r for r in refuse)
    assert any("publishers not checked" in r for r in refuse)


def test_sim_must_be_set_explicitly():
    """~sim unset is refused (exit 2 in the node: policy_node.main calls require_sim)."""
    assert node_params.read_params({}.get)["flight"]["sim"] is None
    with pytest.raises(ParamError, match="~sim is not set"):
        node_params.require_sim(node_params.read_params({}.get))
    assert node_params.require_sim(node_params.read_params({"sim": "false", **VEHICLE}.get)) \
        is False
    assert not hasattr(policy_node, "detect_sim")  # no guessing from the master
    assert node_params.read_params({"sim": True}.get)["flight"]["sim"] is True
    with pytest.raises(ParamError, match="sim"):
        node_params.read_params({"sim": "maybe"}.get)


def test_pre_flight_pose_fault_still_restarts_the_stream():
    v = Vehicle()
    to_wait_offboard(v)
    v.pose_fn = lambda t, p, y: (p, y, (0.0, 0.0, 0.0, 0.0))
    assert v.step().state == WAIT_POSE


def test_a_blocker_whose_numbers_change_is_not_logged_every_step():
    v = Vehicle(start_gate=(-2.0, 0.2, 0.0, 0.1))
    rng = np.random.default_rng(0)
    v.pose_fn = lambda t, p, y: (p + rng.normal(0.0, 1e-3, 3), y, None)
    outs = [to_wait_offboard(v)] + [v.step() for _ in range(99)]
    logged = [e for out in outs for e in out.events if "not ready" in e]
    assert len(logged) == 1  # 2 s of changing numbers: logged once
    assert len({out.status for out in outs}) > 1  # while the status follows them
    assert "start region" in v.core.status


# -- issue 19: FCU state at PX4's heartbeat (~1 Hz, jitter), pose stamps with jitter ------------


def heartbeat_flight(seed=1):
    """A vehicle whose /mavros/state comes at ~1 Hz, flown by the pilot's switch: in FLY."""
    v = Vehicle(heartbeat=Heartbeat(seed=seed), pose_jitter_s=0.005)
    to_wait_offboard(v)
    v.pilot(arm=True)
    v.steps(int(1.5 / DT))
    v.pilot(mode=OFFBOARD)
    v.run_until(FLY, timeout_s=3.0)
    return v


def estop_right_after_a_heartbeat(v, gap_s):
    """Fly on until a /mavros/state arrived and the next comes more than ``gap_s`` later; then
    the e-stop: the HOLD starts on that (soon stale) OFFBOARD state. Returns the HOLD step."""
    for _ in range(int(10.0 / DT)):
        v.step()
        hb = v.heartbeat
        if hb.last == v.t - DT and hb.next - hb.last > gap_s and v.core.state == FLY:
            break
    else:
        raise AssertionError("no heartbeat gap over %.2f s" % gap_s)
    assert v.px4.mode == OFFBOARD
    v.core.on_estop(v.t)
    return v.step()


def test_hold_does_not_override_the_pilot_on_a_stale_offboard_state():
    """Defect 4: one mode request when HOLD starts; the pilot who then switches to POSCTL keeps
    the vehicle: no request again on the heartbeat-old OFFBOARD state, none after the state that
    shows POSCTL."""
    v = heartbeat_flight()
    out = estop_right_after_a_heartbeat(v, v.core.params.request_interval_s + 0.1)
    assert out.state == HOLD and out.requests == [("mode", AUTO_LOITER)]
    assert v.px4.mode == AUTO_LOITER
    v.steps(10)
    v.pilot(mode=POSCTL)  # before the next heartbeat: the node still has OFFBOARD as the last
    modes = []
    for _ in range(int(4.0 / DT)):
        v.step()
        modes.append(v.px4.mode)
    assert set(modes) == {POSCTL}, "the node took the vehicle from the pilot: %s" % sorted(
        set(modes))
    assert v.all_requests.count(("mode", AUTO_LOITER)) == 1


def test_hold_requests_again_only_after_a_fresh_state_still_shows_offboard():
    v = heartbeat_flight(seed=2)
    v.apply_requests = False  # the request is lost: PX4 stays in OFFBOARD
    out = estop_right_after_a_heartbeat(v, 0.8)
    assert out.requests == [("mode", AUTO_LOITER)]
    t_request, next_state = v.t - DT, v.heartbeat.next
    times = []
    for _ in range(int(2.5 / DT)):
        t = v.t
        if ("mode", AUTO_LOITER) in v.step().requests:
            times.append(t)
    assert times and times[0] >= next_state - 1e-9  # not before a state after the request
    assert times[0] - t_request >= v.core.params.request_interval_s - 1e-9


def test_a_reconnect_to_an_armed_offboard_fcu_is_no_takeover_edge():
    """Defect 5: mavros's heartbeat timeout publishes connected=False, armed=False, mode="";
    the reconnect to PX4, armed in OFFBOARD meanwhile, is no switch: zeros until the pilot leaves
    OFFBOARD and re-enters."""
    v = Vehicle()
    to_wait_offboard(v)
    v.fcu_fn = lambda connected, armed, mode: (False, False, "")  # the link is lost
    v.steps(5)
    v.pilot(arm=True, mode=OFFBOARD)
    v.steps(5)
    v.fcu_fn = None  # reconnected: armed + OFFBOARD
    out = v.steps(20)
    assert out.state == WAIT_OFFBOARD and np.all(out.command == 0)
    assert "before the node was ready" in v.core.status
    v.pilot(mode=POSCTL)
    v.step()
    v.pilot(mode=OFFBOARD)
    assert v.steps(2).state == FLY


def test_unknown_battery_from_px4_is_no_battery_state():
    """Defect 3: PX4 without a charge estimate: mavros sends percentage -0.01 and 65.535 V
    (UINT16_MAX mV). Both are unknown: refused on the vehicle, a warning in the simulator."""
    v = Vehicle(battery=(65.535, -0.01))
    to_wait_offboard(v)
    assert pilot_takes_over(v) == WAIT_OFFBOARD and "no battery state" in v.core.status
    v = Vehicle(battery=(65.535, -0.01), min_battery_voltage_v=14.0)
    to_wait_offboard(v)
    assert pilot_takes_over(v) == WAIT_OFFBOARD and "no battery state" in v.core.status
    v = Vehicle(battery=(65.535, -0.01), sim=True)
    out = to_wait_offboard(v)
    assert any("warning (sim): no battery state" in e for e in out.events)
    assert pilot_takes_over(v) == FLY


@pytest.mark.parametrize("drift, seconds, words", [
    ((0.5, 0.0, 0.0, 0.0), 2.0, "speed 0.50 m/s"),
    ((0.0, 0.0, 0.0, 0.5), 0.6, "yaw rate 0.50 rad/s")])
def test_a_start_not_at_rest_refuses_fly(drift, seconds, words):
    """Defect 6: every training episode starts at rest: a drone drifting at 0.5 m/s or turning
    at 0.5 rad/s (limits 0.3 by default) is refused, naming it; at rest a fresh edge flies."""
    v = Vehicle(start_gate=(-5.0, 0.2, 0.0, 0.0))
    to_wait_offboard(v)
    command = v.px4.command
    v.px4.command = lambda t: drift  # carried by hand / drifting in position hold
    v.steps(int(seconds / DT))
    assert pilot_takes_over(v) == WAIT_OFFBOARD
    assert "not at rest" in v.core.status and words in v.core.status
    v.px4.command = command
    v.pilot(mode=POSCTL)
    v.steps(int(1.0 / DT))
    v.pilot(mode=OFFBOARD)
    assert v.steps(2).state == FLY


def test_ctrl_c_in_fly_requests_hold_mode():
    """Defect 8: the core's shutdown in FLY (FCU in OFFBOARD) is a HOLD with hold_mode."""
    v = Vehicle()
    to_wait_offboard(v)
    assert pilot_takes_over(v) == FLY
    assert v.core.shutdown(v.t) == [("mode", AUTO_LOITER)] and v.core.state == HOLD
    v = Vehicle()  # not in OFFBOARD: nothing to ask
    to_wait_offboard(v)
    assert v.core.shutdown(v.t) == []


def test_a_dead_mavros_holds_with_pose_diff_velocities():
    """Defect 9: with velocity_source pose_diff only /mavros/state and the battery show that
    mavros died: HOLD within stale_fcu_state_s (before FLY the frames check already refuses)."""
    v = Vehicle(velocity_source="pose_diff", start_gate=(-5.0, 0.2, 0.0, 0.1))
    to_wait_offboard(v)
    assert pilot_takes_over(v) == FLY
    v.mavros_dead = True
    t_dead = v.t
    out = v.run_until(HOLD, timeout_s=5.0)
    assert "mavros stale: no /mavros/state" in v.core.reason and np.all(out.command == 0)
    assert v.t - t_dead <= v.core.params.stale_fcu_state_s + 2 * DT


def test_offboard_before_a_valid_pose_is_refused_then_a_fresh_switch_flies():
    """Defect 7: no setpoints before a valid pose, so PX4 refuses OFFBOARD; an FCU in OFFBOARD
    anyway (another stream) is no HOLD: WAIT_POSE says why; with poses, leaving OFFBOARD and
    entering again flies."""
    v = Vehicle()
    v.pose_on = False
    v.steps(int(2.0 / DT))
    v.pilot(arm=True)
    accepted = v.px4.set_mode(OFFBOARD, v.t)
    v.steps(10)
    assert v.core.state == WAIT_POSE
    assert not accepted, "PX4 accepted OFFBOARD on the node's setpoints before a valid pose"
    for i in range(int(1.5 / DT)):  # another setpoint source: PX4 accepts OFFBOARD
        v.px4.setpoint((0.0, 0.0, 0.0, 0.0), v.t + i * DT)
    v.t += 1.5
    v.pilot(mode=OFFBOARD)
    out = v.steps(10)
    assert out.state == WAIT_POSE and not out.requests
    assert "OFFBOARD refused: no pose yet" in v.core.status
    v.pose_on = True
    v.run_until(WAIT_OFFBOARD, timeout_s=3.0)
    assert v.steps(5).state == WAIT_OFFBOARD and "before the node was ready" in v.core.status
    v.pilot(mode=POSCTL)
    v.step()
    v.pilot(mode=OFFBOARD)
    assert v.steps(2).state == FLY


# -- defect 2: braking margins on every face; the vehicle needs a world geofence -----------------


@pytest.mark.parametrize("sim", [True, False])
def test_every_fence_face_has_the_braking_margin(sim):
    """Defect 2: at 2.8 m/s toward a wall PX4 needs 1.1-1.5 m to stop: the fence trips the
    speed toward each face times fence_brake_tau_s + fence_latency_s (0.5 s) before it, on the
    gate box and the world box, in the simulator too; moving away from a face, no margin."""
    room = ((-12.0, 4.0), (-4.0, 2.5), (0.0, 3.5))
    core = FlightCore(PDController(), GATE, FlightParams(sim=sim, geofence_world=room))
    obs = np.zeros(8)
    lead = core.params.fence_brake_tau_s + core.params.fence_latency_s
    # the world box's +y face at 2.5 m (the gate box's at 3 m): 1 m away at 2.8 m/s toward it
    pos = np.array([-4.0, 1.5, 1.5])
    fault = core.geofence_fault(obs, pos, np.array([0.0, 2.8, 0.0]))
    assert fault is not None and "world position" in fault and "y 1.500" in fault
    assert core.geofence_fault(obs, pos, np.array([0.0, -2.8, 0.0])) is None
    assert core.geofence_fault(obs, pos, np.array([0.0, 1.0 / lead - 0.05, 0.0])) is None
    # the gate box's x max (2 m, the sim bounds): 1 m before it at 2.8 m/s
    pos = np.array([1.0, 0.0, 1.5])
    fault = core.geofence_fault(obs, pos, np.array([2.8, 0.0, 0.0]))
    assert fault is not None and "gate-frame" in fault
    assert core.geofence_fault(obs, pos, np.zeros(3)) is None


def test_the_course_volume_face_has_the_braking_margin():
    from gate_policy.controllers import load_pd
    from gate_sim.core.course_file import load_course

    core = FlightCore(load_pd(), None, FlightParams(sim=True), course=load_course("hairpin"))
    box = core.fence_world
    pos = np.array([box[0, 1] - 0.5, box[1].mean(), box[2].mean()])
    assert core.geofence_fault(None, pos, np.zeros(3)) is None
    fault = core.geofence_fault(None, pos, np.array([2.0, 0.0, 0.0]))
    assert fault is not None and "flight volume" in fault


def test_the_vehicle_needs_a_world_geofence():
    """Defect 2: sim:=false with the single gate and no ~geofence_world: exit 2 naming it (the
    gate box is the simulator's bounds, no room); a course's flight volume counts as one."""
    with pytest.raises(ParamError, match="geofence_world is not set"):
        node_params.read_params(dict(VEHICLE_GATE, sim=False).get)
    s = node_params.read_params(dict(VEHICLE, sim=False).get)
    assert s["flight"]["geofence_world"] is not None
    node_params.read_params({"sim": True}.get)
    node_params.read_params({"sim": False, "course": "slalom"}.get)
