"""The flight node on a race course (issue 11, deliverable 4) without ROS: FlightCore with a
``gate_sim.course.Course`` -- the course observation (8, 12 or 16 inputs as the controller's layout
says), the simulator's pass rule (``CourseProgress``), the switch to the next gate at each pass,
``gate_index``, PASSED -> STOP after the last gate, gate_crash -> HOLD, ``max_fly_s`` per gate,
the course's flight volume as the geofence (vehicle floor / ceiling inside it), the course start
rules, and the node's ``~course`` parameter (a bad course file: ParamError naming the key/gate).

The loop is a vehicle stand-in: a PX4Model and a first-order drone fed to FlightCore like the
policy node feeds it (as in tests/test_flight_safety_core.py).
"""
import math

import numpy as np
import pytest
from flight_helpers import PointMass

from gate_policy import node_params
from gate_policy.controllers import Controller, adapt_observation, load_pd
from gate_policy.flight import (
    FLY,
    HOLD,
    LANDED_STATE_IN_AIR,
    PASSED,
    STOP,
    WAIT_OFFBOARD,
    FlightCore,
    FlightParams,
    course_fence,
    course_start_faults,
)
from gate_sim.core import course_file, course_obs, course_rules, frames, reward, spec
from gate_sim.core.course_file import Course, load_course
from gate_sim.core.course_progress import CourseProgress
from gate_sim.core.frames import GatePose
from gate_sim.ros.interface import ParamError
from gate_sim.ros.px4_model import OFFBOARD

DT = spec.TS_S

#: Two gates 5 m apart, the second 1 m to the left and 0.3 m higher (PD flies it).
TWO = Course(name="two", flight_volume=[[-8, 8], [-6, 6], [0, 3.5]], floor_z=0.0,
             start=[-5.0, 0.0, 1.5, 0.0],
             gates=(GatePose(-1.0, 0.0, 1.5, 0.0), GatePose(4.0, 1.0, 1.8, 0.2)))


class Recording(object):
    """A controller wrapper that records every observation it is given."""

    def __init__(self, inner, layout="gate"):
        self.inner, self.layout, self.seen = inner, layout, []

    def __call__(self, obs):
        obs = np.asarray(obs, dtype=np.float64)
        self.seen.append(obs.copy())
        return self.inner(adapt_observation(obs, "gate"))


class Drone(PointMass):
    """FlightCore on a course, fed like the node feeds it (auto OFFBOARD + arming in sim)."""

    def __init__(self, course=TWO, controller=None, start=None, **params):
        params.setdefault("sim", True)
        params.setdefault("auto_offboard", True)
        params.setdefault("auto_arm", True)
        self.course = course
        self.controller = controller if controller is not None else load_pd()
        self.core = FlightCore(self.controller, GatePose(9.0, 9.0, 9.0, 0.0),
                               FlightParams(**params), course=course)
        s = course.start if start is None else np.asarray(start, dtype=np.float64)
        PointMass.__init__(self, s[0:3], s[3])
        self.positions, self.indices, self.outs = [], [], []
        self.pose_fn = None

    def step(self):
        t, core = self.t, self.core
        pos = self.pos if self.pose_fn is None else self.pose_fn(t, self.pos)
        core.on_pose(t, pos, self.yaw)
        core.on_local_pose(t, pos, self.yaw)
        core.on_velocity(t, self.vel, self.rate)
        core.on_fcu_state(t, self.px4.connected, self.px4.armed, self.px4.mode)
        core.on_extended_state(t, LANDED_STATE_IN_AIR)
        core.on_battery(t, 15.8, 0.9)
        core.on_mav_frame(t, None)
        core.on_cmd_publishers(t, [])
        out = core.step(t)
        self.positions.append(np.array(pos, dtype=np.float64))
        self.indices.append(core.gate_index)
        self.outs.append(out)
        self.fly(out, t)
        return out

    def run_until(self, states, timeout_s=60.0):
        states = (states,) if isinstance(states, str) else tuple(states)
        end = self.t + timeout_s
        while self.t < end:
            out = self.step()
            if out.state in states:
                return out
        raise AssertionError("states %s not reached; now %s (%s)"
                             % (states, self.core.state, self.core.status))


def fly_positions(d):
    """The positions fed while in FLY (one per step), from FLY's first step on."""
    states = [o.state for o in d.outs]
    i0 = states.index(FLY)
    return [p for p, o in zip(d.positions[i0:], d.outs[i0:]) if o.state in (FLY, PASSED)]


# -- flying a course -----------------------------------------------------------------------------


