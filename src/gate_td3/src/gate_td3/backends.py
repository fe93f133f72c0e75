"""Training backends: where the trainer's transitions come from (docs/training.md "Backends").

``make_backend(name, cfg)`` returns an object with the :class:`gate_sim.vec_env.VecGateFlight`
interface the trainer uses: ``local`` is a ``VecGateFlight`` of ``cfg.num_envs`` drones in this
process; ``ros`` is a :class:`BridgeVecEnv` over one :class:`gate_td3.bridge_env.GateBridgeEnv`
(one drone flown through the gate_sim node's topics, configured from the node's parameters).
"""
from __future__ import annotations

import numpy as np

from gate_sim.config import SimConfig
from gate_sim.episode import check_action
from gate_sim.repeat import step_repeated
from gate_sim.reward import NONE, OUTCOMES, episode_end

BACKENDS = ("local", "ros")


def sim_config(cfg):
    """The trainer's simulator config: ``cfg.sim`` overrides on ``SimConfig(stochastic=...)``."""
    return SimConfig.from_dict(cfg.sim, base=SimConfig(stochastic=cfg.stochastic))


class BridgeVecEnv:
    """One :class:`GateBridgeEnv` behind the :class:`VecGateFlight` interface (``num_envs`` = 1).

    ``step(actions (1, 4), repeat)`` holds the action for ``repeat`` periods (one command message
    each), stopping early when the episode ends; rewards add up over the held periods. A finished
    episode is reset in the same call (``info["final_observation"]`` holds its last observation).
    """

    num_envs = 1

    def __init__(self, env):
        self.env = env
        self.config = env.config
        self._needs_reset = True
        self._return = 0.0
        self._length = 0

    def reset(self, seed=None, options=None):
        state = (options or {}).get("state")
        opts = None if state is None else {"state": np.asarray(state, dtype=np.float64).reshape(-1)}
        obs, info = self.env.reset(seed=None if seed is None else int(seed), options=opts)
        self._return, self._length = 0.0, 0
        self._needs_reset = False
        return obs[None, :].astype(np.float32), {}

    def step(self, actions, repeat=1):
        if self._needs_reset:
            raise RuntimeError("call reset() before step()")
        act = check_action(actions, 1)[0]
        obs, total, term, trunc, info, periods = step_repeated(self.env, act, repeat)
        self._length += periods
        outcome = OUTCOMES.index(info["outcome"]) if term or trunc else NONE
        self._return += total
        obs = obs[None, :].astype(np.float32)
        out = np.array([outcome], dtype=np.int8)
        terminated, truncated = episode_end(out)
        info = {"outcome": out}
        if outcome != NONE:
            info["final_observation"] = obs.copy()
            info["episode_return"] = np.array([self._return])
            info["episode_length"] = np.array([self._length], dtype=np.int64)
            info["done_index"] = np.array([0])
            first, _ = self.env.reset()
            obs[0] = first
            self._return, self._length = 0.0, 0
        return obs, np.array([total]), terminated, truncated, info

    def close(self):
        self.env.close()


def _ros_backend(cfg, node=None, timeout_s=None):
    from .bridge_env import (
        DEFAULT_NODE,
        DEFAULT_TIMEOUT_S,
        GateBridgeEnv,
        ensure_ros_node,
        wait_for_master,
    )

    node = DEFAULT_NODE if node is None else node

    if timeout_s is None:  # the trainer node's ~bridge_timeout (sim_train.launch sets it)
        rospy = ensure_ros_node()
        wait_for_master(DEFAULT_TIMEOUT_S)
        timeout_s = float(rospy.get_param("~bridge_timeout", DEFAULT_TIMEOUT_S))
    env = GateBridgeEnv.from_node_params(node=node, timeout_s=timeout_s)
    mine = sim_config(cfg)
    if env.config.to_dict() != mine.to_dict():
        diff = sorted(k for k, v in mine.to_dict().items() if env.config.to_dict()[k] != v)
        try:
            import rospy

            rospy.logwarn("ros backend: the gate_sim node's simulator config differs from the "
                          "trainer's in %s; training uses the node's, evaluation the trainer's "
                          "(set the node's ~stochastic/~sim_config to match)", ", ".join(diff))
        except Exception:
            pass
    return BridgeVecEnv(env)


def make_backend(name, cfg, **kwargs):
    """Backend ``name`` (``local`` or ``ros``) for the trainer config ``cfg``.

    :param kwargs: ``ros`` only: ``node`` (default ``/gate_sim``) and ``timeout_s`` (default: the
        private ROS parameter ``~bridge_timeout``, else 5 s).
    :raises ValueError: for an unknown name.
    """
    if name == "local":
        from gate_sim.vec_env import VecGateFlight

        return VecGateFlight(cfg.num_envs, config=sim_config(cfg))
    if name == "ros":
        return _ros_backend(cfg, **kwargs)
    raise ValueError("unknown backend %r (known: %s)" % (name, ", ".join(BACKENDS)))
