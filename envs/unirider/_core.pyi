"""Type stubs for the native module ``unirider._core``."""

from collections.abc import Sequence
from os import PathLike
from typing import Any, Literal, TypedDict

import numpy as np
from numpy.typing import ArrayLike, NDArray

__version__: str
#: The baseline controllers' names: ``Batch(config={"controller": ...})`` and ``baseline_actions``.
CONTROLLERS: tuple[str, ...]
#: Older names still accepted wherever a controller is named (``"lqr"`` → ``"trim_lqr"``, …).
CONTROLLER_ALIASES: dict[str, str]

class _FieldSpec(TypedDict):
    """One field of a record the core declares once: name, numpy dtype, unit and doc."""

    name: str
    dtype: str
    unit: str
    doc: str

class _ObservationFieldSpec(_FieldSpec):
    """An observation entry, with the block it belongs to ("base": in every observation)."""

    block: str

INFO_FIELDS: tuple[_FieldSpec, ...]
OBSERVATION_FIELDS: tuple[_ObservationFieldSpec, ...]
EPISODE_FIELDS: tuple[_FieldSpec, ...]
TERMINATION_NAMES: tuple[str, ...]

class _ConfigFieldSpec(TypedDict):
    """One configuration field as the core declares it: name, type ("float", "int", "bool",
    "str", "str or null", "mapping or null"), the names a str field takes, the bound of a
    number field (as text, and each end with whether it is open), unit, doc and the default
    of each task (the names of ``TASKS``)."""

    name: str
    type: str
    names: list[str] | None
    bound: str | None
    low: tuple[float, bool] | None
    high: tuple[float, bool] | None
    unit: str
    doc: str
    default: dict[str, Any]

CONFIG_FIELDS: tuple[_ConfigFieldSpec, ...]
TASKS: tuple[str, ...]
"""The tasks' names (``Task`` in the core's env/task.rs): the ``task`` argument of every env."""

# <config:begin> generated from CONFIG_FIELDS (the doc-tables tool; CONTRIBUTING.md)
class _Config(TypedDict, total=False):
    """The ``config`` overrides (docs/config.md), generated from ``CONFIG_FIELDS``."""

    control_period: float
    physics_dt: float
    time_limit: float
    speed_min: float
    speed_max: float
    speed_step: float
    start: Literal["trim", "upright", "orbit"]
    trim_points: int
    noise_theta_s: float
    noise_phi: float
    noise_theta_b: float
    noise_theta_w_dot: float
    noise_theta_s_dot: float
    noise_phi_dot: float
    noise_theta_b_dot: float
    theta_s_limit: float
    theta_b_limit: float
    reach_limit: float
    crossing_epsilon: float
    crossing_pay: Literal["window", "bucket"]
    crossing_window: float
    crossing_cap: float
    w_upright: float
    upright_theta_s_scale: float
    upright_theta_b_scale: float
    w_speed: float
    speed_scale: float
    w_crossing: float
    w_effort: float
    w_action_rate: float
    w_action_rate_abs: float
    w_violation: float
    w_pull: float
    actuator: Literal["direct", "muscle"]
    muscle_activation_time: float
    muscle_deactivation_time: float
    pedal_mode: Literal["project", "clip", "free"]
    controller: Literal["trim_lqr", "split_lqr", "mpc", "orbit_lqr", "muscle_lqr"] | None
    mpc_horizon: int
    mpc_samples: int
    mpc_sigma: float
    mpc_seed: int
    mpc_screen: bool
    mpc_rescue_horizon: int
    mpc_rescue_samples: int
    mpc_rescue_time: float
    mpc_clairvoyant: bool
    mpc_nominal: Literal["trim_lqr", "orbit_lqr", "by_speed"]
    orbit_torque_scale: float
    bodies: dict[str, Any] | None
    observe_body: bool
    push_impulse_min: float
    push_impulse_max: float
    push_duration: float
    push_start: float
    push_interval: float
    push_direction: Literal["both", "forward", "backward"]
    speed_profile: Literal["none", "steps", "ramps", "both"]
    speed_change_interval: float
    speed_ramp_rate: float

# <config:end>

