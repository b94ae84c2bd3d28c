"""The shipped hyperparameters (``training/hyperparams/<algo>.yml``, the RL Zoo's format), as
``TrainConfig`` fields.

One entry per task and body, ``<task>[-muscle][-residual-<controller>]`` (``-muscle``: the body
with muscles, ``actuator = "muscle"``, which the entry's ``env_kwargs`` set; the controller by
its name, ``trim_lqr``, or an older one, ``lqr``: ``unirider.evaluation.policies``). A task with
no entry of its own for muscles trains its direct-torque entry on muscles. The Zoo's keys
(``n_envs``, ``n_timesteps``, ``policy``, ``policy_kwargs``, ``normalize``, ``learning_rate``,
``n_steps``, …) and unirider's own: ``action_scale``, ``env_kwargs`` (the environment's
``config``; for the ``suite``, task → its overrides), ``mixture`` (the ``suite``'s share of
riders per task, ``training.mixture``), ``eval_freq`` and ``eval_episodes`` (the evaluation
callback's; on the ``suite`` ``eval_episodes`` per task). ``policy_kwargs`` is, as in the
Zoo, a string ``"dict(...)"``; it is read with ``ast`` (literals, ``dict(...)`` and
``nn.Tanh``/``nn.ReLU`` only), never ``eval``.
"""

from __future__ import annotations

import ast
from pathlib import Path
from typing import Any

from unirider.evaluation.policies import spellings

FOLDER = Path(__file__).parent / "hyperparams"

#: The Zoo's keys → TrainConfig fields, per algorithm.
_COMMON = {
    "n_envs": "num_envs",
    "n_timesteps": "timesteps",
    "normalize": "normalize",
    "learning_rate": "learning_rate",
    "gamma": "gamma",
    "action_scale": "action_scale",
    "env_kwargs": "env_config",
    "mixture": "mixture",
    "eval_freq": "eval_freq",
    "eval_episodes": "eval_episodes",
}
KEYS = {
    "ppo": {
        **_COMMON,
        "n_steps": "n_steps",
        "batch_size": "batch_size",
        "n_epochs": "n_epochs",
        "gae_lambda": "gae_lambda",
        "clip_range": "clip_range",
        "ent_coef": "ent_coef",
    },
    "sac": {
        **_COMMON,
        "buffer_size": "buffer_size",
        "learning_starts": "learning_starts",
        "batch_size": "sac_batch_size",
        "tau": "tau",
        "train_freq": "train_freq",
        "gradient_steps": "gradient_steps",
        "ent_coef": "sac_ent_coef",
    },
}
#: ``policy_kwargs`` entries → TrainConfig fields.
POLICY_KWARGS = {"log_std_init": "log_std_init", "activation_fn": "activation", "net_arch": "net_arch"}
ACTIVATIONS = {"nn.Tanh": "tanh", "nn.ReLU": "relu"}


#: The environment's actuators (its ``actuator`` option): ``direct`` torques, the default, or
#: ``muscle`` excitations through first-order activations.
ACTUATORS = ("direct", "muscle")


def entry_name(task: str, residual: str, actuator: str = "direct") -> str:
    """The entry's name: ``ride``, ``ride-muscle``, ``ride-residual-trim_lqr``, …"""
    body = task if actuator == "direct" else f"{task}-{actuator}"
    return body if residual == "none" else f"{body}-residual-{residual}"


def entry_parts(name: str) -> tuple[str, str, str]:
    """(task, actuator, residual) of an entry's name: ``entry_name``'s inverse."""
    body, _, residual = name.partition("-residual-")
    task, _, actuator = body.partition("-")
    return task, actuator or "direct", residual or "none"


def _literal(node: ast.AST, where: str) -> Any:
    """A value of ``policy_kwargs``: literals, lists, ``dict(k=v, ...)``, ``nn.Tanh``/``nn.ReLU``."""
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float, str, bool)):
        return node.value
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub) and isinstance(node.operand, ast.Constant):
        return -node.operand.value
    if isinstance(node, (ast.List, ast.Tuple)):
        return [_literal(e, where) for e in node.elts]
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict" and not node.args:
        return {k.arg: _literal(k.value, where) for k in node.keywords}
    if isinstance(node, ast.Attribute) and ast.unparse(node) in ACTIVATIONS:
        return ACTIVATIONS[ast.unparse(node)]
    raise ValueError(f"{where}: cannot read {ast.unparse(node)!r} (literals, dict(...), nn.Tanh, nn.ReLU only)")


