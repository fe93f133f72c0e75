"""Unit tests of the TD3 learner (gate_td3.td3): Bellman target, delayed updates and Polyak
averaging, Ornstein-Uhlenbeck exploration (gate_td3.action_noise), the replay buffer
(gate_td3.buffers) and Q-filtered behaviour cloning; the fused update against the plain oracle
(tests/td3_oracle.py: same mathematics, checkpoints of either layout), bf16 opt-in, the
deprecated ``update_impl`` and old import paths, and the 12-input (course) learner.

Everything here is small: random batches of 64 (256 for the equivalence tests) and a few hundred
OU samples per chain.
"""
import copy
import io
import math

import numpy as np
import pytest
import torch
from td3_oracle import PlainTD3

from gate_sim.core import spec
from gate_td3.action_noise import OUNoise
from gate_td3.buffers import ReplayBatch, ReplayBuffer
from gate_td3.config import TrainConfig
from gate_td3.networks import Critic
from gate_td3.td3 import TD3, polyak_update

#: the learners: the plain oracle (tests/td3_oracle.py) and the one production update
IMPLS = ("plain", "fused")

NETS = ("actor", "critic1", "critic2", "actor_targ", "critic1_targ", "critic2_targ")

B = 64


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)
    yield


def make_agent(impl="plain", **kw):
    """A learner: the plain oracle (:class:`PlainTD3`) unless ``impl`` is ``"fused"``
    (:class:`TD3`)."""
    args = dict(actor_lr=1e-3, critic_lr=1e-3, gamma=0.9, polyak_tau=0.1, policy_delay=2,
                target_noise=0.0, target_noise_clip=0.5)
    args.update(kw)
    return {"plain": PlainTD3, "fused": TD3}[impl](**args)


def net_params(agent, name):
    """Parameters of one net (NETS) in the plain (Critic / Actor) layout, on either path."""
    return [v.detach().clone() for k, v in agent.state_dict()[name].items()
            if not k.startswith("norm.")]


def online_critic_params(agent):
    if agent.update_impl == "fused":
        return list(agent.critics.parameters())
    return list(agent.critic1.parameters()) + list(agent.critic2.parameters())


def target_net_params(agent):
    nets = [agent.actor_targ] + ([agent.critics_targ] if agent.update_impl == "fused"
                                 else [agent.critic1_targ, agent.critic2_targ])
    return [p for n in nets for p in n.parameters()]


def observations(n, seed=0):
    """Observations spread over the task's range (positions in bounds, moderate rates)."""
    rng = np.random.default_rng(seed)
    low = np.r_[spec.BOUNDS_M[:, 0], -np.pi, -spec.ACTION_SCALE]
    high = np.r_[spec.BOUNDS_M[:, 1], np.pi, spec.ACTION_SCALE]
    return torch.as_tensor(rng.uniform(low, high, (n, spec.STATE_DIM)), dtype=torch.float32)


def make_batch(n=B, seed=0, term=None):
    g = torch.Generator().manual_seed(seed)
    obs, next_obs = observations(n, seed), observations(n, seed + 100)
    act = torch.rand((n, 4), generator=g) * 2 - 1
    rew = torch.randn(n, generator=g)
    if term is None:
        term = (torch.rand(n, generator=g) < 0.3).float()
    return obs, act, rew, next_obs, term


def params(net):
    return [p.detach().clone() for p in net.parameters()]


def same(a, b):
    return all(torch.equal(x, y) for x, y in zip(a, b))


def perturb(net, scale=0.05, seed=1):
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in net.parameters():
            p.add_(torch.randn(p.shape, generator=g) * scale)


# ------------------------------------------------------------------------------------------------
# Bellman target
# ------------------------------------------------------------------------------------------------


def manual_target(agent, rew, next_obs, term, a_next=None):
    with torch.no_grad():
        if a_next is None:
            a_next = agent.actor_targ(next_obs)
        q = torch.min(agent.critic1_targ(next_obs, a_next), agent.critic2_targ(next_obs, a_next))
        return rew[:, None] + agent.gamma * (1.0 - term[:, None]) * q


def test_target_clipped_double_q_from_target_nets():
    agent = make_agent(gamma=0.97)
    # make targets differ from the online nets (and the two critics from each other), so that a
    # target computed with the online nets, or with one critic only, would not match
    for net, seed in ((agent.actor_targ, 1), (agent.critic1_targ, 2), (agent.critic2_targ, 3)):
        perturb(net, seed=seed)
    obs, act, rew, next_obs, term = make_batch()
    y = agent.target(rew, next_obs, term)
    assert y.shape == (B, 1)
    torch.testing.assert_close(y, manual_target(agent, rew, next_obs, term), rtol=1e-6, atol=1e-6)

    with torch.no_grad():  # the min picks either critic somewhere (the test is meaningful)
        a2 = agent.actor_targ(next_obs)
        q1, q2 = agent.critic1_targ(next_obs, a2), agent.critic2_targ(next_obs, a2)
    assert (q1 < q2).any() and (q2 < q1).any()
    with torch.no_grad():
        q_online = torch.min(agent.critic1(next_obs, agent.actor(next_obs)),
                             agent.critic2(next_obs, agent.actor(next_obs)))
    y_online = rew[:, None] + agent.gamma * (1 - term[:, None]) * q_online
    assert not torch.allclose(y, y_online)


def test_target_terminal_is_reward_and_nonterminal_bootstraps():
    agent = make_agent()
    obs, act, rew, next_obs, _ = make_batch()
    y_done = agent.target(rew, next_obs, torch.ones(B))
    torch.testing.assert_close(y_done, rew[:, None], rtol=0, atol=0)
    y_live = agent.target(rew, next_obs, torch.zeros(B))
    assert torch.all(y_live != rew[:, None])


