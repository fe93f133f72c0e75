"""Actor and critic networks of the paper (section "Training Results"; docs/training.md).

Actor 8-400-300-4 (ReLU, tanh output): the deployment contract, raw float32 [1, 8] gate-frame
observation (SI units) in, [1, 4] normalised action out (before :func:`gate_sim.spec.scale_action`).
Critics (s, a)-400-300-1. The hidden widths are the paper's by default (:data:`HIDDEN`;
``TrainConfig.actor_hidden`` / ``critic_hidden`` change them; a loaded actor's are read off its
weights). Critics optionally with layer norm after each hidden layer (``layer_norm``,
``TrainConfig.critic_layer_norm``; Ba et al. 2016, as in DroQ's critics; the actor never has
it). Glorot-normal weights, zero biases; the actor's output layer from U[-1e-3, 1e-3].
A fixed affine layer inside the networks scales the raw observation.

``obs_dim`` is 8 (the paper's gate-frame state, the default) or 12 (a course: the same 8 followed
by the next gate's pose [x, y, z, yaw] in the current gate's frame). :class:`TwinCritic` holds
both critics as stacked weights for the fast update path (docs/training.md, "Fast updates").
"""
from __future__ import annotations

import numpy as np
import torch
from torch import nn

from gate_sim.core import spec

#: Fixed input scaling: roughly the half range of each observation entry (m, rad, m/s, rad/s).
OBS_SCALE = np.array([5.0, 3.0, 2.0, np.pi / 2, 2.0, 2.0, 1.0, np.pi / 2], dtype=np.float32)
OBS_OFFSET = np.array([-4.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0], dtype=np.float32)
#: Scaling of the 4 course inputs after the 8 above: the next gate's pose in the current gate's
#: frame, x ~ 4.5 m ahead +- 3 m, y +- 3 m, z +- 1 m (m) and yaw +- pi/2 (rad).
NEXT_GATE_SCALE = np.array([3.0, 3.0, 1.0, np.pi / 2], dtype=np.float32)
NEXT_GATE_OFFSET = np.array([4.5, 0.0, 0.0, 0.0], dtype=np.float32)
#: Scaling of the 4 inputs after those of ``"gate+next+passed"``: the drone in the passed gate's
#: frame, x 1.5 m +- 2 m (0 just past it, where a frame is near; 4 m at the start: the start
#: gate), y +- 2 m, z +- 1 m (m), and that gate's yaw in the target gate's frame +- pi/2 (rad).
PASSED_GATE_SCALE = np.array([2.0, 2.0, 1.0, np.pi / 2], dtype=np.float32)
PASSED_GATE_OFFSET = np.array([1.5, 0.0, 0.0, 0.0], dtype=np.float32)
#: Supported observation sizes: the paper's state, plus the next gate's pose, plus the passed
#: gate (gate_sim.core.course_obs.OBS_LAYOUTS "gate", "gate+next", "gate+next+passed").
OBS_DIMS = (spec.STATE_DIM, spec.STATE_DIM + len(NEXT_GATE_SCALE),
            spec.STATE_DIM + len(NEXT_GATE_SCALE) + len(PASSED_GATE_SCALE))

HIDDEN = (400, 300)


def check_obs_dim(obs_dim) -> int:
    """``obs_dim`` as an int; ValueError naming it unless it is one of :data:`OBS_DIMS`."""
    if isinstance(obs_dim, bool) or int(obs_dim) != obs_dim or int(obs_dim) not in OBS_DIMS:
        raise ValueError("obs_dim must be one of %s (8: gate-frame state, 12: plus the next "
                         "gate's pose, 16: plus the passed gate), got %r"
                         % (", ".join(map(str, OBS_DIMS)), obs_dim))
    return int(obs_dim)


def obs_scaling(obs_dim=spec.STATE_DIM):
    """(offset, scale) float32 arrays of length ``obs_dim`` for :class:`ObsNorm`."""
    obs_dim = check_obs_dim(obs_dim)
    if obs_dim == spec.STATE_DIM:
        return OBS_OFFSET, OBS_SCALE
    if obs_dim == OBS_DIMS[1]:
        return np.r_[OBS_OFFSET, NEXT_GATE_OFFSET], np.r_[OBS_SCALE, NEXT_GATE_SCALE]
    return (np.r_[OBS_OFFSET, NEXT_GATE_OFFSET, PASSED_GATE_OFFSET],
            np.r_[OBS_SCALE, NEXT_GATE_SCALE, PASSED_GATE_SCALE])


