"""The second plant through the envs, the evaluator and the presets (issue 20 item 4): the
vectorised env equals N single envs on it (the scalar rules path of <= 4 drones and the columns
path), the lockstep node's env takes it from its ``~sim_config``, ``evaluate --plant`` flies it
(bad plant input: exit 2), and the ``course_plants`` preset trains on the randomised mix.

The cores (response, limits, latency, estimate, draws) are tests/core/test_plant.py.
"""
import json

import numpy as np
import pytest

from gate_sim.core.plant import NAMED_PLANTS
from gate_sim.core.sim_config import SimConfig
from gate_sim.envs.course_env import GateCourseEnv
from gate_sim.envs.course_vec_env import SCALAR_MAX_DRONES, VecGateCourse
from gate_sim.envs.env import GateFlightEnv
from gate_td3 import evaluate as ev
from gate_td3.config import make_config


def _cfg(name, **kw):
    return SimConfig.from_dict(dict(NAMED_PLANTS[name], stochastic=True, **kw))


def _check_vec_equals_singles(cfg, n, course, observation, repeat, steps=150, seed=21):
    if course == "paper":
        singles = [GateFlightEnv(config=cfg) for _ in range(n)]
        from gate_sim.envs.course_vec_env import VecGateFlight
        vec = VecGateFlight(n, config=cfg)
    else:
        singles = [GateCourseEnv(course=course, observation=observation, config=cfg)
                   for _ in range(n)]
        vec = VecGateCourse(n, course=course, observation=observation, config=cfg)
    obs, _ = vec.reset(seed=seed)
    for i, e in enumerate(singles):
        o, info = e.reset(seed=seed + i)
        np.testing.assert_array_equal(o, obs[i])
        assert info["plant"] == ("second_order" if vec.plant.second[i] else "first_order")
    rng = np.random.default_rng(seed)
    ends = 0
    for _ in range(steps):
        a = rng.uniform(-1, 1, (n, 4))
        a[:, 0] = np.abs(a[:, 0])  # forward, so episodes end by passing gates too
        obs, r, term, trunc, info = vec.step(a, repeat=repeat)
        for i, e in enumerate(singles):
            total, done = 0.0, False
            for _ in range(repeat):
                o, ri, t1, t2, inf = e.step(a[i])
                total += ri
                if t1 or t2:
                    done = True
                    break
            assert (t1, t2) == (bool(term[i]), bool(trunc[i]))
            assert total == r[i]
            if done:
                ends += 1
                np.testing.assert_array_equal(o, info["final_observation"][i])
                o, _ = e.reset()
            np.testing.assert_array_equal(o, obs[i])
            np.testing.assert_array_equal(e.world_state, vec.world_state[i])
    return vec, ends


@pytest.mark.parametrize("layout", ["gate+next", "gate+next+passed"])
@pytest.mark.parametrize("n", [3, 9])
@pytest.mark.parametrize("plant", ["second_order", "mix"])
def test_vec_env_equals_single_envs_on_the_second_plant(plant, n, layout):
    """Both code paths: n = 3 runs the rules drone by drone (SCALAR_MAX_DRONES), n = 9 in
    columns; random courses with the 12- and 16-input observations, decisions held 5
    periods."""
    assert (n <= SCALAR_MAX_DRONES) == (n == 3)
    vec, ends = _check_vec_equals_singles(_cfg(plant), n, "random:3", layout, 5, 120)
    assert ends > 0  # autoresets drew new plants
    if plant == "mix":
        assert vec.plant.second.any() and not vec.plant.second.all()


@pytest.mark.parametrize("n", [2, 6])
def test_vec_env_equals_single_envs_on_the_papers_gate(n):
    cfg = _cfg("second_order", plant_accel_limit=(1.5, 1.5, 2.0, 3.0))
    _, ends = _check_vec_equals_singles(cfg, n, "paper", "gate", 1, 400, seed=4)
    assert ends > 0


def test_lockstep_nodes_env_takes_the_plant_from_its_sim_config(tmp_path):
    """The lockstep node's env is a GateCourseEnv on ``SimConfig.from_yaml(~sim_config)``: the
    plant keys carry through it."""
    from gate_sim.ros.sim_params import read_params

    path = tmp_path / "plant.yaml"
    path.write_text("gate_sim:\n  plant: second_order\n  plant_accel_limit: [3, 3, 4, 6]\n")
    params = read_params(lambda name, default: str(path) if name == "sim_config" else default)
    assert params.config.plant == "second_order" and params.config.plant_active
    env = GateCourseEnv(course="paper", config=params.config)
    env.reset(seed=0)
    assert env.plant is not None and bool(env.plant.second)


def test_course_plants_preset_is_course_on_the_mix():
    cfg = make_config("course_plants")
    course = make_config("course")
    assert {k: v for k, v in cfg.to_dict().items() if k != "sim"} == \
        {k: v for k, v in course.to_dict().items() if k != "sim"}
    assert course.sim == {}
    assert cfg.sim == NAMED_PLANTS["mix"]  # what evaluate --plant mix flies
    sim = SimConfig.from_dict(cfg.sim, base=SimConfig(stochastic=cfg.stochastic))
    assert sim.plant_randomize and sim.stochastic
    vec = VecGateCourse(64, course=cfg.course, observation=cfg.observation, config=sim)
    vec.reset(seed=0)
    assert 10 < np.count_nonzero(vec.plant.second) < 54


def _main(argv, capsys):
    rc = ev.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def test_evaluate_on_the_second_plant(tmp_path, capsys):
    base = ["--policy", "pd", "--course", "random:3", "--episodes", "4", "--seed", "3",
            "--plot-episodes", "0"]
    rc, out, err = _main(base + ["--plant", "second_order", "--out", tmp_path / "a"], capsys)
    assert rc == 0, err
    assert "plant: second_order zeta 0.7/0.7/0.7/0.7" in err
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert summary["sim"]["plant"] == "second_order"
    assert summary["sim"]["plant_accel_limit"] == [3.0, 3.0, 4.0, 6.0]
    # a plant file, with --sim on top
    plant = tmp_path / "plant.yaml"
    plant.write_text("plant: second_order\nplant_zeta: 0.5\n")
    rc, _, err = _main(base + ["--plant", plant, "--sim", "plant_zeta=0.9",
                               "--out", tmp_path / "b"], capsys)
    assert rc == 0, err
    summary = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert summary["sim"]["plant_zeta"] == [0.9] * 4
    # the default stays the paper's plant (no plant line)
    rc, _, err = _main(base + ["--out", tmp_path / "c"], capsys)
    assert rc == 0 and "plant:" not in err


@pytest.mark.parametrize("plant, words", [
    ("fourth_order", "neither a named plant"),
    ("missing.yaml", "cannot be read"),
    ("bad.yaml", "plant_omega_n_rad_s must be > 0"),
])
def test_bad_plant_exits_2(plant, words, tmp_path, capsys):
    (tmp_path / "bad.yaml").write_text("plant: second_order\nplant_omega_n_rad_s: -3\n")
    arg = str(tmp_path / plant) if plant.endswith(".yaml") else plant
    rc, _, err = _main(["--policy", "pd", "--course", "random:3", "--episodes", "2",
                        "--plant", arg, "--out", tmp_path / "o"], capsys)
    assert rc == 2 and "bad --plant" in err and words in err, err


def test_bad_plant_via_sim_exits_2(tmp_path, capsys):
    rc, _, err = _main(["--policy", "pd", "--episodes", "2", "--sim", "plant_zeta=-1",
                        "--out", tmp_path / "o"], capsys)
    assert rc == 2 and "plant_zeta must be > 0" in err, err
