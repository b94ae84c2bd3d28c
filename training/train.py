"""Train a rider with Stable-Baselines3 on the native VecEnv.

    python -m training.train --algo ppo                     # the shipped defaults for ride
    python -m training.train --algo ppo --residual trim_lqr # residual RL on the trim LQR
    python -m training.train --algo ppo --actuator muscle   # riding with muscles: the ride-muscle entry
    python -m training.train --algo ppo --timesteps 500000  # any flag overrides a default
    python -m training.train --bare                         # SB3's own defaults: PPO("MlpPolicy", env)

The defaults come from ``training/hyperparams/<algo>.yml`` (the RL Zoo's format, one entry per
task, body and residual controller, ``training.zoo``); a flag given on the command line overrides its
setting (``--env-config`` key by key: the entry's ``env_kwargs`` stay where it does not set
them), and ``config.json`` records every setting used. ``--actuator muscle`` (or an
``--env-config`` whose ``actuator`` is ``"muscle"``) trains the body with muscles on the
``<task>-muscle`` entry (the task's own where it has none). ``--bare`` ignores them and builds
SB3's ``PPO("MlpPolicy", env)`` with nothing set (no normalisation either), on the same
environment: what a newcomer gets.

Writes under ``--out`` (default ``runs/<algo>-<task>[-muscle][-residual-<ctrl>]-s<seed>``):
``model.zip`` (final), ``best_model.zip`` (best evaluation), ``ckpt_<steps>.zip``, each with its
observation normalisation ``<name>.vecnormalize.pkl``; ``config.json`` (every setting, the
environment's effective configuration, versions, wall time); ``evaluations.jsonl`` (the
evaluation callback, on the *validation* stream of episodes, so ``best_model.zip`` is not chosen
on the *test* episodes that ``unirider.evaluation`` reports; the training riders are a third
stream, see ``unirider.evaluation.streams``); ``tb/`` when tensorboard is
installed; ``manifest.json`` last (the sha256 of every other file: ``load_agent`` refuses an agent
whose files do not match it, since its pickles run code when loaded).

The run is written into a temporary folder beside ``--out`` and renamed onto it only when it
completes, so an interrupted run leaves nothing half-written. An existing non-empty ``--out`` is
refused unless ``--overwrite`` is given; the old run is then replaced at that last moment.

``--residual trim_lqr`` (or its older name ``lqr``): the in-batch trim-scheduled LQR (spec §8.2)
produces the command and the agent's action is added to it, scaled by ``--action-scale``
(shipped default 0.3, so an action of ±1 is ±45 N·m; 0.1 where no shipped entry sets it;
unscaled, an exploration noise of 0.08·τmax already makes the LQR fall).
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import unirider
from unirider.env import scale_actions
from unirider.evaluation.agents import CONFIG, normalizer_path, versions
from unirider.evaluation.metrics import episode_metrics, summarize
from unirider.evaluation.outputs import staged_run, write_json
from unirider.evaluation.policies import (
    RESIDUAL_METAVAR,
    agent_policy,
    default_action_scale,
    residual_controller,
    residual_name,
)
from unirider.evaluation.rollouts import episode_batch, run_episodes
from unirider.evaluation.streams import TRAINING_SEED_LIMIT, VALIDATION_SEED

from training import mixture, zoo

#: The policy networks' activation functions by name (torch.nn classes).
ACTIVATIONS = ("tanh", "relu")
#: How the learning rate moves over a training.
LR_SCHEDULES = ("constant", "linear")


@dataclass
class TrainConfig:
    algo: str = "ppo"
    task: str = "ride"
    timesteps: int = 1_000_000
    num_envs: int = 16
    #: The training stream: SB3 seeds rider i of the VecEnv with ``seed + i`` (below
    #: ``TRAINING_SEED_LIMIT``, so never a validation or test episode).
    seed: int = 0
    residual: str = "none"
    #: Agent action a → environment action scale · a (env action 1 = τmax).
    action_scale: float | None = None
    num_threads: int = 2
    torch_threads: int = 1
    out: str | None = None
    #: Replace an existing non-empty ``out`` (only once the new run has completed).
    overwrite: bool = False
    eval_freq: int = 50_000
    eval_episodes: int = 32
    checkpoint_freq: int = 200_000
    #: Environment overrides (reward weights, limits, …), as for ``gymnasium.make``; for the
    #: task ``suite``, task → that task's overrides.
    env_config: dict = field(default_factory=dict)
    #: The task ``suite``: task → weight, the share of the riders on each (``training.mixture``).
    mixture: dict = field(default_factory=lambda: dict(mixture.EQUAL))
    #: SB3's own PPO("MlpPolicy", env), nothing set (every setting below ignored).
    bare: bool = False
    #: VecNormalize of observations and rewards.
    normalize: bool = True
    learning_rate: float = 3e-4
    #: ``constant``, or ``linear``: from ``learning_rate`` down to 0 at the end of ``timesteps``
    #: (the RL Zoo's ``lin_<rate>``).
    lr_schedule: str = "constant"
    gamma: float = 0.99
    net_arch: tuple[int, ...] = (64, 64)
    activation: str = "tanh"
    #: PPO.
    n_steps: int = 256
    batch_size: int = 512
    n_epochs: int = 5
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    log_std_init: float | None = None
    #: SAC.
    buffer_size: int = 300_000
    learning_starts: int = 5_000
    sac_batch_size: int = 256
    train_freq: int = 1
    gradient_steps: int = 2
    tau: float = 0.005
    sac_ent_coef: str = "auto"
    progress_bar: bool = True
    verbose: int = 0

    def problems(self) -> list[tuple[str, str]]:
        """(field, message) for each setting out of its range, e.g. ``("timesteps", "must be >= 1, got 0")``."""
        found: list[tuple[str, str]] = []

        def at_least(name: str, bound: float) -> None:
            value = getattr(self, name)
            if not value >= bound:
                found.append((name, f"must be >= {bound}, got {value}"))

        def positive(name: str) -> None:
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0):
                found.append((name, f"must be a positive finite number, got {value}"))

        for name in ("timesteps", "num_envs", "num_threads", "torch_threads", "n_steps", "batch_size", "n_epochs",
                     "buffer_size", "sac_batch_size", "train_freq"):  # fmt: skip
            at_least(name, 1)
        for name in ("seed", "eval_freq", "eval_episodes", "checkpoint_freq", "learning_starts"):
            at_least(name, 0)
        if self.seed >= TRAINING_SEED_LIMIT:
            found.append(("seed", f"must be < 2**32, got {self.seed}"))
        if self.eval_freq > 0 and self.eval_episodes < 1:
            found.append(
                (
                    "eval_episodes",
                    f"must be >= 1 when evaluating (eval_freq = {self.eval_freq}), got {self.eval_episodes}",
                )
            )
        if self.gradient_steps == 0 or self.gradient_steps < -1:
            found.append(
                ("gradient_steps", f"must be >= 1 (or -1: one per environment step), got {self.gradient_steps}")
            )
        positive("learning_rate")
        positive("action_scale")
        if not 0 < self.gamma <= 1:
            found.append(("gamma", f"must be in (0, 1], got {self.gamma}"))
        if self.log_std_init is not None and not math.isfinite(self.log_std_init):
            found.append(("log_std_init", f"must be finite, got {self.log_std_init}"))
        if self.lr_schedule not in LR_SCHEDULES:
            found.append(("lr_schedule", f"unknown schedule {self.lr_schedule!r} (use {', '.join(LR_SCHEDULES)})"))
        if self.activation not in ACTIVATIONS:
            found.append(("activation", f"unknown activation {self.activation!r} (use {', '.join(ACTIVATIONS)})"))
        if self.bare and self.algo != "ppo":
            found.append(("bare", "SB3's bare defaults are measured for PPO only (use --algo ppo)"))
        if self.algo not in ("ppo", "sac"):
            found.append(("algo", f"unknown algo {self.algo!r} (use ppo or sac)"))
        try:
            residual_controller(self.residual)
        except ValueError as e:
            found.append(("residual", str(e)))
        if self.task == mixture.SUITE:
            try:
                mixture.riders(self.mixture, self.num_envs)
                mixture.check_overrides(self.env_config, self.mixture)
            except ValueError as e:
                found.append(("mixture" if str(e).startswith("mixture") else "env_config", str(e)))
            if self.residual != "none":
                found.append(("residual", "the suite is trained from scratch (the orbit LQR cannot stand still)"))
        return found

    def resolved(self) -> TrainConfig:
        """A copy with the defaults that depend on other settings filled in; raises
        ``ValueError`` on a setting out of its range."""
        problems = self.problems()
        if problems:
            raise ValueError("; ".join(f"{name} {message}" for name, message in problems))
        c = TrainConfig(**asdict(self))
        if c.action_scale is None:
            c.action_scale = default_action_scale(c.residual)
        if c.log_std_init is None:
            c.log_std_init = -0.5 if c.residual == "none" else -1.0
        if c.out is None:
            c.out = f"runs/{c.algo}-{zoo.entry_name(c.task, c.residual, c.actuator)}-s{c.seed}"
        return c

    @property
    def actuator(self) -> str:
        """The body's actuator: the environment's ``actuator`` option (default ``direct``)."""
        return str(self.env_config.get("actuator", "direct"))

    @property
    def name(self) -> str:
        return Path(self.out or "agent").name


# --------------------------------------------------------------------------------------------
# Environment
# --------------------------------------------------------------------------------------------


def make_vec_env(cfg: TrainConfig):
    """The environment's native SB3 VecEnv (same-step autoreset), with the residual controller.

    Its riders are the training stream: SB3 seeds rider i with ``cfg.seed + i`` once (at the
    first reset), and autoresets continue each rider's own generator. The task ``suite``: one
    native batch per task side by side (``training.mixture``)."""
    from unirider.sb3 import make_vec_env as native

    if cfg.task == mixture.SUITE:
        return mixture.make_vec_env(cfg.mixture, cfg.num_envs, cfg.seed, cfg.num_threads, cfg.env_config)

    return native(
        cfg.num_envs,
        cfg.task,
        seed=cfg.seed,
        num_threads=cfg.num_threads,
        controller=residual_controller(cfg.residual),
        config=cfg.env_config,
        full_info=False,
    )


def wrap(venv, cfg: TrainConfig):
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    if cfg.action_scale != 1.0:
        venv = ScaledActions(venv, cfg.action_scale)
    venv = VecMonitor(venv)
    if cfg.bare or not cfg.normalize:
        return venv
    return VecNormalize(venv, norm_obs=True, norm_reward=True, clip_obs=10.0, gamma=cfg.gamma)


def _scaled_actions_class():
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class ScaledActions(VecEnvWrapper):
        """Multiplies the agent's actions by ``scale`` before the environment sees them."""

        def __init__(self, venv, scale: float):
            super().__init__(venv)
            self.scale = float(scale)

        def reset(self):
            return self.venv.reset()

        def step_async(self, actions: np.ndarray) -> None:
            self.venv.step_async(scale_actions(actions, self.scale))

        def step_wait(self):
            return self.venv.step_wait()

    return ScaledActions


