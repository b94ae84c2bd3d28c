"""Throughput of the rider environment: env-steps/s and physics steps/s.

For N riders and 1 or 2 threads, through the raw native batch, the Gymnasium VectorEnv, the
SB3 VecEnv and the single Env, with uniformly random actions in [-s, s]³ (``--action-scale`` s,
default 0.1: episodes of ~40 steps; s = 1, an untrained policy's torques, ends episodes within
~5 steps, so resets weigh more and next-step autoreset turns 1 step in 5 into a reset-only step). Reference ratios from the same run: Gymnasium's CartPole-v1 SyncVectorEnv × 64
and, when MuJoCo is installed, InvertedDoublePendulum-v5 through ``gymnasium.make_vec``.

    python training/benchmark.py                         # the full table (a few minutes at most)
    python training/benchmark.py --sizes 1 64 --threads 2 --seconds 0.5 --json out.json
    python training/benchmark.py --sizes 64 1024 --apis raw raw-bodies --body-grids 0.1,10 0.05,5 0.025,2.5

``raw-bodies`` is the raw batch whose riders draw a new body every episode (``config={"bodies":
BODIES}``, the issue's example ranges on the default 5 cm × 5 kg grid), against ``raw``'s one
body; the grid is prepared once before its first row (``bodies_prepare_s``, not in the rows).
``--body-grids`` measures the grid trade-off, each grid in a fresh process (cold caches): bodies,
trim tables, preparation time, the memory the batch holds and the N = 64 throughput.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from typing import Any, Callable

import numpy as np

import gymnasium as gym
import unirider
from unirider import ENV_ID
from unirider._core import Batch


def measure(step: Callable[[int], None], num_envs: int, seconds: float, min_steps: int = 3) -> dict[str, float]:
    """Calls step(k) for k = 0, 1, … for about `seconds` (after a short warm-up)."""
    for k in range(2):
        step(k)
    steps, start = 0, time.perf_counter()
    while True:
        step(steps)
        steps += 1
        elapsed = time.perf_counter() - start
        if elapsed >= seconds and steps >= min_steps:
            break
    return {"batch_steps": steps, "seconds": elapsed, "env_steps_per_s": steps * num_envs / elapsed}


ACTION_SCALE = 0.1


def random_actions(num_envs: int, count: int = 8, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [rng.uniform(-ACTION_SCALE, ACTION_SCALE, (num_envs, 3)).astype(np.float32) for _ in range(count)]


#: The randomized bodies of the ``raw-bodies`` rows (issue 10's example ranges, default grid).
BODIES = {"height": [1.5, 1.9], "mass": [45, 95]}


def bench_raw(n: int, threads: int, seconds: float, config: dict | None = None) -> dict[str, float]:
    b = Batch(n, "ride", seed=0, num_threads=threads, config=config)
    b.reset()
    acts = random_actions(n)
    return measure(lambda k: b.step(acts[k % len(acts)]), n, seconds)


def bench_raw_bodies(n: int, threads: int, seconds: float) -> dict[str, float]:
    return bench_raw(n, threads, seconds, {"bodies": BODIES})


GRID_PROBE = """
import json, os, sys, time
import numpy as np
from unirider._core import Batch
hstep, mstep, seconds = float(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3])
def resident_mb():  # the process's resident memory now (Linux), in MB
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
base = resident_mb()
bodies = {**json.loads(sys.argv[4]), "height_step": hstep, "mass_step": mstep}
t0 = time.perf_counter()
b = Batch(64, "ride", seed=0, num_threads=1, config={"bodies": bodies})
prepare = time.perf_counter() - t0
rss = resident_mb() - base
b.reset()
rng = np.random.default_rng(0)
acts = [rng.uniform(-0.1, 0.1, (64, 3)) for _ in range(8)]
steps, t0 = 0, time.perf_counter()
while time.perf_counter() - t0 < seconds:
    b.step(acts[steps % 8])
    steps += 1
