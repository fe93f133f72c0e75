"""Replay one evaluation episode of the gate task to a GIF or MP4 (``rosrun gate_policy replay``).

The controller comes from :func:`gate_policy.controllers.load_controller` (each decision held its
trained ``action_repeat``), frames from :mod:`gate_sim.render` / the Ursina scene. Usage: ``-h``
and docs/flight.md "Images, rendering and RViz". Exit status: 0 written, 2 bad arguments, 3 the
policy cannot be loaded, 4 MP4 without imageio-ffmpeg.
"""
from __future__ import annotations

import argparse
import os
import sys

import numpy as np

from gate_sim.core import spec
from gate_sim.envs.course_env import step_repeated
from gate_sim.ros.interface import EXIT_BAD_PARAM, EXIT_POLICY

from .controllers import ControllerError, PolicyLoadError, load_controller

EXIT_NO_MP4 = 4

#: Default frame rates of the written file (frames are taken every round(50 / fps) periods).
DEFAULT_FPS = {".gif": 10.0, ".mp4": 25.0}


class ReplayError(RuntimeError):
    def __init__(self, message, status):
        super().__init__(message)
        self.status = status


def load_policy(spec_str):
    """The :class:`gate_policy.controllers.Controller` for ``--policy`` (``pd`` or a .tflite);
    a 16-input one (``gate+next+passed``) is refused: the replay flies the single gate, which has
    no passed gate."""
    try:
        controller = load_controller(spec_str)
    except (ControllerError, PolicyLoadError) as e:
        raise ReplayError("cannot load the policy: %s" % e, EXIT_POLICY) from e
    if getattr(controller, "layout", "gate") == "gate+next+passed":
        raise ReplayError("policy %s takes 16 inputs (gate+next+passed): the passed gate is a "
                          "course's and the replay flies the single gate" % spec_str, EXIT_POLICY)
    return controller


class GifWriter:
    """Frames to an animated GIF (Pillow); each frame is palettised as it comes in."""

    def __init__(self, path, fps):
        from PIL import Image

        self._Image = Image
        self.path, self.duration_ms = path, int(round(1000.0 / fps))
        self.frames = []

    def add(self, frame):
        img = self._Image.fromarray(np.ascontiguousarray(frame), "RGB")
        adaptive = getattr(getattr(self._Image, "Palette", self._Image), "ADAPTIVE")
        self.frames.append(img.convert("P", palette=adaptive, colors=64))

    def close(self):
        if not self.frames:
            raise ReplayError("no frames to write", 1)
        first, rest = self.frames[0], self.frames[1:]
        first.save(self.path, save_all=True, append_images=rest, duration=self.duration_ms,
                   loop=0, optimize=False)


