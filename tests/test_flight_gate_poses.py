"""Gate poses updated in flight (issue 20, item 5) without ROS: FlightCore.on_gate_poses, as the
policy node's ``~gate_poses`` feeds it. A re-survey replaces the gates flown to; bad input is
rejected with the reason in the status and changes nothing; a jump holds in flight and refuses
FLY before."""
import math

import numpy as np
import pytest
from test_flight_course_core import TWO, Drone, fly_positions

from gate_policy.flight import FLY, HOLD, STOP, WAIT_OFFBOARD, FlightCore, FlightParams
from gate_policy.pd import PDController
from gate_sim.core import course_rules, frames
from gate_sim.core.course_file import Course
from gate_sim.core.course_progress import CourseProgress
from gate_sim.core.frames import GatePose


def poses(gates):
    """(positions (n, 3), quaternions (n, 4)) of GatePoses, as ~gate_poses carries them."""
    return (np.array([g.position for g in gates]),
            np.array([frames.yaw_to_quaternion(g.yaw) for g in gates]))


def shifted(course, offsets):
    """``course`` with each gate moved by ``offsets[i] = (dx, dy, dz, dyaw)``."""
    gates = tuple(GatePose(g.x + o[0], g.y + o[1], g.z + o[2], g.yaw + o[3])
                  for g, o in zip(course.gates, offsets))
    return Course(name=course.name, flight_volume=course.flight_volume, floor_z=course.floor_z,
                  start=course.start, gates=gates)


#: The real gates: 0.3 m and 0.45 m off the survey (TWO, within gate_max_jump_m), the second
#: also turned: flown blind, the drone hits the second one's frame.
REAL = shifted(TWO, [(0.0, 0.3, -0.15, 0.0), (0.2, -0.2, 0.4, 0.15)])


def real_outcome(d):
    """The outcome of the flown positions on the real gates (the simulator's rules)."""
    ref = CourseProgress(REAL, max_steps_without_pass=None)
    pos = fly_positions(d)
    for a, b in zip(pos, pos[1:]):
        if ref.done:
            break
        ref.update(a, b)
    return ref.outcome


def test_corrections_in_flight_fly_the_real_gates():
    d = Drone(passed_hover_s=0.5)
    positions, quats = poses(REAL.gates)
    d.run_until(FLY)
    assert d.core.on_gate_poses(d.t, positions, quats) is None
    out = d.run_until((STOP, HOLD), timeout_s=60.0)
    assert out.state == STOP, d.core.transitions
    assert d.core.course.gates == REAL.gates and d.core.gate_updates == 1
    assert real_outcome(d) == course_rules.FINISHED
    # without the corrections the same flight misses the real gates
    blind = Drone(passed_hover_s=0.5)
    blind.run_until((STOP, HOLD), timeout_s=60.0)
    assert real_outcome(blind) != course_rules.FINISHED


BAD = {
    "count": (lambda p, q: (p[:1], q[:1]), "1 pose(s), the course has 2 gate(s)"),
    "nan": (lambda p, q: (np.where(np.arange(6).reshape(2, 3) == 4, np.nan, p), q), "NaN"),
    "non-unit": (lambda p, q: (p, q * 1.1), "not a unit quaternion"),
    "tilted": (lambda p, q: (p, np.array([[math.sin(0.1), 0, 0, math.cos(0.1)], q[1]])),
               "tilted 11.5 deg"),
    "outside": (lambda p, q: (p, q), "outside the flight volume"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_gate_poses_change_nothing_and_say_why(case):
    d = Drone(passed_hover_s=0.5)
    d.run_until(FLY)
    make, words = BAD[case]
    p, q = make(*poses(TWO.gates))
    if case == "outside":  # gates[1] 0.3 m up (within the jump limit) leaves the volume
        big = Course(name="low", flight_volume=[[-8, 8], [-6, 6], [0, 2.45]], floor_z=0.0,
                     start=TWO.start, gates=TWO.gates)
        d = Drone(course=big, passed_hover_s=0.5)
        d.run_until(FLY)
        p = p + [[0, 0, 0], [0, 0, 0.3]]
    before = d.core.course
    reason = d.core.on_gate_poses(d.t, p, q)
    assert reason is not None and words in reason, reason
    assert d.core.course is before and d.core.gate_updates == 0
    out = d.step()
    assert out.state == FLY  # not a fault: the old gates fly on
    assert "~gate_poses rejected" in out.status and words in out.status
    assert any("gates unchanged" in e for e in out.events)
    assert d.run_until((STOP, HOLD)).state == STOP


def test_a_gate_that_jumps_holds_in_flight():
    d = Drone(passed_hover_s=0.5, gate_max_jump_m=0.3)
    p, q = poses(TWO.gates)
    d.run_until(FLY)
    reason = d.core.on_gate_poses(d.t, p + [[0, 0, 0], [0, 0.4, 0]], q)
    assert "gates[1] jumped 0.40 m" in reason and "gate_max_jump_m" in reason
    out = d.step()
    assert out.state == HOLD and "jumped" in d.core.reason
    assert d.core.course.gates == TWO.gates


def test_a_gate_that_jumps_before_fly_refuses_fly_until_a_set_within_the_limit():
    d = Drone(passed_hover_s=0.5)
    p, q = poses(TWO.gates)
    d.core.on_gate_poses(0.0, p + [[0.0, 0.8, 0.0], [0.0, 0.0, 0.0]], q)
    d.run_until(WAIT_OFFBOARD)
    for _ in range(150):  # 3 s: armed, in OFFBOARD, every other check passes
        out = d.step()
        assert out.state != FLY
    assert "jumped 0.80 m" in d.core.status
    assert d.core.on_gate_poses(d.t, p + [[0.0, 0.1, 0.0], [0.0, 0.0, 0.0]], q) is None
    assert d.run_until(FLY).state == FLY


def test_the_single_gate_moves_its_frame():
    core = FlightCore(PDController(), GatePose(1.0, 2.0, 1.5, 0.3), FlightParams(sim=True))
    new = GatePose(1.1, 2.05, 1.45, 0.35)
    p, q = poses([new])
    assert core.on_gate_poses(0.0, p, q) is None
    assert core.gate == new and core.task.origin == new
    assert core.on_gate_poses(0.0, p[:, :2], q) is not None  # not (n, 3)


def test_a_gate_moved_past_the_drone_at_its_plane_still_counts_the_pass():
    """A correction that moves the target's plane just behind the drone, one period before it
    crosses the old one, must not hide the pass (the last position is kept relative to the gate:
    camera noise at the plane, as in tests/ros/course_survey.test)."""
    d = Drone(passed_hover_s=0.5)
    d.run_until(FLY)
    g0 = TWO.gates[0]
    while True:  # until the drone is within one period of gate 0's plane
        x = frames.world_to_gate_position(d.pos, g0)[0]
        if x > -0.06:
            break
        d.step()
    assert d.core.gate_index == 0
    moved = list(TWO.gates)
    moved[0] = GatePose(g0.x - 0.08, g0.y, g0.z, g0.yaw)  # the plane 8 cm back: behind the drone
    assert d.core.on_gate_poses(d.t, *poses(moved)) is None
    for _ in range(10):
        d.step()
    assert d.core.gate_index == 1, d.core.transitions