@pytest.mark.parametrize("course", [TWO, load_course("hairpin")], ids=["two", "hairpin"])
def test_pd_flies_the_course_gate_by_gate_and_stops_after_the_last(course):
    d = Drone(course=course, passed_hover_s=1.0)
    out = d.run_until((STOP, HOLD), timeout_s=90.0)
    assert out.state == STOP, d.core.transitions
    assert d.core.gate_index == course.n_gates and d.core.progress.gates_passed == course.n_gates
    seq = [s for _, s, _ in d.core.transitions]
    assert seq[-3:] == [FLY, PASSED, STOP] and HOLD not in seq
    assert "course %s finished: %d gate(s) passed" % (course.name, course.n_gates) in \
        [r for _, s, r in d.core.transitions if s == PASSED][0]
    # gate_index counts up one at a time, 0 .. n_gates
    steps = [b - a for a, b in zip(d.indices, d.indices[1:]) if b != a]
    assert steps == [1] * course.n_gates and d.indices[0] == 0
    # the stop mode is requested at STOP, and the command is zero from PASSED on
    assert any(("mode", "AUTO.LOITER") in o.requests for o in d.outs if o.state == STOP)
    after = [o for o in d.outs if o.state in (PASSED, STOP)]
    assert after and all(np.all(o.command == 0) for o in after)


def test_the_pass_rule_is_the_simulators():
    """The node's passes happen exactly where an independent CourseProgress (the simulator's
    rule) fed the same positions says they do."""
    d = Drone(passed_hover_s=0.5)
    d.run_until(STOP)
    pos = fly_positions(d)
    ref = CourseProgress(TWO, max_steps_without_pass=None)
    want = []
    for i in range(1, len(pos)):
        if ref.done:
            break
        _, passed = ref.update(pos[i - 1], pos[i])
        if passed:
            want.append(i)
    assert ref.outcome == course_rules.FINISHED
    states = [o.state for o in d.outs]
    i0 = states.index(FLY)
    idx = d.indices[i0:i0 + len(pos)]
    got = [i for i in range(1, len(idx)) if idx[i] != idx[i - 1]]
    assert got == want and len(got) == TWO.n_gates


def test_switches_the_observation_and_command_frame_at_each_pass():
    rec = Recording(load_pd())
    d = Drone(controller=rec, passed_hover_s=0.5)
    d.run_until(STOP)
    # every observation the controller saw is the course module's for the then-current target
    states = [o.state for o in d.outs]
    i0 = states.index(FLY)
    fly = [(o, i) for o, i in zip(d.outs[i0:], d.indices[i0:]) if o.decided]
    assert len(fly) == len(rec.seen) and len(fly) > 50
    for (o, index), seen in zip(fly, rec.seen):
        assert seen.shape == (8,)
        assert np.allclose(seen, o.observation)
    # the first decision after the pass of gate 0 is in gate 1's frame: gate-frame x < 0 there
    first_1 = next(k for k, (_, index) in enumerate(fly) if index == 1)
    assert rec.seen[first_1 - 1][0] < 0.5 and rec.seen[first_1][0] < -3.0
    # the published command is rotated with the current gate: gate 1 is yawed 0.2 rad
    o, _ = fly[first_1]
    action = np.clip(load_pd()(rec.seen[first_1]), -1.0, 1.0)
    assert np.allclose(o.command, frames.action_to_world_command(action, TWO.gates[1]))
    assert not np.allclose(o.command, frames.action_to_world_command(action, TWO.gates[0]))


def test_twelve_input_controller_gets_the_next_gate():
    pd = load_pd()

    def policy(obs):
        assert obs.shape == (12,)
        return pd(obs[:8])

    ctrl = Controller("twelve", "tflite", policy, layout="gate+next")
    d = Drone(controller=ctrl, passed_hover_s=0.5)
    d.run_until(STOP)
    obs = [o.observation for o in d.outs if o.state == FLY and o.decided]
    assert all(len(v) == 12 for v in obs)
    # next gate pose in the target's frame: gate 1 seen from gate 0 at the start, then the
    # virtual gate 4 m straight beyond gate 1
    nxt0 = frames.world_to_gate_position(TWO.gates[1].position, TWO.gates[0])
    assert np.allclose(obs[0][8:11], nxt0) and obs[0][11] == pytest.approx(0.2)
    assert np.allclose(obs[-1][8:12], [4.0, 0.0, 0.0, 0.0])
    assert d.core.observation_names == course_obs.OBS_LAYOUTS["gate+next"]