def test_target_no_grad():
    agent = make_agent()
    obs, act, rew, next_obs, term = make_batch()
    assert not agent.target(rew, next_obs, term).requires_grad


@pytest.mark.parametrize("z, expected_eps", [(10.0, 0.5), (-10.0, -0.5), (0.5, 0.1)])
def test_target_smoothing_noise_clipped(monkeypatch, z, expected_eps):
    """a' = clip(mu'(s') + clip(sigma z, -c, c), -1, 1) with z from torch.randn_like."""
    agent = make_agent(target_noise=0.2, target_noise_clip=0.5)
    with torch.no_grad():  # saturate mu' on axis 0 (+1) and axis 1 (-1), keep axes 2, 3 small
        agent.actor_targ.l3.bias[:] = torch.tensor([20.0, -20.0, 0.0, 0.0])
    obs, act, rew, next_obs, term = make_batch()
    seen = {}
    orig = agent.critic1_targ.forward

    def spy(o, a):
        seen["a"] = a.clone()
        return orig(o, a)

    monkeypatch.setattr(agent.critic1_targ, "forward", spy)
    monkeypatch.setattr(torch, "randn_like", lambda t: torch.full_like(t, z))
    y = agent.target(rew, next_obs, term)
    with torch.no_grad():
        mu = agent.actor_targ(next_obs)
    expected = (mu + expected_eps).clamp(-1.0, 1.0)
    torch.testing.assert_close(seen["a"], expected, rtol=0, atol=1e-7)
    assert seen["a"].min() >= -1.0 and seen["a"].max() <= 1.0
    torch.testing.assert_close(y, manual_target(agent, rew, next_obs, term, expected),
                               rtol=1e-6, atol=1e-6)


def test_target_smoothing_noise_statistics(monkeypatch):
    """With real Gaussian noise: a' within [-1, 1], |a' - mu'| <= c, spread ~ sigma."""
    agent = make_agent(target_noise=0.2, target_noise_clip=0.3)
    seen = {}
    orig = agent.critic1_targ.forward

    def spy(o, a):
        seen["a"] = a.clone()
        return orig(o, a)

    monkeypatch.setattr(agent.critic1_targ, "forward", spy)
    next_obs = observations(4096, 5)
    agent.target(torch.zeros(4096), next_obs, torch.zeros(4096))
    with torch.no_grad():
        mu = agent.actor_targ(next_obs)
    d = seen["a"] - mu
    assert seen["a"].min() >= -1.0 and seen["a"].max() <= 1.0
    assert d.abs().max() <= 0.3 + 1e-6
    assert d.abs().max() > 0.29  # the clip is reached
    # initial actions are ~0, so the clamp to [-1, 1] is inactive: std of N(0, .2) clipped at
    # 1.5 sigma
    assert 0.14 < float(d.std()) < 0.2
    assert abs(float(d.mean())) < 0.01


# ------------------------------------------------------------------------------------------------
# Delayed policy update and Polyak averaging
# ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("impl", IMPLS)
def test_delayed_update_and_polyak_targets(impl):
    tau = 0.1
    agent = make_agent(polyak_tau=tau, policy_delay=2, impl=impl)
    batch = ReplayBatch(*make_batch())
    names = ("actor_targ", "critic1_targ", "critic2_targ")
    t0 = {n: net_params(agent, n) for n in names}
    actor0, c1_0, c2_0 = (net_params(agent, n) for n in ("actor", "critic1", "critic2"))

    out1 = agent.update(batch)
    assert agent.updates == 1
    assert "actor_loss" not in out1 and math.isfinite(out1["critic_loss"])
    assert same(net_params(agent, "actor"), actor0), "actor changed on a non-delayed update"
    for n in names:
        assert same(net_params(agent, n), t0[n]), "%s changed on update 1" % n
    assert not same(net_params(agent, "critic1"), c1_0)
    assert not same(net_params(agent, "critic2"), c2_0)

    obs = batch.obs
    with torch.no_grad():
        pi_before = agent.actor(obs).clone()
    out2 = agent.update(batch)
    assert agent.updates == 2 and "actor_loss" in out2
    assert not same(net_params(agent, "actor"), actor0), "actor not updated on update 2"
    for n, online in (("actor_targ", "actor"), ("critic1_targ", "critic1"),
                      ("critic2_targ", "critic2")):
        for old, new, src in zip(t0[n], net_params(agent, n), net_params(agent, online)):
            torch.testing.assert_close(new, (1 - tau) * old + tau * src, rtol=1e-6, atol=1e-7)
    # gradient *ascent* on Q1 (with the critic of this update): the actor's new action scores higher
    with torch.no_grad():
        q_new = agent.q1(obs, agent.actor(obs)).mean()
        q_old = agent.q1(obs, pi_before).mean()
    assert q_new > q_old
    # the critic was frozen only for the actor step
    assert all(p.requires_grad for p in online_critic_params(agent))
    assert not any(p.requires_grad for p in target_net_params(agent))

    t2 = {n: net_params(agent, n) for n in names}
    actor2 = net_params(agent, "actor")
    assert "actor_loss" not in agent.update(batch)  # update 3: targets and actor still
    assert same(net_params(agent, "actor"), actor2)
    for n in names:
        assert same(net_params(agent, n), t2[n])
    assert "actor_loss" in agent.update(batch)  # update 4
    assert not same(net_params(agent, "actor_targ"), t2["actor_targ"])


@pytest.mark.parametrize("impl", IMPLS)
def test_policy_delay_three(impl):
    agent = make_agent(policy_delay=3, impl=impl)
    batch = make_batch()
    got = ["actor_loss" in agent.update(batch) for _ in range(6)]
    assert got == [False, False, True, False, False, True]


