"""The single-rider Gymnasium environment, and the helpers its vector forms share."""

from __future__ import annotations

import inspect
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, fields
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from unirider._core import INFO_FIELDS, TASKS, Batch  # noqa: F401  (TASKS: re-exported)

__all__ = [
    "EnvOptions",
    "IwaseAstromEnv",
    "OPTION_NAMES",
    "INFO_NAMES",
    "LATEST_VERSION",
    "RESET_OPTIONS",
    "TERMINATION_NAMES",
    "VERSIONS",
    "make_batch",
    "scale_actions",
    "version_config",
]

#: Names of the per-step info entries (``info[name]``), in the order of ``Batch.info``.
INFO_NAMES: tuple[str, ...] = tuple(Batch.info_names)
#: ``info["termination"]`` codes, by code: why an episode ended.
TERMINATION_NAMES: tuple[str, ...] = tuple(Batch.termination_names)

# The dtype of each info entry, as the core's schema declares it.
_BOOL_INFO = frozenset(f["name"] for f in INFO_FIELDS if f["dtype"] == "bool")
_INT_INFO = frozenset(f["name"] for f in INFO_FIELDS if f["dtype"] == "int64")
#: The reset options the vector forms accept.
RESET_OPTIONS = frozenset({"reset_mask"})

#: The environment's versions (``unirider/IwaseAstrom-v<N>``): the fields of the task preset
#: that bring back version N, applied under the user's own ``config``. The latest version is
#: the core's preset itself. v1 changed the reward: crossings are paid once per window of
#: ``crossing_window`` seconds instead of each up to ``crossing_cap`` per second, the action
#: rate has a first-order term (``w_action_rate_abs``), and ``w_crossing`` is 2 — so that no
#: dither pays (docs/results.md, "A reward that dither cannot farm").
VERSIONS: dict[int, dict[str, Any]] = {
    0: {"crossing_pay": "bucket", "w_crossing": 1.0, "w_action_rate_abs": 0.0, "w_pull": 0.0, "actuator": "direct"},
    1: {},
}
LATEST_VERSION = max(VERSIONS)


def version_config(version: int | None) -> dict[str, Any]:
    """The preset fields that make the latest environment version ``version`` (None: latest)."""
    if version is None:
        return {}
    if isinstance(version, bool) or not isinstance(version, (int, np.integer)) or int(version) not in VERSIONS:
        raise ValueError(f"version must be one of {sorted(VERSIONS)} (or None for the latest), got {version!r}")
    return dict(VERSIONS[int(version)])


@dataclass(frozen=True)
class EnvOptions:
    """The options every form of the environment takes, declared once here: ``IwaseAstromEnv``,
    ``IwaseAstromVectorEnv``, the SB3 ``IwaseAstromVecEnv``, :func:`make_batch` and RLlib's
    ``env_config`` take exactly these keywords (``takes_env_options`` shows them in their
    signatures). ``pedal_mode``, ``controller``, ``control_period``, ``physics_dt`` and
    ``time_limit`` are shortcuts for fields of the task preset (``config``; ``pedal_mode`` is
    an environment rule, no model parameter: ``params={"pedal_mode": ...}`` is refused);
    ``params`` overrides model parameters; ``version`` is the environment version whose preset
    to start from (``VERSIONS``; None, the latest)."""

    task: str = "ride"
    pedal_mode: str | None = None
    controller: str | None = None
    control_period: float | None = None
    physics_dt: float | None = None
    time_limit: float | None = None
    params: Mapping[str, float | str] | None = None
    config: Mapping[str, Any] | None = None
    version: int | None = None

    @classmethod
    def of(cls, task: str = "ride", **options: Any) -> EnvOptions:
        """The options of a constructor's keywords; ``TypeError`` naming any unknown one."""
        unknown = sorted(set(options) - set(OPTION_NAMES))
        if unknown:
            # Python's own wording for an unknown keyword: wrappers that try a keyword and drop
            # it when refused (TorchRL's GymEnv and its ``frameskip``) match on it.
            names = ", ".join(repr(name) for name in unknown)
            raise TypeError(
                f"got an unexpected keyword argument {names}: unknown environment option(s) "
                f"(known: {', '.join(OPTION_NAMES)})"
            )
        return cls(task=task, **options)

    def make_batch(
        self,
        num_envs: int,
        *,
        seed: int | None = None,
        first_rider: int = 0,
        num_threads: int | None = None,
        autoreset: str = "next_step",
    ) -> Batch:
        """The native :class:`unirider._core.Batch` of these options. ``num_threads=None`` (or
        0) uses every core."""
        config = {**version_config(self.version), **dict(self.config or {})}
        for name in ("pedal_mode", "controller", "control_period", "physics_dt", "time_limit"):
            value = getattr(self, name)
            if value is not None:
                config[name] = value
        if config.get("controller") is None:
            config.pop("controller", None)
        if num_threads is None:
            num_threads = 0
        if isinstance(num_threads, bool) or not isinstance(num_threads, (int, np.integer)) or num_threads < 0:
            raise ValueError(f"num_threads must be an int >= 0 (0 = every core), got {num_threads!r}")
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an int >= 1, got {num_envs!r}")
        return Batch(
            int(num_envs),
            self.task,
            seed=seed,
            first_rider=first_rider,
            num_threads=int(num_threads),
            autoreset=autoreset,
            params=dict(self.params or {}),
            config=config,
        )


