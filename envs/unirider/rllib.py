"""Ray RLlib: the rider under a name every RLlib process can build.

``register(name="unirider")`` registers :func:`make_env` with ``ray.tune.registry.register_env``:
RLlib stores the creator in the cluster and every env-runner process calls it (importing this
module, and so ``unirider``, there), so ``PPOConfig().environment("unirider", env_config={...})``
works on every machine that has ``unirider`` installed. Called with ``num_envs`` in the
configuration (RLlib's ``gym_env_vectorize_mode=VECTOR_ENTRY_POINT``), the creator returns the
native :class:`unirider.IwaseAstromVectorEnv`, one Rust batch stepping all of a runner's riders;
without it (``SYNC``/``ASYNC``), one :class:`unirider.IwaseAstromEnv`. The ``env_config`` keys are
the environments' own (``EnvOptions``: ``task``, ``config``, ``params``, ``controller``,
``time_limit``, …, plus ``render_mode`` and ``num_threads`` for the batch) plus ``action_scale``
(environment action = scale · agent action, clipped to [-1, 1] first:
:func:`unirider.env.scale_actions`, as every trainer scales) and ``infos`` (False: the steps'
info dicts are left empty; RLlib copies every rider's info into its episodes at every step and
PPO reads none of it).

Ray is optional (``pip install 'unirider[rllib]'``): without it, this module imports and
:func:`make_env` works; :func:`register` says what to install. PPO training on one machine or a
cluster is the command ``unirider-rllib`` (``unirider.evaluation.train_rllib``), and
``python -m unirider.evaluation --policy RUN_FOLDER`` evaluates what it trained.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import fields
from typing import Any

import numpy as np

from unirider.env import EnvOptions, IwaseAstromEnv, scale_actions
from unirider.vector import IwaseAstromVectorEnv

__all__ = ["DEFAULT_NAME", "ENV_KEYS", "make_env", "register", "require_ray"]

#: What to install for the RLlib paths.
INSTALL_HINT = "pip install 'unirider[rllib]'"


def require_ray(what: str) -> None:
    """Imports Ray, or raises ``ModuleNotFoundError`` saying that ``what`` needs it and how to
    install it (instead of a bare ``No module named 'ray'``)."""
    try:
        import ray  # noqa: F401 (only whether it imports)
    except ImportError as e:
        raise ModuleNotFoundError(f"{what} needs Ray RLlib, which is not installed: {INSTALL_HINT}", name="ray") from e


#: The name ``register`` gives by default: ``PPOConfig().environment("unirider")``.
DEFAULT_NAME = "unirider"

#: The ``env_config`` keys :func:`make_env` accepts: the environments' keyword arguments, RLlib's
#: ``num_envs``, ``action_scale`` and ``infos``.
ENV_KEYS = frozenset(
    {f.name for f in fields(EnvOptions)} | {"render_mode", "num_threads", "num_envs", "action_scale", "infos"}
)


# --------------------------------------------------------------------------------------------
# The environment, for every process
# --------------------------------------------------------------------------------------------


def make_env(env_config: Mapping[str, Any] | None = None) -> Any:
    """The environment of an RLlib ``env_config`` (an ``EnvContext`` or any mapping).

    With ``num_envs``: the native ``IwaseAstromVectorEnv`` of that many riders (RLlib's vector
    entry point); without: one ``IwaseAstromEnv`` (``num_threads`` is then ignored: one rider
    needs no thread pool). Unknown keys raise ``ValueError`` naming them.
    """
    options = dict(env_config or {})
    unknown = sorted(set(options) - ENV_KEYS)
    if unknown:
        raise ValueError(f"unknown env_config key(s) {unknown} (known: {', '.join(sorted(ENV_KEYS))})")
    num_envs = options.pop("num_envs", None)
    scale = options.pop("action_scale", None)
    infos = options.pop("infos", True)
    if not isinstance(infos, bool):
        raise ValueError(f"env_config infos must be True or False, got {infos!r}")
    if scale is not None and (
        isinstance(scale, bool) or not (isinstance(scale, (int, float)) and math.isfinite(scale) and scale > 0)
    ):
        raise ValueError(f"env_config action_scale must be a positive finite number, got {scale!r}")
    if num_envs is None:
        options.pop("num_threads", None)
        env = IwaseAstromEnv(**options)
        if scale is not None and scale != 1.0:
            from gymnasium.wrappers import TransformAction

            env = TransformAction(env, lambda a: scale_actions(np.asarray(a, np.float64), scale), env.action_space)
        return env if infos else _without_infos(env)
    env = IwaseAstromVectorEnv(num_envs, **options)
    if scale is not None and scale != 1.0:
        from gymnasium.wrappers.vector import TransformAction as VectorTransformAction

        env = VectorTransformAction(env, lambda a: scale_actions(np.asarray(a, np.float64), scale))
    return env if infos else _without_infos(env)


def _without_infos(env: Any) -> Any:
    """``env`` returning empty info dicts from ``reset`` and ``step``."""
    import gymnasium as gym

    base = gym.vector.VectorWrapper if isinstance(env, gym.vector.VectorEnv) else gym.Wrapper

    class WithoutInfos(base):  # type: ignore[valid-type, misc]
        def reset(self, **kwargs: Any) -> Any:
            obs, _ = self.env.reset(**kwargs)
            return obs, {}

        def step(self, actions: Any) -> Any:
            obs, rewards, terminated, truncated, _ = self.env.step(actions)
            return obs, rewards, terminated, truncated, {}

    return WithoutInfos(env)


def register(name: str = DEFAULT_NAME) -> str:
    """Registers :func:`make_env` with Ray Tune's registry under ``name`` (RLlib's
    ``config.environment(name)``); returns ``name``. Call it in the driver, before or after
    ``ray.init``: the registry travels to every worker of the cluster."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"name must be a non-empty string, got {name!r}")
    require_ray("unirider.rllib.register")
    from ray.tune.registry import register_env

    register_env(name, make_env)
    return name
