"""Training hyperparameters: one documented dataclass (:class:`TrainConfig`), the presets
``paper`` (the paper's recipe), ``default`` (tuned: many drones, 10 Hz decisions, PD
demonstrations), ``robust`` (``default`` plus domain randomisation) and ``course`` (random
5-gate race courses, 12 inputs; docs/course.md), and YAML / KEY=VALUE
overlays. Unknown keys and presets raise ``ValueError`` naming them. Presets: docs/training.md.
"""
from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass, field, fields
from typing import Any, Dict, Optional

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
    #: else a shipped course name, a course YAML path or "random:N" (a new random N-gate course
    #: per episode, gate_sim.course_vec_env.VecGateCourse)
    course: str = ""
    #: observation layout (gate_sim.course.OBS_LAYOUTS): "gate" = the paper's 8 inputs,
    #: "gate+next" = 12 (plus the next gate's pose in the current gate's frame)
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
    pd_gains: Dict[str, Any] = field(default_factory=dict)  #: PD demonstrator gain overrides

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
    stop_at_success: float = 0.0  #: stop early once eval success >= this (0 = never)
    checkpoint_every_s: float = 120.0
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
    #: layer norm (learned gain and bias) on both critics' hidden layers, before each ReLU
    #: (gate_td3.networks.Critic); the actor, and so the exported model, is unchanged
    critic_layer_norm: bool = False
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
                  "eval_every_s", "checkpoint_every_s", "stop_at_success"):
            pos(n, strict=False)
        for n in ("solved_lr_scale", "solved_update_scale"):
            v = getattr(self, n)
            if not 0.0 < v <= 1.0:
                raise ValueError("%s must be in (0, 1], got %r" % (n, v))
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
        if not isinstance(self.sim, dict):
            raise ValueError("sim must be a mapping of gate_sim config keys")
        from gate_sim.course import OBS_LAYOUTS

        if self.observation not in OBS_LAYOUTS:
            raise ValueError("observation must be one of %s, got %r"
                             % (", ".join(sorted(OBS_LAYOUTS)), self.observation))
        if not isinstance(self.course, str):
            raise ValueError("course must be a string (a course name, a YAML path, random:N or "
                             "empty), got %r" % (self.course,))

    @property
    def obs_dim(self) -> int:
        """Observation size of :attr:`observation` (8 or 12): the replay buffer's and the nets'."""
        from gate_sim.course import obs_layout_names

        return len(obs_layout_names(self.observation))

    def task(self):
        """The task trained and evaluated on (:class:`gate_td3.rollouts.Task`): :attr:`course`,
        or the paper's single gate when it is empty.

        :raises gate_sim.course.CourseError: a bad course (the message names the file / key).
        """
        from .rollouts import PAPER, course_task

        return course_task(self.course) if self.course else PAPER

    def course_source(self):
        """:class:`gate_sim.course.CourseSource` of :attr:`course`, None for the single gate.

        :raises gate_sim.course.CourseError: a bad course (the message names the file / key).
        """
        return self.task().course if self.course else None

    def to_dict(self) -> Dict[str, Any]:
        return dataclasses.asdict(self)

    def replace(self, **overrides) -> "TrainConfig":
        return apply_overrides(self, overrides)


#: ``paper``: the paper's recipe (section "Training Results"). ``default``: many drones, decisions
#: at 10 Hz (action repeat 5, as the flight node), rewards x0.01 for learning, larger learning
#: rates, and PD demonstrations with Q-filtered behaviour cloning, and once solved lr x0.1 and
#: half the updates (docs/training.md, "Stability"); the actor is unchanged.
PRESETS: Dict[str, Dict[str, Any]] = {
    "paper": dict(
        actor_lr=1e-5, critic_lr=2e-5, polyak_tau=1e-3, target_noise=0.2, total_steps=2_500_000,
        num_envs=1, action_repeat=1, updates_per_decision=1.0, learning_starts=10_000,
        reward_scale=1.0, batch_size=256, eval_every_steps=25_000, eval_episodes=200,
        eval_screen_episodes=0, select_by="return",
    ),
    "default": dict(
        actor_lr=1e-3, critic_lr=1e-3, polyak_tau=5e-3, target_noise=0.2, gamma=0.99,
        total_steps=1_000_000, num_envs=32, action_repeat=5, updates_per_decision=0.25,
        learning_starts=20_000, demo_decisions=20_000, bc_weight=1.0, reward_scale=0.01,
        batch_size=256, stop_at_success=0.0, solved_lr_scale=0.1, solved_update_scale=0.5,
    ),
}
#: ``default`` plus domain randomisation, drawn per episode: tau from 0.5x the paper's lower to
#: 2x its upper stochastic bound, 0-3 periods (0-60 ms) of command latency, noise x1.5. The
#: trainer's evaluations (and so the exported best actor) use the same randomised model.
PRESETS["robust"] = dict(
    PRESETS["default"],
    sim=dict(
        tau_low_s=[0.5 * v for v in (0.35, 0.35, 0.08, 0.08)],
        tau_high_s=[2.0 * v for v in (0.45, 0.45, 0.13, 0.13)],
        latency_steps_min=0, latency_steps_max=3, noise_scale=1.5,
    ),
)


#: ``scratch``: TD3 alone, no demonstrations, no behaviour cloning, no controller in the loop:
#: ``default``'s levers (32 drones, 10 Hz decisions, rewards x0.01, Adam 1e-3, 0.25 updates per
#: decision, after solving lr x0.1 and half the updates) with 5k random warm-up decisions (not
#: 20k), batch 128 (half the cost per update: twice the updates per wall second), 8-step returns
#: (the gate's pass reward reaches the start of an approach in fewer updates) and evaluations
#: every 10 s (docs/training.md, "scratch").
PRESETS["scratch"] = dict(
    PRESETS["default"], demo_decisions=0, bc_weight=0.0, learning_starts=5_000, batch_size=128,
    n_step=8, eval_every_s=10.0,
)


#: ``course``: random 5-gate courses with the 12-input observation (docs/course.md, "Training"):
#: ``default``'s TD3 levers; PD demonstrations chained gate by gate (on the first 8 inputs) from
#: a demonstrator that keeps full forward speed (v_forward_min 2 m/s, softer lateral gains: it
#: clears a passed gate's frame before it turns, 63 % completion instead of the baseline's 4 %);
#: 40k demonstration decisions; 0.125 critic updates per decision (updates are the cost, fresh
#: transitions nearly free); more steps; evaluations every 60 s.
PRESETS["course"] = dict(
    PRESETS["default"], course="random:5", observation="gate+next", total_steps=6_000_000,
    eval_every_s=60.0, pd_gains=dict(v_forward_min=2.0, kp_y=1.0, kd_y=0.1),
    demo_decisions=40_000, updates_per_decision=0.125,
)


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
    if preset not in PRESETS:
        raise ValueError("unknown preset %r (known: %s)" % (preset, ", ".join(sorted(PRESETS))))
    cfg = apply_overrides(TrainConfig(), PRESETS[preset])
    if yaml_path:
        import yaml

        with open(yaml_path) as f:
            data = yaml.safe_load(f) or {}
        if not isinstance(data, dict):
            raise ValueError("%s: expected a mapping of config keys" % yaml_path)
        cfg = apply_overrides(cfg, data)
    return apply_overrides(cfg, overrides)