#: The keywords of every environment constructor (``EnvOptions``' fields).
OPTION_NAMES: tuple[str, ...] = tuple(f.name for f in fields(EnvOptions))


def takes_env_options(func: Callable[..., Any]) -> Callable[..., Any]:
    """Shows the ``EnvOptions`` behind a constructor's ``**options`` in its signature (for
    ``help`` and ``inspect.signature``), so that they are declared once, in ``EnvOptions``."""
    sig = inspect.signature(func)
    own = [p for p in sig.parameters.values() if p.kind is not inspect.Parameter.VAR_KEYWORD]
    names = {p.name for p in own}
    extra = [
        inspect.Parameter(f.name, inspect.Parameter.KEYWORD_ONLY, default=f.default, annotation=f.type)
        for f in fields(EnvOptions)
        if f.name not in names
    ]
    func.__signature__ = sig.replace(parameters=own + extra)  # type: ignore[attr-defined]
    return func


@takes_env_options
def make_batch(
    num_envs: int,
    task: str = "ride",
    *,
    seed: int | None = None,
    first_rider: int = 0,
    num_threads: int | None = None,
    autoreset: str = "next_step",
    **options: Any,
) -> Batch:
    """A native :class:`unirider._core.Batch` from the environments' keyword arguments
    (``options``: the fields of :class:`EnvOptions`)."""
    return EnvOptions.of(task, **options).make_batch(
        num_envs, seed=seed, first_rider=first_rider, num_threads=num_threads, autoreset=autoreset
    )


def scale_actions(actions: np.ndarray, scale: float) -> np.ndarray:
    """The environment's action for an agent's: clipped to [-1, 1], times ``scale`` (a residual
    agent acts on a fraction of the torque limits). Every trainer and the evaluation scale
    through this one function."""
    return np.clip(actions, -1.0, 1.0) * scale


def single_spaces(batch: Batch) -> tuple[spaces.Box, spaces.Box]:
    """(observation space, action space) of one rider."""
    low, high = batch.observation_bounds()
    observation_space = spaces.Box(low, high, dtype=np.float32)
    action_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
    return observation_space, action_space


def check_actions(actions: Any, num_envs: int, *, single: bool = False) -> np.ndarray:
    """Actions as a finite float64 (num_envs, 3) array, or ``ValueError`` naming the problem."""
    try:
        a = np.asarray(actions, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"actions must be numbers, got {type(actions).__name__}: {e}") from None
    want = (3,) if single else (num_envs, 3)
    if a.shape != want:
        raise ValueError(f"action must have shape {want}, got {a.shape}")
    if not np.isfinite(a).all():  # (the method: half the cost of np.all on a step's few actions)
        bad = np.argwhere(~np.isfinite(a))[0]
        raise ValueError(f"actions must be finite: entry {tuple(int(i) for i in bad)} is {a[tuple(bad)]}")
    return a.reshape(num_envs, 3)


#: Reset seeds are unsigned 64-bit integers.
SEED_LIMIT = 2**64


def check_seed(seed: Any, name: str = "seed") -> int:
    """A reset seed as an int in [0, 2**64): a Python or numpy integer, never a bool or a float
    (``int()`` would read ``True`` as 1 and truncate 1.7 to 1), or ``ValueError`` naming it."""
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise ValueError(f"{name} must be an int in [0, 2**64), got {type(seed).__name__} {seed!r}")
    if not 0 <= int(seed) < SEED_LIMIT:
        raise ValueError(f"{name} = {int(seed)} must be in [0, 2**64)")
    return int(seed)


