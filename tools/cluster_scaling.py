"""The evaluation on a Ray cluster, measured on this machine: the per-task overhead of
``unirider.evaluation.cluster`` and episodes per second against nodes.

    python -m tools.cluster_scaling                          # a few minutes
    python -m tools.cluster_scaling --repeats 5 --json cluster.json

It starts its own Ray cluster on 127.0.0.1 (``ray.cluster_utils.Cluster``, nodes of one CPU
each; ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0`` keeps every node and the driver on the loopback
address, so nothing leaves the machine), this process its driver, and measures:

- **overhead**: a task that does nothing, through ``RayExecutor.map`` (pickling, scheduling,
  the build check, the record, in-order taking): the first call on a node that has just
  started (its worker process starts and imports unirider), then on two warm nodes the latency
  of a call of one task and the time per task of a call of ``--tasks`` tasks (what the driver
  sustains when the tasks overlap), with the CPU seconds of every process;
- **episodes per second** of the evaluation's chunks (``rollouts.chunk_results`` with the
  evaluation's own reduction, ``metrics.chunk_metrics``) for the trim LQR (``--lqr-episodes``
  10 s episodes, ``--lqr-chunk`` a task) and the planner (``--mpc-episodes`` 5 s episodes,
  ``--mpc-chunk`` a task): here on one thread without Ray, on one node and on two, in turn,
  round after round (a change of the machine's load meets them alike), the worker node taken
  away before each round and added again (its workers warmed by a small call) for the two
  nodes. Round 0 warms up (workers start, import unirider, build the batches) and is left
  out; the median and [min, max] of ``--repeats`` rounds, and of the ratios of two rounds' rates
  taken round by round (the load of one round meets both).

This machine has 2 cores shared with other work, so two nodes of one CPU are its ceiling and
the spread of the repeats is part of the result.
"""

from __future__ import annotations

import argparse
import functools
import os
import statistics
import sys
import time
from typing import Any

os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"  # before Ray is imported: loopback only


def nothing(policy: Any, *args: Any) -> None:
    """The task of the overhead measurement."""
    return None


def spread(samples: list[float]) -> dict[str, Any]:
    return {"median": statistics.median(samples), "min": min(samples), "max": max(samples), "samples": samples}


def cpu_seconds() -> float:
    """CPU seconds used so far by this process and every process under it (the nodes'
    GCS, raylets and workers, which this process started)."""
    import psutil  # a dependency of Ray's

    total = 0.0
    me = psutil.Process()
    for proc in [me, *me.children(recursive=True)]:
        try:
            t = proc.cpu_times()
        except psutil.NoSuchProcess:
            continue
        total += t.user + t.system
    return total


def episodes_per_s(policy: str, episodes: int, config: dict, chunk: int, executor: Any) -> tuple[float, float]:
    """(episodes per second, CPU seconds per episode) of ``episodes`` episodes in chunks of
    ``chunk``, here (``executor`` None, one thread) or on the cluster (one thread per task;
    the CPU of every Ray process included)."""
    from unirider.evaluation.metrics import chunk_metrics
    from unirider.evaluation.policies import baseline
    from unirider.evaluation.rollouts import chunk_results

    reduce = functools.partial(chunk_metrics, None)
    t0, c0 = time.perf_counter(), cpu_seconds()
    rows = [r for c in chunk_results(reduce, baseline(policy), "ride", episodes, num_threads=1, config=config,
                                     chunk=chunk, executor=executor) for r in c]  # fmt: skip
    assert len(rows) == episodes
    return episodes / (time.perf_counter() - t0), (cpu_seconds() - c0) / episodes


