"""The training loop (gate_td3.trainer): transition storage (timeouts bootstrap, crashes do not),
demonstration labels and when updates start. 2-drone runs of a few dozen steps.
"""

import numpy as np
import pytest
import torch

from gate_sim.core.reward import GROUND_CRASH, TIMEOUT
from gate_sim.core.sim_config import SimConfig
from gate_sim.envs.course_vec_env import VecGateFlight
from gate_td3.config import TrainConfig
from gate_td3.trainer import Trainer


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)
    yield


class Recorder:
    """Pass-through env that keeps what each step returned."""

    def __init__(self, env):
        self.env, self.num_envs, self.log = env, env.num_envs, []

    def reset(self, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        self.first = obs.copy()
        return obs, info

    def step(self, actions, repeat=1):
        out = self.env.step(actions, repeat)
        obs, rew, term, trunc, info = out
        self.log.append((np.array(actions), obs.copy(), rew.copy(), term.copy(), trunc.copy(),
                         {k: np.copy(v) for k, v in info.items()}))
        return out


@pytest.mark.parametrize("repeat", [1, 3])
def test_trainer_stores_timeouts_as_nonterminal(repeat):
    """Drone 0 hovers (zero action) until the 20-step timeout; drone 1 starts low and descends
    into the ground. Timeouts must be stored with term = 0 and the final (not the reset)
    observation as s'; the crash with term = 1."""
    sim = {"max_episode_steps": 20,
           "start_region": [[-6.0, -5.0], [-1.0, 1.0], [-1.35, -1.3], [-0.3, 0.3]]}
    cfg = TrainConfig(num_envs=2, action_repeat=repeat, stochastic=False, sim=sim,
                      total_steps=2 * repeat * 40, learning_starts=10**6, batch_size=32,
                      buffer_size=1000, eval_episodes=2, eval_screen_episodes=0,
                      eval_every_s=1e9, torch_threads=1)
    env = Recorder(VecGateFlight(2, config=SimConfig.from_dict(
        sim, base=SimConfig(stochastic=False))))
    trainer = Trainer(cfg, env)
    actions = np.array([[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0]])
    trainer.explore = lambda obs: (actions.copy(), None)
    trainer.train()
    buf = trainer.buffer
    n_steps = len(env.log)
    assert n_steps == 40 and buf.size == 80 and trainer.agent.updates == 0

    prev = env.first
    timeouts, crashes = [], []
    for t, (act, obs, rew, term, trunc, info) in enumerate(env.log):
        for i in range(2):
            row = 2 * t + i
            np.testing.assert_array_equal(buf.obs[row], prev[i])
            np.testing.assert_array_equal(buf.act[row], act[i])
            assert buf.rew[row] == pytest.approx(rew[i] * cfg.reward_scale)
            assert buf.term[row] == float(term[i])
            if term[i] or trunc[i]:
                assert i in info["done_index"]
                np.testing.assert_array_equal(buf.next_obs[row], info["final_observation"][i])
                assert not np.array_equal(buf.next_obs[row], obs[i])  # not the reset one
                (crashes if term[i] else timeouts).append((row, int(info["outcome"][i])))
            else:
                np.testing.assert_array_equal(buf.next_obs[row], obs[i])
        prev = obs
    assert timeouts and crashes, (timeouts, crashes)
    assert all(o == TIMEOUT for _, o in timeouts) and all(o == GROUND_CRASH for _, o in crashes)
    assert all(buf.term[r] == 0.0 for r, _ in timeouts)
    assert all(buf.term[r] == 1.0 for r, _ in crashes)
    assert trainer.episodes == len(timeouts) + len(crashes)

    # Bellman targets: the timeout bootstraps from its final observation, the crash does not
    rows_t = [r for r, _ in timeouts]
    rows_c = [r for r, _ in crashes]
    agent = trainer.agent
    for rows, bootstraps in ((rows_t, True), (rows_c, False)):
        rew = torch.from_numpy(buf.rew[rows])
        y = agent.target(rew, torch.from_numpy(buf.next_obs[rows]),
                         torch.from_numpy(buf.term[rows]))
        if bootstraps:
            assert torch.all(y[:, 0] != rew)
        else:
            torch.testing.assert_close(y[:, 0], rew, rtol=0, atol=0)


def test_trainer_updates_and_demo_labels():
    """Demo decisions store the PD label; updates start once learning_starts and batch_size are
    met."""
    cfg = TrainConfig(num_envs=2, action_repeat=1, stochastic=False, total_steps=40,
                      demo_decisions=10, learning_starts=20, batch_size=16, buffer_size=1000,
                      updates_per_decision=0.5, eval_episodes=2, eval_screen_episodes=0,
                      eval_every_s=1e9, torch_threads=1, sim={"max_episode_steps": 20})
    env = VecGateFlight(2, config=SimConfig.from_dict(cfg.sim, base=SimConfig(stochastic=False)))
    trainer = Trainer(cfg, env)
    trainer.train()
    buf = trainer.buffer
    assert buf.size == 40 and trainer.decisions == 40 and trainer.steps == 40
    np.testing.assert_array_equal(buf.demo[:10], 1.0)
    np.testing.assert_array_equal(buf.demo[10:], 0.0)
    from gate_policy.pd import PDController

    np.testing.assert_allclose(buf.expert[:10], PDController()(buf.obs[:10]), atol=1e-6)
    # updates once 20 transitions are stored: after env steps 10..20 (11 steps of 2 drones) at
    # 0.5 updates per decision
    assert trainer.agent.updates == 11
    assert len(trainer.history) == 1 and trainer.history[-1]["steps"] == 40


def test_trainer_evaluates_by_step_count():
    """eval_every_steps: one evaluation at each multiple of the step grid once learning has
    started (not by wall time), plus the final one; a resumed trainer keeps the same grid."""
    cfg = TrainConfig(num_envs=2, action_repeat=1, stochastic=False, total_steps=130,
                      learning_starts=10, batch_size=8, buffer_size=1000, eval_episodes=2,
                      eval_screen_episodes=0, eval_every_s=1e9, eval_every_steps=40,
                      torch_threads=1, sim={"max_episode_steps": 20})
    env = VecGateFlight(2, config=SimConfig.from_dict(cfg.sim, base=SimConfig(stochastic=False)))
    trainer = Trainer(cfg, env)
    trainer.train(total_steps=90)
    assert [r["steps"] for r in trainer.history] == [40, 80, 90]
    trainer.train(total_steps=130)
    assert [r["steps"] for r in trainer.history] == [40, 80, 90, 120, 130]


def test_trainer_pretrains_on_the_racers_demonstrations():
    """demonstrator 'racer' on a course: the labels are the racer's on all 16 inputs, and
    bc_pretrain_updates clone steps run once, when the last demonstration is stored, bringing
    the actor close to the labels (and the target actor equal to it)."""
    from gate_policy.racer import Racer
    from gate_sim.envs.course_vec_env import VecGateCourse

    cfg = TrainConfig(num_envs=4, action_repeat=5, total_steps=5 * 4 * 40, course="random:5",
                      observation="gate+next+passed", demonstrator="racer", demo_decisions=80,
                      learning_starts=10_000, bc_pretrain_updates=300, batch_size=32,
                      actor_lr=1e-3, buffer_size=1000, eval_episodes=2, eval_screen_episodes=0,
                      eval_every_s=1e9, torch_threads=1)
    env = VecGateCourse(4, course="random:5", observation="gate+next+passed",
                        config=SimConfig(stochastic=True))
    trainer = Trainer(cfg, env)
    before = torch.nn.utils.parameters_to_vector(trainer.agent.actor.parameters()).clone()
    calls = []
    real = trainer.agent.clone_step
    trainer.agent.clone_step = lambda b: calls.append(trainer.decisions) or real(b)
    trainer.train()
    buf = trainer.buffer
    np.testing.assert_array_equal(buf.demo[:80], 1.0)
    np.testing.assert_array_equal(buf.demo[80:buf.size], 0.0)
    np.testing.assert_allclose(buf.expert[:80], Racer()(buf.obs[:80]), atol=1e-6)
    assert calls == [80] * 300
    after = torch.nn.utils.parameters_to_vector(trainer.agent.actor.parameters())
    assert not torch.equal(before, after)
    for a, b in zip(trainer.agent.actor.parameters(), trainer.agent.actor_targ.parameters()):
        torch.testing.assert_close(a, b)
    with torch.no_grad():
        pi = trainer.agent.actor(torch.from_numpy(buf.obs[:80]))
    err = float(((pi - torch.from_numpy(buf.expert[:80])) ** 2).sum(-1).mean())
    assert err < 0.5 * float((torch.from_numpy(buf.expert[:80]) ** 2).sum(-1).mean()), err


def test_bc_anchor_schedule():
    """bc_anchor_weight holds through the demonstrations and falls linearly to 0 over
    bc_anchor_decisions after the last."""
    cfg = TrainConfig(demo_decisions=100, bc_anchor_weight=2.0, bc_anchor_decisions=50,
                      torch_threads=1)
    tr = Trainer(cfg, VecGateFlight(2, config=SimConfig(stochastic=False)))
    got = []
    for d in (0, 100, 125, 150, 400):
        tr.decisions = d
        got.append(tr.bc_anchor())
    assert got == [2.0, 2.0, 1.0, 0.0, 0.0]
    tr.cfg = cfg.replace(bc_anchor_weight=0.0)
    tr.decisions = 0
    assert tr.bc_anchor() == 0.0
