"""A native Stable-Baselines3 ``VecEnv``: no wrapper needed, ``PPO("MlpPolicy", venv)`` works.

Same-step autoreset, as SB3 expects: when a rider's episode ends, ``step_wait`` returns its new
start observation, and its info holds ``terminal_observation`` (the last observation of the
episode) and ``TimeLimit.truncated``.

The per-rider info dicts are :class:`StepInfo`: real dicts, filled from the step's info matrix
only when a rider's dict is read whole, so a step costs what the physics costs (SB3 itself
reads only ``episode``, ``is_success``, ``terminal_observation`` and ``TimeLimit.truncated``).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

try:
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices
except ImportError as e:  # pragma: no cover - exercised only without SB3
    raise ImportError("unirider.sb3 needs stable-baselines3: pip install 'unirider[train]'") from e

from unirider._core import INFO_FIELDS, Batch
from unirider.env import (
    INFO_NAMES,
    TERMINATION_NAMES,
    EnvOptions,
    Frames,
    check_actions,
    check_render_mode,
    check_seed,
    check_seeds,
    info_dict,
    render_fps,
    single_spaces,
    takes_env_options,
)

__all__ = ["IwaseAstromVecEnv", "MixtureVecEnv", "StepInfo", "make_vec_env"]

_TERMINATION = INFO_NAMES.index("termination")
_COLUMN = {name: k for k, name in enumerate(INFO_NAMES)}
_KIND = {f["name"]: f["dtype"] for f in INFO_FIELDS}


def _scalar(name: str, value: float) -> Any:
    """One info entry as ``info_dict`` gives it: bool, int or float, by the schema's dtype."""
    kind = _KIND[name]
    if kind == "bool":
        return value != 0.0
    if kind == "int64":
        return int(value)
    return value


class StepInfo(dict):
    """One rider's info of one step: a ``dict`` equal to ``info_dict`` of its row, filled on use.

    Reading one entry (``info["cp"]``, ``info.get("episode")``, ``"cp" in info``) converts only
    that entry, and setting one (``info["episode"] = …``) converts none; anything that needs
    them all (iterating, ``len``, ``copy``, ``==``, printing, pickling, deleting) fills the dict
    first, in the order of :data:`INFO_NAMES`, with what was set on it after them (or in its
    place, for a name of the step's), as the eager dicts had it. A pickled or copied
    ``StepInfo`` is a plain ``dict``.
    """

    __slots__ = ("_rows", "_index")

    _rows: np.ndarray | None
    _index: int

    @classmethod
    def of_step(cls, rows: np.ndarray) -> list[StepInfo]:
        """One lazy dict per row of the step's (num_envs, K) info matrix (which it keeps).

        Each starts out holding its ``termination`` entry: C code that reads a dict's storage
        directly instead of through its methods (json's test for an empty dict) so never
        mistakes one for an empty dict."""
        new, put = cls.__new__, dict.__setitem__
        infos = []
        for i, code in enumerate(rows[:, _TERMINATION].astype(np.int64).tolist()):
            d = new(cls)
            put(d, "termination", code)
            d._rows = rows
            d._index = i
            infos.append(d)
        return infos

    def _fill(self) -> None:
        if self._rows is not None:
            entries = info_dict(self._rows[self._index])
            entries.update(dict.items(self))  # what was set on it wins, and keeps its place after the step's
            dict.clear(self)
            dict.update(self, entries)
            self._rows = None

    # --- single entries: no fill ---
    def __getitem__(self, key: Any) -> Any:
        if self._rows is not None and key in _COLUMN and not dict.__contains__(self, key):
            return _scalar(key, float(self._rows[self._index, _COLUMN[key]]))
        return dict.__getitem__(self, key)

    def get(self, key: Any, default: Any = None) -> Any:
        if self._rows is not None and key in _COLUMN and not dict.__contains__(self, key):
            return _scalar(key, float(self._rows[self._index, _COLUMN[key]]))
        return dict.get(self, key, default)

    def __contains__(self, key: object) -> bool:
        return dict.__contains__(self, key) or (self._rows is not None and key in _COLUMN)

    # --- the whole dict: fill first ---
    def __iter__(self) -> Iterator[Any]:
        self._fill()
        return dict.__iter__(self)

    def __reversed__(self) -> Iterator[Any]:
        self._fill()
        return dict.__reversed__(self)

    def __len__(self) -> int:
        self._fill()
        return dict.__len__(self)

    def keys(self):  # type: ignore[override]
        self._fill()
        return dict.keys(self)

    def values(self):  # type: ignore[override]
        self._fill()
        return dict.values(self)

    def items(self):  # type: ignore[override]
        self._fill()
        return dict.items(self)

    def copy(self) -> dict[str, Any]:  # type: ignore[override]
        self._fill()
        return dict(dict.items(self))

    def __eq__(self, other: object) -> bool:
        self._fill()
        if isinstance(other, StepInfo):
            other._fill()
        return dict.__eq__(self, other)

    def __ne__(self, other: object) -> bool:
        result = self.__eq__(other)
        return result if result is NotImplemented else not result

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        self._fill()
        return dict.__repr__(self)

    def __reduce_ex__(self, protocol: Any) -> Any:
        return (dict, (self.copy(),))

    def __copy__(self) -> dict[str, Any]:
        return self.copy()

    def __deepcopy__(self, memo: dict) -> dict[str, Any]:
        import copy

        return copy.deepcopy(self.copy(), memo)

    def __setitem__(self, key: Any, value: Any) -> None:  # no fill: ``_fill`` keeps what is set here
        dict.__setitem__(self, key, value)

    def __delitem__(self, key: Any) -> None:
        self._fill()
        dict.__delitem__(self, key)

    def setdefault(self, key: Any, default: Any = None) -> Any:
        self._fill()
        return dict.setdefault(self, key, default)

    def pop(self, key: Any, *default: Any) -> Any:
        self._fill()
        return dict.pop(self, key, *default)

    def popitem(self) -> tuple[Any, Any]:
        self._fill()
        return dict.popitem(self)

    def update(self, *args: Any, **kwargs: Any) -> None:
        self._fill()
        dict.update(self, *args, **kwargs)

    def clear(self) -> None:
        self._rows = None
        dict.clear(self)

    def __or__(self, other: Any) -> Any:
        self._fill()
        return dict.__or__(self, other)

    def __ror__(self, other: Any) -> Any:
        self._fill()
        return dict.__ror__(self, other)

    def __ior__(self, other: Any) -> StepInfo:
        self._fill()
        return dict.__ior__(self, other)


