"""Where a PPO training's seconds go: env stepping, policy inference, rollout buffer, GAE, SGD,
evaluation, as wall and CPU seconds of each phase of SB3's loop.

    python -m training.breakdown --timesteps 200000            # the shipped ride recipe
    python -m training.breakdown --timesteps 200000 --num-envs 128 --n-steps 64 --batch-size 4096

Takes every flag of ``python -m training.train`` (the same shipped defaults; ``--json`` prints
the result as JSON), trains into a temporary folder that is removed afterwards, and prints one
row per phase. The phases are timed by wrapping the methods SB3's ``PPO.learn`` calls (each
phase's time excludes the phases nested in it), so the rows add up to the whole ``learn``; the
timers cost about two microseconds a call. CPU seconds are the process's (every thread: the
batch's and torch's), so on a shared machine they say what a phase costs where wall seconds
also hold the time it waited for a core.
"""

from __future__ import annotations

import functools
import json
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from training.train import TrainConfig, build_model, cpu_seconds, make_callbacks, make_vec_env, parse_args, wrap

#: (key, what) of each phase, in the order of the table.
PHASES = (
    ("env", "env stepping: the native batch and its SB3 VecEnv (obs, rewards, infos)"),
    ("wrappers", "VecMonitor and VecNormalize (and action scaling)"),
    ("policy", "policy inference in the rollout (forward pass, sampling)"),
    ("buffer", "rollout buffer add"),
    ("rollout_glue", "the rest of collect_rollouts (tensors, clipping, bootstrapping)"),
    ("gae", "GAE: compute_returns_and_advantage"),
    ("sgd", "SGD: PPO.train (epochs of minibatches)"),
    ("evaluation", "evaluation callback (validation episodes, best_model.zip)"),
    ("checkpoints", "checkpoint callback"),
    ("other", "the rest of learn (logging, progress)"),
)


class Timers:
    """Accumulated wall and CPU seconds per key."""

    def __init__(self) -> None:
        self.wall: dict[str, float] = {}
        self.cpu: dict[str, float] = {}

    def wrap(self, key: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        @functools.wraps(fn)
        def timed(*args: Any, **kwargs: Any) -> Any:
            t, c = time.perf_counter(), cpu_seconds()
            try:
                return fn(*args, **kwargs)
            finally:
                self.wall[key] = self.wall.get(key, 0.0) + time.perf_counter() - t
                self.cpu[key] = self.cpu.get(key, 0.0) + cpu_seconds() - c

        return timed

    def get(self, key: str) -> tuple[float, float]:
        return self.wall.get(key, 0.0), self.cpu.get(key, 0.0)


def profile(cfg: TrainConfig) -> dict[str, Any]:
    """Trains ``cfg`` (into a temporary folder) with SB3's phases timed; returns the breakdown."""
    import torch

    cfg = cfg.resolved()
    torch.set_num_threads(cfg.torch_threads)
    timers = Timers()
    raw = make_vec_env(cfg)
    venv = wrap(raw, cfg)
    originals: list[tuple[type, str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="breakdown-") as folder:
        try:
            model = build_model(cfg, venv, None)
            evaluator, checkpoint = make_callbacks(cfg, Path(folder))
            buffer = model.rollout_buffer
            patches = [
                (type(raw), "step_wait", "env"),
                (type(model.env), "step", "env_all"),
                (type(model.policy), "forward", "policy"),
                (type(buffer), "add", "buffer"),
                (type(buffer), "compute_returns_and_advantage", "gae"),
                (type(model), "collect_rollouts", "collect"),
                (type(model), "train", "sgd"),
                (type(evaluator), "_on_step", "evaluation"),
                (type(checkpoint), "_on_step", "checkpoints"),
            ]
            # On the classes, not the instances: SB3 pickles the model and the normaliser
            # (best_model.zip), and instance attributes would travel with them.
            for cls, name, key in patches:
                originals.append((cls, name, cls.__dict__.get(name)))
                setattr(cls, name, timers.wrap(key, getattr(cls, name)))
            t, c = time.perf_counter(), cpu_seconds()
            model.learn(cfg.timesteps, callback=[evaluator, checkpoint], progress_bar=False)
            total = (time.perf_counter() - t, cpu_seconds() - c)
        finally:
            for cls, name, original in reversed(originals):
                if original is None:
                    delattr(cls, name)
                else:
                    setattr(cls, name, original)
            venv.close()
    return table(timers, total, int(model.num_timesteps), cfg)


def table(timers: Timers, total: tuple[float, float], steps: int, cfg: TrainConfig) -> dict[str, Any]:
    get = timers.get
    exclusive = {
        "env": get("env"),
        "wrappers": _minus(get("env_all"), get("env")),
        "policy": get("policy"),
        "buffer": get("buffer"),
        "gae": get("gae"),
        "sgd": get("sgd"),
        "evaluation": get("evaluation"),
        "checkpoints": get("checkpoints"),
    }
    nested = ("env_all", "policy", "buffer", "gae", "evaluation", "checkpoints")
    exclusive["rollout_glue"] = _minus(get("collect"), *(get(k) for k in nested))
    exclusive["other"] = _minus(total, get("collect"), get("sgd"))
    rows = [
        {
            "phase": key,
            "what": what,
            "wall_s": exclusive[key][0],
            "cpu_s": exclusive[key][1],
            "wall_share": exclusive[key][0] / total[0] if total[0] > 0 else 0.0,
        }  # fmt: skip
        for key, what in PHASES
    ]
    settings = (
        "num_envs",
        "n_steps",
        "batch_size",
        "n_epochs",
        "num_threads",
        "torch_threads",
        "eval_freq",
        "eval_episodes",
    )
    return {
        "timesteps": steps,
        "wall_s": total[0],
        "cpu_s": total[1],
        "steps_per_s": steps / total[0] if total[0] > 0 else None,
        "settings": {k: getattr(cfg, k) for k in settings},
        "phases": rows,
    }


def _minus(first: tuple[float, float], *rest: tuple[float, float]) -> tuple[float, float]:
    return first[0] - sum(r[0] for r in rest), first[1] - sum(r[1] for r in rest)


def markdown(result: dict[str, Any]) -> str:
    lines = ["| phase | wall s | share | CPU s |", "|---|---|---|---|"]
    for r in result["phases"]:
        lines.append(f"| {r['what']} | {r['wall_s']:.1f} | {100 * r['wall_share']:.0f} % | {r['cpu_s']:.1f} |")
    lines.append(
        f"| **total** ({result['timesteps']} steps, {result['steps_per_s']:.0f} steps/s) "
        f"| **{result['wall_s']:.1f}** | 100 % | **{result['cpu_s']:.1f}** |"
    )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    as_json = "--json" in args
    if as_json:
        args.remove("--json")
    cfg = parse_args(args, prog="python -m training.breakdown [--json]", description=__doc__.split("\n\n")[0])
    result = profile(cfg)
    print(json.dumps(result, indent=1) if as_json else markdown(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
