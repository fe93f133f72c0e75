"""`rosrun gate_sim identify` on bags recorded from gate_sim with a known tau and delay; the step
test core (gate_policy.step_test) flying gate_sim behind the PX4 model, safety stops included.

No roscore: the flight is simulated in-process. GateFlightEnv (the trainer's model, stochastic
noise on, tau fixed: low = high, latency fixed: min = max) is flown by
:class:`gate_policy.step_test.StepTestCore` through :class:`gate_sim.ros.px4_model.PX4Model` (zero
setpoints, OFFBOARD and arming requests, like the realtime simulator), every 20 ms. The setpoint
(TwistStamped on /mavros/setpoint_velocity/cmd_vel, stamped 2 ms after the velocity it answers),
the velocity (TwistStamped on /mavros/local_position/velocity_local, plus estimator noise) and
/mavros/state are written with the rosbag API, then the identify script runs as a subprocess.
"""
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from workspace import require

rosbag = require("rosbag")
import rospy  # noqa: E402
from geometry_msgs.msg import TwistStamped  # noqa: E402

from gate_policy import step_test as st  # noqa: E402
from gate_sim.core import frames, spec  # noqa: E402
from gate_sim.core.sim_config import SimConfig  # noqa: E402
from gate_sim.envs.env import GateFlightEnv  # noqa: E402
from gate_sim.ros.px4_model import PX4Model  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "src" / "gate_sim" / "nodes" / "identify"
TS = spec.TS_S
T0 = 1000.0  # bag clock, s
GATE = frames.GatePose(0.0, 0.0, 0.0, 0.4)  # the gate yawed: gate frame != world
START = [-5.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0]  # gate frame, at rest ("in the air")
FAST = dict(settle_s=0.5, hold_s=1.0)  # shorter holds: faster tests


class Flight(object):
    """A recorded simulated flight: bag rows and the core's story."""

    def __init__(self):
        self.vel, self.cmd, self.states, self.fcu_cmd = [], [], [], []
        self.core_states, self.requests = [], []


def fly(tau, delay, params, seed=0, max_s=60.0, disturb=None, pilot=None):
    """Fly the step test core on gate_sim behind PX4Model; returns a :class:`Flight`.

    :param disturb: ``disturb(k, t, env, core)`` called every period before the core sees the
        pose; returns False to withhold this period's pose (a mocap dropout).
    :param pilot: ``pilot(t, px4)`` every period (e.g. a mode switch on the RC).
    """
    cfg = SimConfig(stochastic=True, tau_nominal_s=tuple(tau), tau_low_s=tuple(tau),
                    tau_high_s=tuple(tau), latency_steps_min=delay, latency_steps_max=delay,
                    noise_scale=0.1, max_episode_steps=int(max_s / TS) + 10)
    env = GateFlightEnv(config=cfg)
    env.reset(seed=seed, options={"state": START})
    px4 = PX4Model()
    core = st.StepTestCore(params)
    rng = np.random.default_rng(seed)
    rec = Flight()
    last_state = None
    for k in range(int(max_s / TS)):
        t = T0 + k * TS
        pos, yaw, vel, rate = frames.gate_to_world_state(env.state, GATE)
        rec.vel.append((t, np.append(vel, rate) + rng.normal(0.0, 0.01, 4)))  # estimator noise
        if disturb is None or disturb(k, t, env, core) is not False:
            core.on_pose(pos, yaw, t)
        core.on_state(px4.armed, px4.mode, t)
        tc = t + 0.002  # the setpoint answers the velocity 2 ms later
        out = core.tick(tc)
        rec.core_states.append(out.state)
        for kind, value in out.requests:
            rec.requests.append((tc, kind, value))
            if kind == "set_mode":
                px4.set_mode(value, tc)
            else:
                px4.arm(value, tc)
        if pilot is not None:
            pilot(tc, px4)
        px4.setpoint(out.command, tc)
        rec.cmd.append((tc, out.command.copy()))
        state = (px4.armed, px4.mode)
        if state != last_state or k % 25 == 0:
            rec.states.append((tc, px4.armed, px4.mode))
            last_state = state
        fcu = np.asarray(px4.command(tc), dtype=np.float64)  # zero unless armed + OFFBOARD
        rec.fcu_cmd.append(fcu)
        _, _, term, trunc, info = env.step(spec.unscale_command(
            frames.world_command_to_gate(fcu, GATE)))
        assert not (term or trunc), info
        if out.finished:
            break
    rec.core = core
    return rec