def overhead(executor: Any, tasks: int, repeats: int) -> dict[str, Any]:
    def one_call(n: int) -> tuple[float, float]:
        """(seconds, CPU seconds of every process) per task of a call of ``n`` tasks."""
        t0, c0 = time.perf_counter(), cpu_seconds()
        assert list(executor.map(nothing, [((), {})] * n)) == [None] * n
        return (time.perf_counter() - t0) / n, (cpu_seconds() - c0) / n

    one_call(4)  # warm-up: the workers start
    many = [one_call(tasks) for _ in range(repeats)]
    return {
        "latency_s": spread([one_call(1)[0] for _ in range(max(20, repeats))]),
        "per_task_s": spread([t for t, _ in many]),
        "cpu_per_task_s": spread([c for _, c in many]),
        "tasks": tasks,
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(prog="python -m tools.cluster_scaling", description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3, help="rounds of every configuration, after one warm-up round")
    ap.add_argument("--tasks", type=int, default=200, help="tasks of one call of the throughput measurement")
    ap.add_argument("--lqr-episodes", type=int, default=256)
    ap.add_argument("--lqr-chunk", type=int, default=16)
    ap.add_argument("--mpc-episodes", type=int, default=8)
    ap.add_argument("--mpc-chunk", type=int, default=1)
    ap.add_argument("--json", help="also write the numbers here")
    ap.add_argument("--table", metavar="JSON", help="print the table of an earlier run's --json, measuring nothing")
    args = ap.parse_args(argv)
    if args.table:
        import json

        result = json.loads(open(args.table).read())
        print(table(result))
        return result

    import ray
    import unirider
    from ray.cluster_utils import Cluster
    from unirider.evaluation.cluster import RayExecutor

    # The nodes' workers import unirider from where this process does (a checkout's envs/ too).
    here = str(os.path.dirname(os.path.dirname(os.path.abspath(unirider.__file__))))
    os.environ["PYTHONPATH"] = os.pathsep.join(filter(None, [here, os.environ.get("PYTHONPATH")]))
    workloads = {
        "trim_lqr": (args.lqr_episodes, {"time_limit": 10.0}, args.lqr_chunk),
        "mpc": (args.mpc_episodes, {"time_limit": 5.0}, args.mpc_chunk),
    }
    wheres = ("local, 1 thread", "1 node", "2 nodes")
    samples: dict[str, dict[str, list[tuple[float, float]]]] = {name: {w: [] for w in wheres} for name in workloads}
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
    try:
        ray.init(address=cluster.address, log_to_driver=False)
        t0 = time.perf_counter()
        assert list(RayExecutor(cluster.address).map(nothing, [((), {})])) == [None]
        cold = time.perf_counter() - t0
        worker = None
        # Every configuration in turn, round after round, so that a change of the machine's
        # load meets them alike; round 0 warms up (workers start, import, build the batches).
        for round_ in range(args.repeats + 1):
            if worker is not None:
                cluster.remove_node(worker)
            for name, (n, cfg, chunk) in workloads.items():
                samples[name][wheres[0]].append(episodes_per_s(name, n, cfg, chunk, None))
                one_node = RayExecutor(cluster.address, chunk=chunk)
                samples[name][wheres[1]].append(episodes_per_s(name, n, cfg, chunk, one_node))
            worker = cluster.add_node(num_cpus=1)
            cluster.wait_for_nodes()
            for name, (n, cfg, chunk) in workloads.items():
                executor = RayExecutor(cluster.address, chunk=chunk)
                episodes_per_s(name, 2 * chunk, cfg, chunk, executor)  # the new node's workers warm
                samples[name][wheres[2]].append(episodes_per_s(name, n, cfg, chunk, executor))
            print(f"round {round_}: " + ", ".join(f"{k} {v[w][-1][0]:.1f}" for k, v in samples.items() for w in wheres),
                  file=sys.stderr, flush=True)  # fmt: skip
        overheads = {"cold_start_s": cold, **overhead(RayExecutor(cluster.address), args.tasks, args.repeats)}
    finally:
        ray.shutdown()
        cluster.shutdown()
    result: dict[str, Any] = {
        "cpus": os.cpu_count(),
        "load_average": os.getloadavg(),
        "workloads": {k: {"episodes": n, "config": c, "chunk": ch} for k, (n, c, ch) in workloads.items()},
        "episodes_per_s": {k: {w: spread([r for r, _ in v[w][1:]]) for w in wheres} for k, v in samples.items()},
        "cpu_s_per_episode": {k: {w: spread([c for _, c in v[w][1:]]) for w in wheres} for k, v in samples.items()},
        "overhead": overheads,
    }
    print(table(result))
    if args.json:
        from unirider.evaluation.outputs import write_json

        write_json(args.json, result)
    return result


def table(result: dict[str, Any]) -> str:
    ratios: dict[str, dict[str, Any]] = {}
    lines = ["| policy | episodes × length, per task | where | episodes/s: median [min, max] "
             "| CPU ms per episode, every process: median [min, max] |", "|---|---|---|---|---|"]  # fmt: skip
    for name, rows in result["episodes_per_s"].items():
        w = result["workloads"][name]
        one, two = rows["1 node"]["samples"], rows["2 nodes"]["samples"]
        ratios[name] = spread([b / a for a, b in zip(one, two, strict=True)])
        ratios[f"{name} local"] = spread([b / a for a, b in zip(rows["local, 1 thread"]["samples"], two, strict=True)])
        for where, r in rows.items():
            c = {k: 1e3 * v for k, v in result["cpu_s_per_episode"][name][where].items() if k != "samples"}
            lines.append(
                f"| {name} | {w['episodes']} × {w['config']['time_limit']:g} s, {w['chunk']} | {where} | "
                f"{r['median']:.1f} [{r['min']:.1f}, {r['max']:.1f}] | "
                f"{c['median']:.0f} [{c['min']:.0f}, {c['max']:.0f}] |"
            )
    lines.append("")
    for name in result["episodes_per_s"]:
        r, q = ratios[name], ratios[f"{name} local"]
        lines.append(
            f"{name}: 2 nodes / 1 node, round by round: {r['median']:.2f} [{r['min']:.2f}, {r['max']:.2f}]; "
            f"2 nodes / local: {q['median']:.2f} [{q['min']:.2f}, {q['max']:.2f}]"
        )
    o = result["overhead"]
    lat, per = o["latency_s"], o["per_task_s"]
    lines += [
        "",
        f"the first call on a node just started: {o['cold_start_s']:.2f} s; "
        f"per-task overhead (2 nodes): a call of one task {1e3 * lat['median']:.2f} ms "
        f"[{1e3 * lat['min']:.2f}, {1e3 * lat['max']:.2f}]; {o['tasks']} tasks in one call "
        f"{1e3 * per['median']:.2f} ms a task [{1e3 * per['min']:.2f}, {1e3 * per['max']:.2f}], "
        f"{1e3 * o['cpu_per_task_s']['median']:.2f} ms of CPU a task (every process) "
        f"[{1e3 * o['cpu_per_task_s']['min']:.2f}, {1e3 * o['cpu_per_task_s']['max']:.2f}]",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    main(sys.argv[1:])