@pytest.mark.parametrize("impl", IMPLS)
def test_update_critic_regresses_to_target(impl):
    """Repeated critic steps on one batch reduce the critic loss (sign of the critic step)."""
    agent = make_agent(critic_lr=1e-3, policy_delay=10_000, impl=impl)
    batch = make_batch()
    first = agent.update(batch)["critic_loss"]
    for _ in range(30):
        last = agent.update(batch)["critic_loss"]
    assert last < 0.5 * first


def test_polyak_update_rule():
    src, targ = Critic(), Critic()
    perturb(src, scale=0.5)
    t0, s0 = params(targ), params(src)
    polyak_update(targ, src, 0.3)
    for old, s, new in zip(t0, s0, targ.parameters()):
        torch.testing.assert_close(new.detach(), 0.7 * old + 0.3 * s, rtol=1e-6, atol=1e-7)
    assert same(params(src), s0)  # source untouched

    polyak_update(targ, src, 1.0)
    assert all(torch.equal(a, b) for a, b in zip(targ.parameters(), src.parameters()))
    t1 = params(targ)
    perturb(src, seed=7)
    polyak_update(targ, src, 0.0)
    assert same(params(targ), t1)


# ------------------------------------------------------------------------------------------------
# Ornstein-Uhlenbeck exploration noise
# ------------------------------------------------------------------------------------------------


def test_ou_stationary_statistics():
    sigma, theta = 0.15, 0.2
    ou = OUNoise(256, 4, sigma=sigma, theta=theta, rng=np.random.default_rng(0))
    for _ in range(60):  # burn-in: variance reaches 1 - 0.8^120 of stationary
        ou.sample()
    xs = np.stack([ou.sample() for _ in range(600)])  # (T, 256, 4)
    expected_std = sigma / math.sqrt(theta * (2 - theta))
    assert expected_std == pytest.approx(0.25)
    assert xs.std() == pytest.approx(expected_std, rel=0.03)
    assert abs(xs.mean()) < 0.01
    a, b = xs[:-1].ravel() - xs.mean(), xs[1:].ravel() - xs.mean()
    lag1 = float(np.mean(a * b) / np.sqrt(np.mean(a * a) * np.mean(b * b)))
    assert lag1 == pytest.approx(1 - theta, abs=0.02)
    # every axis and drone has its own process (no shared draws)
    flat = xs.reshape(len(xs), -1)
    corr = np.corrcoef(flat[:, 0], flat[:, 1])[0, 1]
    assert abs(corr) < 0.25


def test_ou_mean_reversion_to_mu():
    ou = OUNoise(64, 4, sigma=0.1, theta=0.3, mu=0.5, rng=np.random.default_rng(1))
    xs = np.stack([ou.sample() for _ in range(300)])[50:]
    assert xs.mean() == pytest.approx(0.5, abs=0.02)


def test_ou_reset_rows():
    ou = OUNoise(5, 4, rng=np.random.default_rng(2))
    for _ in range(10):
        ou.sample()
    before = ou.x.copy()
    assert np.all(before != 0)
    ou.reset(np.array([1, 3]))
    assert np.all(ou.x[[1, 3]] == 0.0)
    np.testing.assert_array_equal(ou.x[[0, 2, 4]], before[[0, 2, 4]])
    ou.reset()
    assert np.all(ou.x == 0.0)
    # sample returns a copy: changing it does not change the process
    s = ou.sample()
    s[:] = 99.0
    assert np.all(ou.x != 99.0)


# ------------------------------------------------------------------------------------------------
# The learner's networks, act() and state
# ------------------------------------------------------------------------------------------------


def test_act_matches_actor():
    """act() is the actor's forward pass, also after an update changes the weights."""
    agent = make_agent()
    for layer in (agent.actor.l1, agent.actor.l2, agent.actor.l3):
        torch.nn.init.normal_(layer.weight, 0.0, 0.2)
    for n in (5, 300):
        obs = observations(n).numpy()
        a = agent.act(obs)
        assert a.shape == (n, 4) and a.dtype == np.float32
        ref = agent.actor(torch.as_tensor(obs)).detach().numpy()
        assert np.abs(ref).max() > 0.1  # a non-trivial output
        np.testing.assert_array_equal(a, ref)
    obs = observations(64).numpy()
    before = agent.act(obs[:5])
    buf = ReplayBuffer(64, rng=np.random.default_rng(0))
    buf.add_batch(obs, np.zeros((64, 4)), np.ones(64), obs, np.zeros(64))
    agent.update(buf.sample(32))
    np.testing.assert_array_equal(agent.act(obs[:5]), before)  # critics only
    agent.update(buf.sample(32))  # the 2nd update moves the actor
    after = agent.act(obs[:5])
    assert not np.array_equal(after, before)
    np.testing.assert_array_equal(after, agent.actor(torch.as_tensor(obs[:5])).detach().numpy())


@pytest.mark.parametrize("impl", IMPLS)
def test_targets_start_equal_to_online(impl):
    agent = make_agent(impl=impl)
    for online in ("actor", "critic1", "critic2"):
        assert same(net_params(agent, online), net_params(agent, online + "_targ"))
    assert agent.actor_targ is not agent.actor
    assert not same(net_params(agent, "critic1"), net_params(agent, "critic2"))  # twins
    assert not set(map(id, online_critic_params(agent))) & set(map(id, target_net_params(agent)))


@pytest.mark.parametrize("impl", IMPLS)
def test_td3_state_dict_round_trip(impl):
    a1 = make_agent(impl=impl)
    batch = make_batch()
    for _ in range(2):
        a1.update(batch)
    a2 = make_agent(impl=impl)
    a2.load_state_dict(copy.deepcopy(a1.state_dict()))
    assert a2.updates == 2
    for n in NETS:
        assert same(net_params(a1, n), net_params(a2, n)), n
    torch.manual_seed(5)
    o1 = a1.update(batch)
    torch.manual_seed(5)
    o2 = a2.update(batch)
    assert o1 == o2  # optimiser state restored too


