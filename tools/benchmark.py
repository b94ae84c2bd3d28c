"""Throughput of the rider environment: env-steps/s and physics steps/s.

For N riders and 1 or 2 threads, through the raw native batch, the Gymnasium VectorEnv, the
SB3 VecEnv and the single Env, with uniformly random actions in [-s, s]³ (``--action-scale`` s,
default 0.1: episodes of ~40 steps; s = 1, an untrained policy's torques, ends episodes within
~5 steps, so resets weigh more and next-step autoreset turns 1 step in 5 into a reset-only
step). Reference ratios from the same run: Gymnasium's CartPole-v1 SyncVectorEnv × 64 and,
when MuJoCo is installed, InvertedDoublePendulum-v5 through ``gymnasium.make_vec``.

    python -m tools.benchmark                         # the full table (a few minutes at most)
    python -m tools.benchmark --sizes 1 64 --threads 2 --seconds 0.5 --json out.json
    python -m tools.benchmark --sizes 64 --threads 2 --sampling      # + RLlib against SB3 sampling
    python -m tools.benchmark --sizes 64 1024 --apis raw raw-bodies --body-grids 0.1,10 0.05,5 0.025,2.5

The APIs of one size and thread count are measured in turn, ``--repeats`` times (default 5 of
``--seconds`` 0.5 s each), and each reports the median: a change of the machine's load meets
them alike. Every size and thread count measured with both the raw batch and the SB3 VecEnv gets the ratio
of their env-steps/s (the SB3 VecEnv's per-rider info dicts are filled only when read, so the
ratio is the cost of the VecEnv protocol itself).

``--sampling``: env-steps/s of collecting PPO rollouts with a policy network in the loop (64 × 64,
one torch thread): Ray RLlib's env runners (``unirider-rllib``'s PPO configuration, 1 and 2
runners of 8 riders each on a local Ray of 2 CPUs, ``synchronous_parallel_sample`` of a
4000-step train batch, as PPO's training step does) against SB3's
``collect_rollouts`` on ``training.train``'s VecEnv (8 and 16 riders, VecMonitor + VecNormalize).
The median of ``--sampling-repeats`` batches after one warm-up batch.

``raw-scalar`` is the raw batch stepping one rider at a time (``Batch.lanes = False``) where
``raw`` takes them four at a time through SIMD lanes (AVX2; the same results bit for bit): each
size and thread count measured with both gets their ratio (``lanes_over_scalar``).

``raw-bodies`` is the raw batch whose riders draw a new body every episode (``config={"bodies":
BODIES}``, issue 10's example ranges on the default 5 cm × 5 kg grid), measured in turn with
``raw``'s one body; its grid is prepared once before the rows (``bodies_prepare_s``, not in them).
``--body-grids`` measures the grid's trade-off, each grid in a fresh process (cold caches):
bodies, trim tables, preparation time, the memory the batch holds and the N = 64 throughput.

``--c-reference``: issue 21's ratio. The sympy-generated, CSE'd C code of the bare RK4
(``tools/c_reference``, compiled now with ``cc -O3 -march=native`` into a temporary directory)
steps one rider from the 4 rad/s trim under its trim torques (starting again every 100 steps,
0.2 s, so that it stays there) on one thread; in turn with it, the raw batch of
``C_REFERENCE_RIDERS`` riders on one thread, in lanes and one rider at a time, everything
included (pedal rule, saddle quantities, reward, resets; sub-steps/s = env-steps/s × sub-steps
per step, as ``cargo bench -p unirider --bench env -- batch_substeps`` counts them). Each rate is
the median of ``--repeats`` measurements of ``--seconds``; the two ratios batch / C follow.

    python -m tools.benchmark --c-reference --sizes 1 64 1024 16384 --threads 1 2 --apis raw raw-scalar --no-reference
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as a script (python tools/benchmark.py): the checkout's root on the path
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gymnasium as gym
import numpy as np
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


def stepper_raw(n: int, threads: int, lanes: bool = True) -> Callable[[int], None]:
    b = Batch(n, "ride", seed=0, num_threads=threads)
    b.lanes = lanes
    b.reset()
    acts = random_actions(n)
    return lambda k: b.step(acts[k % len(acts)])


def stepper_raw_scalar(n: int, threads: int) -> Callable[[int], None]:
    """The raw batch stepping one rider at a time (``Batch.lanes = False``)."""
    return stepper_raw(n, threads, lanes=False)


#: The randomized bodies of the ``raw-bodies`` rows (issue 10's example ranges, default grid).
BODIES = {"height": [1.5, 1.9], "mass": [45, 95]}


def stepper_raw_bodies(n: int, threads: int) -> Callable[[int], None]:
    b = Batch(n, "ride", seed=0, num_threads=threads, config={"bodies": BODIES})
    b.reset()
    acts = random_actions(n)
    return lambda k: b.step(acts[k % len(acts)])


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


def stepper_vector(n: int, threads: int) -> Callable[[int], None]:
    env = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", num_threads=threads)
    env.reset(seed=0)
    acts = random_actions(n)
    return lambda k: env.step(acts[k % len(acts)])


def stepper_sb3(n: int, threads: int) -> Callable[[int], None]:
    from unirider.sb3 import make_vec_env

    venv = make_vec_env(n, seed=0, num_threads=threads)
    venv.reset()
    acts = random_actions(n)
    return lambda k: venv.step(acts[k % len(acts)])


def bench_interleaved(apis: list[str], n: int, threads: int, seconds: float, repeats: int) -> dict[str, dict[str, Any]]:
    """Each API's env-steps/s, measured ``repeats`` times in turn (raw, vector, sb3, raw, …) so
    that a change of the machine's load meets them alike; the median of the repeats."""
    makers = {
        "raw": stepper_raw,
        "raw-scalar": stepper_raw_scalar,
        "raw-bodies": stepper_raw_bodies,
        "vector": stepper_vector,
        "sb3": stepper_sb3,
    }
    steps = {api: makers[api](n, threads) for api in apis}
    samples: dict[str, list[float]] = {api: [] for api in apis}
    for _ in range(repeats):
        for api in apis:
            samples[api].append(measure(steps[api], n, seconds)["env_steps_per_s"])
    return {api: {"env_steps_per_s": float(np.median(v)), "samples": v} for api, v in samples.items()}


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


