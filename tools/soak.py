"""Soak test: memory and throughput over a long run (not a CI test; ``--quick`` is a smoke run).

    python -m tools.soak --steps 10000000 --out soak.json
    python -m tools.soak --quick

Three phases, each sampling the resident set size (``VmRSS`` of ``/proc/self/status``):

1. ``steps``: ``--steps`` env-steps of uniformly random actions in [-1, 1]³ through the SB3
   VecEnv (``unirider.sb3.make_vec_env``; ``--api vector`` or ``batch`` for the Gymnasium
   VectorEnv or the raw native batch), RSS every ``--sample-every`` env-steps.
2. ``cycles``: ``--cycles`` times, create a batch, an SB3 VecEnv and a Gymnasium VectorEnv,
   reset and step each a few times, close and drop them (threads and buffers must go with them).
3. ``cache``: ``--cache-sets`` batches with as many different parameter sets
   (``params={"m_b": 60 + 0.01 i}``) and the in-batch trim LQR, so that the process-wide trim and
   controller caches see a new key each time (they must stay bounded).

Prints one row per phase (RSS at start, peak and end, the growth over the second half and over
the last quarter of the phase, the rate) and writes every sample as JSON to ``--out``, atomically
(a temporary file, then a rename; an existing file is refused unless ``--overwrite``).
``--max-growth-mb`` makes the exit status 1 when a phase grows more than that over its last
quarter (past warm-up: the caches fill up to their budget, 144 MiB in all, which takes about 225
of the cache phase's parameter sets, then stay flat). Ctrl-C stops the run early and still
reports (and writes) what was measured, marked ``"interrupted": true``.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import json
import os
import platform
import secrets
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

QUICK = {"steps": 20_000, "num_envs": 16, "sample_every": 2_000, "cycles": 6, "cache_sets": 3}
DEFAULTS = {"steps": 1_000_000, "num_envs": 64, "sample_every": 100_000, "cycles": 200, "cache_sets": 300}


def rss_mb() -> float | None:
    """Resident set size of this process in MiB (Linux ``/proc``; None elsewhere)."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


