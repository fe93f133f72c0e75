"""gate_policy.flight_plots: PNGs from a small synthetic flight bag (rosbag Python API)."""
import math
import os

import numpy as np
import pytest
from workspace import require

rosbag = require("rosbag")
import rospy  # noqa: E402
from geometry_msgs.msg import PoseStamped, TwistStamped  # noqa: E402
from std_msgs.msg import Float64MultiArray, Int32, String  # noqa: E402

from gate_policy import flight_plots  # noqa: E402
from gate_sim.core import frames  # noqa: E402
from gate_sim.core.course_file import course_to_yaml, load_course  # noqa: E402
from gate_sim.ros import interface  # noqa: E402

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def write_bag(path, gate_frame_topics=True, seconds=4.0, rate=50.0, extra_obs=()):
    """A straight flight along +x towards a gate at the origin, with the node's topics
    (``extra_obs``: values appended to each observation, a course actor's next / passed gate)."""
    t0 = 1000.0
    n = int(seconds * rate)
    states = [(0.0, "WAIT_POSE"), (0.1, "STREAM_ZERO"), (1.6, "WAIT_OFFBOARD"), (1.8, "FLY"),
              (3.2, "PASSED"), (3.8, "STOP")]
    with rosbag.Bag(path, "w") as bag:
        for ts, s in states:
            bag.write("/gate_policy/state", String(data=s), rospy.Time.from_sec(t0 + ts))
        x, v = -3.0, 0.0
        for i in range(n):
            ts = i / rate
            stamp = rospy.Time.from_sec(t0 + ts)
            cmd = 1.5 if 1.8 <= ts < 3.2 else 0.0
            v += (cmd - v) * (1.0 / rate) / 0.4
            x += v / rate
            pose = PoseStamped()
            pose.header.stamp = stamp
            pose.pose.position.x, pose.pose.position.z = x, 0.05 * math.sin(ts)
            q = frames.yaw_to_quaternion(0.1)
            (pose.pose.orientation.x, pose.pose.orientation.y, pose.pose.orientation.z,
             pose.pose.orientation.w) = q
            bag.write("/vrpn_client_node/drone/pose", pose, stamp)
            vel = TwistStamped()
            vel.header.stamp = stamp
            vel.twist.linear.x = v
            bag.write(interface.VELOCITY_TOPIC, vel, stamp)
            sp = TwistStamped()
            sp.header.stamp = stamp
            sp.twist.linear.x = cmd
            bag.write(interface.CMD_TOPIC, sp, stamp)
            if gate_frame_topics:
                bag.write("/gate_policy/observation",
                          Float64MultiArray(data=[x, 0.0, 0.05 * math.sin(ts), 0.1, v, 0, 0, 0]
                                            + list(extra_obs)),
                          stamp)
                bag.write("/gate_policy/command", Float64MultiArray(data=[cmd, 0, 0, 0]), stamp)


def check_png(path):
    assert os.path.isfile(path)
    with open(path, "rb") as f:
        head = f.read(8)
    assert head == PNG_MAGIC
    assert os.path.getsize(path) > 10000


def test_load_flight(tmp_path):
    bag = str(tmp_path / "flight.bag")
    write_bag(bag)
    d = flight_plots.load_flight(bag)
    assert [s for _, s in d["transitions"]] == ["WAIT_POSE", "STREAM_ZERO", "WAIT_OFFBOARD",
                                                 "FLY", "PASSED", "STOP"]
    fly_t = [t for t, s in d["transitions"] if s == "FLY"][0]
    assert fly_t == pytest.approx(1.8, abs=1e-6)
    assert d["observation"][1].shape == (200, 8)
    assert d["command"][1].shape == (200, 4)
    assert d["pose_topic"] == "/vrpn_client_node/drone/pose"
    assert np.allclose(d["pose"][1][:, 3], 0.1)


@pytest.mark.parametrize("extra", [4, 8], ids=["gate+next", "gate+next+passed"])
def test_course_observations_are_read_by_their_first_8(tmp_path, extra):
    bag = str(tmp_path / "flight.bag")
    write_bag(bag, extra_obs=[4.0] * extra)
    d = flight_plots.load_flight(bag)
    assert d["observation"][1].shape == (200, 8) and np.allclose(d["observation"][1][:, 3], 0.1)


