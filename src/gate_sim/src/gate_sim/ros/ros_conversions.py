"""ROS message <-> numpy conversions of the gate task, the one place that reads or builds them.

Poses (``PoseStamped``: world ENU position, yaw from the quaternion) and twists (``TwistStamped``:
world ENU velocity, ``angular.z`` = yaw rate); a *command* is ``[vx, vy, vz, yaw_rate]``. Readers
take the stamped or the bare message; stamps may be ``rospy.Time``, float s or int ns. Used by
the gate_sim nodes, the training bridge and the flight node (REP-103, :mod:`gate_sim.core.frames`).
"""
from __future__ import annotations

import math

import numpy as np
from geometry_msgs.msg import PoseStamped, TwistStamped

from ..core import frames
from .interface import WORLD_FRAME


def to_time(stamp):
    """``rospy.Time`` from a ``genpy.Time`` (returned as is), float seconds or int nanoseconds.

    ``None`` gives time zero.
    """
    import rospy  # local: keeps the numpy helpers importable where only genpy is present

    if stamp is None:
        return rospy.Time()
    if hasattr(stamp, "secs") and hasattr(stamp, "nsecs"):
        return stamp
    if isinstance(stamp, (int, np.integer)):
        secs, nsecs = divmod(int(stamp), 1000000000)
        return rospy.Time(secs, nsecs)
    value = float(stamp)
    if not math.isfinite(value) or value < 0:
        raise ValueError("stamp must be a finite time >= 0 s, got %r" % (stamp,))
    return rospy.Time.from_sec(value)


def stamp_nsec(msg):
    """Integer nanoseconds of a stamped message's ``header.stamp`` (for exact pairing)."""
    st = msg.header.stamp
    return st.secs * 1000000000 + st.nsecs


# -- reading -------------------------------------------------------------------------------------


def pose_to_numpy(msg):
    """PoseStamped or Pose -> ``(position (3,) float64 m, yaw float rad)``."""
    pose = getattr(msg, "pose", msg)
    p, q = pose.position, pose.orientation
    return (np.array([p.x, p.y, p.z], dtype=np.float64),
            frames.quaternion_to_yaw(q.x, q.y, q.z, q.w))


def pose_array_to_numpy(msg):
    """PoseArray -> ``(positions (n, 3) float64 m, quaternions (n, 4) float64 (x, y, z, w))``."""
    n = len(msg.poses)
    pos, quat = np.empty((n, 3)), np.empty((n, 4))
    for i, pose in enumerate(msg.poses):
        p, q = pose.position, pose.orientation
        pos[i] = (p.x, p.y, p.z)
        quat[i] = (q.x, q.y, q.z, q.w)
    return pos, quat


def twist_to_numpy(msg):
    """TwistStamped or Twist -> ``(linear (3,) float64 m/s, yaw_rate float rad/s)``."""
    tw = getattr(msg, "twist", msg)
    v = tw.linear
    return np.array([v.x, v.y, v.z], dtype=np.float64), float(tw.angular.z)


def twist_to_command(msg):
    """TwistStamped or Twist -> command ``[vx, vy, vz, yaw_rate]`` (4,) float64 (may be
    non-finite)."""
    tw = getattr(msg, "twist", msg)
    v = tw.linear
    return np.array([v.x, v.y, v.z, tw.angular.z], dtype=np.float64)


def msgs_to_gate_state(pose_msg, twist_msg, gate):
    """Pose + velocity messages (world ENU) -> the gate-frame 8-state (float64), via frames."""
    position, yaw = pose_to_numpy(pose_msg)
    velocity, yaw_rate = twist_to_numpy(twist_msg)
    return frames.world_to_gate_state(position, yaw, velocity, yaw_rate, gate)


def is_finite_quaternion(msg):
    """True if the pose's quaternion is finite and not all zero (a usable yaw)."""
    q = getattr(msg, "pose", msg).orientation
    vals = (q.x, q.y, q.z, q.w)
    return all(math.isfinite(v) for v in vals) and any(v != 0.0 for v in vals)


# -- building ------------------------------------------------------------------------------------


def make_pose_stamped(position, yaw, stamp=None, frame_id=WORLD_FRAME, msg=None):
    """A ``PoseStamped`` at ``position`` (3,) m with zero roll/pitch and ``yaw`` rad.

    :param msg: an existing message to fill in place (avoids an allocation per step).
    """
    m = PoseStamped() if msg is None else msg
    m.header.stamp = to_time(stamp)
    m.header.frame_id = frame_id
    p = m.pose.position
    p.x, p.y, p.z = (float(v) for v in position)
    q = m.pose.orientation
    q.x, q.y, q.z, q.w = frames.yaw_to_quaternion(yaw)
    return m


def make_pose_array(poses, stamp=None, frame_id=WORLD_FRAME, msg=None):
    """(n, 4) ``[x, y, z, yaw]`` rows -> PoseArray (level poses: yaw only)."""
    from geometry_msgs.msg import Pose, PoseArray

    msg = msg if msg is not None else PoseArray()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.poses = []
    for x, y, z, yaw in np.asarray(poses, dtype=np.float64).reshape(-1, 4):
        p = Pose()
        p.position.x, p.position.y, p.position.z = float(x), float(y), float(z)
        q = frames.yaw_to_quaternion(yaw)
        p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = q
        msg.poses.append(p)
    return msg


def make_twist_stamped(linear, yaw_rate, stamp=None, frame_id=WORLD_FRAME, msg=None):
    """A ``TwistStamped`` with ``linear`` (3,) m/s and ``angular.z = yaw_rate`` rad/s."""
    m = TwistStamped() if msg is None else msg
    m.header.stamp = to_time(stamp)
    m.header.frame_id = frame_id
    v = m.twist.linear
    v.x, v.y, v.z = (float(x) for x in linear)
    a = m.twist.angular
    a.x, a.y, a.z = 0.0, 0.0, float(yaw_rate)
    return m


def command_to_twist_stamped(command, stamp=None, frame_id=WORLD_FRAME, msg=None):
    """Command ``[vx, vy, vz, yaw_rate]`` (world ENU, SI) -> ``TwistStamped`` setpoint."""
    c = np.asarray(command, dtype=np.float64)
    if c.shape != (4,):
        raise ValueError("command must have shape (4,) [vx, vy, vz, yaw_rate], got %s" % (c.shape,))
    return make_twist_stamped(c[0:3], c[3], stamp, frame_id, msg)


def gate_state_to_msgs(state, gate, stamp=None, frame_id=WORLD_FRAME, pose_msg=None,
                       twist_msg=None):
    """Gate-frame 8-state -> ``(PoseStamped, TwistStamped)`` in the world frame, same stamp."""
    position, yaw, velocity, yaw_rate = frames.gate_to_world_state(state, gate)
    t = to_time(stamp)
    return (make_pose_stamped(position, yaw, t, frame_id, pose_msg),
            make_twist_stamped(velocity, yaw_rate, t, frame_id, twist_msg))