def twist(v, stamp):
    m = TwistStamped()
    m.header.stamp = rospy.Time.from_sec(stamp)
    m.header.frame_id = "map"
    m.twist.linear.x, m.twist.linear.y, m.twist.linear.z = (float(x) for x in v[:3])
    m.twist.angular.z = float(v[3])
    return m


def write_bag(path, rec, tail_garbage=True):
    """The flight as a bag; with ``tail_garbage`` 3 s more after it in which the vehicle moves
    on its own (a pilot in AUTO.LOITER / POSCTL) while the setpoints are zero: identify must cut
    it off by the OFFBOARD window."""
    from mavros_msgs.msg import State

    with rosbag.Bag(str(path), "w") as bag:
        for t, v in rec.vel:
            bag.write("/mavros/local_position/velocity_local", twist(v, t),
                      rospy.Time.from_sec(t + 0.001))
        for t, c in rec.cmd:
            bag.write("/mavros/setpoint_velocity/cmd_vel", twist(c, t),
                      rospy.Time.from_sec(t + 0.001))
        for t, armed, mode in rec.states:
            s = State(connected=True, armed=armed, guided=mode == "OFFBOARD", mode=mode)
            s.header.stamp = rospy.Time.from_sec(t)
            bag.write("/mavros/state", s, rospy.Time.from_sec(t))
        if tail_garbage:
            t = rec.vel[-1][0] + TS
            for k in range(150):
                v = np.array([1.0, -0.8, 0.5, 1.0]) * np.sin(0.05 * k)
                bag.write("/mavros/setpoint_velocity/cmd_vel", twist(np.zeros(4), t + 0.002),
                          rospy.Time.from_sec(t + 0.002))
                bag.write("/mavros/local_position/velocity_local", twist(v, t),
                          rospy.Time.from_sec(t))
                t += TS


def run_identify(*args):
    env = dict(os.environ)
    src = str(ROOT / "src" / "gate_sim" / "src")
    env["PYTHONPATH"] = os.pathsep.join([p for p in (env.get("PYTHONPATH", ""), src) if p])
    env["MPLBACKEND"] = "Agg"
    proc = subprocess.run([sys.executable, str(SCRIPT)] + [str(a) for a in args], env=env,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          timeout=120)
    return proc.returncode, proc.stdout


# -- identify on step-test bags ------------------------------------------------------------------


@pytest.mark.parametrize("tau,delay", [((0.35, 0.35, 0.12, 0.09), 2),
                                       ((0.40, 0.40, 0.10, 0.10), 0)])
