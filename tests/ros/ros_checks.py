"""Helpers shared by the rostest check nodes in tests/ros (flight_check.py, course_flight_check.py,
flight_safety_check.py, flight_faults_check.py, flight_takeover_check.py).

The check nodes run through catkin relays in devel/lib/gate_policy (src/gate_policy/CMakeLists.txt)
that execute the source file with ``__file__`` set to it, so each node puts its own folder on
``sys.path`` before ``import ros_checks``. The tests: docs/flight.md.
"""
import os
import signal
import subprocess
import time

import numpy as np
import rospy

HERE = os.path.dirname(os.path.realpath(__file__))  #: tests/ros
REPO = os.path.abspath(os.path.join(HERE, "..", ".."))  #: the workspace root
POLL_S = 0.02  #: polling period of :func:`poll` / :func:`wait_for`, s


def poll(predicate, timeout_s, lock=None, period_s=POLL_S):
    """Call ``predicate()`` (holding ``lock`` if given) every ``period_s`` until it is true or
    ``timeout_s`` passed (or ROS shut down); returns whether it became true."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not rospy.is_shutdown():
        if lock is None:
            if predicate():
                return True
        else:
            with lock:
                if predicate():
                    return True
        time.sleep(period_s)
    return False


def wait_for(predicate, timeout_s, what, detail=None, period_s=POLL_S):
    """:func:`poll` that raises ``AssertionError("timed out after T s waiting for WHAT")`` (plus
    ``detail()``, a string built at the time of the failure, if given)."""
    if poll(predicate, timeout_s, period_s=period_s):
        return
    extra = detail() if detail is not None else ""
    raise AssertionError("timed out after %.1f s waiting for %s%s" % (timeout_s, what, extra))


def twist_vector(msg):
    """[vx, vy, vz, yaw_rate] (4,) of a ``geometry_msgs/TwistStamped``."""
    t = msg.twist
    return np.array([t.linear.x, t.linear.y, t.linear.z, t.angular.z])


def policy_node_cmd(name, *args):
    """The command line of a ``gate_policy_node`` named ``name`` in simulation (``~sim`` must be
    given: the node exits with status 2 without it), private params ``args`` ("_key:=value")."""
    return ["rosrun", "gate_policy", "gate_policy_node", "__name:=" + name, "_sim:=true"] + list(
        args)


def start(cmd):
    """Start ``cmd`` (a list) with stdout and stderr captured together as text."""
    return subprocess.Popen(list(cmd), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def ctrl_c(proc, timeout_s=15.0):
    """SIGINT ``proc`` like Ctrl-C (SIGKILL after ``timeout_s``); returns ``(exit status,
    output)``. A process that already exited is only read."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode, proc.stdout.read()
