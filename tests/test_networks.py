"""The paper's actor and critic networks (gate_td3.networks): shapes, initialisation, output range
and the fixed observation scaling inside the model.
"""
import math

import numpy as np
import pytest
import torch

from gate_sim import spec
from gate_td3.networks import OBS_OFFSET, OBS_SCALE, Actor, Critic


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