def test_identify_recovers_gate_sim_tau_and_delay(tmp_path, tau, delay):
    yaml = require("yaml")
    # (gate vx and vy taus are equal: the yawed gate then does not couple world vx and vy)
    rec = fly(tau, delay, st.StepTestParams(auto_offboard=True, auto_arm=True, **FAST))
    assert rec.core.state == st.DONE and rec.states[-1][2] == "AUTO.LOITER", rec.core.events
    bag, out, png = tmp_path / "step.bag", tmp_path / "cfg" / "tau.yaml", tmp_path / "fit.png"
    write_bag(bag, rec)
    rc, log = run_identify(bag, "--out", out, "--plot", png)
    assert rc == 0, log
    assert "armed + OFFBOARD" in log, log
    cfg = SimConfig.from_yaml(str(out))
    np.testing.assert_allclose(cfg.tau_nominal_s, tau, rtol=0.05, err_msg=log)
    assert abs(cfg.latency_steps_min - delay) <= 1, log
    assert cfg.latency_steps_max == cfg.latency_steps_min + 1
    np.testing.assert_allclose(cfg.tau_low_s, np.array(cfg.tau_nominal_s) * 0.875, rtol=1e-3)
    np.testing.assert_allclose(cfg.tau_high_s, np.array(cfg.tau_nominal_s) * 1.125, rtol=1e-3)
    text = out.read_text()
    assert text.startswith("# gate_sim response identified") and "\ngate_sim:\n" in text
    assert set(yaml.safe_load(text)["gate_sim"]) == {
        "tau_nominal_s", "tau_low_s", "tau_high_s", "latency_steps_min", "latency_steps_max"}
    assert png.is_file() and png.stat().st_size > 10000
    with open(str(png), "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    for name in ("vx", "vy", "vz", "yaw_rate"):
        assert "\n%s " % name in log, log


def test_identify_single_axis_and_refusals(tmp_path):
    bag = tmp_path / "vx.bag"
    rec = fly((0.3, 0.3, 0.1, 0.1), 1, st.StepTestParams(axes=("vx",), auto_offboard=True,
                                                         auto_arm=True, **FAST))
    write_bag(bag, rec, tail_garbage=False)
    # only vx is stepped (the holds correct the others a little): named axes are strict,
    # by default every axis with enough excitation is fitted and the rest skipped
    out = tmp_path / "vx.yaml"
    rc, log = run_identify(bag, "--axes", "vx", "--out", out)
    assert rc == 0, log
    cfg = SimConfig.from_yaml(str(out))
    assert cfg.tau_nominal_s[0] == pytest.approx(0.3, rel=0.05), log
    np.testing.assert_allclose(cfg.tau_nominal_s[1:], spec.TAU_NOMINAL_S[1:])  # not fitted
    assert abs(cfg.latency_steps_min - 1) <= 1
    rc, log = run_identify(bag, "--min-excitation", "0.2")
    assert rc == 0 and "skipped" in log, log
    rc, log = run_identify(bag, "--axes", "vx,vz", "--min-excitation", "0.2")
    assert rc == 1 and "vz: too little excitation" in log, log
    rc, log = run_identify(bag, "--axes", "pitch")
    assert rc == 2 and "unknown axis" in log, log
    rc, log = run_identify(bag, "--vel-topic", "/nope")
    assert rc == 1 and "no velocity messages on /nope" in log, log
    rc, log = run_identify(tmp_path / "missing.bag")
    assert rc == 2 and "no such bag" in log, log


# -- the step test core --------------------------------------------------------------------------


def test_step_test_core_sequence_and_limits():
    p = st.StepTestParams(auto_offboard=True, auto_arm=True, **FAST)
    rec = fly((0.4, 0.4, 0.1, 0.1), 0, p)
    core = rec.core
    assert core.state == st.DONE and core.finished
    seq = [s for i, s in enumerate(rec.core_states) if i == 0 or rec.core_states[i - 1] != s]
    # (the first tick already has a pose: WAIT_POSE -> STREAM_ZERO at once)
    assert seq == [st.STREAM_ZERO, st.WAIT_OFFBOARD, st.TEST, st.DONE], seq
    assert core.events[0][1].startswith("WAIT_POSE -> STREAM_ZERO")
    kinds = [(k, v) for _, k, v in rec.requests]
    assert ("set_mode", "OFFBOARD") in kinds and ("arm", True) in kinds
    assert kinds[-1] == ("set_mode", "AUTO.LOITER")
    cmds = np.array([c for _, c in rec.cmd])
    states = rec.core_states
    first_test = states.index(st.TEST)
    # zero setpoints for >= stream_zero_s before the first OFFBOARD request, and until TEST
    assert np.all(cmds[:first_test] == 0.0)
    t_req = [t for t, k, v in rec.requests if v == "OFFBOARD"][0]
    assert t_req - rec.cmd[0][0] >= p.stream_zero_s - 1e-9
    assert np.all(np.abs(cmds) <= np.array(p.step) + 1e-12)  # holds are limited to 0.5 too
    # each axis got +step and -step of the right height and length
    for j, a in enumerate(st.AXES):
        n_plus = int(np.sum(np.isclose(cmds[:, j], p.step[j]) & (np.abs(cmds).sum(1)
                                                                   == p.step[j])))
        assert abs(n_plus * TS - p.step_s[j]) <= 2 * TS, (a, n_plus)
    assert st.duration_s(p) == pytest.approx(core.total_s)
    assert core.total_s == pytest.approx(0.5 + 2 * (1.5 + 1 + 1.5 + 1 + 1)
                                         + 2 * (1 + 1 + 1 + 1 + 1))
    # the vehicle came back: the last position near the start
    p0, _ = core.start
    pos = frames.gate_to_world_position(np.asarray(START[:3]), GATE)
    assert np.linalg.norm(core._pose[0] - p0) < 0.3 and np.linalg.norm(p0 - pos) < 0.05


def test_step_test_core_waits_for_the_pilot():
    p = st.StepTestParams(axes=("vz",), **FAST)  # no auto requests: the vehicle's default

    def pilot(t, px4):
        if t >= T0 + 3.0 and not px4.armed:
            px4.arm(True, t)
            px4.set_mode("OFFBOARD", t)

    rec = fly((0.4, 0.4, 0.1, 0.1), 0, p, pilot=pilot)
    assert not rec.requests[:-1] and rec.requests[-1][1:] == ("set_mode", "AUTO.LOITER")
    states = rec.core_states
    i = states.index(st.TEST)
    assert abs(rec.cmd[i][0] - (T0 + 3.0)) < 2 * TS
    assert rec.core.state == st.DONE


def test_step_test_aborts_on_stale_pose():
    p = st.StepTestParams(auto_offboard=True, auto_arm=True, **FAST)

    def dropout(k, t, env, core):
        return not (core.state == st.TEST and t - core._t_test > 2.0)

    rec = fly((0.4, 0.4, 0.1, 0.1), 0, p, disturb=dropout)
    core = rec.core
    assert core.state == st.ABORT and "pose stale" in core.reason, core.events
    i = rec.core_states.index(st.ABORT)
    # aborted within stale_pose_s (+ one period) of the last pose, zero from then on
    assert (rec.cmd[i][0] - core._t_test) - 2.0 <= p.stale_pose_s + 2 * TS
    assert np.all(np.array([c for _, c in rec.cmd[i:]]) == 0.0)
    assert rec.requests[-1][1:] == ("set_mode", "AUTO.LOITER")
    assert rec.states[-1][2] == "AUTO.LOITER" and core.finished


def test_step_test_aborts_outside_the_box_and_on_pilot_override():
    p = st.StepTestParams(auto_offboard=True, auto_arm=True, box_m=(1.5, 1.5, 1.5), **FAST)

    def gust(k, t, env, core):  # a 1 m/s gust along world -y (gate frame: rotated)
        if core.state == st.TEST and t - core._t_test > 1.0:
            env._state[0:3] += frames.world_to_gate_vector(np.array([0.0, -1.0, 0.0]), GATE) * TS

    rec = fly((0.4, 0.4, 0.1, 0.1), 0, p, disturb=gust)
    assert rec.core.state == st.ABORT and "safety box" in rec.core.reason, rec.core.events
    assert rec.requests[-1][1:] == ("set_mode", "AUTO.LOITER")
    off = rec.core._pose[0] - rec.core.start[0]
    assert 1.5 < abs(off[1]) < 1.5 + 0.1

    def override(t, px4):
        if px4.mode == "OFFBOARD" and t > T0 + 6.0:
            px4.set_mode("POSCTL", t)

    rec = fly((0.4, 0.4, 0.1, 0.1), 0, p, pilot=override)
    assert rec.core.state == st.ABORT and "pilot override" in rec.core.reason
    i = rec.core_states.index(st.ABORT)
    assert all(v != "AUTO.LOITER" for t, k, v in rec.requests)  # the pilot has it: no request
    assert np.all(np.array([c for _, c in rec.cmd[i:]]) == 0.0)


def test_step_test_params_refused():
    with pytest.raises(ValueError, match="safe limit"):
        st.StepTestParams(step=(1.5, 0.5, 0.3, 0.5))
    with pytest.raises(ValueError, match="safety box"):
        st.StepTestParams(step_s=(3.0, 1.5, 1.0, 1.0))
    with pytest.raises(ValueError, match="axes"):
        st.StepTestParams(axes=("vx", "roll"))
    with pytest.raises(ValueError, match="stream_zero_s"):
        st.StepTestParams(stream_zero_s=0.5)
    with pytest.raises(ValueError, match="hold_mode"):
        st.StepTestParams(hold_mode="OFFBOARD")
    with pytest.raises(ValueError, match="unknown step test parameter"):
        st.StepTestParams.from_dict({"stepp": 1})
    p = st.StepTestParams.from_dict({"axes": "vz, yaw_rate", "box_m": 1.0, "repeat": 2})
    assert p.axes == ("vz", "yaw_rate") and p.box_m == (1.0, 1.0, 1.0)
    names = [s.name for s in st.schedule(p)]
    assert names == ["settle"] + ["vz+", "vz0", "vz-", "vz0", "hold",
                                  "yaw_rate+", "yaw_rate0", "yaw_rate-", "yaw_rate0", "hold"] * 2
