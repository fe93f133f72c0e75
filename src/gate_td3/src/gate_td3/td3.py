"""TD3 (Fujimoto et al. 2018) as Algorithm 2 of the paper, in PyTorch; OU noise; replay buffer.

Clipped double-Q target ``y = r + gamma (1 - d) min_i Q'_i(s', a')`` with smoothing
``a' = clip(mu'(s') + clip(eps, -c, c), -1, 1)``; actor and targets every ``policy_delay``
critic updates; Polyak ``theta' <- tau theta + (1 - tau) theta'`` (the paper's rho = 1 - tau).
``d`` is *terminated*, never *truncated*: a timeout bootstraps from ``s'``.
"""
from __future__ import annotations

import copy
from typing import Dict

import numpy as np
import torch
import torch.nn.functional as F

from gate_sim import spec

from .networks import Actor, Critic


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


class ReplayBuffer:
    """Fixed-size ring buffer of (s, a, r, s', terminated) in float32 numpy arrays."""

    def __init__(self, capacity, obs_dim=spec.STATE_DIM, act_dim=spec.ACTION_DIM, rng=None):
        self.capacity = int(capacity)
        self.obs = np.zeros((self.capacity, obs_dim), np.float32)
        self.act = np.zeros((self.capacity, act_dim), np.float32)
        self.rew = np.zeros(self.capacity, np.float32)
        self.next_obs = np.zeros((self.capacity, obs_dim), np.float32)
        self.term = np.zeros(self.capacity, np.float32)
        self.expert = np.zeros((self.capacity, act_dim), np.float32)  #: demonstrator's action
        self.demo = np.zeros(self.capacity, np.float32)  #: 1 where ``expert`` is valid
        self.pos = 0
        self.size = 0
        self.rng = rng if rng is not None else np.random.default_rng()

    def add_batch(self, obs, act, rew, next_obs, term, expert=None):
        """Store N transitions; ``expert`` (N, 4) marks them as demonstrations with those labels."""
        n = len(obs)
        idx = (self.pos + np.arange(n)) % self.capacity
        self.obs[idx], self.act[idx], self.rew[idx] = obs, act, rew
        self.next_obs[idx], self.term[idx] = next_obs, term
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
            torch.from_numpy(self.demo[idx]),
        )

    def state_dict(self):
        n = self.size
        return {"obs": self.obs[:n].copy(), "act": self.act[:n].copy(), "rew": self.rew[:n].copy(),
                "next_obs": self.next_obs[:n].copy(), "term": self.term[:n].copy(),
                "expert": self.expert[:n].copy(), "demo": self.demo[:n].copy(), "pos": self.pos}

    def load_state_dict(self, d):
        n = len(d["rew"])
        if n > self.capacity:
            raise ValueError("replay buffer in checkpoint (%d) exceeds capacity %d"
                             % (n, self.capacity))
        self.obs[:n], self.act[:n], self.rew[:n] = d["obs"], d["act"], d["rew"]
        self.next_obs[:n], self.term[:n] = d["next_obs"], d["term"]
        self.expert[:n], self.demo[:n] = d["expert"], d["demo"]
        self.size, self.pos = n, int(d["pos"]) % self.capacity


def polyak_update(target: torch.nn.Module, source: torch.nn.Module, tau: float):
    """theta' <- tau theta + (1 - tau) theta' over the parameters (the nets' only buffers are the
    fixed input normalisation, identical in both)."""
    with torch.no_grad():
        for tp, p in zip(target.parameters(), source.parameters()):
            tp.mul_(1.0 - tau).add_(p, alpha=tau)


