"""The realtime simulator's drone, without ROS: the core's point mass behind the PX4 model.

Same start draw, tau, noise, latency and period (:mod:`gate_sim.core.sim_step`) as
:class:`gate_sim.envs.env.GateFlightEnv` for the same seed; it follows setpoints only while
:class:`gate_sim.ros.px4_model.PX4Model` has control, never ends a flight (the first outcome is
reported once) and stays above the floor. Fault injection: :class:`SimBattery` (a draining
battery) and :class:`LocalFrame` (PX4's local frame rotated / shifted against the mocap frame).
The drone flies a course in its own frame placed in the world by an origin pose: the single gate
is the paper's one-gate course in the gate frame (:func:`gate_sim.core.course_file.paper_course`,
:data:`~gate_sim.course.PAPER_RULES`) with the gate pose as origin; a race course (``course=``) is
in the world frame (docs/course.md "ROS"). Setpoints are clamped in the target gate's frame (as
the envs' actions) and :func:`gate_sim.core.course_rules.period_one` applies the rules on all gates.
The ROS node is :mod:`gate_sim.ros.realtime_node`.
"""
from __future__ import annotations

import math

import numpy as np

from ..core import frames, noise, spec
from ..core.course_file import paper_course
from ..core.course_rules import COURSE_RULES, PAPER_RULES, period_one
from ..core.episode import episode_init
from ..core.frames import GatePose
from ..core.plant import Plant, plant_draws
from ..core.reward import NONE
from ..core.sim_step import CommandDelay, EpisodeNoise, advance_period
from .px4_model import PX4Model


def start_state(config, gate, seed=None, start=None):
    """``(gate-frame state (8,), episode key)`` of the flight's start.

    :param start: ``[x, y, z, yaw]`` in the world (m, rad), at rest; None: a draw from
        ``config.start_region`` (gate frame) with the episode key drawn from ``seed``.
    """
    rng = np.random.default_rng(None if seed is None or seed < 0 else int(seed))
    key = noise.key_from_generator(rng)
    if start is None or len(start) == 0:
        s = episode_init(config, np.array([key], dtype=np.uint64))[0]
        return s[0].copy(), key
    w = np.asarray(start, dtype=np.float64)
    if w.shape != (4,) or not np.all(np.isfinite(w)):
        raise ValueError("~start must be 4 finite numbers [x, y, z, yaw] (world, m and rad), "
                         "got %r" % (list(start),))
    state = frames.world_to_gate_state(w[0:3], w[3], np.zeros(3), 0.0, gate)
    return state, key


#: The frame of a course flight's state: the world itself.
WORLD_POSE = GatePose(0.0, 0.0, 0.0, 0.0)


def course_start_state(course, seed=None, start=None):
    """``(world state (8,), episode key)`` of a course flight: at rest at ``start`` (world
    ``[x, y, z, yaw]``), default the course's start; the key drawn from ``seed``."""
    if start is None or len(start) == 0:
        start = course.start.tolist()
    return start_state(None, WORLD_POSE, seed, start)