def policy_kwargs(text: str | dict, where: str) -> dict[str, Any]:
    """``policy_kwargs`` as TrainConfig fields (``net_arch``: the policy's layer sizes)."""
    raw = text if isinstance(text, dict) else _literal(ast.parse(text, mode="eval").body, where)
    if not isinstance(raw, dict):
        raise ValueError(f"{where}: policy_kwargs must be dict(...), got {text!r}")
    unknown = sorted(set(raw) - set(POLICY_KWARGS))
    if unknown:
        raise ValueError(f"{where}: unknown policy_kwargs {unknown} (known: {sorted(POLICY_KWARGS)})")
    out = {POLICY_KWARGS[k]: v for k, v in raw.items()}
    arch = out.get("net_arch")
    if isinstance(arch, dict):  # PPO's dict(pi=[...], vf=[...]): one shape for both
        if arch.get("pi") != arch.get("vf"):
            raise ValueError(f"{where}: net_arch pi and vf must be the same, got {arch}")
        arch = arch["pi"]
    if arch is not None:
        out["net_arch"] = tuple(int(n) for n in arch)
    return out


def _linear_rate(text: str, where: str) -> float:
    """The starting rate of the Zoo's ``lin_<rate>``."""
    prefix, _, number = text.partition("_")
    try:
        if prefix != "lin":
            raise ValueError
        return float(number)
    except ValueError:
        raise ValueError(f"{where}: learning_rate must be a number or 'lin_<rate>', got {text!r}") from None


def load(
    algo: str, task: str, residual: str = "none", folder: Path = FOLDER, actuator: str = "direct"
) -> dict[str, Any]:
    """The shipped defaults of (algo, task, residual) on the body of ``actuator`` as TrainConfig
    fields ({} when the file has no entry for it; for muscles, the direct entry's when there is
    no muscle one, its ``env_config`` setting the actuator); ``ValueError`` on a key it does not
    know, or an entry whose ``env_kwargs`` set another actuator than its name says."""
    import yaml

    if actuator not in ACTUATORS:
        raise ValueError(f"unknown actuator {actuator!r} (use {', '.join(ACTUATORS)})")
    path = folder / f"{algo}.yml"
    if not path.is_file():
        return {}
    entries = yaml.safe_load(path.read_text()) or {}
    fields = _load_entry(algo, task, residual, actuator, path, entries)
    if actuator == "direct":
        return fields
    if not fields:
        fields = _load_entry(algo, task, residual, "direct", path, entries)
    fields["env_config"] = {**fields.get("env_config", {}), "actuator": actuator}
    return fields


def _load_entry(
    algo: str, task: str, residual: str, actuator: str, path: Path, entries: dict[str, Any]
) -> dict[str, Any]:
    """The fields of the entry of (task, residual, actuator) in the file ``path`` (its
    ``entries``), {} where it has none."""
    names = [entry_name(task, r, actuator) for r in spellings(residual)]
    found = [n for n in names if n in entries]
    if len(found) > 1:
        raise ValueError(f"{path.name}: {' and '.join(found)} are one entry, named twice")
    if not found:
        return {}
    name = found[0]
    where = f"{path.name}: {name}"
    entry = dict(entries[name])
    if entry.pop("policy", "MlpPolicy") != "MlpPolicy":
        raise ValueError(f"{where}: only policy 'MlpPolicy' is supported")
    fields: dict[str, Any] = {}
    if "policy_kwargs" in entry:
        fields.update(policy_kwargs(entry.pop("policy_kwargs"), where))
    unknown = sorted(set(entry) - set(KEYS[algo]))
    if unknown:
        raise ValueError(f"{where}: unknown keys {unknown} (known: {sorted(KEYS[algo])})")
    for key, value in entry.items():
        if key == "learning_rate" and isinstance(value, str):  # the Zoo's linear schedule, "lin_<rate>"
            fields["lr_schedule"], value = "linear", _linear_rate(value, where)
        fields[KEYS[algo][key]] = value
    if "timesteps" in fields:
        fields["timesteps"] = int(fields["timesteps"])
    env = fields.get("env_config", {})
    if not isinstance(env, dict):
        raise ValueError(f"{where}: env_kwargs must be a mapping, got {env!r}")
    if env.get("actuator", "direct") != actuator:
        raise ValueError(f"{where}: env_kwargs set actuator {env.get('actuator')!r}, the name says {actuator!r}")
    return fields