def test_from_config_wires_hyperparameters():
    cfg = TrainConfig(actor_lr=1e-4, critic_lr=3e-4, gamma=0.95, polyak_tau=0.02, policy_delay=3,
                      target_noise=0.1, target_noise_clip=0.3, grad_clip=1.0, bc_weight=0.5)
    agent = TD3.from_config(cfg)
    assert agent.update_impl == "fused" and agent.obs_dim == 8 and not agent.bf16
    assert agent.actor_opt.param_groups[0]["lr"] == 1e-4
    assert agent.critic_opt.param_groups[0]["lr"] == 3e-4
    assert (agent.gamma, agent.tau, agent.policy_delay) == (0.95, 0.02, 3)
    assert (agent.target_noise, agent.target_noise_clip) == (0.1, 0.3)
    assert (agent.grad_clip, agent.bc_weight) == (1.0, 0.5)
    # one optimiser over both critics
    opt_params = [p for g in agent.critic_opt.param_groups for p in g["params"]]
    assert set(map(id, opt_params)) == set(map(id, online_critic_params(agent)))
    assert agent.critic_opt.param_groups[0]["fused"] is True


# ------------------------------------------------------------------------------------------------
# Replay buffer
# ------------------------------------------------------------------------------------------------


def fill(buf, start, n, expert=False):
    obs = np.tile(np.arange(start, start + n, dtype=np.float32)[:, None], (1, 8))
    act = np.full((n, 4), 0.5, np.float32)
    rew = np.arange(start, start + n, dtype=np.float32)
    term = (np.arange(start, start + n) % 2).astype(np.float32)
    buf.add_batch(obs, act, rew, obs + 1000, term,
                  np.full((n, 4), -0.25, np.float32) if expert else None)


def test_replay_ring_wrap():
    buf = ReplayBuffer(5, rng=np.random.default_rng(0))
    fill(buf, 1, 3, expert=True)
    assert (buf.size, buf.pos) == (3, 3)
    fill(buf, 4, 3)  # 4, 5 go to slots 3, 4; 6 wraps to slot 0
    assert (buf.size, buf.pos) == (5, 1)
    np.testing.assert_array_equal(buf.rew, [6, 2, 3, 4, 5])
    np.testing.assert_array_equal(buf.obs[:, 0], [6, 2, 3, 4, 5])
    np.testing.assert_array_equal(buf.next_obs[:, 0], [1006, 1002, 1003, 1004, 1005])
    np.testing.assert_array_equal(buf.term, [0, 0, 1, 0, 1])
    # the overwritten slot 0 is no longer a demo
    np.testing.assert_array_equal(buf.demo, [0, 1, 1, 0, 0])
    fill(buf, 7, 7)  # a batch longer than the buffer: the last 5 survive
    assert (buf.size, buf.pos) == (5, 3)
    assert sorted(buf.rew.tolist()) == [9, 10, 11, 12, 13]


def test_replay_sample_only_filled():
    buf = ReplayBuffer(100, rng=np.random.default_rng(0))
    fill(buf, 1, 10)
    obs, act, rew, next_obs, term, expert, demo, horizon = buf.sample(1000)
    assert obs.shape == (1000, 8) and act.shape == (1000, 4) and rew.shape == (1000,)
    assert all(t.dtype == torch.float32
               for t in (obs, act, rew, next_obs, term, expert, demo, horizon))
    assert torch.all(horizon == 1.0)  # one-step transitions unless add_batch says otherwise
    assert set(rew.tolist()) == set(range(1, 11))  # never an empty (zero) slot, every filled one
    torch.testing.assert_close(next_obs[:, 0], obs[:, 0] + 1000)  # rows stay aligned
    torch.testing.assert_close(term, (rew % 2))


def test_replay_state_dict_round_trip():
    buf = ReplayBuffer(8, rng=np.random.default_rng(0))
    fill(buf, 1, 6, expert=True)
    fill(buf, 7, 5)  # wrapped: size 8, pos 3
    d = buf.state_dict()
    other = ReplayBuffer(8, rng=np.random.default_rng(0))
    other.load_state_dict(copy.deepcopy(d))
    assert (other.size, other.pos) == (buf.size, buf.pos) == (8, 3)
    for k in ("obs", "act", "rew", "next_obs", "term", "expert", "demo"):
        np.testing.assert_array_equal(getattr(other, k), getattr(buf, k), err_msg=k)
    for x, y in zip(buf.sample(32), other.sample(32)):
        assert torch.equal(x, y)
    # a partly filled buffer into a larger one
    small = ReplayBuffer(4)
    fill(small, 1, 2)
    big = ReplayBuffer(10)
    big.load_state_dict(small.state_dict())
    assert (big.size, big.pos) == (2, 2)
    np.testing.assert_array_equal(big.rew[:2], [1, 2])
    with pytest.raises(ValueError, match="capacity"):
        ReplayBuffer(4).load_state_dict(d)


# ------------------------------------------------------------------------------------------------
# Q-filtered behaviour cloning
# ------------------------------------------------------------------------------------------------


class FixedQ(torch.nn.Module):
    def __init__(self, q):
        super().__init__()
        self.q = q

    def forward(self, obs, act):
        return self.q.clone()


def bc_setup(q_expert, q_pi_value, demo):
    agent = make_agent(bc_weight=1.0)
    n = len(demo)
    obs = observations(n)
    pi = torch.zeros((n, 4), requires_grad=True)
    expert = torch.full((n, 4), 0.5)
    q_pi = torch.full((n, 1), q_pi_value)
    agent.critic1 = FixedQ(torch.as_tensor(q_expert, dtype=torch.float32).reshape(n, 1))
    return agent, obs, pi, q_pi, expert, torch.as_tensor(demo, dtype=torch.float32)


