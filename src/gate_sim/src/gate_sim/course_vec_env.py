"""N drones on race courses stepped in one numpy call (no gymnasium or ROS needed).

The :class:`gate_sim.vec_env.VecGateFlight` interface (same-step autoreset,
``info["final_observation"]``, ``done_index``, ``outcome`` codes, ``episode_return``,
``episode_length``) on courses: physics in the world frame (the paper's lag per world axis,
:func:`gate_sim.sim_step.advance_period`), actions in the target gate's frame, the rules,
observation and reward of :mod:`gate_sim.course`. For the same seeds and actions drone ``i``
follows exactly a :class:`gate_sim.course_env.GateCourseEnv` reset with seed ``seeds[i]``.
docs/course.md.
"""
from __future__ import annotations

import numpy as np

from . import noise
from .course import (
    PROGRESS_WEIGHT_PER_M,
    CourseBatch,
    CourseError,
    events_columns,
    obs_layout_names,
    observe_columns,
    parse_course_arg,
    step_reward,
)
from .reward import NONE, apply_timeout
from .sim_step import advance_period, batch_noise
from .spec import wrap_angle
from .vec_base import VecDrones


class VecGateCourse(VecDrones):
    """Vectorised course task: ``num_envs`` independent drones, each on its own course.

    :param course: where each episode's course comes from: a :class:`gate_sim.course.Course`,
        a shipped name, a YAML path or ``"random:N"`` (a new random N-gate course per episode,
        drawn from the drone's generator); or a list of ``num_envs`` of those, one per drone.
    :param observation: ``"gate"`` (8 values) or ``"gate+next"`` (12), :data:`OBS_LAYOUTS`.
    :param stochastic: the paper's stochastic model (ignored if ``config`` is given).
    :param config: a :class:`SimConfig` (its ``bounds_m`` / ``start_region`` are not used: the
        course gives them); ``overrides`` apply on top. ``max_episode_steps`` is the limit of
        periods without passing the target gate (timeout).
    :param autoreset: reset finished drones in the same step; False freezes them until reset.
    :param progress_weight: the reward's progress weight, 1/m (:func:`course.step_reward`).

    The world state is stored component-first, (8, N); :attr:`world_state` is an (N, 8) view.
    The shared bookkeeping is :class:`gate_sim.vec_base.VecDrones`.
    """

    def __init__(self, num_envs, course="random:5", observation="gate", stochastic=False,
                 config=None, autoreset=True, progress_weight=PROGRESS_WEIGHT_PER_M,
                 **overrides):
        super().__init__(num_envs, stochastic, config, autoreset, overrides)
        n = self.num_envs
        self.layout = observation
        self.obs_names = obs_layout_names(observation)
        self.obs_dim = len(self.obs_names)
        self.progress_weight = float(progress_weight)
        self._sources = self._parse_sources(course)
        self._wcmd = np.zeros((4, n))
        self.steps_since_pass = np.zeros(n, dtype=np.int64)
        self.target = np.zeros(n, dtype=np.int64)
        self.gates_passed = np.zeros(n, dtype=np.int64)
        self._passed_now = np.zeros(n, dtype=np.int64)  # gates passed in the current step call
        self._batch = None

    # (N, .) views of the component-first arrays (tau, prev_cmd, latency: VecDrones)
    world_state = property(lambda self: self._S.T,
                           doc="(N, 8) world ENU states [x, y, z, yaw, vx, vy, vz, yaw_rate] "
                               "(a view).")
    state = property(lambda self: self._S.T, doc="Alias of :attr:`world_state` (world frame).")

    @property
    def courses(self):
        """The N drones' current courses (list of :class:`gate_sim.course.Course`)."""
        if self._batch is None:
            raise RuntimeError("call reset() first")
        return list(self._batch.courses)

    @property
    def max_extent_m(self):
        """Largest flight-volume diagonal any drone's course can have, m."""
        return max(s.max_extent_m for s in self._sources)

    def gate_state(self):
        """(N, 8) float64 states in each drone's target-gate frame (the observation's first 8)."""
        return observe_columns(self._batch, self._S, self.target, "gate")

    # ------------------------------------------------------------------------------------
    def _parse_sources(self, course):
        if isinstance(course, (list, tuple)):
            if len(course) != self.num_envs:
                raise CourseError("course list must have %d entries (one per drone), got %d"
                                  % (self.num_envs, len(course)))
            return [parse_course_arg(c) for c in course]
        src = parse_course_arg(course)
        return [src] * self.num_envs

    def reset(self, seed=None, options=None):
        """Reset all drones. ``options["course"]`` sets the course source(s) from now on (as the
        constructor's ``course``); ``options["state"]`` gives (N, 8) world start states (else
        each course's start, at rest)."""
        options = options or {}
        states = self._start_states(options)
        if options.get("course") is not None:
            self._sources = self._parse_sources(options["course"])
        return self._reset_all(seed, states, first=True)

    def _begin(self, idx, states=None, first=False):
        courses, keys = [], []
        for i in idx:  # course first, then the episode key, from the drone's generator
            courses.append(self._sources[i].draw(self._rngs[i]))
            keys.append(noise.key_from_generator(self._rngs[i]))
        keys = np.array(keys, dtype=np.uint64)
        if first:
            self._batch = CourseBatch(courses)
        else:
            for i, c in zip(idx, courses):
                self._batch.set(i, c)
        starts = states if states is not None else np.stack([c.start_state() for c in courses])
        self._start_episodes(idx, keys, starts)
        self.steps_since_pass[idx] = 0
        self.target[idx] = 0
        self.gates_passed[idx] = 0

    def _observation(self):
        return observe_columns(self._batch, self._S, self.target, self.layout).astype(np.float32)

    # ------------------------------------------------------------------------------------
    def _substep(self, cmd, live):
        """One period for all drones with gate-frame SI commands ``cmd`` (4, N), rotated into
        the world with each drone's current target; drones where ``live`` is False keep their
        state. Gates passed are counted into ``_passed_now``.

        :return: ``(reward (N,), outcome (N,) int8)``.
        """
        cfg = self.config
        S = self._S
        frozen = None if live.all() else ~live
        if frozen is not None:
            saved = (S[:, frozen], self._prev[:, frozen], self.steps[frozen],
                     self.steps_since_pass[frozen], self.target[frozen],
                     self.gates_passed[frozen])
        x0, y0, z0 = S[0].copy(), S[1].copy(), S[2].copy()
        _, _, _, _, c, s = self._batch.target_arrays(self.target)
        w = self._wcmd  # frames.gate_command_to_world, vectorised, with the current target
        w[0] = c * cmd[0] - s * cmd[1]
        w[1] = s * cmd[0] + c * cmd[1]
        w[2] = cmd[2]
        w[3] = cmd[3]
        self.steps += 1
        self.steps_since_pass += 1
        vn, kick, kick_cols = batch_noise(cfg, self.keys, self.steps)
        advance_period(S, self._prev, self._a, self._b, w, cfg.ts_s, self._delay, vn, kick,
                       kick_cols)
        ev = events_columns(self._batch, x0, y0, z0, S[0], S[1], S[2], self.target)
        outcome, passed = ev["outcome"], ev["passed"]
        xa, ya, za = ev["before"]
        xb, yb, zb = ev["after"]
        _, _, _, tyaw, c, s = ev["target"]
        yaw = wrap_angle(S[3] - tyaw)
        vx = c * S[4] + s * S[5]
        progress = np.sqrt(xa * xa + ya * ya + za * za) - np.sqrt(xb * xb + yb * yb + zb * zb)
        reward = step_reward(xb, yb, zb, yaw, vx, progress, passed, ev["cross_y"], ev["cross_z"],
                             outcome, self.progress_weight)
        self.target += passed
        self.gates_passed += passed
        self.steps_since_pass[passed] = 0
        apply_timeout(outcome, self.steps_since_pass, cfg.max_episode_steps)
        if frozen is not None:
            (S[:, frozen], self._prev[:, frozen], self.steps[frozen],
             self.steps_since_pass[frozen], self.target[frozen],
             self.gates_passed[frozen]) = saved
            reward[frozen] = 0.0
            outcome[frozen] = NONE
            passed &= live
        self._passed_now += passed
        return reward, outcome

    def step(self, actions, repeat=1):
        """Step all drones with normalised gate-frame actions of shape (N, 4).

        Each action is clipped to [-1, 1] and scaled (:data:`spec.ACTION_SCALE`): an SI command
        in the frame of the drone's target gate, held for ``repeat`` periods and rotated into the
        world each period with the then current target (as repeating the action on
        :class:`GateCourseEnv`; rewards add up; a drone whose episode ends part-way is frozen
        for the rest of the call).

        :return: ``obs, reward, terminated, truncated, info``: ``info["outcome"]`` (N,) codes
            (:data:`gate_sim.course.COURSE_OUTCOMES`), ``"target"`` and ``"gates_passed"`` (N,)
            (for a finished drone: of the episode that ended), ``"passed"`` (N,) gates passed
            in this call; when a drone's episode ended also ``final_observation``,
            ``episode_return``, ``episode_length`` (periods) and ``done_index``.
        """
        self._passed_now = np.zeros(self.num_envs, dtype=np.int64)
        return self._step(actions, repeat)

    def _step_info(self):
        return {"target": self.target.copy(), "gates_passed": self.gates_passed.copy(),
                "passed": self._passed_now}
