"""Training one policy on every task of the suite: ``python -m training.train --task suite``.

The riders of the run are a :class:`unirider.sb3.MixtureVecEnv`: one native batch per task of
the suite (``balance``, ``ride``, ``push``, ``track``, ``cruise``), each with its own preset,
stepped together, so every PPO update sees every task. The share of riders per task is the
run's ``mixture`` (weights; the riders are split by the largest remainder).

**Bodies.** Every task but ``cruise`` draws its riders' bodies from :data:`TRAINING_BODIES`:
the supported range (1.20–2.00 m, 25–145 kg) on a 9 × 9 grid that shares no height and no mass
with the suite's held-out 6 × 6 grid (``unirider.evaluation.ceiling.SUITE_BODIES``), so no
training rider has a held-out body. ``cruise`` rides the default body, as the suite tests it
(``DEFAULT_BODY_TASKS``: its start orbits do not exist for every body at every cadence). The
observation holds no body (``observe_body`` is off): the suite rides every policy on the
environment's default observation, so a policy that needed its body observed could not be
ridden there.

**Validation.** The evaluation callback rides ``eval_episodes`` episodes of each task from the
validation stream, on the training configuration of that task (never the test stream or the
held-out bodies), and keeps the model of the best mean success over the tasks (success as the
suite counts it: survival, and on ``track`` following the reference).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from unirider.evaluation.ceiling import DEFAULT_BODY_TASKS, SUITE_TASKS, success_column
from unirider.evaluation.metrics import evaluate_policy
from unirider.evaluation.streams import VALIDATION_SEED

#: The name of the mixture as a ``--task``.
SUITE = "suite"
#: The training bodies: 1.20, 1.30, …, 2.00 m × 25, 40, …, 145 kg (the held-out grid is
#: 1.15 + 0.19 k m × 20 + 26 k kg: no height or mass in common).
TRAINING_BODIES: dict[str, Any] = {"height": [1.2, 2.0], "mass": [25.0, 145.0], "height_step": 0.1, "mass_step": 15.0}
#: Equal shares, where no mixture is given.
EQUAL = {task: 1.0 for task in SUITE_TASKS}

#: The success rate of a summary, per task: its column's mean (``survived`` or ``tracked``).
RATE = {"survived": "survival_rate", "tracked": "tracking_rate"}


def riders(mixture: Mapping[str, float], num_envs: int) -> dict[str, int]:
    """Riders per task: ``num_envs`` split in proportion to the weights by the largest
    remainder (ties to the earlier task of ``SUITE_TASKS``); ``ValueError`` on an unknown
    task, a weight that is not a positive finite number, or fewer riders than tasks."""
    unknown = sorted(set(mixture) - set(SUITE_TASKS))
    if unknown:
        raise ValueError(f"mixture: unknown tasks {unknown} (use {', '.join(SUITE_TASKS)})")
    weights = {t: mixture[t] for t in SUITE_TASKS if t in mixture}
    for t, w in weights.items():
        if not (isinstance(w, (int, float)) and not isinstance(w, bool) and 0 < w < float("inf")):
            raise ValueError(f"mixture: the weight of {t} must be a positive finite number, got {w!r}")
    if not weights:
        raise ValueError("mixture: no task")
    if num_envs < len(weights):
        raise ValueError(f"mixture: {num_envs} riders cannot ride {len(weights)} tasks (at least one each)")
    total = sum(weights.values())
    exact = {t: num_envs * w / total for t, w in weights.items()}
    counts = {t: max(1, int(x)) for t, x in exact.items()}
    order = sorted(weights, key=lambda t: (-(exact[t] - int(exact[t])), SUITE_TASKS.index(t)))
    k = 0
    while sum(counts.values()) < num_envs:
        counts[order[k % len(order)]] += 1
        k += 1
    while sum(counts.values()) > num_envs:  # the max(1, …) took riders: give them back
        t = max((t for t in counts if counts[t] > 1), key=lambda t: counts[t] - exact[t])
        counts[t] -= 1
    return counts


def task_config(task: str, overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The training configuration of ``task``: the training bodies (not on ``cruise``), then
    the run's overrides of that task (``env_config[task]``)."""
    base = {} if task in DEFAULT_BODY_TASKS else {"bodies": dict(TRAINING_BODIES)}
    return {**base, **dict((overrides or {}).get(task, {}))}


def check_overrides(env_config: Mapping[str, Any], mixture: Mapping[str, float]) -> None:
    """``env_config`` of a suite run maps tasks of the mixture to their overrides."""
    if not isinstance(env_config, Mapping):
        raise ValueError(f"env_config of the suite must map tasks to overrides, got {env_config!r}")
    unknown = sorted(set(env_config) - set(mixture))
    if unknown:
        raise ValueError(
            f"env_config of the suite maps tasks to their overrides: {unknown} are not tasks of the mixture "
            f"({', '.join(t for t in SUITE_TASKS if t in mixture)})"
        )
    for task, value in env_config.items():
        if not isinstance(value, Mapping):
            raise ValueError(f"env_config[{task!r}] must be a JSON object of overrides, got {value!r}")


def make_vec_env(
    mixture: Mapping[str, float],
    num_envs: int,
    seed: int,
    num_threads: int,
    env_config: Mapping[str, Any] | None = None,
):
    """The mixture's riders as one SB3 VecEnv (rider i of the run seeded ``seed + i``)."""
    from unirider.sb3 import MixtureVecEnv
    from unirider.sb3 import make_vec_env as native

    parts = [
        native(n, task, num_threads=num_threads, config=task_config(task, env_config), full_info=False)
        for task, n in riders(mixture, num_envs).items()
    ]
    venv = MixtureVecEnv(parts)
    venv.seed(seed)
    return venv


def effective_config(venv) -> dict[str, Any]:
    """Each part's task preset with its overrides, as its native batch reports it."""
    return {p.task: p.batch.config for p in venv.parts}


def validate(
    policy,
    mixture: Mapping[str, float],
    episodes: int,
    num_threads: int,
    env_config: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The first ``episodes`` validation episodes of each task of the mixture: per task the
    success rate (``success_<task>``), survival and mean length; and their means over the tasks
    (``mean_success``, ``mean_length_s``)."""
    row: dict[str, Any] = {}
    tasks = [t for t in SUITE_TASKS if t in mixture]
    for task in tasks:
        s, _ = evaluate_policy(
            policy, task, episodes, VALIDATION_SEED, num_threads, config=task_config(task, env_config), progress=False
        )
        row[f"success_{task}"] = s[RATE[success_column(task)]]
        row[f"survival_{task}"] = s["survival_rate"]
        row[f"length_{task}"] = s["mean_length_s"]
    row["mean_success"] = sum(row[f"success_{t}"] for t in tasks) / len(tasks)
    row["mean_length_s"] = sum(row[f"length_{t}"] for t in tasks) / len(tasks)
    return row