def test_bc_zero_when_actor_rated_higher():
    agent, obs, pi, q_pi, expert, demo = bc_setup([0.0, 1.0, -3.0], 2.0, [1, 1, 1])
    out = {}
    loss = agent.bc_loss(obs, pi, q_pi, expert, demo, out)
    assert float(loss.detach()) == 0.0 and out["bc_share"] == 0.0
    loss.backward()
    assert pi.grad is None or torch.all(pi.grad == 0)


def test_bc_pulls_toward_expert_when_expert_rated_higher():
    # rows: expert better (demo), expert better but not a demo, actor better (demo)
    agent, obs, pi, q_pi, expert, demo = bc_setup([5.0, 5.0, -5.0], 2.0, [1, 0, 1])
    out = {}
    loss = agent.bc_loss(obs, pi, q_pi, expert, demo, out)
    # scale mean|Q_pi| = 2, one masked row with |pi - expert|^2 = 4 * 0.25
    assert float(loss.detach()) == pytest.approx(2.0 * 1.0)
    assert out["bc_share"] == pytest.approx(1 / 3)
    loss.backward()
    g = pi.grad
    assert torch.all(g[1:] == 0)  # only the filtered demo row is cloned
    assert torch.all(g[0] < 0)  # descent moves pi (0) toward the expert (+0.5)
    with torch.no_grad():
        stepped = pi - 0.1 * g
    assert (stepped[0] - expert[0]).abs().max() < (pi[0] - expert[0]).abs().max()


def test_bc_scale_floor():
    agent, obs, pi, q_pi, expert, demo = bc_setup([1.0], 0.0, [1])
    loss = agent.bc_loss(obs, pi, q_pi, expert, demo, {})
    assert float(loss.detach()) == pytest.approx(1e-3 * 1.0)  # mean|Q| clamped at 1e-3


@pytest.mark.parametrize("impl", IMPLS)
def test_update_with_demo_batch_reports_bc_share(impl):
    agent = make_agent(bc_weight=1.0, impl=impl)
    obs, act, rew, next_obs, term = make_batch()
    expert, demo = torch.zeros(B, 4), torch.ones(B)
    agent.update((obs, act, rew, next_obs, term, expert, demo))
    out = agent.update((obs, act, rew, next_obs, term, expert, demo))
    assert 0.0 <= out["bc_share"] <= 1.0 and math.isfinite(out["actor_loss"])
    plain = make_agent(bc_weight=0.0)
    plain.update((obs, act, rew, next_obs, term, expert, demo))
    assert "bc_share" not in plain.update((obs, act, rew, next_obs, term, expert, demo))


# ------------------------------------------------------------------------------------------------
# The fused update path: the plain path's mathematics, and checkpoints of either layout
# ------------------------------------------------------------------------------------------------


def demo_batch(n=256, seed=0, obs_dim=8):
    """A batch as the replay buffer samples it, with half of it demonstrations."""
    g = torch.Generator().manual_seed(seed)
    obs = observations(n, seed)
    next_obs = observations(n, seed + 100)
    if obs_dim > 8:
        extra = torch.randn((n, obs_dim - 8), generator=g)
        obs, next_obs = torch.cat([obs, extra], 1), torch.cat([next_obs, extra], 1)
    act = torch.rand((n, 4), generator=g) * 2 - 1
    rew = torch.randn(n, generator=g)
    term = (torch.rand(n, generator=g) < 0.1).float()
    expert = torch.rand((n, 4), generator=g) * 2 - 1
    demo = (torch.rand(n, generator=g) < 0.5).float()
    return obs, act, rew, next_obs, term, expert, demo


def equivalence_pair(**kw):
    """A plain and a fused learner with identical initial weights (same seed)."""
    args = dict(target_noise=0.2, polyak_tau=5e-3, gamma=0.99)
    args.update(kw)
    torch.manual_seed(3)
    plain = make_agent(impl="plain", **args)
    torch.manual_seed(3)
    fused = make_agent(impl="fused", **args)
    return plain, fused


def run_both(plain, fused, seeds):
    """One update per seed on both learners (the same batch and the same smoothing noise)."""
    for i in seeds:
        batch = demo_batch(seed=i)
        torch.manual_seed(1000 + i)
        out_p = plain.update(batch)
        torch.manual_seed(1000 + i)
        out_f = fused.update(batch)
        assert out_p.keys() == out_f.keys()
        for k in out_p:
            assert out_f[k] == pytest.approx(out_p[k], abs=1e-5), (i, k)


def assert_learners_close(plain, fused, atol=1e-5):
    sp, sf = plain.state_dict(), fused.state_dict()
    assert sp["updates"] == sf["updates"]
    for n in NETS:
        assert sp[n].keys() == sf[n].keys(), n
        for k in sp[n]:
            torch.testing.assert_close(sf[n][k], sp[n][k], rtol=0, atol=atol, msg=n + "." + k)
    for opt in ("actor_opt", "critic_opt"):  # Adam moments in the same (plain) layout
        assert sp[opt]["state"].keys() == sf[opt]["state"].keys()
        for j, st in sp[opt]["state"].items():
            for k, v in st.items():
                torch.testing.assert_close(sf[opt]["state"][j][k], v, rtol=1e-4,
                                           atol=atol if k == "exp_avg" else 1e-8,
                                           msg="%s %s %s" % (opt, j, k))


@pytest.mark.parametrize("kw", [{}, {"bc_weight": 1.0}, {"grad_clip": 0.5},
                                {"bc_weight": 1.0, "grad_clip": 0.5},
                                {"critic_layer_norm": True, "bc_weight": 1.0}],
                         ids=["td3", "bc", "clip", "bc+clip", "layer-norm+bc"])
