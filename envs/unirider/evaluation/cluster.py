"""The evaluation on a Ray cluster: a command's chunks of episodes as tasks on its nodes.

    ray start --head --num-cpus 8                     # one machine of a cluster …
    ray start --address HEAD_IP:6379 --num-cpus 8     # … and each of the others
    python -m unirider.evaluation --policy trim_lqr --policy mpc --episodes 400 --num-threads 1 --ray auto

Every command that rides episodes in chunks (``rollouts.chunk_results``: the evaluation, its
``suite`` and ``push-curve``, ``unirider-bodies grid``; and ``dataset``, through ``map``) takes
``--ray ADDRESS`` (``auto``: the cluster this machine has joined with ``ray start``; ``HOST:PORT``;
``ray://HOST:PORT``) and ``--ray-chunk N``. A ``RayExecutor`` then runs each chunk of N episodes
(default ``rollouts.EPISODE_CHUNK``, the local run's batch) as one Ray task, on whichever node
has a free CPU: the task rides the chunk with ``rollouts.run_episodes`` and reduces it there with
the command's own function (its CSV rows, its outcomes), and only that comes back. The results
are taken in chunk order, each as soon as it and those before it are done, so a command writes
its files exactly as it does locally, through the same staging (``unirider.evaluation.outputs``);
at most ``WINDOW`` tasks per CPU slot are out at a time, so memory does not grow with the
episodes.

**The same bytes.** A chunk's episodes are those of ``run_episodes`` wherever it runs: every
rider draws from its own seed, and the policy is loaded again on the node through the same
loader (``agents.load_policy``) and the same manifest checks as here. A baseline goes by name
and a shipped agent (``agent:NAME``) by its name too (every installation has it); a trained
agent's files (``agents.agent_files``: the model, its normaliser, ``config.json`` and the
manifest) travel as bytes in Ray's object store, put once and loaded once per worker process.
Every task checks that its node runs the same unirider build as this driver (version and the
sha256 of its native core, ``build``) and fails otherwise: install the same wheel on every node.
A baseline's episodes do not depend on the chunking (it acts on each rider alone); an agent's
network acts on a chunk's observations together, so only the default ``--ray-chunk`` (the local
batches) gives its local episodes bit for bit.

**Failures.** A task lost with its node (or its worker process) is run again elsewhere by Ray,
up to ``MAX_RETRIES`` times; its result is taken once, so no episode is counted twice or lost.
An error in a task (a bad configuration) is raised here as itself, and stops the command. Ctrl-C
(or any error) cancels every task still out (``ray.cancel(force=True)``: their workers are
stopped, in native code too) before it propagates.

**The manifest.** ``record()`` is what the command stores beside its settings (the evaluation's
``evaluation.json``, the curve's and the suite's settings, the grid's ``grid.json``, the
dataset's ``ray.json``): the cluster, the build, and for each call (policy, task, seed,
configuration) every chunk's first episode, size, node id and seconds.

Nothing is installed on the nodes by this module (no ``runtime_env``): each node needs the
same unirider wheel and Ray (``pip install 'unirider[cluster]'``; add ``train`` for SB3 agents,
``rllib`` for RLlib ones), as ``unirider-rllib``'s env runners do.
"""

from __future__ import annotations

import argparse
import collections
import functools
import hashlib
import shutil
import socket
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import unirider
from unirider import _core
from unirider.evaluation.agents import agent_files, limit_torch_threads, load_policy
from unirider.evaluation.outputs import sha256_file
from unirider.evaluation.policies import Policy, is_baseline
from unirider.evaluation.rollouts import EPISODE_CHUNK, Episode, run_episodes
from unirider.evaluation.streams import int_at_least

T = TypeVar("T")

#: What to install for ``--ray``.
INSTALL_HINT = "pip install 'unirider[cluster]'"
#: Times Ray runs a task again whose worker or node was lost (its ``max_retries``).
MAX_RETRIES = 3
#: Tasks out at a time per CPU slot of the cluster (running, queued or done and not yet taken).
WINDOW = 2
#: Seconds between two looks at the oldest task (Ctrl-C is seen between them).
POLL_S = 0.1
#: Agents loaded in one worker process at a time.
LOADED_AGENTS = 4
#: Seconds to wait for the head to accept a connection.
CONNECT_TIMEOUT_S = 5.0


class ClusterError(ConnectionError):
    """A chunk that Ray could not run: its node lost more than ``MAX_RETRIES`` times, the
    cluster gone."""


class BuildMismatch(ValueError):
    """A node runs another unirider build than the driver."""


def require_ray() -> Any:
    try:
        import ray
    except ImportError as e:
        raise ModuleNotFoundError(f"--ray needs Ray, which is not installed: {INSTALL_HINT}", name="ray") from e
    return ray


