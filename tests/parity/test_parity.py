"""Parity of the simulator with the recorded fixtures (tests/parity/fixtures, written by
tests/parity/record.py at the commit named in fixtures/meta.json).

Every configuration of ``parity_lib.configs()`` (the gymnasium envs, the vectorised envs with
and without autoreset and action repeat, the lockstep node + training bridge) is replayed on the
code in the tree with the same seeds and the same observation-driven policy, and compared:
observation-stream hashes, per-step discrete streams, outcomes, lengths, integer info, strings
and final observations exactly; returns, rewards, final states and tau with rtol = atol = 1e-12.
A mismatch fails with the differing fields, the first differing episode (re-run, with its first
differing step) and a step-by-step diff of the stored full episodes.

The replays run in ``PARITY_JOBS`` worker processes (default: 2, or 1 on a 1-core machine).
The ROS configurations need the sourced workspace (rospy, gate_sim.msg / gate_sim.srv); without
it they fail, naming ``source scripts/env.sh``. Nothing here is skipped.

Info key sets (reset, per step, last step) must hold every recorded key; only the keys of
``parity_lib.ADDED_INFO_KEYS`` (added by issue 17, named there) may be new. To replay against
another source tree, put its ``src/*/src`` first on ``PYTHONPATH`` (the failure header names the
module used).
"""
import json
import multiprocessing
import os
from pathlib import Path

import numpy as np
import pytest

from parity import parity_lib as pl

FIXTURES = Path(__file__).resolve().parent / "fixtures"
CONFIGS = pl.configs()
NAMES = [c["name"] for c in CONFIGS]


def _meta():
    path = FIXTURES / "meta.json"
    if not path.exists():
        pytest.fail("%s is missing: record the fixtures with tests/parity/record.py" % path,
                    pytrace=False)
    return json.loads(path.read_text())


def _fixture(name):
    path = FIXTURES / (name + ".npz")
    if not path.exists():
        pytest.fail("fixture %s is missing: record it with tests/parity/record.py --only %s"
                    % (path, name), pytrace=False)
    return pl.load(path)


class _Replays:
    """The selected configurations' replays, started at once (longest first) in a process
    pool; :meth:`get` waits for one."""

    def __init__(self, names):
        jobs = int(os.environ.get("PARITY_JOBS", min(2, os.cpu_count() or 1)))
        cost = {}
        try:
            cost = {k: v.get("record_s", 0.0) for k, v in _meta()["configs"].items()}
        except (Exception, pytest.fail.Exception):  # a missing meta.json fails its own test
            pass
        self.full = {}
        for n in names:
            try:
                self.full[n] = pl.load(FIXTURES / (n + ".npz"))["x_full_index"].tolist()
            except (OSError, KeyError):
                self.full[n] = None
        order = sorted(names, key=lambda n: -cost.get(n, 0.0))
        self.pool = None
        self.results = {}
        if jobs > 1 and len(names) > 1:
            self.pool = multiprocessing.get_context("spawn").Pool(min(jobs, len(names)))
            for n in order:
                self.results[n] = self.pool.apply_async(pl.replay, (n, self.full[n]))

    def get(self, name):
        if self.pool is None:
            return pl.replay(name, self.full[name])
        # a worker that died does not answer: fail after PARITY_TIMEOUT_S instead of hanging
        return self.results[name].get(float(os.environ.get("PARITY_TIMEOUT_S", 1800)))

    def close(self):
        if self.pool is not None:
            self.pool.terminate()
            self.pool.join()


@pytest.fixture(scope="module")
def replays(request):
    selected = [item.callspec.params["name"] for item in request.session.items
                if getattr(item, "callspec", None) is not None
                and getattr(item, "originalname", "") == "test_parity"
                and "name" in item.callspec.params]
    r = _Replays(selected or NAMES)
    yield r
    r.close()


def test_fixtures_cover_every_configuration():
    meta = _meta()
    assert len(meta.get("commit", "")) == 40, "meta.json must name the recorded commit"
    recorded = sorted(p.stem for p in FIXTURES.glob("*.npz"))
    assert recorded == sorted(NAMES), "fixtures and parity_lib.configs() differ"
    assert list(meta["configs"]) == NAMES
    for name, m in meta["configs"].items():
        assert m["config"] == pl.config_by_name(name), (
            "%s: the configuration changed since recording; re-record it" % name)


@pytest.mark.parametrize("name", NAMES)
def test_parity(name, replays):
    cfg = pl.config_by_name(name)
    ref = _fixture(name)
    assert len(ref["x_outcome"]) >= pl.N_EPISODES
    missing = None
    if cfg["runner"] == "ros":
        try:
            pl.ros_modules()
        except pl.RosMissing as e:
            missing = str(e)
    if missing:
        pytest.fail("%s: %s" % (name, missing), pytrace=False)
    new = replays.get(name)
    problems = pl.compare(cfg, ref, new)
    if problems:
        hist_ref, hist_new = pl.histogram(ref), pl.histogram(new)
        mods = json.loads(str(new["m_modules"]))
        head = ("%s: the replay differs from the fixture (recorded at %s)\n  outcomes recorded "
                "%s\n  outcomes now      %s\n  replayed with gate_sim.envs.env from %s" % (
                    name, _meta().get("commit"), hist_ref, hist_new, mods.get("gate_sim.envs.env")))
        pytest.fail("\n\n".join([head] + problems), pytrace=False)
    # the fixture itself is what the configuration promises
    assert np.isin(ref["m_outcome_names"][ref["x_outcome"]], ["success", "finished"]).any()
    assert len(np.unique(ref["x_outcome"])) >= 3
