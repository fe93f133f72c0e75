"""The paper's actor and critic networks (gate_td3.networks): shapes, initialisation, output range
and the fixed observation scaling inside the model; 12-input (course) nets and the actor.pt
loader's obs_dim; the stacked TwinCritic of the fused update path.
"""
import math
import os

import numpy as np
import pytest
import torch

from gate_sim.core import spec
from gate_td3.networks import (
    NEXT_GATE_OFFSET,
    NEXT_GATE_SCALE,
    OBS_DIMS,
    OBS_OFFSET,
    OBS_SCALE,
    Actor,
    Critic,
    ObsNorm,
    TwinCritic,
)


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)
    yield


def observations(n, seed=0):
    """Observations spread over the task's range (positions in bounds, moderate rates)."""
    rng = np.random.default_rng(seed)
    low = np.r_[spec.BOUNDS_M[:, 0], -np.pi, -spec.ACTION_SCALE]
    high = np.r_[spec.BOUNDS_M[:, 1], np.pi, spec.ACTION_SCALE]
    return torch.as_tensor(rng.uniform(low, high, (n, spec.STATE_DIM)), dtype=torch.float32)


def test_network_shapes():
    actor, critic = Actor(), Critic()
    assert [tuple(layer.weight.shape) for layer in (actor.l1, actor.l2, actor.l3)] == \
        [(400, 8), (300, 400), (4, 300)]
    assert [tuple(layer.weight.shape) for layer in (critic.l1, critic.l2, critic.l3)] == \
        [(400, 12), (300, 400), (1, 300)]
    obs = observations(7)
    assert actor(obs).shape == (7, 4)
    assert critic(obs, torch.zeros(7, 4)).shape == (7, 1)


def test_initialisation():
    actor, critic = Actor(), Critic()
    out = actor.l3
    assert out.weight.abs().max() <= 1e-3 and out.bias.abs().max() <= 1e-3
    assert out.weight.abs().max() > 5e-4  # uniform over the range, not zeros
    assert out.bias.abs().max() > 0
    hidden = [actor.l1, actor.l2, critic.l1, critic.l2, critic.l3]
    for layer in hidden:
        layer.requires_grad_(False)
        fan_out, fan_in = layer.weight.shape
        expected = math.sqrt(2.0 / (fan_in + fan_out))
        assert float(layer.weight.std()) == pytest.approx(expected, rel=0.1), layer
        assert abs(float(layer.weight.mean())) < 0.2 * expected
        assert torch.all(layer.bias == 0)
    # normal, not uniform: the kurtosis of a normal is 3 (uniform 1.8)
    w = actor.l2.weight.detach().ravel()
    kurt = float(((w - w.mean()) ** 4).mean() / w.var() ** 2)
    assert kurt == pytest.approx(3.0, abs=0.3)


def test_actor_output_range_and_obs_norm():
    actor = Actor()
    obs = observations(2000, 3)
    a = actor(obs)
    assert torch.all(a > -1) and torch.all(a < 1)
    assert a.abs().max() < 0.05  # small initial actions
    with torch.no_grad():  # large pre-activations still map into [-1, 1]
        actor.l3.bias[:] = torch.tensor([30.0, -30.0, 0.0, 0.0])
    a = actor(obs)
    assert a.min() >= -1 and a.max() <= 1
    norm = actor.norm(obs)
    torch.testing.assert_close(norm, (obs - torch.as_tensor(OBS_OFFSET))
                               / torch.as_tensor(OBS_SCALE))
    # the normalisation is fixed: buffers, not trained parameters, and saved with the model
    assert not any(n.startswith("norm.") for n, _ in actor.named_parameters())
    assert {"norm.offset", "norm.inv_scale"} <= set(actor.state_dict())


# ------------------------------------------------------------------------------------------------
# 12 inputs: the paper's 8 plus the next gate's pose [x, y, z, yaw] in the current gate's frame
# ------------------------------------------------------------------------------------------------


