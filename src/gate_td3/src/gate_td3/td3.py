"""The TD3 algorithm (Fujimoto et al. 2018) as Algorithm 2 of the paper, in PyTorch: the learner
(:class:`TD3`), Polyak averaging and the checkpoint layout of its state (docs/training.md).

Clipped double-Q target ``y = r + gamma (1 - d) min_i Q'_i(s', a')`` with smoothing
``a' = clip(mu'(s') + clip(eps, -c, c), -1, 1)``; actor and targets every ``policy_delay``
critic updates; Polyak ``theta' <- tau theta + (1 - tau) theta'`` (the paper's rho = 1 - tau).
``d`` is *terminated*, never *truncated*: a timeout bootstraps from ``s'``. With n-step returns
(:class:`gate_td3.buffers.NStepWindow`, ``TrainConfig.n_step``) a stored transition carries its
horizon m and ``y = sum_k gamma^k r_k + gamma^m (1 - d) min_i Q'_i(s_m, a')``; m = 1 is the
paper's target.

One update implementation (docs/training.md, "Fast updates"): both critics in one
:class:`TwinCritic` (one target-critic pass for both), fused Adam, foreach Polyak. The plain
reference it is tested against (two :class:`Critic` modules, :func:`polyak_update`) is
``tests/td3_oracle.py``. Checkpoints use the two-critic layout (``critic1``, ``critic2``, ...),
as before the fused path existed, so old checkpoints resume.

The replay buffer and the exploration noise live in :mod:`gate_td3.buffers` and
:mod:`gate_td3.action_noise`; their old names here (``gate_td3.td3.ReplayBuffer``, ...) still
import, with a DeprecationWarning (docs/training.md, "Old import paths (issue 18)").
"""
from __future__ import annotations

import copy
import warnings
from typing import Dict

import numpy as np
import torch

from gate_sim.core import spec

from .buffers import ReplayBatch, as_replay_batch
from .config import check_update_impl
from .networks import (
    HIDDEN,
    Actor,
    Critic,
    TwinCritic,
    check_obs_dim,
    critic_params,
    to_stacked,
)

#: names that moved out of this module in issue 18: name -> new module
_MOVED = {"ReplayBuffer": "gate_td3.buffers", "NStepWindow": "gate_td3.buffers",
          "OUNoise": "gate_td3.action_noise"}


def __getattr__(name):
    """The old import paths of :data:`_MOVED`, with a DeprecationWarning."""
    if name in _MOVED:
        import importlib

        warnings.warn("gate_td3.td3.%s moved to %s.%s (issue 18; docs/training.md, 'Old import "
                      "paths (issue 18)')" % (name, _MOVED[name], name), DeprecationWarning,
                      stacklevel=2)
        return getattr(importlib.import_module(_MOVED[name]), name)
    raise AttributeError("module %r has no attribute %r" % (__name__, name))


def cpu_has_bf16_matmul(cpuinfo="/proc/cpuinfo") -> bool:
    """True when the CPU flags list AMX-BF16 or AVX512-BF16 (native bfloat16 matmuls); False
    when they do not or cannot be read (not Linux)."""
    try:
        with open(cpuinfo) as f:
            flags = next((ln.split(":", 1)[1].split() for ln in f if ln.startswith("flags")), [])
    except OSError:
        return False
    return "amx_bf16" in flags or "avx512_bf16" in flags


def polyak_update(target: torch.nn.Module, source: torch.nn.Module, tau: float):
    """theta' <- tau theta + (1 - tau) theta' over the parameters (the nets' only buffers are the
    fixed input normalisation, identical in both). :class:`TD3` does the same in one foreach
    step over all its nets."""
    with torch.no_grad():
        for tp, p in zip(target.parameters(), source.parameters()):
            tp.mul_(1.0 - tau).add_(p, alpha=tau)


