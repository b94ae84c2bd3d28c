"""PPO with Ray RLlib on one machine or a Ray cluster: the ``unirider-rllib`` command.

    unirider-rllib --num-env-runners 2 --envs-per-runner 8 --iterations 20
    ray start --head --num-cpus 2                     # one machine of a cluster …
    ray start --address HEAD_IP:6379 --num-cpus 2     # … and each of the others
    unirider-rllib --address auto --num-env-runners 4 --iterations 20

(``python -m unirider.evaluation.train_rllib`` is the same command.) Each env runner builds the
environment through ``unirider.rllib.register``: the native VectorEnv of ``--envs-per-runner``
riders. The agent's actions are scaled as every trainer scales them
(``unirider.env.scale_actions``; ``--action-scale``, default 1, or 0.1 on a ``--residual``
controller), and the runs train without the per-step info dicts unless ``--infos``.

The command trains PPO (RLlib's new API stack) and writes its run folder ``--out`` as every
training run is written (``outputs.staged_run``): into a temporary folder beside it, moved into
place only when the run completes (an interrupted or failed run leaves nothing, and an earlier
run stays as it was); an existing non-empty ``--out`` is refused unless ``--overwrite``. In it
(the schema: ``unirider.evaluation.agents``): ``checkpoint/`` (the final
``Algorithm.save_to_path``), ``checkpoints/iteration_NNNN/`` every ``--checkpoint-every``
iterations, ``results.json`` (per iteration: env steps sampled, episode return and length,
sampling, environment-step and iteration times), ``config.json`` (every setting, the
environment's effective configuration, versions) and ``manifest.json`` last (the sha256 of every
file: checkpoints hold pickles, so the evaluation refuses files that do not match it unless
trusted).

``python -m unirider.evaluation --policy runs/rllib-ppo-ride-s0`` evaluates the trained policy
(deterministic: the mean of RLlib's action distribution) on the same episodes and with the same
metrics as the LQR baselines and SB3 agents.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import unirider
from unirider.evaluation.agents import CONFIG, RLLIB, RLLIB_CHECKPOINT, versions
from unirider.evaluation.outputs import staged_run, write_json
from unirider.evaluation.policies import RESIDUAL_METAVAR, default_action_scale, residual_controller, residual_name
from unirider.evaluation.streams import TRAINING_SEED_LIMIT, int_at_least
from unirider.rllib import DEFAULT_NAME, make_env, register, require_ray

__all__ = ["RLlibConfig", "main", "ppo_config", "train"]


# --------------------------------------------------------------------------------------------
# Settings
# --------------------------------------------------------------------------------------------


@dataclass
class RLlibConfig:
    """The settings of an RLlib PPO run (the command line's flags)."""

    task: str = "ride"
    iterations: int = 10
    num_env_runners: int = 2
    envs_per_runner: int = 8
    #: Threads of each runner's native batch (1: the runners are the parallelism).
    num_threads: int = 1
    #: Keep the environment's per-step info in RLlib's episodes (PPO reads none of it).
    infos: bool = False
    #: An existing cluster (``auto``, ``HOST:PORT``, ``ray://…``); None starts a local one.
    address: str | None = None
    #: CPUs of the local cluster (None: every core); ignored with ``address``.
    num_cpus: int | None = None
    residual: str = "none"
    #: Agent action a → environment action scale · a (None: 1, or 0.1 for a residual agent).
    action_scale: float | None = None
    #: RLlib seeds runner k's riders from seed + k (below 2**32, as the SB3 runs' seeds).
    seed: int = 0
    train_batch_size: int = 4000
    minibatch_size: int = 500
    num_epochs: int = 5
    lr: float = 3e-4
    gamma: float = 0.99
    hidden: tuple[int, ...] = (64, 64)
    checkpoint_every: int = 0
    out: str | None = None
    overwrite: bool = False
    env_config: dict = field(default_factory=dict)
    params: dict = field(default_factory=dict)

    def problems(self) -> list[tuple[str, str]]:
        """(field, message) for each setting out of its range."""
        found: list[tuple[str, str]] = []
        for name in ("iterations", "num_env_runners", "envs_per_runner", "num_threads", "train_batch_size",
                     "minibatch_size", "num_epochs"):  # fmt: skip
            if not getattr(self, name) >= 1:
                found.append((name, f"must be >= 1, got {getattr(self, name)}"))
        if self.num_cpus is not None and self.num_cpus < 1:
            found.append(("num_cpus", f"must be >= 1, got {self.num_cpus}"))
        if not 0 <= self.checkpoint_every:
            found.append(("checkpoint_every", f"must be >= 0, got {self.checkpoint_every}"))
        if not 0 <= self.seed < TRAINING_SEED_LIMIT:
            found.append(("seed", f"must be in 0 … 2**32 - 1, got {self.seed}"))
        if self.minibatch_size > self.train_batch_size:
            found.append(
                ("minibatch_size", f"must be <= train_batch_size ({self.train_batch_size}), got {self.minibatch_size}")
            )
        for name in ("lr", "action_scale"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0):
                found.append((name, f"must be a positive finite number, got {value}"))
        if not 0 < self.gamma <= 1:
            found.append(("gamma", f"must be in (0, 1], got {self.gamma}"))
        if not self.hidden or any(h < 1 for h in self.hidden):
            found.append(("hidden", f"must be one or more layer sizes >= 1, got {list(self.hidden)}"))
        try:
            residual_controller(self.residual)
        except ValueError as e:
            found.append(("residual", str(e)))
        if self.address is not None and not self.address:
            found.append(("address", "must not be empty (use auto for the cluster of this machine)"))
        return found

    def resolved(self) -> RLlibConfig:
        """A copy with the defaults that depend on other settings filled in; ``ValueError`` on
        a setting out of its range."""
        problems = self.problems()
        if problems:
            raise ValueError("; ".join(f"{name} {message}" for name, message in problems))
        c = RLlibConfig(**asdict(self))
        c.hidden = tuple(c.hidden)
        if c.action_scale is None:
            c.action_scale = default_action_scale(c.residual)
        if c.out is None:
            res = "" if c.residual == "none" else f"-residual-{c.residual}"
            c.out = f"runs/rllib-ppo-{c.task}{res}-s{c.seed}"
        return c

    def env_config_for_rllib(self) -> dict[str, Any]:
        """The ``env_config`` every env runner's creator receives."""
        env: dict[str, Any] = {"task": self.task, "num_threads": self.num_threads, "infos": self.infos}
        if self.env_config:
            env["config"] = dict(self.env_config)
        if self.params:
            env["params"] = dict(self.params)
        controller = residual_controller(self.residual)
        if controller is not None:
            env["controller"] = controller
        if self.action_scale not in (None, 1.0):
            env["action_scale"] = self.action_scale
        return env


def ppo_config(cfg: RLlibConfig, env_name: str = DEFAULT_NAME) -> Any:
    """RLlib's ``PPOConfig`` of a resolved ``cfg``: the native VectorEnv per env runner
    (``VECTOR_ENTRY_POINT``), one CPU per runner, the learner in the driver."""
    import gymnasium as gym
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig

    return (
        PPOConfig()
        .environment(env_name, env_config=cfg.env_config_for_rllib())
        .env_runners(
            num_env_runners=cfg.num_env_runners,
            num_envs_per_env_runner=cfg.envs_per_runner,
            gym_env_vectorize_mode=gym.VectorizeMode.VECTOR_ENTRY_POINT,
            num_cpus_per_env_runner=1,
        )
        .training(
            train_batch_size_per_learner=cfg.train_batch_size,
            minibatch_size=cfg.minibatch_size,
            num_epochs=cfg.num_epochs,
            lr=cfg.lr,
            gamma=cfg.gamma,
        )
        .rl_module(model_config=DefaultModelConfig(fcnet_hiddens=list(cfg.hidden), vf_share_layers=False))
        .learners(num_learners=0)
        .callbacks(on_sample_end=count_steps_by_node)
        .debugging(seed=cfg.seed)
    )


def count_steps_by_node(*, metrics_logger: Any = None, samples: Sequence[Any] = (), **kwargs: Any) -> None:
    """RLlib's ``on_sample_end``, in every env runner: the env steps it just sampled, under its
    Ray node's id (``results.json``'s ``env_steps_by_node``: which machines sampled)."""
    import ray

    node = ray.get_runtime_context().get_node_id() if ray.is_initialized() else "local"
    if metrics_logger is not None:
        metrics_logger.log_value(("env_steps_by_node", node), sum(len(e) for e in samples), reduce="sum")


def runner_nodes(algo: Any) -> list[dict[str, Any]]:
    """Each remote env runner's index and Ray node (where RLlib placed it)."""

    def where(runner: Any) -> dict[str, Any]:
        import ray

        context = ray.get_runtime_context()
        return {"index": runner.worker_index, "node": context.get_node_id(), "ip": ray.util.get_node_ip_address()}

    return sorted(algo.env_runner_group.foreach_env_runner(where, local_env_runner=False), key=lambda r: r["index"])


# --------------------------------------------------------------------------------------------
# Training
# --------------------------------------------------------------------------------------------


def iteration_record(result: Mapping[str, Any]) -> dict[str, Any]:
    """The numbers of one ``Algorithm.train()`` result that ``results.json`` keeps."""
    runners = result.get("env_runners", {})
    timers = result.get("timers", {})
    steps = runners.get("num_env_steps_sampled")
    return {
        "iteration": result.get("training_iteration"),
        "env_steps_sampled": steps,
        "env_steps_sampled_lifetime": result.get("num_env_steps_sampled_lifetime"),
        "episodes": runners.get("num_episodes"),
        "episode_return_mean": runners.get("episode_return_mean"),
        "episode_len_mean": runners.get("episode_len_mean"),
        "time_this_iter_s": result.get("time_this_iter_s"),
        # RLlib's own timers (exponential moving averages over the iterations).
        "sampling_timer_s": timers.get("env_runner_sampling_timer"),
        "learner_update_timer_s": timers.get("learner_update_timer"),
        # One step of a runner's environment (all its riders), beside the whole sampling time.
        "env_step_timer_s": runners.get("env_step_timer"),
        # The env steps sampled on each Ray node (``count_steps_by_node``).
        "env_steps_by_node": dict(runners.get("env_steps_by_node", {})),
        "healthy_env_runners": result.get("fault_tolerance", {}).get("num_healthy_workers"),
    }


def connect(cfg: RLlibConfig) -> bool:
    """Connects to ``cfg.address`` or starts a local cluster; True if this call started Ray.
    Refuses a cluster with fewer CPUs than env runners (their actors would wait forever)."""
    import ray

    started = not ray.is_initialized()
    if started:
        if cfg.address is None:
            ray.init(num_cpus=cfg.num_cpus, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=cfg.address, log_to_driver=False)
    cpus = ray.cluster_resources().get("CPU", 0.0)
    if cpus < cfg.num_env_runners:
        if started:
            ray.shutdown()
        raise ValueError(
            f"--num-env-runners {cfg.num_env_runners} needs {cfg.num_env_runners} CPUs (one per env runner), "
            f"the cluster has {cpus:g}: add machines (ray start --address …) or use fewer env runners"
        )
    return started


def train(cfg: RLlibConfig, progress: bool = True) -> dict[str, Any]:
    """Trains PPO with RLlib and writes the run folder ``cfg.out`` (see the module's doc);
    returns the recorded configuration with the per-iteration results."""
    cfg = cfg.resolved()
    require_ray("unirider-rllib")
    # Bad options fail here, before Ray starts; the probe's batch reports the effective config.
    probe = make_env({**cfg.env_config_for_rllib(), "num_envs": 1})
    effective = probe.unwrapped.batch.config
    probe.close()
    with staged_run(Path(cfg.out), cfg.overwrite) as work:
        return train_into(cfg, work, effective, progress)


def train_into(cfg: RLlibConfig, work: Path, effective: dict[str, Any], progress: bool = True) -> dict[str, Any]:
    """Trains a resolved ``cfg``, writing the run's files into the folder ``work``."""
    import ray

    started = connect(cfg)
    algo = None
    try:
        name = register()
        algo = ppo_config(cfg, name).build_algo()
        record: dict[str, Any] = {
            "framework": RLLIB,
            "algo": "ppo",
            "name": Path(cfg.out).name,
            **asdict(cfg),
            "env_config_rllib": cfg.env_config_for_rllib(),
            "env_effective_config": effective,
            "cluster": {
                "address": cfg.address or "local",
                "cpus": ray.cluster_resources().get("CPU"),
                "nodes": len([n for n in ray.nodes() if n.get("Alive")]),
                "env_runners": runner_nodes(algo),
            },  # fmt: skip
            "versions": versions("ray"),
        }
        write_json(work / CONFIG, record)
        results: list[dict[str, Any]] = []
        t0 = time.perf_counter()
        for k in range(1, cfg.iterations + 1):
            row = iteration_record(algo.train())
            results.append(row)
            write_json(work / "results.json", {"iterations": results})
            if progress:
                print(
                    f"iteration {k}/{cfg.iterations}: {row['env_steps_sampled']} env steps "
                    f"in {row['time_this_iter_s']:.1f} s, "
                    f"episode return {_fmt(row['episode_return_mean'])}, length {_fmt(row['episode_len_mean'])}",
                    flush=True,
                )
            if cfg.checkpoint_every and k % cfg.checkpoint_every == 0 and k < cfg.iterations:
                algo.save_to_path(str((work / "checkpoints" / f"iteration_{k:04d}").resolve()))
        wall = time.perf_counter() - t0
        algo.save_to_path(str((work / RLLIB_CHECKPOINT).resolve()))
        record.update(
            wall_s=wall,
            iterations_done=len(results),
            env_steps_sampled=sum(r["env_steps_sampled"] or 0 for r in results),
        )
        write_json(work / CONFIG, record)
        write_json(work / "results.json", {"iterations": results})
        record["results"] = results
        return record
    finally:
        if algo is not None:
            algo.stop()
        if started:
            ray.shutdown()


def _fmt(x: Any) -> str:
    return "–" if x is None or not math.isfinite(float(x)) else f"{float(x):.2f}"


# --------------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------------


def parse_json_object(text: str) -> dict:
    try:
        value = json.loads(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"not JSON: {e}") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"expected a JSON object, got {text!r}")
    return value