def test_fused_update_matches_plain(kw):
    """Six consecutive updates (three actor / target steps) on batches of 256 at Adam 1e-4:
    losses and every parameter, target and Adam moment within 1e-5 of the plain path."""
    plain, fused = equivalence_pair(actor_lr=1e-4, critic_lr=1e-4, **kw)
    assert_learners_close(plain, fused, atol=0)  # the same initial weights
    start = net_params(plain, "critic1")
    run_both(plain, fused, range(6))
    assert_learners_close(plain, fused)
    assert not same(net_params(plain, "critic1"), start)  # the updates did move the weights
    if kw.get("grad_clip"):  # the clip was active: without it the run ends elsewhere
        unclipped, _ = equivalence_pair(actor_lr=1e-4, critic_lr=1e-4,
                                        bc_weight=kw.get("bc_weight", 0.0))
        for i in range(6):
            torch.manual_seed(1000 + i)
            unclipped.update(demo_batch(seed=i))
        assert max(float((a - b).abs().max()) for a, b in zip(
            net_params(plain, "critic1"), net_params(unclipped, "critic1"))) > 1e-4


def test_fused_update_matches_plain_at_default_lr():
    """At the default preset's Adam 1e-3 the paths agree to 1e-4 (0.1 lr): Adam's normalised
    step makes any 1-ulp change grow to ~lr (docs/training.md, "Fast updates"): a reward
    changed by one ulp moves the plain path itself further than the fused path does."""
    plain, fused = equivalence_pair(actor_lr=1e-3, critic_lr=1e-3, bc_weight=1.0)
    run_both(plain, fused, range(6))
    assert_learners_close(plain, fused, atol=1e-4)


def test_fused_target_matches_plain():
    """Clipped double-Q from the target nets (perturbed away from the online nets)."""
    plain, fused = equivalence_pair()
    perturb(plain.actor_targ, seed=1)
    perturb(plain.critic1_targ, seed=2)
    perturb(plain.critic2_targ, seed=3)
    fused.load_state_dict(plain.state_dict())
    obs, act, rew, next_obs, term = demo_batch()[:5]
    torch.manual_seed(7)
    y_p = plain.target(rew, next_obs, term)
    torch.manual_seed(7)
    y_f = fused.target(rew, next_obs, term)
    torch.testing.assert_close(y_f, y_p, rtol=0, atol=1e-5)
    q = fused.q_targets(next_obs, act)
    torch.testing.assert_close(q, plain.q_targets(next_obs, act), rtol=0, atol=1e-5)
    assert (q[0] < q[1]).any() and (q[1] < q[0]).any()  # the min picks either critic
    torch.manual_seed(7)
    fresh = make_agent(impl="fused", target_noise=0.2, polyak_tau=5e-3, gamma=0.99)
    assert not torch.allclose(fresh.target(rew, next_obs, term), y_p, atol=1e-3)


def strip_to_old_layout(state):
    """A learner state as checkpoints before the fused path held it (no obs_dim, no impl)."""
    d = copy.deepcopy(state)
    del d["obs_dim"], d["update_impl"], d["critic_layer_norm"]
    for opt in ("actor_opt", "critic_opt"):  # the Adam options of the torch then in use
        for g in d[opt]["param_groups"]:
            g["fused"], g["foreach"] = None, None
    return d


def save_load(state):
    """Through torch.save / torch.load, as checkpoints.py writes and reads it."""
    f = io.BytesIO()
    torch.save(state, f)
    f.seek(0)
    return torch.load(f, map_location="cpu", weights_only=False)


@pytest.mark.parametrize("layer_norm", [False, True], ids=["", "layer-norm"])
@pytest.mark.parametrize("direction", ["plain->fused", "fused->plain"])
def test_checkpoint_resumes_across_impls(direction, layer_norm):
    """A checkpoint of the plain layout (written before the fused path existed) resumes on the
    fused path, and back; the resumed learner continues exactly as the one that wrote it."""
    src_impl, dst_impl = direction.split("->")
    kw = dict(target_noise=0.2, bc_weight=1.0, actor_lr=1e-4, critic_lr=1e-4,
              critic_layer_norm=layer_norm)
    writer = make_agent(impl=src_impl, **kw)
    reader_twin = make_agent(impl=src_impl, **kw)
    for i in range(3):  # an odd count: the next update is an actor step
        writer.update(demo_batch(n=64, seed=i))
    state = writer.state_dict()
    if src_impl == "plain" and not layer_norm:
        state = strip_to_old_layout(state)
    resumed = make_agent(impl=dst_impl, **kw)
    resumed.load_state_dict(save_load(state))
    assert resumed.updates == 3
    # the resumed learner keeps its own Adam implementation
    assert resumed.critic_opt.param_groups[0]["fused"] is (True if dst_impl == "fused" else None)
    reader_twin.load_state_dict(save_load(writer.state_dict()))
    plain, fused = (reader_twin, resumed) if dst_impl == "fused" else (resumed, reader_twin)
    assert_learners_close(plain, fused, atol=0)
    run_both(plain, fused, range(10, 14))
    assert_learners_close(plain, fused)


def test_checkpoint_mismatch_errors_name_the_problem():
    state = make_agent(impl="plain").state_dict()
    bad = copy.deepcopy(state)
    bad["critic_opt"]["param_groups"][0]["params"] = list(range(6))
    with pytest.raises(ValueError, match="critic optimiser state has"):
        make_agent(impl="fused").load_state_dict(bad)
    bad = copy.deepcopy(state)
    bad["critic2"]["l2.weight"] = torch.zeros(300, 300)
    with pytest.raises(ValueError, match="critic l2.weight has shape"):
        make_agent(impl="fused").load_state_dict(bad)
    with pytest.raises(ValueError, match="obs_dim 8, this learner has obs_dim 12"):
        make_agent(impl="fused", obs_dim=12).load_state_dict(state)
    old = strip_to_old_layout(state)  # no obs_dim key: read off the actor's first layer
    with pytest.raises(ValueError, match="obs_dim 8, this learner has obs_dim 12"):
        make_agent(impl="plain", obs_dim=12).load_state_dict(old)