def test_plot_flight_writes_pngs(tmp_path):
    bag = str(tmp_path / "flight.bag")
    write_bag(bag)
    out = tmp_path / "plots"
    paths = flight_plots.plot_flight(bag, str(out))
    assert [os.path.basename(p) for p in paths] == ["flight_velocity.png", "flight_position.png"]
    for p in paths:
        check_png(p)


def test_plot_flight_world_frame_fallback_and_cli(tmp_path, capsys):
    bag = str(tmp_path / "plain.bag")
    write_bag(bag, gate_frame_topics=False)
    assert flight_plots.main([bag, "--gate", "0", "0", "0", "0"]) == 0
    printed = capsys.readouterr().out.split()
    assert printed == [str(tmp_path / "plain_velocity.png"), str(tmp_path / "plain_position.png")]
    for p in printed:
        check_png(p)


def test_bad_bag_is_a_clear_error(tmp_path, capsys):
    bad = tmp_path / "bad.bag"
    bad.write_bytes(b"not a bag")
    assert flight_plots.main([str(bad)]) == 1
    assert "plot_flight:" in capsys.readouterr().err


def write_course_bag(path, course_text):
    """A course flight: the node's latched course, a straight path through the two gates of
    tests/ros/course_flight_two_gates.yaml, ~gate_index 0 -> 1 -> 2, 12-value observations."""
    t0 = 1000.0
    with rosbag.Bag(path, "w") as bag:
        t = rospy.Time.from_sec(t0)
        bag.write("/gate_policy/course", String(data=course_text), t)
        bag.write("/gate_policy/gate_index", Int32(data=0), t)
        for ts, st in [(0.0, "WAIT_POSE"), (0.5, "FLY"), (4.5, "PASSED"), (5.0, "STOP")]:
            bag.write("/gate_policy/state", String(data=st), rospy.Time.from_sec(t0 + ts))
        passed = 0
        for i in range(250):
            ts = i * 0.02
            stamp = rospy.Time.from_sec(t0 + ts)
            x = -5.0 + 2.0 * ts
            y = 0.0 if x < -1.0 else 0.2 * (x + 1.0)
            pose = PoseStamped()
            pose.header.stamp = stamp
            pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = x, y, 1.5
            pose.pose.orientation.w = 1.0
            bag.write("/vrpn_client_node/drone/pose", pose, stamp)
            bag.write("/gate_policy/observation", Float64MultiArray(data=[x] + [0.0] * 11),
                      stamp)
            n = int(x >= -1.0) + int(x >= 4.0)
            if n != passed:
                passed = n
                bag.write("/gate_policy/gate_index", Int32(data=n), stamp)


def test_course_flight_adds_a_top_view(tmp_path):
    course = course_to_yaml(load_course(os.path.join(
        os.path.dirname(__file__), "ros", "course_flight_two_gates.yaml")))
    bag = str(tmp_path / "course.bag")
    write_course_bag(bag, course)
    d = flight_plots.load_flight(bag)
    assert d["course"] is not None and d["course"].name == "two_gates"
    assert d["course"].n_gates == 2
    assert d["observation"][1].shape == (250, 8)  # the first 8 of the course's 12
    assert d["gate_index"][1][:, 0].tolist() == [0.0, 1.0, 2.0]
    paths = flight_plots.plot_flight(bag, str(tmp_path / "plots"))
    assert [os.path.basename(p) for p in paths] == ["course_velocity.png", "course_position.png",
                                                     "course_top.png"]
    for p in paths:
        check_png(p)
    # a single-gate bag has no course and no top view
    single = str(tmp_path / "single.bag")
    write_bag(single)
    assert flight_plots.load_flight(single)["course"] is None


def test_bad_course_message_is_a_clear_error(tmp_path, capsys):
    bag = str(tmp_path / "badcourse.bag")
    write_course_bag(bag, "name: x\ngates: []\n")
    assert flight_plots.main([bag]) == 1
    err = capsys.readouterr().err
    assert "not a valid course" in err and "missing key" in err