@functools.cache
def build() -> dict[str, str]:
    """This process's unirider: its version and the sha256 of its native core."""
    return {"unirider": unirider.__version__, "core_sha256": sha256_file(Path(_core.__file__))}


def check_build(expected: dict[str, str]) -> None:
    """``BuildMismatch`` unless this process runs the ``expected`` build (the driver's)."""
    here = build()
    if here != expected:
        import ray

        theirs, ours = (f"{b['unirider']} (core {b['core_sha256'][:12]})" for b in (here, expected))
        raise BuildMismatch(
            f"node {ray.util.get_node_ip_address()} runs unirider {theirs}, the driver {ours}: "
            "install the same unirider wheel on every node"
        )


# --------------------------------------------------------------------------------------------
# Policies on the nodes
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Shipment:
    """What a node needs to load a policy again: its spec, and the files of a trained agent
    (path relative to ``folder`` → bytes; none for baselines and shipped agents)."""

    name: str
    spec: str
    trust: bool
    folder: str = ""
    entry: str = ""
    files: dict[str, bytes] = field(default_factory=dict)

    @functools.cached_property
    def digest(self) -> str:
        h = hashlib.sha256(f"{self.spec}\0{self.trust}\0{self.entry}".encode())
        for name in sorted(self.files):
            h.update(name.encode() + b"\0" + hashlib.sha256(self.files[name]).digest())
        return h.hexdigest()


def shipment(policy: Policy) -> Shipment:
    """The ``Shipment`` of a policy loaded by ``agents.load_policy`` (or ``policies.baseline``);
    ``ValueError`` for one made in code, which no other process can load."""
    if policy.spec is None:
        raise ValueError(
            f"the policy {policy.name!r} was made in code, not loaded from a name or a path (agents.load_policy): "
            "it cannot be sent to the nodes of a Ray cluster"
        )
    found = agent_files(policy.spec)
    if found is None:
        return Shipment(policy.name, policy.spec, policy.trust)
    folder, paths = found
    entry = Path(policy.spec).absolute().relative_to(folder).as_posix()
    files = {p.relative_to(folder).as_posix(): p.read_bytes() for p in paths}
    return Shipment(policy.name, policy.spec, policy.trust, folder.name, entry, files)


_loaded: collections.OrderedDict[str, Policy] = collections.OrderedDict()


def load_shipment(s: Shipment) -> Policy:
    """The policy of ``s`` in this process (a worker), loaded once: a trained agent's files are
    written into a temporary folder of the same layout and loaded from there by
    ``agents.load_policy``, with its manifest checks (unless it was trusted on the driver)."""
    if s.digest in _loaded:
        _loaded.move_to_end(s.digest)
        return _loaded[s.digest]
    if not is_baseline(s.spec):
        limit_torch_threads()  # as the command lines do for agents: one thread, the same sums
    if not s.files:
        policy = load_policy(s.spec, s.trust)
    else:
        tmp = Path(tempfile.mkdtemp(prefix="unirider-agent-"))
        try:
            root = tmp / s.folder
            for name, data in s.files.items():
                (root / name).parent.mkdir(parents=True, exist_ok=True)
                (root / name).write_bytes(data)
            policy = load_policy(str(root / s.entry), s.trust)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    policy.name = s.name  # the driver's (load_all may have told two policies apart)
    _loaded[s.digest] = policy
    while len(_loaded) > LOADED_AGENTS:
        _loaded.popitem(last=False)
    return policy


def check_reachable(address: str, timeout: float = CONNECT_TIMEOUT_S) -> None:
    """``ConnectionError`` unless something accepts a connection at the head that ``address``
    names (``auto``: the cluster this machine joined, as Ray finds it)."""
    if address.startswith("ray://"):
        target = address.removeprefix("ray://").split("/", 1)[0]
    else:
        from ray._private.services import canonicalize_bootstrap_address  # how ray.init reads it

        target = canonicalize_bootstrap_address(address)
        if target is None:
            return  # ray.init says why (no cluster found for auto)
    host, _, port = target.rpartition(":")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except (OSError, ValueError) as e:
        raise ConnectionError(
            f"--ray {address}: no Ray cluster answers at {target} ({e}): start one (ray start --head on its "
            "first machine, ray start --address HEAD:6379 on the others) or check the address"
        ) from None


def run_task(fn: Callable[..., T], args: tuple, policy: Shipment | None, expected: dict[str, str]) -> tuple[T, dict]:
    """The body of every task: ``fn(policy, *args)`` on this node, and where and how long it ran."""
    import ray

    check_build(expected)
    t0 = time.perf_counter()
    value = fn(None if policy is None else load_shipment(policy), *args)
    where = {"node": ray.get_runtime_context().get_node_id(), "ip": ray.util.get_node_ip_address()}
    return value, {**where, "wall_s": time.perf_counter() - t0}