class RealtimeSim(object):
    """The simulated drone behind :class:`PX4Model`; ``step(t)`` once per Ts.

    :param config: :class:`gate_sim.core.sim_config.SimConfig`.
    :param gate: :class:`gate_sim.core.frames.GatePose` (the single gate's: its frame's origin).
    :param state: gate-frame start state (8,).
    :param key: 64-bit episode key (tau draw and noise of the stochastic model).
    :param floor_z: world floor height (m); default the gate frame's ground (on a course: the
        course's ``floor_z``).
    :param px4: a :class:`PX4Model` (default: a fresh one).
    :param course: a :class:`gate_sim.course.Course`: fly it (``gate`` is then ignored, ``state``
        is a world state, :func:`course_start_state`); the first outcome under control is a
        :data:`gate_sim.course.COURSE_OUTCOMES` name (``finished`` after the last gate), with no
        timeout (as the single gate here). ``episode_return`` is NaN on a course (the course
        reward is the lockstep node's / the trainer's).
    :param real_course: on a course, its real gates (:meth:`gate_sim.core.survey.GateOffsets.draw`)
        when they stand off the surveyed ``course``: the rules judge the drone against them.
    """

    def __init__(self, config, gate, state, key, floor_z=None, px4=None, course=None,
                 real_course=None):
        self.config = config
        self.course = course
        if real_course is not None and course is None:
            raise ValueError("real_course needs a course (the single gate has no survey here)")
        if real_course is not None:
            course = real_course
        # the task: the paper course in the frame of ``gate``, or the course in the world's (its
        # reward weighs progress as the trainer says: not summed here)
        if course is None:
            self._course, self._rules, self.episode_return = paper_course(config), PAPER_RULES, 0.0
        else:
            self._course, self._rules, self.episode_return = course, COURSE_RULES, float("nan")
            gate = WORLD_POSE
        self.gate = gate  #: the pose of the course frame in the world
        self._target = self._passed = 0
        self.px4 = px4 if px4 is not None else PX4Model()
        self.key = np.array([key], dtype=np.uint64)
        s, a, b, tau, latency = episode_init(config, self.key,
                                             np.asarray(state, dtype=np.float64)[None])
        self.state = s[0].copy()
        self.a, self.b, self.tau = a[0], b[0], tau[0]
        #: command latency in periods (SimConfig.latency_steps_min/max), as in GateFlightEnv
        self.latency = int(latency[0])
        self.prev_cmd = self.state[4:8].copy()  # steady state at the start (at rest: zero)
        self.delay = CommandDelay(config.latency_steps_max)
        self.delay.start(self.latency, self.prev_cmd)
        #: the second plant (SimConfig.plant*; its response and acceleration limits), None: the
        #: paper's plant. (Its velocity estimate is the envs' observation; the node publishes
        #: the state.)
        self.plant = Plant(config.ts_s) if config.plant_active else None
        if self.plant is not None:
            self.plant.start(plant_draws(config, self.key), a, b, s[:, 4:8])
        self._noise = EpisodeNoise(config, key) if config.stochastic else None
        self.floor_gate_z = (float(self._course.floor_z) if floor_z is None
                             else float(floor_z) - gate.z)
        self.steps = 0  # sim steps with the vehicle armed (noise counter)
        self.control_steps = 0  # steps under offboard control since the first one
        self.outcome = None  # name of the first outcome under control, once known
        self.clamp_to_floor()

    def clamp_to_floor(self):
        if self.state[2] < self.floor_gate_z:
            self.state[2] = self.floor_gate_z
            self.state[6] = max(self.state[6], 0.0)
            return True
        return False

    @property
    def on_floor(self):
        return self.state[2] <= self.floor_gate_z + 1e-3

    def step(self, t):
        """Advance one Ts at time ``t``; returns the outcome name when it is first determined."""
        px4 = self.px4
        in_control = px4.in_control(t)
        if not px4.armed:
            self.state[4:8] = 0.0  # disarmed: motors off, nothing moves
            self.prev_cmd[:] = 0.0
            self.delay.clear()
            if self.plant is not None:
                self.plant.clear()
            return None
        # the world command in the course frame, clamped in the target gate's, flown in the course
        # frame (the envs' way)
        target = self._course.gate(self._target)
        cmd = frames.gate_command_to_world(spec.clamp_command(frames.world_command_to_gate(
            frames.world_command_to_gate(px4.command(t), self.gate), target)), target)
        x0, y0, z0 = self.state[0:3].tolist()
        self.steps += 1
        vn, kick = (None, None) if self._noise is None else self._noise.at(self.steps)
        advance_period(self.state, self.prev_cmd, self.a, self.b, cmd, self.config.ts_s,
                       self.delay, vn, kick, None, self.plant)
        after = self.state.copy()  # before the floor clamp: the rules see the crash
        self.clamp_to_floor()
        if not (in_control or self.control_steps):
            return None
        self.control_steps += 1
        if self.outcome is not None:
            return None
        reward, code, passed = period_one(self._course, x0, y0, z0, after, self._target,
                                          self._rules)
        self.episode_return += reward
        self._target += passed
        self._passed += passed
        if code != NONE:
            self.outcome = self._rules.outcome_names[code]
            return self.outcome
        return None

    def world(self, dt=0.0):
        """``(position (3,), yaw, velocity (3,), yaw_rate)`` in the world, extrapolated by
        ``dt``."""
        s = self.state.copy()
        s[0:4] += s[4:8] * dt
        s[2] = max(s[2], self.floor_gate_z)
        return frames.gate_to_world_state(s, self.gate)

    @property
    def target(self):
        """The target gate's index on a course (0 for the single gate)."""
        return 0 if self.course is None else self._target

    @property
    def gates_passed(self):
        """Gates passed under control (the single gate: 1 once it reported success)."""
        return self._passed


