"""The paper's gate task for N drones: :class:`gate_sim.course_vec_env.VecGateCourse` on the
one-gate course ``"paper"`` (the gate frame, :func:`gate_sim.course.paper_course`) with
:data:`gate_sim.course.PAPER_RULES`. For the same seeds and actions drone ``i`` follows exactly
the trajectory of a :class:`gate_sim.env.GateFlightEnv` reset with seed ``seeds[i]``.
"""
from __future__ import annotations

from .course import PAPER_RULES
from .course_vec_env import VecGateCourse


class VecGateFlight(VecGateCourse):
    """Vectorised gate task: ``num_envs`` independent drones in the gate frame (:attr:`state`).

    :param num_envs: number of drones N.
    :param stochastic: the paper's stochastic model (ignored if ``config`` is given).
    :param config: a :class:`SimConfig` (its ``bounds_m`` and ``start_region`` make the course);
        ``overrides`` are applied on top.
    :param autoreset: reset finished drones in the same step (see
        :class:`~gate_sim.course_vec_env.VecGateCourse`).
    """

    def __init__(self, num_envs, stochastic=False, config=None, autoreset=True, **overrides):
        super().__init__(num_envs, course="paper", observation="gate", stochastic=stochastic,
                         config=config, autoreset=autoreset, rules=PAPER_RULES, **overrides)
