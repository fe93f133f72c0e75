"""gate_sim: the paper's gate task (point-mass quadcopter, Tustin velocity response, Algorithm 1).

The core (:mod:`spec`, :mod:`frames`, :mod:`dynamics`, :mod:`sim_step`, :mod:`reward`,
:mod:`config`, :mod:`vec_env`, :mod:`course`, :mod:`course_vec_env`) needs only numpy (and
PyYAML for files); README "Layout" lists the rest. Importing the package registers
``gate_sim/GateFlight-v0`` and ``gate_sim/GateCourse-v0`` when gymnasium is installed.
"""
from .spec import ACTION_SCALE, scale_action  # noqa: F401

ENV_ID = "gate_sim/GateFlight-v0"
#: The race course env (gate_sim.course_env; no TimeLimit: its timeout is per gate).
COURSE_ENV_ID = "gate_sim/GateCourse-v0"

try:  # gymnasium is optional for the flight side
    import gymnasium as _gym
except ImportError:  # pragma: no cover - exercised on the Python 3.8 core-only venv
    _gym = None

if _gym is not None and ENV_ID not in _gym.registry:
    from .spec import MAX_EPISODE_STEPS as _MAX

    _gym.register(id=ENV_ID, entry_point="gate_sim.env:GateFlightEnv", max_episode_steps=_MAX)
if _gym is not None and COURSE_ENV_ID not in _gym.registry:
    _gym.register(id=COURSE_ENV_ID, entry_point="gate_sim.course_env:GateCourseEnv")
