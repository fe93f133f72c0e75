"""n-step returns (gate_td3.buffers.NStepWindow, ``TrainConfig.n_step``): the window's transitions
against a brute-force reference over whole episodes, the gamma^m bootstrap of the target, old
buffers, and a tiny training run; docs/training.md, "scratch".
"""

import numpy as np
import pytest
import torch
from td3_oracle import PlainTD3

from gate_sim.core.sim_config import SimConfig
from gate_sim.envs.course_vec_env import VecGateFlight
from gate_td3.buffers import NStepWindow, ReplayBuffer
from gate_td3.config import TrainConfig
from gate_td3.td3 import TD3
from gate_td3.trainer import Trainer

GAMMA = 0.9


def _rows(groups):
    """Flatten push() output into sorted tuples (obs id, act id, ret, next id, term, m, expert)."""
    out = []
    for o, a, r, o2, d, m, e in groups:
        for i in range(len(r)):
            out.append((int(o[i, 0]), int(a[i, 0]), round(float(r[i]), 9), int(o2[i, 0]),
                        bool(d[i]), int(m[i]), None if e is None else int(e[i, 0])))
    return out


def _reference(episodes, n, gamma):
    """Every n-step transition of the recorded episodes, computed from scratch."""
    out = []
    for steps, terminated in episodes:
        T = len(steps)
        for t in range(T):
            m = min(n, T - t)
            ret = sum(gamma ** k * steps[t + k]["r"] for k in range(m))
            end = steps[t + m - 1]
            term = terminated and t + m == T
            out.append((steps[t]["o"], steps[t]["a"], round(ret, 9), end["o2"], term, m,
                        steps[t]["e"]))
    return out


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_window_matches_reference_over_random_episodes(n):
    rng = np.random.default_rng(n)
    E, T = 4, 60
    win = NStepWindow(E, n, GAMMA)
    got, episodes = [], []
    current = [[] for _ in range(E)]
    uid = 0
    for t in range(T):
        obs, act, nxt = np.zeros((E, 3)), np.zeros((E, 2)), np.zeros((E, 3))
        expert = np.zeros((E, 2)) if t < 20 else None  # a demonstration phase, then none
        rew = rng.normal(size=E)
        done = rng.random(E) < 0.15
        term = done & (rng.random(E) < 0.5)  # the rest of the ends are truncations
        for e in range(E):
            obs[e, 0], act[e, 0], nxt[e, 0] = uid, uid + 1, uid + 2
            if expert is not None:
                expert[e, 0] = uid + 3
            current[e].append(dict(o=uid, a=uid + 1, o2=uid + 2, r=float(rew[e]),
                                   e=None if expert is None else uid + 3))
            uid += 4
            if done[e]:
                episodes.append((current[e], bool(term[e])))
                current[e] = []
        got += _rows(win.push(obs, act, rew, nxt, term, done, expert))
    # open episodes at the end: only their complete (m = n) transitions were emitted
    ref = _reference(episodes, n, GAMMA)
    for steps in current:
        ref += [r for r in _reference([(steps, False)], n, GAMMA) if r[5] == n]
    assert sorted(got, key=repr) == sorted(ref, key=repr)


def test_window_one_drone_by_hand():
    win = NStepWindow(1, 3, GAMMA)
    o = lambda v: np.array([[float(v)]])  # noqa: E731
    f, t = np.array([False]), np.array([True])
    assert _rows(win.push(o(0), o(10), [1.0], o(100), f, f)) == []
    assert _rows(win.push(o(1), o(11), [2.0], o(101), f, f)) == []
    # window full: the transition from step 0, three rewards, bootstrap from s_3
    assert _rows(win.push(o(2), o(12), [4.0], o(102), f, f)) == [
        (0, 10, round(1 + GAMMA * 2 + GAMMA ** 2 * 4, 9), 102, False, 3, None)]
    # terminated: the two pending ones end at the final state, not bootstrapped
    assert sorted(_rows(win.push(o(3), o(13), [8.0], o(103), t, t))) == [
        (1, 11, round(2 + GAMMA * 4 + GAMMA ** 2 * 8, 9), 103, True, 3, None),
        (2, 12, round(4 + GAMMA * 8, 9), 103, True, 2, None),
        (3, 13, 8.0, 103, True, 1, None)]
    # a new episode starts with an empty window
    assert _rows(win.push(o(4), o(14), [1.0], o(104), f, f)) == []


