"""gate_policy.racer: the course racer on the 16-input observation (gains, refusals, the exit
guard, and that it flies courses the chained PD does not), its loader and the trainer's
``demonstrator`` setting."""
import math

import numpy as np
import pytest

from gate_policy.controllers import ControllerError, load_controller
from gate_policy.racer import RACER_LAYOUT, Racer, RacerGains
from gate_sim.core import spec


def test_gains_validate_and_name_the_bad_key():
    assert RacerGains.from_dict({"v_max": 1.5}).v_max == 1.5
    with pytest.raises(ValueError, match="unknown racer gain.*bogus"):
        RacerGains.from_dict({"bogus": 1.0})
    with pytest.raises(ValueError, match="exit_v"):
        RacerGains(exit_v=-1.0)
    with pytest.raises(ValueError, match="lookahead_m"):
        RacerGains(lookahead_m=0.0)
    with pytest.raises(ValueError, match="v_pass_min"):
        RacerGains(v_pass_min=3.0, v_max=2.0)
    with pytest.raises(ValueError, match="racer gain v_max"):
        RacerGains(v_max=float("nan"))


def test_refuses_other_layouts():
    with pytest.raises(ValueError, match="16-input"):
        Racer()(np.zeros((3, 12)))


def _obs(x=-3.0, y=0.0, vx=0.0, vy=0.0, nxt=(4.0, 0.0, 0.0, 0.0), passed=(4.0, 0.0, 0.0, 0.0)):
    return np.array([[x, y, 0.0, 0.0, vx, vy, 0.0, 0.0, *nxt, *passed]])


def test_approach_lines_up_before_the_plane():
    # far off the axis close to the plane: it retreats while correcting sideways
    cmd = Racer().command(_obs(x=-0.5, y=1.5))[0]
    assert cmd[0] < 0.0 and cmd[1] < 0.0
    # on the axis: full speed ahead
    cmd = Racer().command(_obs(x=-4.0, y=0.0))[0]
    assert cmd[0] == pytest.approx(spec.ACTION_SCALE[0]) and abs(cmd[1]) < 1e-6


def test_slows_before_a_sharp_turn():
    # at full speed 0.4 m before the plane
    straight = Racer().command(_obs(x=-0.4, vx=2.0, nxt=(4.0, 0.0, 0.0, 0.0)))[0]
    hairpin = Racer().command(_obs(x=-0.4, vx=2.0, nxt=(-3.0, 1.0, 0.0, math.pi)))[0]
    assert hairpin[0] < straight[0] - 0.5


def test_exit_guard_keeps_clear_of_the_gate_just_passed():
    # 0.6 m past a gate, the target straight behind it (its frame turned by pi): the wanted
    # velocity points back through the passed frame; the racer moves on and sideways instead
    g = RacerGains(lead=1.0)  # the commanded velocity itself, without the lead term
    o = _obs(x=-3.0, y=-0.2, passed=(0.6, 0.2, 0.0, math.pi))
    cmd = Racer(g).command(o)[0]
    c, s = math.cos(math.pi), math.sin(math.pi)
    along_passed = c * cmd[0] + s * cmd[1]
    assert along_passed >= g.exit_v - 1e-9
    assert abs(-s * cmd[0] + c * cmd[1]) == pytest.approx(spec.ACTION_SCALE[1])
    # within the passed gate's depth: straight on, centred
    o = _obs(x=-3.0, passed=(0.2, 0.3, 0.0, math.pi))
    cmd = Racer(g).command(o)[0]
    assert c * cmd[0] + s * cmd[1] >= 1.0 - 1e-9
    assert (-s * cmd[0] + c * cmd[1]) < 0.0  # back towards the passed axis


def test_load_controller_racer():
    c = load_controller("racer")
    assert c.kind == "racer" and c.layout == RACER_LAYOUT and c.obs_dim == 16
    assert c.act_batch(np.zeros((2, 16), np.float32)).shape == (2, 4)
    with pytest.raises(ControllerError, match="racer"):
        load_controller("racers")


def test_flies_wide_courses_the_pd_does_not():
    """The racer's reason to exist: on the wide generator's random courses, at the trainer's
    10 Hz decisions, it finishes far more than the chained PD (69.6 % vs 5.6 % on 1000
    courses in docs/course.md's table, python -m benchmarks --course at d2f56d6)."""
    from gate_td3.rollouts import evaluate

    kw = dict(episodes=60, seed=3_000_003, action_repeat=5, task="random:5")
    racer = evaluate(Racer(), observation=RACER_LAYOUT, **kw)["finished_pct"]
    pd = evaluate(load_controller("pd").act_batch, observation="gate", **kw)["finished_pct"]
    assert racer >= 45.0 and racer > pd + 30.0, (racer, pd)
    hook = evaluate(Racer(), observation=RACER_LAYOUT, episodes=30, seed=5, action_repeat=5,
                    task="heldout_hook")["finished_pct"]
    assert hook == 100.0


def test_train_config_demonstrator():
    from gate_td3.config import make_config

    cfg = make_config("course", overrides={"observation": "gate+next+passed",
                                           "demonstrator": "racer"})
    assert cfg.obs_dim == 16
    with pytest.raises(ValueError, match="gate\\+next\\+passed"):
        make_config("course", overrides={"demonstrator": "racer", "observation": "gate+next"})
    with pytest.raises(ValueError, match="demonstrator must be one of"):
        make_config("course", overrides={"demonstrator": "mpc"})
    from gate_td3.trainer import make_demonstrator

    demo = make_demonstrator(cfg.replace(racer_gains={"v_max": 1.5}))
    a = demo(np.zeros((3, 16), np.float32))
    assert a.shape == (3, 4) and np.all(np.abs(a) <= 1.0)
    with pytest.raises(ValueError, match="unknown racer gain"):
        make_demonstrator(cfg.replace(racer_gains={"vmax": 1.5}))