class Mp4Writer:
    """Frames to an H.264 MP4 through imageio-ffmpeg's bundled ffmpeg (streamed, not buffered)."""

    def __init__(self, path, fps):
        try:
            import imageio_ffmpeg
        except ImportError as e:
            raise ReplayError("writing MP4 needs imageio-ffmpeg (pip install -r "
                              "requirements-render.txt); or write a .gif", EXIT_NO_MP4) from e
        self._ffmpeg = imageio_ffmpeg
        self.path, self.fps = path, fps
        self._gen = None
        self.count = 0

    def add(self, frame):
        f = np.ascontiguousarray(frame[: frame.shape[0] // 2 * 2, : frame.shape[1] // 2 * 2])
        if self._gen is None:
            self._gen = self._ffmpeg.write_frames(
                self.path, (f.shape[1], f.shape[0]), fps=self.fps, codec="libx264",
                pix_fmt_out="yuv420p", macro_block_size=1, ffmpeg_log_level="error")
            self._gen.send(None)
        self._gen.send(f)
        self.count += 1

    def close(self):
        if self._gen is None:
            raise ReplayError("no frames to write", 1)
        self._gen.close()


def run_episode(policy, action_repeat=1, seed=0, stochastic=True, renderer=None, frame_every=5,
                max_steps=None, on_frame=None):
    """Fly one episode with rendering; call ``on_frame(rgb)`` every ``frame_every`` periods (and
    on the first and last state). Returns a summary dict (outcome, steps, return, frames)."""
    from gate_sim.envs.env import GateFlightEnv

    env = GateFlightEnv(stochastic=stochastic, render_mode="rgb_array", renderer=renderer)
    obs, info = env.reset(seed=seed)
    counts = {"frames": 0, "steps": 0}
    ret, outcome = 0.0, "none"
    limit = env.config.max_episode_steps if max_steps is None else int(max_steps)

    def emit():
        if on_frame is not None:
            on_frame(env.render())
        counts["frames"] += 1

    def on_step(obs, reward, terminated, truncated, info):
        counts["steps"] += 1
        steps = counts["steps"]
        if not (terminated or truncated) and steps < limit and steps % frame_every == 0:
            emit()

    emit()
    done = False
    while not done and counts["steps"] < limit:
        action = np.asarray(policy(obs), dtype=np.float32).reshape(spec.ACTION_DIM)
        repeat = min(action_repeat, limit - counts["steps"])
        obs, reward, term, trunc, step_info, _ = step_repeated(env, action, repeat, on_step)
        ret += reward
        done = term or trunc
        if done:
            outcome = step_info.get("outcome", outcome)
    emit()  # the final state
    env.close()
    steps = counts["steps"]
    return {"outcome": outcome if done else "stopped (--max-steps)", "steps": steps,
            "time_s": steps * env.config.ts_s, "return": ret, "frames": counts["frames"],
            "tau": info.get("tau")}


def parse_args(argv=None):
    p = argparse.ArgumentParser(
        prog="replay", description="Replay one evaluation episode of the gate task to a GIF/MP4.")
    p.add_argument("--policy", required=True,
                   help="actor.tflite (its actor.json beside it) or 'pd' for the PD baseline")
    p.add_argument("--seed", type=int, default=0, help="reset seed of the episode (default 0)")
    p.add_argument("--out", required=True,
                   help="output file: .gif (Pillow) or .mp4 (imageio-ffmpeg)")
    p.add_argument("--fps", type=float, default=None,
                   help="frame rate of the file (default 10 for GIF, 25 for MP4; <= 50)")
    p.add_argument("--renderer", choices=("auto", "ursina", "light"), default=None,
                   help="frame renderer (default $GATE_SIM_RENDERER or auto: Ursina if installed)")
    p.add_argument("--deterministic", action="store_true",
                   help="the deterministic model instead of the paper's stochastic one")
    p.add_argument("--max-steps", type=int, default=None,
                   help="stop after this many 20 ms periods (default: the episode limit)")
    args = p.parse_args(argv)
    ext = os.path.splitext(args.out)[1].lower()
    if ext not in DEFAULT_FPS:
        p.error("--out must end in .gif or .mp4, got %r" % args.out)
    fps = DEFAULT_FPS[ext] if args.fps is None else args.fps
    if not 0 < fps <= 1.0 / spec.TS_S:
        p.error("--fps must be in (0, %g]" % (1.0 / spec.TS_S))
    if args.max_steps is not None and args.max_steps < 1:
        p.error("--max-steps must be >= 1")
    args.ext = ext
    args.frame_every = max(1, int(round(1.0 / (fps * spec.TS_S))))
    args.fps = 1.0 / (args.frame_every * spec.TS_S)
    return args


def main(argv=None):
    args = parse_args(argv)
    try:
        controller = load_policy(args.policy)
        out_dir = os.path.dirname(os.path.abspath(args.out))
        if not os.path.isdir(out_dir):
            raise ReplayError("output folder %s does not exist" % out_dir, EXIT_BAD_PARAM)
        writer = (GifWriter if args.ext == ".gif" else Mp4Writer)(args.out, args.fps)
        summary = run_episode(controller, controller.action_repeat, seed=args.seed,
                              stochastic=not args.deterministic, renderer=args.renderer,
                              frame_every=args.frame_every, max_steps=args.max_steps,
                              on_frame=writer.add)
        writer.close()
    except ReplayError as e:
        print("replay: error: %s" % e, file=sys.stderr)
        return e.status
    print("replay: %s, seed %d, %s model: %s after %d steps (%.2f s), return %.1f"
          % (controller.describe(), args.seed,
             "deterministic" if args.deterministic else "stochastic", summary["outcome"],
             summary["steps"], summary["time_s"], summary["return"]))
    print("replay: wrote %s (%d frames at %g fps, %d bytes)"
          % (args.out, summary["frames"], args.fps, os.path.getsize(args.out)))
    return 0