def ScaledActions(venv, scale: float):  # noqa: N802 (a class built lazily: SB3 imports late)
    return _scaled_actions_class()(venv, scale)


# --------------------------------------------------------------------------------------------
# Callbacks
# --------------------------------------------------------------------------------------------


def cpu_seconds() -> float:
    """CPU time of this process (every thread: the batch's, torch's) and its waited-for
    children, user and system: on a shared machine, what a run cost, where wall time is
    what it waited."""
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def save_agent(model: Any, path: Path) -> None:
    model.save(path)
    venv = model.get_vec_normalize_env()
    if venv is not None:
        venv.save(normalizer_path(path.with_suffix(".zip")))


def make_callbacks(cfg: TrainConfig, out: Path):
    from stable_baselines3.common.callbacks import BaseCallback

    class SeedEval(BaseCallback):
        """Evaluates on the first ``eval_episodes`` episodes of the validation stream
        (``VALIDATION_SEED``, never the reported test episodes); keeps the best model by
        (survival rate, mean length, mean return), on the suite by (mean success over the
        tasks, mean length: ``training.mixture.validate``)."""

        def __init__(self) -> None:
            super().__init__()
            self.next_eval = cfg.eval_freq
            self.best: tuple[float, ...] | None = None
            self.model_info = unirider.Model()
            self.history: list[dict[str, Any]] = []
            self.t0 = time.perf_counter()
            self.cpu0 = cpu_seconds()

        def _on_training_start(self) -> None:
            self.t0 = time.perf_counter()
            self.cpu0 = cpu_seconds()

        def evaluate_now(self) -> dict[str, Any]:
            normalizer = self.model.get_vec_normalize_env()
            policy = agent_policy(self.model, normalizer, residual_controller(cfg.residual), cfg.name, cfg.action_scale)
            if cfg.task == mixture.SUITE:
                return self.record(
                    mixture.validate(policy, cfg.mixture, cfg.eval_episodes, cfg.num_threads, cfg.env_config),
                    ("mean_success", "mean_length_s"),
                )
            eps = run_episodes(policy, cfg.task, cfg.eval_episodes, VALIDATION_SEED, 0, cfg.num_threads, cfg.env_config)
            s = summarize([episode_metrics(self.model_info, e) for e in eps], with_ci=False)
            keys = ("survival_rate", "mean_length_s", "mean_return", "crossings_per_s", "action_rate")
            row: dict[str, Any] = {k: s[k] for k in keys}
            row.update({f"rms_{n}": s[f"rms_{n}"] for n in ("tau_b", "tau_tL", "tau_tR")})
            return self.record(row, ("survival_rate", "mean_length_s", "mean_return"))

        def record(self, measured: dict[str, Any], score_keys: tuple[str, ...]) -> dict[str, Any]:
            """Logs an evaluation's row, saves the model when its score (``score_keys``, compared
            in order) is the best yet, and appends the row to ``evaluations.jsonl``."""
            row = {
                "timesteps": self.num_timesteps,
                "wall_s": time.perf_counter() - self.t0,
                "cpu_s": cpu_seconds() - self.cpu0,
                **measured,
            }
            for k, v in row.items():
                if k != "timesteps":
                    self.logger.record(f"eval/{k}", v)
            score = tuple(row[k] for k in score_keys)
            if self.best is None or score > self.best:
                self.best = score
                save_agent(self.model, out / "best_model")
                row["best"] = True
            with open(out / "evaluations.jsonl", "a") as f:
                f.write(json.dumps(row) + "\n")
            self.history.append(row)
            return row

        def _on_step(self) -> bool:
            if cfg.eval_freq > 0 and self.num_timesteps >= self.next_eval:
                self.next_eval += cfg.eval_freq
                self.evaluate_now()
            return True

    class Checkpoint(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.next_save = cfg.checkpoint_freq

        def _on_step(self) -> bool:
            if cfg.checkpoint_freq > 0 and self.num_timesteps >= self.next_save:
                self.next_save += cfg.checkpoint_freq
                save_agent(self.model, out / f"ckpt_{self.num_timesteps}")
            return True

    return SeedEval(), Checkpoint()


# --------------------------------------------------------------------------------------------
# Training
# --------------------------------------------------------------------------------------------


def learning_rate(cfg: TrainConfig):
    """SB3's learning rate: the number, or a schedule of the remaining progress (1 → 0)."""
    if cfg.lr_schedule == "linear":
        from stable_baselines3.common.utils import LinearSchedule

        return LinearSchedule(cfg.learning_rate, 0.0, 1.0)
    return cfg.learning_rate


def build_model(cfg: TrainConfig, venv, tensorboard_log: str | None):
    import torch
    from stable_baselines3 import PPO, SAC

    activation = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[cfg.activation]
    if cfg.bare:
        return PPO("MlpPolicy", venv, tensorboard_log=tensorboard_log, seed=cfg.seed, device="cpu", verbose=cfg.verbose)
    if cfg.algo == "ppo":
        return PPO(
            "MlpPolicy",
            venv,
            learning_rate=learning_rate(cfg),
            n_steps=cfg.n_steps,
            batch_size=cfg.batch_size,
            n_epochs=cfg.n_epochs,
            gamma=cfg.gamma,
            gae_lambda=cfg.gae_lambda,
            clip_range=cfg.clip_range,
            ent_coef=cfg.ent_coef,
            policy_kwargs=dict(
                net_arch=dict(pi=list(cfg.net_arch), vf=list(cfg.net_arch)),
                activation_fn=activation,
                log_std_init=cfg.log_std_init,
            ),
            tensorboard_log=tensorboard_log,
            seed=cfg.seed,
            device="cpu",
            verbose=cfg.verbose,
        )
    if cfg.algo == "sac":
        return SAC(
            "MlpPolicy",
            venv,
            learning_rate=learning_rate(cfg),
            buffer_size=cfg.buffer_size,
            learning_starts=cfg.learning_starts,
            batch_size=cfg.sac_batch_size,
            gamma=cfg.gamma,
            train_freq=cfg.train_freq,
            gradient_steps=cfg.gradient_steps,
            tau=cfg.tau,
            ent_coef=cfg.sac_ent_coef,
            policy_kwargs=dict(net_arch=list(cfg.net_arch), activation_fn=activation, log_std_init=cfg.log_std_init),
            tensorboard_log=tensorboard_log,
            seed=cfg.seed,
            device="cpu",
            verbose=cfg.verbose,
        )
    raise ValueError(f"unknown algo {cfg.algo!r} (use ppo or sac)")


def train(cfg: TrainConfig) -> dict[str, Any]:
    """Trains and saves; returns the saved configuration (with wall time and last evaluation).

    The run is written into a temporary folder beside ``cfg.out``, closed by ``manifest.json``
    and renamed onto ``cfg.out`` when it completes; on any failure or interrupt the temporary
    folder is removed and an earlier run at ``cfg.out`` is left as it was.
    """
    cfg = cfg.resolved()
    with staged_run(Path(cfg.out), cfg.overwrite) as work:
        return train_into(cfg, work)


def train_into(cfg: TrainConfig, work: Path) -> dict[str, Any]:
    """Trains a resolved ``cfg``, writing the run's files into the folder ``work``."""
    import torch

    torch.set_num_threads(cfg.torch_threads)
    try:
        import tensorboard  # noqa: F401 (only whether it imports: SB3 logs to it then)

        tb = str(work / "tb")
    except ImportError:
        tb = None
    raw = make_vec_env(cfg)
    venv = wrap(raw, cfg)
    try:
        record: dict[str, Any] = {
            "name": cfg.name,
            **asdict(cfg),
            "validation_seed": VALIDATION_SEED,
            "versions": versions("stable_baselines3"),
        }
        record["env_effective_config"] = _effective_config(raw)
        write_json(work / CONFIG, record)
        model = build_model(cfg, venv, tb)
        evaluator, checkpoint = make_callbacks(cfg, work)
        t_start, cpu_start = time.perf_counter(), cpu_seconds()
        model.learn(cfg.timesteps, callback=[evaluator, checkpoint], progress_bar=cfg.progress_bar)
        wall, cpu = time.perf_counter() - t_start, cpu_seconds() - cpu_start
        save_agent(model, work / "model")
        final = evaluator.evaluate_now() if cfg.eval_episodes > 0 else {}
        record.update(wall_s=wall, cpu_s=cpu, timesteps_done=int(model.num_timesteps), final_eval=final)
        record["fps"] = model.num_timesteps / wall if wall > 0 else None
        write_json(work / CONFIG, record)
    finally:
        venv.close()
    return record


def _effective_config(venv) -> dict | None:
    """The task preset with the overrides applied, as the native batch reports it (the suite:
    each task's)."""
    if hasattr(venv, "parts"):
        return mixture.effective_config(venv)
    batch = getattr(venv, "batch", None)
    return batch.config if batch is not None else None


def layer_sizes(text: str) -> tuple[int, ...]:
    """``--net-arch 256,256``: the hidden layers' sizes, each a positive integer."""
    try:
        sizes = tuple(int(n) for n in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected sizes like 64,64, got {text!r}") from None
    if not sizes or min(sizes) < 1:
        raise argparse.ArgumentTypeError(f"every layer needs at least one unit, got {text!r}")
    return sizes


#: Command-line flags of TrainConfig fields: (flag, field, type, help). A flag left out takes
#: the shipped default (``training/hyperparams``), else the field's own.
FLAGS: tuple[tuple[str, str, Any, str], ...] = (
    ("--timesteps", "timesteps", int, "environment steps to train (>= 1)"),
    ("--num-envs", "num_envs", int, "riders stepped together"),
    ("--action-scale", "action_scale", float, "env action = scale · agent action"),
    ("--num-threads", "num_threads", int, "threads stepping the batch"),
    ("--torch-threads", "torch_threads", int, "torch.set_num_threads (1 is fastest on 2 cores)"),
    ("--eval-freq", "eval_freq", int, "timesteps between evaluations (0: none)"),
    ("--eval-episodes", "eval_episodes", int, "validation episodes per evaluation"),
    ("--checkpoint-freq", "checkpoint_freq", int, "timesteps between checkpoints (0: none)"),
    ("--env-config", "env_config", json.loads, "environment overrides, a JSON object (suite: task → overrides)"),
    ("--mixture", "mixture", json.loads, "suite: task → weight of its share of the riders, a JSON object"),
    ("--learning-rate", "learning_rate", float, "optimiser step size"),
    ("--lr-schedule", "lr_schedule", str, "learning rate over the training: constant or linear (to 0)"),
    ("--gamma", "gamma", float, "discount"),
    ("--n-steps", "n_steps", int, "PPO rollout length per env"),
    ("--batch-size", "batch_size", int, "PPO minibatch"),
    ("--n-epochs", "n_epochs", int, "PPO epochs per rollout"),
    ("--ent-coef", "ent_coef", float, "PPO entropy bonus"),
    ("--log-std-init", "log_std_init", float, "initial log σ of the policy's Gaussian"),
    ("--net-arch", "net_arch", layer_sizes, "hidden layers of the policy and value networks, e.g. 256,256"),
    ("--gradient-steps", "gradient_steps", int, "SAC gradient steps per env step"),
    ("--learning-starts", "learning_starts", int, "SAC steps before learning"),
    ("--buffer-size", "buffer_size", int, "SAC replay buffer"),
)


def parse_args(
    argv: Sequence[str] | None = None, prog: str = "python -m training.train", description: str | None = None
) -> TrainConfig:
    d = TrainConfig()
    ap = argparse.ArgumentParser(prog=prog, description=description or __doc__.split("\n\n")[0])
    ap.add_argument("--algo", default=d.algo, choices=["ppo", "sac"])
    ap.add_argument(
        "--task",
        default=d.task,
        choices=[*unirider.TASKS, mixture.SUITE],
        help="a task, or suite: one policy on every task of the suite (training.mixture)",
    )
    ap.add_argument("--seed", type=int, default=d.seed)
    ap.add_argument(
        "--residual",
        default=d.residual,
        type=residual_name,
        metavar=RESIDUAL_METAVAR,
        help="controller under the agent",
    )
    ap.add_argument(
        "--actuator",
        default=None,
        choices=zoo.ACTUATORS,
        help="the body: direct torques or muscles (the <task>-muscle entry); default the --env-config's, else direct",
    )
    ap.add_argument(
        "--out", default=None, help="run folder (default runs/<algo>-<task>[-muscle][-residual-<ctrl>]-s<seed>)"
    )
    ap.add_argument(
        "--overwrite", action="store_true", help="replace an existing run at --out once the new one completes"
    )
    ap.add_argument("--bare", action="store_true", help='SB3\'s own PPO("MlpPolicy", env): no shipped settings')
    ap.add_argument("--no-normalize", action="store_true", help="no VecNormalize of observations and rewards")
    for flag, name, kind, text in FLAGS:
        ap.add_argument(flag, type=kind, default=None, help=f"{text} (default: shipped, else {getattr(d, name)!r})")
    ap.add_argument("--no-progress", action="store_true")
    ap.add_argument("--verbose", type=int, default=0)
    a = ap.parse_args(argv)
    given = {name: getattr(a, name) for _, name, _, _ in FLAGS if getattr(a, name) is not None}
    if not isinstance(given.get("env_config", {}), dict):
        ap.error(f"argument --env-config: expected a JSON object, got {given['env_config']!r}")
    actuator = body_actuator(ap, a.actuator, given.get("env_config", {}))
    try:
        shipped = {} if a.bare else zoo.load(a.algo, a.task, a.residual, actuator=actuator)
    except ValueError as e:
        ap.error(f"shipped hyperparameters: {e}")
    # --env-config overrides the entry's env_kwargs key by key; the actuator is the body's.
    env_config = {**shipped.get("env_config", {}), **given.get("env_config", {})}
    if actuator != "direct":
        env_config["actuator"] = actuator
    given["env_config"] = env_config
    if a.no_normalize:
        given["normalize"] = False
    cfg = TrainConfig(
        **{**shipped, **given},
        algo=a.algo,
        task=a.task,
        seed=a.seed,
        residual=a.residual,
        out=a.out,
        overwrite=a.overwrite,
        bare=a.bare,
        progress_bar=not a.no_progress,
        verbose=a.verbose,
    )
    for name, message in cfg.problems():
        ap.error(f"argument --{name.replace('_', '-')}: {message}")
    if cfg.task == mixture.SUITE:
        checks = [(t, mixture.task_config(t, cfg.env_config)) for t in mixture.riders(cfg.mixture, cfg.num_envs)]
    else:
        checks = [(cfg.task, cfg.env_config)]
    for task, config in checks:  # an unknown option, or a controller refusing the control period, before any training
        try:
            episode_batch(1, task, residual_controller(cfg.residual), cfg.seed, config=config)
        except ValueError as e:
            ap.error(f"argument --env-config: {task + ': ' if cfg.task == mixture.SUITE else ''}{e}")
    return cfg


def body_actuator(ap: argparse.ArgumentParser, flag: str | None, env_config: dict[str, Any]) -> str:
    """The actuator of the body to train: ``--actuator``, else the ``--env-config``'s, else
    ``direct``; the two disagreeing is an error."""
    configured = env_config.get("actuator")
    if flag is not None and configured is not None and configured != flag:
        ap.error(f"argument --actuator: {flag} but --env-config sets actuator {configured!r}")
    actuator = flag or configured or "direct"
    if actuator not in zoo.ACTUATORS:
        ap.error(f"argument --env-config: unknown actuator {actuator!r} (use {', '.join(zoo.ACTUATORS)})")
    return actuator


def main(argv: Sequence[str] | None = None) -> int:
    try:
        record = train(parse_args(argv))
    except FileExistsError as e:  # --out holds a run (checked before training starts)
        print(f"python -m training.train: error: {e}", file=sys.stderr)
        return 2
    final = record.get("final_eval") or {}
    if record["task"] == mixture.SUITE:
        print(
            f"saved {record['out']}/model.zip: {record['timesteps_done']} timesteps in {record['wall_s']:.0f} s; "
            f"validation success {final.get('mean_success', float('nan')):.2f} (mean over the tasks; "
            + ", ".join(f"{t} {final[f'success_{t}']:.2f}" for t in mixture.SUITE_TASKS if f"success_{t}" in final)
            + ")"
        )
        return 0
    print(
        f"saved {record['out']}/model.zip: {record['timesteps_done']} timesteps in {record['wall_s']:.0f} s; "
        f"eval survival {final.get('survival_rate', float('nan')):.2f}, "
        f"mean length {final.get('mean_length_s', float('nan')):.2f} s"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