class EnvDrone(Drone):
    """:class:`Drone` whose flight is a :class:`VecGateCourse` (``observation="gate+next+passed"``,
    the paper's deterministic plant, no autoreset) on the course FlightCore flies: in FLY each
    decision is stepped in the env and the env's state is fed back as the pose and velocity, so
    FlightCore's observation of each step can be compared with the env's. Before FLY the drone
    rests at the course start (the env's reset state)."""

    def __init__(self, controller, **params):
        Drone.__init__(self, controller=controller, **params)
        self.venv = self.env_obs = None
        self.pairs = []  # (FlightCore's observation, the env's, FlightCore's target, the env's)

    def start_env(self, course):
        from gate_sim.envs.course_vec_env import VecGateCourse

        self.venv = VecGateCourse(1, course=course, observation="gate+next+passed",
                                  autoreset=False)
        self.env_obs = self.venv.reset(seed=0)[0][0]

    def fly(self, out, t, apply_requests=True):
        if out.state == FLY and out.decided and self.venv is not None and self.venv.active[0]:
            self.pairs.append((out.observation, self.env_obs, self.core.gate_index,
                               int(self.venv.target[0])))
            action = np.clip(self.controller.last, -1.0, 1.0)
            obs, _, term, trunc, _ = self.venv.step(action[None].astype(np.float32))
            self.env_obs = obs[0]
            Drone.fly(self, out, t, apply_requests)  # the FCU side (requests, setpoints)
            s = self.venv.world_state[0]
            self.pos, self.yaw = s[0:3].copy(), float(s[3])
            self.vel, self.rate = s[4:7].copy(), float(s[7])
            return
        Drone.fly(self, out, t, apply_requests)


class Sixteen(object):
    """A 16-input controller: PD on the first 8 values; remembers its last action."""

    layout = "gate+next+passed"

    def __init__(self):
        self.pd, self.last = load_pd(), None

    def __call__(self, obs):
        assert np.shape(obs) == (16,)
        self.last = np.asarray(self.pd(obs[:8]), dtype=np.float64)
        return self.last


@pytest.mark.parametrize("corrected", [False, True], ids=["surveyed", "corrected"])
def test_sixteen_input_observation_is_the_envs_along_a_flight(corrected):
    """FlightCore's ``gate+next+passed`` observation (as float32) equals VecGateCourse's bit for
    bit at every decision of
    a flight over both gates (the start gate, then gate 0 as the passed gate); ``corrected``:
    with ~gate_poses corrections before takeover (gate 0 moved and turned, gate 1 moved), the
    target, next and passed gates are the corrected ones (the env flies the corrected course)."""
    ctrl = Sixteen()
    d = EnvDrone(ctrl, passed_hover_s=0.5)
    assert d.core.observation_names == course_obs.OBS_LAYOUTS["gate+next+passed"]
    if corrected:
        gates = (GatePose(-0.9, 0.15, 1.55, 0.08), GatePose(4.1, 0.8, 1.8, 0.25))
        q = np.array([frames.yaw_to_quaternion(g.yaw) for g in gates])
        assert d.core.on_gate_poses(0.0, np.array([g.position for g in gates]), q) is None
    d.start_env(d.core.task.course)
    out = d.run_until((STOP, HOLD), timeout_s=60.0)
    assert out.state == STOP, d.core.transitions
    assert len(d.pairs) > 50 and {k for _, _, k, _ in d.pairs} == {0, 1}
    for mine, env, k, k_env in d.pairs:
        assert k == k_env and mine.shape == (16,) and env.shape == (16,)
        np.testing.assert_array_equal(mine.astype(np.float32), env)  # the same bits
    course = d.core.task.course
    sg = course_rules.start_gate(course)
    first = d.pairs[0][0]
    # at the start: 4 m past the start gate, centred, the start gate yawed toward gate 0
    assert first[12] == pytest.approx(4.0, abs=1e-6) and abs(first[13]) < 1e-6
    assert first[15] == pytest.approx(float(spec.wrap_angle(sg.yaw - course.gates[0].yaw)))
    # just after the pass of gate 0: just past it, inside its opening, gate 0's yaw less gate 1's
    after = next(m for m, _, k, _ in d.pairs if k == 1)
    assert 0.0 < after[12] < 0.3 and abs(after[13]) < 0.5
    assert after[15] == pytest.approx(course.gates[0].yaw - course.gates[1].yaw)


def test_sixteen_input_controller_needs_a_course():
    with pytest.raises(ValueError, match="gate\\+next\\+passed.*needs a course"):
        FlightCore(Sixteen(), GatePose(0.0, 0.0, 1.0, 0.0), FlightParams(sim=True))


