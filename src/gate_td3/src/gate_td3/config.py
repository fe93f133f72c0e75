"""Training hyperparameters: one documented dataclass (:class:`TrainConfig`), the presets
``paper`` (the paper's recipe), ``default`` (tuned: many drones, 10 Hz decisions, PD
demonstrations) and ``robust`` (``default`` plus domain randomisation), and YAML / KEY=VALUE
overlays. Unknown keys and presets raise ``ValueError`` naming them. Presets: docs/training.md.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field, fields
from typing import Any, Dict, Optional

#: TD3 update implementations (:class:`gate_td3.td3.TD3`): the fast default and the reference.
UPDATE_IMPLS = ("fused", "plain")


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

    # --- TD3 (paper symbols) ---
    actor_lr: float = 1e-5  #: alpha, Adam learning rate of the actor
    critic_lr: float = 2e-5  #: beta, Adam learning rate of both critics
    polyak_tau: float = 1e-3  #: tau of Polyak averaging, theta' <- tau theta + (1-tau) theta'
    gamma: float = 0.99  #: discount per decision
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
    stop_at_success: float = 0.0  #: stop early once eval success >= this (0 = never)
    checkpoint_every_s: float = 120.0
    #: which evaluation's actor is exported (gate_td3.selection): "time" = success within 0.5
    #: points of the best, then the shortest mean time to gate; "return" = (success, mean return),
    #: the paper's ranking
    select_by: str = "time"
    #: episodes of the final report of the exported actor, on seeds disjoint from the selection's
    #: (0 = no report)
    report_episodes: int = 1000
    #: torch intra-op threads (1 keeps update times steady when other processes share the cores)
    torch_threads: int = 1
    #: TD3 update implementation: "fused" (both critics in one batched matmul, fused Adam, in-place
    #: Polyak; the same mathematics) or "plain" (the reference; docs/training.md, "Fast updates")
    update_impl: str = "fused"
    #: opt-in: forward and backward passes of the fused update in bfloat16 autocast (AMX);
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
                  "policy_delay", "eval_episodes", "torch_threads"):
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
        if self.update_impl not in UPDATE_IMPLS:
            raise ValueError("update_impl must be one of %s, got %r"
                             % (", ".join(UPDATE_IMPLS), self.update_impl))
        if self.update_bf16 and self.update_impl != "fused":
            raise ValueError("update_bf16 needs update_impl 'fused', got %r" % (self.update_impl,))
        if not isinstance(self.sim, dict):
            raise ValueError("sim must be a mapping of gate_sim config keys")

    def to_dict(self) -> Dict[str, Any]:
        return dataclasses.asdict(self)

    def replace(self, **overrides) -> "TrainConfig":
        return apply_overrides(self, overrides)


#: ``paper``: the paper's recipe (section "Training Results"). ``default``: many drones, decisions
#: at 10 Hz (action repeat 5, as the flight node), rewards x0.01 for learning, larger learning
#: rates, and PD demonstrations with Q-filtered behaviour cloning; the actor is unchanged.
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
        batch_size=256, stop_at_success=0.0,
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
