"""Offline datasets in Minari's format: a policy's episodes in the plain environment.

    python -m unirider.evaluation dataset --policy mpc --episodes 1000 --out datasets/expert
    python -m unirider.evaluation dataset --policy trim_lqr --episodes 1000 --out datasets/medium --info cp --info mbp
    python -m unirider.evaluation dataset --policy random --episodes 1000 --out datasets/random

``--out`` becomes one Minari dataset folder (``data/`` with Minari's ``metadata.json`` and one
Arrow file per episode, and ``manifest.json``), written beside it and moved in when complete
(``unirider.evaluation.outputs``' rule). Read it with ``minari.MinariDataset(OUT + "/data")``,
or with ``minari.load_dataset(ID)`` where ``OUT`` is ``$MINARI_DATASETS_PATH/ID`` (``--id``,
default ``unirider/<task>/<name>-v0``); ``dataset.recover_environment()`` makes
``unirider/IwaseAstrom-v1`` with the same task and configuration.

Each step holds the observation (float32), the action (float32, the whole command τ/τmax of the
plain environment, no in-batch controller), the reward, ``terminations``, ``truncations`` and
the info fields named by ``--info`` (``unirider.INFO_NAMES``; row 0 is the reset's). Episode i
is the environment reset with seed ``--seed`` + i (kept in Minari's episode metadata), so
``env.reset(seed=...)`` and the recorded actions give back every observation exactly.

The standard datasets (``STANDARD``): ``expert`` (``--policy mpc``: the planner, on the exact
state of each rider), ``medium`` (``--policy trim_lqr``: the trim-scheduled LQR on the exact state)
and ``random`` (uniform actions in [-1, 1]³, seeded per episode). Any other baseline
(``split_lqr``, ``orbit_lqr``, ``zero``, or an older name) or an agent that rides alone (``agent:ppo-ride``,
``PATH.zip``) works too; a residual agent does not (its actions are corrections to a
controller, not the plain environment's). Every task records; a baseline controller keeps the
reference speed of its episode's start, so a task whose reference changes within an episode
(``speed_profile``, as on ``track``) is refused for it (an agent reads the reference from its
observation and records there). The default seed 0 puts the episodes among the
training riders' (``unirider.evaluation.streams``), never on the validation or test stream.
Needs Minari: ``pip install 'unirider[datasets]'``.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import importlib.util
import re
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import unirider
from unirider import _core
from unirider._core import CONTROLLERS, INFO_FIELDS, MPC
from unirider.evaluation import cluster
from unirider.evaluation.agents import limit_torch_threads, load_policy
from unirider.evaluation.outputs import staged_run, write_json
from unirider.evaluation.policies import BASELINES, Policy, baseline_controller, canonical, is_baseline
from unirider.evaluation.rollouts import add_progress_arg, parse_json
from unirider.evaluation.streams import check_episodes, int_at_least

#: The standard datasets: name → policy.
STANDARD: dict[str, str] = {"expert": "mpc", "medium": "trim_lqr", "random": "random"}
#: The core's controllers (``unirider._core.CONTROLLERS``) → the binding's classes that act on
#: one rider's state, each its name without underscores (``trim_lqr``: ``TrimLQR``).
CONTROLLER_CLASSES: dict[str, Any] = {
    kind: cls
    for kind in CONTROLLERS
    for name, cls in vars(_core).items()
    if isinstance(cls, type) and name.lower() == kind.replace("_", "")
}
#: Each info field's dtype, as the core's schema declares it (the info rows are float64).
INFO_DTYPES: dict[str, str] = {f["name"]: f["dtype"] for f in INFO_FIELDS}
#: Episodes written to the storage at a time (their arrays alive at once).
WRITE_CHUNK = 64
#: The Minari data format: Arrow needs nothing beyond pyarrow (HDF5 would need h5py).
DATA_FORMAT = "arrow"


def require_minari(what: str) -> Any:
    if importlib.util.find_spec("minari") is None:
        raise ModuleNotFoundError(f"{what} needs Minari: pip install 'unirider[datasets]'", name="minari")
    import minari

    return minari


# --------------------------------------------------------------------------------------------
# Who acts
# --------------------------------------------------------------------------------------------


@dataclass
class Actor:
    """Makes one episode's action function: ``start(env, seed)`` → ``act(obs) -> (3,) float32``,
    called after the reset (the controller's reference speed and start are the episode's)."""

    name: str
    start: Callable[[Any, int], Callable[[np.ndarray], np.ndarray]]
    #: The agent that acts (None: a baseline controller, random actions).
    policy: Policy | None = None
    #: The baseline controller that acts (None: an agent, random actions).
    controller: str | None = None


def check_actor(actor: Actor, config: dict[str, Any]) -> None:
    """Refuses a baseline controller on a task whose reference speed changes within an episode
    (it would keep the start's: the dataset would not be the task's)."""
    if actor.controller is not None and config["speed_profile"] != "none":
        raise ValueError(
            f"{actor.name} keeps the reference speed of the episode's start, but speed_profile "
            f"{config['speed_profile']!r} changes it: record an agent, or set speed_profile none"
        )


def controller_actor(name: str, kind: str) -> Actor:
    """A baseline controller on the rider's exact state: τ/τmax, clipped, as float32. It keeps
    the reference speed of the episode's start (``check_actor``)."""
    cls = CONTROLLER_CLASSES[kind]

    def start(env: Any, seed: int) -> Callable[[np.ndarray], np.ndarray]:
        batch = env.batch
        model = unirider.Model(batch.rider_params(0)) if batch.config.get("bodies") else batch.model
        p = model.params
        tau_max = np.array([p["tau_b_max"], p["tau_t_max"], p["tau_t_max"]])
        omega = float(batch.info[0, unirider.INFO_NAMES.index("omega_ref")])
        c = batch.config
        if kind == "mpc":
            ctrl = MPC(omega, horizon=c["mpc_horizon"], samples=c["mpc_samples"], sigma=c["mpc_sigma"],
                       screen=c["mpc_screen"], seed=c["mpc_seed"], pedal_mode=c["pedal_mode"], model=model,
                       nominal=c["mpc_nominal"])  # fmt: skip
        else:
            ctrl = cls(omega, model)
        ctrl.reset(batch.states()[0, :4])
        time_column = unirider.INFO_NAMES.index("time")

        def act(obs: np.ndarray) -> np.ndarray:
            state = batch.states()[0]
            tau = ctrl.act(state[:4], state[4:], float(batch.info[0, time_column]))
            return np.clip(tau / tau_max, -1.0, 1.0).astype(np.float32)

        return act

    return Actor(name, start, controller=kind)