def test_touching_a_gate_frame_holds():
    # fly straight at gate 0's side post (gate-frame y = 0.7 m: in the frame, not the opening)
    def ram(obs):
        return np.array([0.5, 0.0, 0.0, 0.0])

    d = Drone(controller=ram, start=[-5.0, 0.72, 1.5, 0.0])
    out = d.run_until((HOLD, STOP), timeout_s=20.0)
    assert out.state == HOLD and "gate_crash" in d.core.reason and "gates[0]" in d.core.reason
    assert np.all(out.command == 0)


def test_max_fly_s_applies_per_gate():
    """Gate 0 passed after > 1 s, then the drone stops: HOLD max_fly_s after the pass, not after
    FLY."""
    pd = load_pd()

    def stall_after_first(obs):
        return pd(obs) if d.core.gate_index == 0 else np.zeros(4)

    d = Drone(controller=stall_after_first, max_fly_s=6.0)
    d.run_until(FLY)
    t_fly = d.t
    while d.core.gate_index == 0 and d.t < t_fly + 10.0:
        d.step()
    t_pass = d.t
    assert t_pass - t_fly > 1.0
    out = d.run_until(HOLD, timeout_s=10.0)
    assert "gates[1] not passed within 6.0 s (max_fly_s, per gate)" in d.core.reason
    assert d.t - t_pass == pytest.approx(6.0, abs=0.1) and d.t - t_fly > 6.0 + 0.9
    assert np.all(out.command == 0)


# -- geofence: the course's flight volume ----------------------------------------------------------


def test_geofence_is_the_course_volume_not_the_gate_box():
    # a gate-frame box that the start is outside of: not used on a course
    d = Drone(geofence_gate=[[-1.0, 1.0], [-1.0, 1.0], [-1.0, 1.0]])
    assert d.run_until(FLY, timeout_s=5.0).state == FLY
    box = d.core.fence_world
    assert np.allclose(box, TWO.flight_volume)
    core = d.core
    obs = core.observation()
    assert core.geofence_fault(obs, np.array([0.0, 0.0, 1.5])) is None
    text = core.geofence_fault(obs, np.array([8.2, 0.0, 1.5]))
    assert "outside the geofence" in text and "course two flight volume" in text

    def away(obs):  # fly backwards out of the volume's x min (-8 m)
        return np.array([-1.0, 0.0, 0.0, 0.0])

    d = Drone(controller=away)
    out = d.run_until((HOLD, STOP), timeout_s=20.0)
    assert out.state == HOLD and "flight volume" in d.core.reason
    assert d.core.progress.outcome == reward.NONE  # the fence came first


def test_vehicle_floor_and_ceiling_apply_inside_the_course_volume():
    p = FlightParams(sim=False)  # floor 0.3 m, ceiling 2.5 m
    box = course_fence(TWO, p)
    assert np.allclose(box, TWO.flight_volume)
    core = FlightCore(load_pd(), None, p, course=TWO)
    obs = np.zeros(8)
    assert core.geofence_fault(obs, np.array([0.0, 0.0, 1.5]), np.zeros(3)) is None
    # descending at 1 m/s at 0.7 m: braking margin 0.5 m crosses the 0.3 m floor
    text = core.geofence_fault(obs, np.array([0.0, 0.0, 0.7]), np.array([0.0, 0.0, -1.0]))
    assert "floor 0.300 m" in text
    assert "ceiling" in core.geofence_fault(obs, np.array([0.0, 0.0, 2.6]), np.zeros(3))
    # the world fence narrows the course volume; disjoint boxes are an error
    box = course_fence(TWO, FlightParams(sim=True, geofence_world=[[-4, 4], [-3, 3], [0, 3]]))
    assert np.allclose(box, [[-4, 4], [-3, 3], [0, 3]])
    with pytest.raises(ValueError, match="do not overlap"):
        course_fence(TWO, FlightParams(sim=True, geofence_world=[[10, 11], [-3, 3], [0, 3]]))


def test_vehicle_fence_that_cuts_off_a_gate_is_an_error_naming_it():
    hairpin = load_course("hairpin")  # gates[3] at z 2.5 m
    with pytest.raises(ValueError, match=r"gates\[3\] z 2\.500 m .*world_ceiling_z_m"):
        FlightCore(load_pd(), None, FlightParams(sim=False), course=hairpin)
    FlightCore(load_pd(), None, FlightParams(sim=False, world_ceiling_z_m=3.0), course=hairpin)
    FlightCore(load_pd(), None, FlightParams(sim=True), course=hairpin)  # sim: no floor/ceiling
    with pytest.raises(ParamError, match=r"~course: .*gates\[3\]"):
        node_params.read_params({"course": "hairpin", "sim": False}.get)


