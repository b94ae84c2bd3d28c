"""What rides: the baselines, and a trained agent as the evaluation steps it.

A policy is an in-batch controller (or none) plus an action per observation. The command lines
name the controllers in one vocabulary (``CONTROLLER_NAMES``; the core's own names are
``unirider.control.CONTROLLERS``): ``--policy lqr`` is the baseline of the trim-scheduled LQR,
``--residual lqr`` puts an agent on top of it. Loading agents from their run folders is
``unirider.evaluation.agents``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from unirider.env import scale_actions

#: The command lines' controller names → the in-batch controller that produces the command.
CONTROLLER_NAMES: dict[str, str] = {"lqr": "trim_lqr", "split-lqr": "split_lqr", "mpc": "mpc", "orbit-lqr": "orbit_lqr"}

#: Baseline names → the in-batch controller that produces the command (the action is then 0).
BASELINES: dict[str, str | None] = {**CONTROLLER_NAMES, "zero": None}

#: ``--residual`` names → in-batch controllers (``none``: the agent alone). Not the planner: it
#: is the measured ceiling, and a residual on it would train at its cost per step.
RESIDUALS: dict[str, str | None] = {"none": None, **{k: v for k, v in CONTROLLER_NAMES.items() if v != "mpc"}}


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


def zero_action(obs: np.ndarray) -> np.ndarray:
    return np.zeros((obs.shape[0], 3))


def baseline(name: str) -> Policy:
    if name not in BASELINES:
        raise ValueError(f"unknown baseline {name!r} (use one of {', '.join(BASELINES)} or a .zip path)")
    return Policy(name, BASELINES[name], zero_action, spec=name)


def agent_policy(
    model: Any, normalizer: Any | None, controller: str | None, name: str, scale: float = 1.0, meta: dict | None = None
) -> Policy:
    """An SB3 model as evaluated: deterministic actions on its normalised observations (its
    VecNormalize, if any), scaled (``unirider.env.scale_actions``), on the residual ``controller``."""

    def act(obs: np.ndarray) -> np.ndarray:
        x = normalizer.normalize_obs(obs) if normalizer is not None else obs
        actions, _ = model.predict(x, deterministic=True)
        return scale_actions(np.asarray(actions, dtype=np.float64).reshape(obs.shape[0], 3), scale)

    return Policy(name, controller, act, meta or {})
