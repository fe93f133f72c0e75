"""Training hyperparameters: one documented dataclass (:class:`TrainConfig`, the paper's
defaults), the presets read from ``src/gate_td3/presets/*.yaml`` (:data:`PRESETS`), and YAML /
KEY=VALUE overlays. Unknown keys and presets raise ``ValueError`` naming them. Presets:
docs/training.md, "Presets".
"""
from __future__ import annotations

import dataclasses
import os
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any, Dict, List, Optional

#: accepted values of the deprecated ``update_impl`` (:func:`check_update_impl`)
UPDATE_IMPLS = ("fused", "plain")


def check_update_impl(value, stacklevel=2) -> str:
    """The update implementation to run for ``update_impl`` = ``value``: always ``"fused"``, the
    only one since issue 18; ``"plain"`` (the reference, now ``tests/td3_oracle.py``) warns
    (DeprecationWarning), anything else is a ValueError."""
    if value not in UPDATE_IMPLS:
        raise ValueError("update_impl must be one of %s, got %r" % (", ".join(UPDATE_IMPLS), value))
    if value == "plain":
        warnings.warn("update_impl 'plain' is deprecated (issue 18): TD3 has one update path, the "
                      "fused one (the same mathematics; the plain reference is tests/td3_oracle.py)"
                      "; running 'fused'", DeprecationWarning, stacklevel=stacklevel + 1)
    return "fused"


#: accepted values of ``demonstrator``
DEMONSTRATORS = ("pd", "racer")


