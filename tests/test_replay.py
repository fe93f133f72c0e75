"""gate_policy.replay: one evaluation episode to a GIF / MP4 (``rosrun gate_policy replay``).

The Ursina renderer is skipped where ursina is not installed (optional:
requirements-render.txt); MP4 needs imageio-ffmpeg.
"""
import importlib.util
import os
from pathlib import Path

import numpy as np
import pytest

from gate_policy import replay
from gate_sim.envs import render, render_ursina

ROOT = Path(__file__).resolve().parents[1]
needs_ursina = pytest.mark.skipif(
    not render_ursina.available(),
    reason="ursina not installed (optional: pip install -r requirements-render.txt)")


def _gif_frames(path):
    from PIL import Image

    with Image.open(path) as im:
        n = im.n_frames
        im.seek(n // 2)
        return n, np.asarray(im.convert("RGB"))


@pytest.mark.parametrize("renderer", ["light", pytest.param("ursina", marks=needs_ursina)])
def test_replay_writes_a_gif(tmp_path, renderer, capsys):
    out = tmp_path / "episode.gif"
    rc = replay.main(["--policy", "pd", "--seed", "1", "--out", str(out), "--renderer", renderer,
                      "--max-steps", "60"])
    assert rc == 0, capsys.readouterr()
    assert out.stat().st_size > 1000
    n, frame = _gif_frames(out)
    assert n >= 3
    assert np.any(np.all(np.abs(frame.astype(int) - render.MAROON) <= 3, axis=-1))
    assert "wrote" in capsys.readouterr().out


def _alternating():
    """A policy whose decisions alternate, so that holding each one 5 periods flies another
    trajectory than deciding every period; it keeps the observations it was given."""
    seen = []

    def policy(obs):
        seen.append(np.array(obs, copy=True))
        return np.array([1.0, 0.0, 0.0, 0.0]) if len(seen) % 2 else np.array([0.2, 0.5, -0.3, 0.4])

    return policy, seen


def _reference_episode(repeat, seed):
    """The same episode flown on a bare GateFlightEnv, each decision held ``repeat`` periods:
    (outcome, steps, return, observations the decisions were made on)."""
    from gate_sim.envs.env import GateFlightEnv

    policy, seen = _alternating()
    env = GateFlightEnv(stochastic=True)
    obs, _ = env.reset(seed=seed)
    steps, ret = 0, 0.0
    while True:
        action = np.asarray(policy(obs), dtype=np.float32)  # as the replay hands it on
        for _ in range(repeat):
            obs, reward, term, trunc, info = env.step(action)
            steps, ret = steps + 1, ret + reward
            if term or trunc:
                return info["outcome"], steps, ret, seen


def test_replay_episode_to_the_end_and_action_repeat():
    """The replayed episode is the env's own episode at that action repeat: same outcome, length
    and return, one decision every 5 periods, frames every 25 periods plus the first and last."""
    frames = []
    policy, decided_on = _alternating()
    res = replay.run_episode(policy, action_repeat=5, seed=2, renderer="light", frame_every=25,
                             on_frame=frames.append)
    outcome, steps, ret, ref_obs = _reference_episode(5, seed=2)
    assert (res["outcome"], res["steps"]) == (outcome, steps)
    assert res["return"] == pytest.approx(ret, rel=1e-6)
    assert len(decided_on) == -(-steps // 5)  # one decision per 5 periods, the last one cut short
    np.testing.assert_array_equal(np.array(decided_on), np.array(ref_obs))
    assert res["frames"] == len(frames) == 2 + (steps - 1) // 25
    assert res["time_s"] == pytest.approx(steps * 0.02)
    # holding the decisions matters: deciding every period flies another episode
    assert _reference_episode(1, seed=2)[1:3] != (steps, ret)


def test_replay_max_steps_cuts_a_held_action():
    """--max-steps ends the episode at that step even in the middle of a held decision."""
    calls = []

    def hover(obs):
        calls.append(obs)
        return np.zeros(4)

    res = replay.run_episode(hover, action_repeat=7, seed=0, renderer="light", frame_every=4,
                             max_steps=10)
    assert res["steps"] == 10 and res["outcome"] == "stopped (--max-steps)"
    assert len(calls) == 2  # decisions at steps 0 and 7
    assert res["frames"] == 4  # first, steps 4 and 8, last


@pytest.mark.skipif(importlib.util.find_spec("imageio_ffmpeg") is None,
                    reason="imageio-ffmpeg not installed (optional, requirements-render.txt)")
def test_replay_writes_an_mp4(tmp_path):
    out = tmp_path / "episode.mp4"
    assert replay.main(["--policy", "pd", "--out", str(out), "--renderer", "light",
                        "--max-steps", "40"]) == 0
    assert out.stat().st_size > 1000 and out.read_bytes()[4:8] == b"ftyp"


def test_replay_errors(tmp_path, capsys):
    assert replay.main(["--policy", str(tmp_path / "nope.tflite"), "--out",
                        str(tmp_path / "x.gif")]) == replay.EXIT_POLICY
    assert "not found" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        replay.main(["--policy", "pd", "--out", str(tmp_path / "x.avi")])


def test_replay_refuses_a_16_input_controller(tmp_path, capsys, monkeypatch):
    """The replay flies the single gate: a ``gate+next+passed`` controller (the passed gate is a
    course's) is refused before anything is written."""
    from gate_policy.controllers import Controller

    sixteen = Controller("sixteen", "tflite", lambda obs: np.zeros(4), layout="gate+next+passed")
    monkeypatch.setattr(replay, "load_controller", lambda spec: sixteen)
    out = tmp_path / "x.gif"
    assert replay.main(["--policy", "a16.tflite", "--out", str(out)]) == replay.EXIT_POLICY
    err = capsys.readouterr().err
    assert "takes 16 inputs (gate+next+passed)" in err and "single gate" in err
    assert not out.exists()


def test_replay_is_installed():
    node = ROOT / "src" / "gate_policy" / "nodes" / "replay"
    assert os.access(node, os.X_OK)
    assert "nodes/replay" in (ROOT / "src" / "gate_policy" / "CMakeLists.txt").read_text()
