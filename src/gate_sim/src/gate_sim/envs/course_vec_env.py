"""N drones on courses stepped in one numpy call (no gymnasium or ROS needed): the one vectorised
env of the gate task. The paper's single gate is the one-gate course ``"paper"`` with
:data:`gate_sim.course.PAPER_RULES` (:class:`gate_sim.course_vec_env.VecGateFlight` configures it).

gymnasium's vector conventions with "same-step" autoreset: a finished drone's
``info["final_observation"][i]``, ``info["outcome"][i]``, ``done_index``, ``episode_return``,
``episode_length``; ``autoreset=False`` freezes it (reward 0, outcome "none") until ``reset``.
Physics in the course frame (the paper's lag per axis, :func:`gate_sim.sim_step.advance_period`),
actions in the target gate's frame, the rules, observation and reward of :mod:`gate_sim.course`.
For the same seeds and actions drone ``i`` follows exactly a
:class:`gate_sim.envs.course_env.GateCourseEnv` reset with seed ``seeds[i]``. docs/course.md.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from ..core import noise, spec
from ..core.course_file import CourseError
from ..core.course_obs import obs_layout_names, observe_columns, passed_columns, step_reward
from ..core.course_rules import (
    COURSE_RULES,
    PAPER_RULES,
    CourseBatch,
    _to_frame,
    events_columns,
    period_tables,
)
from ..core.course_source import parse_course_arg
from ..core.episode import check_action, check_state, episode_init
from ..core.plant import Plant, plant_draws
from ..core.reward import NONE, TIMEOUT, apply_timeout
from ..core.sim_config import SimConfig
from ..core.sim_step import CommandDelay, advance_period, batch_noise
from ..core.spec import wrap_angle

#: Up to this many drones the rules run drone by drone in Python floats (the same bits).
SCALAR_MAX_DRONES = 4


def _frame(S, T):
    """(5, k) target-frame ``[x, y, z, yaw, vx]`` of world states ``S`` (8, k) with targets ``T``
    (6, k) (:func:`gate_sim.core.course_obs.observe_columns`' operations)."""
    F = np.empty((5, S.shape[1]))
    F[0], F[1], F[2] = _to_frame(S[0], S[1], S[2], T[0], T[1], T[2], T[4], T[5])
    F[3] = wrap_angle(S[3] - T[3])
    F[4] = T[4] * S[4] + T[5] * S[5]
    return F


class VecGateCourse:
    """Vectorised course task: ``num_envs`` independent drones, each on its own course.

    :param num_envs: number of drones N.
    :param course: where each episode's course comes from: a :class:`gate_sim.course.Course`,
        a shipped name, a YAML path, ``"random:N"`` (a new random N-gate course per episode,
        drawn from the drone's generator) or ``"paper"``; or a list of ``num_envs`` of those.
    :param observation: ``"gate"`` (8 values), ``"gate+next"`` (12) or ``"gate+next+passed"``
        (16), :data:`OBS_LAYOUTS`.
    :param stochastic: the paper's stochastic model (ignored if ``config`` is given).
    :param config: a :class:`SimConfig` (its ``bounds_m`` / ``start_region`` are used by the
        ``"paper"`` course only); ``overrides`` apply on top. ``max_episode_steps`` is the limit
        of periods without passing the target gate (timeout).
    :param autoreset: reset finished drones in the same step; False freezes them until reset.
    :param progress_weight: the reward's progress weight, 1/m (:func:`course.step_reward`;
        default ``rules.progress_weight``).
    :param rules: :class:`gate_sim.course.Rules` (pass rule, penalties, starts, outcome names).

    The state is stored component-first, (8, N); :attr:`world_state` is an (N, 8) view.
    """

    def __init__(self, num_envs, course="random:5", observation="gate", stochastic=False,
                 config=None, autoreset=True, progress_weight=None,
                 rules=COURSE_RULES, **overrides):
        if int(num_envs) < 1:
            raise ValueError("num_envs must be >= 1, got %r" % (num_envs,))
        if config is None:
            config = SimConfig(stochastic=bool(stochastic))
        self.config = SimConfig.from_dict(overrides, base=config) if overrides else config
        self.num_envs = n = int(num_envs)
        self.autoreset = bool(autoreset)
        self.rules = rules
        self._S = np.zeros((spec.STATE_DIM, n))
        self._prev = np.zeros((4, n))
        self._a = np.zeros((4, n))
        self._b = np.zeros((4, n))
        self._tau = np.zeros((4, n))
        self._cmd = np.zeros((4, n))
        self._delay = CommandDelay(self.config.latency_steps_max, n)
        #: the second plant's state (SimConfig.plant*), None: the paper's plant
        self._plant = Plant(self.config.ts_s, n) if self.config.plant_active else None
        self.keys = np.zeros(n, dtype=np.uint64)
        self.steps = np.zeros(n, dtype=np.int64)
        self.episode_return = np.zeros(n)
        self.active = np.ones(n, dtype=bool)
        self._scale = spec.ACTION_SCALE.reshape(4, 1)
        self._rngs = [np.random.default_rng() for _ in range(n)]
        self._needs_reset = True
        self.layout = observation
        self.obs_names = obs_layout_names(observation)
        self.obs_dim = len(self.obs_names)
        self.progress_weight = float(rules.progress_weight if progress_weight is None
                                     else progress_weight)
        self._sources = self._parse_sources(course)
        self._wcmd = np.zeros((4, n))
        self.steps_since_pass = np.zeros(n, dtype=np.int64)
        self.target = np.zeros(n, dtype=np.int64)
        self.gates_passed = np.zeros(n, dtype=np.int64)
        self._passed_now = np.zeros(n, dtype=np.int64)  # gates passed in the current step call
        self._batch = None
        self._T = np.zeros((6, n))  # the targets' x, y, z, yaw, cos, sin (CourseBatch.t)
        # the target-frame [x, y, z, yaw, vx] after the last period (None: to compute)
        self._F = None
        self._w_ok = False  # _wcmd holds the command rotated with the current targets
        #: gates off their survey (SimConfig.gate_offsets): the rules fly ``_batch`` (the real
        #: gates), the observation ``_survey``'s target until it is revealed
        self._offsets = self.config.gate_survey
        self._survey = None
        self._revealed = np.zeros(n, dtype=bool)
        #: the passed gate was seen (its real pose observed; else the survey's)
        self._passed_seen = np.zeros(n, dtype=bool)

    # (N, .) views of the component-first arrays
    world_state = property(lambda self: self._S.T,
                           doc="(N, 8) course-frame states [x, y, z, yaw, vx, vy, vz, yaw_rate] "
                               "(a view; world ENU on a course, the gate frame on the paper's).")
    state = property(lambda self: self._S.T, doc="Alias of :attr:`world_state`.")
    tau = property(lambda self: self._tau.T, doc="(N, 4) response times of the episodes, s.")
    a = property(lambda self: self._a.T, doc="(N, 4) Tustin a coefficients.")
    b = property(lambda self: self._b.T, doc="(N, 4) Tustin b coefficients.")
    prev_cmd = property(lambda self: self._prev.T,
                        doc="(N, 4) previous SI commands in the course frame.")
    latency = property(lambda self: self._delay.latency.copy(),
                       doc="(N,) command latency, periods.")
    plant = property(lambda self: self._plant,
                     doc="The :class:`gate_sim.core.plant.Plant` of the N drones (per-drone "
                         "``second``, ``zeta``, ``omega_n``, ``accel_limit``), None for the "
                         "paper's plant (docs/plant.md).")

    @property
    def target_table(self):
        """(6, N) the targets' ``x, y, z, yaw, cos, sin`` in the course frame (a read-only view;
        the rotation :meth:`step` turns each drone's action with)."""
        v = self._T.view()
        v.flags.writeable = False
        return v

    @property
    def courses(self):
        """The N drones' current courses (list of :class:`gate_sim.core.course_file.Course`)."""
        if self._batch is None:
            raise RuntimeError("call reset() first")
        return list(self._batch.courses)

    @property
    def max_extent_m(self):
        """Largest flight-volume diagonal any drone's course can have, m."""
        return max(s.max_extent_m for s in self._sources)

    def gate_state(self):
        """(N, 8) float64 states in each drone's target-gate frame (the observation's first 8)."""
        return observe_columns(self._batch, self._S, self.target, "gate", tuple(self._T))

    def seed_list(self, seed):
        """Per-drone seeds: an int ``s`` gives ``s, s+1, ...``; a sequence is taken as is."""
        if seed is None:
            return [None] * self.num_envs
        if np.ndim(seed) == 0:
            return [int(seed) + i for i in range(self.num_envs)]
        seeds = [int(s) for s in seed]
        if len(seeds) != self.num_envs:
            raise ValueError("seed must have %d entries, got %d" % (self.num_envs, len(seeds)))
        return seeds

    # ------------------------------------------------------------------------------------
    def _parse_sources(self, course):
        if isinstance(course, (list, tuple)):
            if len(course) != self.num_envs:
                raise CourseError("course list must have %d entries (one per drone), got %d"
                                  % (self.num_envs, len(course)))
            return [parse_course_arg(c, config=self.config) for c in course]
        src = parse_course_arg(course, config=self.config)
        return [src] * self.num_envs

    def reset(self, seed=None, options=None):
        """Reset all drones. ``options["course"]`` sets the course source(s) from now on (as the
        constructor's ``course``); ``options["state"]`` gives (N, 8) start states in the course
        frame (else each course's start, at rest, or a draw over the start region)."""
        options = options or {}
        states = options.get("state")  # checked before anything touches the generators
        states = None if states is None else check_state(states, self.num_envs)
        if options.get("course") is not None:
            self._sources = self._parse_sources(options["course"])
        if seed is not None or self._needs_reset:
            self._rngs = [np.random.default_rng(s) for s in self.seed_list(seed)]
        self._begin(np.arange(self.num_envs), states, first=True)
        self.active[:] = True
        self._needs_reset = False
        return self._observation(), {}

    def set_start_region(self, region):
        """Draw the next episodes' starts from ``region`` (rows x, y, z, yaw; columns min, max;
        inside ``bounds_m``) instead of the config's ``start_region``: the trainer's start-region
        curriculum (:mod:`gate_td3.curriculum`). Episodes under way are unchanged.

        :raises ValueError: a bad region (SimConfig's message), or rules whose starts are the
            course's own (only the paper's single gate draws its starts).
        """
        if not self.rules.random_start:
            raise ValueError("a start region needs the single gate's rules (random starts); a "
                             "course starts at its own start pose")
        rows = tuple(tuple(float(v) for v in r) for r in np.asarray(region, dtype=np.float64))
        self.config = dataclasses.replace(self.config, start_region=rows)

    def reset_drones(self, idx, seeds=None, states=None, course=None):
        """New episodes for drones ``idx`` only (the others go on), as the same-step autoreset
        starts them: each drone's generator goes on, or starts again from ``seeds[k]`` (an int;
        None: goes on), so that seed ``s + i`` for drone ``i`` gives what ``reset(seed=s)``
        gives. ``states``: (k, 8) course-frame start states (else each course's start);
        ``course``: a course source for these drones from now on. A frozen drone
        (``autoreset=False``) is live again.

        :return: (k, D) float32 observations of the new episodes.
        """
        if self._needs_reset:
            raise RuntimeError("call reset() before reset_drones()")
        idx = np.asarray(idx, dtype=np.int64).reshape(-1)
        if idx.size == 0 or idx.min() < 0 or idx.max() >= self.num_envs:
            raise ValueError("drone indices must be in [0, %d), got %s"
                             % (self.num_envs, idx.tolist()))
        states = None if states is None else check_state(states, idx.size)
        if seeds is not None and len(seeds) != idx.size:
            raise ValueError("seeds must have %d entries, got %d" % (idx.size, len(seeds)))
        if course is not None:
            src = parse_course_arg(course, config=self.config)
            sources = list(self._sources)
            for i in idx:
                sources[i] = src
            self._sources = sources
        for k, i in enumerate(idx):
            if seeds is not None and seeds[k] is not None:
                self._rngs[i] = np.random.default_rng(int(seeds[k]))
        obs = self._begin(idx, states)
        self.active[idx] = True
        return obs

    def _begin(self, idx, states=None, first=False):
        """Episode start of drones ``idx``: course first, then the episode key, from each drone's
        generator; state, lag, delay, counters. Returns the rows' observations (not on
        ``first``)."""
        courses, keys = [], []
        for i in idx:
            courses.append(self._sources[i].draw(self._rngs[i]))
            keys.append(noise.key_from_generator(self._rngs[i]))
        keys = np.array(keys, dtype=np.uint64)
        if self._offsets is not None:  # then the real gates (the course file is the survey)
            survey = courses
            courses = [self._offsets.draw(c, self._rngs[i]) for i, c in zip(idx, survey)]
            self._revealed[idx] = False
            self._passed_seen[idx] = True  # the start gate is where the drone starts from
            if first:
                self._survey = CourseBatch(survey)
            else:
                for i, c in zip(idx, survey):
                    if self._survey.courses[i] is not c:
                        self._survey.set(i, c)
        if first:
            self._batch = CourseBatch(courses)
        else:
            for i, c in zip(idx, courses):
                if self._batch.courses[i] is not c:  # a fixed course stays set
                    self._batch.set(i, c)
        if states is None and not self.rules.random_start:
            states = np.stack([c.start_state() for c in courses])
        s, a, b, tau, latency = episode_init(self.config, keys, states)
        self._S[:, idx] = s.T
        self._prev[:, idx] = s[:, 4:8].T  # steady state: previous command = initial velocity
        self._a[:, idx], self._b[:, idx], self._tau[:, idx] = a.T, b.T, tau.T
        self._delay.start(latency, s[:, 4:8].T, idx)
        if self._plant is not None:
            self._plant.start(plant_draws(self.config, keys), a, b, s[:, 4:8], idx)
        self.keys[idx] = keys
        self.steps[idx] = 0
        self.episode_return[idx] = 0.0
        self.steps_since_pass[idx] = 0
        self.target[idx] = 0
        self.gates_passed[idx] = 0
        if first:
            self._T[:] = self._batch.target_table(self.target)
            self._F = None
            return None
        # the new episodes' rows of the target table and target frame
        T = self._T[:, idx] = self._batch.target_table(self.target[idx], idx)
        S = self._S[:, idx]
        F = _frame(S, T)
        if self._F is not None:
            for full, rows in zip(self._F, F):
                full[idx] = rows
        if self._offsets is not None:
            return self._observation(idx)
        return self._assemble(F, S, T, idx)

    def _retarget(self, rows):
        """Refresh the target table and target frame of drones ``rows`` (new targets)."""
        self._passed_seen[rows] = self._revealed[rows]  # the passed gate, as last observed
        self._revealed[rows] = False  # a new target: surveyed until seen
        T = self._T[:, rows] = self._batch.target_table(self.target[rows], rows)
        for full, part in zip(self._F, _frame(self._S[:, rows], T)):
            full[rows] = part
        self._w_ok = False

    def _assemble(self, F, S, T, rows=None):
        """(k, D) float32 observations from the target frame ``F`` (5, k), the states ``S`` and
        targets ``T`` of drones ``rows`` (None: all; :func:`gate_sim.course.observe_columns`'s
        values)."""
        out = np.empty((S.shape[1], self.obs_dim), dtype=np.float32)
        out[:, 0], out[:, 1], out[:, 2], out[:, 3], out[:, 4] = F
        out[:, 5] = T[4] * S[5] - T[5] * S[4]  # (== -s * vx + c * vy, the same bits)
        out[:, 6] = S[6]
        out[:, 7] = S[7]
        if self.obs_dim > 8:
            b = self._batch
            r = b.rows if rows is None else rows
            tgt = self.target if rows is None else self.target[rows]
            out[:, 8:12] = b.nxt[r, tgt]
            if self.obs_dim > 12:
                out[:, 12], out[:, 13], out[:, 14], out[:, 15] = passed_columns(
                    S, b.pas[:, r, tgt], T[3])
        return out

    def _observation(self, rows=None):
        """(N, D) float32 observations, from the target frame the last period computed (with
        the second plant's old velocity estimate: its velocities; with the gates off their
        survey: the surveyed target until revealed). ``rows``: only those drones' (k, D)."""
        if self._F is None:
            self._F = list(_frame(self._S, self._T))
        if self._offsets is None:
            out = self._assemble(self._F, self._S, self._T)
            T_obs = self._T
        else:
            out, T_obs = self._survey_observation()
        p = self._plant
        if p is not None and p.any_vel_delay:
            cols = p.delay_cols  # observe_columns' velocity rows, on the estimate
            V, T = p.v_est[:, cols], T_obs[:, cols]
            out[cols, 4] = T[4] * V[0] + T[5] * V[1]
            out[cols, 5] = T[4] * V[1] - T[5] * V[0]
            out[cols, 6] = V[2]
            out[cols, 7] = V[3]
        return out if rows is None else out[rows]

    def _survey_observation(self):
        """``(observations (N, D), their target table)`` with the gates off their survey: a
        drone's target is the surveyed gate until the drone has come within ``gate_reveal_m`` of
        the real one (then the real one until the target changes)."""
        S, T = self._S, self._T
        d2 = (S[0] - T[0]) ** 2 + (S[1] - T[1]) ** 2 + (S[2] - T[2]) ** 2
        self._revealed |= d2 <= self._offsets.reveal_m ** 2
        hidden = np.flatnonzero(~self._revealed)
        if hidden.size == 0:
            out = self._assemble(self._F, S, T)
            if self.obs_dim > 12:
                self._survey_passed(out, S, T)
            return out, T
        T_obs = T.copy()
        T_obs[:, hidden] = self._survey.target_table(self.target[hidden], hidden)
        out = self._assemble(list(_frame(S, T_obs)), S, T_obs)
        if self.obs_dim > 8:  # the next gate as the survey has it, in the surveyed target's frame
            out[hidden, 8:12] = self._survey.nxt[hidden, self.target[hidden]]
        if self.obs_dim > 12:
            self._survey_passed(out, S, T_obs)
        return out, T_obs

    def _survey_passed(self, out, S, T_obs):
        """The ``passed_*`` values of the drones whose passed gate was never seen: the survey's."""
        unseen = np.flatnonzero(~self._passed_seen)
        if unseen.size:
            P = self._survey.pas[:, unseen, self.target[unseen]]
            out[unseen, 12], out[unseen, 13], out[unseen, 14], out[unseen, 15] = passed_columns(
                S[:, unseen], P, T_obs[3, unseen])

    def _rules_columns(self):
        """The period's rules and reward for all drones, vectorised (:func:`events_columns`,
        :func:`step_reward`); sets the target frame after the period."""
        rules, S, T = self.rules, self._S, self._T
        ev = events_columns(self._batch, None, None, None, S[0], S[1], S[2], self.target,
                            rules.pass_rule == "overlap", tuple(T), self._F[0:3], S[0:3])
        outcome, passed = ev["outcome"], ev["passed"]
        xa, ya, za = ev["before"]
        xb, yb, zb = ev["after"]
        yaw = wrap_angle(S[3] - T[3])
        vx = T[4] * S[4] + T[5] * S[5]
        sq = ev["after_xyz"] * ev["after_xyz"]
        d2 = sq[0] + sq[1]  # (x * x + y * y) + z * z: the same bits
        d2 += sq[2]
        progress = 0.0
        if self.progress_weight:
            progress = np.sqrt(xa * xa + ya * ya + za * za) - np.sqrt(d2)
        additive = (ev["crash"], ev["ground"], ev["oob"]) if rules.additive_penalties else None
        reward = step_reward(xb, yb, zb, yaw, vx, progress, passed, ev["cross_y"], ev["cross_z"],
                             outcome, self.progress_weight, additive, d2)
        self._F = [xb, yb, zb, yaw, vx]  # the target frame after the period
        return reward, outcome, passed

    def _rules_scalar(self, p0):
        """:meth:`_rules_columns` drone by drone in Python floats (:func:`period_tables`, the
        same bits), cheaper than numpy's per-call cost for a few drones; ``p0``: the (N, 3)
        course-frame positions before the period, as lists."""
        n = self.num_envs
        states, targets = self._S.T.tolist(), self.target.tolist()
        reward, passed = np.zeros(n), np.zeros(n, dtype=bool)
        outcome = np.zeros(n, dtype=np.int8)
        after = np.empty((5, n))
        for i in range(n):
            x0, y0, z0 = p0[i]
            reward[i], outcome[i], passed[i], after[:, i] = period_tables(
                self._batch.tables(i), x0, y0, z0, states[i], targets[i], self.rules,
                self.progress_weight)
        self._F = list(after)
        return reward, outcome, passed

    # ------------------------------------------------------------------------------------
    def _substep(self, cmd, live):
        """One period for all drones with gate-frame SI commands ``cmd`` (4, N), rotated into
        the course frame with each drone's current target; drones where ``live`` is False keep
        their state. Gates passed are counted into ``_passed_now``.

        :return: ``(reward (N,), outcome (N,) int8)``.
        """
        cfg = self.config
        S, T = self._S, self._T
        frozen = None if np.count_nonzero(live) == self.num_envs else ~live
        if frozen is not None:
            saved = (S[:, frozen], self._prev[:, frozen], self.steps[frozen],
                     self.steps_since_pass[frozen], self.target[frozen],
                     self.gates_passed[frozen])
            saved_plant = None if self._plant is None else self._plant.save(frozen)
        if self._F is None:
            self._F = list(_frame(S, T))
        c, s = T[4], T[5]
        w = self._wcmd  # frames.gate_command_to_world, vectorised, with the current targets
        if not self._w_ok:  # (rows 2, 3: step() copies them)
            w[0] = c * cmd[0] - s * cmd[1]
            w[1] = s * cmd[0] + c * cmd[1]
            self._w_ok = True
        self.steps += 1
        self.steps_since_pass += 1
        vn, kick, kick_cols = batch_noise(cfg, self.keys, self.steps)
        scalar = self.num_envs <= SCALAR_MAX_DRONES
        p0 = S[0:3].T.tolist() if scalar else None
        advance_period(S, self._prev, self._a, self._b, w, cfg.ts_s, self._delay, vn, kick,
                       kick_cols, self._plant)
        if scalar:
            reward, outcome, passed = self._rules_scalar(p0)
        else:
            reward, outcome, passed = self._rules_columns()
        if np.count_nonzero(passed):
            self.target += passed
            self.gates_passed += passed
            self.steps_since_pass[passed] = 0
            self._passed_now += passed
            self._retarget(np.flatnonzero(passed))
        if self._offsets is not None:  # revealed after any period, as the single env sees it
            T = self._T
            self._revealed |= ((S[0] - T[0]) ** 2 + (S[1] - T[1]) ** 2 + (S[2] - T[2]) ** 2
                               <= self._offsets.reveal_m ** 2)
        apply_timeout(outcome, self.steps_since_pass, cfg.max_episode_steps)
        if frozen is not None:
            (S[:, frozen], self._prev[:, frozen], self.steps[frozen],
             self.steps_since_pass[frozen], self.target[frozen],
             self.gates_passed[frozen]) = saved
            if saved_plant is not None:
                self._plant.restore(frozen, saved_plant)
            reward[frozen] = 0.0
            outcome[frozen] = NONE
            self._passed_now[frozen] -= passed[frozen]
            self._T[:] = self._batch.target_table(self.target)
            self._F, self._w_ok = None, False
        return reward, outcome

    def step(self, actions, repeat=1):
        """Step all drones with normalised gate-frame actions of shape (N, 4).

        Each action is clipped to [-1, 1] and scaled (:data:`spec.ACTION_SCALE`): an SI command
        in the frame of the drone's target gate, held for ``repeat`` periods and rotated into the
        course frame each period with the then current target (as repeating the action on
        :class:`GateCourseEnv`; rewards add up; a drone whose episode ends part-way is frozen
        for the rest of the call, so each returned transition belongs to one episode).

        :return: ``obs, reward, terminated, truncated, info``: ``info["outcome"]`` (N,) codes
            (names: ``rules.outcome_names``), ``"target"`` and ``"gates_passed"`` (N,) (for a
            finished drone: of the episode that ended), ``"passed"`` (N,) gates passed in this
            call; when a drone's episode ended also ``final_observation``, ``episode_return``,
            ``episode_length`` (periods) and ``done_index``.
        """
        if self._needs_reset:
            raise RuntimeError("call reset() before step()")
        act = check_action(actions, self.num_envs)
        if int(repeat) < 1:
            raise ValueError("repeat must be >= 1, got %r" % (repeat,))
        self._passed_now = np.zeros(self.num_envs, dtype=np.int64)
        cmd = self._cmd
        np.minimum(act.T, 1.0, out=cmd)  # np.clip(act.T, -1, 1), without its overhead
        np.maximum(cmd, -1.0, out=cmd)
        cmd *= self._scale  # spec.scale_action, component-first
        self._wcmd[2:4] = cmd[2:4]  # z and yaw rate: the same in every frame
        self._w_ok = False
        live = self.active.copy()
        total, outcome = self._substep(cmd, live)  # the first period: its reward and outcome
        for _ in range(int(repeat) - 1):  # a drone whose episode ended is frozen from then on
            live &= outcome == NONE
            if not np.count_nonzero(live):
                break
            r, out = self._substep(cmd, live)
            total += r
            outcome = np.where(live, out, outcome)
        done = outcome != NONE
        truncated = outcome == TIMEOUT
        terminated = done ^ truncated  # reward.episode_end's split
        self.episode_return += total
        obs = self._observation()
        info = {"outcome": outcome, "target": self.target.copy(),
                "gates_passed": self.gates_passed.copy(), "passed": self._passed_now}
        if np.count_nonzero(done):
            idx = np.flatnonzero(done)
            info["final_observation"] = obs.copy()
            info["episode_return"] = self.episode_return.copy()
            info["episode_length"] = self.steps.copy()
            info["done_index"] = idx
            if self.autoreset:
                obs[idx] = self._begin(idx)
            else:
                self.active[idx] = False
        return obs, total, terminated, truncated, info


# -- the paper's gate task for N drones (was gate_sim.vec_env) ---------------------------------
# The paper's gate task for N drones: :class:`gate_sim.envs.course_vec_env.VecGateCourse` on the
# one-gate course ``"paper"`` (the gate frame, :func:`gate_sim.core.course_file.paper_course`) with
# :data:`gate_sim.course.PAPER_RULES`. For the same seeds and actions drone ``i`` follows exactly
# the trajectory of a :class:`gate_sim.envs.env.GateFlightEnv` reset with seed ``seeds[i]``.

class VecGateFlight(VecGateCourse):
    """Vectorised gate task: ``num_envs`` independent drones in the gate frame (:attr:`state`).

    :param num_envs: number of drones N.
    :param stochastic: the paper's stochastic model (ignored if ``config`` is given).
    :param config: a :class:`SimConfig` (its ``bounds_m`` and ``start_region`` make the course);
        ``overrides`` are applied on top.
    :param autoreset: reset finished drones in the same step (see
        :class:`~gate_sim.envs.course_vec_env.VecGateCourse`).
    """

    def __init__(self, num_envs, stochastic=False, config=None, autoreset=True, **overrides):
        super().__init__(num_envs, course="paper", observation="gate", stochastic=stochastic,
                         config=config, autoreset=autoreset, rules=PAPER_RULES, **overrides)
