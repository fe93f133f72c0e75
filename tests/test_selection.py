"""Which evaluation's actor the trainer exports (gate_td3.selection) and the paper preset's
evaluation schedule."""
import math

import pytest

from gate_td3.config import TrainConfig, make_config
from gate_td3.selection import (
    REPORT_SEED_OFFSET,
    SELECTION_SEED_OFFSET,
    SUCCESS_TOLERANCE_PCT,
    Selector,
)


def row(success, ret, t):
    return {"eval_success_pct": success, "eval_return_mean": ret, "eval_time_to_gate_mean_s": t}


def exported(mode, rows):
    sel = Selector(mode)
    return [i for i, r in enumerate(rows) if sel.offer(r)], sel


# the case of the issue: a later, faster actor with the same success but a lower return
FASTER_LOWER_RETURN = [row(99.8, 420.0, 4.21), row(99.6, 401.0, 3.37)]


def test_time_mode_prefers_the_faster_actor_within_tolerance():
    picks, sel = exported("time", FASTER_LOWER_RETURN)
    assert picks == [0, 1] and sel.best is FASTER_LOWER_RETURN[1]


def test_return_mode_is_the_papers_ranking():
    picks, sel = exported("return", FASTER_LOWER_RETURN)
    assert picks == [0] and sel.best is FASTER_LOWER_RETURN[0]


def test_time_mode_success_first():
    rows = [row(80.0, 300.0, 3.0),   # first: exported
            row(95.0, 200.0, 5.0),   # 15 points better: exported although slower
            row(94.6, 350.0, 2.0),   # within 0.5 of 95: faster, exported
            row(94.4, 350.0, 1.0),   # 0.6 below the best: never, however fast
            row(99.0, 100.0, 9.0),   # the exported 94.6 falls out of the top group: exported
            row(98.6, 100.0, 8.9)]   # 0.4 below 99 and faster: exported
    picks, sel = exported("time", rows)
    assert picks == [0, 1, 2, 4, 5]
    assert sel.top_success == 99.0 and 99.0 - 98.6 < SUCCESS_TOLERANCE_PCT


def test_time_mode_ignores_missing_times():
    rows = [row(0.0, -50.0, float("nan")), row(0.0, -40.0, float("nan")), row(1.0, -60.0, 9.0)]
    picks, _ = exported("time", rows)
    assert picks == [0, 2]


def test_replay_rebuilds_the_choice():
    rows = [row(99.0, 100.0, 4.0), row(99.2, 90.0, 3.5), row(98.0, 500.0, 1.0)]
    sel = Selector("time")
    assert sel.replay(rows) is rows[1]
    assert not sel.offer(row(99.1, 0.0, 3.6)) and sel.offer(row(99.1, 0.0, 3.4))


def test_bad_mode():
    with pytest.raises(ValueError, match="select_by"):
        Selector("fastest")
    with pytest.raises(ValueError, match="select_by"):
        TrainConfig(select_by="fastest")


def test_seed_sets_are_disjoint():
    assert REPORT_SEED_OFFSET - SELECTION_SEED_OFFSET >= 10**6
    assert TrainConfig().select_by == "time" and TrainConfig().report_episodes > 0


def test_paper_preset_evaluates_by_steps_and_ranks_by_return():
    cfg = make_config("paper")
    assert cfg.eval_every_steps == 25_000 and cfg.eval_episodes == 200
    assert cfg.select_by == "return" and cfg.eval_screen_episodes == 0
    assert make_config("default").eval_every_steps == 0
    assert not math.isnan(cfg.eval_every_s)