def parse_args(argv: Sequence[str] | None, prog: str) -> tuple[RLlibConfig, bool]:
    d = RLlibConfig()
    ap = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--num-env-runners", type=int_at_least(1), default=d.num_env_runners, help="env-runner processes (one CPU each)"
    )
    ap.add_argument(
        "--envs-per-runner",
        type=int_at_least(1),
        default=d.envs_per_runner,
        help="riders in each runner's native VectorEnv",
    )
    ap.add_argument(
        "--address",
        default=None,
        help="an existing Ray cluster: auto, HOST:PORT or ray://HOST:PORT (default: start a local one)",
    )
    ap.add_argument(
        "--iterations", type=int_at_least(1), default=d.iterations, help="PPO iterations (Algorithm.train calls)"
    )
    ap.add_argument("--task", default=d.task, choices=unirider.TASKS)
    ap.add_argument(
        "--residual",
        default=d.residual,
        type=residual_name,
        metavar=RESIDUAL_METAVAR,
        help="controller under the agent",
    )
    ap.add_argument(
        "--action-scale", type=float, default=None, help="env action = scale · agent action (default 1, residual 0.1)"
    )
    ap.add_argument("--num-threads", type=int_at_least(1), default=d.num_threads, help="threads of each runner's batch")
    ap.add_argument(
        "--infos", action="store_true", help="keep the per-step info dicts in RLlib's episodes (slower; PPO needs none)"
    )
    ap.add_argument(
        "--num-cpus", type=int_at_least(1), default=None, help="CPUs of the local cluster (default: every core)"
    )
    ap.add_argument("--seed", type=int_at_least(0), default=d.seed)
    ap.add_argument(
        "--train-batch-size", type=int_at_least(1), default=d.train_batch_size, help="env steps per iteration"
    )
    ap.add_argument("--minibatch-size", type=int_at_least(1), default=d.minibatch_size)
    ap.add_argument("--num-epochs", type=int_at_least(1), default=d.num_epochs)
    ap.add_argument("--lr", type=float, default=d.lr)
    ap.add_argument("--gamma", type=float, default=d.gamma)
    ap.add_argument(
        "--hidden",
        type=int_at_least(1),
        nargs="+",
        default=list(d.hidden),
        help="hidden layer sizes of policy and value nets",
    )
    ap.add_argument(
        "--checkpoint-every",
        type=int_at_least(0),
        default=0,
        help="iterations between checkpoints (0: only the final one)",
    )
    ap.add_argument("--env-config", type=parse_json_object, default={}, help="environment overrides, a JSON object")
    ap.add_argument("--params", type=parse_json_object, default={}, help="model parameter overrides, a JSON object")
    ap.add_argument("--out", default=None, help="run folder (default runs/rllib-ppo-<task>[-residual-<ctrl>]-s<seed>)")
    ap.add_argument(
        "--overwrite", action="store_true", help="replace an existing run at --out once the new one completes"
    )
    ap.add_argument("--quiet", action="store_true")
    a = ap.parse_args(argv)
    cfg = RLlibConfig(
        task=a.task, iterations=a.iterations, num_env_runners=a.num_env_runners, envs_per_runner=a.envs_per_runner,
        num_threads=a.num_threads, infos=a.infos, address=a.address, num_cpus=a.num_cpus, residual=a.residual,
        action_scale=a.action_scale, seed=a.seed, train_batch_size=a.train_batch_size,
        minibatch_size=a.minibatch_size, num_epochs=a.num_epochs, lr=a.lr, gamma=a.gamma, hidden=tuple(a.hidden),
        checkpoint_every=a.checkpoint_every, out=a.out, overwrite=a.overwrite, env_config=a.env_config, params=a.params,
    )  # fmt: skip
    for name, message in cfg.problems():
        ap.error(f"argument --{name.replace('_', '-')}: {message}")
    return cfg, not a.quiet


def main(argv: Sequence[str] | None = None, prog: str = "unirider-rllib") -> int:
    cfg, progress = parse_args(argv, prog)
    try:
        record = train(cfg, progress)
    except (
        ValueError,
        FileExistsError,
        ModuleNotFoundError,
    ) as e:  # an occupied --out, a bad option, a cluster too small, no Ray
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2
    last = record["results"][-1]
    print(
        f"saved {record['out']}/checkpoint: {record['iterations_done']} iterations, "
        f"{record['env_steps_sampled']} env steps in {record['wall_s']:.0f} s; "
        f"last episode return {_fmt(last['episode_return_mean'])}, length {_fmt(last['episode_len_mean'])}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
