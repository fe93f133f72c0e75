"""gate_sim: the paper's gate task (point-mass quadcopter, Tustin velocity response, Algorithm 1).

Sub-packages by concern (docs/layout.md): :mod:`gate_sim.core` the numpy task core (needs only
numpy, and PyYAML for files), :mod:`gate_sim.envs` the gymnasium envs, :mod:`gate_sim.ros` the
ROS side, :mod:`gate_sim.tools` the system-identification tools; the old flat module paths are
deprecated shims. Importing the package registers
``gate_sim/GateFlight-v0`` and ``gate_sim/GateCourse-v0`` when gymnasium is installed.
"""
from .core.spec import ACTION_SCALE, scale_action  # noqa: F401

ENV_ID = "gate_sim/GateFlight-v0"
#: The race course env (gate_sim.envs.course_env; no TimeLimit: its timeout is per gate).
COURSE_ENV_ID = "gate_sim/GateCourse-v0"

try:  # gymnasium is optional for the flight side
    import gymnasium as _gym
except ImportError:  # pragma: no cover - exercised on the Python 3.8 core-only venv
    _gym = None

if _gym is not None and ENV_ID not in _gym.registry:
    from .core.spec import MAX_EPISODE_STEPS as _MAX

    _gym.register(id=ENV_ID, entry_point="gate_sim.envs.env:GateFlightEnv", max_episode_steps=_MAX)
if _gym is not None and COURSE_ENV_ID not in _gym.registry:
    _gym.register(id=COURSE_ENV_ID, entry_point="gate_sim.envs.course_env:GateCourseEnv")
