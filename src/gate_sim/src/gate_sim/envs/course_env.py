"""``gate_sim/GateCourse-v0``: one drone on a course of gates in order, the one single-drone env
of the gate task (``gate_sim/GateFlight-v0``, :class:`gate_sim.env.GateFlightEnv`, configures it
for the paper's gate).

``gymnasium.make("gate_sim/GateCourse-v0", course=FILE | NAME | "random:N",
observation="gate" | "gate+next" | "gate+next+passed", stochastic=..., config=SimConfig(...))``.
A step is the vectorised env's period (:class:`gate_sim.envs.course_vec_env.VecGateCourse`) in
Python floats (:func:`gate_sim.course.period_one`), the same bits without numpy's per-call cost;
the course contract is :mod:`gate_sim.course`, the reward and rules ``docs/course.md``.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np

from ..core import noise, spec
from ..core.course_file import VIRTUAL_GATE_DISTANCE_M
from ..core.course_obs import obs_layout_names, observe_one
from ..core.course_rules import COURSE_RULES, course_tables, period_tables
from ..core.course_source import parse_course_arg
from ..core.episode import check_action, check_state, episode_init
from ..core.plant import FIRST_ORDER, SECOND_ORDER, Plant, plant_draws
from ..core.reward import NONE, TIMEOUT
from ..core.sim_config import SimConfig
from ..core.sim_step import CommandDelay, EpisodeNoise, advance_period


def course_observation_space(layout_dim, extent_m):
    """Box of a course observation: positions within the largest volume diagonal plus two
    virtual-gate distances and 1 m, yaw in [-pi, pi], velocities within twice the command
    limits (the gate-frame clamp rotated into another gate's frame stays inside)."""
    p = float(extent_m) + 2.0 * VIRTUAL_GATE_DISTANCE_M + 1.0
    high_v = 2.0 * spec.ACTION_SCALE
    low = [-p, -p, -p, -np.pi] + list(-high_v)
    high = [p, p, p, np.pi] + list(high_v)
    for _ in range((int(layout_dim) - 8) // 4):  # the next gate's pose, the passed gate's
        low += [-p, -p, -p, -np.pi]
        high += [p, p, p, np.pi]
    return gym.spaces.Box(np.array(low, np.float32), np.array(high, np.float32),
                          dtype=np.float32)


class GateCourseEnv(gym.Env):
    """One drone on a course.

    :param course: a :class:`gate_sim.core.course_file.Course`, a shipped name, a YAML path,
        ``"random:N"`` (a new random course per reset, drawn from ``np_random``) or ``"paper"``.
    :param observation: ``"gate"`` (8 values), ``"gate+next"`` (12) or ``"gate+next+passed"``
        (16).
    :param stochastic: the paper's stochastic model; ignored when ``config`` is given.
    :param config: a :class:`gate_sim.config.SimConfig`; keyword ``overrides`` apply on top;
        ``max_episode_steps`` is the limit of steps without passing the target (timeout).
    :param progress_weight: reward progress weight, 1/m (default ``rules.progress_weight``).
    :param rules: :class:`gate_sim.course.Rules` (pass rule, penalties, starts, outcome names).

    ``reset(options={"course": ..., "state": [8 values]})``: the course source from now on, and
    a start state in the course frame (else the course's start at rest, or a draw over the start
    region). ``info``: ``target``, ``gates_passed``, ``n_gates``, ``course`` (name), ``passed``
    (a gate passed in this step); ``outcome`` (a ``rules.outcome_names`` name) and ``tau`` on the
    last step; at a reset also ``tau``, ``latency_steps`` and, with the second plant configured
    (``SimConfig.plant*``, docs/plant.md), ``plant`` (this episode's kind).
    """

    metadata = {"render_modes": []}

    def __init__(self, course="random:5", observation="gate", stochastic=False, config=None,
                 progress_weight=None, render_mode=None, rules=COURSE_RULES,
                 **overrides):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError("render_mode must be one of %s, got %r"
                             % (self.metadata["render_modes"], render_mode))
        self.render_mode = render_mode
        if config is None:
            config = SimConfig(stochastic=bool(stochastic))
        self.config = cfg = SimConfig.from_dict(overrides, base=config) if overrides else config
        self.rules = rules
        self.layout = observation
        self.obs_names = obs_layout_names(observation)
        self.progress_weight = float(rules.progress_weight if progress_weight is None
                                     else progress_weight)
        self._source = parse_course_arg(course, config=cfg)
        self._extent = self._source.max_extent_m
        self.observation_space = course_observation_space(len(self.obs_names), self._extent)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (spec.ACTION_DIM,), np.float32)
        self._state = np.zeros(spec.STATE_DIM)
        self._prev_cmd = np.zeros(4)
        self._a = self._b = self._tau = np.zeros(4)
        self._delay = CommandDelay(cfg.latency_steps_max)
        self._latency = 0
        #: the second plant's state (SimConfig.plant*), None: the paper's plant
        self._plant = Plant(cfg.ts_s) if cfg.plant_active else None
        self._noise = None
        self._course = None
        #: gates off their survey (SimConfig.gate_offsets): the offsets, the surveyed course (the
        #: rules fly ``_course``, the real one) and whether the target was revealed
        self._offsets = cfg.gate_survey
        self._survey = None
        self._revealed = False
        self._steps = self._since = self._target = self._passed = 0
        self._over = True  # until the first reset

    def _info(self, passed=None):
        """The per-step ``info`` entries (``passed``: this step's, None at a reset)."""
        info = {"target": self._target, "gates_passed": self._passed,
                "n_gates": self._n_gates, "course": self._course.name}
        if passed is not None:
            info["passed"] = bool(passed)
        return info

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        cfg = self.config
        options = options or {}
        states = options.get("state")
        if states is not None:  # refuse before touching np_random, so a bad call changes nothing
            states = check_state(states, 1)
        if options.get("course") is not None:
            src = parse_course_arg(options["course"], config=cfg)
            if src.max_extent_m > self._extent + 1e-9:
                raise ValueError(
                    "options['course']: its flight volume (diagonal %.1f m) is larger than the "
                    "one this env's observation space was made for (%.1f m); make a new env"
                    % (src.max_extent_m, self._extent))
            self._source = src
        self._course = course = self._source.draw(self.np_random)  # course first, then the key
        key = np.array([noise.key_from_generator(self.np_random)], dtype=np.uint64)
        if self._offsets is not None:  # then the real gates (the course file is the survey)
            self._survey, self._revealed = course, False
            self._passed_seen = True  # the start gate is where the drone starts from
            self._course = course = self._offsets.draw(course, self.np_random)
        self._tab = course_tables(course)
        self._n_gates = int(course.n_gates)
        if states is None and not self.rules.random_start:
            states = course.start_state()[None, :]
        s, a, b, tau, latency = episode_init(cfg, key, states)
        self._state = s[0]
        self._prev_cmd = self._state[4:8].copy()  # steady state at reset
        self._a, self._b, self._tau = a[0], b[0], tau[0]
        self._latency = int(latency[0])
        self._delay.start(self._latency, self._prev_cmd)
        if self._plant is not None:
            self._plant.start(plant_draws(cfg, key), a, b, s[:, 4:8])
        self._noise = EpisodeNoise(cfg, key[0]) if cfg.stochastic else None
        self._steps = self._since = self._target = self._passed = 0
        self._over = False
        self._on_reset()
        info = self._info()
        info.update(tau=self._tau.copy(), latency_steps=self._latency)
        if self._plant is not None:
            info["plant"] = SECOND_ORDER if self._plant.second else FIRST_ORDER
        return self._observe(), info

    def _observe(self, frame=None):
        """The observation (:func:`gate_sim.course.observe_one`), float32; ``frame``: its first
        five values, if at hand (:func:`gate_sim.core.course_rules.period_tables`); with the
        second plant's old velocity estimate, its velocities."""
        st, p = self._state, self._plant
        course = passed_course = self._course
        if self._offsets is not None:  # the surveyed target until it is revealed
            if not self._revealed and self._target < self._n_gates:
                g = course.gate(self._target)
                self._revealed = (
                    (st[0] - g.x) ** 2 + (st[1] - g.y) ** 2 + (st[2] - g.z) ** 2
                    <= self._offsets.reveal_m ** 2)
            if not self._revealed:
                course, frame = self._survey, None
            if not self._passed_seen:
                passed_course = self._survey
        if p is not None and p.vel_delay:
            st = st.copy()
            st[4:8] = p.v_est
            frame = None
        return observe_one(course, st, self._target, self.layout, frame,
                           passed_course).astype(np.float32)

    def step(self, action):
        if self._over:
            raise RuntimeError(
                "the episode has ended (terminated or truncated): call reset() first")
        act = check_action(action)
        cfg = self.config
        k = self._steps = self._steps + 1
        vn, kick = (None, None) if self._noise is None else self._noise.at(k)
        st = self._state
        x0, y0, z0 = float(st[0]), float(st[1]), float(st[2])
        _, _, _, _, c, s = self._tab[0][self._target]
        cmd = spec.scale_action(act)  # in the target gate's frame, rotated into the course's
        cx, cy = float(cmd[0]), float(cmd[1])
        cmd[0], cmd[1] = c * cx - s * cy, s * cx + c * cy
        advance_period(st, self._prev_cmd, self._a, self._b, cmd, cfg.ts_s, self._delay, vn,
                       kick, None, self._plant)
        reward, outcome, passed, frame = period_tables(self._tab, x0, y0, z0, st, self._target,
                                                       self.rules, self.progress_weight)
        self._since = 0 if passed else self._since + 1
        self._target += passed
        if passed:
            self._passed_seen = self._revealed  # the passed gate, as last observed
            self._revealed = False  # the new target: surveyed until seen
        self._passed += passed
        if outcome == NONE and self._since >= cfg.max_episode_steps:
            outcome = TIMEOUT
        terminated = outcome != NONE and outcome != TIMEOUT
        truncated = outcome == TIMEOUT
        info = self._info(passed)
        if terminated or truncated:
            self._over = True
            info["outcome"] = self.rules.outcome_names[outcome]
            info["tau"] = self._tau.copy()
        self._on_step()
        obs = self._observe(None if passed else frame)  # a pass changes the target frame
        return obs, float(reward), bool(terminated), bool(truncated), info

    def _on_reset(self):
        """Hook after a reset (rendering)."""

    def _on_step(self):
        """Hook after a step (rendering)."""

    @property
    def world_state(self):
        """Copy of the current float64 state in the course frame (world ENU on a course)
        ``[x, y, z, yaw, vx, vy, vz, yaw_rate]``."""
        return self._state.copy()

    state = world_state

    @property
    def plant(self):
        """The :class:`gate_sim.core.plant.Plant` of the episode (its coefficients, ``second``,
        ``zeta``, ``omega_n``, ``accel_limit``), None for the paper's plant."""
        return self._plant

    @property
    def course(self):
        """The current episode's :class:`gate_sim.core.course_file.Course` (with the gates off
        their survey: the real gates, the ones the rules judge)."""
        return self._course

    @property
    def survey_course(self):
        """The course as surveyed (the course file's; without gate offsets :attr:`course`)."""
        return self._course if self._offsets is None else self._survey

    @property
    def target(self):
        return self._target

    @property
    def gates_passed(self):
        return self._passed


# -- action repeat for one gymnasium env (was gate_sim.course_env) ------------------------------
def check_repeat(repeat):
    """``repeat`` as an int >= 1, else ValueError."""
    if isinstance(repeat, bool) or int(repeat) != repeat or int(repeat) < 1:
        raise ValueError("repeat must be an integer >= 1, got %r" % (repeat,))
    return int(repeat)


def step_repeated(env, action, repeat, on_step=None):
    """Step ``env`` with ``action`` up to ``repeat`` times, stopping when the episode ends.

    :param on_step: optional ``on_step(obs, reward, terminated, truncated, info)`` after every
        period (e.g. to take a frame).
    :return: ``(obs, total_reward, terminated, truncated, info, periods)`` of the last period.
    """
    total = 0.0
    periods = 0
    for _ in range(check_repeat(repeat)):
        obs, reward, terminated, truncated, info = env.step(action)
        total += reward
        periods += 1
        if on_step is not None:
            on_step(obs, reward, terminated, truncated, info)
        if terminated or truncated:
            break
    return obs, total, terminated, truncated, info, periods
