"""The ``scratch`` preset (no demonstrations, no behaviour cloning) and the schedule once a run is
solved (gate_td3.trainer: full evaluations only, ``solved_lr_scale``, ``solved_update_scale``).
Tiny 2-drone runs and stubbed evaluations; docs/training.md, "scratch" and "Stability".
"""

import numpy as np
import pytest
import torch
from td3_oracle import PlainTD3

from gate_sim.core.sim_config import SimConfig
from gate_sim.envs.course_vec_env import VecGateFlight
from gate_td3.config import PRESETS, TrainConfig, make_config
from gate_td3.td3 import TD3
from gate_td3.trainer import Trainer


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)
    yield


def _tiny(**kw):
    base = dict(num_envs=2, action_repeat=1, stochastic=False, total_steps=40,
                learning_starts=10, batch_size=8, buffer_size=1000, updates_per_decision=0.5,
                eval_episodes=10, eval_screen_episodes=4, eval_every_s=1e9, torch_threads=1,
                sim={"max_episode_steps": 20})
    base.update(kw)
    cfg = TrainConfig(**base)
    env = VecGateFlight(2, config=SimConfig.from_dict(cfg.sim, base=SimConfig(stochastic=False)))
    return cfg, Trainer(cfg, env)


class ScriptedEval:
    """Stands in for Trainer.evaluate: a fixed success per call, records the episodes asked."""

    def __init__(self, successes):
        self.successes, self.asked = list(successes), []

    def __call__(self, episodes=None, seed=None):
        self.asked.append(episodes)
        return {"success_pct": self.successes.pop(0), "episodes": episodes or 10,
                "return_mean": 0.0, "time_to_gate_mean_s": 4.0}


def test_scratch_preset_has_no_demonstrations_or_bc():
    p = PRESETS["scratch"]
    assert p["demo_decisions"] == 0 and p["bc_weight"] == 0.0
    cfg = make_config("scratch")
    assert cfg.demo_decisions == 0 and cfg.bc_weight == 0.0
    # the actor contract is untouched: same learner shapes as every other preset
    agent = TD3.from_config(cfg)
    assert [tuple(p.shape) for p in agent.actor.parameters()] == \
        [(400, 8), (400,), (300, 400), (300,), (4, 300), (4,)]


def test_scratch_tiny_run_stores_no_demo_labels():
    """A tiny run with the scratch preset's demonstration settings: no transition is marked as a
    demonstration, no PD action is ever flown, and the update reports no BC term."""
    cfg, trainer = _tiny(demo_decisions=make_config("scratch").demo_decisions,
                         bc_weight=make_config("scratch").bc_weight, eval_screen_episodes=0,
                         eval_episodes=2)
    calls = []
    real = trainer.demonstrator
    trainer.demonstrator = lambda obs: calls.append(1) or real(obs)
    trainer.train()
    assert trainer.buffer.size == 40 and trainer.agent.updates > 0
    np.testing.assert_array_equal(trainer.buffer.demo[:40], 0.0)
    np.testing.assert_array_equal(trainer.buffer.expert[:40], 0.0)
    assert calls == [] and "bc_share" not in trainer._last_losses


def test_screen_before_solving_full_after():
    """Before the first full evaluation >= target_success the cheap screen runs first; from the
    solving evaluation on every evaluation is a full one, even after a dip."""
    cfg, trainer = _tiny(target_success=0.95)
    ev = ScriptedEval([10.0,            # screen only (far below)
                       93.0, 94.0,      # screen promising -> full, not solved
                       92.0, 96.0,      # screen, full: solved
                       50.0, 97.0])     # after solving: one full each, no screen
    trainer.evaluate = ev
    rows = [trainer._log_eval(1.0) for _ in range(5)]
    assert ev.asked == [4, 4, None, 4, None, None, None]
    assert [r["eval_episodes"] for r in rows] == [4, 10, 10, 10, 10]
    assert trainer.first_solved_s is not None


def test_no_screen_after_solved_in_a_real_run():
    """Integration: a trainer marked solved (as after resuming a solved run) asks the evaluator
    only for full evaluations."""
    cfg, trainer = _tiny()
    trainer.first_solved_s = 1.0
    asked = []
    real = trainer.evaluate

    def spy(episodes=None, seed=None):
        asked.append(episodes or cfg.eval_episodes)
        return real(episodes=episodes, seed=seed)

    trainer.evaluate = spy
    trainer.train()
    assert asked and all(n == cfg.eval_episodes for n in asked)
    assert all(r["eval_episodes"] == cfg.eval_episodes for r in trainer.history)


