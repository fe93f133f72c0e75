"""The start-region curriculum (gate_td3.curriculum): the region it gives, the env that takes it,
the trainer that applies it, and the settings that cannot have it."""
import numpy as np
import pytest

from gate_sim.core import spec
from gate_sim.envs.course_vec_env import VecGateCourse, VecGateFlight
from gate_td3.backends import local_backend, make_backend
from gate_td3.config import TrainConfig
from gate_td3.curriculum import StartCurriculum
from gate_td3.trainer import Trainer

PAPER = spec.START_REGION  # x [-9.5, -3], y [-2.5, 2.5], z [-1, 2], yaw [-pi/4, pi/4]


def test_the_region_grows_from_near_the_gate_to_the_whole():
    c = StartCurriculum(PAPER, 0.2, 1000)
    np.testing.assert_allclose(c.region_at(0), [[-1.9, -0.6], [-0.5, 0.5], [-0.2, 0.4],
                                                [-0.2 * np.pi / 4, 0.2 * np.pi / 4]])
    assert c.scale(500) == pytest.approx(0.6)
    np.testing.assert_allclose(c.region_at(500)[0], [-0.6 * 9.5, -0.6 * 3.0])
    np.testing.assert_array_equal(c.region_at(1000), PAPER)
    np.testing.assert_array_equal(c.region_at(10 ** 9), PAPER)
    # later regions reach further from the gate: x further out, y, z and yaw wider
    for d0, d1 in ((0, 300), (300, 999)):
        r0, r1 = c.region_at(d0), c.region_at(d1)
        assert (r1[0] < r0[0]).all()
        assert (r1[1:, 0] < r0[1:, 0]).all() and (r1[1:, 1] > r0[1:, 1]).all()


@pytest.mark.parametrize("scale0, decisions, needle", [
    (0.0, 10, "start_curriculum_scale"), (1.5, 10, "start_curriculum_scale"),
    (0.5, 0, "start_curriculum_decisions"),
    (0.12, 10, "touching the gate")])  # x up to -0.36 m: the drone's box meets the gate's
def test_bad_curriculum_named(scale0, decisions, needle):
    with pytest.raises(ValueError, match=needle):
        StartCurriculum(PAPER, scale0, decisions)


def test_the_env_draws_its_next_starts_from_the_region_and_refuses_a_bad_one():
    env = VecGateFlight(64, stochastic=True)
    region = StartCurriculum(PAPER, 0.25, 10).region_at(0)
    env.set_start_region(region)
    env.reset(seed=3)
    S = env.world_state
    assert (S[:, :4] >= region[:, 0]).all() and (S[:, :4] <= region[:, 1]).all()
    assert S[:, 0].min() > -2.4  # not the whole region (it reaches -9.5)
    before = env.config
    with pytest.raises(ValueError, match="start_region"):
        env.set_start_region([[-20.0, -3.0], [-1, 1], [0, 1], [0, 0]])  # outside bounds_m
    assert env.config is before  # nothing changed
    course = VecGateCourse(2, course="hairpin")
    with pytest.raises(ValueError, match="course starts at its own start pose"):
        course.set_start_region(region)


def _small(**kw):
    base = dict(num_envs=4, total_steps=400, learning_starts=10, batch_size=16, eval_episodes=4,
                eval_every_s=1e9, torch_threads=1, start_curriculum_decisions=40,
                start_curriculum_scale=0.25, sim={"max_episode_steps": 30})
    base.update(kw)
    return TrainConfig(**base)


def test_the_trainer_starts_in_the_small_region_and_grows_it():
    cfg = _small()
    env = local_backend(cfg)
    starts = []
    reset = env.reset

    def recording_reset(seed=None, options=None):
        out = reset(seed=seed, options=options)
        starts.append(env.world_state.copy())
        return out

    env.reset = recording_reset
    tr = Trainer(cfg, env)
    first = tr.curriculum.region_at(0)
    tr.train(total_steps=4)  # one decision of the 4 drones
    assert tr.decisions == 4 and len(starts) == 1
    S = starts[0]
    assert (S[:, :4] >= first[:, 0]).all() and (S[:, :4] <= first[:, 1]).all()
    np.testing.assert_allclose(env.config.start, tr.curriculum.region_at(4))
    tr.train(total_steps=400)  # 100 decisions: past the curriculum's 40
    np.testing.assert_array_equal(env.config.start, PAPER)


@pytest.mark.parametrize("until_solved", [True, False])
def test_once_solved_the_trainer_starts_from_the_whole_region(until_solved):
    cfg = _small(start_curriculum_decisions=10 ** 6, start_curriculum_until_solved=until_solved)
    env = local_backend(cfg)
    tr = Trainer(cfg, env)
    tr.train(total_steps=4)
    small = tr.curriculum.region_at(4)
    np.testing.assert_allclose(env.config.start, small)
    tr.first_solved_s = 1.0  # what _log_eval sets at the first full evaluation >= target
    tr.train(total_steps=8)
    if until_solved:  # the evaluations' region: the whole one, long before the 1e6 decisions
        np.testing.assert_array_equal(env.config.start, PAPER)
    else:  # the curriculum goes on growing
        np.testing.assert_allclose(env.config.start, tr.curriculum.region_at(8))
        assert tr.curriculum.scale(8) < 0.3


def test_a_backend_without_a_start_region_is_refused_naming_the_setting():
    cfg = _small()

    class NoRegion:
        num_envs = 4
        obs_dim = 8

    with pytest.raises(ValueError, match="start_curriculum_decisions"):
        Trainer(cfg, NoRegion())
    # the ros backend refuses it before it looks for a ROS master
    with pytest.raises(ValueError, match="start_curriculum_decisions"):
        make_backend("ros", cfg, node="/gate_sim", timeout_s=0.1)


def test_config_refuses_a_curriculum_on_a_course_and_bad_values():
    with pytest.raises(ValueError, match="needs the single gate"):
        TrainConfig(course="hairpin", start_curriculum_decisions=10)
    with pytest.raises(ValueError, match="start_curriculum_decisions"):
        TrainConfig(start_curriculum_decisions=-1)
    for bad in (0.0, 1.01):
        with pytest.raises(ValueError, match="start_curriculum_scale"):
            TrainConfig(start_curriculum_scale=bad)
    assert TrainConfig().start_curriculum_decisions == 0  # off by default
