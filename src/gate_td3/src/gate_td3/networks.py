"""Actor and critic networks of the paper (section "Training Results"; docs/training.md).

Actor 8-400-300-4 (ReLU, tanh output): the deployment contract, raw float32 [1, 8] gate-frame
observation (SI units) in, [1, 4] normalised action out (before :func:`gate_sim.spec.scale_action`).
Critics (s, a)-400-300-1. Glorot-normal weights, zero biases; the actor's output layer from
U[-1e-3, 1e-3]. A fixed affine layer inside the networks scales the raw observation.
"""
from __future__ import annotations

import numpy as np
import torch
from torch import nn

from gate_sim import spec

#: Fixed input scaling: roughly the half range of each observation entry (m, rad, m/s, rad/s).
OBS_SCALE = np.array([5.0, 3.0, 2.0, np.pi / 2, 2.0, 2.0, 1.0, np.pi / 2], dtype=np.float32)
OBS_OFFSET = np.array([-4.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0], dtype=np.float32)

HIDDEN = (400, 300)


def glorot_normal_(layer: nn.Linear):
    nn.init.xavier_normal_(layer.weight)
    nn.init.zeros_(layer.bias)


class ObsNorm(nn.Module):
    """(obs - offset) / scale with fixed buffers, exported as part of the model."""

    def __init__(self):
        super().__init__()
        self.register_buffer("offset", torch.as_tensor(OBS_OFFSET))
        self.register_buffer("inv_scale", torch.as_tensor(1.0 / OBS_SCALE))

    def forward(self, obs):
        return (obs - self.offset) * self.inv_scale


class Actor(nn.Module):
    """mu_theta(s): raw observation (B, 8) -> normalised action (B, 4) in (-1, 1)."""

    def __init__(self, obs_dim=spec.STATE_DIM, act_dim=spec.ACTION_DIM, hidden=HIDDEN):
        super().__init__()
        self.norm = ObsNorm()
        self.l1 = nn.Linear(obs_dim, hidden[0])
        self.l2 = nn.Linear(hidden[0], hidden[1])
        self.l3 = nn.Linear(hidden[1], act_dim)
        glorot_normal_(self.l1)
        glorot_normal_(self.l2)
        nn.init.uniform_(self.l3.weight, -1e-3, 1e-3)
        nn.init.uniform_(self.l3.bias, -1e-3, 1e-3)

    def forward(self, obs):
        h = torch.relu(self.l1(self.norm(obs)))
        h = torch.relu(self.l2(h))
        return torch.tanh(self.l3(h))


class Critic(nn.Module):
    """Q_phi(s, a): (B, 8), (B, 4) -> (B, 1)."""

    def __init__(self, obs_dim=spec.STATE_DIM, act_dim=spec.ACTION_DIM, hidden=HIDDEN):
        super().__init__()
        self.norm = ObsNorm()
        self.l1 = nn.Linear(obs_dim + act_dim, hidden[0])
        self.l2 = nn.Linear(hidden[0], hidden[1])
        self.l3 = nn.Linear(hidden[1], 1)
        for layer in (self.l1, self.l2, self.l3):
            glorot_normal_(layer)

    def forward(self, obs, act):
        h = torch.relu(self.l1(torch.cat([self.norm(obs), act], dim=-1)))
        h = torch.relu(self.l2(h))
        return self.l3(h)
