"""Roll-outs on fixed seeds: a policy's episodes, recorded step by step.

Episode i of seed s is rider i of a batch reset with the seed s + i (``unirider.evaluation.streams``),
so every policy sees the same starts.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, TypeVar

import numpy as np

from unirider._core import Batch
from unirider.env import make_batch
from unirider.evaluation.policies import Policy, ridden_config
from unirider.evaluation.streams import TEST_SEED, check_episodes, episode_seeds

#: Riders per batch of ``episode_chunks``: one chunk's trajectories are alive at a time, held
#: twice while they are cut into episodes (about 0.9 MB an episode of 1000 control steps).
EPISODE_CHUNK = 128

INFO = {name: i for i, name in enumerate(Batch.info_names)}
TERMINATIONS = list(Batch.termination_names)
TAU_NAMES = ("tau_b", "tau_tL", "tau_tR")


@dataclass
class Episode:
    """One recorded episode. Row 0 is the reset, row k the state after step k."""

    index: int
    seed: int
    policy: str
    task: str
    control_period: float
    time_limit: float
    obs: np.ndarray  # (T+1, 20) float32
    info: np.ndarray  # (T+1, len(info_names))
    states: np.ndarray  # (T+1, 8): q = (θw, θs, θh, θb), q̇
    actions: np.ndarray  # (T, 3) the policy's actions
    rewards: np.ndarray  # (T,)
    terminated: bool
    truncated: bool
    #: The environment's own episode statistics (``Batch.episode_stat_names``), taken at the
    #: step that ended the episode: work, trim error, peaks, violations, crossings.
    stats: dict[str, float] = field(default_factory=dict)
    #: The rider's wheel radius (m) where the batch draws bodies (``config["bodies"]``), whose
    #: wheels differ; None: the batch's parameter set's.
    r_w: float | None = None
    #: The rider's parameters where the batch draws bodies (``Batch.rider_params``); None: the
    #: batch's parameter set's.
    params: dict[str, Any] | None = None

    @property
    def steps(self) -> int:
        return len(self.rewards)

    @property
    def t(self) -> np.ndarray:
        return np.arange(self.steps + 1) * self.control_period

    @property
    def length_s(self) -> float:
        return self.steps * self.control_period

    @property
    def termination(self) -> str:
        return TERMINATIONS[int(self.info[-1, INFO["termination"]])] if self.terminated else "none"

    def col(self, name: str) -> np.ndarray:
        """An info entry along the episode (rows 0..T)."""
        return self.info[:, INFO[name]]

    @property
    def tau(self) -> np.ndarray:
        """(T, 3) applied torques (τb, τtL, τtR), sub-step means of each control step."""
        return self.info[1:, [INFO[n] for n in TAU_NAMES]]


def add_progress_arg(ap: argparse.ArgumentParser) -> None:
    """``--progress``/``--no-progress``, on by default: the one pair every evaluation command takes."""
    ap.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True, help="progress bars on stderr")


def parse_json(text: str | None) -> dict | None:
    """An argparse type of ``--config`` and ``--params``: a JSON object, or a file holding one."""
    if not text:
        return None
    try:
        if Path(text).is_file():
            text = Path(text).read_text()
        value = json.loads(text)
    except (OSError, ValueError) as e:
        raise argparse.ArgumentTypeError(f"expected a JSON object or a file holding one ({e})") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError("expected a JSON object")
    return value


def progress_bar(desc: str, enabled: bool = True) -> Any:
    """A bar of control steps; ``run_episodes`` sets its total (the batch's ``max_steps``)."""
    from tqdm.auto import tqdm

    return tqdm(total=None, desc=desc, unit="step", disable=not enabled, leave=False)


def episode_batch(
    num_envs: int,
    task: str,
    controller: str | None,
    seed: int,
    first: int = 0,
    num_threads: int = 2,
    config: dict | None = None,
    params: dict | None = None,
) -> Batch:
    """A batch without autoreset (each rider runs one episode), through the environment's
    own constructor."""
    return make_batch(
        num_envs,
        task,
        seed=seed,
        first_rider=first,
        num_threads=num_threads,
        autoreset="disabled",
        controller=controller,
        params=params,
        config=config,
    )


def check_config(
    task: str, config: dict | None = None, params: dict | None = None, controller: str | None = None
) -> None:
    """Refuses (``ValueError``) the episodes of ``task`` under ``config`` and ``params`` (with
    the in-batch ``controller`` of a policy) before any is run: builds the one-rider batch they
    would be run in (its trims, gains, and orbits for an orbit start, are cached per process,
    so the episodes that follow reuse them)."""
    episode_batch(1, task, controller, 0, 0, 1, config, params)


def run_episodes(
    policy: Policy,
    task: str = "ride",
    episodes: int = 100,
    seed: int = TEST_SEED,
    first: int = 0,
    num_threads: int = 2,
    config: dict | None = None,
    params: dict | None = None,
    progress: Any | None = None,
) -> list[Episode]:
    """Runs episodes ``first … first + episodes − 1`` of ``seed`` once each, in one batch.

    ``progress``: a tqdm-like bar, reset to a total of the batch's ``max_steps`` and advanced
    by one per control step.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1 (got {episodes})")
    check_episodes(seed, first, episodes)
    config = ridden_config(policy, config)  # the body the policy was made for (its actuator)
    batch = episode_batch(episodes, task, policy.controller, seed, first, num_threads, config, params)
    if progress is not None:
        progress.reset(total=batch.max_steps)
    # One seed per episode (seed + index): the batch's first draw (the reference speed) of
    # riders sharing one seed is nearly the same, whatever their index.
    batch.reset(seed=episode_seeds(seed, first, episodes))
    bodies = [batch.rider_params(i) for i in range(episodes)] if batch.config.get("bodies") else [None] * episodes
    rows = _ride(policy, batch, episodes, progress)
    # (steps, riders, …) arrays; every rider takes a first step. Each list goes once stacked:
    # the trajectories are then held twice at most (stacked, and cut into episodes), not three
    # times.
    obs, info, states, actions, rewards = (
        _stacked(r) for r in (rows.obs, rows.info, rows.states, rows.actions, rows.rewards)
    )
    dt, limit = batch.config["control_period"], batch.config["time_limit"]
    return [
        Episode(
            index=first + i,
            seed=seed,
            policy=policy.name,
            task=task,
            control_period=dt,
            time_limit=limit,
            obs=obs[: rows.length[i] + 1, i].copy(),
            info=info[: rows.length[i] + 1, i].copy(),
            states=states[: rows.length[i] + 1, i].copy(),
            actions=actions[: rows.length[i], i].copy(),
            rewards=rewards[: rows.length[i], i].copy(),
            terminated=bool(rows.terminated[i]),
            truncated=bool(rows.truncated[i]),
            stats=rows.stats[i],
            r_w=None if bodies[i] is None else bodies[i]["r_w"],
            params=bodies[i],
        )
        for i in range(episodes)
    ]


@dataclass
class _Rows:
    """What a batch of ``n`` riders returned, one row per control step actually taken (memory
    follows the episodes, not the time limit: an hour-long limit would not fit preallocated),
    and how and when each rider's episode ended."""

    obs: list[np.ndarray]
    info: list[np.ndarray]
    states: list[np.ndarray]
    actions: list[np.ndarray]
    rewards: list[np.ndarray]
    alive: np.ndarray
    length: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    stats: list[dict[str, float]]

    @classmethod
    def after_reset(cls, batch: Any, n: int) -> _Rows:
        return cls(
            obs=[np.array(batch.obs, np.float32)],
            info=[np.array(batch.info, np.float64)],
            states=[np.array(batch.states(), np.float64)],
            actions=[],
            rewards=[],
            alive=np.ones(n, bool),
            length=np.full(n, batch.max_steps),
            terminated=np.zeros(n, bool),
            truncated=np.zeros(n, bool),
            stats=[{} for _ in range(n)],
        )

    def step(self, batch: Any, a: np.ndarray, k: int) -> None:
        """Records control step ``k`` (from 1), taken with actions ``a``, and who ended at it."""
        n = len(self.alive)
        self.actions.append(np.array(a, np.float64).reshape(n, 3))
        self.rewards.append(np.array(batch.rewards, np.float64).reshape(n))
        self.obs.append(np.array(batch.obs, np.float32))
        self.info.append(np.array(batch.info, np.float64))
        self.states.append(np.array(batch.states(), np.float64))
        term, trunc = batch.terminated, batch.truncated
        ended = self.alive & (term | trunc)
        if ended.any():
            # Read now: a rider that has ended is still stepped (autoreset is off) and would
            # go on counting.
            rows = batch.episode_stats()
            for i in np.flatnonzero(ended):
                self.stats[i] = dict(zip(Batch.episode_stat_names, rows[i].tolist(), strict=True))
        self.length[ended] = k
        self.terminated |= ended & term
        self.truncated |= ended & trunc
        self.alive &= ~ended


def _ride(policy: Policy, batch: Any, n: int, progress: Any | None) -> _Rows:
    """Steps the reset batch under ``policy`` until every rider's episode has ended (a rider
    that has ended is stepped with a zero action)."""
    rows = _Rows.after_reset(batch, n)
    max_steps = batch.max_steps
    k = 0
    while k < max_steps and rows.alive.any():
        a = np.asarray(policy.act(rows.obs[k]), np.float64)
        a = np.where(rows.alive[:, None], a, 0.0)
        batch.step(a)
        k += 1
        rows.step(batch, a, k)
        if progress is not None:
            progress.update(1)
    if progress is not None and k < max_steps:
        progress.update(max_steps - k)
    return rows


def _stacked(rows: list[np.ndarray]) -> np.ndarray:
    """The rows as one array; the list is emptied (its rows freed)."""
    out = np.stack(rows)
    rows.clear()
    return out


class _ChunkProgress:
    """One progress bar over the chunks of ``episode_chunks``: the first chunk's reset (to its
    batch's ``max_steps``) sets the total of all of them."""

    def __init__(self, bar: Any, chunks: int) -> None:
        self.bar, self.chunks, self.started = bar, chunks, False

    def reset(self, total: int) -> None:
        if not self.started:
            self.bar.reset(total=total * self.chunks)
            self.started = True

    def update(self, n: int) -> None:
        self.bar.update(n)


def episode_chunks(
    policy: Policy,
    task: str = "ride",
    episodes: int = 100,
    seed: int = TEST_SEED,
    first: int = 0,
    num_threads: int = 2,
    config: dict | None = None,
    params: dict | None = None,
    progress: Any | None = None,
    chunk: int | None = None,
) -> Iterator[list[Episode]]:
    """Episodes ``first … first + episodes − 1`` of ``seed``, run ``chunk`` riders at a time: a
    batch per chunk (``run_episodes`` of the chunk's episodes), yielded in order. A caller that
    drops each chunk before asking for the next holds one chunk's trajectories at a time,
    however many episodes there are.

    The episodes are those ``run_episodes`` gives for all of them in one batch: rider i draws
    from (seed + i, i) alone and the in-batch controllers act on each rider alone. Only a
    policy acting on the whole batch (an agent's network) sees chunks of at most ``chunk``
    observations instead of all of them.

    ``chunk``: riders per batch (default ``EPISODE_CHUNK``); ``progress``: a tqdm-like bar,
    reset to the total of all chunks' control steps.
    """
    chunk = EPISODE_CHUNK if chunk is None else chunk
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1 (got {episodes})")
    if chunk < 1:
        raise ValueError(f"chunk must be >= 1 rider (got {chunk})")
    check_episodes(seed, first, episodes)
    starts = range(first, first + episodes, chunk)
    bar = None if progress is None else _ChunkProgress(progress, len(starts))
    for start in starts:
        yield run_episodes(
            policy, task, min(chunk, first + episodes - start), seed, start, num_threads, config, params, bar
        )


T = TypeVar("T")


class ChunkExecutor(Protocol):
    """What runs ``chunk_results``' chunks elsewhere (``unirider.evaluation.cluster.RayExecutor``:
    as tasks on the nodes of a Ray cluster)."""

    def episode_chunks(
        self,
        reduce: Callable[[list[Episode]], T],
        policy: Policy,
        task: str,
        episodes: int,
        seed: int,
        first: int,
        num_threads: int,
        config: dict | None,
        params: dict | None,
        progress: Any | None,
        chunk: int | None,
    ) -> Iterator[T]: ...


def chunk_results(
    reduce: Callable[[list[Episode]], T],
    policy: Policy,
    task: str = "ride",
    episodes: int = 100,
    seed: int = TEST_SEED,
    first: int = 0,
    num_threads: int = 2,
    config: dict | None = None,
    params: dict | None = None,
    progress: Any | None = None,
    chunk: int | None = None,
    executor: ChunkExecutor | None = None,
) -> Iterator[T]:
    """``reduce(episodes)`` of each chunk of ``episode_chunks``, in order: what a command keeps
    of its episodes (their rows, their outcomes). Without ``executor`` the chunks run here, one
    at a time, each dropped once reduced. With one, they run where it sends them, ``reduce``
    included (a module-level function, or a ``functools.partial`` of one, so that it can travel),
    and only its results come back; an executor may start its tasks before the first result is
    asked for."""
    if executor is not None:
        check_episodes(seed, first, episodes)
        return executor.episode_chunks(
            reduce, policy, task, episodes, seed, first, num_threads, config, params, progress, chunk
        )
    return _reduced(
        reduce, episode_chunks(policy, task, episodes, seed, first, num_threads, config, params, progress, chunk)
    )


def _reduced(reduce: Callable[[list[Episode]], T], chunks: Iterator[list[Episode]]) -> Iterator[T]:
    for eps in chunks:
        result = reduce(eps)
        del eps  # before the next chunk's trajectories are recorded
        yield result
