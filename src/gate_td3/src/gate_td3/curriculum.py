"""A start-region curriculum for the single gate (issue 23's lever for ``scratch``).

Training starts near the gate, in the paper's start region shrunk towards the gate, and the
region grows linearly to the whole one over ``start_curriculum_decisions`` decisions; the
evaluations always start from the whole region. The trainer applies it to a backend with
``set_start_region`` (:meth:`gate_sim.envs.course_vec_env.VecGateCourse.set_start_region`).
docs/training.md, "scratch".
"""
from __future__ import annotations

import numpy as np

from gate_sim.core import spec


class StartCurriculum:
    """The training start region after ``d`` decisions.

    The region is scaled by ``s(d) = s0 + (1 - s0) min(1, d / decisions)`` about the gate (the
    gate frame's origin, yaw 0): row ``[lo, hi]`` becomes ``[s lo, s hi]``. So the first starts
    are ``s0`` of the way out from the gate, where random actions pass it now and then.

    :param region: the whole start region, (4, 2) rows x, y, z (m), yaw (rad); columns min, max;
        x below 0 (in front of the gate).
    :param scale0: ``s0`` in (0, 1], the region's scale at the first decision; its starts must be
        clear of the gate (x below ``-GATE_PASSED_X_M``).
    :param decisions: decisions (all drones) until the region is whole, > 0.
    """

    def __init__(self, region, scale0, decisions):
        self.region = np.asarray(region, dtype=np.float64).reshape(4, 2)
        if not 0.0 < float(scale0) <= 1.0:
            raise ValueError("start_curriculum_scale must be in (0, 1], got %r" % (scale0,))
        if int(decisions) <= 0:
            raise ValueError("start_curriculum_decisions must be > 0, got %r" % (decisions,))
        if not scale0 * self.region[0, 1] < -spec.GATE_PASSED_X_M:
            raise ValueError(
                "start_curriculum_scale %r puts the first starts at x up to %.3f m, touching the "
                "gate (its box ends at x = -%.3f m): take a larger scale"
                % (scale0, scale0 * self.region[0, 1], spec.GATE_PASSED_X_M))
        self.scale0 = float(scale0)
        self.decisions = int(decisions)
        self._applied = None

    @classmethod
    def of(cls, cfg, region):
        """The curriculum of a :class:`gate_td3.config.TrainConfig` (None when it is off) over
        ``region``, the trainer's whole start region."""
        if cfg.start_curriculum_decisions <= 0:
            return None
        return cls(region, cfg.start_curriculum_scale, cfg.start_curriculum_decisions)

    def scale(self, decisions):
        """``s(d)``: ``scale0`` at 0 decisions, 1 from ``self.decisions`` on."""
        done = min(1.0, max(0, int(decisions)) / self.decisions)
        return self.scale0 + (1.0 - self.scale0) * done

    def region_at(self, decisions):
        """The (4, 2) start region after ``decisions`` decisions."""
        return self.scale(decisions) * self.region

    def apply(self, env, decisions, done=False):
        """Set ``env``'s start region for ``decisions`` (only when its scale has changed); the
        whole region when ``done`` (the curriculum ended early)."""
        s = 1.0 if done else self.scale(decisions)
        if s != self._applied:
            env.set_start_region(s * self.region)
            self._applied = s
