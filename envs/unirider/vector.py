"""The native Gymnasium ``VectorEnv``: N riders stepped in parallel in Rust.

``gymnasium.make_vec("unirider/IwaseAstrom-v1", num_envs=N, vectorization_mode="vector_entry_point",
num_threads=k, task=...)``. Next-step autoreset (Gymnasium's default): the step after a rider's
episode ends returns its new start observation with reward 0, not done, ignoring its action.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from unirider._core import Batch
from unirider.env import (
    RENDER_MODES,
    RESET_OPTIONS,
    EnvOptions,
    Frames,
    IwaseAstromEnv,
    check_actions,
    check_options,
    check_render_mode,
    check_seed,
    check_seeds,
    info_arrays,
    render_fps,
    single_spaces,
    takes_env_options,
)

__all__ = ["IwaseAstromVectorEnv"]


class IwaseAstromVectorEnv(VectorEnv):
    """``num_envs`` Iwase-Åström riders in one native batch (see :class:`IwaseAstromEnv` for
    the observation, action, reward, start and end of an episode).

    ``info`` is a dict of (num_envs,) arrays (the names of :data:`unirider.env.INFO_NAMES`),
    valid for every rider, so no ``_name`` masks are added. ``reset(options={"reset_mask":
    mask})`` resets only the riders of a boolean mask; ``reset(seed=s)`` seeds rider i from
    (s, i), ``seed=[s0, s1, …]`` one seed per rider. Results do not depend on
    ``num_threads`` (default: every core).
    """

    metadata = {
        "render_modes": list(RENDER_MODES),
        "render_fps": 100,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    @takes_env_options
    def __init__(
        self,
        num_envs: int = 1,
        task: str = "ride",
        render_mode: str | None = None,
        *,
        num_threads: int | None = None,
        max_episode_steps: int | None = None,
        **options: Any,
    ) -> None:
        # First: Gymnasium's VectorEnv.__del__ (1.2) closes even an env whose construction failed.
        self._frames = Frames()
        check_render_mode(render_mode)
        env_options = EnvOptions.of(task, **options)
        if max_episode_steps is not None:
            config = dict(env_options.config or {})
            if env_options.time_limit is not None or "time_limit" in config:
                raise ValueError("give max_episode_steps or time_limit, not both")
            period = env_options.control_period or config.get("control_period") or 0.01
            env_options = replace(env_options, time_limit=max_episode_steps * period)
        self._batch = env_options.make_batch(num_envs, num_threads=num_threads, autoreset="next_step", seed=0)
        self.num_envs = self._batch.num_envs
        self.task = task
        self.render_mode = render_mode
        self.single_observation_space, self.single_action_space = single_spaces(self._batch)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.metadata = {**self.metadata, "render_fps": render_fps(self._batch)}
        self._seeded = False

    @property
    def batch(self) -> Batch:
        """The native batch (its arrays are overwritten by every step: copy what you keep)."""
        return self._batch

    @property
    def num_threads(self) -> int:
        return self._batch.num_threads

    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        options = check_options(options, RESET_OPTIONS)
        mask = options.get("reset_mask")
        if mask is not None:
            mask = np.asarray(mask)
            if mask.shape != (self.num_envs,) or mask.dtype != np.bool_:
                raise ValueError(
                    f"reset_mask must be a bool array of shape ({self.num_envs},), got {mask.dtype} {mask.shape}"
                )
        # Checked here, not converted: int() would read 1.7 as 1 and True as 1.
        if isinstance(seed, (list, tuple, np.ndarray)):
            seeds = check_seeds(seed, self.num_envs)
            super().reset(seed=seeds[0])
            self._batch.reset(seed=seeds, mask=mask)
        elif seed is not None:
            one = check_seed(seed)
            super().reset(seed=one)
            self._batch.reset(seed=one, mask=mask)
        elif not self._seeded:
            self._batch.reset(seed=int(self.np_random.integers(2**63)), mask=mask)
        else:
            self._batch.reset(mask=mask)
        self._seeded = True
        return self._batch.obs.copy(), info_arrays(self._batch.info.copy())

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if not self._seeded:
            raise RuntimeError("call reset() before step()")
        b = self._batch
        b.step(check_actions(actions, self.num_envs))
        return (
            b.obs.copy(),
            b.rewards.copy(),
            b.terminated.copy(),
            b.truncated.copy(),
            info_arrays(b.info.copy()),
        )

    def render(self) -> tuple[np.ndarray, ...] | None:
        """One frame per rider (``"rgb_array"``); ``"human"`` shows rider 0 in a window."""
        if self.render_mode is None:
            gym.logger.warn("You are calling render method without specifying any render mode.")
            return None
        if self.render_mode == "human":
            self._frames.show(self._batch)
            return None
        return tuple(self._frames.draw(self._batch, range(self.num_envs)))

    def close_extras(self, **kwargs: Any) -> None:
        self._frames.close()

    def __repr__(self) -> str:
        return f"IwaseAstromVectorEnv(num_envs={self.num_envs}, task={self.task!r}, num_threads={self.num_threads})"


# Keep the single Env importable from here, as Gymnasium's classic-control modules do.
__all__ += ["IwaseAstromEnv"]