def test_twelve_input_nets_and_scaling():
    actor, critic = Actor(obs_dim=12), Critic(obs_dim=12)
    assert actor.l1.weight.shape == (400, 12) and critic.l1.weight.shape == (400, 16)
    obs8 = observations(50)
    nxt = torch.as_tensor(np.random.default_rng(1).uniform(-1, 1, (50, 4)) * NEXT_GATE_SCALE
                          + NEXT_GATE_OFFSET, dtype=torch.float32)
    obs = torch.cat([obs8, nxt], 1)
    assert actor(obs).shape == (50, 4) and critic(obs, torch.zeros(50, 4)).shape == (50, 1)
    norm = ObsNorm(12)(obs)
    torch.testing.assert_close(norm[:, :8], ObsNorm()(obs8), rtol=0, atol=0)  # the 8 unchanged
    torch.testing.assert_close(norm[:, 8:], (nxt - torch.as_tensor(NEXT_GATE_OFFSET))
                               / torch.as_tensor(NEXT_GATE_SCALE))
    assert norm[:, 8:].abs().max() <= 1.0 + 1e-6  # the documented ranges map into [-1, 1]
    assert NEXT_GATE_OFFSET[0] == 4.5 and NEXT_GATE_SCALE[3] == pytest.approx(np.pi / 2)
    for bad in (9, 0, 8.5, True):
        with pytest.raises(ValueError, match="obs_dim must be one of 8, 12, 16"):
            Actor(obs_dim=bad)


def test_sixteen_input_nets_and_scaling():
    """16 inputs (``gate+next+passed``): the 12 scaled as before, then the passed gate's."""
    from gate_sim.core.course_obs import OBS_LAYOUTS
    from gate_td3.networks import PASSED_GATE_OFFSET, PASSED_GATE_SCALE

    assert OBS_DIMS == tuple(len(OBS_LAYOUTS[k]) for k in ("gate", "gate+next",
                                                           "gate+next+passed"))
    actor, critic = Actor(obs_dim=16), Critic(obs_dim=16)
    assert actor.l1.weight.shape == (400, 16) and critic.l1.weight.shape == (400, 20)
    obs = torch.as_tensor(np.random.default_rng(3).uniform(-1, 1, (50, 16)), dtype=torch.float32)
    assert actor(obs).shape == (50, 4) and critic(obs, torch.zeros(50, 4)).shape == (50, 1)
    norm = ObsNorm(16)(obs)
    torch.testing.assert_close(norm[:, :12], ObsNorm(12)(obs[:, :12]), rtol=0, atol=0)
    torch.testing.assert_close(norm[:, 12:], (obs[:, 12:] - torch.as_tensor(PASSED_GATE_OFFSET))
                               / torch.as_tensor(PASSED_GATE_SCALE))


def test_eight_input_default_unchanged():
    """obs_dim=8 is the default: the same keys (old actor.pt files load), buffers and weights."""
    torch.manual_seed(2)
    a = Actor()
    torch.manual_seed(2)
    b = Actor(obs_dim=8)
    assert list(a.state_dict()) == ["norm.offset", "norm.inv_scale", "l1.weight", "l1.bias",
                                    "l2.weight", "l2.bias", "l3.weight", "l3.bias"]
    for k, v in a.state_dict().items():
        assert torch.equal(v, b.state_dict()[k]), k
    assert torch.equal(a.norm.offset, torch.as_tensor(OBS_OFFSET))
    assert torch.equal(a.norm.inv_scale, torch.as_tensor(1.0 / OBS_SCALE))


def save_actor(path, actor, wrap=None):
    torch.save(actor.state_dict() if wrap is None else dict(wrap, actor=actor.state_dict()), path)
    with open(os.path.join(os.path.dirname(path), "actor.json"), "w") as f:
        f.write('{"training_config": {"action_repeat": 1}}')