@dataclass
class TrainConfig:
    """TD3 (Algorithm 2) settings. Steps count simulator periods (50 Hz) summed over all drones."""

    # --- run ---
    seed: int = 0  #: master seed (torch, replay sampling, env seeds)
    total_steps: int = 2_500_000  #: simulator periods over all drones
    stochastic: bool = True  #: train on the paper's stochastic model
    num_envs: int = 1  #: parallel drones (local backend: vectorised env)
    action_repeat: int = 1  #: periods each decision is held (1 = 50 Hz decisions)
    sim: Dict[str, Any] = field(default_factory=dict)  #: gate_sim SimConfig overrides
    #: race course (issue 11, docs/course.md): "" = the paper's single-gate task (VecGateFlight),
    #: else a shipped course name, a course YAML path, "random:N" (a new random N-gate course
    #: per episode, gate_sim.envs.course_vec_env.VecGateCourse; the wide generator ranges) or
    #: "random:N:v1" (issue 11's ranges); never a held-out course (refused by task())
    course: str = ""
    #: observation layout (gate_sim.core.course_obs.OBS_LAYOUTS): "gate" = the paper's 8 inputs,
    #: "gate+next" = 12 (plus the next gate's pose in the current gate's frame),
    #: "gate+next+passed" = 16 (plus the drone in the passed gate's frame and that gate's yaw; a
    #: course only: the single gate has no passed gate)
    observation: str = "gate"

    # --- TD3 (paper symbols) ---
    actor_lr: float = 1e-5  #: alpha, Adam learning rate of the actor
    critic_lr: float = 2e-5  #: beta, Adam learning rate of both critics
    polyak_tau: float = 1e-3  #: tau of Polyak averaging, theta' <- tau theta + (1-tau) theta'
    gamma: float = 0.99  #: discount per decision
    #: n-step returns: each stored transition sums up to this many decisions' rewards and
    #: bootstraps with gamma^m (gate_td3.buffers.NStepWindow); 1 = the paper's one-step target
    n_step: int = 1
    batch_size: int = 256
    buffer_size: int = 1_000_000
    policy_delay: int = 2  #: actor and targets updated every 2nd critic update
    target_noise: float = 0.2  #: sigma of target policy smoothing (normalised action units)
    target_noise_clip: float = 0.5  #: c, clip of the smoothing noise
    ou_sigma: float = 0.15  #: Ornstein-Uhlenbeck exploration sigma
    ou_theta: float = 0.2  #: Ornstein-Uhlenbeck mean reversion theta
    reward_scale: float = 1.0  #: rewards are multiplied by this for learning only
    learning_starts: int = 10_000  #: decisions (all drones) of random-policy warm-up
    updates_per_decision: float = 1.0  #: critic updates per stored transition
    grad_clip: float = 0.0  #: max grad norm (0 = off)
    #: decisions (all drones) flown by a noisy PD controller first, stored as demonstrations with
    #: the clean PD action as label (0 = plain TD3 warm-up with random actions)
    demo_decisions: int = 0
    bc_weight: float = 0.0  #: weight of the Q-filtered behaviour-cloning term on demonstrations
    #: supervised actor steps (batch ``batch_size``) on the demonstrations the moment the last one
    #: is stored: plain behaviour cloning before TD3 takes over (0 = none; gate_td3.td3.TD3.
    #: clone_step; docs/training.md "Demonstrations")
    bc_pretrain_updates: int = 0
    #: an unfiltered behaviour cloning term on the demonstrations, this weight (relative to the
    #: Q-filtered one) when the last demonstration is stored, falling linearly to 0 over
    #: ``bc_anchor_decisions`` decisions: the actor stays near the demonstrator while the critic
    #: learns, then RL may leave it (0 = none; gate_td3.td3.TD3.bc_loss)
    bc_anchor_weight: float = 0.0
    bc_anchor_decisions: int = 0
    pd_gains: Dict[str, Any] = field(default_factory=dict)  #: PD demonstrator gain overrides
    #: the demonstrator: "pd" (gate_policy.pd, on the paper's 8 inputs, chained gate by gate on
    #: a course) or "racer" (gate_policy.racer, courses only: needs observation
    #: "gate+next+passed")
    demonstrator: str = "pd"
    racer_gains: Dict[str, Any] = field(default_factory=dict)  #: racer gain overrides

    # --- evaluation / outputs ---
    eval_every_s: float = 30.0  #: wall seconds between evaluations
    #: evaluate every this many simulator periods instead (0 = by wall time, ``eval_every_s``);
    #: the ``paper`` preset evaluates by steps, as the paper's learning curve is drawn
    eval_every_steps: int = 0
    eval_episodes: int = 1000  #: stochastic episodes per evaluation, deterministic actor
    eval_screen_episodes: int = 200  #: a cheaper first pass; the full evaluation runs only once
    #: the screen is within 5 points of ``target_success`` (0 = always the full evaluation)
    target_success: float = 0.95  #: success rate at which the run is "solved" (logged)
    #: schedule once solved (the first full evaluation >= ``target_success``; every later
    #: evaluation is then a full one): both Adam learning rates are multiplied by
    #: ``solved_lr_scale`` and ``updates_per_decision`` by ``solved_update_scale`` (1 = unchanged;
    #: docs/training.md, "Stability")
    solved_lr_scale: float = 1.0
    solved_update_scale: float = 1.0
    #: start that schedule only at the first full evaluation >= this instead (0 = at
    #: ``target_success``; otherwise in [``target_success``, 1]): a run that first passes 95 %
    #: keeps learning at full rate until it is this good
    solved_schedule_success: float = 0.0
    stop_at_success: float = 0.0  #: stop early once eval success >= this (0 = never)
    checkpoint_every_s: float = 120.0
    #: keep the exported actor as it stood at these wall minutes in ``at_<m>min/`` of the run
    #: folder (gate_td3.logs.RunLogger.snapshot; the time-to-policy goals' checkpoints)
    snapshot_minutes: List[float] = field(default_factory=list)
    #: which evaluation's actor is exported (gate_td3.selection): "time" = success within 0.5
    #: points of the best, then the shortest mean time to gate; "return" = (success, mean return),
    #: the paper's ranking
    select_by: str = "time"
    #: episodes of the final report of the exported actor, on seeds disjoint from the selection's
    #: (0 = no report)
    report_episodes: int = 1000
    #: torch intra-op threads: 2 (both cores of this machine) with OpenMP's passive wait policy,
    #: which ``import gate_td3`` sets; 1.2-1.5x faster than 1 thread on a quiet machine and about
    #: as fast with other busy processes (docs/training.md, "Threads")
    torch_threads: int = 2
    #: widths of the actor's two hidden layers (the exported network; the paper's 400-300) and
    #: of each critic's: smaller layers make an update cheaper (issue 23's lever)
    actor_hidden: List[int] = field(default_factory=lambda: [400, 300])
    critic_hidden: List[int] = field(default_factory=lambda: [400, 300])
    #: layer norm (learned gain and bias) on both critics' hidden layers, before each ReLU
    #: (gate_td3.networks.Critic); the actor, and so the exported model, is unchanged
    critic_layer_norm: bool = False
    #: start-region curriculum (the single gate only; gate_td3.curriculum): training starts come
    #: from the start region scaled by ``start_curriculum_scale`` towards the gate, the scale
    #: growing linearly to 1 (the whole region) over this many decisions (all drones);
    #: evaluations always start from the whole region (0 = off; docs/training.md, "scratch")
    start_curriculum_decisions: int = 0
    start_curriculum_scale: float = 0.2  #: the region's scale at the first decision, (0, 1]
    #: end the curriculum once the run is solved (``first_solved_s``): from then on training
    #: starts from the whole region, the one the evaluations use
    start_curriculum_until_solved: bool = False
    #: deprecated (issue 18), kept so that old run folders load: "fused", the only TD3 update
    #: (both critics in one batched matmul, fused Adam, in-place Polyak); "plain" warns and is
    #: read as "fused" (docs/training.md, "Fast updates")
    update_impl: str = "fused"
    #: opt-in: forward and backward passes of the update in bfloat16 autocast (AMX);
    #: weights, Adam state and losses stay float32. Not the same mathematics as float32
    update_bf16: bool = False

    def __post_init__(self):
        self.validate()

    def validate(self):
        def pos(name, strict=True):
            v = getattr(self, name)
            if (v <= 0) if strict else (v < 0):
                raise ValueError("%s must be %s 0, got %r" % (name, ">" if strict else ">=", v))

        for n in ("total_steps", "num_envs", "action_repeat", "batch_size", "buffer_size",
                  "policy_delay", "eval_episodes", "torch_threads", "n_step"):
            pos(n)
        for n in ("actor_lr", "critic_lr", "polyak_tau", "reward_scale"):
            pos(n)
        if self.eval_screen_episodes < 0:
            raise ValueError("eval_screen_episodes must be >= 0, got %r"
                             % (self.eval_screen_episodes,))
        for n in ("target_noise", "target_noise_clip", "ou_sigma", "ou_theta", "learning_starts",
                  "updates_per_decision", "grad_clip", "demo_decisions", "bc_weight",
                  "bc_pretrain_updates", "bc_anchor_weight", "bc_anchor_decisions",
                  "eval_every_s", "checkpoint_every_s", "stop_at_success",
                  "start_curriculum_decisions"):
            pos(n, strict=False)
        for n in ("solved_lr_scale", "solved_update_scale", "start_curriculum_scale"):
            v = getattr(self, n)
            if not 0.0 < v <= 1.0:
                raise ValueError("%s must be in (0, 1], got %r" % (n, v))
        if self.solved_schedule_success and not \
                self.target_success <= self.solved_schedule_success <= 1.0:
            raise ValueError("solved_schedule_success must be 0 or in [target_success (%r), 1], "
                             "got %r" % (self.target_success, self.solved_schedule_success))
        if not 0.0 < self.gamma <= 1.0:
            raise ValueError("gamma must be in (0, 1], got %r" % (self.gamma,))
        if self.polyak_tau > 1.0:
            raise ValueError("polyak_tau must be <= 1, got %r" % (self.polyak_tau,))
        if self.eval_every_steps < 0 or self.report_episodes < 0:
            raise ValueError("eval_every_steps and report_episodes must be >= 0, got %r, %r"
                             % (self.eval_every_steps, self.report_episodes))
        from .selection import SELECT_MODES

        if self.select_by not in SELECT_MODES:
            raise ValueError("select_by must be one of %s, got %r"
                             % (", ".join(SELECT_MODES), self.select_by))
        self.update_impl = check_update_impl(self.update_impl, stacklevel=4)
        if not isinstance(self.snapshot_minutes, (list, tuple)) or not all(
                isinstance(m, (int, float)) and not isinstance(m, bool) and m > 0
                for m in self.snapshot_minutes):
            raise ValueError("snapshot_minutes must be a list of minutes > 0, got %r"
                             % (self.snapshot_minutes,))
        self.snapshot_minutes = [float(m) for m in self.snapshot_minutes]
        for n in ("actor_hidden", "critic_hidden"):
            v = getattr(self, n)
            if not isinstance(v, (list, tuple)) or len(v) != 2 or not all(
                    isinstance(w, int) and not isinstance(w, bool) and w > 0 for w in v):
                raise ValueError("%s must be two layer widths > 0, e.g. [400, 300], got %r"
                                 % (n, v))
            setattr(self, n, [int(w) for w in v])
        if not isinstance(self.sim, dict):
            raise ValueError("sim must be a mapping of gate_sim config keys")
        from gate_sim.core.course_obs import OBS_LAYOUTS

        if self.observation not in OBS_LAYOUTS:
            raise ValueError("observation must be one of %s, got %r"
                             % (", ".join(sorted(OBS_LAYOUTS)), self.observation))
        if self.demonstrator not in DEMONSTRATORS:
            raise ValueError("demonstrator must be one of %s, got %r"
                             % (", ".join(DEMONSTRATORS), self.demonstrator))
        if self.demonstrator == "racer" and self.observation != "gate+next+passed":
            raise ValueError("demonstrator 'racer' flies on the 16-input observation: set "
                             "observation: gate+next+passed (got %r)" % (self.observation,))
        if not isinstance(self.racer_gains, dict):
            raise ValueError("racer_gains must be a mapping of gate_policy.racer.RacerGains keys")
        if not isinstance(self.course, str):
            raise ValueError("course must be a string (a course name, a YAML path, random:N or "
                             "empty), got %r" % (self.course,))
        if self.start_curriculum_decisions and self.course:
            raise ValueError("start_curriculum_decisions needs the single gate (course empty): a "
                             "course starts at its own start pose, got course %r" % (self.course,))
        if self.observation == "gate+next+passed" and not self.course:
            raise ValueError("observation 'gate+next+passed' needs a course (the passed gate is "
                             "the course's); the single gate (course empty) gives 'gate' or "
                             "'gate+next'")

    @property
    def obs_dim(self) -> int:
        """Observation size of :attr:`observation` (8, 12 or 16): the replay buffer's and the
        nets'."""
        from gate_sim.core.course_obs import obs_layout_names

        return len(obs_layout_names(self.observation))

    def task(self):
        """The task trained and evaluated on (:class:`gate_td3.rollouts.Task`): :attr:`course`,
        or the paper's single gate when it is empty.

        :raises gate_sim.course.CourseError: a bad course (the message names the file / key), or
            a held-out course (``held_out: true``, issue 20: for evaluation only, never trained
            on; docs/course.md "Held-out courses").
        """
        from gate_sim.core.course_file import CourseError

        from .rollouts import PAPER, course_task

        if not self.course:
            return PAPER
        task = course_task(self.course)
        fixed = getattr(task.course, "fixed", None)
        if fixed is not None and fixed.held_out:
            raise CourseError(
                "course %r (%s) is held out: it is for evaluation only (evaluate --course), "
                "never for training, demonstrations or a preset (docs/course.md \"Held-out "
                "courses\")" % (self.course, fixed.source))
        return task

    def course_source(self):
        """:class:`gate_sim.course.CourseSource` of :attr:`course`, None for the single gate.

        :raises gate_sim.course.CourseError: a bad course (the message names the file / key).
        """
        return self.task().course if self.course else None

    def to_dict(self) -> Dict[str, Any]:
        return dataclasses.asdict(self)

    def replace(self, **overrides) -> "TrainConfig":
        return apply_overrides(self, overrides)


