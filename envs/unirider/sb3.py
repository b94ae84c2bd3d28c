"""A native Stable-Baselines3 ``VecEnv``: no wrapper needed, ``PPO("MlpPolicy", venv)`` works.

Same-step autoreset, as SB3 expects: when a rider's episode ends, ``step_wait`` returns its new
start observation, and its info holds ``terminal_observation`` (the last observation of the
episode) and ``TimeLimit.truncated``.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import gymnasium as gym
import numpy as np

try:
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices
except ImportError as e:  # pragma: no cover - exercised only without SB3
    raise ImportError("unirider.sb3 needs stable-baselines3: pip install 'unirider[train]'") from e

from unirider._core import Batch
from unirider.env import (
    INFO_NAMES,
    TERMINATION_NAMES,
    EnvOptions,
    Frames,
    check_actions,
    check_render_mode,
    render_fps,
    single_spaces,
)

__all__ = ["IwaseAstromVecEnv", "make_vec_env"]

_TERMINATION = INFO_NAMES.index("termination")


class IwaseAstromVecEnv(VecEnv):
    """``num_envs`` Iwase-Åström riders as an SB3 ``VecEnv`` (observation, action, reward and
    episode rules: :class:`unirider.env.IwaseAstromEnv`).

    ``infos[i]`` holds every per-step quantity of :data:`unirider.env.INFO_NAMES` when
    ``full_info=True`` (the default); ``full_info=False`` keeps only the episode-end entries
    (``terminal_observation``, ``TimeLimit.truncated``, ``termination``), which is faster for
    many riders. Either way :attr:`last_info` holds the step's info as a dict of arrays.

    ``get_attr``/``set_attr``/``env_method`` address the riders: ``get_attr("omega_ref")``,
    ``get_attr("state")`` and ``get_attr("episode_steps")`` are per rider; any other name is
    an attribute of this VecEnv, the same for every rider. ``env_method("render")`` gives
    each rider's frame.
    """

    def __init__(
        self,
        num_envs: int,
        task: str = "ride",
        *,
        seed: int | None = None,
        num_threads: int | None = None,
        render_mode: str | None = None,
        full_info: bool = True,
        pedal_mode: str | None = None,
        controller: str | None = None,
        control_period: float | None = None,
        physics_dt: float | None = None,
        time_limit: float | None = None,
        params: Mapping[str, float | str] | None = None,
        config: Mapping[str, Any] | None = None,
        version: int | None = None,
    ) -> None:
        check_render_mode(render_mode)
        options = EnvOptions(task=task, pedal_mode=pedal_mode, controller=controller, control_period=control_period,
                             physics_dt=physics_dt, time_limit=time_limit, params=params, config=config,
                             version=version)
        self._batch = options.make_batch(num_envs, num_threads=num_threads, autoreset="same_step", seed=seed)
        self.task = task
        self.render_mode = render_mode
        self.full_info = bool(full_info)
        self.last_info: dict[str, np.ndarray] = {}
        self._actions: np.ndarray | None = None
        self._frames = Frames()
        self._started = False
        self.num_envs = self._batch.num_envs
        observation_space, action_space = single_spaces(self._batch)
        super().__init__(self.num_envs, observation_space, action_space)
        if render_mode is not None:
            self.metadata["render_fps"] = render_fps(self._batch)

    @property
    def batch(self) -> Batch:
        return self._batch

    @property
    def num_threads(self) -> int:
        return self._batch.num_threads

    # --- the VecEnv protocol ---

    def reset(self) -> np.ndarray:
        seeds = self._seeds
        if any(s is not None for s in seeds):
            if all(s is not None for s in seeds):
                self._batch.reset(seed=[int(s) for s in seeds])
            else:  # only some riders reseeded: reseed those, keep the others' streams
                mask = np.array([s is not None for s in seeds])
                self._batch.reset(seed=[int(s) if s is not None else 0 for s in seeds], mask=mask)
                self._batch.reset(mask=~mask)
        else:
            self._batch.reset()
        self._reset_seeds()
        self._reset_options()
        self._started = True
        self.reset_infos = [{} for _ in range(self.num_envs)]
        self.last_info = {}
        return self._batch.obs.copy()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = check_actions(actions, self.num_envs)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        if self._actions is None:
            raise RuntimeError("call step_async(actions) before step_wait()")
        if not self._started:
            self.reset()
        b = self._batch
        b.step(self._actions)
        self._actions = None
        obs = b.obs.copy()
        rewards = b.rewards.astype(np.float32)
        terminated, truncated = b.terminated.copy(), b.truncated.copy()
        dones = terminated | truncated
        info = b.info.copy()
        self.last_info = {name: info[:, k] for k, name in enumerate(INFO_NAMES)}
        if self.full_info:
            infos = b.info_dicts()
        else:
            infos = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(dones):
            d = infos[i]
            d["terminal_observation"] = b.terminal_obs[i].copy()
            d["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            d["termination"] = int(info[i, _TERMINATION])
            d["termination_reason"] = TERMINATION_NAMES[int(info[i, _TERMINATION])]
        return obs, rewards, dones, infos

    def close(self) -> None:
        self._frames.close()

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seeds for the next reset: rider i gets (seed + i, i)."""
        return super().seed(seed)

    def _rider_values(self, attr_name: str) -> np.ndarray | None:
        if attr_name == "omega_ref":
            return self._batch.omega_refs()
        if attr_name == "state":
            return self._batch.states()
        if attr_name == "episode_steps":
            return self._batch.episode_steps()
        return None

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        idx = list(self._get_indices(indices))
        per_rider = self._rider_values(attr_name)
        if per_rider is not None:
            return [per_rider[i] for i in idx]
        value = getattr(self, attr_name)
        return [value for _ in idx]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Sets an attribute of this VecEnv (shared by every rider)."""
        if self._rider_values(attr_name) is not None:
            raise AttributeError(f"{attr_name!r} is a per-rider quantity of the simulation and cannot be set")
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any) -> list[Any]:
        idx = list(self._get_indices(indices))
        if method_name == "render":
            return self._frames.draw(self._batch, idx)
        method = getattr(self, method_name)
        result = method(*method_args, **method_kwargs)
        return [result for _ in idx]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        """No rider is wrapped in a gymnasium wrapper (the batch is native)."""
        return [False for _ in self._get_indices(indices)]

    # --- rendering ---

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            gym.logger.warn(f"get_images needs render_mode='rgb_array', this VecEnv has {self.render_mode!r}")
            return [None for _ in range(self.num_envs)]
        return self._frames.draw(self._batch, range(self.num_envs))

    def render(self, mode: str | None = None) -> np.ndarray | None:
        if self.render_mode == "human" and mode in (None, "human"):
            self._frames.show(self._batch)
            return None
        return super().render(mode)

    def __repr__(self) -> str:
        return f"IwaseAstromVecEnv(num_envs={self.num_envs}, task={self.task!r}, num_threads={self.num_threads})"


def make_vec_env(
    num_envs: int,
    task: str = "ride",
    *,
    seed: int | None = None,
    num_threads: int | None = None,
    **kwargs: Any,
) -> IwaseAstromVecEnv:
    """``num_envs`` riders as a native SB3 VecEnv (``kwargs``: see :class:`IwaseAstromVecEnv`)."""
    return IwaseAstromVecEnv(num_envs, task, seed=seed, num_threads=num_threads, **kwargs)