@pytest.mark.parametrize("obs_dim", [8, 12])
def test_actor_pt_loader_rebuilds_obs_dim(tmp_path, obs_dim):
    from gate_td3.torch_policy import load_torch

    actor = Actor(obs_dim=obs_dim)
    with torch.no_grad():
        actor.l3.weight.normal_(0.0, 0.3)
    obs = torch.randn(6, obs_dim)
    for wrap in (None, {"obs_dim": obs_dim}):  # read off l1.weight, or recorded beside it
        path = str(tmp_path / "actor.pt")
        save_actor(path, actor, wrap)
        ctl = load_torch(path)
        np.testing.assert_allclose(ctl.act_batch(obs.numpy()), actor(obs).detach().numpy(),
                                   rtol=0, atol=1e-6)


def test_actor_pt_loader_rejects_mismatched_obs_dim(tmp_path):
    from gate_td3.torch_policy import PolicyLoadError, load_torch

    path = str(tmp_path / "actor.pt")
    save_actor(path, Actor(obs_dim=12), {"obs_dim": 8})
    with pytest.raises(PolicyLoadError, match="not an 8-400-300-4 Actor state_dict"):
        load_torch(path)
    save_actor(path, Actor(obs_dim=12), {"obs_dim": 9})
    with pytest.raises(PolicyLoadError, match="obs_dim must be one of"):
        load_torch(path)


# ------------------------------------------------------------------------------------------------
# TwinCritic: both critics as stacked weights (the fused update path)
# ------------------------------------------------------------------------------------------------


def test_twin_critic_is_two_critics():
    c1, c2 = Critic(), Critic()
    twin = TwinCritic.from_critics(c1, c2)
    assert tuple(twin.w2.shape) == (2, 400, 300)  # (in, out): no transposes in the matmuls
    obs, act = observations(33), torch.rand(33, 4) * 2 - 1
    q = twin(obs, act)
    assert q.shape == (2, 33, 1)
    torch.testing.assert_close(q[0], c1(obs, act), rtol=0, atol=1e-5)
    torch.testing.assert_close(q[1], c2(obs, act), rtol=0, atol=1e-5)
    assert not torch.allclose(q[0], q[1])
    torch.testing.assert_close(twin.q1(obs, act), c1(obs, act), rtol=0, atol=1e-6)
    for i, c in enumerate((c1, c2)):  # the round trip to the Critic layout is exact
        sd = twin.critic_state_dict(i)
        assert sd.keys() == c.state_dict().keys()
        for k, v in c.state_dict().items():
            assert torch.equal(sd[k], v) and sd[k].is_contiguous(), k


def test_twin_critic_gradients_and_detached_q1():
    twin = TwinCritic()
    obs, act = observations(16), torch.rand(16, 4) * 2 - 1
    twin(obs, act)[1].sum().backward()
    assert twin.w2.grad[0].abs().max() == 0 and twin.w2.grad[1].abs().max() > 0
    twin.zero_grad(set_to_none=True)
    a = act.clone().requires_grad_(True)
    twin.q1(obs, a, detach=True).sum().backward()
    assert a.grad is not None and a.grad.abs().max() > 0  # the actor's gradient flows
    assert all(p.grad is None for p in twin.parameters())  # the critic's does not


def test_twin_critic_init_and_shape_errors():
    twin = TwinCritic()
    for k in (1, 2):
        w = getattr(twin, "w%d" % k).detach()[0]
        fan_in, fan_out = w.shape
        assert float(w.std()) == pytest.approx(math.sqrt(2.0 / (fan_in + fan_out)), rel=0.1)
    assert torch.all(twin.b1 == 0)
    bad = Critic().state_dict()
    bad["l1.weight"] = torch.zeros(400, 16)
    with pytest.raises(ValueError, match="critic l1.weight has shape"):
        twin.load_critic_state_dicts(bad, Critic().state_dict())
