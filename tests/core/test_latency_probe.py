"""gate_policy.latency_probe's pairing of setpoints with the poses they answer (no ROS master)."""
import numpy as np
import pytest

from gate_policy import latency_probe as lp


def test_each_setpoint_pairs_with_the_latest_pose_stamped_before_it():
    # poses at 100 Hz (stamp, arrival 0.3 ms later); setpoints at 50 Hz computed 0.5 ms after
    # every second pose, stamped then, received 0.4 ms later
    stamps = np.arange(20) * 0.01
    poses = np.stack([stamps + 0.0003, stamps], axis=1)
    c_stamp = stamps[::2] + 0.0005
    cmds = np.stack([c_stamp + 0.0004, c_stamp], axis=1)
    lat = lp.pair_latency_ms(poses, cmds)
    np.testing.assert_allclose(lat, 0.9, atol=1e-9)
    # a setpoint stamped before any pose has no pair; the window keeps arrivals in [t0, t1)
    early = np.array([[-0.5, -0.6]])
    assert lp.pair_latency_ms(poses, np.vstack([early, cmds])).size == cmds.shape[0]
    assert lp.pair_latency_ms(poses, cmds, t0=0.05, t1=0.1).size == 2


def test_summary_and_windows():
    assert lp.summary_ms([]) is None
    s = lp.summary_ms(np.linspace(1.0, 2.0, 101))
    assert s["p50_ms"] == pytest.approx(1.5) and s["max_ms"] == 2.0 and s["n"] == 101
    times = np.arange(0.0, 3.0, 0.02)  # 50 Hz
    assert set(lp.windows(times, 0.0, 3.0)) <= {49, 50, 51}
    gap = times[(times < 0.99) | (times > 1.21)]  # 0.98, then 1.22
    assert lp.max_gap(gap, 0.0, 3.0) == pytest.approx(0.24, abs=1e-9)


def test_bad_arguments_exit_2():
    with pytest.raises(SystemExit) as e:
        lp.parse_args(["--seconds", "0"])
    assert e.value.code == 2
