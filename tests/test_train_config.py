"""The training config (gate_td3.config): presets, YAML overlay, overrides and validation."""

import pytest

from gate_sim.config import SimConfig
from gate_td3.config import PRESETS, TrainConfig, apply_overrides, make_config


def test_unknown_preset_named():
    with pytest.raises(ValueError, match="nonexistent_preset"):
        make_config("nonexistent_preset")


def test_unknown_key_named():
    with pytest.raises(ValueError, match="no_such_key"):
        make_config("default", overrides={"no_such_key": 1})
    with pytest.raises(ValueError, match="also_bad"):
        apply_overrides(TrainConfig(), {"also_bad": 1, "batch_size": 32})


def test_yaml_overlay_and_override_precedence(tmp_path):
    y = tmp_path / "over.yaml"
    y.write_text("actor_lr: 0.0005\nbatch_size: 64\nsim:\n  max_episode_steps: 100\n")
    cfg = make_config("default", str(y), {"batch_size": 32})
    assert cfg.actor_lr == 5e-4  # YAML over the preset
    assert cfg.batch_size == 32  # overrides over YAML
    assert cfg.sim == {"max_episode_steps": 100}
    assert cfg.num_envs == PRESETS["default"]["num_envs"]  # preset over the dataclass default
    assert cfg.critic_lr == PRESETS["default"]["critic_lr"]
    bad = tmp_path / "bad.yaml"
    bad.write_text("typo_key: 1\n")
    with pytest.raises(ValueError, match="typo_key"):
        make_config("default", str(bad))
    notmap = tmp_path / "list.yaml"
    notmap.write_text("- 1\n- 2\n")
    with pytest.raises(ValueError, match="mapping"):
        make_config("default", str(notmap))
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    assert make_config("default", str(empty)) == make_config("default")


def test_paper_preset():
    cfg = make_config("paper")
    assert cfg.actor_lr == 1e-5 and cfg.critic_lr == 2e-5
    assert cfg.polyak_tau == 1e-3 and cfg.target_noise == 0.2 and cfg.target_noise_clip == 0.5
    assert cfg.total_steps == 2_500_000 and isinstance(cfg.total_steps, int)
    assert cfg.updates_per_decision == 1
    assert cfg.policy_delay == 2 and cfg.ou_sigma == 0.15 and cfg.ou_theta == 0.2
    assert cfg.num_envs == 1 and cfg.action_repeat == 1


def test_string_overrides_are_typed():
    cfg = apply_overrides(TrainConfig(), {"actor_lr": "3e-4", "batch_size": "64",
                                          "stochastic": "false",
                                          "total_steps": 1e5})
    assert cfg.actor_lr == 3e-4 and isinstance(cfg.actor_lr, float)
    assert cfg.batch_size == 64 and isinstance(cfg.batch_size, int)
    assert cfg.stochastic is False
    assert cfg.total_steps == 100_000 and isinstance(cfg.total_steps, int)
    base = TrainConfig()
    # a copy, not in place
    assert base.replace(batch_size=8).batch_size == 8 and base.batch_size == 256


@pytest.mark.parametrize("key, value", [
    ("actor_lr", -1e-4), ("critic_lr", 0.0), ("gamma", 0.0), ("gamma", 1.5), ("polyak_tau", 2.0),
    ("batch_size", 0), ("num_envs", -1), ("target_noise", -0.1), ("learning_starts", -1),
    ("eval_screen_episodes", -1),
])
def test_invalid_values_named(key, value):
    with pytest.raises(ValueError, match=key):
        TrainConfig(**{key: value})
    with pytest.raises(ValueError, match=key):
        make_config("default", overrides={key: value})


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_every_preset_builds_a_valid_sim_config(name):
    cfg = make_config(name)
    sim = SimConfig.from_dict(cfg.sim, base=SimConfig(stochastic=cfg.stochastic))
    assert sim.stochastic == cfg.stochastic
    assert cfg.to_dict() == make_config(name).to_dict()  # presets are not mutated by use


def test_old_config_with_update_impl_plain_loads(tmp_path):
    """A run folder's config written before issue 18 may say ``update_impl: plain``: it loads,
    with a DeprecationWarning, and runs the one (fused) update."""
    old = tmp_path / "old.yaml"
    old.write_text("update_impl: plain\n")
    with pytest.warns(DeprecationWarning, match="update_impl 'plain' is deprecated"):
        cfg = make_config("default", str(old))
    assert cfg.update_impl == "fused"
    saved = make_config("default").to_dict()  # a checkpoint's trainer config, as train.py reads it
    saved["update_impl"] = "plain"
    with pytest.warns(DeprecationWarning, match="update_impl 'plain' is deprecated"):
        assert TrainConfig(**saved) == make_config("default")