#: the key of a preset file that names the preset it starts from (``inherit: default``)
INHERIT_KEY = "inherit"


def presets_dir():
    """The folder of the preset files: ``src/gate_td3/presets`` next to this source (source and
    devel space), else ``<prefix>/share/gate_td3/presets`` of an install (as
    :func:`gate_sim.core.course_file.courses_dir`)."""
    here = os.path.dirname(os.path.abspath(__file__))
    source = os.path.normpath(os.path.join(here, "..", "..", "presets"))
    installed = os.path.normpath(os.path.join(here, "..", "..", "..", "..", "share", "gate_td3",
                                              "presets"))
    return installed if not os.path.isdir(source) and os.path.isdir(installed) else source


def preset_names(directory=None):
    """The preset names: the ``*.yaml`` files of :func:`presets_dir`, sorted."""
    directory = directory or presets_dir()
    return sorted(f[:-5] for f in os.listdir(directory) if f.endswith(".yaml"))


def load_preset(name, directory=None, _seen=()) -> Dict[str, Any]:
    """The config keys preset ``name`` changes from :class:`TrainConfig`'s defaults: its file's
    keys over those of the preset it names under ``inherit`` (top-level keys replace the
    inherited ones; a ``sim`` or ``pd_gains`` mapping as a whole). ValueError for an unknown
    preset (naming the known ones), a file that is not a mapping, or an inheritance cycle."""
    import yaml

    directory = directory or presets_dir()
    known = preset_names(directory)
    if name not in known:
        raise ValueError("unknown preset %r (known: %s)" % (name, ", ".join(known)))
    path = os.path.join(directory, name + ".yaml")
    with open(path) as f:
        data = yaml.safe_load(f) or {}
    if not isinstance(data, dict):
        raise ValueError("%s: expected a mapping of config keys" % path)
    parent = data.pop(INHERIT_KEY, None)
    if parent is None:
        return data
    if parent in _seen + (name,):
        raise ValueError("%s: inherit %r makes a cycle (%s)"
                         % (path, parent, " -> ".join(_seen + (name, parent))))
    return dict(load_preset(parent, directory, _seen + (name,)), **data)