def test_update_impl_is_deprecated_and_runs_fused():
    """``update_impl`` (TrainConfig and TD3) only selects the fused update now: ``plain`` warns
    and is read as ``fused`` (old run folders load), anything else is an error naming it."""
    with pytest.raises(ValueError, match="update_impl must be one of fused, plain, got 'jit'"):
        make_agent(impl="fused", update_impl="jit")
    with pytest.raises(ValueError, match="update_impl must be one of"):
        TrainConfig(update_impl="compiled")
    with pytest.warns(DeprecationWarning, match="update_impl 'plain' is deprecated"):
        cfg = TrainConfig(update_impl="plain", update_bf16=True)
    assert cfg.update_impl == "fused" and cfg.update_bf16 is True
    with pytest.warns(DeprecationWarning, match="update_impl 'plain' is deprecated"):
        agent = make_agent(impl="fused", update_impl="plain")
    assert type(agent) is TD3 and agent.update_impl == "fused" and hasattr(agent, "critics")
    with pytest.raises(ValueError, match="bf16 needs the fused update"):
        make_agent(impl="plain", bf16=True)
    assert TrainConfig().update_impl == "fused" and TrainConfig().update_bf16 is False
    assert TD3.from_config(TrainConfig(update_bf16=True)).bf16


@pytest.mark.parametrize("name, new", [("ReplayBuffer", "gate_td3.buffers"),
                                       ("NStepWindow", "gate_td3.buffers"),
                                       ("OUNoise", "gate_td3.action_noise")])
def test_old_import_paths_warn(name, new):
    """``from gate_td3.td3 import ReplayBuffer`` (and the others moved in issue 18) still gives
    the class, with a DeprecationWarning naming its new module."""
    import importlib

    from gate_td3 import td3

    with pytest.warns(DeprecationWarning, match="%s.%s" % (new, name)):
        cls = getattr(td3, name)
    assert cls is getattr(importlib.import_module(new), name)
    with pytest.raises(AttributeError, match="no_such_name"):
        td3.no_such_name  # noqa: B018


def test_bf16_update_is_close_but_not_float32():
    """bf16 autocast (opt-in) learns the same thing approximately; it is not the fp32 maths."""
    plain, fused = equivalence_pair(actor_lr=1e-3, critic_lr=1e-3, bc_weight=1.0)
    torch.manual_seed(3)
    bf = make_agent(impl="fused", bf16=True, target_noise=0.2, polyak_tau=5e-3,
                    gamma=0.99, actor_lr=1e-3, critic_lr=1e-3, bc_weight=1.0)
    losses = []
    for i in range(4):
        batch = demo_batch(seed=i)
        torch.manual_seed(1000 + i)
        ref = fused.update(batch)
        torch.manual_seed(1000 + i)
        out = bf.update(batch)
        assert all(math.isfinite(v) for v in out.values()) and out.keys() == ref.keys()
        losses.append((ref["critic_loss"], out["critic_loss"]))
    for ref, got in losses:
        assert got == pytest.approx(ref, rel=0.05)
    assert any(ref != got for ref, got in losses)
    for p in online_critic_params(bf):  # master weights and Adam state stay float32
        assert p.dtype == torch.float32
    diffs = [float((a - b).abs().max()) for a, b in
             zip(net_params(bf, "critic1"), net_params(fused, "critic1"))]
    assert max(diffs) > 1e-6 and max(diffs) < 1e-2


# ------------------------------------------------------------------------------------------------
# 12 inputs: the paper's 8 plus the next gate's pose (a course)
# ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("impl", IMPLS)
def test_twelve_input_learner(impl):
    agent = make_agent(impl=impl, obs_dim=12, bc_weight=1.0)
    assert agent.actor.l1.in_features == 12 and agent.obs_dim == 12
    assert net_params(agent, "critic1")[0].shape == (400, 16)
    for i in range(2):
        out = agent.update(demo_batch(n=64, seed=i, obs_dim=12))
    assert "actor_loss" in out and all(math.isfinite(v) for v in out.values())
    assert agent.act(np.zeros((3, 12), np.float32)).shape == (3, 4)
    with pytest.raises(RuntimeError):
        agent.act(np.zeros((3, 8), np.float32))  # 8 inputs into a 12-input actor
    state = agent.state_dict()
    assert state["obs_dim"] == 12
    other = make_agent(impl=impl, obs_dim=12)
    other.load_state_dict(save_load(state))
    assert same(net_params(other, "actor"), net_params(agent, "actor"))
    with pytest.raises(ValueError, match="obs_dim 12, this learner has obs_dim 8"):
        make_agent(impl=impl).load_state_dict(state)


def test_from_config_obs_dim():
    """The argument, else the config's obs_dim where it has one, else 8."""
    cfg = TrainConfig()
    assert TD3.from_config(cfg).obs_dim == 8
    assert TD3.from_config(cfg, obs_dim=12).obs_dim == 12

    class WithObsDim:
        def __getattr__(self, name):
            return 12 if name == "obs_dim" else getattr(cfg, name)

    assert TD3.from_config(WithObsDim()).obs_dim == 12
    assert TD3.from_config(WithObsDim(), obs_dim=8).obs_dim == 8
    assert TD3.from_config(TrainConfig(course="random:3", observation="gate+next+passed")) \
        .obs_dim == 16
    with pytest.raises(ValueError, match="obs_dim must be one of 8, 12, 16 .*got 9"):
        TD3.from_config(cfg, obs_dim=9)