# -- fault injection (the realtime node's ~battery_* and ~px4_frame_* params, docs/flight.md) ------

#: Voltage of the simulated 4S pack (V): empty (3.5 V per cell) and full (4.2 V per cell).
BATTERY_EMPTY_V = 14.0
BATTERY_FULL_V = 16.8


class SimBattery(object):
    """A battery that drains while the vehicle is armed (``/mavros/battery`` of the realtime node).

    :param start: remaining fraction at start-up (0-1).
    :param drain_per_s: fraction lost per second armed (>= 0; 0: never drains).
    """

    def __init__(self, start=1.0, drain_per_s=0.0):
        start, drain = float(start), float(drain_per_s)
        if not (math.isfinite(start) and 0.0 <= start <= 1.0):
            raise ValueError("battery start must be a fraction in [0, 1], got %r" % (start,))
        if not (math.isfinite(drain) and drain >= 0.0):
            raise ValueError("battery drain must be >= 0 per s, got %r" % (drain,))
        self.fraction = start
        self.drain_per_s = drain

    def update(self, dt_s, armed):
        """``dt_s`` seconds passed; the pack drains only while ``armed``."""
        if armed and dt_s > 0.0:
            self.fraction = max(0.0, self.fraction - self.drain_per_s * float(dt_s))
        return self.fraction

    @property
    def voltage(self):
        """Pack voltage (V), linear between :data:`BATTERY_EMPTY_V` and :data:`BATTERY_FULL_V`."""
        return BATTERY_EMPTY_V + (BATTERY_FULL_V - BATTERY_EMPTY_V) * self.fraction


class LocalFrame(object):
    """PX4's local frame against the mocap (world) frame: rotated by ``yaw_rad`` about z and
    shifted by ``offset_m`` (a mis-set EKF2 heading or origin). Default: the same frame.

    ``local = R(yaw) world + offset``; velocity setpoints arrive in the local frame (as PX4 flies
    them) and :meth:`command_to_world` turns them into the world command the drone follows.
    """

    def __init__(self, yaw_rad=0.0, offset_m=(0.0, 0.0, 0.0)):
        self.yaw = float(yaw_rad)
        self.offset = np.asarray(offset_m, dtype=np.float64).reshape(3)
        if not (math.isfinite(self.yaw) and np.all(np.isfinite(self.offset))):
            raise ValueError("PX4 local frame yaw and offset must be finite, got %r, %r"
                             % (yaw_rad, offset_m))
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        self._rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    @property
    def identity(self):
        return self.yaw == 0.0 and not np.any(self.offset)

    def pose(self, position, yaw):
        """World position (3,) and yaw -> the local frame's."""
        p = self._rot @ np.asarray(position, dtype=np.float64) + self.offset
        return p, float(spec.wrap_angle(float(yaw) + self.yaw))

    def velocity(self, velocity):
        """World velocity (3,) -> the local frame's (the yaw rate is the same)."""
        return self._rot @ np.asarray(velocity, dtype=np.float64)

    def command_to_world(self, command):
        """A local-frame setpoint ``[vx, vy, vz, yaw_rate]`` -> the world command."""
        c = np.asarray(command, dtype=np.float64).reshape(4).copy()
        c[0:3] = self._rot.T @ c[0:3]
        return c