def test_window_rejects_bad_horizon():
    with pytest.raises(ValueError, match="n-step"):
        NStepWindow(2, 0, 0.99)


def test_target_discounts_by_gamma_to_the_horizon():
    agent = TD3(1e-3, 1e-3, GAMMA, 5e-3, target_noise=0.0)
    nxt = torch.randn(16, 8)
    zero, term = torch.zeros(16), torch.zeros(16)
    q = agent.target(zero, nxt, term)  # gamma * min Q'
    for m in (1.0, 2.0, 4.0):
        y = agent.target(zero, nxt, term, torch.full((16,), m))
        torch.testing.assert_close(y, q * GAMMA ** (m - 1), rtol=1e-5, atol=1e-6)
    # terminated: no bootstrap whatever the horizon
    y = agent.target(torch.ones(16), nxt, torch.ones(16), torch.full((16,), 3.0))
    torch.testing.assert_close(y, torch.ones(16, 1))


@pytest.mark.parametrize("impl", ["plain", "fused"])
def test_update_uses_the_stored_horizon(impl):
    """The same batch with horizon 3 gives another critic loss than with horizon 1, and a
    horizon-1 batch gives exactly the one-step update."""
    def loss(horizon):
        torch.manual_seed(0)
        agent = {"plain": PlainTD3, "fused": TD3}[impl](1e-3, 1e-3, GAMMA, 5e-3)
        g = torch.Generator().manual_seed(1)
        b = [torch.randn(32, 8, generator=g), torch.rand(32, 4, generator=g) * 2 - 1,
             torch.randn(32, generator=g), torch.randn(32, 8, generator=g), torch.zeros(32),
             torch.zeros(32, 4), torch.zeros(32)]
        if horizon is not None:
            b.append(torch.full((32,), float(horizon)))
        return agent.update(tuple(b))["critic_loss"]

    assert loss(1) == loss(None)
    assert loss(3) != loss(1)


def test_old_buffer_state_loads_as_one_step():
    buf = ReplayBuffer(10)
    buf.add_batch(np.ones((3, 8)), np.zeros((3, 4)), np.ones(3), np.ones((3, 8)), np.zeros(3),
                  horizon=np.array([3, 2, 1]))
    d = buf.state_dict()
    np.testing.assert_array_equal(d["horizon"], [3, 2, 1])
    again = ReplayBuffer(10)
    again.load_state_dict(d)
    np.testing.assert_array_equal(again.horizon[:3], [3, 2, 1])
    del d["horizon"]  # a checkpoint written before n-step returns
    old = ReplayBuffer(10)
    old.load_state_dict(d)
    np.testing.assert_array_equal(old.horizon[:3], [1, 1, 1])


def test_trainer_stores_n_step_transitions():
    cfg = TrainConfig(num_envs=2, action_repeat=1, stochastic=False, total_steps=80,
                      learning_starts=10, batch_size=8, buffer_size=1000,
                      updates_per_decision=0.5, eval_episodes=4, eval_screen_episodes=0,
                      eval_every_s=1e9, torch_threads=1, n_step=3, demo_decisions=0,
                      bc_weight=0.0, report_episodes=0, sim={"max_episode_steps": 10})
    env = VecGateFlight(2, config=SimConfig.from_dict(cfg.sim, base=SimConfig(stochastic=False)))
    tr = Trainer(cfg, env)
    tr.train()
    h = tr.buffer.horizon[:tr.buffer.size]
    assert set(np.unique(h)) <= {1.0, 2.0, 3.0}
    assert (h == 3.0).mean() > 0.5  # most are full windows; episode ends give shorter ones
    assert tr.agent.updates > 0
    with pytest.raises(ValueError, match="n_step"):
        TrainConfig(n_step=0)
