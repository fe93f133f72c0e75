"""TD3 (Fujimoto et al. 2018) as Algorithm 2 of the paper, in PyTorch; OU noise; replay buffer.

Clipped double-Q target ``y = r + gamma (1 - d) min_i Q'_i(s', a')`` with smoothing
``a' = clip(mu'(s') + clip(eps, -c, c), -1, 1)``; actor and targets every ``policy_delay``
critic updates; Polyak ``theta' <- tau theta + (1 - tau) theta'`` (the paper's rho = 1 - tau).
``d`` is *terminated*, never *truncated*: a timeout bootstraps from ``s'``. With n-step returns
(:class:`NStepWindow`, ``TrainConfig.n_step``) a stored transition carries its horizon m and
``y = sum_k gamma^k r_k + gamma^m (1 - d) min_i Q'_i(s_m, a')``; m = 1 is the paper's target.

Two update implementations with the same mathematics (docs/training.md, "Fast updates"):
``"plain"`` (the reference: two :class:`Critic` modules, per-parameter Polyak) and ``"fused"``
(the default: :class:`TwinCritic`, one target-critic pass for both, fused Adam, foreach Polyak).
Checkpoints use the plain layout in both, so either resumes the other's.
"""
from __future__ import annotations

import copy
import warnings
from typing import Dict

import numpy as np
import torch
import torch.nn.functional as F

from gate_sim import spec

from .config import UPDATE_IMPLS
from .networks import Actor, Critic, TwinCritic, check_obs_dim, critic_params, to_stacked


def cpu_has_bf16_matmul(cpuinfo="/proc/cpuinfo") -> bool:
    """True when the CPU flags list AMX-BF16 or AVX512-BF16 (native bfloat16 matmuls); False
    when they do not or cannot be read (not Linux)."""
    try:
        with open(cpuinfo) as f:
            flags = next((ln.split(":", 1)[1].split() for ln in f if ln.startswith("flags")), [])
    except OSError:
        return False
    return "amx_bf16" in flags or "avx512_bf16" in flags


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


class NStepWindow:
    """n-step returns over a vectorised env (Sutton & Barto 2018, ch. 7; Rainbow's multi-step
    target): keeps each drone's last ``n - 1`` decisions and turns them into transitions
    ``(s_t, a_t, sum_{k<m} gamma^k r_{t+k}, s_{t+m}, d, m)``.

    Each :meth:`push` of one vector step returns the transitions now complete: for a drone
    whose window is full, the one that starts ``n - 1`` decisions back (m = n, not terminated);
    for a drone whose episode ended (terminated or truncated), every pending one, each with
    its own m <= n, ``s'`` = the final observation and ``d`` = terminated (a truncation
    bootstraps). ``n = 1`` passes each step through unchanged. Pending decisions are not
    checkpointed: a resumed run resets its envs, so at most ``n - 1`` per drone are dropped.
    """

    def __init__(self, num_envs, n, gamma):
        self.n, self.gamma = int(n), float(gamma)
        if self.n < 1:
            raise ValueError("n-step horizon must be >= 1, got %r" % (n,))
        self.num_envs = int(num_envs)
        self._hist = []  # the last n - 1 steps: (obs, act, rew, expert), oldest first
        self._pending = np.zeros(self.num_envs, dtype=int)  # decisions waiting per drone

    def push(self, obs, act, rew, real_next, term, done, expert=None):
        """One vector step; returns a list of ``(obs, act, ret, next_obs, term, horizon,
        expert)`` groups (arrays over the transitions of that group; ``expert`` may be None)."""
        rew = np.asarray(rew, dtype=np.float64)
        term = np.asarray(term, dtype=bool)
        done = np.asarray(done, dtype=bool)
        if self.n == 1:
            return [(obs, act, rew, real_next, term, np.ones(len(rew), np.float32), expert)]
        hist = self._hist + [(obs, act, rew, expert)]
        pend = self._pending + 1  # with this step
        out = []
        for j in range(min(self.n, len(hist))):  # the transition that starts j steps back
            full = (pend == self.n) & ~done if j == self.n - 1 else np.zeros_like(done)
            idx = np.flatnonzero(full | (done & (pend > j)))
            if idx.size == 0:
                continue
            o, a, _, e = hist[-1 - j]
            ret = np.zeros(idx.size)
            for k in range(j + 1):
                ret += self.gamma ** k * hist[-1 - j + k][2][idx]
            out.append((o[idx], a[idx], ret, real_next[idx], term[idx] & done[idx],
                        np.full(idx.size, j + 1, np.float32), None if e is None else e[idx]))
        pend[done] = 0
        pend = np.minimum(pend, self.n - 1)
        self._pending = pend
        self._hist = hist[-(self.n - 1):]
        return out