def random_actor() -> Actor:
    def start(env: Any, seed: int) -> Callable[[np.ndarray], np.ndarray]:
        rng = np.random.default_rng(seed)
        return lambda obs: rng.uniform(-1.0, 1.0, 3).astype(np.float32)

    return Actor("random", start)


def policy_actor(policy: Policy) -> Actor:
    """A policy that acts on observations alone (an agent, ``zero``)."""
    if policy.controller is not None:
        raise ValueError(
            f"{policy.name} acts on the in-batch controller {policy.controller!r}: a dataset holds the plain "
            "environment's actions (the whole command), so use a baseline name or an agent that rides alone"
        )

    def start(env: Any, seed: int) -> Callable[[np.ndarray], np.ndarray]:
        return lambda obs: np.asarray(policy.act(obs[None]), np.float32).reshape(3)

    return Actor(policy.name, start, policy)


def dataset_actor(spec: str, trust: bool = False, policy: Policy | None = None) -> Actor:
    """The actor of ``--policy``: ``random``, a baseline name, ``agent:NAME`` or a run's model
    (``policy``: that agent, loaded already)."""
    if spec == "random":
        return random_actor()
    if is_baseline(spec) and baseline_controller(spec) is not None:
        return controller_actor(spec, baseline_controller(spec))
    return policy_actor(policy or load_policy(spec, trust))


# --------------------------------------------------------------------------------------------
# Recording
# --------------------------------------------------------------------------------------------


def check_info(names: Sequence[str]) -> list[str]:
    unknown = [n for n in names if n not in unirider.INFO_NAMES]
    if unknown:
        raise ValueError(f"unknown info field(s) {unknown}: use {', '.join(unirider.INFO_NAMES)}")
    return list(dict.fromkeys(names))


def record_episode(env: Any, actor: Actor, seed: int, index: int, info: Sequence[str]) -> Any:
    """One episode of the plain environment ``env`` (unwrapped) from ``reset(seed=seed)`` as a
    Minari ``EpisodeBuffer``."""
    from minari.data_collector import EpisodeBuffer

    columns = [unirider.INFO_NAMES.index(n) for n in info]
    batch = env.batch
    obs, _ = env.reset(seed=seed)
    act = actor.start(env, seed)
    observations, actions, rewards, terms, truncs = [obs], [], [], [], []
    infos = [batch.info[0, columns].copy()]
    while True:
        a = act(obs)
        obs, reward, terminated, truncated, _ = env.step(a)
        observations.append(obs)
        actions.append(a)
        rewards.append(reward)
        terms.append(terminated)
        truncs.append(truncated)
        infos.append(batch.info[0, columns].copy())
        if terminated or truncated:
            break
    table = np.array(infos)
    return EpisodeBuffer(
        id=index,
        seed=seed,
        observations=np.array(observations, np.float32),
        actions=np.array(actions, np.float32),
        rewards=np.array(rewards, np.float64),
        terminations=np.array(terms, bool),
        truncations=np.array(truncs, bool),
        # Lists, not arrays: Minari 0.5.4's Arrow storage cannot read back 1-d info arrays.
        infos={n: table[:, k].astype(INFO_DTYPES[n]).tolist() for k, n in enumerate(info)} if info else None,
    )