count = lambda lo, hi, step: int(np.floor((hi - lo) / step + 1e-9)) + 1
n_bodies = count(*bodies["height"], hstep) * count(*bodies["mass"], mstep)
c = b.config
speeds = count(c["speed_min"], c["speed_max"], c["speed_step"])
print(json.dumps({"height_step": hstep, "mass_step": mstep, "bodies": n_bodies,
                  "trim_tables": n_bodies * speeds, "prepare_s": prepare, "memory_mb": rss,
                  "env_steps_per_s": 64 * steps / (time.perf_counter() - t0)}))
"""


def bench_body_grid(height_step: float, mass_step: float, seconds: float) -> dict[str, float]:
    """One body grid in a fresh process: its preparation from cold caches, then N = 64, 1 thread."""
    import subprocess

    args = [sys.executable, "-c", GRID_PROBE, str(height_step), str(mass_step), str(seconds), json.dumps(BODIES)]
    done = subprocess.run(args, check=True, capture_output=True, text=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def bench_vector(n: int, threads: int, seconds: float) -> dict[str, float]:
    env = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", num_threads=threads)
    env.reset(seed=0)
    acts = random_actions(n)
    return measure(lambda k: env.step(acts[k % len(acts)]), n, seconds)


def bench_sb3(n: int, threads: int, seconds: float) -> dict[str, float]:
    from unirider.sb3 import make_vec_env

    venv = make_vec_env(n, seed=0, num_threads=threads)
    venv.reset()
    acts = random_actions(n)
    return measure(lambda k: venv.step(acts[k % len(acts)]), n, seconds)


def bench_single(seconds: float) -> dict[str, float]:
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    acts = [a[0] for a in random_actions(1, 64)]

    def step(k: int) -> None:
        _, _, terminated, truncated, _ = env.step(acts[k % len(acts)])
        if terminated or truncated:
            env.reset()

    return measure(step, 1, seconds)


def bench_reference(env_id: str, n: int, seconds: float) -> dict[str, float] | None:
    try:
        env = gym.make_vec(env_id, num_envs=n, vectorization_mode="sync")
    except Exception as e:  # noqa: BLE001 - the reference is optional (MuJoCo)
        print(f"  ({env_id} unavailable: {type(e).__name__}: {e})", file=sys.stderr)
        return None
    env.reset(seed=0)
    env.action_space.seed(0)
    acts = [env.action_space.sample() for _ in range(8)]
    return measure(lambda k: env.step(acts[k % len(acts)]), n, seconds)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 64, 1024, 16384], help="numbers of riders N")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="thread counts")
    ap.add_argument("--apis", nargs="+", default=["raw", "raw-bodies", "vector", "sb3"],
                    choices=["raw", "raw-bodies", "vector", "sb3"])  # fmt: skip
    ap.add_argument("--body-grids", nargs="*", default=[], metavar="HSTEP,MSTEP",
                    help="body grids (height step m, mass step kg) whose trade-off to measure")  # fmt: skip
    ap.add_argument("--seconds", type=float, default=1.0, help="measuring time per configuration")
    ap.add_argument("--action-scale", type=float, default=0.1, help="actions uniform in [-s, s]^3")
    ap.add_argument("--no-reference", action="store_true", help="skip CartPole / MuJoCo references")
    ap.add_argument("--json", default="benchmark.json", help="where to write the results")
    args = ap.parse_args(argv)
    global ACTION_SCALE
    ACTION_SCALE = args.action_scale

    substeps = Batch(1, "ride", seed=0).substeps
    runs: list[dict[str, Any]] = []
    benches = {"raw": bench_raw, "raw-bodies": bench_raw_bodies, "vector": bench_vector, "sb3": bench_sb3}
    bodies_prepare_s = None
    if "raw-bodies" in args.apis:
        t0 = time.perf_counter()
        Batch(1, "ride", seed=0, num_threads=max(args.threads), config={"bodies": BODIES})
        bodies_prepare_s = time.perf_counter() - t0
        print(f"bodies grid prepared in {bodies_prepare_s:.1f} s ({max(args.threads)} threads)", flush=True)

    def record(api: str, n: int, threads: int, r: dict[str, float]) -> None:
        row = {"api": api, "num_envs": n, "threads": threads, **r}
        row["physics_steps_per_s"] = row["env_steps_per_s"] * substeps
        row["us_per_rider_step_per_thread"] = 1e6 * threads / row["env_steps_per_s"]
        runs.append(row)
        print(
            f"{api:>14} N={n:>6} threads={threads}  {row['env_steps_per_s']:>11,.0f} env-steps/s  "
            f"{row['physics_steps_per_s']:>12,.0f} physics/s  {row['us_per_rider_step_per_thread']:6.1f} µs·thread/rider-step",
            flush=True,
        )

    for n in args.sizes:
        for threads in args.threads:
            for api in args.apis:
                record(api, n, threads, benches[api](n, threads, args.seconds))
    record("single Env", 1, 1, bench_single(args.seconds))
    grids = []
    for spec in args.body_grids:
        hstep, mstep = (float(v) for v in spec.split(","))
        g = bench_body_grid(hstep, mstep, args.seconds)
        grids.append(g)
        print(
            f"grid {hstep} m × {mstep} kg: {g['bodies']} bodies, {g['trim_tables']} trim tables, prepared in "
            f"{g['prepare_s']:.1f} s, +{g['memory_mb']:.0f} MB, {g['env_steps_per_s']:,.0f} env-steps/s at N=64",
            flush=True,
        )
    references: dict[str, Any] = {}
    if not args.no_reference:
        for name, env_id in (("CartPole-v1 sync x64", "CartPole-v1"), ("InvertedDoublePendulum-v5 x64", "InvertedDoublePendulum-v5")):
            r = bench_reference(env_id, 64, args.seconds)
            if r is not None:
                references[name] = r
                print(f"{name:>30}  {r['env_steps_per_s']:>11,.0f} env-steps/s", flush=True)

    print("\n| API | N | threads | env-steps/s | physics steps/s | µs·thread per rider-step |")
    print("|---|---:|---:|---:|---:|---:|")
    for r in runs:
        print(
            f"| {r['api']} | {r['num_envs']} | {r['threads']} | {r['env_steps_per_s']:,.0f} | "
            f"{r['physics_steps_per_s']:,.0f} | {r['us_per_rider_step_per_thread']:.1f} |"
        )
    for r in runs:
        if r["api"] == "raw-bodies":
            fixed = [f for f in runs if f["api"] == "raw" and f["num_envs"] == r["num_envs"] and f["threads"] == r["threads"]]
            for f in fixed:
                print(f"raw-bodies / raw, N={r['num_envs']}, {r['threads']} threads: {r['env_steps_per_s'] / f['env_steps_per_s']:.2f}×")
    if grids:
        print("\n| grid (m × kg) | bodies | trim tables | preparation (s, 1 thread) | memory held (MB) | env-steps/s, N = 64 |")
        print("|---|---:|---:|---:|---:|---:|")
        for g in grids:
            print(f"| {g['height_step']} × {g['mass_step']} | {g['bodies']} | {g['trim_tables']} | {g['prepare_s']:.1f} | "
                  f"{g['memory_mb']:.0f} | {g['env_steps_per_s']:,.0f} |")  # fmt: skip
    sb3_64 = [r for r in runs if r["api"] == "sb3" and r["num_envs"] == 64]
    for name, ref in references.items():
        for r in sb3_64:
            print(f"SB3 VecEnv N=64, {r['threads']} threads / {name}: {r['env_steps_per_s'] / ref['env_steps_per_s']:.2f}×")

    result = {
        "unirider": unirider.__version__,
        "machine": {"platform": platform.platform(), "python": platform.python_version(), "cpus": os.cpu_count()},
        "substeps_per_control_step": substeps,
        "actions": f"uniform random in [-{ACTION_SCALE}, {ACTION_SCALE}]^3",
        "runs": runs,
        "bodies": BODIES,
        "bodies_prepare_s": bodies_prepare_s,
        "body_grids": grids,
        "references": references,
    }
    with open(args.json, "w") as f:
        json.dump(result, f, indent=2)
    print(f"\nwrote {args.json}")
    return result


if __name__ == "__main__":
    main()