class TD3:
    """The TD3 learner: actor, twin critics, their targets and Adam optimisers.

    :param obs_dim: observation size, 8 (the paper's state), 12 (plus the next gate's pose) or 16
        (plus the passed gate).
    :param update_impl: deprecated (issue 18): ``"fused"``, the only implementation; ``"plain"``
        warns and runs it too (the plain reference is ``tests/td3_oracle.py``).
    :param bf16: opt-in bfloat16 autocast of the update's matmuls (not the same maths).
    :param critic_layer_norm: layer norm on the critics' hidden layers (the actor is unchanged).
    :param actor_hidden, critic_hidden: the two hidden layers' widths of the actor and of each
        critic (default the paper's 400, 300).
    """

    #: the update's implementation, written to checkpoints for information
    update_impl = "fused"
    #: options of both Adam optimisers
    _adam_options = {"fused": True}

    def __init__(self, actor_lr, critic_lr, gamma, polyak_tau, policy_delay=2, target_noise=0.2,
                 target_noise_clip=0.5, grad_clip=0.0, bc_weight=0.0, obs_dim=spec.STATE_DIM,
                 update_impl=None, bf16=False, critic_layer_norm=False, actor_hidden=HIDDEN,
                 critic_hidden=HIDDEN):
        if update_impl is not None:
            check_update_impl(update_impl)
        self.obs_dim = check_obs_dim(obs_dim)
        self.bf16 = bool(bf16)
        if self.bf16 and not cpu_has_bf16_matmul():
            warnings.warn("update_bf16 on a CPU without AMX or AVX512-BF16: bfloat16 matmuls are "
                          "emulated and an update is ~10x slower than float32 (docs/training.md, "
                          "'Fast updates')", RuntimeWarning, stacklevel=2)
        # this construction order gives the initial weights (the same as the plain reference's)
        self.actor = Actor(self.obs_dim, hidden=tuple(actor_hidden))
        self.critic_layer_norm = bool(critic_layer_norm)
        critic1 = Critic(self.obs_dim, hidden=tuple(critic_hidden),
                         layer_norm=self.critic_layer_norm)
        critic2 = Critic(self.obs_dim, hidden=tuple(critic_hidden),
                         layer_norm=self.critic_layer_norm)
        self.actor_targ = copy.deepcopy(self.actor)
        self.actor_targ.requires_grad_(False)
        online_critic_params = self._init_critics(critic1, critic2)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=actor_lr,
                                          **self._adam_options)
        self.critic_opt = torch.optim.Adam(online_critic_params, lr=critic_lr,
                                           **self._adam_options)
        self.gamma, self.tau = float(gamma), float(polyak_tau)
        self.policy_delay = int(policy_delay)
        self.target_noise, self.target_noise_clip = float(target_noise), float(target_noise_clip)
        self.grad_clip = float(grad_clip)
        self.bc_weight = float(bc_weight)
        #: weight of the unfiltered behaviour cloning term (:meth:`bc_loss`), set by the trainer
        self.bc_anchor = 0.0
        self.updates = 0  #: critic updates so far (j in Algorithm 2)

    def _init_critics(self, critic1, critic2):
        """The online and target critics from two fresh :class:`Critic` modules; returns the
        online critic parameters (the critic optimiser's)."""
        self.critics = TwinCritic.from_critics(critic1, critic2)
        self.critics_targ = copy.deepcopy(self.critics)
        self.critics_targ.requires_grad_(False)
        #: online and target parameters for one foreach Polyak step
        self._polyak_src = list(self.critics.parameters()) + list(self.actor.parameters())
        self._polyak_dst = list(self.critics_targ.parameters()) \
            + list(self.actor_targ.parameters())
        self._n_critic_polyak = len(list(self.critics.parameters()))  # critics first
        return list(self.critics.parameters())

    @classmethod
    def from_config(cls, cfg, obs_dim=None):
        """A learner with ``cfg``'s settings. ``obs_dim``: this argument, else ``cfg.obs_dim``
        where the config has one, else 8."""
        if obs_dim is None:
            obs_dim = getattr(cfg, "obs_dim", spec.STATE_DIM)
        return cls(cfg.actor_lr, cfg.critic_lr, cfg.gamma, cfg.polyak_tau, cfg.policy_delay,
                   cfg.target_noise, cfg.target_noise_clip, cfg.grad_clip, cfg.bc_weight,
                   obs_dim=obs_dim, bf16=getattr(cfg, "update_bf16", False),
                   critic_layer_norm=getattr(cfg, "critic_layer_norm", False),
                   actor_hidden=getattr(cfg, "actor_hidden", HIDDEN),
                   critic_hidden=getattr(cfg, "critic_hidden", HIDDEN))

    def set_lrs(self, actor_lr, critic_lr):
        """Set the Adam learning rates of the actor and of both critics (the trainer's schedule
        after solving, ``solved_lr_scale``). Adam's moments are kept."""
        for opt, lr in ((self.actor_opt, actor_lr), (self.critic_opt, critic_lr)):
            lr = float(lr)
            if not lr > 0:
                raise ValueError("learning rate must be > 0, got %r" % (lr,))
            for g in opt.param_groups:
                g["lr"] = lr

    @property
    def _n_critic(self):
        """Parameters per critic (6, or 10 with layer norm)."""
        return len(critic_params(self.critic_layer_norm))

    def lrs(self):
        """(actor lr, critic lr) now in use."""
        return self.actor_opt.param_groups[0]["lr"], self.critic_opt.param_groups[0]["lr"]

    # ------------------------------------------------------------------------------------
    def act(self, obs) -> np.ndarray:
        """Deterministic actor mu(s) for a batch of raw observations (N, obs_dim) -> (N, 4).

        With one torch thread (the default ``torch_threads``) a single observation takes ~60 us;
        with two, on a busy 2-core machine, milliseconds.
        """
        with torch.no_grad():
            return self.actor(torch.as_tensor(np.asarray(obs, np.float32))).numpy()

    def q1(self, obs, act) -> torch.Tensor:
        """Q1(s, a) of the online critic (B, 1)."""
        return self.critics.q1(obs, act)

    def q_targets(self, obs, act) -> torch.Tensor:
        """(Q1'(s, a), Q2'(s, a)) of the target critics stacked: (2, B, 1)."""
        return self.critics_targ(obs, act)

    def _smoothed_target_action(self, next_obs):
        a_next = self.actor_targ(next_obs).float()  # float32 also under bf16 autocast
        if self.target_noise > 0:
            eps = (torch.randn_like(a_next) * self.target_noise).clamp(
                -self.target_noise_clip, self.target_noise_clip)
            a_next = (a_next + eps).clamp(-1.0, 1.0)
        return a_next

    def target(self, rew, next_obs, term, horizon=None) -> torch.Tensor:
        """Bellman target y(r, s', d) with target policy smoothing and clipped double-Q;
        ``horizon`` (B,): n-step transitions discount the bootstrap by gamma^horizon."""
        with torch.no_grad():
            a_next = self._smoothed_target_action(next_obs)
            q_next = self.critics_targ(next_obs, a_next).amin(0)
            return self._bellman(rew, term, q_next, horizon)

    def _bellman(self, rew, term, q_next, horizon):
        """y = r + gamma^m (1 - d) q_next (B, 1); m = 1 where ``horizon`` is None (one step)."""
        disc = self.gamma if horizon is None else \
            torch.pow(torch.tensor(self.gamma, dtype=torch.float32), horizon).unsqueeze(-1)
        return rew.unsqueeze(-1) + disc * (1.0 - term.unsqueeze(-1)) * q_next

    def _actor_step(self, obs, pi, q_pi, batch: ReplayBatch, out):
        """The delayed actor step: -mean Q(s, mu(s)) plus the optional behaviour cloning term
        (on batches with demonstrations), backward, clip, Adam step; returns the loss."""
        actor_loss = -q_pi.mean()
        if self.bc_weight > 0 and batch.expert is not None:
            actor_loss = actor_loss + self.bc_weight * self.bc_loss(
                obs, pi, q_pi, batch.expert, batch.demo, out)
        self.actor_opt.zero_grad(set_to_none=True)
        actor_loss.backward()
        if self.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(self.actor.parameters(), self.grad_clip)
        self.actor_opt.step()
        return actor_loss

    def _autocast(self):
        return torch.autocast("cpu", dtype=torch.bfloat16, enabled=self.bf16)

    def update(self, batch, actor=True) -> Dict[str, float]:
        """One critic update, plus the delayed actor / target update every ``policy_delay``.

        :param batch: a :class:`gate_td3.buffers.ReplayBatch` (or a sequence in its field
            order: the first five fields, optionally ``expert``, ``demo`` and ``horizon``).
        :param actor: False: the critics and their targets only (the actor and its target stay;
            the trainer's critic warm-up after behaviour cloning).
        """
        batch = as_replay_batch(batch)
        obs, act, rew, next_obs, term = batch.obs, batch.act, batch.rew, batch.next_obs, batch.term
        with torch.no_grad(), self._autocast():
            a_next = self._smoothed_target_action(next_obs)
            q_next = self.critics_targ(next_obs, a_next).amin(0).float()
        y = self._bellman(rew, term, q_next, batch.horizon)
        with self._autocast():
            q = self.critics(obs, act)  # (2, B, 1)
        q = q.float()
        critic_loss = (q - y).square().mean(dim=(1, 2)).sum()
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        if self.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(self.critics.parameters(), self.grad_clip)
        self.critic_opt.step()
        self.updates += 1
        with torch.no_grad():
            qm = q.mean(dim=(1, 2))
        out = {"critic_loss": float(critic_loss.detach()), "q1": float(qm[0]),
               "q2": float(qm[1])}
        if not actor:
            with torch.no_grad():  # the critics' part of the one foreach Polyak step
                n = self._n_critic_polyak
                torch._foreach_mul_(self._polyak_dst[:n], 1.0 - self.tau)
                torch._foreach_add_(self._polyak_dst[:n], self._polyak_src[:n], alpha=self.tau)
            return out
        if self.updates % self.policy_delay == 0:
            with self._autocast():
                pi = self.actor(obs)
                q_pi = self.critics.q1(obs, pi, detach=True)  # no gradient to the critic
            pi, q_pi = pi.float(), q_pi.float()
            actor_loss = self._actor_step(obs, pi, q_pi, batch, out)
            with torch.no_grad():  # theta' <- (1 - tau) theta' + tau theta, as polyak_update
                torch._foreach_mul_(self._polyak_dst, 1.0 - self.tau)
                torch._foreach_add_(self._polyak_dst, self._polyak_src, alpha=self.tau)
            out["actor_loss"] = float(actor_loss.detach())
        return out

    def clone_step(self, batch: ReplayBatch) -> float:
        """One supervised actor step on a batch's demonstrations: mean squared distance of
        mu(s) to the demonstrator's action over the rows with one (no Q-filter, no critic), Adam;
        then the target actor is set to the actor. The trainer's pre-training once the
        demonstrations are in (``bc_pretrain_updates``). Returns the loss."""
        if batch.expert is None or batch.demo is None:
            raise ValueError("clone_step needs a batch with demonstrations (expert, demo)")
        mask = batch.demo.unsqueeze(-1) > 0
        sq = ((self.actor(batch.obs) - batch.expert) ** 2).sum(-1, keepdim=True)
        loss = (sq * mask).sum() / mask.sum().clamp_min(1)
        self.actor_opt.zero_grad(set_to_none=True)
        loss.backward()
        self.actor_opt.step()
        polyak_update(self.actor_targ, self.actor, 1.0)
        return float(loss)

    def bc_loss(self, obs, pi, q_pi, expert, demo, out):
        """Behaviour cloning with a Q-filter (Nair et al. 2018, "Overcoming exploration in RL
        with demonstrations"): pull mu(s) toward the demonstrator's action only on demonstration
        samples where the critic rates that action higher than the actor's. Scaled by mean |Q| so
        the weight is independent of the reward scale (as in TD3+BC, Fujimoto and Gu 2021).
        With :attr:`bc_anchor` > 0 (the trainer's decaying ``bc_anchor_weight``) that much of
        the same term on every demonstration sample, unfiltered, is added: the actor stays near
        the demonstrator while the critic is still poor."""
        with torch.no_grad(), self._autocast():
            q_exp = self.q1(obs, expert).float()
            is_demo = demo.unsqueeze(-1) > 0
            mask = is_demo & (q_exp > q_pi)
            scale = q_pi.abs().mean().clamp_min(1e-3)
        sq = ((pi - expert) ** 2).sum(-1, keepdim=True)
        out["bc_share"] = float(mask.float().mean())
        loss = (sq * mask).sum() / mask.sum().clamp_min(1)
        if self.bc_anchor > 0:
            loss = loss + self.bc_anchor * (sq * is_demo).sum() / is_demo.sum().clamp_min(1)
        return scale * loss

    # ------------------------------------------------------------------------------------
    def state_dict(self):
        """The two-critic layout (critic1, critic2, ... and a 12-parameter critic optimiser, as
        checkpoints before the fused update held it), plus ``obs_dim`` and ``update_impl`` for
        information."""
        d = {"actor": self.actor.state_dict(), "actor_targ": self.actor_targ.state_dict(),
             "actor_opt": self.actor_opt.state_dict(), "updates": self.updates,
             "obs_dim": self.obs_dim, "update_impl": self.update_impl,
             "critic_layer_norm": self.critic_layer_norm}
        d.update(self._critics_state_dict())
        return d

    def _critics_state_dict(self):
        """``critic1``, ``critic2``, their targets and ``critic_opt`` in the two-critic layout."""
        d = {}
        for i in range(2):
            d["critic%d" % (i + 1)] = self.critics.critic_state_dict(i)
            d["critic%d_targ" % (i + 1)] = self.critics_targ.critic_state_dict(i)
        d["critic_opt"] = _unstack_opt_state(self.critic_opt.state_dict(), self._n_critic)
        return d

    def load_state_dict(self, d):
        """Load a :meth:`state_dict` (also of checkpoints written before the fused update or with
        ``update_impl: plain``); ValueError naming the mismatch for another observation size."""
        obs_dim = int(d.get("obs_dim", _obs_dim_of(d["actor"])))
        if obs_dim != self.obs_dim:
            raise ValueError("checkpoint was written for obs_dim %d, this learner has obs_dim %d"
                             % (obs_dim, self.obs_dim))
        ln = "ln1.weight" in d["critic1"]
        if ln != self.critic_layer_norm:
            raise ValueError("checkpoint critics %s layer norm, this learner's %s "
                             "(critic_layer_norm)" % ("have" if ln else "have no",
                                                      "do" if self.critic_layer_norm else "do not"))
        self.actor.load_state_dict(d["actor"])
        self.actor_targ.load_state_dict(d["actor_targ"])
        critic_opt = self._load_critics_state_dict(d)
        _load_opt(self.actor_opt, d["actor_opt"])
        _load_opt(self.critic_opt, critic_opt)
        self.updates = int(d["updates"])

    def _load_critics_state_dict(self, d):
        """Load the critics and their targets of ``d``; returns the critic optimiser state in
        this learner's layout."""
        self.critics.load_critic_state_dicts(d["critic1"], d["critic2"])
        self.critics_targ.load_critic_state_dicts(d["critic1_targ"], d["critic2_targ"])
        return _stack_opt_state(d["critic_opt"], self._n_critic)


