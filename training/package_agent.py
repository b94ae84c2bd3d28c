"""Package a training run as a shipped agent: the folder ``unirider.agents`` loads and
``huggingface_sb3`` pushes to the Hugging Face Hub unchanged.

    python -m training.package_agent runs/ppo-ride-s0 --name ppo-ride
    python -m training.package_agent runs/ppo-ride-residual-trim_lqr-s0 --name ppo-ride-residual-lqr

Evaluates the run's ``best_model.zip`` (``--model``; chosen on the validation stream) on the
first ``--episodes`` episodes of the test stream, then writes ``envs/unirider/agents/<name>/``
(``--out``) as one folder: the model as ``<algo>-unirider-IwaseAstrom-v<N>.zip`` and its
``vec_normalize.pkl`` (the names ``huggingface_sb3`` gives them), the run's ``config.json``
(plus ``env_id`` and the ``command`` that trained it), ``results.json`` (survival, length and
return with their 95 % intervals, and on ``track`` the tracking rate, the task's success in the
suite; in ``huggingface_sb3``'s keys too; and the first ``CHECK_EPISODES`` episodes, with the
first two falls among them and on ``track`` the first ride that survived but left the
reference, one by one, which ``tests/test_shipped_agents.py`` re-runs), the model card
``README.md`` (Hugging Face's YAML front matter: library, tags, model-index) and
``manifest.json`` last. Only runs whose ``env_id`` is the latest version are packaged.

A run of the ``suite`` (``python -m training.train --task suite``, one policy for every task)
is evaluated on every task of the suite, each on its held-out test configuration
(``unirider.evaluation.ceiling.task_config``: the held-out bodies, and pushes of 0–40 N·s):
``results.json`` then holds ``"task": "suite"`` and ``tasks``, per task its configuration,
summary (with its success rate) and check episodes (``task_entries`` reads either layout); the
card gives each task's success and survival and the command that reproduces each.
"""

from __future__ import annotations

import argparse
import datetime
import json
import shlex
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import unirider
from unirider.evaluation.agents import (
    BEST_MODEL,
    CONFIG,
    HUB_NORMALIZER,
    HUB_RESULTS,
    MODEL,
    hub_model_name,
    load_agent,
    normalizer_path,
)
from unirider.evaluation.ceiling import SUCCESS, SUITE_TASKS, success_column, task_config
from unirider.evaluation.metrics import TRACK_SETTLE, TRACK_TOLERANCE, TRACK_WINDOW, column, evaluate_policy
from unirider.evaluation.outputs import WHOLE, claim_out, json_text, staged_run
from unirider.evaluation.policies import canonical
from unirider.evaluation.streams import TEST_SEED, episode_span

from training.mixture import RATE, SUITE

ROOT = Path(__file__).resolve().parents[1]
#: How many test episodes' results ``results.json`` keeps one by one (the test re-runs them):
#: the first ones, and the first two falls.
CHECK_EPISODES = 8


def evaluated_tasks(task: str) -> list[tuple[str, dict[str, Any]]]:
    """The (task, configuration) pairs a run of ``task`` is evaluated on: its own task on its
    preset, or for the ``suite`` every task of the suite on its held-out test configuration."""
    if task == SUITE:
        return [(t, task_config(t)) for t in SUITE_TASKS]
    return [(task, {})]