def test_eight_input_learner_unchanged_by_obs_dim():
    """obs_dim=8 (explicit) is the default learner, weight for weight and update for update."""
    torch.manual_seed(4)
    a = make_agent(impl="fused")
    torch.manual_seed(4)
    b = make_agent(impl="fused", obs_dim=8)
    for n in NETS:
        assert same(net_params(a, n), net_params(b, n))
    batch = demo_batch(n=64)
    assert a.update(batch) == b.update(batch)


def test_cpu_bf16_flags(tmp_path):
    from gate_td3.td3 import cpu_has_bf16_matmul

    amx = tmp_path / "amx"
    amx.write_text("processor\t: 0\nflags\t\t: fpu avx2 avx512f amx_bf16 amx_tile\n")
    avx2 = tmp_path / "avx2"
    avx2.write_text("processor\t: 0\nflags\t\t: fpu avx2 fma\n")
    assert cpu_has_bf16_matmul(str(amx)) is True
    assert cpu_has_bf16_matmul(str(avx2)) is False
    assert cpu_has_bf16_matmul(str(tmp_path / "missing")) is False


@pytest.mark.parametrize("impl", IMPLS)
def test_critic_layer_norm(impl):
    """Layer norm adds a gain and a bias per hidden layer to each critic (and its target), the
    updates train them, the actor is untouched, and a checkpoint with or without it refuses to
    load into a learner of the other kind, naming the setting."""
    agent = make_agent(impl=impl, critic_layer_norm=True)
    sd = agent.state_dict()
    for net in ("critic1", "critic2", "critic1_targ", "critic2_targ"):
        assert sd[net]["ln1.weight"].shape == (400,) and sd[net]["ln2.bias"].shape == (300,)
    assert not any(k.startswith("ln") for k in sd["actor"])
    assert len(sd["critic_opt"]["param_groups"][0]["params"]) == 20
    for i in range(4):
        agent.update(demo_batch(n=64, seed=i))
    moved = agent.state_dict()["critic1"]["ln1.weight"]
    assert float((moved - 1.0).abs().max()) > 0  # the gains learn
    plain = make_agent(impl=impl)
    with pytest.raises(ValueError, match="critic_layer_norm"):
        plain.load_state_dict(save_load(agent.state_dict()))
    with pytest.raises(ValueError, match="critic_layer_norm"):
        make_agent(impl=impl, critic_layer_norm=True).load_state_dict(
            save_load(plain.state_dict()))
    # the normalisation is in the function: the same linear weights without it give other Q
    from gate_td3.networks import Critic

    ln_critic, bare = Critic(layer_norm=True), Critic()
    bare.load_state_dict({k: v for k, v in ln_critic.state_dict().items()
                          if not k.startswith("ln")})
    obs, act = demo_batch(n=32, seed=9)[:2]
    assert not torch.allclose(ln_critic(obs, act), bare(obs, act), atol=1e-3)


def test_critic_layer_norm_from_config():
    from gate_td3.config import TrainConfig

    assert TD3.from_config(TrainConfig(critic_layer_norm=True)).critic_layer_norm is True
    assert TD3.from_config(TrainConfig()).critic_layer_norm is False


def test_critic_only_update_and_clone_step():
    """update(actor=False) moves the critics and, by Polyak, their targets, never the actor or
    its target; clone_step pulls mu(s) to the demonstrator's labels on demonstration rows only
    and sets the target actor to the actor."""
    tau = 0.1
    agent = make_agent(polyak_tau=tau, policy_delay=1, impl="fused")
    obs, act, rew, next_obs, term = make_batch()
    actor0, targ0 = net_params(agent, "actor"), net_params(agent, "actor_targ")
    c1_t0 = net_params(agent, "critic1_targ")
    for _ in range(2):
        out = agent.update(ReplayBatch(obs, act, rew, next_obs, term), actor=False)
        assert "actor_loss" not in out
    assert same(net_params(agent, "actor"), actor0) and same(net_params(agent, "actor_targ"),
                                                             targ0)
    assert not same(net_params(agent, "critic1_targ"), c1_t0)
    # clone steps: labels on the first half only
    expert = torch.full((B, 4), 0.5)
    demo = (torch.arange(B) < B // 2).float()
    batch = ReplayBatch(obs, act, rew, next_obs, term, expert, demo)
    with torch.no_grad():
        gap0 = (agent.actor(obs[: B // 2]) - 0.5).square().sum(-1).mean()
    for _ in range(50):
        loss = agent.clone_step(batch)
    with torch.no_grad():
        gap = (agent.actor(obs[: B // 2]) - 0.5).square().sum(-1).mean()
    assert gap < 0.1 * gap0 and loss == pytest.approx(float(gap), rel=0.5)
    for a, b in zip(agent.actor.parameters(), agent.actor_targ.parameters()):
        assert torch.equal(a, b)
    with pytest.raises(ValueError, match="demonstrations"):
        agent.clone_step(ReplayBatch(obs, act, rew, next_obs, term))


def test_bc_anchor_adds_the_unfiltered_term():
    """bc_anchor > 0 adds the behaviour cloning term on every demonstration row, also where the
    critic rates the actor's action higher (where the Q-filtered term is 0)."""
    agent = make_agent(impl="fused", bc_weight=1.0)
    obs, act, rew, next_obs, term = make_batch()
    with torch.no_grad():
        pi = agent.actor(obs)
        q_pi = agent.q1(obs, pi)
    # the demonstrator's action is the actor's own, nudged: the filter passes rows by chance
    expert = (pi + 0.3).clamp(-1, 1)
    demo = torch.ones(B)
    out = {}
    plain = agent.bc_loss(obs, pi, q_pi, expert, demo, out)
    agent.bc_anchor = 2.0
    anchored = agent.bc_loss(obs, pi, q_pi, expert, demo, {})
    scale = q_pi.abs().mean().clamp_min(1e-3)
    sq = ((pi - expert) ** 2).sum(-1).mean()
    torch.testing.assert_close(anchored, plain + scale * 2.0 * sq)