def test_solved_schedule_scales_lrs_and_updates():
    cfg, trainer = _tiny(actor_lr=1e-3, critic_lr=2e-3, solved_lr_scale=0.1,
                         solved_update_scale=0.5, target_success=0.95)
    assert trainer.agent.lrs() == (1e-3, 2e-3)
    assert trainer.updates_per_decision() == 0.5
    trainer.evaluate = ScriptedEval([10.0])
    trainer.train(total_steps=20)  # 10 env steps of 2 drones, learning from decision 10
    assert trainer.agent.lrs() == (1e-3, 2e-3) and trainer.agent.updates > 0
    trainer.evaluate = ScriptedEval([96.0, 96.0, 99.0])
    trainer._log_eval(1.0)  # screen 96 -> full 96: solved
    assert trainer.first_solved_s is not None
    a, c = trainer.agent.lrs()
    assert a == pytest.approx(1e-4) and c == pytest.approx(2e-4)
    for opt in (trainer.agent.actor_opt, trainer.agent.critic_opt):
        assert all(g["lr"] == opt.param_groups[0]["lr"] for g in opt.param_groups)
    assert trainer.updates_per_decision() == 0.25
    # the training loop then owes 2 drones x 0.25 updates per step
    before = trainer.agent.updates
    trainer.train(total_steps=trainer.steps + 8)  # 4 env steps of 2 drones
    assert trainer.agent.updates - before == 2
    assert trainer.agent.lrs() == (pytest.approx(1e-4), pytest.approx(2e-4))


def test_solved_schedule_off_by_default_and_survives_resume():
    cfg, trainer = _tiny(actor_lr=1e-3, critic_lr=1e-3)
    trainer.evaluate = ScriptedEval([99.0, 99.0])
    trainer._log_eval(1.0)
    assert trainer.agent.lrs() == (1e-3, 1e-3) and trainer.updates_per_decision() == 0.5
    # a solved run resumed into a fresh trainer gets the post-solve lr back at train()
    cfg2, solved = _tiny(actor_lr=1e-3, critic_lr=1e-3, solved_lr_scale=0.25,
                         total_steps=10)
    solved.first_solved_s = solved.schedule_from_s = 5.0  # what _log_eval sets when solved
    state = solved.state_dict()
    _, fresh = _tiny(actor_lr=1e-3, critic_lr=1e-3, solved_lr_scale=0.25, total_steps=10)
    fresh.load_state_dict(state)
    fresh.train()
    assert fresh.agent.lrs() == (pytest.approx(2.5e-4), pytest.approx(2.5e-4))


def test_the_schedule_can_wait_for_a_higher_evaluation_than_solved():
    cfg, trainer = _tiny(actor_lr=1e-3, critic_lr=1e-3, solved_lr_scale=0.1,
                         solved_update_scale=0.5, target_success=0.95,
                         solved_schedule_success=0.99)
    trainer.evaluate = ScriptedEval([97.0, 97.0])
    trainer._log_eval(1.0)  # screen 97 -> full 97: solved, but below 99
    assert trainer.first_solved_s is not None and trainer.schedule_from_s is None
    assert trainer.agent.lrs() == (1e-3, 1e-3) and trainer.updates_per_decision() == 0.5
    trainer.evaluate = ScriptedEval([98.9])  # once solved every evaluation is a full one
    trainer._log_eval(1.0)
    assert trainer.schedule_from_s is None
    trainer.evaluate = ScriptedEval([99.0])
    trainer._log_eval(1.0)
    assert trainer.schedule_from_s is not None
    assert trainer.agent.lrs() == (pytest.approx(1e-4), pytest.approx(1e-4))
    assert trainer.updates_per_decision() == 0.25
    # a resume keeps both times; a checkpoint from before the key started it when solved
    state = trainer.state_dict(with_buffer=False)
    _, fresh = _tiny(solved_schedule_success=0.99)
    fresh.load_state_dict(state)
    assert fresh.schedule_from_s == trainer.schedule_from_s
    del state["schedule_from_s"]
    state["first_solved_s"] = 3.0
    fresh.load_state_dict(state)
    assert fresh.schedule_from_s == 3.0


@pytest.mark.parametrize("bad", [0.5, 0.949, 1.01])
def test_schedule_success_below_target_or_above_one_refused(bad):
    with pytest.raises(ValueError, match="solved_schedule_success"):
        TrainConfig(target_success=0.95, solved_schedule_success=bad)


@pytest.mark.parametrize("key", ["solved_lr_scale", "solved_update_scale"])
@pytest.mark.parametrize("bad", [0.0, -0.5, 1.5])
def test_schedule_fields_validated(key, bad):
    with pytest.raises(ValueError, match=key):
        TrainConfig(**{key: bad})


def test_set_lrs_both_impls_and_rejects_bad():
    for cls in (TD3, PlainTD3):
        agent = cls(1e-3, 1e-3, 0.99, 5e-3)
        agent.set_lrs(3e-4, 4e-4)
        assert agent.lrs() == (3e-4, 4e-4)
        with pytest.raises(ValueError, match="learning rate"):
            agent.set_lrs(0.0, 1e-3)
