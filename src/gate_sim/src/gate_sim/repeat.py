"""Action repeat for one gymnasium env: hold one action for ``repeat`` periods.

The single-drone form of ``VecGateFlight.step(actions, repeat)`` (same rules: rewards add up,
the hold stops when the episode ends). Used by the bridge backend and replay; the flight node
holds decisions the same way (``FlightParams.action_repeat``).
"""
from __future__ import annotations


def check_repeat(repeat):
    """``repeat`` as an int >= 1, else ValueError."""
    if isinstance(repeat, bool) or int(repeat) != repeat or int(repeat) < 1:
        raise ValueError("repeat must be an integer >= 1, got %r" % (repeat,))
    return int(repeat)


def step_repeated(env, action, repeat, on_step=None):
    """Step ``env`` with ``action`` up to ``repeat`` times, stopping when the episode ends.

    :param on_step: optional ``on_step(obs, reward, terminated, truncated, info)`` after every
        period (e.g. to take a frame).
    :return: ``(obs, total_reward, terminated, truncated, info, periods)`` of the last period.
    """
    total = 0.0
    periods = 0
    for _ in range(check_repeat(repeat)):
        obs, reward, terminated, truncated, info = env.step(action)
        total += reward
        periods += 1
        if on_step is not None:
            on_step(obs, reward, terminated, truncated, info)
        if terminated or truncated:
            break
    return obs, total, terminated, truncated, info, periods
