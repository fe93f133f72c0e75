"""The training config (gate_td3.config): presets, YAML overlay, overrides and validation."""

import os

import pytest

from gate_sim.core.sim_config import SimConfig
from gate_td3.config import (
    PRESETS,
    TrainConfig,
    apply_overrides,
    load_preset,
    make_config,
    preset_names,
    presets_dir,
)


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


#: what each preset changed from TrainConfig's defaults when the presets were Python dicts in
#: config.py (computed once from ``make_config(name).to_dict()`` at f8771ef, issue 18): the
#: preset files must give exactly these configs
_DEFAULT_DIFF = dict(
    total_steps=1_000_000, num_envs=32, action_repeat=5, actor_lr=0.001, critic_lr=0.001,
    polyak_tau=0.005, reward_scale=0.01, learning_starts=20_000, updates_per_decision=0.25,
    demo_decisions=20_000, bc_weight=1.0, solved_lr_scale=0.1, solved_update_scale=0.5)
OLD_PRESET_DIFFS = {
    "paper": dict(eval_every_steps=25_000, eval_episodes=200, eval_screen_episodes=0,
                  select_by="return"),
    "default": _DEFAULT_DIFF,
    "robust": dict(_DEFAULT_DIFF, sim=dict(
        tau_low_s=[0.175, 0.175, 0.04, 0.04], tau_high_s=[0.9, 0.9, 0.26, 0.26],
        latency_steps_min=0, latency_steps_max=3, noise_scale=1.5)),
    "scratch": dict(_DEFAULT_DIFF, demo_decisions=0, bc_weight=0.0, n_step=8, batch_size=128,
                    learning_starts=5_000, eval_every_s=10.0,
                    # issue 23: the start-region curriculum
                    start_curriculum_decisions=20_000,
                    # and its end once solved, and the schedule from 99 % (issue 23)
                    start_curriculum_until_solved=True, solved_schedule_success=0.99),
    # (course: "random:5" at f8771ef; the same courses are "random:5:v1" since issue 20 made
    # the wide generator ranges random:N's default; since issue 21 the file is course_v1.yaml,
    # and "course" trains the new recipe)
    "course_v1": dict(_DEFAULT_DIFF, total_steps=6_000_000, course="random:5:v1",
                   observation="gate+next", updates_per_decision=0.125, demo_decisions=40_000,
                   pd_gains=dict(v_forward_min=2.0, kp_y=1.0, kd_y=0.1), eval_every_s=60.0),
}


#: presets added since (each its own test of what it sets): ``course_plants`` (issue 20,
#: tests/test_plant_envs.py), ``course`` (issue 21's recipe, tests/test_course_training.py)
NEW_PRESETS = ("course", "course_plants")


def test_preset_files_are_the_presets():
    """Every ``src/gate_td3/presets/*.yaml`` is a preset, and the shipped ones are exactly the
    five that were Python dicts before issue 18 and those added since."""
    assert os.path.isfile(os.path.join(presets_dir(), "default.yaml"))
    assert preset_names() == sorted(list(OLD_PRESET_DIFFS) + list(NEW_PRESETS)) == sorted(PRESETS)


@pytest.mark.parametrize("name", sorted(OLD_PRESET_DIFFS))
def test_preset_file_gives_the_old_config(name):
    """Each preset file gives exactly the TrainConfig the old dict gave: every field (types too:
    an int stays an int), nothing more, nothing less."""
    cfg = make_config(name)
    expected = dict(TrainConfig().to_dict(), **OLD_PRESET_DIFFS[name])
    got = cfg.to_dict()
    assert got == expected
    assert {k: type(v) for k, v in got.items()} == {k: type(v) for k, v in expected.items()}


@pytest.mark.parametrize("name", sorted(list(OLD_PRESET_DIFFS) + list(NEW_PRESETS)))
def test_preset_file_lists_only_what_it_changes(name):
    """A preset file lists only the keys it changes: from TrainConfig's defaults, or from the
    preset it inherits; and it has a comment header saying what it is for."""
    import yaml

    path = os.path.join(presets_dir(), name + ".yaml")
    text = open(path).read()
    assert text.startswith("# %s: " % name)
    data = yaml.safe_load(text)
    parent = data.pop("inherit", None)
    base = make_config(parent) if parent else TrainConfig()
    for key, value in data.items():
        try:
            changed = apply_overrides(base, {key: value})
        except ValueError:
            # valid only with the file's other keys (demonstrator: racer needs the 16 inputs,
            # which need a course): then it is not the inherited value, which is valid alone
            continue
        assert getattr(base, key) != getattr(changed, key), \
            "%s: %s repeats the value it inherits" % (name, key)


def test_presets_mapping_is_read_only_and_fresh():
    with pytest.raises(TypeError):
        PRESETS["mine"] = {}
    PRESETS["robust"]["sim"]["noise_scale"] = 99.0  # a copy: the next read is the file's
    assert PRESETS["robust"]["sim"]["noise_scale"] == 1.5
    assert "nope" not in PRESETS and len(PRESETS) == len(OLD_PRESET_DIFFS) + len(NEW_PRESETS)
    with pytest.raises(KeyError):
        PRESETS["nope"]


def test_preset_inherit_and_errors(tmp_path):
    """``inherit`` takes the named preset's keys (top-level keys of the file win); an unknown
    preset, an inheritance cycle and a file that is not a mapping are errors naming them."""
    (tmp_path / "base.yaml").write_text("# base: test\nnum_envs: 4\nsim: {noise_scale: 2.0}\n")
    (tmp_path / "child.yaml").write_text("inherit: base\nsim: {max_episode_steps: 9}\n")
    (tmp_path / "loop1.yaml").write_text("inherit: loop2\n")
    (tmp_path / "loop2.yaml").write_text("inherit: loop1\n")
    (tmp_path / "list.yaml").write_text("- 1\n")
    (tmp_path / "orphan.yaml").write_text("inherit: missing\n")
    assert load_preset("child", str(tmp_path)) == {"num_envs": 4, "sim": {"max_episode_steps": 9}}
    with pytest.raises(ValueError, match="cycle .*loop1 -> loop2 -> loop1"):
        load_preset("loop1", str(tmp_path))
    with pytest.raises(ValueError, match="list.yaml: expected a mapping"):
        load_preset("list", str(tmp_path))
    with pytest.raises(ValueError, match="unknown preset 'missing' \\(known: base, child, "):
        load_preset("orphan", str(tmp_path))
    with pytest.raises(ValueError, match="unknown preset 'nonexistent_preset' \\(known: course, "
                                         "course_plants, course_v1, default, paper, robust, "
                                         "scratch\\)"):
        make_config("nonexistent_preset")


def test_sixteen_input_observation_needs_a_course():
    """``observation: gate+next+passed`` (16 inputs) trains on a course only: the single gate
    has no passed gate; with a course it is 16 inputs."""
    with pytest.raises(ValueError, match="'gate\\+next\\+passed' needs a course"):
        TrainConfig(observation="gate+next+passed")
    cfg = TrainConfig(observation="gate+next+passed", course="random:3")
    assert cfg.obs_dim == 16