def task_entries(results: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """task → {config, summary, check} of a ``results.json``, one task or the suite's."""
    if "tasks" in results:
        return results["tasks"]
    return {results["task"]: {"config": {}, "summary": results["summary"], "check": results["check"]}}


def train_command(cfg: dict[str, Any]) -> str:
    """The command line of the shipped recipe that made the run (its defaults are the shipped ones)."""
    parts = ["python -m training.train", f"--algo {cfg['algo']}", f"--task {cfg['task']}"]
    actuator = (cfg.get("env_config") or {}).get("actuator", "direct")
    if actuator != "direct":
        parts.append(f"--actuator {actuator}")
    if cfg.get("residual", "none") != "none":
        parts.append(f"--residual {cfg['residual']}")
    parts.append(f"--seed {cfg['seed']}")
    return " ".join(parts)


def interval(summary: dict[str, Any], key: str, ci: str, scale: float = 1.0, digits: int = 2) -> str:
    lo, hi = summary[ci]
    return f"{summary[key] * scale:.{digits}f} [{lo * scale:.{digits}f}, {hi * scale:.{digits}f}]"


def percent(summary: dict[str, Any], key: str, ci: str) -> str:
    """A rate of the summary as a percentage with its interval: ``96.5 % [93.0, 98.3]``."""
    lo, hi = summary[ci]
    return f"{100 * summary[key]:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]"


#: What the card says of the tracking rate (tasks where the success is more than surviving).
TRACKED_TEXT = (
    f"; tracked: survived and followed the reference throughout (from {TRACK_SETTLE:g} s after each change, "
    f"its ground speed averaged over {TRACK_WINDOW:g} s within {TRACK_TOLERANCE:g} m/s: "
    "`unirider.evaluation.metrics.tracking_lost`), the task's success in the suite"
)


def results_table(summary: dict[str, Any], tracked: bool) -> str:
    """The card's table of results: survival (and the tracking rate where the task's success
    is tracking), mean length and mean return, each with its interval."""
    cells = [percent(summary, "survival_rate", "survival_ci95")]
    head = ["survival"]
    if tracked:
        cells.append(percent(summary, "tracking_rate", "tracking_rate_ci95"))
        head.append("tracked")
    cells += [
        interval(summary, "mean_length_s", "mean_length_s_ci95"),
        interval(summary, "mean_return", "mean_return_ci95", digits=1),
    ]
    head += ["mean length (s)", "mean return"]
    return f"| {' | '.join(head)} |\n|{'---|' * len(head)}\n| {' | '.join(cells)} |\n"


def card(name: str, cfg: dict[str, Any], results: dict[str, Any]) -> str:
    """The model card: Hugging Face's YAML front matter (as ``huggingface_sb3`` writes it), then
    the environment, the command, the results and how to load the agent."""
    if cfg["task"] == SUITE:
        return suite_front_matter(cfg, results) + suite_card_body(name, cfg, results)
    return front_matter(cfg, results) + card_body(name, cfg, results)


def success_rate(task: str, summary: dict[str, Any]) -> tuple[float, list[float]]:
    """The task's success in the suite (survival; on ``track`` following the reference) and its interval."""
    key = RATE[success_column(task)]
    return summary[key], summary["survival_ci95" if key == "survival_rate" else f"{key}_ci95"]


def reproduce_command(name: str, task: str, config: dict[str, Any], episodes: int) -> str:
    """The evaluation that gives the card's figures of ``task``."""
    parts = ["python -m unirider.evaluation", f"--policy agent:{name}", f"--task {task}", f"--episodes {episodes}"]
    if config:
        parts.append(f"--config {shlex.quote(json.dumps(config, separators=(',', ':')))}")
    return " ".join(parts)


def suite_front_matter(cfg: dict[str, Any], results: dict[str, Any]) -> str:
    """The YAML front matter of a suite agent: one model-index result per task, its success."""
    env_id = cfg["env_id"]
    entries = []
    for task, entry in results["tasks"].items():
        rate, (lo, hi) = success_rate(task, entry["summary"])
        entries.append(f"""  - task:
      type: reinforcement-learning
      name: reinforcement-learning
    dataset:
      name: {env_id} (task {task}, held-out bodies)
      type: {env_id}
    metrics:
    - type: success_rate
      value: {rate:.3f}
      name: success (95 % CI {lo:.3f}-{hi:.3f})
      verified: false
""")
    return model_index(cfg, "".join(entries))


def suite_card_body(name: str, cfg: dict[str, Any], results: dict[str, Any]) -> str:
    """The card's text of a suite agent: one policy, every task's success with its interval."""
    env_id = cfg["env_id"]
    head = "| task | success | survival | mean length (s) | mean return |\n|---|---|---|---|---|\n"
    rows, commands = [], []
    for task, entry in results["tasks"].items():
        s = entry["summary"]
        rate, (lo, hi) = success_rate(task, s)
        rows.append(
            f"| `{task}` | {100 * rate:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}] | "
            f"{percent(s, 'survival_rate', 'survival_ci95')} | {interval(s, 'mean_length_s', 'mean_length_s_ci95')} | "
            f"{interval(s, 'mean_return', 'mean_return_ci95', digits=1)} |"
        )
        commands.append(f"Reproduce ({task}): `{reproduce_command(name, task, entry['config'], s['episodes'])}`.")
    mix = ", ".join(f"{t} {w:g}" for t, w in cfg["mixture"].items())
    return f"""
# {name}: one {cfg["algo"].upper()} policy for every task of the suite, **{env_id}**

A trained agent of unirider (a Gymnasium environment of the Iwase-Åström human-unicycle model), made
with [stable-baselines3](https://github.com/DLR-RM/stable-baselines3) by the shipped recipe:

```bash
{cfg["command"]}
```

One policy trained on a mixture of the tasks `balance`, `ride`, `push`, `track` and `cruise`
(riders per task in the weights {mix}), every task but `cruise` on bodies of the training range
(`training.mixture.TRAINING_BODIES`), none of them the held-out bodies below. The observation
is the environment's own (the task's reference speed is in it; the body is not).
({cfg["timesteps_done"]} timesteps, {cfg["num_envs"]} riders, {cfg["wall_s"]:.0f} s of training; every setting in
`config.json`; the model is the run's `{results["model"]}`, chosen on the validation stream of episodes.)

## Results

{results["episodes_text"]} of each task, on the suite's held-out test configuration (bodies of
the whole supported range on a 6 × 6 grid, `cruise` on the default body, pushes of 0–40 N·s:
`unirider.evaluation.ceiling.task_config`), deterministic actions; success as the suite counts it
(survival; on `track` survival while following the reference{TRACKED_TEXT.split("reference", 1)[1]}), rates with their
Wilson 95 % intervals, the means with bootstrap 95 % intervals over the episodes:

{head}{chr(10).join(rows)}

{chr(10).join(commands)}

## Usage

```python
from unirider import agents
from unirider.evaluation.cli import evaluate

policy = agents.load("{name}")        # checks every file against manifest.json
evaluate([policy, "trim_lqr"], task="balance", episodes=50, out=None)
```

With stable-baselines3 alone: `PPO.load("{hub_model_name(cfg["algo"], env_id)}")`, the observations normalised by the
`VecNormalize` in `{HUB_NORMALIZER}`, on any task's environment.
The files are pickles: load them only from a source you trust (`manifest.json` lists their sha256).
"""


def model_index(cfg: dict[str, Any], results_yaml: str) -> str:
    """A card's YAML front matter: library, tags and the model-index holding ``results_yaml``
    (its ``results`` entries, each ``  - task: …``)."""
    env_id = cfg["env_id"]
    return f"""---
library_name: stable-baselines3
tags:
- {env_id}
- deep-reinforcement-learning
- reinforcement-learning
- stable-baselines3
- unirider
model-index:
- name: {cfg["algo"].upper()}
  results:
{results_yaml}---
"""


def front_matter(cfg: dict[str, Any], results: dict[str, Any]) -> str:
    """The card's YAML front matter: library, tags and the model-index of its results."""
    env_id, s = cfg["env_id"], results["summary"]
    return model_index(
        cfg,
        f"""  - task:
      type: reinforcement-learning
      name: reinforcement-learning
    dataset:
      name: {env_id} (task {cfg["task"]})
      type: {env_id}
    metrics:
    - type: mean_reward
      value: {results["mean_reward"]:.2f} +/- {results["std_reward"]:.2f}
      name: mean_reward
      verified: false
    - type: survival_rate
      value: {s["survival_rate"]:.3f}
      name: survival (95 % CI {s["survival_ci95"][0]:.3f}-{s["survival_ci95"][1]:.3f})
      verified: false
{tracking_metric(s) if cfg["task"] in SUCCESS else ""}""",
    )


def tracking_metric(s: dict[str, Any]) -> str:
    """The model-index entry of the tracking rate (tasks whose success is tracking)."""
    lo, hi = s["tracking_rate_ci95"]
    return f"""    - type: tracking_rate
      value: {s["tracking_rate"]:.3f}
      name: tracked (95 % CI {lo:.3f}-{hi:.3f})
      verified: false
"""


def card_body(name: str, cfg: dict[str, Any], results: dict[str, Any]) -> str:
    """The card's text: what the agent is, the command that trained it, its results and its use."""
    env_id, s = cfg["env_id"], results["summary"]
    tracked = cfg["task"] in SUCCESS
    rates = (
        "survival and tracking with their Wilson 95 % intervals"
        if tracked
        else "survival with its Wilson 95 % interval"
    )
    reproduce = f"python -m unirider.evaluation --policy agent:{name} --task {cfg['task']} --episodes {s['episodes']}"
    algo = cfg["algo"].upper()
    residual = canonical(cfg.get("residual", "none"))
    what = (
        f"{algo} from scratch"
        if residual == "none"
        else f"{algo} residual on the in-batch `{residual}` controller (action scale {cfg['action_scale']})"
    )
    actuator = (cfg.get("env_config") or {}).get("actuator", "direct")
    body = f' with muscles (`actuator = "{actuator}"`)' if actuator != "direct" else ""
    on_body = (
        f', on the body with muscles (`gym.make("{env_id}", config={{"actuator": "{actuator}"}})`: the '
        "observation holds the six muscle activations; `unirider.evaluation` rides the agent on them unasked)"
        if actuator != "direct"
        else ""
    )
    on_controller = ""
    if residual != "none":
        controller = cfg["env_effective_config"]["controller"]
        on_controller = (f", the action scaled by {cfg['action_scale']} and added to the in-batch controller's command "
                         f"(`gym.make(\"{env_id}\", controller=\"{controller}\")`)")  # fmt: skip
    return f"""
# {name}: {what} riding **{env_id}**{body}, task `{cfg["task"]}`

A trained agent of unirider (a Gymnasium environment of the Iwase-Åström human-unicycle model), made
with [stable-baselines3](https://github.com/DLR-RM/stable-baselines3) by the shipped recipe:

```bash
{cfg["command"]}
```

({cfg["timesteps_done"]} timesteps, {cfg["num_envs"]} riders, {cfg["wall_s"]:.0f} s of training; every setting in
`config.json`; the model is the run's `{results["model"]}`, chosen on the validation stream of episodes.)

## Results

{results["episodes_text"]}, deterministic actions; {rates}, the means with
bootstrap 95 % intervals over the episodes{TRACKED_TEXT if tracked else ""}:

{results_table(s, tracked)}
Reproduce: `{reproduce}`.

## Usage

```python
from unirider import agents
from unirider.evaluation.cli import evaluate

policy = agents.load("{name}")        # checks every file against manifest.json
evaluate([policy, "{"muscle_lqr" if actuator != "direct" else "trim_lqr"}"], episodes=50, out=None)
```

With stable-baselines3 alone: `PPO.load("{hub_model_name(cfg["algo"], env_id)}")`, the observations normalised by the
`VecNormalize` in `{HUB_NORMALIZER}`{on_controller}{on_body}.
The files are pickles: load them only from a source you trust (`manifest.json` lists their sha256).
"""


def package(
    run: Path,
    name: str,
    out: Path,
    model: str = BEST_MODEL,
    episodes: int = 200,
    num_threads: int = 2,
    overwrite: bool = False,
) -> dict[str, Any]:
    """Packages the run as the agent ``name`` in ``out``; ``out`` is held from the start (a
    second packaging into it meanwhile is refused) and an earlier agent there is refused before
    the test episodes run unless ``overwrite``."""
    with claim_out(out, overwrite, WHOLE):
        return package_held(run, name, out, model, episodes, num_threads, overwrite)


def package_held(
    run: Path, name: str, out: Path, model: str, episodes: int, num_threads: int, overwrite: bool
) -> dict[str, Any]:
    """``package`` once ``out`` is held."""
    cfg = json.loads((run / CONFIG).read_text())
    cfg["env_id"] = cfg.get("env_id", unirider.ENV_ID)
    if cfg["env_id"] != unirider.ENV_ID:
        raise ValueError(f"{run} was trained on {cfg['env_id']}, not the latest {unirider.ENV_ID}")
    cfg["command"] = train_command(cfg)
    cfg["name"] = name
    policy = load_agent(run / model)
    policy.name = name
    tasks = {
        task: task_result(policy, task, config, episodes, num_threads) for task, config in evaluated_tasks(cfg["task"])
    }
    returns = [r for t in tasks.values() for r in t.pop("returns")]
    mean = sum(returns) / len(returns)
    results = {
        # huggingface_sb3's results.json keys (the suite: over every task's episodes)
        "mean_reward": mean,
        "std_reward": (sum((r - mean) ** 2 for r in returns) / len(returns)) ** 0.5,
        "is_deterministic": True,
        "n_eval_episodes": len(returns),
        "eval_datetime": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "env_id": cfg["env_id"],
        "task": cfg["task"],
        "seed": TEST_SEED,
        "first_episode": 0,
        "episodes_text": episode_span(TEST_SEED, 0, episodes),
        "model": model,
    }
    if cfg["task"] == SUITE:
        results["tasks"] = tasks
    else:
        (only,) = tasks.values()
        results.update(summary=only["summary"], check=only["check"])
    with staged_run(out, overwrite) as work:
        shutil.copyfile(run / model, work / hub_model_name(cfg["algo"], cfg["env_id"]))
        shutil.copyfile(normalizer_path(run / model), work / HUB_NORMALIZER)
        (work / CONFIG).write_text(json_text(cfg))
        (work / HUB_RESULTS).write_text(json_text(results))
        (work / "README.md").write_text(card(name, cfg, results))
    return results


def task_result(policy: Any, task: str, config: dict[str, Any], episodes: int, num_threads: int) -> dict[str, Any]:
    """One task's entry of ``results.json``: its configuration, summary and check episodes
    (and, for the caller, every episode's return under ``returns``)."""
    summary, rows = evaluate_policy(policy, task, episodes, TEST_SEED, num_threads, config=config, progress=False)
    returns = column(rows, "return")
    survived = column(rows, "survived")
    # The episodes the test re-runs: the first few, and the first falls (if any) among them.
    falls = [i for i, ok in enumerate(survived) if not ok]
    check = set(range(CHECK_EPISODES - 2)) | set(falls[:2]) | set(range(CHECK_EPISODES - 2 + 2 - len(falls[:2])))
    if task in SUCCESS:  # and the first ride that survived off the reference (if any), so the test sees one
        off = [i for i, (ok, on) in enumerate(zip(survived, column(rows, "tracked"), strict=True)) if ok and not on]
        check |= set(off[:1])
    check = sorted(i for i in check if i < len(survived))  # fewer episodes than CHECK_EPISODES: all of them
    tracked = task in SUCCESS
    return {
        "config": config,
        "returns": returns,
        "summary": {
            k: summary[k]
            for k in (
                "episodes",
                "survival_rate",
                "survival_ci95",
                "mean_length_s",
                "mean_length_s_ci95",
                "mean_return",
                "mean_return_ci95",
                *(("tracking_rate", "tracking_rate_ci95") if tracked else ()),
                "terminations",
            )
        },  # fmt: skip
        "check": {
            "episodes": check,
            "survived": [bool(survived[i]) for i in check],
            **({"tracked": [bool(column(rows, "tracked")[i]) for i in check]} if tracked else {}),
            "length_s": [column(rows, "length_s")[i] for i in check],
            "return": [returns[i] for i in check],
        },
    }


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m training.package_agent", description=__doc__.split("\n\n")[0])
    ap.add_argument("run", type=Path, help="a training run folder (python -m training.train)")
    ap.add_argument("--name", required=True, help="the agent's name (agent:NAME)")
    ap.add_argument("--model", default=BEST_MODEL, choices=[BEST_MODEL, MODEL])
    ap.add_argument("--episodes", type=int, default=200, help="test episodes of the card")
    ap.add_argument("--num-threads", type=int, default=2)
    ap.add_argument("--out", type=Path, default=None, help="default envs/unirider/agents/NAME")
    ap.add_argument("--overwrite", action="store_true")
    a = ap.parse_args(argv)
    out = a.out or ROOT / "envs" / "unirider" / "agents" / a.name
    try:
        r = package(a.run, a.name, out, a.model, a.episodes, a.num_threads, a.overwrite)
    except (ValueError, OSError) as e:
        print(f"package_agent: error: {e}", file=sys.stderr)
        return 2
    for task, entry in task_entries(r).items():
        rate, ci = success_rate(task, entry["summary"])
        print(f"{out}: {task} success {rate:.3f} {ci}, survival {entry['summary']['survival_rate']:.3f}")
    print(f"{out}: return {r['mean_reward']:.1f} ± {r['std_reward']:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
