"""The plain TD3 update, the oracle the fused update of :class:`gate_td3.td3.TD3` is tested
against (tests/test_td3_agent.py, tests/test_nstep.py, tests/test_scratch.py); docs/training.md,
"Fast updates".

Until issue 18 it was ``TD3(update_impl="plain")``: two :class:`gate_td3.networks.Critic`
modules and their targets, ``F.mse_loss`` per critic, the critic frozen by ``requires_grad`` for
the actor step, per-parameter Polyak (:func:`gate_td3.td3.polyak_update`) and Adam without
``fused``. It builds its nets in the same order as :class:`TD3`, so under the same torch seed
both start from the same weights, and it reads and writes the same checkpoint layout.
"""
import copy
from typing import Dict

import torch
import torch.nn.functional as F

from gate_td3.buffers import as_replay_batch
from gate_td3.td3 import TD3, polyak_update

#: the critic nets of the plain layout (the checkpoint keys of both learners)
CRITIC_NETS = ("critic1", "critic2", "critic1_targ", "critic2_targ")


class PlainTD3(TD3):
    """:class:`TD3` with the plain update: the same mathematics, one operation at a time."""

    update_impl = "plain"
    _adam_options = {}

    def __init__(self, *args, **kw):
        if kw.get("bf16"):
            raise ValueError("bf16 needs the fused update (gate_td3.td3.TD3)")
        super().__init__(*args, **kw)

    def _init_critics(self, critic1, critic2):
        self.critic1, self.critic2 = critic1, critic2
        self.critic1_targ = copy.deepcopy(self.critic1)
        self.critic2_targ = copy.deepcopy(self.critic2)
        for net in (self.critic1_targ, self.critic2_targ):
            net.requires_grad_(False)
        return list(self.critic1.parameters()) + list(self.critic2.parameters())

    def q1(self, obs, act) -> torch.Tensor:
        return self.critic1(obs, act)

    def q_targets(self, obs, act) -> torch.Tensor:
        return torch.stack([self.critic1_targ(obs, act), self.critic2_targ(obs, act)])

    def target(self, rew, next_obs, term, horizon=None) -> torch.Tensor:
        with torch.no_grad():
            a_next = self._smoothed_target_action(next_obs)
            q_next = torch.min(self.critic1_targ(next_obs, a_next),
                               self.critic2_targ(next_obs, a_next))
            return self._bellman(rew, term, q_next, horizon)

    def update(self, batch) -> Dict[str, float]:
        batch = as_replay_batch(batch)
        obs, act = batch.obs, batch.act
        y = self.target(batch.rew, batch.next_obs, batch.term, batch.horizon)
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

    def _critics_state_dict(self):
        d = {name: getattr(self, name).state_dict() for name in CRITIC_NETS}
        d["critic_opt"] = self.critic_opt.state_dict()
        return d

    def _load_critics_state_dict(self, d):
        for name in CRITIC_NETS:
            getattr(self, name).load_state_dict(d[name])
        return d["critic_opt"]