def check_seeds(seeds: Any, num_envs: int) -> list[int]:
    """One reset seed per rider (``check_seed`` of each), or ``ValueError`` naming the first bad one."""
    if isinstance(seeds, np.ndarray) and seeds.ndim != 1:
        raise ValueError(f"seed must be an int or a list of {num_envs} ints, got an array of shape {seeds.shape}")
    seeds = list(seeds)
    if len(seeds) != num_envs:
        raise ValueError(f"seed must be an int or a list of {num_envs} ints, got {len(seeds)} seeds")
    return [check_seed(s, f"seed[{i}]") for i, s in enumerate(seeds)]


def info_arrays(info: np.ndarray) -> dict[str, np.ndarray]:
    """The (N, K) info matrix as a dict of (N,) arrays with their natural dtypes."""
    out: dict[str, np.ndarray] = {}
    for k, name in enumerate(INFO_NAMES):
        column = info[:, k]
        if name in _BOOL_INFO:
            out[name] = column != 0.0
        elif name in _INT_INFO:
            out[name] = column.astype(np.int64)
        else:
            out[name] = column
    return out


def info_dict(row: np.ndarray) -> dict[str, Any]:
    """One rider's info row as a dict of Python scalars."""
    values = row.tolist()
    out: dict[str, Any] = {}
    for name, v in zip(INFO_NAMES, values, strict=True):
        if name in _BOOL_INFO:
            out[name] = v != 0.0
        elif name in _INT_INFO:
            out[name] = int(v)
        else:
            out[name] = v
    return out


#: The render modes of every form of the environment.
RENDER_MODES = ("rgb_array", "human")


def check_render_mode(render_mode: str | None) -> None:
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ValueError(f"render_mode must be None or one of {list(RENDER_MODES)}, got {render_mode!r}")


def render_fps(batch: Batch) -> int:
    """The frame rate of real time: one frame per control step."""
    return max(1, round(1.0 / batch.config["control_period"]))


class Frames:
    """The riders' frames of a batch, for every form of the environment.

    The :class:`unirider.render.Renderer` is made on first use (``unirider.render`` imports
    Pillow, and its window is opened only for ``"human"``) and is left out of pickles.
    """

    def __init__(self) -> None:
        self._renderer: Any = None

    def draw(self, batch: Batch, riders: Iterable[int]) -> list[np.ndarray]:
        """One RGB frame per rider of ``riders``."""
        if self._renderer is None:
            from unirider.render import Renderer

            self._renderer = Renderer(batch.model, fps=render_fps(batch))
        states = batch.states()
        return [self._renderer.draw_rider(batch, i, states) for i in riders]

    def show(self, batch: Batch, rider: int = 0) -> None:
        """Shows one rider's frame in the window (``"human"``)."""
        frame = self.draw(batch, [rider])[0]
        self._renderer.show(frame)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self) -> dict[str, Any]:
        return {"_renderer": None}


def check_options(options: Mapping[str, Any] | None, allowed: frozenset[str] = frozenset()) -> dict[str, Any]:
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise ValueError(f"options must be a dict, got {type(options).__name__}")
    unknown = set(options) - allowed
    if unknown:
        known = ", ".join(sorted(allowed)) or "none"
        raise ValueError(f"unknown reset option(s) {sorted(unknown)} (known: {known})")
    return dict(options)