#: The per-rider quantities ``get_attr`` reads from the simulation (name → the batch's reader),
#: one value per rider; none can be set.
RIDER_ATTRS = {"omega_ref": "omega_refs", "state": "states", "episode_steps": "episode_steps"}


class IwaseAstromVecEnv(VecEnv):
    """``num_envs`` Iwase-Åström riders as an SB3 ``VecEnv`` (observation, action, reward and
    episode rules: :class:`unirider.env.IwaseAstromEnv`).

    ``infos[i]`` holds every per-step quantity of :data:`unirider.env.INFO_NAMES` when
    ``full_info=True`` (the default; a :class:`StepInfo`, converted only as far as it is read);
    ``full_info=False`` keeps only the episode-end entries (``terminal_observation``,
    ``TimeLimit.truncated``, ``termination``). Either way :attr:`last_info` holds the step's
    info as a dict of arrays.

    ``get_attr``/``set_attr``/``env_method`` address the riders: ``get_attr("omega_ref")``,
    ``get_attr("state")`` and ``get_attr("episode_steps")`` are per rider; any other name is
    an attribute of this VecEnv, the same for every rider. ``env_method("render")`` gives
    each rider's frame.
    """

    @takes_env_options
    def __init__(
        self,
        num_envs: int,
        task: str = "ride",
        *,
        seed: int | None = None,
        num_threads: int | None = None,
        render_mode: str | None = None,
        full_info: bool = True,
        **options: Any,
    ) -> None:
        check_render_mode(render_mode)
        self._batch = EnvOptions.of(task, **options).make_batch(
            num_envs, num_threads=num_threads, autoreset="same_step", seed=seed
        )
        self.task = task
        self.render_mode = render_mode
        self.full_info = bool(full_info)
        self._last_rows: np.ndarray | None = None
        self._last_info: dict[str, np.ndarray] | None = None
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
    def last_info(self) -> dict[str, np.ndarray]:
        """The last step's info as a dict of (num_envs,) float64 columns ({} before a step)."""
        if self._last_info is None:
            rows = self._last_rows
            self._last_info = {} if rows is None else {name: rows[:, k] for k, name in enumerate(INFO_NAMES)}
        return self._last_info

    @property
    def num_threads(self) -> int:
        return self._batch.num_threads

    # --- the VecEnv protocol ---

    def reset(self) -> np.ndarray:
        seeds = self._seeds
        if any(s is not None for s in seeds):
            if all(s is not None for s in seeds):
                self._batch.reset(seed=check_seeds(seeds, self.num_envs))
            else:  # only some riders reseeded: reseed those, keep the others' streams
                mask = np.array([s is not None for s in seeds])
                self._batch.reset(seed=check_seeds([0 if s is None else s for s in seeds], self.num_envs), mask=mask)
                self._batch.reset(mask=~mask)
        else:
            self._batch.reset()
        self._reset_seeds()
        self._reset_options()
        self._started = True
        self.reset_infos = [{} for _ in range(self.num_envs)]
        self._last_rows, self._last_info = None, None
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
        self._last_rows, self._last_info = info, None
        infos: list[dict[str, Any]]
        if self.full_info:
            infos = StepInfo.of_step(info)  # each filled only if read whole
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
        """Seeds for the next reset: rider i gets (seed + i, i). ``seed``: an int (a float or a
        bool is refused, not truncated) with seed + num_envs − 1 < 2**64, or None (a random one)."""
        if seed is not None:
            check_seed(seed)
            check_seed(int(seed) + self.num_envs - 1, f"seed + {self.num_envs - 1} (the last rider's)")
            seed = int(seed)
        return super().seed(seed)

    def _rider_values(self, attr_name: str) -> np.ndarray | None:
        """The per-rider quantity ``attr_name`` of ``RIDER_ATTRS`` over the riders, else None."""
        reader = RIDER_ATTRS.get(attr_name)
        return None if reader is None else getattr(self._batch, reader)()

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

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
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