class TD3:
    """The TD3 learner: actor, twin critics, their targets and Adam optimisers."""

    def __init__(self, actor_lr, critic_lr, gamma, polyak_tau, policy_delay=2, target_noise=0.2,
                 target_noise_clip=0.5, grad_clip=0.0, bc_weight=0.0):
        self.actor = Actor()
        self.critic1, self.critic2 = Critic(), Critic()
        self.actor_targ = copy.deepcopy(self.actor)
        self.critic1_targ = copy.deepcopy(self.critic1)
        self.critic2_targ = copy.deepcopy(self.critic2)
        for net in (self.actor_targ, self.critic1_targ, self.critic2_targ):
            net.requires_grad_(False)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=actor_lr)
        self.critic_opt = torch.optim.Adam(
            list(self.critic1.parameters()) + list(self.critic2.parameters()), lr=critic_lr
        )
        self.gamma, self.tau = float(gamma), float(polyak_tau)
        self.policy_delay = int(policy_delay)
        self.target_noise, self.target_noise_clip = float(target_noise), float(target_noise_clip)
        self.grad_clip = float(grad_clip)
        self.bc_weight = float(bc_weight)
        self.updates = 0  #: critic updates so far (j in Algorithm 2)

    @classmethod
    def from_config(cls, cfg):
        return cls(cfg.actor_lr, cfg.critic_lr, cfg.gamma, cfg.polyak_tau, cfg.policy_delay,
                   cfg.target_noise, cfg.target_noise_clip, cfg.grad_clip, cfg.bc_weight)

    # ------------------------------------------------------------------------------------
    def act(self, obs) -> np.ndarray:
        """Deterministic actor mu(s) for a batch of raw observations (N, 8) -> (N, 4).

        With one torch thread (the default ``torch_threads``) a single observation takes ~60 us;
        with two, on a busy 2-core machine, milliseconds.
        """
        with torch.no_grad():
            return self.actor(torch.as_tensor(np.asarray(obs, np.float32))).numpy()

    def target(self, rew, next_obs, term) -> torch.Tensor:
        """Bellman target y(r, s', d) with target policy smoothing and clipped double-Q."""
        with torch.no_grad():
            a_next = self.actor_targ(next_obs)
            if self.target_noise > 0:
                eps = (torch.randn_like(a_next) * self.target_noise).clamp(
                    -self.target_noise_clip, self.target_noise_clip)
                a_next = (a_next + eps).clamp(-1.0, 1.0)
            q_next = torch.min(self.critic1_targ(next_obs, a_next),
                               self.critic2_targ(next_obs, a_next))
            return rew.unsqueeze(-1) + self.gamma * (1.0 - term.unsqueeze(-1)) * q_next

    def update(self, batch) -> Dict[str, float]:
        """One critic update, plus the delayed actor / target update every ``policy_delay``."""
        obs, act, rew, next_obs, term = batch[:5]
        y = self.target(rew, next_obs, term)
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
            actor_loss = -q_pi.mean()
            if self.bc_weight > 0 and len(batch) > 5:
                actor_loss = actor_loss + self.bc_weight * self.bc_loss(
                    obs, pi, q_pi, batch[5], batch[6], out)
            self.actor_opt.zero_grad(set_to_none=True)
            actor_loss.backward()
            if self.grad_clip > 0:
                torch.nn.utils.clip_grad_norm_(self.actor.parameters(), self.grad_clip)
            self.actor_opt.step()
            for p in self.critic1.parameters():
                p.requires_grad_(True)
            polyak_update(self.critic1_targ, self.critic1, self.tau)
            polyak_update(self.critic2_targ, self.critic2, self.tau)
            polyak_update(self.actor_targ, self.actor, self.tau)
            out["actor_loss"] = float(actor_loss.detach())
        return out

    def bc_loss(self, obs, pi, q_pi, expert, demo, out):
        """Behaviour cloning with a Q-filter (Nair et al. 2018, "Overcoming exploration in RL
        with demonstrations"): pull mu(s) toward the demonstrator's action only on demonstration
        samples where the critic rates that action higher than the actor's. Scaled by mean |Q| so
        the weight is independent of the reward scale (as in TD3+BC, Fujimoto and Gu 2021)."""
        with torch.no_grad():
            q_exp = self.critic1(obs, expert)
            mask = (demo.unsqueeze(-1) > 0) & (q_exp > q_pi)
            scale = q_pi.abs().mean().clamp_min(1e-3)
        sq = ((pi - expert) ** 2).sum(-1, keepdim=True)
        out["bc_share"] = float(mask.float().mean())
        return scale * (sq * mask).sum() / mask.sum().clamp_min(1)

    # ------------------------------------------------------------------------------------
    def state_dict(self):
        return {
            "actor": self.actor.state_dict(), "critic1": self.critic1.state_dict(),
            "critic2": self.critic2.state_dict(), "actor_targ": self.actor_targ.state_dict(),
            "critic1_targ": self.critic1_targ.state_dict(),
            "critic2_targ": self.critic2_targ.state_dict(),
            "actor_opt": self.actor_opt.state_dict(), "critic_opt": self.critic_opt.state_dict(),
            "updates": self.updates,
        }

    def load_state_dict(self, d):
        for name in ("actor", "critic1", "critic2", "actor_targ", "critic1_targ", "critic2_targ"):
            getattr(self, name).load_state_dict(d[name])
        self.actor_opt.load_state_dict(d["actor_opt"])
        self.critic_opt.load_state_dict(d["critic_opt"])
        self.updates = int(d["updates"])
