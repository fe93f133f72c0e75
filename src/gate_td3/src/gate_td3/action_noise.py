"""Exploration noise of the trainer: the Ornstein-Uhlenbeck process (docs/training.md).

The trainer's only exploration noise: it is added to the actor's (or the PD demonstrator's)
action per drone and axis. The warm-up's uniform random actions are drawn by the trainer itself,
and TD3's target policy smoothing (clipped Gaussian on the target action) is part of the
algorithm (:mod:`gate_td3.td3`).
"""
from __future__ import annotations

import numpy as np

from gate_sim.core import spec


class OUNoise:
    """Ornstein-Uhlenbeck process per drone and action axis (DDPG's exploration noise).

    ``x <- x + theta (mu - x) dt + sigma sqrt(dt) N(0, 1)`` with dt = 1 per decision; the stationary
    standard deviation is ``sigma / sqrt(theta (2 - theta))``.
    """

    def __init__(self, num_envs, dim=spec.ACTION_DIM, sigma=0.15, theta=0.2, mu=0.0, rng=None):
        self.sigma, self.theta, self.mu = float(sigma), float(theta), float(mu)
        self.rng = rng if rng is not None else np.random.default_rng()
        self.x = np.full((int(num_envs), int(dim)), self.mu)

    def reset(self, idx=None):
        """Reset all drones, or the drones in ``idx`` (at the start of their next episode)."""
        if idx is None:
            self.x[:] = self.mu
        else:
            self.x[idx] = self.mu

    def sample(self):
        self.x += self.theta * (self.mu - self.x) \
            + self.sigma * self.rng.standard_normal(self.x.shape)
        return self.x.copy()