class MixtureVecEnv(VecEnv):
    """Several native VecEnvs (each its own task and configuration) side by side as one SB3
    ``VecEnv``: riders 0 … n₀ − 1 are the first part's, the next n₁ the second's, and so on.

    A multi-task batch for one policy: every part has the same observation and action sizes
    (the parts' observation boxes are joined, each bound the widest of the parts'), and each
    step steps every part. Seeds go to the riders in that order: ``seed(s)`` gives rider i
    (over all the parts) the seed s + i, as SB3 seeds any VecEnv. ``get_attr("task")`` and the
    per-rider quantities of :class:`IwaseAstromVecEnv` (``omega_ref``, ``state``,
    ``episode_steps``) are per rider, joined over the parts; :attr:`parts` holds the parts.
    """

    def __init__(self, parts: Sequence[IwaseAstromVecEnv]) -> None:
        parts = list(parts)
        if not parts:
            raise ValueError("a MixtureVecEnv needs at least one part")
        first = parts[0]
        for p in parts[1:]:
            if p.observation_space.shape != first.observation_space.shape:
                raise ValueError(
                    f"parts observe different sizes: {first.task!r} {first.observation_space.shape}, "
                    f"{p.task!r} {p.observation_space.shape}"
                )
            if p.action_space != first.action_space:
                raise ValueError(
                    f"parts act differently: {first.task!r} {first.action_space}, {p.task!r} {p.action_space}"
                )
        low = np.min([p.observation_space.low for p in parts], axis=0)
        high = np.max([p.observation_space.high for p in parts], axis=0)
        self.parts = parts
        self._sizes = [p.num_envs for p in parts]
        self._bounds = np.cumsum([0, *self._sizes])
        observation_space = gym.spaces.Box(low, high, dtype=first.observation_space.dtype)
        self.render_mode = first.render_mode
        super().__init__(int(self._bounds[-1]), observation_space, first.action_space)
        self.tasks = [p.task for p in parts for _ in range(p.num_envs)]

    def _split(self, values: Sequence[Any]) -> list[Sequence[Any]]:
        return [values[a:b] for a, b in zip(self._bounds[:-1], self._bounds[1:], strict=True)]

    def reset(self) -> np.ndarray:
        for part, seeds, options in zip(self.parts, self._split(self._seeds), self._split(self._options), strict=True):
            part._seeds = list(seeds)
            part._options = list(options)
        obs = np.concatenate([p.reset() for p in self.parts])
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [info for p in self.parts for info in p.reset_infos]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        actions = check_actions(actions, self.num_envs)
        for part, a in zip(self.parts, self._split(actions), strict=True):
            part.step_async(a)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        results = [p.step_wait() for p in self.parts]
        obs, rewards, dones = (np.concatenate([r[k] for r in results]) for k in range(3))
        return obs, rewards, dones, [info for r in results for info in r[3]]

    def close(self) -> None:
        for p in self.parts:
            p.close()

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seeds for the next reset: rider i (over every part) gets seed + i."""
        if seed is not None:
            check_seed(seed)
            check_seed(int(seed) + self.num_envs - 1, f"seed + {self.num_envs - 1} (the last rider's)")
            seed = int(seed)
        return super().seed(seed)

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        idx = list(self._get_indices(indices))
        if attr_name == "task":
            return [self.tasks[i] for i in idx]
        if attr_name in RIDER_ATTRS:
            values = np.concatenate([p._rider_values(attr_name) for p in self.parts])
            return [values[i] for i in idx]
        value = getattr(self, attr_name)
        return [value for _ in idx]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Sets an attribute of this VecEnv (shared by every rider)."""
        if attr_name == "task" or attr_name in RIDER_ATTRS:
            raise AttributeError(f"{attr_name!r} is a per-rider quantity of the simulation and cannot be set")
        setattr(self, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        idx = list(self._get_indices(indices))
        if method_name == "render":
            frames = [f for p in self.parts for f in p.env_method("render")]
            return [frames[i] for i in idx]
        result = getattr(self, method_name)(*method_args, **method_kwargs)
        return [result for _ in idx]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [f for p in self.parts for f in p.get_images()]

    def __repr__(self) -> str:
        inside = ", ".join(f"{p.task}: {p.num_envs}" for p in self.parts)
        return f"MixtureVecEnv({{{inside}}})"