def glorot_normal_(layer: nn.Linear):
    nn.init.xavier_normal_(layer.weight)
    nn.init.zeros_(layer.bias)


class ObsNorm(nn.Module):
    """(obs - offset) / scale with fixed buffers, exported as part of the model."""

    def __init__(self, obs_dim=spec.STATE_DIM):
        super().__init__()
        offset, scale = obs_scaling(obs_dim)
        self.register_buffer("offset", torch.as_tensor(offset))
        self.register_buffer("inv_scale", torch.as_tensor(1.0 / scale))

    def forward(self, obs):
        return (obs - self.offset) * self.inv_scale


class Actor(nn.Module):
    """mu_theta(s): raw observation (B, obs_dim) -> normalised action (B, 4) in (-1, 1)."""

    def __init__(self, obs_dim=spec.STATE_DIM, act_dim=spec.ACTION_DIM, hidden=HIDDEN):
        super().__init__()
        self.obs_dim = check_obs_dim(obs_dim)
        self.norm = ObsNorm(obs_dim)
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
    """Q_phi(s, a): (B, obs_dim), (B, 4) -> (B, 1); ``layer_norm``: LayerNorm (learned gain and
    bias, eps 1e-5) on each hidden layer before its ReLU."""

    def __init__(self, obs_dim=spec.STATE_DIM, act_dim=spec.ACTION_DIM, hidden=HIDDEN,
                 layer_norm=False):
        super().__init__()
        self.obs_dim = check_obs_dim(obs_dim)
        self.layer_norm = bool(layer_norm)
        self.norm = ObsNorm(obs_dim)
        self.l1 = nn.Linear(obs_dim + act_dim, hidden[0])
        self.l2 = nn.Linear(hidden[0], hidden[1])
        self.l3 = nn.Linear(hidden[1], 1)
        for layer in (self.l1, self.l2, self.l3):
            glorot_normal_(layer)
        if self.layer_norm:  # registered after l3: the extra parameters come last
            self.ln1 = nn.LayerNorm(hidden[0])
            self.ln2 = nn.LayerNorm(hidden[1])

    def forward(self, obs, act):
        h = self.l1(torch.cat([self.norm(obs), act], dim=-1))
        h = torch.relu(self.ln1(h) if self.layer_norm else h)
        h = self.l2(h)
        h = torch.relu(self.ln2(h) if self.layer_norm else h)
        return self.l3(h)


#: Parameter names of one critic, in ``Critic.parameters()`` order (the stacking order).
CRITIC_PARAMS = ("l1.weight", "l1.bias", "l2.weight", "l2.bias", "l3.weight", "l3.bias")
#: The layer-norm parameters that follow them with ``layer_norm``.
LAYER_NORM_PARAMS = ("ln1.weight", "ln1.bias", "ln2.weight", "ln2.bias")


def critic_params(layer_norm=False):
    """Parameter names of one critic, with or without layer norm."""
    return CRITIC_PARAMS + (LAYER_NORM_PARAMS if layer_norm else ())


def to_stacked(t):
    """A :class:`Critic` tensor in :class:`TwinCritic`'s layout, or back (a weight (out, in) <->
    (in, out) transposes, a bias stays): a view; used for weights and their Adam moments."""
    return t.t() if t.dim() == 2 else t


