"""Replay one evaluation episode to a GIF or MP4.

``rosrun gate_sim replay --policy actor.tflite|pd --seed S --out episode.gif|episode.mp4``

Flies one episode of :class:`gate_sim.env.GateFlightEnv` (the paper's stochastic model unless
``--deterministic``; ``render_mode="rgb_array"``) with

* a trained actor: ``--policy DIR/actor.tflite`` (its ``actor.json`` beside it), run by
  :class:`gate_policy.tflite_policy.TFLitePolicy`, each decision held for the
  ``training_config.action_repeat`` periods it was trained with;
* the PD baseline: ``--policy pd`` (:class:`gate_policy.pd.PDController`, one decision per period).

Frames: ``--renderer auto`` (default) uses the Ursina scene offscreen when ursina is installed
(``requirements-render.txt``), else the light top/side view (:mod:`gate_sim.render`). GIFs are
written with Pillow (a matplotlib dependency, always present); MP4s need imageio-ffmpeg
(``requirements-render.txt``), otherwise write a GIF.

gate_policy is imported at run time only (it depends on gate_sim, not the other way round), so
this tool needs a workspace with both packages, as the workstation image has.

Exit status: 0 written, 2 bad arguments, 3 the policy cannot be loaded, 4 MP4 without
imageio-ffmpeg.
"""
from __future__ import annotations

import argparse
import os
import sys

import numpy as np

from . import spec

EXIT_BAD_ARGS = 2
EXIT_POLICY = 3
EXIT_NO_MP4 = 4

#: Default frame rates of the written file (frames are taken every round(50 / fps) periods).
DEFAULT_FPS = {".gif": 10.0, ".mp4": 25.0}


class ReplayError(RuntimeError):
    def __init__(self, message, status):
        super().__init__(message)
        self.status = status


def load_policy(policy):
    """``(callable obs -> normalised action, action_repeat, description)`` for ``--policy``."""
    if policy == "pd":
        from gate_policy.pd import PDController

        return PDController(), 1, "PD baseline (gate_policy.pd)"
    from gate_policy.tflite_policy import PolicyLoadError, TFLitePolicy

    try:
        actor = TFLitePolicy(policy)
    except PolicyLoadError as e:
        raise ReplayError("cannot load the policy: %s" % e, EXIT_POLICY) from e
    repeat = action_repeat_from_metadata(actor.metadata)
    return actor, repeat, "%s (%s, action_repeat %d)" % (actor.path, actor.interpreter_module, repeat)


def action_repeat_from_metadata(metadata):
    """``training_config.action_repeat`` of an actor.json (1 if absent); see gate_policy.flight."""
    try:
        from gate_policy.flight import action_repeat_from_metadata as from_meta
    except ImportError:  # pragma: no cover - older gate_policy without flight.py
        cfg = (metadata or {}).get("training_config") or {}
        return int(cfg.get("action_repeat", 1))
    try:
        return from_meta(metadata)
    except ValueError as e:
        raise ReplayError(str(e), EXIT_POLICY) from e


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
    from .env import GateFlightEnv

    env = GateFlightEnv(stochastic=stochastic, render_mode="rgb_array", renderer=renderer)
    obs, info = env.reset(seed=seed)
    frames, steps, ret, outcome = 0, 0, 0.0, "none"
    limit = env.config.max_episode_steps if max_steps is None else int(max_steps)

    def emit():
        nonlocal frames
        if on_frame is not None:
            on_frame(env.render())
        frames += 1

    emit()
    done = False
    while not done and steps < limit:
        action = np.asarray(policy(obs), dtype=np.float32).reshape(spec.ACTION_DIM)
        for _ in range(action_repeat):
            obs, reward, term, trunc, step_info = env.step(action)
            steps += 1
            ret += reward
            done = term or trunc
            if done:
                outcome = step_info.get("outcome", outcome)
            if done or steps >= limit:
                break
            if steps % frame_every == 0:
                emit()
    emit()  # the final state
    env.close()
    return {"outcome": outcome if done else "stopped (--max-steps)", "steps": steps,
            "time_s": steps * env.config.ts_s, "return": ret, "frames": frames,
            "tau": info.get("tau")}


def parse_args(argv=None):
    p = argparse.ArgumentParser(
        prog="replay", description="Replay one evaluation episode of the gate task to a GIF/MP4.")
    p.add_argument("--policy", required=True,
                   help="actor.tflite (its actor.json beside it) or 'pd' for the PD baseline")
    p.add_argument("--seed", type=int, default=0, help="reset seed of the episode (default 0)")
    p.add_argument("--out", required=True, help="output file: .gif (Pillow) or .mp4 (imageio-ffmpeg)")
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
        policy, repeat, what = load_policy(args.policy)
        out_dir = os.path.dirname(os.path.abspath(args.out))
        if not os.path.isdir(out_dir):
            raise ReplayError("output folder %s does not exist" % out_dir, EXIT_BAD_ARGS)
        writer = (GifWriter if args.ext == ".gif" else Mp4Writer)(args.out, args.fps)
        summary = run_episode(policy, repeat, seed=args.seed, stochastic=not args.deterministic,
                              renderer=args.renderer, frame_every=args.frame_every,
                              max_steps=args.max_steps, on_frame=writer.add)
        writer.close()
    except ReplayError as e:
        print("replay: error: %s" % e, file=sys.stderr)
        return e.status
    print("replay: %s, seed %d, %s model: %s after %d steps (%.2f s), return %.1f"
          % (what, args.seed, "deterministic" if args.deterministic else "stochastic",
             summary["outcome"], summary["steps"], summary["time_s"], summary["return"]))
    print("replay: wrote %s (%d frames at %g fps, %d bytes)"
          % (args.out, summary["frames"], args.fps, os.path.getsize(args.out)))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