def reduced_episodes(
    policy: Policy,
    reduce: Callable[[list[Episode]], T],
    task: str,
    episodes: int,
    seed: int,
    first: int,
    num_threads: int,
    config: dict | None,
    params: dict | None,
) -> T:
    """One chunk of ``rollouts.chunk_results``, on a node."""
    return reduce(run_episodes(policy, task, episodes, seed, first, num_threads, config, params))


# --------------------------------------------------------------------------------------------
# The executor
# --------------------------------------------------------------------------------------------


class RayExecutor:
    """Runs chunks as tasks on the Ray cluster at ``address`` (module doc); ``chunk``: episodes
    per task. Connects on first use (unless this process is connected already) and disconnects
    on ``close``, if it connected."""

    def __init__(self, address: str, chunk: int = EPISODE_CHUNK) -> None:
        if not address:
            raise ValueError("--ray needs an address: auto, HOST:PORT or ray://HOST:PORT")
        if chunk < 1:
            raise ValueError(f"--ray-chunk must be >= 1 episode (got {chunk})")
        self.address, self.chunk = address, chunk
        self.runs: list[dict[str, Any]] = []
        self.nodes: dict[str, dict[str, Any]] = {}
        self.connected_here = False
        self._ray: Any = None
        self._task: Any = None  # ray.remote(run_task), exported once
        self._shipped: dict[str, Any] = {}

    def __enter__(self) -> RayExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def connect(self) -> Any:
        """Ray, connected to the cluster; ``ConnectionError`` if nothing answers at the address
        (``ray.init`` alone would wait for minutes)."""
        if self._ray is None:
            ray = require_ray()
            if not ray.is_initialized():
                check_reachable(self.address)
                ray.init(address=self.address, log_to_driver=False)
                self.connected_here = True
            elif ":" in self.address and "://" not in self.address:
                here = ray.get_runtime_context().gcs_address
                if here != self.address:
                    raise ValueError(f"--ray {self.address}: this process is connected to the Ray cluster at {here}")
            self._ray = ray
        return self._ray

    def close(self) -> None:
        if self.connected_here and self._ray is not None:
            self._ray.shutdown()
        self._ray, self.connected_here, self._task, self._shipped = None, False, None, {}

    def slots(self, num_cpus: int) -> int:
        """Tasks of ``num_cpus`` CPUs the cluster's live nodes can run at once; ``ValueError``
        if no node has that many CPUs (a task would wait for ever)."""
        cpus = [n.get("Resources", {}).get("CPU", 0.0) for n in self.connect().nodes() if n.get("Alive")]
        if not cpus or max(cpus) < num_cpus:
            largest = max(cpus, default=0.0)
            raise ValueError(
                f"--num-threads {num_cpus}: each task takes one CPU per thread, and no node of the cluster has "
                f"{num_cpus} CPUs (the largest has {largest:g}): pass --num-threads {max(int(largest), 1)}"
            )
        return sum(int(c // num_cpus) for c in cpus)

    def map(
        self,
        fn: Callable[..., T],
        calls: Sequence[tuple[tuple, dict[str, Any]]],
        policy: Policy | None = None,
        num_cpus: int = 1,
        progress: Any | None = None,
        what: dict[str, Any] | None = None,
    ) -> Iterator[T]:
        """``fn(policy, *args)`` for each ``(args, label)`` of ``calls``, as Ray tasks of
        ``num_cpus`` CPUs each, yielded in order. ``fn`` (module-level) and ``args`` travel
        pickled; ``policy`` is loaded again on the node (``load_shipment``). The first tasks
        start now, before the first result is asked for. ``label`` (say, the chunk's first
        episode and size) and the node that ran it go into ``record()``, under ``what``."""
        ray = self.connect()
        window = WINDOW * self.slots(num_cpus)
        ref = None
        if policy is not None:
            s = shipment(policy)
            ref = self._shipped.get(s.digest)
            if ref is None:
                ref = self._shipped[s.digest] = ray.put(s)
        run = {**(what or {}), "chunks": []}
        self.runs.append(run)
        if self._task is None:
            self._task = ray.remote(run_task)
        remote = self._task.options(num_cpus=num_cpus, max_retries=MAX_RETRIES, retry_exceptions=False)
        if progress is not None:
            progress.unit = "chunk"
            progress.reset(total=len(calls))
        results = self._ordered(ray, remote, fn, calls, ref, run, window, progress)
        next(results)  # the first window of tasks is out
        return results

    def _ordered(
        self,
        ray: Any,
        remote: Any,
        fn: Callable[..., T],
        calls: Sequence[tuple[tuple, dict[str, Any]]],
        policy: Any,
        run: dict[str, Any],
        window: int,
        progress: Any | None,
    ) -> Iterator[Any]:
        todo = iter(calls)
        out: collections.deque[tuple[Any, dict[str, Any]]] = collections.deque()

        def submit() -> None:
            while len(out) < window:
                args, label = next(todo, (None, None))
                if args is None:
                    return
                out.append((remote.remote(fn, args, policy, build()), label))

        try:
            submit()
            yield None
            while out:
                ref, label = out[0]
                while not ray.wait([ref], timeout=POLL_S)[0]:
                    pass
                value, where = self._result(ray, ref, run.get("policy"), label)
                out.popleft()
                submit()
                node = self.nodes.setdefault(where["node"], {"ip": where["ip"], "chunks": 0})
                node["chunks"] += 1
                run["chunks"].append({**label, **where})
                if progress is not None:
                    progress.update(1)
                yield value
        finally:
            for ref, _ in out:  # Ctrl-C, an error, or a caller that stopped early
                ray.cancel(ref, force=True)

    @staticmethod
    def _result(ray: Any, ref: Any, policy: str | None, label: dict[str, Any]) -> tuple[Any, dict[str, Any]]:
        try:
            return ray.get(ref)
        except ray.exceptions.RayTaskError as e:  # the task's own error: raised as itself
            cause = e.cause
            if isinstance(cause, Exception):
                raise cause from None
            raise
        except ray.exceptions.RayError as e:
            raise ClusterError(
                f"the chunk {label} of {policy or 'a task'} failed on the Ray cluster after {MAX_RETRIES} retries: {e}"
            ) from e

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
    ) -> Iterator[T]:
        """``rollouts.chunk_results`` on the cluster: a task per chunk of ``chunk`` episodes
        (default: this executor's)."""
        size = self.chunk if chunk is None else chunk
        if episodes < 1:
            raise ValueError(f"episodes must be >= 1 (got {episodes})")
        if size < 1:
            raise ValueError(f"chunk must be >= 1 rider (got {size})")
        calls = [
            ((reduce, task, n, seed, start, num_threads, config, params), {"first": start, "episodes": n})
            for start in range(first, first + episodes, size)
            for n in [min(size, first + episodes - start)]
        ]
        what = {"policy": policy.name, "task": task, "seed": seed, "config": config or {}, "params": params or {}}
        return self.map(reduced_episodes, calls, policy, num_threads, progress, what)

    def record(self) -> dict[str, Any]:
        """Where every chunk ran (module doc), for the command's manifest."""
        return {
            "address": self.address,
            "episodes_per_task": self.chunk,
            "max_retries": MAX_RETRIES,
            "build": build(),
            "nodes": self.nodes,
            "runs": self.runs,
        }


# --------------------------------------------------------------------------------------------
# Command lines
# --------------------------------------------------------------------------------------------


def ray_address(text: str) -> str:
    """An argparse type: ``auto``, ``HOST:PORT`` or ``ray://HOST:PORT`` (a port in 1–65535); a
    malformed address is refused before any work (an address where nothing answers is refused
    when the command connects)."""
    host_port = text.removeprefix("ray://")
    host, _, port = host_port.rpartition(":")
    if text == "auto" or (host and not any(c.isspace() or c == "/" for c in host) and port.isdigit()
                          and 1 <= int(port) <= 65535):  # fmt: skip
        return text
    raise argparse.ArgumentTypeError(f"expected auto, HOST:PORT or ray://HOST:PORT, got {text!r}")


def add_ray_args(ap: argparse.ArgumentParser) -> None:
    """``--ray ADDRESS`` and ``--ray-chunk N``, the same for every command."""
    ap.add_argument(
        "--ray",
        type=ray_address,
        metavar="ADDRESS",
        help="run the episodes as tasks on a Ray cluster: auto (the one this machine joined with ray start), "
        "HOST:PORT or ray://HOST:PORT; every node needs the same unirider wheel",
    )
    ap.add_argument(
        "--ray-chunk",
        type=int_at_least(1),
        default=EPISODE_CHUNK,
        metavar="N",
        help=f"episodes per Ray task (default {EPISODE_CHUNK}, the local run's batches: an agent's episodes are then "
        "the local ones bit for bit; a baseline's are at any N)",
    )


def from_args(args: argparse.Namespace) -> RayExecutor | None:
    """The executor of ``--ray`` (None without it: the command runs here)."""
    return None if args.ray is None else RayExecutor(args.ray, args.ray_chunk)