class ReplayBuffer:
    """Fixed-size ring buffer of (s, a, r, s', terminated, horizon) in float32 numpy arrays
    (horizon: the n-step return's number of decisions, 1 for the paper's one-step target)."""

    def __init__(self, capacity, obs_dim=spec.STATE_DIM, act_dim=spec.ACTION_DIM, rng=None):
        self.capacity = int(capacity)
        self.obs = np.zeros((self.capacity, obs_dim), np.float32)
        self.act = np.zeros((self.capacity, act_dim), np.float32)
        self.rew = np.zeros(self.capacity, np.float32)
        self.next_obs = np.zeros((self.capacity, obs_dim), np.float32)
        self.term = np.zeros(self.capacity, np.float32)
        self.expert = np.zeros((self.capacity, act_dim), np.float32)  #: demonstrator's action
        self.demo = np.zeros(self.capacity, np.float32)  #: 1 where ``expert`` is valid
        self.horizon = np.ones(self.capacity, np.float32)  #: decisions in the stored return
        self.pos = 0
        self.size = 0
        self.rng = rng if rng is not None else np.random.default_rng()

    def add_batch(self, obs, act, rew, next_obs, term, expert=None, horizon=None):
        """Store N transitions; ``expert`` (N, 4) marks them as demonstrations with those labels;
        ``horizon`` (N,): decisions summed in ``rew`` (n-step returns; default 1)."""
        n = len(obs)
        idx = (self.pos + np.arange(n)) % self.capacity
        self.obs[idx], self.act[idx], self.rew[idx] = obs, act, rew
        self.next_obs[idx], self.term[idx] = next_obs, term
        self.horizon[idx] = 1.0 if horizon is None else horizon
        if expert is None:
            self.demo[idx] = 0.0
        else:
            self.expert[idx], self.demo[idx] = expert, 1.0
        self.pos = int((self.pos + n) % self.capacity)
        self.size = int(min(self.size + n, self.capacity))

    def sample(self, batch_size):
        idx = self.rng.integers(0, self.size, size=int(batch_size))
        return (
            torch.from_numpy(self.obs[idx]), torch.from_numpy(self.act[idx]),
            torch.from_numpy(self.rew[idx]), torch.from_numpy(self.next_obs[idx]),
            torch.from_numpy(self.term[idx]), torch.from_numpy(self.expert[idx]),
            torch.from_numpy(self.demo[idx]), torch.from_numpy(self.horizon[idx]),
        )

    def state_dict(self):
        n = self.size
        return {"obs": self.obs[:n].copy(), "act": self.act[:n].copy(), "rew": self.rew[:n].copy(),
                "next_obs": self.next_obs[:n].copy(), "term": self.term[:n].copy(),
                "expert": self.expert[:n].copy(), "demo": self.demo[:n].copy(),
                "horizon": self.horizon[:n].copy(), "pos": self.pos}

    def load_state_dict(self, d):
        n = len(d["rew"])
        if n > self.capacity:
            raise ValueError("replay buffer in checkpoint (%d) exceeds capacity %d"
                             % (n, self.capacity))
        self.obs[:n], self.act[:n], self.rew[:n] = d["obs"], d["act"], d["rew"]
        self.next_obs[:n], self.term[:n] = d["next_obs"], d["term"]
        self.expert[:n], self.demo[:n] = d["expert"], d["demo"]
        # buffers saved before n-step returns hold one-step transitions
        self.horizon[:n] = d["horizon"] if "horizon" in d else 1.0
        self.size, self.pos = n, int(d["pos"]) % self.capacity