class Recorder:
    """Records episodes ``num_threads`` at a time, each thread with its own environment of
    ``spec`` (the core's steps and controllers release the GIL); each episode is its own
    reset, so the episodes are the same whatever the number of threads."""

    def __init__(self, spec: Any, num_threads: int) -> None:
        self.spec = spec
        self.local = threading.local()
        self.pool = concurrent.futures.ThreadPoolExecutor(num_threads) if num_threads > 1 else None

    def env(self) -> Any:
        if not hasattr(self.local, "env"):
            self.local.env = gym.make(self.spec).unwrapped
        return self.local.env

    def record(self, actor: Actor, seeds: Sequence[int], first: int, info: Sequence[str]) -> list[Any]:
        """The episodes of ``seeds``, with ids ``first`` …"""

        def one(k: int) -> Any:
            return record_episode(self.env(), actor, seeds[k], first + k, info)

        if self.pool is None:
            return [one(k) for k in range(len(seeds))]
        return list(self.pool.map(one, range(len(seeds))))

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown(cancel_futures=True)


def record_chunk(
    policy: Policy | None,
    spec: str,
    env_spec: Any,
    num_threads: int,
    seeds: Sequence[int],
    first: int,
    info: Sequence[str],
) -> list[Any]:
    """One chunk of a dataset's episodes on a node of a Ray cluster (``cluster.RayExecutor.map``)."""
    recorder = Recorder(env_spec, num_threads)
    try:
        return recorder.record(dataset_actor(spec, policy=policy), seeds, first, info)
    finally:
        recorder.close()


def default_id(task: str, policy: str) -> str:
    """``unirider/<task>/<name>-v0``: ``expert``, ``medium``, ``random`` for the standard
    policies, else the policy's name."""
    name = next((k for k, v in STANDARD.items() if v == canonical(policy)), Path(policy.removeprefix("agent:")).stem)
    return f"unirider/{task}/{re.sub(r'[^A-Za-z0-9_]+', '_', name)}-v0"


def write_dataset(
    policy: str,
    out: str | Path,
    episodes: int = 1000,
    task: str = "ride",
    seed: int = 0,
    info: Sequence[str] = (),
    dataset_id: str | None = None,
    config: dict | None = None,
    params: dict | None = None,
    num_threads: int = 2,
    overwrite: bool = False,
    trust: bool = False,
    progress: bool = True,
    executor: cluster.RayExecutor | None = None,
) -> dict[str, Any]:
    """Writes the Minari dataset of ``episodes`` episodes of ``policy`` into ``out`` (see the
    module doc); returns its id, episodes, steps, size in bytes and write time. ``executor``:
    record the chunks on a Ray cluster (``--ray-chunk`` episodes a task), the nodes that did
    recorded in ``ray.json`` beside ``data/``."""
    minari = require_minari("writing a dataset")
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1 (got {episodes})")
    check_episodes(seed, 0, episodes)
    info = check_info(info)
    if config and config.get("controller") is not None:
        raise ValueError(
            f"config controller={config['controller']!r}: a dataset records the plain environment "
            f"(pass --policy {config['controller']} instead)"
        )
    actor = dataset_actor(policy, trust)
    dataset_id = dataset_id or default_id(task, policy)
    try:
        minari.dataset.minari_dataset.parse_dataset_id(dataset_id)
    except (ValueError, TypeError) as e:  # Minari 0.5 raises TypeError for some malformed ids
        raise ValueError(f"dataset id {dataset_id!r} (--id) is not a Minari id, NAMESPACE/NAME-vVERSION: {e}") from None
    env = gym.make(
        unirider.ENV_ID, task=task, **({"config": config} if config else {}), **({"params": params} if params else {})
    )
    check_actor(actor, env.unwrapped.batch.config)
    t0 = time.perf_counter()
    from tqdm.auto import tqdm

    with (
        staged_run(Path(out), overwrite) as work,
        tqdm(total=episodes, desc=f"{actor.name} dataset", unit="episode", disable=not progress, leave=False) as bar,
    ):
        storage = new_storage(minari, work / "data", env, dataset_id, actor.name, episodes, task, seed)
        size = WRITE_CHUNK if executor is None else executor.chunk
        spans = [(start, range(seed + start, seed + min(start + size, episodes))) for start in range(0, episodes, size)]
        if executor is None:
            recorder = Recorder(env.spec, num_threads)
            try:
                store(storage, (recorder.record(actor, seeds, start, info) for start, seeds in spans), bar)
            finally:
                recorder.close()
        else:
            calls = [((policy, env.spec, num_threads, seeds, start, info), {"first": start, "episodes": len(seeds)})
                     for start, seeds in spans]  # fmt: skip
            what = {"policy": actor.name, "task": task, "seed": seed, "config": config or {}, "params": params or {}}
            store(storage, executor.map(record_chunk, calls, actor.policy, num_threads, what=what), bar)
            write_json(work / "ray.json", executor.record())
        del storage.get_size
        storage.update_metadata({"dataset_size": storage.get_size()})
        steps = storage.total_steps
    wall = time.perf_counter() - t0
    size = sum(p.stat().st_size for p in Path(out).rglob("*") if p.is_file())
    return {
        "id": dataset_id,
        "policy": actor.name,
        "episodes": episodes,
        "steps": steps,
        "bytes": size,
        "wall_s": wall,
        "out": str(out),
    }


