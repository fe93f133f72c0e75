"""RViz markers of the gate task (``visualization_msgs/MarkerArray``), published by the realtime
node on ``~markers``: the gate, the bounds and the drone, in the world frame; on a race course
(:func:`course_marker_array`) every gate, the target gate highlighted, and the flight volume.
docs/course.md "ROS".
"""
from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Point
from visualization_msgs.msg import Marker, MarkerArray

from ..core import frames, spec

#: RGBA colours: the gate (single gate, and the course gates still to come), the target gate,
#: the gates already passed, the bounds / flight volume, the drone and its heading arrow.
GATE_RGBA = (1.0, 0.5, 0.0, 0.9)
TARGET_RGBA = (0.0, 0.85, 1.0, 1.0)
PASSED_RGBA = (0.55, 0.55, 0.55, 0.6)
BOUNDS_RGBA = (0.3, 0.6, 1.0, 0.6)
DRONE_RGBA = (0.1, 0.9, 0.2, 0.9)
ARROW_RGBA = (0.9, 0.1, 0.1, 1.0)
#: marker namespaces of a course: one gate's four bars are ids 4 i .. 4 i + 3 in ``gates``
COURSE_GATES_NS = "gates"
COURSE_LABELS_NS = "gate_labels"
#: height of a gate's index label, m (above the gate's top bar)
LABEL_HEIGHT_M = 0.3


def _marker(frame_id, ns, mid, mtype, pos_gate, size, rgba, gate, yaw=None):
    """One marker at gate-frame position ``pos_gate`` of ``gate``; oriented like the gate, or
    with world ``yaw``."""
    m = Marker()
    m.header.frame_id = frame_id
    m.ns, m.id, m.type, m.action = ns, mid, mtype, Marker.ADD
    p = frames.gate_to_world_position(np.asarray(pos_gate, dtype=np.float64), gate)
    m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in p)
    (m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z,
     m.pose.orientation.w) = frames.yaw_to_quaternion(gate.yaw if yaw is None else yaw)
    m.scale.x, m.scale.y, m.scale.z = (float(v) for v in size)
    m.color.r, m.color.g, m.color.b, m.color.a = rgba
    return m


def gate_bar_markers(gate, frame_id, ns="gate", first_id=0, rgba=GATE_RGBA):
    """The gate's frame as 4 CUBE markers (ids ``first_id`` .. ``first_id + 3``) around the
    opening (spec.GATE_BOX_M, spec.GATE_WALL_M)."""
    depth, width, height = (float(v) for v in spec.GATE_BOX_M)
    wall = float(spec.GATE_WALL_M)
    bars = [  # (centre y, centre z, size y, size z) in the gate frame
        (0.0, (height - wall) / 2, width, wall),
        (0.0, -(height - wall) / 2, width, wall),
        ((width - wall) / 2, 0.0, wall, height - 2 * wall),
        (-(width - wall) / 2, 0.0, wall, height - 2 * wall),
    ]
    return [_marker(frame_id, ns, first_id + i, Marker.CUBE, (0.0, cy, cz), (depth, sy, sz), rgba,
                    gate) for i, (cy, cz, sy, sz) in enumerate(bars)]


def box_wireframe(bounds, frame_id, pose, ns="bounds", mid=0, rgba=BOUNDS_RGBA):
    """A LINE_LIST of the box ``bounds`` (3, 2) [[xmin, xmax], ...] in the frame of ``pose``."""
    m = _marker(frame_id, ns, mid, Marker.LINE_LIST, (0.0, 0.0, 0.0), (0.02, 0.0, 0.0), rgba, pose)
    b = np.asarray(bounds, dtype=np.float64)
    corners = [(x, y, z) for x in b[0] for y in b[1] for z in b[2]]
    for i in range(8):
        for j in range(i + 1, 8):
            if sum(corners[i][k] != corners[j][k] for k in range(3)) == 1:
                for c in (corners[i], corners[j]):
                    m.points.append(Point(*(float(v) for v in c)))
    return m


def _drone_markers(arr, frame_id, drone, gate):
    pos, yaw = drone
    gp = frames.world_to_gate_position(pos, gate)
    arr.markers.append(_marker(frame_id, "drone", 0, Marker.CUBE, gp, spec.DRONE_BOX_M,
                               DRONE_RGBA, gate, yaw))
    arr.markers.append(_marker(frame_id, "drone", 1, Marker.ARROW, gp, (0.5, 0.06, 0.06),
                               ARROW_RGBA, gate, yaw))


def marker_array(gate, bounds, frame_id, drone=None):
    """MarkerArray: the gate frame (4 bars around the opening), the bounds box and, given
    ``drone = (world position (3,), yaw)``, the drone (a box and a heading arrow)."""
    arr = MarkerArray()
    arr.markers.extend(gate_bar_markers(gate, frame_id))
    # bounds: wireframe (LINE_LIST, points in the marker frame = gate frame at the gate pose)
    arr.markers.append(box_wireframe(bounds, frame_id, gate))
    if drone is not None:
        _drone_markers(arr, frame_id, drone, gate)
    return arr


def gate_rgba(i, target):
    """Colour of course gate ``i`` while ``target`` is the target: passed, target or to come."""
    return PASSED_RGBA if i < target else TARGET_RGBA if i == target else GATE_RGBA


def course_marker_array(course, target, frame_id, drone=None):
    """MarkerArray of a race course: every gate's four bars (namespace :data:`COURSE_GATES_NS`,
    ids ``4 i .. 4 i + 3``; the target gate :data:`TARGET_RGBA`, passed ones
    :data:`PASSED_RGBA`, the others :data:`GATE_RGBA`), each gate's index as a text label
    (:data:`COURSE_LABELS_NS`, id ``i``), the flight volume (``bounds``) and, given ``drone``,
    the drone.

    :param course: a :class:`gate_sim.course.Course`. :param target: the target gate's index
        (``course.n_gates`` once finished: no gate highlighted).
    """
    from .realtime_sim import WORLD_POSE

    arr = MarkerArray()
    top = float(spec.GATE_HALF_M[2]) + LABEL_HEIGHT_M
    for i, g in enumerate(course.gates):
        rgba = gate_rgba(i, int(target))
        arr.markers.extend(gate_bar_markers(g, frame_id, COURSE_GATES_NS, 4 * i, rgba))
        label = _marker(frame_id, COURSE_LABELS_NS, i, Marker.TEXT_VIEW_FACING, (0.0, 0.0, top),
                        (0.0, 0.0, LABEL_HEIGHT_M), (1.0, 1.0, 1.0, 0.9) if i != target else
                        TARGET_RGBA, g)
        label.text = str(i)
        arr.markers.append(label)
    arr.markers.append(box_wireframe(course.flight_volume, frame_id, WORLD_POSE))
    if drone is not None:
        _drone_markers(arr, frame_id, drone, WORLD_POSE)
    return arr