class IwaseAstromEnv(gym.Env[np.ndarray, np.ndarray]):
    """A human riding a unicycle: the Iwase-Åström model (paper §III) in a Rust core.

    The rider sits on the saddle of a unicycle: the hip rolls on the saddle on an arc, the
    upper body turns about the hip joint, and both legs, each a two-link chain, push the
    pedals of a crank rigid with the wheel. The feet only push (no clips). Three hip torques
    drive it: on the upper body and on each thigh.

    ## Action Space

    ``Box(-1, 1, (3,), float32)``: (τb, τtL, τtR) / (τb_max, τt_max, τt_max), 150 N·m each
    by default. Entries outside [-1, 1] are clipped (``info["action_clipped"]``); NaN, inf
    or a wrong shape raise ``ValueError`` before anything is stepped. With
    ``controller="trim_lqr" | "split_lqr"`` the torque is the controller's command plus
    action·τmax (residual RL), clipped to the limits.

    The feet only push (spec §6, ``pedal_mode``): ``"project"`` (default) replaces the torque,
    at every physics sub-step, by the closest one (in units of the torque limits) with both
    pedal forces ≥ 0; ``"clip"`` keeps τt ≥ 0 only (the paper's rule); ``"free"`` enforces
    nothing. ``info["action_altered"]`` tells whether the applied torque differs from the
    command, ``info["pedal_violation"]`` the largest remaining pull of the feet (N).

    ## Observation Space

    ``Box(low, high, (20,), float32)`` (26 with ``config={"actuator": "muscle"}``: entries 20–25
    are the agonist and antagonist activations of τb, τtL, τtR in [0, 1]); W = total weight of
    rider and unicycle (627 N):

    | index | observation | bounds |
    |---|---|---|
    | 0, 1 | sin θw, cos θw (crank angle of the left pedal; θw = 0 is straight up) | ±1 |
    | 2 | θs, saddle angle [rad] (clockwise from vertical, + leans forward) | ±2·theta_s_limit |
    | 3 | φ = θh − θs, hip rolling angle on the saddle [rad] (cp = R φ) | ±2·saddle_half_length/R |
    | 4 | θb, upper-body angle [rad] | ±2·theta_b_limit |
    | 5 | θ̇w [rad/s] | ±100 |
    | 6–8 | θ̇s, φ̇, θ̇b [rad/s] | ±50 |
    | 9 | ω_ref, reference wheel speed [rad/s] | the task's range ± 1 |
    | 10 | θ̇w − ω_ref, speed error [rad/s] | ±100 |
    | 11 | θw − (θw0 + ω_ref t), wheel-angle error [rad] | ±10 (clipped) |
    | 12 | t / time_limit | [0, 1] |
    | 13 | mbp − cp [m] (0 where the MBP is undefined) | ±10 |
    | 14, 15 | P_L / W, P_R / W, pedal forces (push > 0) | ±20 |
    | 16 | f_saddle / W, saddle normal force | ±20 |
    | 17–19 | previous action | ±1 |

    Entries 13–16 are evaluated at the new state with the step's command held (at reset:
    with the start posture's trim torques). Every bound is finite: angles at twice their
    termination limit (a terminal state can overshoot it), rates and forces at generous clips
    that only a failing rider reaches. Values are clipped into the box and are never NaN. The
    layout is shared with the baseline controllers' ``predict``
    (``rust/unirider/src/physics/observation.rs``).

    ## Rewards

    Per control step (each term is in ``info["r_<term>"]``):

    | term | value | default weight |
    |---|---|---|
    | upright | ``w_upright · exp(−½[((θs − θs*)/σs)² + ((θb − θb*)/σb)²])`` | 1.0, σs = 0.05 rad, σb = 0.1 rad |
    | speed | ``w_speed · exp(−½(r_w (θ̇w − ω_ref)/σv)²)`` | 0.5, σv = 0.25 m/s |
    | crossing | ``w_crossing`` for the first MBP/CP crossing of each ``crossing_window`` | 2.0, 0.5 s |
    | effort | ``−w_effort · mean_k (τ_k/τ_k,max)²`` over the applied torques (sub-step mean) | 0.2 |
    | action rate | ``−mean_k [w_action_rate (Δa_k/2)² + w_action_rate_abs abs(Δa_k)/2]`` | 0.2, 3.0 |
    | violation | ``−w_violation · pedal_violation / W − w_pull · mean_k abs(τ_k − τ_k,applied)/τ_k,max`` | 1.0, 2.0 |

    θs*, θb* are the trim posture at the current crank angle and speed (the orbit's with
    ``start="orbit"``, as on the ``cruise`` task); on ``balance`` ω_ref = 0, the wheel near
    rest. A crossing is mbp − cp passing from below −ε to above +ε or back (ε =
    ``crossing_epsilon`` = 2 mm), its window on the episode clock. Δa_k = a_k − a_k,prev, the
    change of the action from the previous step. The violation term is what the pedal rule
    removed.

    An upright rider at the reference speed earns about 1.5 per step (150 per second). No
    scripted dither earns more per step than the plain trim LQR (docs/results.md).
    ``version=0`` (``unirider/IwaseAstrom-v0``) restores v0's reward: each crossing paid, at
    most ``crossing_cap`` = 6 per second, no absolute rate or pull terms.

    ## Starting State

    The trim posture (spec §8.2: θ̈s = θ̈h = θ̈b = 0, both feet pushing) of the episode's
    reference speed at a uniformly random crank angle, plus uniform noise of half-width
    (θs 0.02, φ 0.1, θb 0.05 rad; θ̇w 0.5, θ̇s 0.1, φ̇ 0.2, θ̇b 0.2 rad/s), redrawn until
    it is a valid state. ``task="ride"`` draws the reference speed per episode uniformly on
    0.5, 0.55, …, 1.5 m/s; ``"balance"`` uses 0; ``"paper"`` uses θ̇w = 10π rad/s (the paper's
    run, no speed noise; ``config={"start": "upright"}`` starts with every angle 0 as the
    paper does); ``"push"`` is ``"ride"`` with pushes on the upper body (``push_*`` fields,
    ``info["push_force"]``); ``"track"`` changes the reference speed during the episode
    (0–1.5 m/s, ``speed_profile``; docs/environment.md). ``"cruise"`` rides at human cadences,
    2.0, 2.5, …, 5.0 m/s (about 9–22 rad/s), and starts on that speed's periodic orbit
    (``unirider.control.orbit``) at a uniformly random step of its revolution plus the same
    noise; its upright term measures θs and θb from the orbit's posture at the crank angle
    instead of the trim's.

    ## Episode End

    Termination (``info["termination"]``, names in ``TERMINATION_NAMES``): |θs| >
    ``theta_s_limit`` (0.5 rad), |θb| > ``theta_b_limit`` (0.8 rad), |cp| >
    ``saddle_half_length`` (slid off, 0.12 m), f_saddle ≤ 0 (lifted off), a leg at ≥
    ``reach_limit`` (99 %) of its length, or a state outside the model (never propagated:
    the last valid state is kept). Truncation at ``time_limit`` (10 s = 1000 steps).

    ## Arguments

    ``gymnasium.make("unirider/IwaseAstrom-v1", task="ride", render_mode=None, pedal_mode=None,
    controller=None, control_period=None, physics_dt=None, time_limit=None, params=None,
    config=None, version=None)``: ``version`` picks an earlier version's preset (``VERSIONS``;
    the registered ids pass their own); ``control_period`` 0.01 s and ``physics_dt`` 0.002 s (RK4) by default;
    ``params`` overrides model parameters (spec §7), ``config`` any field of the task preset
    (``Batch(1, task).config`` lists them: weights, noise, limits, speeds).

    ## Info

    Every step: ``cp``, ``mbp`` and its components ``mbp_w``, ``mbp_h``, ``mbp_b``, ``mbp_q``,
    ``tau_s``, ``f_saddle``, ``f_saddle_t``, ``f_paper``, ``pedal_force_L``/``_R`` (N),
    ``crossing``, ``action_clipped``, ``action_altered``, ``pedal_violation`` (N),
    ``violation_steps`` (sub-steps with a violation), ``tau_b``/``tau_tL``/``tau_tR`` (applied,
    sub-step mean, N·m), ``omega_ref``, ``speed`` (m/s), ``leg_reach``, ``termination``, the
    reward terms ``r_*``, ``time`` and ``crossings`` (this episode).
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 100}

    @takes_env_options
    def __init__(self, task: str = "ride", render_mode: str | None = None, **options: Any) -> None:
        check_render_mode(render_mode)
        self._batch = EnvOptions.of(task, **options).make_batch(1, num_threads=1, autoreset="disabled", seed=0)
        self.task = task
        self.render_mode = render_mode
        self.observation_space, self.action_space = single_spaces(self._batch)
        self.metadata = {**self.metadata, "render_fps": render_fps(self._batch)}
        self._seeded = False
        self._frames = Frames()

    @property
    def batch(self) -> Batch:
        """The native one-rider batch behind this environment."""
        return self._batch

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        check_options(options)
        if seed is not None:
            self._batch.reset(seed=seed)
        elif not self._seeded:
            self._batch.reset(seed=int(self.np_random.integers(2**63)))
        else:
            self._batch.reset()
        self._seeded = True
        if self.render_mode == "human":
            self.render()
        return self._batch.obs[0].copy(), info_dict(self._batch.info[0])

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        if not self._seeded:
            raise RuntimeError("call reset() before step()")
        b = self._batch
        b.step(check_actions(action, 1, single=True))
        if self.render_mode == "human":
            self.render()
        return b.obs[0].copy(), float(b.rewards[0]), bool(b.terminated[0]), bool(b.truncated[0]), info_dict(b.info[0])

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn(
                "You are calling render method without specifying any render mode. "
                'Pass render_mode="rgb_array" or "human" to gymnasium.make.'
            )
            return None
        if self.render_mode == "human":
            self._frames.show(self._batch)
            return None
        return self._frames.draw(self._batch, [0])[0]

    def close(self) -> None:
        self._frames.close()
        super().close()