class Model:
    """The Iwase-Åström rider model (physics core for one rider)."""

    # The binding takes a dict (a PyDict), not any Mapping: other mappings raise TypeError.
    def __init__(self, overrides: dict[str, float | str] | None = None) -> None: ...
    @staticmethod
    def from_file(path: str | PathLike[str]) -> Model: ...
    @staticmethod
    def from_body(height: float | None = None, mass: float | None = None, **opts: float | str) -> Model: ...
    @property
    def params(self) -> dict[str, float | str]: ...
    def accelerations(self, q: ArrayLike, qd: ArrayLike, tau: ArrayLike) -> NDArray[np.float64]: ...
    def saddle(self, q: ArrayLike, qd: ArrayLike, tau: ArrayLike) -> dict[str, float]: ...
    def pedal_forces(self, q: ArrayLike, qd: ArrayLike, tau: ArrayLike) -> NDArray[np.float64]: ...
    def pedal_affine(self, q: ArrayLike, qd: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]: ...
    def energy(self, q: ArrayLike, qd: ArrayLike) -> tuple[float, float]: ...
    def constraint_forces(self, q: ArrayLike, qd: ArrayLike, tau: ArrayLike) -> NDArray[np.float64]: ...
    def positions(self, q: ArrayLike) -> dict[str, NDArray[np.float64]]: ...
    def simulate(
        self,
        q0: ArrayLike,
        qd0: ArrayLike,
        tau: ArrayLike | None = None,
        t_end: float = 1.0,
        dt: float = 0.001,
        controller: Any | None = None,
        control_period: float = 0.01,
        pedal_mode: str | None = None,
    ) -> dict[str, Any]: ...

# --- controllers (spec §8; rust/unirider-py/src/control.rs) ---

def trim(omega: float, theta_w: float, model: Model | None = None) -> dict[str, Any]: ...
def trim_table(omega: float, n: int = 72, model: Model | None = None) -> list[dict[str, Any]]: ...
def orbit(
    omega: float,
    model: Model | None = None,
    *,
    n: int = 0,
    substeps: int = 5,
    pedal_min: float = 5.0,
    saddle_min: float = 150.0,
    cp_max: float = 0.05,
    reach_max: float = 0.97,
    cp_weight: float = 1.0,
    max_iterations: int = 150,
) -> dict[str, Any]: ...
def transient(
    omega: float,
    q0: ArrayLike,
    qd0: ArrayLike,
    steps: int,
    model: Model | None = None,
    *,
    pedal_min: float = 0.0,
    saddle_min: float = 1.0,
    cp_max: float = 0.1,
    reach_max: float = 0.97,
    cp_weight: float = 1.0,
    max_iterations: int = 150,
) -> dict[str, Any]: ...
def baseline_actions(kind: str, obs: ArrayLike, model: Model | None = None) -> NDArray[np.float32]: ...
def linearize(
    q: ArrayLike, qd: ArrayLike, tau: ArrayLike, model: Model | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]: ...
def zoh(a: ArrayLike, b: ArrayLike, ts: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]: ...
def dare(a: ArrayLike, b: ArrayLike, q: ArrayLike, r: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]: ...
def care(a: ArrayLike, b: ArrayLike, q: ArrayLike, r: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]: ...

