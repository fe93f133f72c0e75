"""gate_sim: the paper's gate task (point-mass quadcopter, Tustin velocity response, Algorithm 1).

The core (:mod:`spec`, :mod:`frames`, :mod:`dynamics`, :mod:`sim_step`, :mod:`reward`,
:mod:`config`, :mod:`vec_env`) needs only numpy; README "Layout" lists the rest. Importing the
package registers ``gate_sim/GateFlight-v0`` when gymnasium is installed.
"""
from .spec import ACTION_SCALE, scale_action  # noqa: F401

ENV_ID = "gate_sim/GateFlight-v0"

try:  # gymnasium is optional for the flight side
    import gymnasium as _gym
except ImportError:  # pragma: no cover - exercised on the Python 3.8 core-only venv
    _gym = None

if _gym is not None and ENV_ID not in _gym.registry:
    from .spec import MAX_EPISODE_STEPS as _MAX

    _gym.register(id=ENV_ID, entry_point="gate_sim.env:GateFlightEnv", max_episode_steps=_MAX)