def polyak_update(target: torch.nn.Module, source: torch.nn.Module, tau: float):
    """theta' <- tau theta + (1 - tau) theta' over the parameters (the nets' only buffers are the
    fixed input normalisation, identical in both)."""
    with torch.no_grad():
        for tp, p in zip(target.parameters(), source.parameters()):
            tp.mul_(1.0 - tau).add_(p, alpha=tau)


class TD3:
    """The TD3 learner: actor, twin critics, their targets and Adam optimisers.

    :param obs_dim: observation size, 8 (the paper's state) or 12 (plus the next gate's pose).
    :param update_impl: ``"fused"`` (default) or ``"plain"``; see the module docstring.
    :param bf16: opt-in bfloat16 autocast of the fused update's matmuls (not the same maths).
    :param critic_layer_norm: layer norm on the critics' hidden layers (the actor is unchanged).
    """

    def __init__(self, actor_lr, critic_lr, gamma, polyak_tau, policy_delay=2, target_noise=0.2,
                 target_noise_clip=0.5, grad_clip=0.0, bc_weight=0.0, obs_dim=spec.STATE_DIM,
                 update_impl="fused", bf16=False, critic_layer_norm=False):
        if update_impl not in UPDATE_IMPLS:
            raise ValueError("update_impl must be one of %s, got %r"
                             % (", ".join(UPDATE_IMPLS), update_impl))
        if bf16 and update_impl != "fused":
            raise ValueError("bf16 needs update_impl 'fused', got %r" % (update_impl,))
        self.obs_dim = check_obs_dim(obs_dim)
        self.update_impl, self.bf16 = update_impl, bool(bf16)
        if self.bf16 and not cpu_has_bf16_matmul():
            warnings.warn("update_bf16 on a CPU without AMX or AVX512-BF16: bfloat16 matmuls are "
                          "emulated and an update is ~10x slower than float32 (docs/training.md, "
                          "'Fast updates')", RuntimeWarning, stacklevel=2)
        # the same construction order (and so the same initial weights) on both paths
        self.actor = Actor(self.obs_dim)
        self.critic_layer_norm = bool(critic_layer_norm)
        critic1 = Critic(self.obs_dim, layer_norm=self.critic_layer_norm)
        critic2 = Critic(self.obs_dim, layer_norm=self.critic_layer_norm)
        self.actor_targ = copy.deepcopy(self.actor)
        self.actor_targ.requires_grad_(False)
        fused = update_impl == "fused"
        if fused:
            self.critics = TwinCritic.from_critics(critic1, critic2)
            self.critics_targ = copy.deepcopy(self.critics)
            self.critics_targ.requires_grad_(False)
            critic_params = list(self.critics.parameters())
            #: online and target parameters for one foreach Polyak step
            self._polyak_src = list(self.critics.parameters()) + list(self.actor.parameters())
            self._polyak_dst = list(self.critics_targ.parameters()) \
                + list(self.actor_targ.parameters())
        else:
            self.critic1, self.critic2 = critic1, critic2
            self.critic1_targ = copy.deepcopy(self.critic1)
            self.critic2_targ = copy.deepcopy(self.critic2)
            for net in (self.critic1_targ, self.critic2_targ):
                net.requires_grad_(False)
            critic_params = list(self.critic1.parameters()) + list(self.critic2.parameters())
        opt_kw = {"fused": True} if fused else {}
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=actor_lr, **opt_kw)
        self.critic_opt = torch.optim.Adam(critic_params, lr=critic_lr, **opt_kw)
        self.gamma, self.tau = float(gamma), float(polyak_tau)
        self.policy_delay = int(policy_delay)
        self.target_noise, self.target_noise_clip = float(target_noise), float(target_noise_clip)
        self.grad_clip = float(grad_clip)
        self.bc_weight = float(bc_weight)
        self.updates = 0  #: critic updates so far (j in Algorithm 2)

    @classmethod
    def from_config(cls, cfg, obs_dim=None):
        """A learner with ``cfg``'s settings. ``obs_dim``: this argument, else ``cfg.obs_dim``
        where the config has one, else 8."""
        if obs_dim is None:
            obs_dim = getattr(cfg, "obs_dim", spec.STATE_DIM)
        return cls(cfg.actor_lr, cfg.critic_lr, cfg.gamma, cfg.polyak_tau, cfg.policy_delay,
                   cfg.target_noise, cfg.target_noise_clip, cfg.grad_clip, cfg.bc_weight,
                   obs_dim=obs_dim, update_impl=getattr(cfg, "update_impl", "fused"),
                   bf16=getattr(cfg, "update_bf16", False),
                   critic_layer_norm=getattr(cfg, "critic_layer_norm", False))

    def set_lrs(self, actor_lr, critic_lr):
        """Set the Adam learning rates of the actor and of both critics (both implementations;
        the trainer's schedule after solving, ``solved_lr_scale``). Adam's moments are kept."""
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
        """Q1(s, a) of the online critic (B, 1), on either implementation."""
        if self.update_impl == "fused":
            return self.critics.q1(obs, act)
        return self.critic1(obs, act)

    def q_targets(self, obs, act) -> torch.Tensor:
        """(Q1'(s, a), Q2'(s, a)) of the target critics stacked: (2, B, 1)."""
        if self.update_impl == "fused":
            return self.critics_targ(obs, act)
        return torch.stack([self.critic1_targ(obs, act), self.critic2_targ(obs, act)])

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
            if self.update_impl == "fused":
                q_next = self.critics_targ(next_obs, a_next).amin(0)
            else:
                q_next = torch.min(self.critic1_targ(next_obs, a_next),
                                   self.critic2_targ(next_obs, a_next))
            return self._bellman(rew, term, q_next, horizon)

    def _bellman(self, rew, term, q_next, horizon):
        """y = r + gamma^m (1 - d) q_next (B, 1); m = 1 where ``horizon`` is None (one step)."""
        disc = self.gamma if horizon is None else \
            torch.pow(torch.tensor(self.gamma, dtype=torch.float32), horizon).unsqueeze(-1)
        return rew.unsqueeze(-1) + disc * (1.0 - term.unsqueeze(-1)) * q_next

    @staticmethod
    def _horizon(batch):
        """The batch's n-step horizons (B,), or None for a batch without them."""
        return batch[7] if len(batch) > 7 else None

    def update(self, batch) -> Dict[str, float]:
        """One critic update, plus the delayed actor / target update every ``policy_delay``."""
        if self.update_impl == "fused":
            return self._update_fused(batch)
        return self._update_plain(batch)

    def _update_plain(self, batch) -> Dict[str, float]:
        obs, act, rew, next_obs, term = batch[:5]
        y = self.target(rew, next_obs, term, self._horizon(batch))
        q1, q2 = self.critic1(obs, act), self.critic2(obs, act)
        critic_loss = F.mse_loss(q1, y) + F.mse_loss(q2, y)
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        if self.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(
                list(self.critic1.parameters()) + list(self.critic2.parameters()), self.grad_clip)
        self.critic_opt.step()
        self.updates += 1
        out = {"critic_loss": float(critic_loss.detach()), "q1": float(q1.detach().mean()),
               "q2": float(q2.detach().mean())}
        if self.updates % self.policy_delay == 0:
            for p in self.critic1.parameters():
                p.requires_grad_(False)
            pi = self.actor(obs)
            q_pi = self.critic1(obs, pi)
            actor_loss = self._actor_step(obs, pi, q_pi, batch, out)
            for p in self.critic1.parameters():
                p.requires_grad_(True)
            polyak_update(self.critic1_targ, self.critic1, self.tau)
            polyak_update(self.critic2_targ, self.critic2, self.tau)
            polyak_update(self.actor_targ, self.actor, self.tau)
            out["actor_loss"] = float(actor_loss.detach())
        return out

    def _actor_step(self, obs, pi, q_pi, batch, out):
        """The delayed actor step of both paths: -mean Q(s, mu(s)) plus the optional behaviour
        cloning term, backward, clip, Adam step; returns the loss."""
        actor_loss = -q_pi.mean()
        if self.bc_weight > 0 and len(batch) > 5:
            actor_loss = actor_loss + self.bc_weight * self.bc_loss(
                obs, pi, q_pi, batch[5], batch[6], out)
        self.actor_opt.zero_grad(set_to_none=True)
        actor_loss.backward()
        if self.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(self.actor.parameters(), self.grad_clip)
        self.actor_opt.step()
        return actor_loss

    def _autocast(self):
        return torch.autocast("cpu", dtype=torch.bfloat16, enabled=self.bf16)

    def _update_fused(self, batch) -> Dict[str, float]:
        """:meth:`_update_plain`'s mathematics with both critics in one batched pass."""
        obs, act, rew, next_obs, term = batch[:5]
        with torch.no_grad(), self._autocast():
            a_next = self._smoothed_target_action(next_obs)
            q_next = self.critics_targ(next_obs, a_next).amin(0).float()
        y = self._bellman(rew, term, q_next, self._horizon(batch))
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

    def bc_loss(self, obs, pi, q_pi, expert, demo, out):
        """Behaviour cloning with a Q-filter (Nair et al. 2018, "Overcoming exploration in RL
        with demonstrations"): pull mu(s) toward the demonstrator's action only on demonstration
        samples where the critic rates that action higher than the actor's. Scaled by mean |Q| so
        the weight is independent of the reward scale (as in TD3+BC, Fujimoto and Gu 2021)."""
        with torch.no_grad(), self._autocast():
            q_exp = self.q1(obs, expert).float()
            mask = (demo.unsqueeze(-1) > 0) & (q_exp > q_pi)
            scale = q_pi.abs().mean().clamp_min(1e-3)
        sq = ((pi - expert) ** 2).sum(-1, keepdim=True)
        out["bc_share"] = float(mask.float().mean())
        return scale * (sq * mask).sum() / mask.sum().clamp_min(1)

    # ------------------------------------------------------------------------------------
    def state_dict(self):
        """The plain layout on both implementations (critic1, critic2, ... and a 12-parameter
        critic optimiser), plus ``obs_dim`` and ``update_impl`` for information."""
        d = {"actor": self.actor.state_dict(), "actor_targ": self.actor_targ.state_dict(),
             "actor_opt": self.actor_opt.state_dict(), "updates": self.updates,
             "obs_dim": self.obs_dim, "update_impl": self.update_impl,
             "critic_layer_norm": self.critic_layer_norm}
        if self.update_impl == "fused":
            for i in range(2):
                d["critic%d" % (i + 1)] = self.critics.critic_state_dict(i)
                d["critic%d_targ" % (i + 1)] = self.critics_targ.critic_state_dict(i)
            d["critic_opt"] = _unstack_opt_state(self.critic_opt.state_dict(), self._n_critic)
        else:
            for name in ("critic1", "critic2", "critic1_targ", "critic2_targ"):
                d[name] = getattr(self, name).state_dict()
            d["critic_opt"] = self.critic_opt.state_dict()
        return d

    def load_state_dict(self, d):
        """Load :meth:`state_dict` of either implementation (also checkpoints written before the
        fused path existed); ValueError naming the mismatch for another observation size."""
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
        if self.update_impl == "fused":
            self.critics.load_critic_state_dicts(d["critic1"], d["critic2"])
            self.critics_targ.load_critic_state_dicts(d["critic1_targ"], d["critic2_targ"])
            critic_opt = _stack_opt_state(d["critic_opt"], self._n_critic)
        else:
            for name in ("critic1", "critic2", "critic1_targ", "critic2_targ"):
                getattr(self, name).load_state_dict(d[name])
            critic_opt = d["critic_opt"]
        _load_opt(self.actor_opt, d["actor_opt"])
        _load_opt(self.critic_opt, critic_opt)
        self.updates = int(d["updates"])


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