def new_storage(
    minari: Any, data: Path, env: Any, dataset_id: str, name: str, episodes: int, task: str, seed: int
) -> Any:
    """The dataset's empty Minari storage in ``data``, with its metadata."""
    from minari.dataset.minari_storage import MinariStorage

    storage = MinariStorage.new(
        data.absolute(), env.observation_space, env.action_space, env.spec, data_format=DATA_FORMAT
    )
    storage.update_metadata({
        "dataset_id": dataset_id,
        "algorithm_name": name,
        "author": {"unirider"},
        "description": f"{episodes} episodes of {name} on {unirider.ENV_ID}, task {task}, "
        f"reset seeds {seed} … {seed + episodes - 1}",
        "minari_version": minari.__version__,
        "requirements": [f"unirider=={unirider.__version__}"],
    })  # fmt: skip
    # Minari 0.5.4 rescans the whole folder for its size after every episode it stores
    # (get_size), which makes a write quadratic in the episodes: the size is taken once, at
    # the end (this storage object only; ``write_dataset`` deletes the override).
    storage.get_size = lambda: 0.0
    return storage


def store(storage: Any, chunks: Any, bar: Any) -> None:
    """Stores each chunk of episode buffers as it comes."""
    for buffers in chunks:
        storage.update_episodes(buffers)
        bar.update(len(buffers))


def parser(prog: str = "python -m unirider.evaluation dataset") -> argparse.ArgumentParser:
    """The command's arguments."""
    ap = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--policy",
        required=True,
        help=f"random, {', '.join(BASELINES)}, agent:NAME or PATH.zip (an agent that rides alone)",
    )
    ap.add_argument("--episodes", type=int_at_least(1), default=1000)
    ap.add_argument("--task", default="ride", choices=unirider.TASKS)
    ap.add_argument(
        "--seed", type=int_at_least(0), default=0, help="episode i is the reset with seed SEED + i (default 0)"
    )
    ap.add_argument("--info", action="append", default=[], metavar="NAME", help="an info field to keep (repeatable)")
    ap.add_argument("--id", dest="dataset_id", help="Minari's dataset id (default unirider/TASK/NAME-v0)")
    ap.add_argument(
        "--config",
        type=parse_json,
        help="environment overrides (a JSON object or file), kept in the dataset's env spec",
    )
    ap.add_argument("--out", required=True, help="the dataset folder")
    ap.add_argument("--num-threads", type=int_at_least(1), default=2, help="episodes recorded at a time")
    ap.add_argument("--overwrite", action="store_true", help="replace an earlier dataset at --out")
    ap.add_argument("--trust", action="store_true", help="load an agent folder that does not match its manifest.json")
    cluster.add_ray_args(ap)
    add_progress_arg(ap)
    return ap


def main(argv: Sequence[str] | None = None, prog: str = "python -m unirider.evaluation dataset") -> int:
    ap = parser(prog)
    args = ap.parse_args(argv)
    if not is_baseline(args.policy) and args.policy != "random":
        limit_torch_threads()
    try:
        r = write_dataset(
            args.policy, args.out, args.episodes, args.task, args.seed, args.info, args.dataset_id, args.config,
            num_threads=args.num_threads, overwrite=args.overwrite, trust=args.trust,
            progress=args.progress, executor=cluster.from_args(args),
        )  # fmt: skip
    except (ValueError, OSError, ImportError) as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2
    print(
        f"{r['out']}: {r['id']}, {r['episodes']} episodes, {r['steps']} steps, "
        f"{r['bytes'] / 1e6:.1f} MB in {r['wall_s']:.1f} s"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