# -- the start check: the course generator's rules ------------------------------------------------


def test_course_start_rules():
    for name in ("single", "slalom", "hairpin"):
        c = load_course(name)
        assert course_start_faults(c, c.start[:3], c.start[3]) == [], name
    s = TWO.start
    assert course_start_faults(TWO, [-1.5, 0.0, 1.5], 0.0)[0].startswith(
        "course start: horizontal distance to gates[0] 0.500 m not in [3.00, 8.00]")
    assert "height above floor_z 0.300 m" in course_start_faults(TWO, [s[0], s[1], 0.3], 0.0)[0]
    assert "yaw 45.0 deg off" in course_start_faults(TWO, s[:3], math.radians(45.0))[0]
    assert "not in front of gates[0]" in course_start_faults(TWO, [0.5, 0.0, 1.5], math.pi)[0]
    # the mocap-noise slack
    assert course_start_faults(TWO, [s[0], s[1], 2.05], 0.0) == []


def test_start_outside_the_course_rules_refuses_fly_with_the_reason():
    d = Drone(start=[-5.0, 0.0, 1.5, math.radians(50.0)])
    d.run_until(WAIT_OFFBOARD, timeout_s=5.0)
    for _ in range(100):
        out = d.step()
        assert out.state != FLY
    assert "course start: yaw 50.0 deg off the heading to gates[0]" in d.core.status
    assert not d.px4.armed or d.px4.mode != OFFBOARD


# -- the ~course parameter ---------------------------------------------------------------------


def test_course_param_loads_a_name_or_file_and_replaces_the_gate(tmp_path):
    s = node_params.read_params({"course": "slalom", "sim": True}.get)
    assert s["course"].name == "slalom" and s["gate"] == s["course"].gates[0]
    assert s["ignored"] == []
    path = tmp_path / "lab.yaml"
    path.write_text(course_file.course_to_yaml(TWO))
    # on the vehicle a course needs no gate args; given ones are reported as ignored
    s = node_params.read_params({"course": str(path), "sim": False, "gate_x": 1.0}.get)
    assert s["course"].n_gates == 2 and s["ignored"] == ["gate_x"]
    assert node_params.read_params({"sim": True}.get)["course"] is None  # the single gate
    with pytest.raises(ParamError, match="gate_x"):
        node_params.read_params({"sim": False}.get)


@pytest.mark.parametrize("text, words", [
    ("name: x\nfloor_z: 0\nstart: [0, 0, 1, 0]\ngates: [[3, 0, 1, 0]]\n",
     "missing key flight_volume"),
    ("name: x\nflight_volume: {x: [-8, 8], y: [-6, 6], z: [0, 3.5]}\nfloor_z: 0\n"
     "start: [0, 0, 1, 0]\ngates: [[3, 0, 1, 0], [3.05, 0, 1, 0]]\n",
     r"gates\[1\]: its box overlaps"),
    ("name: x\nflight_volume: {x: [-8, 8], y: [-6, 6], z: [0, 3.5]}\nfloor_z: 0\n"
     "start: [0, 0, 1, 0]\ngates: [[3, 0, .nan, 0]]\n", r"gates\[0\]\[2\]: must be finite"),
    ("name: x\nflight_volume: {x: [-8, 8], y: [-6, 6], z: [0, 3.5]}\nfloor_z: 0\n"
     "start: [0, 0, 1, 0]\ngates: []\n", "at least one gate"),
])
def test_bad_course_file_is_a_param_error_naming_the_key(tmp_path, text, words):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ParamError, match=r"~course: .*" + words):
        node_params.read_params({"course": str(path), "sim": True}.get)


def test_course_param_rejects_random_and_unknown_names():
    with pytest.raises(ParamError, match="random:N is for training"):
        node_params.read_params({"course": "random:5", "sim": True}.get)
    with pytest.raises(ParamError, match="~course: unknown course 'nope'"):
        node_params.read_params({"course": "nope", "sim": True}.get)
    with pytest.raises(ParamError, match="~course must be"):
        node_params.read_params({"course": 3, "sim": True}.get)


def test_single_gate_is_unchanged_without_a_course():
    core = FlightCore(load_pd(), GatePose(1.0, 2.0, 1.5, 0.3), FlightParams(sim=True))
    assert core.course is None and core.n_gates == 1 and core.gate_index == 0
    assert core.fence_world is None and core.observation_names == tuple(spec.STATE_NAMES)
