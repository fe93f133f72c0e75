"""Learning regression: the ``default`` preset still learns (issue 24).

Seed 0, deterministic torch (``torch.use_deterministic_algorithms(True)``, one thread), the local
backend, a fixed budget of simulator periods; then the trained actor flies 200 stochastic
evaluation episodes (the trainer's own evaluation at the end of the budget) and must pass the
gate in at least 90 % of them. At this budget today's code reaches the figure in ``TODAY_PCT``
(>= 98 %), so the 90 % bar leaves room for harmless numerical drift but not for a preset, a
reward, a network or an update that stopped learning (a sign-flipped reward reads 0 %). No
marker: it is collected with the rest of tests/ and runs in ``make test`` (under a minute on
the 2-core machine).
"""
import time

import pytest
import torch

from gate_td3.backends import make_backend
from gate_td3.config import make_config
from gate_td3.trainer import Trainer

#: simulator periods over all 32 drones: the 20k PD-demonstration decisions (100k periods at
#: action repeat 5), then 40k periods (8k decisions, 2000 updates) of TD3 with behaviour cloning.
#: Measured 2026-12-18 on the 2-core machine (load ~2.7): 100.0 % in 45 s; a run evaluated
#: every 20k periods read 0 % at 100k, 99.5 % at 120k and 100 % from 140k on.
BUDGET_STEPS = 140_000
EVAL_EPISODES = 200
REQUIRED_PCT = 90.0
#: the figure today's code reaches at BUDGET_STEPS (seed 0, this test's settings)
TODAY_PCT = 100.0


@pytest.fixture
def deterministic_torch():
    threads, det = torch.get_num_threads(), torch.are_deterministic_algorithms_enabled()
    torch.use_deterministic_algorithms(True)
    torch.set_num_threads(1)
    yield
    torch.use_deterministic_algorithms(det)
    torch.set_num_threads(threads)


def test_default_preset_learns_the_gate(deterministic_torch):
    cfg = make_config("default", overrides={
        "seed": 0, "total_steps": BUDGET_STEPS, "torch_threads": 1,
        "eval_every_s": 1e9, "eval_every_steps": 0, "eval_episodes": EVAL_EPISODES,
        "eval_screen_episodes": 0, "report_episodes": 0, "checkpoint_every_s": 1e9})
    trainer = Trainer(cfg, make_backend("local", cfg))
    t0 = time.monotonic()
    history = trainer.train()
    wall_s = time.monotonic() - t0
    assert trainer.steps >= BUDGET_STEPS and trainer.agent.updates > 0
    last = history[-1]  # the evaluation at the end of the budget
    assert last["eval_episodes"] == EVAL_EPISODES
    success = last["eval_success_pct"]
    print("default preset, seed 0, %d steps: %.1f %% of %d episodes in %.1f s"
          % (trainer.steps, success, EVAL_EPISODES, wall_s))
    assert success >= REQUIRED_PCT, (
        "the default preset no longer learns: %.1f %% < %.0f %% over %d episodes after %d steps "
        "(today's code: %s %%)" % (success, REQUIRED_PCT, EVAL_EPISODES, trainer.steps,
                                   TODAY_PCT))