class _Presets(Mapping):
    """Read-only mapping preset name -> :func:`load_preset` (read from the file on each access,
    so a caller's changes to a returned dict reach no other caller)."""

    def __getitem__(self, name):
        if name not in preset_names():
            raise KeyError(name)
        return load_preset(name)

    def __iter__(self):
        return iter(preset_names())

    def __len__(self):
        return len(preset_names())


#: the presets (src/gate_td3/presets/*.yaml; docs/training.md, "Presets"): ``paper`` (the
#: paper's recipe), ``default`` (tuned: many drones, 10 Hz decisions, PD demonstrations),
#: ``robust`` (``default`` plus domain randomisation), ``scratch`` (``default`` without
#: demonstrations), ``course`` (random 5-gate race courses of the wide generator, 16 inputs, the
#: racer's demonstrations cloned first; docs/course.md), ``course_v1`` (``course`` before issue
#: 21: v1 courses, 12 inputs, PD demonstrations) and ``course_plants`` (``course`` on a
#: randomised mix of both plants; docs/plant.md)
PRESETS: Mapping = _Presets()


def apply_overrides(base: TrainConfig, overrides: Optional[Dict[str, Any]]) -> TrainConfig:
    """Return a copy of ``base`` with ``overrides``; unknown keys raise ValueError naming them."""
    overrides = dict(overrides or {})
    known = {f.name: f for f in fields(TrainConfig)}
    unknown = sorted(set(overrides) - set(known))
    if unknown:
        raise ValueError("unknown config key(s): %s (known: %s)"
                         % (", ".join(unknown), ", ".join(sorted(known))))
    d = base.to_dict()
    for k, v in overrides.items():
        default = d[k]
        if isinstance(default, bool) and isinstance(v, str):
            v = v.lower() in ("1", "true", "yes", "on")
        elif isinstance(default, (int, float)) and not isinstance(default, bool) \
                and isinstance(v, str):
            v = type(default)(float(v)) if isinstance(default, int) else float(v)
        elif isinstance(default, int) and not isinstance(default, bool) \
                and isinstance(v, float) and v.is_integer():
            v = int(v)
        d[k] = v
    return TrainConfig(**d)


def make_config(preset: str = "default", yaml_path: Optional[str] = None,
                overrides: Optional[Dict[str, Any]] = None) -> TrainConfig:
    """Preset, then a YAML file, then explicit overrides."""
    cfg = apply_overrides(TrainConfig(), load_preset(preset))
    if yaml_path:
        import yaml

        with open(yaml_path) as f:
            data = yaml.safe_load(f) or {}
        if not isinstance(data, dict):
            raise ValueError("%s: expected a mapping of config keys" % yaml_path)
        cfg = apply_overrides(cfg, data)
    return apply_overrides(cfg, overrides)
