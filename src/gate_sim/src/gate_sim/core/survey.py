"""Gates off their survey: an episode's real gates, drawn around the course file's (surveyed)
poses, and what a camera reveals of them (issue 20, item 3; docs/course.md "Gates off their
survey").

A survey is off by centimetres and a gate gets nudged: :meth:`GateOffsets.draw` moves each gate
by a per-axis offset U(-offset_m, offset_m) and a yaw error U(-yaw_rad, yaw_rad), the rules then
judge the drone against the real gates, and the drone is told the surveyed pose of a gate until
it comes within ``reveal_m`` of the real one (what a camera would give; :func:`revealed`).
lsy_drone_racing's harder levels use the same defaults (0.15 m, 0.2 rad, 1.5 m).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Tuple

import numpy as np

from .frames import GatePose

#: Draws of one episode's real gates before :meth:`GateOffsets.draw` gives up.
MAX_TRIES = 100


@dataclass(frozen=True)
class GateOffsets:
    """How far the real gates stand off their survey, and when the drone learns where.

    :param offset_m: bound of each axis' offset (x, y, z), m: U(-b, b) per gate and episode.
    :param yaw_rad: bound of the yaw error, rad.
    :param reveal_m: within this distance of a real gate's centre the observation (the flight
        node: ``~gate_poses``) has the real pose; beyond it the surveyed one. 0: never revealed;
        ``inf``: always.
    """

    offset_m: Tuple[float, float, float] = (0.15, 0.15, 0.15)
    yaw_rad: float = 0.2
    reveal_m: float = 1.5

    def __post_init__(self):
        try:
            off = tuple(float(v) for v in np.broadcast_to(
                np.asarray(self.offset_m, dtype=np.float64), (3,)))
        except (TypeError, ValueError):
            raise ValueError("gate offsets: offset_m must be a number or 3 numbers (x, y, z) m, "
                             "got %r" % (self.offset_m,))
        if not all(math.isfinite(v) and v >= 0.0 for v in off):
            raise ValueError("gate offsets: offset_m must be finite and >= 0, got %r" % (off,))
        yaw, reveal = float(self.yaw_rad), float(self.reveal_m)
        if not (math.isfinite(yaw) and 0.0 <= yaw <= math.pi):
            raise ValueError("gate offsets: yaw_rad must be in [0, pi], got %r" % (self.yaw_rad,))
        if not (reveal >= 0.0):  # inf allowed: always revealed
            raise ValueError("gate offsets: reveal_m must be >= 0 (inf: always), got %r"
                             % (self.reveal_m,))
        object.__setattr__(self, "offset_m", off)
        object.__setattr__(self, "yaw_rad", yaw)
        object.__setattr__(self, "reveal_m", reveal)

    @property
    def active(self):
        """False when the real gates are the surveyed ones (every bound zero)."""
        return any(self.offset_m) or self.yaw_rad > 0.0

    def draw(self, course, rng):
        """The real gates of one episode: ``course`` with each gate moved (a :class:`Course`,
        validated; a draw that leaves the flight volume or overlaps is drawn again).

        :param rng: ``numpy.random.Generator`` (the episode's).
        :raises ValueError: no valid draw in :data:`MAX_TRIES` (bounds too large for the room).
        """
        if not self.active:
            return course
        b = np.array(self.offset_m + (self.yaw_rad,))
        last = None
        for _ in range(MAX_TRIES):
            d = rng.uniform(-1.0, 1.0, (course.n_gates, 4)) * b
            gates = tuple(GatePose(g.x + o[0], g.y + o[1], g.z + o[2], g.yaw + o[3])
                          for g, o in zip(course.gates, d))
            try:  # a new Course, validated (CourseError is a ValueError)
                return replace(course, gates=gates, source="%s (off its survey)" % course.source)
            except ValueError as e:
                last = e
        raise ValueError("gate offsets %s m / %g rad: no valid real course of %s in %d draws "
                         "(last: %s)" % (list(self.offset_m), self.yaw_rad, course.name,
                                         MAX_TRIES, last))


def revealed(position, real_gate, reveal_m):
    """True when ``position`` (world, m) is within ``reveal_m`` of ``real_gate``'s centre."""
    d = np.asarray(position, dtype=np.float64) - real_gate.position
    return bool(float(np.dot(d, d)) <= float(reveal_m) ** 2)


class GateCamera(object):
    """What a camera tells the drone of the real gates (the realtime sim's ``~gate_poses``): each
    gate's last seen pose, at first the surveyed one; a gate is seen, with Gaussian noise of
    ``noise_m`` on its position, while the drone is within ``reveal_m`` of it; what is seen comes
    out ``delay_s`` later.

    :param survey: the course as the file has it; :param real: its real gates
        (:meth:`GateOffsets.draw`); :param rng: ``numpy.random.Generator`` (the noise).
    """

    def __init__(self, survey, real, reveal_m, noise_m, delay_s, rng):
        if survey.n_gates != real.n_gates:
            raise ValueError("the real course has %d gates, the survey %d"
                             % (real.n_gates, survey.n_gates))
        self.real, self.reveal_m = real, float(reveal_m)
        self.noise_m, self.delay_s, self.rng = float(noise_m), float(delay_s), rng
        self.last = np.array([[g.x, g.y, g.z, g.yaw] for g in survey.gates], dtype=np.float64)
        self._queue = []  # (t seen, (n, 4) poses), oldest first: only those with a gate in view

    def see(self, t, position):
        """The drone at ``position`` (world) at time ``t``: the gates in view update; returns
        True when one was."""
        seen = False
        for i, g in enumerate(self.real.gates):
            if revealed(position, g, self.reveal_m):
                noise = self.rng.normal(0.0, self.noise_m, 3) if self.noise_m > 0 else 0.0
                self.last[i, 0:3] = g.position + noise
                self.last[i, 3] = g.yaw
                seen = True
        if seen:
            self._queue.append((float(t), self.last.copy()))
        return seen

    def due(self, t):
        """The newest poses seen at least ``delay_s`` before ``t`` and not given out yet (an
        (n, 4) array of x, y, z, yaw), or None."""
        out = None
        while self._queue and self._queue[0][0] <= float(t) - self.delay_s + 1e-9:
            out = self._queue.pop(0)[1]
        return out
