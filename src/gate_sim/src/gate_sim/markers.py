"""RViz markers of the gate task (``visualization_msgs/MarkerArray``), published by the realtime
node on ``~markers``: the gate, the bounds and the drone, in the world frame.
"""
from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Point
from visualization_msgs.msg import Marker, MarkerArray

from . import frames, spec


def marker_array(gate, bounds, frame_id, drone=None):
    """MarkerArray: the gate frame (4 bars around the opening), the bounds box and, given
    ``drone = (world position (3,), yaw)``, the drone (a box and a heading arrow)."""
    arr = MarkerArray()
    q = frames.yaw_to_quaternion(gate.yaw)

    def marker(ns, mid, mtype, pos_gate, size, rgba, yaw_q=q):
        m = Marker()
        m.header.frame_id = frame_id
        m.ns, m.id, m.type, m.action = ns, mid, mtype, Marker.ADD
        p = frames.gate_to_world_position(np.asarray(pos_gate, dtype=np.float64), gate)
        m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in p)
        (m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z,
         m.pose.orientation.w) = yaw_q
        m.scale.x, m.scale.y, m.scale.z = (float(v) for v in size)
        m.color.r, m.color.g, m.color.b, m.color.a = rgba
        return m

    depth, width, height = (float(v) for v in spec.GATE_BOX_M)
    wall = float(spec.GATE_WALL_M)
    orange = (1.0, 0.5, 0.0, 0.9)
    bars = [  # (centre y, centre z, size y, size z) in the gate frame
        (0.0, (height - wall) / 2, width, wall),
        (0.0, -(height - wall) / 2, width, wall),
        ((width - wall) / 2, 0.0, wall, height - 2 * wall),
        (-(width - wall) / 2, 0.0, wall, height - 2 * wall),
    ]
    for i, (cy, cz, sy, sz) in enumerate(bars):
        arr.markers.append(marker("gate", i, Marker.CUBE, (0.0, cy, cz), (depth, sy, sz), orange))
    # bounds: wireframe (LINE_LIST, points in the marker frame = gate frame at the gate pose)
    b = np.asarray(bounds, dtype=np.float64)
    m = marker("bounds", 0, Marker.LINE_LIST, (0.0, 0.0, 0.0), (0.02, 0.0, 0.0),
               (0.3, 0.6, 1.0, 0.6))
    corners = [(x, y, z) for x in b[0] for y in b[1] for z in b[2]]
    for i in range(8):
        for j in range(i + 1, 8):
            if sum(corners[i][k] != corners[j][k] for k in range(3)) == 1:
                for c in (corners[i], corners[j]):
                    m.points.append(Point(*(float(v) for v in c)))
    arr.markers.append(m)
    if drone is not None:
        pos, yaw = drone
        gp = frames.world_to_gate_position(pos, gate)
        arr.markers.append(marker("drone", 0, Marker.CUBE, gp, spec.DRONE_BOX_M,
                                  (0.1, 0.9, 0.2, 0.9), frames.yaw_to_quaternion(yaw)))
        arrow = marker("drone", 1, Marker.ARROW, gp, (0.5, 0.06, 0.06), (0.9, 0.1, 0.1, 1.0),
                       frames.yaw_to_quaternion(yaw))
        arr.markers.append(arrow)
    return arr
