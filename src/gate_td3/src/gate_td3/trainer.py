"""The TD3 training loop (Algorithm 2), independent of the backend (docs/training.md).

A backend is any object with the :class:`gate_sim.envs.course_vec_env.VecGateFlight` interface:
``num_envs``, ``reset(seed) -> (obs, info)`` and ``step(actions, repeat) -> (obs, reward,
terminated, truncated, info)`` with same-step autoreset and ``info["final_observation"]`` /
``info["done_index"]`` for finished drones (:mod:`gate_td3.backends`).

The observations have ``cfg.obs_dim`` (8, 12 or 16) values; the demonstrator
(:func:`make_demonstrator`) is the PD on their first 8 (gate by gate on a course) or the racer on
all 16, optionally cloned into the actor once its demonstrations are in (:meth:`Trainer.pretrain`)
and kept as a fading anchor (:meth:`Trainer.bc_anchor`); evaluations run on the config's task
(:meth:`TrainConfig.task`: the single gate or ``cfg.course``), whose rules name the outcomes; on
a course, for model selection ``eval_success_pct`` is the completion % and
``eval_time_to_gate_mean_s`` the mean lap time
(docs/course.md, "Training").
"""
from __future__ import annotations

import math
import time
import warnings
from typing import Callable, Dict, List, Optional

import numpy as np
import torch

import gate_td3
from gate_sim.core import spec

from .action_noise import OUNoise
from .backends import sim_config
from .buffers import NStepWindow, ReplayBuffer
from .config import TrainConfig
from .curriculum import StartCurriculum
from .rollouts import evaluate
from .selection import SELECTION_SEED_OFFSET
from .td3 import TD3


def evaluate_config(cfg, policy, episodes, seed):
    """:func:`gate_td3.rollouts.evaluate` of ``policy`` (batched, observations of
    ``cfg.observation``) on ``cfg``'s task (:meth:`TrainConfig.task`; a 12-input policy on the
    single gate sees the virtual next gate)."""
    return evaluate(policy, episodes, seed, cfg.stochastic, cfg.action_repeat, cfg.sim,
                    cfg.task(), cfg.observation)


def make_demonstrator(cfg):
    """The demonstrator of ``cfg`` as a batched callable on the run's observations: the PD on the
    paper's 8 inputs (chained gate by gate on a course) or the racer on all 16."""
    if cfg.demonstrator == "racer":
        from gate_policy.racer import Racer, RacerGains

        return Racer(RacerGains.from_dict(cfg.racer_gains))
    from gate_policy.pd import PDController, PDGains

    pd = PDController(PDGains.from_dict(cfg.pd_gains))
    return lambda obs: pd(obs[:, :spec.STATE_DIM])


class TrainingDiverged(RuntimeError):
    """Raised when a loss or an observation becomes non-finite."""