#: Adam settings that select the implementation: kept from the learner, never from a checkpoint.
_OPT_IMPL_KEYS = ("fused", "foreach", "capturable", "differentiable")


def _load_opt(opt, sd):
    """``opt.load_state_dict(sd)`` keeping ``opt``'s own implementation flags."""
    groups = []
    for mine, saved in zip(opt.param_groups, sd["param_groups"]):
        g = dict(saved)
        for k in _OPT_IMPL_KEYS:
            if k in mine:
                g[k] = mine[k]
            else:
                g.pop(k, None)
        groups.append(g)
    if len(sd["param_groups"]) != len(opt.param_groups):
        raise ValueError("optimiser state has %d parameter groups, expected %d"
                         % (len(sd["param_groups"]), len(opt.param_groups)))
    opt.load_state_dict({"state": sd["state"], "param_groups": groups})


def _obs_dim_of(actor_sd):
    return int(actor_sd["l1.weight"].shape[1])


def _stack_opt_state(sd, n):
    """Plain critic Adam state (2 N parameters: critic1's N, then critic2's; N = 6, or 10 with
    layer norm) -> TwinCritic's N."""
    groups = sd["param_groups"]
    if len(groups) != 1 or len(groups[0]["params"]) != 2 * n:
        raise ValueError("critic optimiser state has %s parameters, expected %d (two critics)"
                         % ([len(g["params"]) for g in groups], 2 * n))
    ids = groups[0]["params"]
    state = {}
    for j in range(n):
        s1, s2 = sd["state"].get(ids[j]), sd["state"].get(ids[j + n])
        if s1 is None or s2 is None:
            continue  # no step taken yet
        state[j] = {k: (v.clone() if k == "step"
                        else torch.stack([to_stacked(v), to_stacked(s2[k])]))
                    for k, v in s1.items()}
    return {"state": state, "param_groups": [dict(groups[0], params=list(range(n)))]}


def _unstack_opt_state(sd, n):
    """TwinCritic's Adam state (n stacked parameters) -> the plain layout (2 n parameters)."""
    (group,) = sd["param_groups"]
    ids = group["params"]
    state = {}
    for j, pid in enumerate(ids):
        s = sd["state"].get(pid)
        if s is None:
            continue
        for i in range(2):
            state[j + i * n] = {k: (v.clone() if k == "step"
                                     else to_stacked(v[i]).contiguous())
                                 for k, v in s.items()}
    return {"state": state, "param_groups": [dict(group, params=list(range(2 * n)))]}