SAMPLING_STEPS = 4000
SAMPLING_RIDERS_PER_RUNNER = 8


def bench_sb3_sampling(num_envs: int, repeats: int) -> dict[str, Any]:
    """SB3 PPO's rollout collection (policy forward passes included) on training.train's VecEnv."""
    import torch
    from stable_baselines3 import PPO

    from training.train import TrainConfig, make_vec_env, wrap

    torch.set_num_threads(1)
    cfg = TrainConfig(num_envs=num_envs, num_threads=2, n_steps=SAMPLING_STEPS // num_envs).resolved()
    venv = wrap(make_vec_env(cfg), cfg)
    model = PPO("MlpPolicy", venv, n_steps=cfg.n_steps, batch_size=cfg.n_steps * num_envs, seed=0, device="cpu",
                policy_kwargs={"net_arch": list(cfg.net_arch)})  # fmt: skip
    _, callback = model._setup_learn(10**9, None)
    callback.on_training_start(locals(), globals())
    rates = []
    for k in range(repeats + 1):
        t0 = time.perf_counter()
        model.collect_rollouts(model.env, callback, model.rollout_buffer, n_rollout_steps=cfg.n_steps)
        if k:  # the first batch warms up
            rates.append(cfg.n_steps * num_envs / (time.perf_counter() - t0))
    venv.close()
    return {
        "api": f"SB3 PPO collect_rollouts, {num_envs} riders",
        "env_steps_per_s": float(np.median(rates)),
        "samples": rates,
    }


def bench_rllib_sampling(num_env_runners: int, repeats: int) -> dict[str, Any]:
    """RLlib's env runners collecting PPO's train batch, as its training step does."""
    import ray
    from ray.rllib.execution.rollout_ops import synchronous_parallel_sample
    from unirider import rllib
    from unirider.evaluation import train_rllib

    cfg = train_rllib.RLlibConfig(num_env_runners=num_env_runners, envs_per_runner=SAMPLING_RIDERS_PER_RUNNER,
                            train_batch_size=SAMPLING_STEPS).resolved()  # fmt: skip
    started = not ray.is_initialized()
    if started:
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    algo = train_rllib.ppo_config(cfg, rllib.register()).build_algo()
    try:
        rates = []
        for k in range(repeats + 1):
            t0 = time.perf_counter()
            episodes = synchronous_parallel_sample(worker_set=algo.env_runner_group, max_env_steps=SAMPLING_STEPS,
                                                   _uses_new_env_runners=True)  # fmt: skip
            steps = sum(len(e) for e in episodes)
            if k:
                rates.append(steps / (time.perf_counter() - t0))
    finally:
        algo.stop()
        if started:
            ray.shutdown()
    return {
        "api": f"RLlib env runners: {num_env_runners} × {SAMPLING_RIDERS_PER_RUNNER} riders",
        "env_steps_per_s": float(np.median(rates)),
        "samples": rates,
    }


#: Riders of the batch measured against the C reference (as the criterion bench ``batch_substeps``).
C_REFERENCE_RIDERS = 256
#: The C reference's run: RK4 steps before it starts again from the trim (0.2 s at 2 ms).
C_REFERENCE_RESTART = 100


def bench_c_reference(seconds: float, repeats: int) -> dict[str, Any]:
    """RK4 steps/s of the C reference's bare RK4 and RK4 sub-steps/s of the batch (lanes and
    scalar), one thread each, measured in turn ``repeats`` times; medians and the ratios."""
    from tools.c_reference.build import CReference, body_parameters

    ref = CReference()
    model = unirider.Model()
    p = body_parameters(model.params)
    trim = unirider.control.trim(4.0, 0.0)
    dt = Batch(1, "ride", seed=0).config["physics_dt"]
    args = (p, trim["q"], trim["qd"], trim["tau"], dt)
    steps = C_REFERENCE_RESTART
    while ref.bench(*args, steps, C_REFERENCE_RESTART) < seconds / 4:  # calibrate: about `seconds` a run
        steps *= 2
    steps *= 4
    n = C_REFERENCE_RIDERS
    batches = {"lanes": stepper_raw(n, 1, lanes=True), "scalar": stepper_raw(n, 1, lanes=False)}
    substeps = Batch(1, "ride", seed=0).substeps
    samples: dict[str, list[float]] = {"c_rk4_steps_per_s": [], "lanes": [], "scalar": []}
    for _ in range(repeats):
        samples["c_rk4_steps_per_s"].append(steps / ref.bench(*args, steps, C_REFERENCE_RESTART))
        for path, step in batches.items():
            samples[path].append(measure(step, n, seconds)["env_steps_per_s"] * substeps)
    median = {k: float(np.median(v)) for k, v in samples.items()}
    result = {
        "compile": ref.command,
        "riders": n,
        "threads": 1,
        "dt": dt,
        "c_rk4_steps_per_s": median["c_rk4_steps_per_s"],
        "lanes_substeps_per_s": median["lanes"],
        "scalar_substeps_per_s": median["scalar"],
        "lanes_over_c": median["lanes"] / median["c_rk4_steps_per_s"],
        "scalar_over_c": median["scalar"] / median["c_rk4_steps_per_s"],
        "samples": samples,
        "load_average": list(os.getloadavg()),
    }
    print(f"\nC reference (sympy, CSE'd; {ref.command.split(' -o ')[0]}), one thread, median of {repeats}, in turn:")
    print(f"  C bare RK4                     {result['c_rk4_steps_per_s']:>12,.0f} RK4 steps/s")
    for path in ("lanes", "scalar"):
        print(f"  batch {path:>6}, N={n}, everything {result[f'{path}_substeps_per_s']:>10,.0f} RK4 sub-steps/s  "
              f"= {result[f'{path}_over_c']:.2f}× the C")  # fmt: skip
    print(f"  load average {' '.join(f'{v:.2f}' for v in result['load_average'])}", flush=True)
    return result


def bodies_raw_ratios(runs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """A new body every episode over one body, env-steps/s, for every (N, threads) with both."""
    raw = {(r["num_envs"], r["threads"]): r["env_steps_per_s"] for r in runs if r["api"] == "raw"}
    return [
        {
            "num_envs": r["num_envs"],
            "threads": r["threads"],
            "bodies_over_raw": r["env_steps_per_s"] / raw[(r["num_envs"], r["threads"])],
        }
        for r in runs
        if r["api"] == "raw-bodies" and (r["num_envs"], r["threads"]) in raw
    ]


def lanes_ratios(runs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The raw batch in SIMD lanes over the raw batch one rider at a time, env-steps/s."""
    scalar = {(r["num_envs"], r["threads"]): r["env_steps_per_s"] for r in runs if r["api"] == "raw-scalar"}
    return [
        {
            "num_envs": r["num_envs"],
            "threads": r["threads"],
            "lanes_over_scalar": r["env_steps_per_s"] / scalar[(r["num_envs"], r["threads"])],
        }
        for r in runs
        if r["api"] == "raw" and (r["num_envs"], r["threads"]) in scalar
    ]


def sb3_raw_ratios(runs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """SB3 VecEnv env-steps/s over the raw batch's, for every (N, threads) measured with both."""
    raw = {(r["num_envs"], r["threads"]): r["env_steps_per_s"] for r in runs if r["api"] == "raw"}
    return [
        {
            "num_envs": r["num_envs"],
            "threads": r["threads"],
            "sb3_over_raw": r["env_steps_per_s"] / raw[(r["num_envs"], r["threads"])],
        }
        for r in runs
        if r["api"] == "sb3" and (r["num_envs"], r["threads"]) in raw
    ]


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(
        prog="python -m tools.benchmark", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 64, 1024, 16384], help="numbers of riders N")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="thread counts")
    ap.add_argument("--apis", nargs="+", default=["raw", "raw-scalar", "raw-bodies", "vector", "sb3"],
                    choices=["raw", "raw-scalar", "raw-bodies", "vector", "sb3"])  # fmt: skip
    ap.add_argument("--body-grids", nargs="*", default=[], metavar="HSTEP,MSTEP",
                    help="body grids (height step m, mass step kg) whose trade-off to measure")  # fmt: skip
    ap.add_argument("--seconds", type=float, default=0.5, help="measuring time per configuration and repeat")
    ap.add_argument(
        "--repeats", type=int, default=5, help="interleaved measurements per configuration (their median is reported)"
    )
    ap.add_argument("--action-scale", type=float, default=0.1, help="actions uniform in [-s, s]^3")
    ap.add_argument("--no-reference", action="store_true", help="skip CartPole / MuJoCo references")
    ap.add_argument(
        "--sampling", action="store_true", help="also RLlib env runners (1, 2) against SB3 rollout collection"
    )
    ap.add_argument("--sampling-repeats", type=int, default=5, help="batches measured per sampling configuration")
    ap.add_argument(
        "--c-reference", action="store_true", help="also the batch's RK4 sub-steps/s against the generated C's bare RK4"
    )
    ap.add_argument("--json", type=Path, default=Path("results/benchmark.json"), help="where to write the results")
    ap.add_argument("--overwrite", action="store_true", help="replace an earlier run's --json file")
    args = ap.parse_args(argv)
    if args.json.exists() and not args.overwrite:
        ap.error(f"{args.json} holds an earlier run: pass another --json, or --overwrite to replace it")
    return args


def rate_row(api: str, n: int, threads: int, r: dict[str, float], substeps: int) -> dict[str, Any]:
    """One measured configuration, with its physics rate and cost per rider-step, printed."""
    row = {"api": api, "num_envs": n, "threads": threads, **r}
    row["physics_steps_per_s"] = row["env_steps_per_s"] * substeps
    row["us_per_rider_step_per_thread"] = 1e6 * threads / row["env_steps_per_s"]
    print(
        f"{api:>14} N={n:>6} threads={threads}  {row['env_steps_per_s']:>11,.0f} env-steps/s  "
        f"{row['physics_steps_per_s']:>12,.0f} physics/s  "
        f"{row['us_per_rider_step_per_thread']:6.1f} µs·thread/rider-step",
        flush=True,
    )
    return row


def bench_references(seconds: float) -> dict[str, Any]:
    references: dict[str, Any] = {}
    for name, env_id in (
        ("CartPole-v1 sync x64", "CartPole-v1"),
        ("InvertedDoublePendulum-v5 x64", "InvertedDoublePendulum-v5"),
    ):
        r = bench_reference(env_id, 64, seconds)
        if r is not None:
            references[name] = r
            print(f"{name:>30}  {r['env_steps_per_s']:>11,.0f} env-steps/s", flush=True)
    return references


def print_scaling(runs: list[dict[str, Any]]) -> None:
    """The lane and scalar paths side by side per N and thread count (where both were measured)."""
    rate = {(r["api"], r["num_envs"], r["threads"]): r["env_steps_per_s"] for r in runs}
    ratios = lanes_ratios(runs)
    if not ratios:
        return
    print("\n| N | threads | raw-scalar env-steps/s | raw (lanes) env-steps/s | lanes / scalar |")
    print("|---:|---:|---:|---:|---:|")
    for r in ratios:
        n, t = r["num_envs"], r["threads"]
        scalar, lanes = rate["raw-scalar", n, t], rate["raw", n, t]
        print(f"| {n} | {t} | {scalar:,.0f} | {lanes:,.0f} | {r['lanes_over_scalar']:.2f}× |")


def print_tables(runs: list[dict[str, Any]], references: dict[str, Any], grids: list[dict[str, Any]]) -> None:
    print("\n| API | N | threads | env-steps/s | physics steps/s | µs·thread per rider-step |")
    print("|---|---:|---:|---:|---:|---:|")
    for r in runs:
        print(
            f"| {r['api']} | {r['num_envs']} | {r['threads']} | {r['env_steps_per_s']:,.0f} | "
            f"{r['physics_steps_per_s']:,.0f} | {r['us_per_rider_step_per_thread']:.1f} |"
        )
    for r in lanes_ratios(runs):
        print(f"lanes / scalar N={r['num_envs']}, {r['threads']} threads: {r['lanes_over_scalar']:.2f}×")
    print_scaling(runs)
    sb3_64 = [r for r in runs if r["api"] == "sb3" and r["num_envs"] == 64]
    for name, ref in references.items():
        for r in sb3_64:
            ratio = r["env_steps_per_s"] / ref["env_steps_per_s"]
            print(f"SB3 VecEnv N=64, {r['threads']} threads / {name}: {ratio:.2f}×")
    for q in sb3_raw_ratios(runs):
        print(f"SB3 VecEnv / raw batch, N={q['num_envs']}, {q['threads']} threads: {q['sb3_over_raw']:.2f}×")
    for q in bodies_raw_ratios(runs):
        print(
            f"a new body every episode / one body, N={q['num_envs']}, {q['threads']} threads: "
            f"{q['bodies_over_raw']:.2f}×"
        )
    if grids:
        print(
            "\n| grid (m × kg) | bodies | trim tables | preparation (s, 1 thread) | memory held (MB) "
            "| env-steps/s, N = 64 |"
        )
        print("|---|---:|---:|---:|---:|---:|")
        for g in grids:
            print(
                f"| {g['height_step']} × {g['mass_step']} | {g['bodies']} | {g['trim_tables']} "
                f"| {g['prepare_s']:.1f} | {g['memory_mb']:.0f} | {g['env_steps_per_s']:,.0f} |"
            )


def bench_sampling(repeats: int) -> list[dict[str, Any]]:
    """SB3's rollout collection (8 and 16 riders) against RLlib's env runners (1 and 2)."""
    print(f"\nSampling PPO rollouts ({SAMPLING_STEPS} env steps per batch, median of {repeats}):", flush=True)
    sampling: list[dict[str, Any]] = []
    for n in (SAMPLING_RIDERS_PER_RUNNER, 2 * SAMPLING_RIDERS_PER_RUNNER):
        sampling.append(bench_sb3_sampling(n, repeats))
        print(f"  {sampling[-1]['api']:>40}  {sampling[-1]['env_steps_per_s']:>9,.0f} env-steps/s", flush=True)
    for k in (1, 2):
        sampling.append(bench_rllib_sampling(k, repeats))
        print(f"  {sampling[-1]['api']:>40}  {sampling[-1]['env_steps_per_s']:>9,.0f} env-steps/s", flush=True)
    base = sampling[0]["env_steps_per_s"]
    print("\n| sampler | env-steps/s | / SB3 with 8 riders |\n|---|---:|---:|")
    for r in sampling:
        print(f"| {r['api']} | {r['env_steps_per_s']:,.0f} | {r['env_steps_per_s'] / base:.2f}× |")
    return sampling


def main(argv: list[str] | None = None) -> dict[str, Any]:
    args = parse_args(argv)
    from unirider.evaluation.outputs import OutInUseError, locked

    try:
        with locked(args.json):  # held for the run: a second benchmark into the same --json is refused
            return run(args)
    except OutInUseError as e:
        raise SystemExit(f"error: {e}") from None


def run(args: argparse.Namespace) -> dict[str, Any]:
    """The benchmark of ``main``'s arguments, its --json held."""
    global ACTION_SCALE
    ACTION_SCALE = args.action_scale

    substeps = Batch(1, "ride", seed=0).substeps
    bodies_prepare_s = None
    if "raw-bodies" in args.apis:
        t0 = time.perf_counter()
        Batch(1, "ride", seed=0, num_threads=max(args.threads), config={"bodies": BODIES})
        bodies_prepare_s = time.perf_counter() - t0
        print(f"bodies grid prepared in {bodies_prepare_s:.1f} s ({max(args.threads)} threads)", flush=True)
    runs = [
        rate_row(api, n, threads, r, substeps)
        for n in args.sizes
        for threads in args.threads
        for api, r in bench_interleaved(args.apis, n, threads, args.seconds, args.repeats).items()
    ]
    runs.append(rate_row("single Env", 1, 1, bench_single(args.seconds), substeps))
    grids = [
        bench_body_grid(*(float(v) for v in spec.split(",")), args.seconds * args.repeats) for spec in args.body_grids
    ]
    references = {} if args.no_reference else bench_references(args.seconds)
    print_tables(runs, references, grids)
    sampling = bench_sampling(args.sampling_repeats) if args.sampling else []
    c_reference = bench_c_reference(args.seconds, args.repeats) if args.c_reference else None
    result = {
        "unirider": unirider.__version__,
        "machine": {"platform": platform.platform(), "python": platform.python_version(), "cpus": os.cpu_count()},
        "substeps_per_control_step": substeps,
        "actions": f"uniform random in [-{ACTION_SCALE}, {ACTION_SCALE}]^3",
        "runs": runs,
        "references": references,
        "sb3_over_raw": sb3_raw_ratios(runs),
        "lanes_over_scalar": lanes_ratios(runs),
        "bodies": BODIES,
        "bodies_prepare_s": bodies_prepare_s,
        "bodies_over_raw": bodies_raw_ratios(runs),
        "body_grids": grids,
        "sampling": sampling,
        "c_reference": c_reference,
    }
    from unirider.evaluation.outputs import write_json

    args.json.parent.mkdir(parents=True, exist_ok=True)
    write_json(args.json, result)  # atomically
    print(f"\nwrote {args.json}")
    return result


if __name__ == "__main__":
    main()
