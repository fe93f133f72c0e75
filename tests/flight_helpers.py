"""Vehicle stand-ins of the tests without ROS.

* :class:`PointMass` for the FlightCore tests (tests/test_flight_core.py,
  tests/test_flight_safety_core.py, tests/test_flight_course_core.py): the simulator's PX4
  stand-in (:class:`gate_sim.ros.px4_model.PX4Model`) in front of a first-order point-mass drone in
  the world frame. Each test's loop feeds FlightCore its inputs like the policy node does, then
  calls :meth:`PointMass.fly`. docs/flight.md describes the node.
* :class:`Heartbeat`: ``/mavros/state`` as mavros delivers it, with PX4's heartbeat (~1 Hz, with
  jitter), for the core tests that must not assume a fresh FCU state on every step.
* :func:`in_control` for the realtime simulator's tests (tests/test_realtime_sim.py,
  tests/test_course_ros.py): a RealtimeSim's PX4 model taken to OFFBOARD, armed.
"""
import numpy as np

from gate_sim.core import frames, spec
from gate_sim.ros.px4_model import OFFBOARD, PX4Model

DT_S = spec.TS_S  #: one setpoint period, s
PRE_STREAM_PERIODS = 60  #: setpoint periods streamed before OFFBOARD (1.2 s; PX4 wants > 1 s)


def in_control(sim, t=0.0):
    """Stream zero setpoints to ``sim.px4`` for PRE_STREAM_PERIODS from ``t`` (s; no sim steps:
    the drone is disarmed), then OFFBOARD + arm; returns the time after the stream, s."""
    for i in range(PRE_STREAM_PERIODS):
        sim.px4.setpoint((0.0, 0.0, 0.0, 0.0), t + i * DT_S)
    t += PRE_STREAM_PERIODS * DT_S
    assert sim.px4.set_mode(OFFBOARD, t) and sim.px4.arm(True, t)
    return t


def world_start(start_gate, gate):
    """World ENU position (3,) and yaw (rad) of a gate-frame start ``(x, y, z, yaw)``."""
    x, y, z, yaw = start_gate
    return (frames.gate_to_world_position(np.array([x, y, z]), gate),
            float(frames.gate_to_world_yaw(yaw, gate)))


class PointMass(object):
    """A :class:`PX4Model` and a drone whose world velocity and yaw rate follow the PX4 command
    with the nominal lag (:data:`gate_sim.spec.TAU_NOMINAL_S`, discretised per period), at rest at
    ``pos`` (m) / ``yaw`` (rad), time ``t`` 0 s."""

    def __init__(self, pos, yaw):
        self.px4 = PX4Model()
        self.pos = np.array(pos, dtype=np.float64)
        self.yaw = float(yaw)
        self.vel, self.rate, self.t = np.zeros(3), 0.0, 0.0

    def send_requests(self, requests, t):
        """FlightCore's FCU requests (``("mode", name)``, ``("arm", bool)``) to the PX4 stand-in."""
        for kind, value in requests:
            if kind == "mode":
                self.px4.set_mode(value, t)
            elif kind == "arm":
                self.px4.arm(value, t)

    def fly(self, out, t, apply_requests=True):
        """One period after ``FlightCore.step(t)`` returned ``out``: its requests (unless
        ``apply_requests`` is False) and setpoint (when ``out.publish``) to the PX4 stand-in,
        the drone's response to PX4's command, one Euler step of the pose; the clock moves on to
        ``t + DT_S``."""
        if apply_requests:
            self.send_requests(out.requests, t)
        if getattr(out, "publish", True):
            self.px4.setpoint(out.command, t)
        cmd = np.asarray(self.px4.command(t))
        a = DT_S / (spec.TAU_NOMINAL_S + DT_S)
        self.vel += a[0:3] * (cmd[0:3] - self.vel)
        self.rate += a[3] * (cmd[3] - self.rate)
        self.pos = self.pos + self.vel * DT_S
        self.yaw = float(spec.wrap_angle(self.yaw + self.rate * DT_S))
        self.t = t + DT_S


class Heartbeat(object):
    """When ``/mavros/state`` arrives: with PX4's heartbeat, every ``period_s`` +- ``jitter_s``
    (uniform, seeded), the first at t = 0. :meth:`due` says whether one arrives at ``t`` (call it
    once per step, in time order); :attr:`last` / :attr:`next` are the last and next arrival."""

    def __init__(self, period_s=1.0, jitter_s=0.3, seed=0):
        self.period_s, self.jitter_s = float(period_s), float(jitter_s)
        self._rng = np.random.default_rng(seed)
        self.last, self.next = None, 0.0

    def due(self, t):
        if t + 1e-9 < self.next:
            return False
        self.last = t
        self.next = t + self.period_s + float(self._rng.uniform(-self.jitter_s, self.jitter_s))
        return True
