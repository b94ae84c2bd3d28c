"""What rides: the baselines, and a trained agent as the evaluation steps it.

A policy is an in-batch controller (or none) plus an action per observation. The baselines are
named as the core names its controllers (``unirider._core.CONTROLLERS``: ``trim_lqr``,
``split_lqr``, ``mpc``, ``orbit_lqr``, ``muscle_lqr``) plus ``zero``: ``--policy trim_lqr`` is the baseline of
the trim-scheduled LQR, ``--residual trim_lqr`` puts an agent on top of it. The older names
(``lqr``, ``split-lqr``, ``orbit-lqr``, ``muscle-lqr``: ``unirider._core.CONTROLLER_ALIASES``) are accepted
wherever a policy or controller is named, and resolved here only (``canonical``).

A baseline given by an older name keeps that name as its label in tables, JSON and file names
(``--policy lqr`` still writes ``episodes_lqr.csv``: scripts that read an evaluation keep
working); what compares names (``--against``, ``--floor``, ``--reference``, the comparison's
groups) matches a label by the baseline it names (``find_name``), so ``--against trim_lqr``
finds a policy labelled ``lqr``. Loading agents from their run folders is
``unirider.evaluation.agents``.

A policy rides the body it was made for: its ``config`` holds the environment settings that
travel with it (``OWN_SETTINGS``: the actuator, which its actions command and whose muscle
activations its observation holds), an agent's from its training, ``muscle_lqr``'s
``actuator = "muscle"``. Every batch a policy rides is built on ``ridden_config``: the
evaluation's configuration with the policy's own settings, or a ``ValueError`` where the two
disagree (an agent trained with muscles is not run on direct torques, nor the reverse).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from unirider._core import CONTROLLER_ALIASES, CONTROLLERS
from unirider.env import scale_actions

#: Baseline names → the in-batch controller that produces the command (the action is then 0);
#: ``zero``: no controller, no torque.
BASELINES: dict[str, str | None] = {**{c: c for c in CONTROLLERS}, "zero": None}

#: ``--residual`` names → in-batch controllers (``none``: the agent alone). Not the planner: it
#: is the measured ceiling, and a residual on it would train at its cost per step.
RESIDUALS: dict[str, str | None] = {"none": None, **{c: c for c in CONTROLLERS if c != "mpc"}}

#: The environment settings that travel with a policy (its ``Policy.config``): the actuator
#: its actions command (``"direct"`` torques or ``"muscle"`` excitations, whose activations
#: its observation holds).
OWN_SETTINGS = ("actuator",)
#: The baselines made for a body other than the default one: their own settings.
BASELINE_CONFIGS: dict[str, dict[str, Any]] = {"muscle_lqr": {"actuator": "muscle"}}

#: The planner under named settings (its ``Policy.config``, on top of the evaluation's): the
#: suite's reference planner and the ceiling's larger budgets, by name wherever a policy is
#: loaded (``agents.load_policy``). Plain ``mpc`` plans around the trim LQR (the orbit LQR on
#: ``cruise``); ``mpc_by_speed`` around the trim LQR below 2.5 rad/s and the orbit LQR above,
#: the nominal that rides each speed, with the long horizon and the samples a push needs (on
#: held-out bodies it rides 53 % of 60 pushed validation episodes where the default budget rides
#: 20 %: docs/results.md, "A budget for pushes"); the clairvoyant one is told each episode's future (no
#: rider knows it: it asks whether an episode can be ridden at all).
PLANNERS: dict[str, dict[str, Any]] = {
    "mpc_by_speed": {"mpc_nominal": "by_speed", "mpc_horizon": 60, "mpc_samples": 128},
    "mpc_orbit": {"mpc_nominal": "orbit_lqr"},
    "mpc_long": {"mpc_horizon": 60, "mpc_samples": 128},
    "mpc_clairvoyant": {"mpc_clairvoyant": True, "mpc_horizon": 60, "mpc_samples": 128},
}

#: The older names still accepted for the baselines and residuals → their names.
ALIASES: dict[str, str] = dict(CONTROLLER_ALIASES)


def canonical(name: str) -> str:
    """The name that ``name`` stands for: a baseline's or residual's own name for an older one
    (``"lqr"`` → ``"trim_lqr"``), any other name itself."""
    return ALIASES.get(name, name)


def spellings(name: str) -> list[str]:
    """Every name accepted for what ``name`` names: its own name first, then its older ones."""
    own = canonical(name)
    return [own, *(a for a, n in ALIASES.items() if n == own)]


def is_baseline(spec: str) -> bool:
    """Whether ``spec`` names a baseline (by its name or an older one)."""
    return canonical(spec) in BASELINES


def baseline_controller(name: str) -> str | None:
    """The in-batch controller of the baseline ``name`` (None for ``zero``); ``ValueError`` on
    a name that is none."""
    if not is_baseline(name):
        raise ValueError(f"unknown baseline {name!r} (use one of {', '.join(BASELINES)})")
    return BASELINES[canonical(name)]


def residual_controller(name: str) -> str | None:
    """The in-batch controller under an agent of residual ``name`` (None: ``none``, the agent
    alone); ``ValueError`` on a name that is none of ``RESIDUALS`` (nor an older one)."""
    if canonical(name) not in RESIDUALS:
        raise ValueError(f"unknown residual {name!r} (use {', '.join(RESIDUALS)})")
    return RESIDUALS[canonical(name)]


def name_type(names: Sequence[str], what: str) -> Callable[[str], str]:
    """An argparse ``type`` taking one of ``names`` or an older name of one, returned as given
    (a policy keeps the name it was given; ``argparse``'s ``choices`` would refuse the older
    names). Its ``metavar`` is ``{a,b,c}``, as ``choices`` would show."""

    def parse(text: str) -> str:
        if canonical(text) not in names:
            raise argparse.ArgumentTypeError(f"unknown {what} {text!r} (use {', '.join(names)})")
        return text

    parse.__name__ = what  # argparse names the type in its own errors
    return parse


def metavar(names: Sequence[str]) -> str:
    """``{a,b,c}``: how ``argparse`` shows the names an argument takes."""
    return "{" + ",".join(names) + "}"


#: ``--residual``'s argument type: a residual's name (the run's folder is named after it).
residual_name = name_type(list(RESIDUALS), "residual")
#: ``--residual``'s metavar.
RESIDUAL_METAVAR = metavar(list(RESIDUALS))


def same_baseline(a: str, b: str) -> bool:
    """Whether ``a`` and ``b`` name the same baseline (``lqr`` and ``trim_lqr`` do)."""
    return is_baseline(a) and is_baseline(b) and canonical(a) == canonical(b)


def find_name(name: str, names: Sequence[str]) -> str | None:
    """The label among ``names`` that ``name`` refers to: ``name`` itself if it is one, else the
    one label that names the same baseline (``trim_lqr`` finds ``lqr`` and ``lqr`` finds
    ``trim_lqr``); None where there is none, or more than one."""
    if name in names:
        return name
    found = [n for n in names if same_baseline(name, n)]
    return found[0] if len(found) == 1 else None


def default_action_scale(residual: str) -> float:
    """The action scale of a run that sets none: 1 for an agent alone, 0.1 on a controller
    (unscaled, an exploration noise of 0.08·τmax already makes the LQR fall)."""
    return 1.0 if residual == "none" else 0.1


@dataclass
class Policy:
    """Something that rides: an in-batch controller (or none) plus an action per observation.

    The applied command is ``controller(state) + action · τmax`` (the environment clips it), so a
    baseline is its controller with a zero action, and a residual agent is the controller with
    the agent's action.
    """

    name: str
    controller: str | None
    act: Callable[[np.ndarray], np.ndarray]
    #: The configuration the policy was trained with (for agents), shown in the summary.
    meta: dict[str, Any] = field(default_factory=dict)
    #: What it was loaded from (``agents.load_policy``'s spec, and whether it was loaded
    #: trusted), so that another process can load it again (``unirider.evaluation.cluster``);
    #: None: made in code.
    spec: str | None = None
    trust: bool = False
    #: The environment settings it rides with (``OWN_SETTINGS``, a named planner's
    #: ``PLANNERS`` settings; ``ridden_config``).
    config: dict[str, Any] = field(default_factory=dict)


def own_config(meta: dict[str, Any]) -> dict[str, Any]:
    """The settings of ``OWN_SETTINGS`` that an agent's run configuration (its ``config.json``)
    trained with: from the environment's effective configuration where the run recorded it
    (the actuator a run left at its default is then known too), else its overrides."""
    for key in ("env_effective_config", "env_config"):
        env = meta.get(key)
        if isinstance(env, dict):
            found = {k: env[k] for k in OWN_SETTINGS if env.get(k) is not None}
            if found or key == "env_config":
                return found
    return {}


def ridden_config(policy: Policy, config: dict | None) -> dict[str, Any]:
    """The environment configuration ``policy`` rides under ``config``: ``config`` with the
    policy's own settings (``Policy.config``); ``ValueError`` where ``config`` sets one of them
    to something else."""
    config = dict(config or {})
    for key, value in policy.config.items():
        if key in config and config[key] != value:
            raise ValueError(
                f"{policy.name} rides with {key} = {json.dumps(value)} (the body it was made for), "
                f"but the configuration sets {key} = {json.dumps(config[key])}: leave {key} out, "
                "and it rides its own"
            )
        config[key] = value
    return config


def zero_action(obs: np.ndarray) -> np.ndarray:
    return np.zeros((obs.shape[0], 3))


def baseline(name: str) -> Policy:
    """The baseline ``name`` (its name or an older one, which stays its label)."""
    controller = baseline_controller(name)
    return Policy(name, controller, zero_action, spec=name, config=dict(BASELINE_CONFIGS.get(controller, {})))


def planner(name: str) -> Policy:
    """The planner of ``PLANNERS`` named ``name``: the in-batch ``mpc`` with those settings."""
    if name not in PLANNERS:
        raise ValueError(f"unknown planner {name!r} (use one of {', '.join(PLANNERS)})")
    return Policy(name, "mpc", zero_action, spec=name, config=dict(PLANNERS[name]))


#: Rows of every forward pass of an agent's network (``agent_policy``): torch's matrix kernels
#: choose their blocking by the number of rows, so an observation's action would otherwise
#: depend, in its last bits, on how many riders share its batch, and the unstable dynamics
#: grow that into another return (a test episode ridden alone, in a chunk of 8 on a Ray node
#: or among 128 here). Blocks of one size make each rider's actions its own.
FORWARD_ROWS = 128


def agent_policy(
    model: Any, normalizer: Any | None, controller: str | None, name: str, scale: float = 1.0, meta: dict | None = None
) -> Policy:
    """An SB3 model as evaluated: deterministic actions on its normalised observations (its
    VecNormalize, if any), scaled (``unirider.env.scale_actions``), on the residual ``controller``;
    the network runs on blocks of ``FORWARD_ROWS`` rows (the last padded with zeros), so a
    rider's actions do not depend on the batch it rides in."""

    def act(obs: np.ndarray) -> np.ndarray:
        x = normalizer.normalize_obs(obs) if normalizer is not None else obs
        x = np.asarray(x).reshape(obs.shape[0], -1)
        actions = []
        for first in range(0, x.shape[0], FORWARD_ROWS):
            block = np.zeros((FORWARD_ROWS, x.shape[1]), x.dtype)
            rows = x[first : first + FORWARD_ROWS]
            block[: len(rows)] = rows
            a, _ = model.predict(block, deterministic=True)
            actions.append(np.asarray(a, dtype=np.float64).reshape(FORWARD_ROWS, 3)[: len(rows)])
        out = np.concatenate(actions) if actions else np.zeros((0, 3))
        return scale_actions(out, scale)

    meta = meta or {}
    return Policy(name, controller, act, meta, config=own_config(meta))