class TrimLQR:
    """Trim-scheduled discrete LQR with push-only allocation (spec §8.2)."""

    def __init__(self, omega: float, model: Model | None = None) -> None: ...
    @property
    def omega(self) -> float: ...
    @property
    def theta_w0(self) -> float: ...
    def reset(self, q0: ArrayLike) -> None: ...
    def act(self, q: ArrayLike, qd: ArrayLike, t: float) -> NDArray[np.float64]: ...
    def step(self, q: ArrayLike, qd: ArrayLike, t: float) -> dict[str, Any]: ...
    def gains(self) -> NDArray[np.float64]: ...
    def angles(self) -> NDArray[np.float64]: ...
    def predict(
        self, obs: ArrayLike, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[NDArray[np.float32], None]: ...

class OrbitLQR:
    """The periodic LQR around the orbit at reference speed ω, with push-only allocation."""

    def __init__(self, omega: float, model: Model | None = None) -> None: ...
    @property
    def omega(self) -> float: ...
    @property
    def theta_w0(self) -> float: ...
    def reset(self, q0: ArrayLike) -> None: ...
    def act(self, q: ArrayLike, qd: ArrayLike, t: float) -> NDArray[np.float64]: ...
    def orbit(self) -> dict[str, Any]: ...
    def gains(self) -> NDArray[np.float64]: ...
    def predict(
        self, obs: ArrayLike, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[NDArray[np.float32], None]: ...

class MuscleLQR:
    """The trim LQR for a body with muscles (``actuator="muscle"``): the LQR on the state
    augmented with the muscles' net torque, then the excitation that makes the muscles produce
    it (rust/unirider/src/control/muscle_lqr.rs). ``act`` is refused: it needs the activations."""

    def __init__(self, omega: float, model: Model | None = None) -> None: ...
    @property
    def omega(self) -> float: ...
    @property
    def theta_w0(self) -> float: ...
    def reset(self, q0: ArrayLike) -> None: ...
    def act(self, q: ArrayLike, qd: ArrayLike, t: float) -> NDArray[np.float64]: ...
    def act_with_muscles(
        self, q: ArrayLike, qd: ArrayLike, t: float, activations: ArrayLike
    ) -> NDArray[np.float64]: ...
    def gains(self) -> NDArray[np.float64]: ...
    def predict(
        self, obs: ArrayLike, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[NDArray[np.float32], None]: ...

class SplitLQR:
    """The paper's split LQR (spec §8.1)."""

    def __init__(self, omega: float, model: Model | None = None) -> None: ...
    @property
    def omega(self) -> float: ...
    @property
    def theta_w0(self) -> float: ...
    def reset(self, q0: ArrayLike) -> None: ...
    def act(self, q: ArrayLike, qd: ArrayLike, t: float) -> NDArray[np.float64]: ...
    def gains(self) -> dict[str, NDArray[np.float64]]: ...
    def predict(
        self, obs: ArrayLike, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[NDArray[np.float32], None]: ...

class MPC:
    """Predictive sampling around the trim LQR, or with ``nominal="orbit_lqr"`` the orbit LQR, or
    with ``nominal="by_speed"`` the trim LQR below 2.5 rad/s and the orbit LQR from there on
    (rust/unirider/src/control/mpc.rs)."""

    def __init__(
        self,
        omega: float,
        horizon: int = 30,
        samples: int = 32,
        sigma: float = 0.3,
        knots: int = 4,
        relax: float = 0.9,
        screen: bool = True,
        seed: int = 0,
        pedal_mode: str = "project",
        model: Model | None = None,
        nominal: str = "trim_lqr",
    ) -> None: ...
    @property
    def omega(self) -> float: ...
    @property
    def theta_w0(self) -> float: ...
    @property
    def settings(self) -> dict[str, Any]: ...
    def reset(self, q0: ArrayLike) -> None: ...
    def act(self, q: ArrayLike, qd: ArrayLike, t: float) -> NDArray[np.float64]: ...
    def predict(
        self, obs: ArrayLike, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[NDArray[np.float32], None]: ...

# --- the batched environment (rust/unirider-py/src/env.rs) ---

class Batch:
    """N riders stepped in parallel in Rust, writing into numpy arrays it owns.

    ``obs``, ``rewards``, ``terminated``, ``truncated``, ``info`` and ``terminal_obs`` are the
    same array objects after every call (overwritten in place): copy what you keep.
    """

    info_names: list[str]
    termination_names: list[str]
    episode_stat_names: list[str]
    @property
    def observation_names(self) -> list[str]: ...
    @property
    def observation_size(self) -> int: ...
    def __init__(
        self,
        num_envs: int,
        task: str = "ride",
        seed: int | None = None,
        first_rider: int = 0,
        num_threads: int = 0,
        autoreset: str = "next_step",
        params: dict[str, float | str] | None = None,
        config: _Config | dict[str, Any] | None = None,
    ) -> None: ...
    def step(self, actions: ArrayLike) -> None: ...
    def reset(self, seed: int | Sequence[int] | None = None, mask: ArrayLike | None = None) -> None: ...
    @property
    def obs(self) -> NDArray[np.float32]: ...
    @property
    def rewards(self) -> NDArray[np.float64]: ...
    @property
    def terminated(self) -> NDArray[np.bool_]: ...
    @property
    def truncated(self) -> NDArray[np.bool_]: ...
    @property
    def info(self) -> NDArray[np.float64]: ...
    @property
    def terminal_obs(self) -> NDArray[np.float32]: ...
    @property
    def num_envs(self) -> int: ...
    @property
    def num_threads(self) -> int: ...
    @property
    def first_rider(self) -> int: ...
    @property
    def autoreset(self) -> str: ...
    @property
    def task(self) -> str: ...
    @property
    def config(self) -> dict[str, Any]: ...
    @property
    def params(self) -> dict[str, float | str]: ...
    @property
    def model(self) -> Model: ...
    @property
    def lanes(self) -> bool: ...
    @lanes.setter
    def lanes(self, on: bool) -> None: ...
    @property
    def substeps(self) -> int: ...
    @property
    def max_steps(self) -> int: ...
    @property
    def weight(self) -> float: ...
    def observation_bounds(self) -> tuple[NDArray[np.float32], NDArray[np.float32]]: ...
    def states(self) -> NDArray[np.float64]: ...
    def omega_refs(self) -> NDArray[np.float64]: ...
    def rider_weights(self) -> NDArray[np.float64]: ...
    def rider_params(self, i: int) -> dict[str, float | str]: ...
    def episode_steps(self) -> NDArray[np.uint64]: ...
    def episode_stats(self) -> NDArray[np.float64]: ...
    def info_dicts(self) -> list[dict[str, float | int | bool]]: ...
    def push(self, i: int, impulse: float) -> None: ...
    def set_speed(self, i: int, speed: float) -> None: ...
    def snapshot(self) -> str: ...
    def restore(self, snapshot: str) -> None: ...
