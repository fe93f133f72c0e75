"""The replay buffer (:class:`ReplayBuffer`), its sampled batch (:class:`ReplayBatch`) and the
n-step window that turns vector steps into stored transitions (:class:`NStepWindow`);
docs/training.md.

A checkpoint's ``buffer`` entry is :meth:`ReplayBuffer.state_dict` (numpy arrays of the filled
rows and ``pos``); buffers saved before n-step returns (no ``horizon``) load as one-step.
"""
from __future__ import annotations

from typing import NamedTuple, Optional

import numpy as np
import torch

from gate_sim.core import spec


class ReplayBatch(NamedTuple):
    """A batch of transitions, as :meth:`ReplayBuffer.sample` returns it (float32 tensors, B
    rows). ``expert`` / ``demo`` (behaviour cloning) and ``horizon`` (n-step returns) may be None:
    no demonstrations, one-step transitions."""

    obs: torch.Tensor  #: s (B, obs_dim)
    act: torch.Tensor  #: a (B, 4)
    rew: torch.Tensor  #: r (B,), the n-step return where ``horizon`` > 1
    next_obs: torch.Tensor  #: s' (B, obs_dim), the state ``horizon`` decisions later
    term: torch.Tensor  #: d (B,): 1 where terminated (a truncation bootstraps)
    expert: Optional[torch.Tensor] = None  #: the demonstrator's action (B, 4)
    demo: Optional[torch.Tensor] = None  #: 1 where ``expert`` is valid (B,)
    horizon: Optional[torch.Tensor] = None  #: decisions summed in ``rew`` (B,); None = 1


def as_replay_batch(batch) -> ReplayBatch:
    """``batch`` as a :class:`ReplayBatch`: itself, or a sequence in its field order (the first
    five fields, then optionally ``expert``, ``demo`` and ``horizon``)."""
    return batch if isinstance(batch, ReplayBatch) else ReplayBatch(*batch)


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

    def sample(self, batch_size) -> ReplayBatch:
        """``batch_size`` transitions drawn uniformly, with replacement, from the filled rows."""
        idx = self.rng.integers(0, self.size, size=int(batch_size))
        return ReplayBatch(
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

