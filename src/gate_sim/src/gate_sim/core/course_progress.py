"""One drone judged along a course from world positions (CourseProgress: the nodes and the
flight node) and Algorithm 1's outcome of a state on the paper's gate (reward_outcome,
reward_outcome_batch, reward_outcome_columns) (numpy).

Split out of ``gate_sim.course`` (issue 18; docs/layout.md).
"""
from __future__ import annotations

import numpy as np

from . import spec
from .course_file import Course, _paper, load_course
from .course_obs import observe_columns, step_reward
from .course_rules import COURSE_OUTCOMES, PAPER_RULES, events_columns, period_one
from .reward import NONE, TIMEOUT


def reward_outcome(x, y, z, yaw, vx, bounds=spec.BOUNDS_M):
    """Reward and outcome code of one step for one drone (Algorithm 1) on the gate-frame state
    after the step: :func:`period_one` on the paper's course with :data:`PAPER_RULES`.

    :param x, y, z: gate-frame position after the step, m.
    :param yaw: gate-frame yaw, rad. :param vx: gate-frame x velocity, m/s.
    :param bounds: (3, 2) array of the drone-centre bounds, m.
    :return: ``(reward, outcome)``; outcome is a :mod:`gate_sim.core.reward` code (``NONE``: the
        episode goes on).
    """
    s = (x, y, z, yaw, vx, 0.0, 0.0, 0.0)
    r, outcome, _ = period_one(_paper(bounds), x, y, z, s, 0, PAPER_RULES)
    return r, outcome


def reward_outcome_batch(state, bounds=spec.BOUNDS_M):
    """Vectorised :func:`reward_outcome` for states of shape (N, 8).

    :return: ``(reward (N,) float64, outcome (N,) int8)``.
    """
    return reward_outcome_columns(state[:, 0], state[:, 1], state[:, 2], state[:, 3], state[:, 4],
                                  bounds)


def reward_outcome_columns(x, y, z, yaw, vx, bounds=spec.BOUNDS_M):
    """:func:`reward_outcome_batch` on separate (N,) arrays of x, y, z, yaw and vx: the
    vectorised rules (:func:`events_columns`, :func:`step_reward`) on the paper's course."""
    x, y, z = (np.asarray(v, dtype=np.float64) for v in (x, y, z))
    target = np.zeros(x.shape, dtype=np.int64)
    ev = events_columns(_paper(bounds).batch(), x, y, z, x, y, z, target, True)
    xb, yb, zb = ev["after"]
    r = step_reward(xb, yb, zb, spec.wrap_angle(np.asarray(yaw, dtype=np.float64)),
                    np.asarray(vx, dtype=np.float64), 0.0, ev["passed"], ev["cross_y"],
                    ev["cross_z"], ev["outcome"], 0.0, (ev["crash"], ev["ground"], ev["oob"]))
    return r, ev["outcome"]


class CourseProgress(object):
    """One drone's progress along a course: target gate, gates passed and the episode outcome,
    updated once per period from world positions (the nodes and the flight node).

    :param max_steps_without_pass: periods without passing the target before ``timeout``
        (default ``spec.MAX_EPISODE_STEPS``); None: no timeout.
    """

    def __init__(self, course, max_steps_without_pass=spec.MAX_EPISODE_STEPS):
        self.course = load_course(course) if not isinstance(course, Course) else course
        self.max_steps_without_pass = (None if max_steps_without_pass is None
                                       else int(max_steps_without_pass))
        self.reset()

    def reset(self):
        self.target = 0
        self.gates_passed = 0
        self.steps = 0
        self.steps_since_pass = 0
        self.outcome = NONE

    @property
    def done(self):
        return self.outcome != NONE

    @property
    def target_gate(self):
        """The target gate's pose (the virtual gate beyond the last once finished)."""
        return self.course.gate(self.target)

    def update(self, prev_pos, pos):
        """Apply one period's motion. :return: ``(outcome code, passed)``; the outcome includes
        ``TIMEOUT``. After the episode ended it raises RuntimeError (call :meth:`reset`)."""
        if self.done:
            raise RuntimeError("the course episode has ended (%s): call reset()"
                               % COURSE_OUTCOMES[self.outcome])
        p0 = np.asarray(prev_pos, dtype=np.float64).reshape(3)
        s = np.zeros(spec.STATE_DIM)
        s[0:3] = np.asarray(pos, dtype=np.float64).reshape(3)
        _, outcome, passed = period_one(self.course, float(p0[0]), float(p0[1]), float(p0[2]),
                                        s, self.target)
        self.steps += 1
        self.steps_since_pass = 0 if passed else self.steps_since_pass + 1
        if passed:
            self.target += 1
            self.gates_passed += 1
        if (outcome == NONE and self.max_steps_without_pass is not None
                and self.steps_since_pass >= self.max_steps_without_pass):
            outcome = TIMEOUT
        self.outcome = outcome
        return outcome, passed

    def observation(self, position, yaw, velocity, yaw_rate, layout="gate"):
        """The course observation (:func:`observe`) of one drone from world quantities."""
        s = np.zeros((8, 1))
        s[0:3, 0] = np.asarray(position, dtype=np.float64).reshape(3)
        s[3, 0] = float(yaw)
        s[4:7, 0] = np.asarray(velocity, dtype=np.float64).reshape(3)
        s[7, 0] = float(yaw_rate)
        return observe_columns(self.course.batch(), s, np.array([self.target]), layout)[0]