class Trainer:
    """Runs Algorithm 2 on ``env`` with the settings of ``cfg``.

    :param callbacks: called as ``cb(trainer, row)`` after each evaluation, with the metrics row.
    """

    def __init__(self, cfg: TrainConfig, env, callbacks: Optional[List[Callable]] = None):
        self.cfg = cfg
        self.env = env
        torch.manual_seed(cfg.seed)
        torch.set_num_threads(cfg.torch_threads)
        if cfg.torch_threads > 1 and not gate_td3.OMP_WAIT_POLICY_SET:
            warnings.warn("torch was loaded before gate_td3, so OpenMP's wait policy is the "
                          "spinning default; with %d torch threads a second busy process can "
                          "make updates several times slower (set OMP_WAIT_POLICY=PASSIVE or "
                          "torch_threads=1)" % cfg.torch_threads, RuntimeWarning, stacklevel=2)
        self.rng = np.random.default_rng(cfg.seed)
        self.agent = TD3.from_config(cfg)
        self.obs_dim = cfg.obs_dim
        env_dim = getattr(env, "obs_dim", self.obs_dim)
        if env_dim != self.obs_dim:
            raise ValueError("the backend gives %d observation values, the config's observation "
                             "%r needs %d" % (env_dim, cfg.observation, self.obs_dim))
        #: the task of evaluations (gate_td3.rollouts.Task); its rules name the outcomes
        self.task = cfg.task()
        self.outcome_names = self.task.rules.outcome_names
        self.buffer = ReplayBuffer(cfg.buffer_size, obs_dim=self.obs_dim,
                                   rng=np.random.default_rng(cfg.seed + 1))
        self.demonstrator = make_demonstrator(cfg)
        self.ou = OUNoise(env.num_envs, sigma=cfg.ou_sigma, theta=cfg.ou_theta,
                          rng=np.random.default_rng(cfg.seed + 2))
        #: the start-region curriculum (gate_td3.curriculum; None: off), on the backend's starts
        self.curriculum = StartCurriculum.of(cfg, sim_config(cfg).start)
        if self.curriculum is not None and not hasattr(env, "set_start_region"):
            raise ValueError("start_curriculum_decisions: this backend (%s) cannot move its start "
                             "region; train with --backend local or without the curriculum"
                             % type(env).__name__)
        self.callbacks = list(callbacks or [])
        self.steps = 0  #: simulator periods over all drones
        self.decisions = 0  #: stored transitions
        self.episodes = 0
        self.elapsed_s = 0.0  #: wall time spent in train() calls, across resumes
        self.best_success = -1.0
        self.first_solved_s = None
        #: when the post-solve schedule started (the first full evaluation >=
        #: ``solved_schedule_success``, or ``target_success``); None: not yet
        self.schedule_from_s = None
        self.history: List[Dict] = []
        self._owed = 0.0
        self._recent = {"outcome": [], "ret": [], "gates": []}
        self._last_losses: Dict[str, float] = {}

    # ------------------------------------------------------------------------------------
    def evaluate(self, episodes=None, seed=None):
        """:func:`evaluate_config` of the current actor (the configured model)."""
        cfg = self.cfg
        return evaluate_config(cfg, self.agent.act, episodes or cfg.eval_episodes,
                               cfg.seed + SELECTION_SEED_OFFSET if seed is None else seed)

    def explore(self, obs):
        """Exploration action and, while demonstrating, the demonstrator's clean action."""
        n = self.env.num_envs
        if self.decisions < self.cfg.demo_decisions:
            expert = self.demonstrator(obs)
            return np.clip(expert + self.ou.sample(), -1.0, 1.0), expert
        if self.decisions < self.cfg.learning_starts:
            return self.rng.uniform(-1.0, 1.0, (n, 4)), None
        return np.clip(self.agent.act(obs) + self.ou.sample(), -1.0, 1.0), None

    def bc_anchor(self):
        """The weight of the unfiltered behaviour cloning term now: ``bc_anchor_weight`` during
        and at the end of the demonstrations, then falling linearly to 0 over
        ``bc_anchor_decisions`` decisions."""
        cfg = self.cfg
        if cfg.bc_anchor_weight <= 0:
            return 0.0
        past = self.decisions - cfg.demo_decisions
        if past <= 0:
            return cfg.bc_anchor_weight
        if past >= cfg.bc_anchor_decisions:
            return 0.0
        return cfg.bc_anchor_weight * (1.0 - past / cfg.bc_anchor_decisions)

    def pretrain(self):
        """``bc_pretrain_updates`` supervised actor steps on the demonstrations in the buffer
        (:meth:`gate_td3.td3.TD3.clone_step`), then as many critic-only updates, so that the
        critics rate the cloned actor before its gradient steps them; the loss of the last clone
        step goes to the log."""
        loss = None
        cfg = self.cfg
        for _ in range(cfg.bc_pretrain_updates):
            loss = self.agent.clone_step(self.buffer.sample(cfg.batch_size))
            if not math.isfinite(loss):
                raise TrainingDiverged("non-finite behaviour cloning loss")
        for _ in range(cfg.bc_pretrain_updates):
            losses = self.agent.update(self.buffer.sample(cfg.batch_size), actor=False)
            if not all(math.isfinite(v) for v in losses.values()):
                raise TrainingDiverged("non-finite loss: %s" % losses)
        if loss is not None:
            self._last_losses["bc_pretrain_loss"] = loss

    def train(self, total_steps=None, stop: Optional[Callable[[], bool]] = None):
        """Train until ``total_steps`` simulator periods (over all drones) or ``stop()``."""
        cfg = self.cfg
        total = int(total_steps or cfg.total_steps)
        env = self.env
        if self.curriculum is not None:  # before the first reset: its starts are the region's
            self._apply_curriculum()
        if not hasattr(self, "_obs"):
            self._obs, _ = env.reset(seed=cfg.seed)
            if self._obs.shape[1] != self.obs_dim:
                raise ValueError("the backend gives %d observation values, the config's "
                                 "observation %r needs %d"
                                 % (self._obs.shape[1], cfg.observation, self.obs_dim))
        obs = self._obs
        if not hasattr(self, "_nstep"):  # fresh envs (a new run or a resume): nothing pending
            self._nstep = NStepWindow(env.num_envs, cfg.n_step, cfg.gamma)
        self._apply_schedule()  # a resumed, solved run keeps its post-solve schedule
        t_start = time.monotonic() - self.elapsed_s
        next_eval = self.elapsed_s + cfg.eval_every_s
        by_steps = cfg.eval_every_steps > 0
        # by steps: the next multiple of eval_every_steps (a resumed run keeps the same grid)
        next_eval_step = (self.steps // cfg.eval_every_steps + 1) * cfg.eval_every_steps \
            if by_steps else 0
        steps_at_log, t_at_log = self.steps, time.monotonic()
        while self.steps < total and not (stop and stop()):
            act, expert = self.explore(obs)
            next_obs, rew, term, trunc, info = env.step(act, cfg.action_repeat)
            if not np.all(np.isfinite(next_obs)):
                raise TrainingDiverged("non-finite observation from the environment")
            real_next = next_obs
            if "done_index" in info:
                idx = info["done_index"]
                real_next = next_obs.copy()
                real_next[idx] = info["final_observation"][idx]
                self.ou.reset(idx)
                self.episodes += len(idx)
                self._recent["outcome"].extend(info["outcome"][idx].tolist())
                self._recent["ret"].extend(info["episode_return"][idx].tolist())
                if "gates_passed" in info:  # envs that count gates (not the ros single gate)
                    self._recent["gates"].extend(info["gates_passed"][idx].tolist())
            done = np.logical_or(term, trunc)
            for o, a, r, o2, d, m, e in self._nstep.push(obs, act, rew * cfg.reward_scale,
                                                          real_next, term, done, expert):
                self.buffer.add_batch(o, a, r, o2, d.astype(np.float32), e, m)
            obs = next_obs
            self.steps += env.num_envs * cfg.action_repeat
            self.decisions += env.num_envs
            if self.curriculum is not None:
                self._apply_curriculum()
            if expert is not None and self.decisions >= cfg.demo_decisions:
                self.pretrain()  # the last demonstrations are in
            if self.decisions >= cfg.learning_starts and self.buffer.size >= cfg.batch_size:
                self.agent.bc_anchor = self.bc_anchor()
                self._owed += env.num_envs * self.updates_per_decision()
                while self._owed >= 1.0:
                    self._owed -= 1.0
                    losses = self.agent.update(self.buffer.sample(cfg.batch_size))
                    if not all(math.isfinite(v) for v in losses.values()):
                        raise TrainingDiverged("non-finite loss: %s" % losses)
                    self._last_losses.update(losses)
            self.elapsed_s = time.monotonic() - t_start
            learning = self.agent.updates > 0  # no point evaluating the untrained actor
            due = self.steps >= next_eval_step if by_steps else self.elapsed_s >= next_eval
            if (learning and due) or self.steps >= total:
                now = time.monotonic()
                sps = (self.steps - steps_at_log) / max(now - t_at_log, 1e-9)
                self._obs = obs
                row = self._log_eval(sps)
                steps_at_log, t_at_log = self.steps, time.monotonic()
                # evaluation time counts as wall time (time to policy is wall time)
                self.elapsed_s = time.monotonic() - t_start
                next_eval = self.elapsed_s + cfg.eval_every_s
                if by_steps:
                    while next_eval_step <= self.steps:
                        next_eval_step += cfg.eval_every_steps
                if (cfg.stop_at_success and row["eval_episodes"] >= cfg.eval_episodes
                        and row["eval_success_pct"] >= 100.0 * cfg.stop_at_success):
                    break
        self._obs = obs
        self.elapsed_s = time.monotonic() - t_start
        return self.history

    def _log_eval(self, sps):
        cfg = self.cfg
        ev = None
        # once solved, every evaluation is a full one (no screen): dips must be seen
        if self.first_solved_s is None and 0 < cfg.eval_screen_episodes < cfg.eval_episodes:
            ev = self.evaluate(episodes=cfg.eval_screen_episodes)
            if ev["success_pct"] >= 100.0 * cfg.target_success - 5.0:
                ev = None  # promising: run the full evaluation
        if ev is None:
            ev = self.evaluate()
        rec = self._recent
        outs = np.asarray(rec["outcome"], dtype=int)
        row = {
            "wall_s": round(self.elapsed_s, 2), "steps": self.steps, "decisions": self.decisions,
            "episodes": self.episodes, "updates": self.agent.updates, "steps_per_s": sps,
            "train_return_mean": float(np.mean(rec["ret"])) if len(rec["ret"]) else float("nan"),
        }
        for code, name in enumerate(self.outcome_names[1:], start=1):
            row["train_%s_pct" % name] = \
                100.0 * float(np.mean(outs == code)) if outs.size else float("nan")
        for k in ("critic_loss", "actor_loss", "q1", "q2", "bc_share"):
            row[k] = self._last_losses.get(k, float("nan"))
        row.update({"eval_" + k: v for k, v in ev.items() if k != "episodes"})
        row["eval_success_pct"] = ev["success_pct"]
        row["eval_episodes"] = ev["episodes"]
        if "gates_passed_mean" in self.task.row:  # the task reports gates
            g = rec.get("gates", [])
            row["train_gates_passed_mean"] = float(np.mean(g)) if len(g) else float("nan")
        self._recent = {"outcome": [], "ret": [], "gates": []}
        self.history.append(row)
        full = ev["episodes"] >= cfg.eval_episodes
        if full and ev["success_pct"] >= 100.0 * cfg.target_success and self.first_solved_s is None:
            self.first_solved_s = self.elapsed_s
        if full and self.schedule_from_s is None and \
                ev["success_pct"] >= 100.0 * (cfg.solved_schedule_success or cfg.target_success):
            self.schedule_from_s = self.elapsed_s
            self._apply_schedule()
        for cb in self.callbacks:
            cb(self, row)
        if ev["success_pct"] > self.best_success:
            self.best_success = ev["success_pct"]
        return row

    # ------------------------------------------------------------------------------------
    def updates_per_decision(self) -> float:
        """Critic updates per stored transition: ``updates_per_decision``, times
        ``solved_update_scale`` once the post-solve schedule has started (``schedule_from_s``)."""
        scale = self.cfg.solved_update_scale if self.schedule_from_s is not None else 1.0
        return self.cfg.updates_per_decision * scale

    def _apply_curriculum(self):
        """The start region for the decisions so far: the whole one once solved, when
        ``start_curriculum_until_solved``."""
        done = self.cfg.start_curriculum_until_solved and self.first_solved_s is not None
        self.curriculum.apply(self.env, self.decisions, done=done)

    def _apply_schedule(self):
        """Adam learning rates: the configured ones, times ``solved_lr_scale`` once the post-solve
        schedule has started."""
        cfg = self.cfg
        scale = cfg.solved_lr_scale if self.schedule_from_s is not None else 1.0
        self.agent.set_lrs(cfg.actor_lr * scale, cfg.critic_lr * scale)

    def state_dict(self, with_buffer=True):
        d = {
            "agent": self.agent.state_dict(), "steps": self.steps, "decisions": self.decisions,
            "episodes": self.episodes, "elapsed_s": self.elapsed_s,
            "best_success": self.best_success,
            "first_solved_s": self.first_solved_s, "schedule_from_s": self.schedule_from_s,
            "history": self.history,
            "rng": self.rng.bit_generator.state, "config": self.cfg.to_dict(),
        }
        if with_buffer:
            d["buffer"] = self.buffer.state_dict()
        return d

    def load_state_dict(self, d):
        self.agent.load_state_dict(d["agent"])
        for k in ("steps", "decisions", "episodes", "elapsed_s", "best_success", "first_solved_s",
                  "history"):
            setattr(self, k, d[k])
        # checkpoints before solved_schedule_success: the schedule started when solved
        self.schedule_from_s = d.get("schedule_from_s", self.first_solved_s)
        self.rng.bit_generator.state = d["rng"]
        if "buffer" in d:
            self.buffer.load_state_dict(d["buffer"])