class TwinCritic(nn.Module):
    """Both critics of TD3 as stacked weights: one batched matmul per layer for Q1 and Q2.

    Parameters have a leading axis of 2 and an (in, out) layout (``w1`` (2, obs_dim + 4, 400),
    ``b1`` (2, 400), ...), so ``w1[i]`` is critic ``i``'s ``l1.weight`` transposed: ``x @ w``
    needs no transpose, and neither do the weight gradients. The same mathematics as two
    :class:`Critic` modules; :meth:`from_critics` / :meth:`critic_state_dict` convert to and from
    that layout (checkpoints keep it).
    """

    def __init__(self, obs_dim=spec.STATE_DIM, act_dim=spec.ACTION_DIM, hidden=HIDDEN,
                 layer_norm=False):
        super().__init__()
        self.obs_dim = check_obs_dim(obs_dim)
        self.layer_norm = bool(layer_norm)
        self.param_names = critic_params(self.layer_norm)  #: the Critic names, in order
        self.norm = ObsNorm(obs_dim)
        sizes = (self.obs_dim + act_dim,) + tuple(hidden) + (1,)
        for k in range(3):
            self.register_parameter("w%d" % (k + 1),
                                    nn.Parameter(torch.empty(2, sizes[k], sizes[k + 1])))
            self.register_parameter("b%d" % (k + 1), nn.Parameter(torch.zeros(2, sizes[k + 1])))
        if self.layer_norm:  # ln1, ln2 gains and biases (nn.LayerNorm's initial values)
            for k in range(2):
                self.register_parameter("ln_w%d" % (k + 1),
                                        nn.Parameter(torch.ones(2, hidden[k])))
                self.register_parameter("ln_b%d" % (k + 1),
                                        nn.Parameter(torch.zeros(2, hidden[k])))
        with torch.no_grad():  # Glorot-normal as Critic (symmetric in fan-in and fan-out)
            for i in range(2):
                for k in range(3):
                    nn.init.xavier_normal_(getattr(self, "w%d" % (k + 1))[i])

    @classmethod
    def from_critics(cls, c1: Critic, c2: Critic) -> "TwinCritic":
        twin = cls(c1.obs_dim, c1.l1.in_features - c1.obs_dim,
                   (c1.l1.out_features, c1.l2.out_features), layer_norm=c1.layer_norm)
        twin.load_critic_state_dicts(c1.state_dict(), c2.state_dict())
        return twin

    def load_critic_state_dicts(self, sd1, sd2):
        """Load two :class:`Critic` state_dicts (ValueError on a shape or layer-norm mismatch)."""
        for sd in (sd1, sd2):
            if ("ln1.weight" in sd) != self.layer_norm:
                raise ValueError("critic state %s layer norm, this critic %s"
                                 % ("has" if "ln1.weight" in sd else "has no",
                                    "has it" if self.layer_norm else "has none"))
        with torch.no_grad():
            for name, p in zip(self.param_names, self.parameters()):
                a, b = to_stacked(sd1[name]), to_stacked(sd2[name])
                if tuple(a.shape) != tuple(p.shape[1:]) or tuple(b.shape) != tuple(p.shape[1:]):
                    raise ValueError("critic %s has shape %s / %s, expected %s (obs_dim %d)"
                                     % (name, tuple(sd1[name].shape), tuple(sd2[name].shape),
                                        tuple(to_stacked(p[0]).shape), self.obs_dim))
                p[0].copy_(a)
                p[1].copy_(b)

    def critic_state_dict(self, i: int):
        """Critic ``i`` (0 or 1) as a :class:`Critic` state_dict (copies)."""
        d = {"norm.offset": self.norm.offset.clone(), "norm.inv_scale": self.norm.inv_scale.clone()}
        for name, p in zip(self.param_names, self.parameters()):
            d[name] = to_stacked(p.detach()[i]).contiguous()  # transposing back
        return d

    def forward(self, obs, act):
        """(B, obs_dim), (B, 4) -> (2, B, 1): Q1 and Q2."""
        x = torch.cat([self.norm(obs), act], dim=-1)
        h = torch.baddbmm(self.b1.unsqueeze(1), x.expand(2, -1, -1), self.w1)
        if self.layer_norm:
            h = _layer_norm(h, self.ln_w1.unsqueeze(1), self.ln_b1.unsqueeze(1))
        h = torch.baddbmm(self.b2.unsqueeze(1), torch.relu(h), self.w2)
        if self.layer_norm:
            h = _layer_norm(h, self.ln_w2.unsqueeze(1), self.ln_b2.unsqueeze(1))
        return torch.baddbmm(self.b3.unsqueeze(1), torch.relu(h), self.w3)

    def q1(self, obs, act, detach=False):
        """Q1 alone (B, 1); ``detach``: no gradient to the critic's weights (the actor step)."""
        ps = [p[0].detach() if detach else p[0] for p in self.parameters()]
        h = torch.addmm(ps[1], torch.cat([self.norm(obs), act], dim=-1), ps[0])
        if self.layer_norm:
            h = _layer_norm(h, ps[6], ps[7])
        h = torch.addmm(ps[3], torch.relu(h), ps[2])
        if self.layer_norm:
            h = _layer_norm(h, ps[8], ps[9])
        return torch.addmm(ps[5], torch.relu(h), ps[4])


def _layer_norm(h, gain, bias):
    """nn.LayerNorm's mathematics over the last axis with separate (broadcast) gain and bias."""
    return torch.nn.functional.layer_norm(h, h.shape[-1:], eps=1e-5) * gain + bias