@dataclass
class Phase:
    """RSS samples of one phase: (work done, RSS MiB, seconds since the phase began)."""

    name: str
    unit: str
    started: float = field(default_factory=time.perf_counter)
    samples: list[tuple[int, float | None, float]] = field(default_factory=list)
    done: int = 0
    interrupted: bool = False

    def sample(self, done: int) -> None:
        self.done = done
        self.samples.append((done, rss_mb(), time.perf_counter() - self.started))

    def summary(self) -> dict[str, Any]:
        rss = [r for _, r, _ in self.samples if r is not None]
        seconds = self.samples[-1][2] if self.samples else 0.0
        out: dict[str, Any] = {
            "unit": self.unit,
            "done": self.done,
            "seconds": round(seconds, 3),
            "rate_per_s": round(self.done / seconds, 1) if seconds > 0 else None,
            "interrupted": self.interrupted,
            "rss_start_mb": None,
            "rss_peak_mb": None,
            "rss_end_mb": None,
            "growth_second_half_mb": None,
            "growth_last_quarter_mb": None,
        }
        if rss:
            out.update(
                rss_start_mb=round(rss[0], 1),
                rss_peak_mb=round(max(rss), 1),
                rss_end_mb=round(rss[-1], 1),
                growth_second_half_mb=round(rss[-1] - rss[len(rss) // 2], 1),
                growth_last_quarter_mb=round(rss[-1] - rss[(3 * len(rss)) // 4], 1),
            )
        out["samples"] = [[d, None if r is None else round(r, 2), round(t, 3)] for d, r, t in self.samples]
        return out


def make_stepper(
    api: str, num_envs: int, num_threads: int, seed: int
) -> tuple[Callable[[np.ndarray], None], Callable[[], None]]:
    """(step(actions), close()) for `num_envs` riders through the chosen API, already reset."""
    if api == "sb3":
        from unirider.sb3 import make_vec_env

        venv = make_vec_env(num_envs, "ride", seed=seed, num_threads=num_threads)
        venv.reset()
        return venv.step, venv.close
    if api == "vector":
        import gymnasium as gym
        import unirider

        env = gym.make_vec(
            unirider.ENV_ID, num_envs=num_envs, vectorization_mode="vector_entry_point", num_threads=num_threads
        )
        env.reset(seed=seed)
        return env.step, env.close
    from unirider._core import Batch

    batch = Batch(num_envs, "ride", seed=seed, num_threads=num_threads, autoreset="same_step")
    batch.reset()
    return batch.step, lambda: None


def phase_steps(args: argparse.Namespace, phase: Phase) -> None:
    rng = np.random.default_rng(args.seed)
    step, close = make_stepper(args.api, args.num_envs, args.num_threads, args.seed)
    try:
        phase.started = time.perf_counter()  # the rate leaves out imports and construction
        phase.sample(0)
        done, next_sample = 0, args.sample_every
        while done < args.steps:
            step(rng.uniform(-1.0, 1.0, (args.num_envs, 3)).astype(np.float32))
            done += args.num_envs
            phase.done = done
            if done >= next_sample:
                phase.sample(done)
                next_sample += args.sample_every
        if phase.samples[-1][0] != done:
            phase.sample(done)
    finally:
        close()


def phase_cycles(args: argparse.Namespace, phase: Phase) -> None:
    import gymnasium as gym
    import unirider
    from unirider._core import Batch

    try:
        from unirider.sb3 import make_vec_env
    except ImportError:  # SB3 is optional: cycle the other two
        make_vec_env = None
    rng = np.random.default_rng(args.seed)
    n = min(args.num_envs, 16)
    phase.sample(0)
    every = max(1, args.cycles // 20)
    for i in range(args.cycles):
        b = Batch(n, "ride", seed=i, num_threads=args.num_threads)
        b.reset()
        for _ in range(3):
            b.step(rng.uniform(-1, 1, (n, 3)))
        del b
        if make_vec_env is not None:
            venv = make_vec_env(n, "ride", seed=i, num_threads=args.num_threads)
            venv.reset()
            for _ in range(3):
                venv.step(rng.uniform(-1, 1, (n, 3)).astype(np.float32))
            venv.close()
            del venv
        env = gym.make_vec(
            unirider.ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", num_threads=args.num_threads
        )
        env.reset(seed=i)
        for _ in range(3):
            env.step(rng.uniform(-1, 1, (n, 3)))
        env.close()
        del env
        if (i + 1) % every == 0 or i + 1 == args.cycles:
            gc.collect()
            phase.sample(i + 1)


def phase_cache(args: argparse.Namespace, phase: Phase) -> None:
    from unirider._core import Batch

    phase.sample(0)
    every = max(1, args.cache_sets // 30)
    for i in range(args.cache_sets):
        b = Batch(
            4,
            "ride",
            seed=i,
            num_threads=args.num_threads,
            params={"m_b": 60.0 + 0.01 * i},
            config={"controller": "trim_lqr"},
        )
        b.reset()
        b.step(np.zeros((4, 3)))
        del b
        if (i + 1) % every == 0 or i + 1 == args.cache_sets:
            gc.collect()
            phase.sample(i + 1)


PHASES: list[tuple[str, str, Callable[[argparse.Namespace, Phase], None]]] = [
    ("steps", "env-steps", phase_steps),
    ("cycles", "cycles", phase_cycles),
    ("cache", "parameter sets", phase_cache),
]


def table(summaries: dict[str, dict[str, Any]]) -> str:
    def fmt(v: Any) -> str:
        return "–" if v is None else (f"{v:,.1f}" if isinstance(v, float) else f"{v:,}")

    header = ["phase", "done", "RSS start", "peak", "end", "growth 2nd half", "last quarter", "seconds", "rate /s"]
    rows = [header]
    for name, s in summaries.items():
        rows.append(
            [
                name + (" (interrupted)" if s["interrupted"] else ""),
                f"{s['done']:,} {s['unit']}",
                fmt(s["rss_start_mb"]),
                fmt(s["rss_peak_mb"]),
                fmt(s["rss_end_mb"]),
                fmt(s["growth_second_half_mb"]),
                fmt(s["growth_last_quarter_mb"]),
                fmt(s["seconds"]),
                fmt(s["rate_per_s"]),
            ]
        )
    widths = [max(len(r[i]) for r in rows) for i in range(len(header))]
    lines = [
        "  ".join(c.ljust(w) if i < 2 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths, strict=True)))
        for r in rows
    ]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines) + "\n(RSS in MiB)"


def write_json(path: Path, obj: Any, overwrite: bool) -> None:
    """Writes through a temporary file beside `path`: a rename (``os.replace``) with
    `overwrite`, else a hard link, which fails rather than replace a file that appeared since."""
    path.parent.mkdir(parents=True, exist_ok=True)
    # Created as open() creates a file, under the umask (mkstemp's are 0600: nobody else could read it).
    tmp = str(path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"))
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            json.dump(obj, f, indent=1)
            f.write("\n")
            f.flush()
            os.fsync(f.fileno())
        if overwrite:
            os.replace(tmp, path)
        else:
            os.link(tmp, path)  # FileExistsError if it exists
            os.unlink(tmp)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m tools.soak", description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, help=f"env-steps of the steps phase (default {DEFAULTS['steps']:,})")
    p.add_argument("--num-envs", type=int, help=f"riders (default {DEFAULTS['num_envs']})")
    p.add_argument("--num-threads", type=int, default=1, help="native threads (default 1; 0 = every core)")
    p.add_argument("--api", choices=["sb3", "vector", "batch"], default="sb3", help="what the steps phase drives")
    p.add_argument(
        "--sample-every", type=int, help=f"env-steps between RSS samples (default {DEFAULTS['sample_every']:,})"
    )
    p.add_argument("--cycles", type=int, help=f"create/destroy cycles (default {DEFAULTS['cycles']})")
    p.add_argument(
        "--cache-sets", type=int, help=f"parameter sets for the cache phase (default {DEFAULTS['cache_sets']})"
    )
    p.add_argument("--phases", default="steps,cycles,cache", help="comma-separated subset of steps,cycles,cache")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--quick",
        action="store_true",
        help="a smoke run of every phase (seconds): " + ", ".join(f"{k}={v}" for k, v in QUICK.items()),
    )
    p.add_argument("--out", type=Path, help="JSON of every sample (not written without it)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    p.add_argument(
        "--max-growth-mb", type=float, help="exit 1 if a phase's RSS grows more than this over its last quarter"
    )
    args = p.parse_args(argv)
    for key, value in (QUICK if args.quick else DEFAULTS).items():
        if getattr(args, key) is None:
            setattr(args, key, value)
    for key in ("steps", "num_envs", "sample_every"):
        if getattr(args, key) < 1:
            p.error(f"--{key.replace('_', '-')} must be >= 1")
    for key in ("cycles", "cache_sets", "num_threads"):
        if getattr(args, key) < 0:
            p.error(f"--{key.replace('_', '-')} must be >= 0")
    names = [n.strip() for n in args.phases.split(",") if n.strip()]
    unknown = set(names) - {name for name, _, _ in PHASES}
    if unknown or not names:
        p.error(f"--phases: unknown or empty {sorted(unknown)} (use steps, cycles, cache)")
    args.phases = names
    if args.out is not None and args.out.exists() and not args.overwrite:
        p.error(f"{args.out} exists: pass --overwrite to replace it")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    import unirider
    from unirider.evaluation.outputs import OutInUseError, locked

    # --out is held for the run: a second soak into it meanwhile is refused.
    try:
        with locked(args.out) if args.out is not None else contextlib.nullcontext():
            return run_phases(args, unirider)
    except OutInUseError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


def run_phases(args: argparse.Namespace, unirider: Any) -> int:
    """``main``'s phases, the report and its checks."""
    began = time.perf_counter()
    summaries: dict[str, dict[str, Any]] = {}
    interrupted = False
    for name, unit, run in PHASES:
        if name not in args.phases:
            continue
        phase = Phase(name, unit)
        print(f"{name}: ...", flush=True)
        try:
            run(args, phase)
        except KeyboardInterrupt:
            phase.interrupted = interrupted = True
        if not phase.samples or phase.samples[-1][0] != phase.done or phase.interrupted:
            phase.sample(phase.done)
        summaries[name] = phase.summary()
        if interrupted:
            break
    print(table(summaries), flush=True)
    report = {
        "started": datetime.now(UTC).isoformat(timespec="seconds"),
        "wall_s": round(time.perf_counter() - began, 2),
        "interrupted": interrupted,
        "args": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()},
        "versions": {
            "unirider": unirider.__version__,
            "python": platform.python_version(),
            "numpy": np.__version__,
            "platform": platform.platform(),
            "cpus": os.cpu_count(),
        },
        "phases": summaries,
    }
    if args.out is not None:
        try:
            write_json(args.out, report, args.overwrite)
        except FileExistsError:
            print(f"error: {args.out} appeared during the run: not replaced (pass --overwrite)", file=sys.stderr)
            return 2
        print(f"wrote {args.out}")
    if args.max_growth_mb is not None:
        over = {
            n: s["growth_last_quarter_mb"]
            for n, s in summaries.items()
            if s["growth_last_quarter_mb"] is not None and s["growth_last_quarter_mb"] > args.max_growth_mb
        }
        if over:
            print(f"RSS grew more than {args.max_growth_mb} MiB over the last quarter of: {over}", file=sys.stderr)
            return 1
    return 130 if interrupted else 0


if __name__ == "__main__":
    sys.exit(main())
