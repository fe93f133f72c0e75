"""Light numpy renderer: top view (x-y) and side view (x-z) of the bounds, gate and drone.

No graphics library needed; used for the env's ``rgb_array`` mode. Colours follow the paper's
Ursina scene: blue drone, maroon gate, grey bounds, green floor.
"""
from __future__ import annotations

import numpy as np

from ..core import spec

BLUE = (30, 70, 220)
MAROON = (128, 0, 0)
GREY = (150, 150, 150)
GREEN = (60, 160, 60)
WHITE = (255, 255, 255)
TRAIL = (120, 150, 255)


class Panel:
    """Maps metres to pixels for one view inside an image."""

    def __init__(self, img, x0, width, hrange, vrange, margin=10):
        self.img = img
        self.x0, self.w, self.h = x0 + margin, width - 2 * margin, img.shape[0] - 2 * margin
        self.margin = margin
        self.hr, self.vr = hrange, vrange
        scale = min(self.w / (hrange[1] - hrange[0]), self.h / (vrange[1] - vrange[0]))
        self.s = scale

    def px(self, h, v):
        col = self.x0 + (np.asarray(h) - self.hr[0]) * self.s
        row = self.margin + self.h - (np.asarray(v) - self.vr[0]) * self.s
        return col, row

    def rect(self, h0, h1, v0, v1, colour, fill=True):
        c0, r1 = self.px(h0, v0)
        c1, r0 = self.px(h1, v1)
        c0, c1 = int(np.floor(c0)), int(np.ceil(c1))
        r0, r1 = int(np.floor(r0)), int(np.ceil(r1))
        H, W = self.img.shape[:2]
        c0, c1, r0, r1 = max(c0, 0), min(c1, W - 1), max(r0, 0), min(r1, H - 1)
        if c1 < c0 or r1 < r0:
            return
        if fill:
            self.img[r0:r1 + 1, c0:c1 + 1] = colour
        else:
            self.img[r0:r1 + 1, [c0, c1]] = colour
            self.img[[r0, r1], c0:c1 + 1] = colour


def panels(img, bounds=spec.BOUNDS_M):
    """The two views of ``img``: ``(top (x-y), side (x-z))`` :class:`Panel`, left and right half."""
    b = np.asarray(bounds, dtype=np.float64)
    width = img.shape[1]
    return Panel(img, 0, width // 2, b[0], b[1]), Panel(img, width // 2, width // 2, b[0], b[2])


def render_rgb(state, bounds=spec.BOUNDS_M, trail=None, width=800, height=300):
    """Return an (height, width, 3) uint8 image of ``state`` (gate frame) within ``bounds``."""
    img = np.full((height, width, 3), WHITE, dtype=np.uint8)
    b = np.asarray(bounds, dtype=np.float64)
    x, y, z = (float(v) for v in state[:3])
    dh, gh = spec.DRONE_HALF_M, spec.GATE_HALF_M
    wall = spec.GATE_WALL_M
    top, side = panels(img, b)
    # floor (side view) and bounds
    side.rect(b[0, 0], b[0, 1], b[2, 0] - 0.3, b[2, 0], GREEN)
    top.rect(b[0, 0], b[0, 1], b[1, 0], b[1, 1], GREY, fill=False)
    side.rect(b[0, 0], b[0, 1], b[2, 0], b[2, 1], GREY, fill=False)
    # gate: top view shows the two side posts, side view the top and bottom bars and posts
    for sgn in (-1.0, 1.0):
        lo, hi = (wall, 0.0) if sgn > 0 else (0.0, wall)
        top.rect(-gh[0], gh[0], sgn * gh[1] - lo, sgn * gh[1] + hi, MAROON)
        side.rect(-gh[0], gh[0], sgn * gh[2] - lo, sgn * gh[2] + hi, MAROON)
    top.rect(-gh[0], gh[0], -gh[1], gh[1], MAROON, fill=False)
    side.rect(-gh[0], gh[0], -gh[2], gh[2], MAROON, fill=False)
    if trail is not None and len(trail) > 1:
        t = np.asarray(trail)
        for panel, j in ((top, 1), (side, 2)):
            c, r = panel.px(t[:, 0], t[:, j])
            c = np.clip(c.astype(int), 0, width - 1)
            r = np.clip(r.astype(int), 0, height - 1)
            img[r, c] = TRAIL
    top.rect(x - dh[0], x + dh[0], y - dh[1], y + dh[1], BLUE)
    side.rect(x - dh[0], x + dh[0], z - dh[2], z + dh[2], BLUE)
    return img
