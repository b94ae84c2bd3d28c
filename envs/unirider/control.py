"""Baseline controllers of the Iwase-Åström rider (spec MODEL.md §8), in the Rust core.

- :func:`trim`, :func:`trim_table`: push-only trims (§8.2 step 1) and their table over the
  crank circle.
- :class:`SplitLQR`: the paper's split LQR (§8.1), implemented literally. It does not ride
  this model: it falls within about 0.06 s at 10π and at 4 rad/s.
- :class:`TrimLQR`: the trim-scheduled discrete LQR with push-only allocation (§8.2), which
  rides 0–6 rad/s.

Both controllers work three ways: ``act(q, qd, t)`` (torques in N·m after ``reset(q0)``), as the
``controller=`` of :meth:`unirider.Model.simulate` (run natively, no Python per step), and as
SB3-style policies, ``predict(obs) -> (actions, None)``, on the environment's observation
(actions are τ/τmax clipped to [-1, 1], float32): ``TrimLQR(omega).predict`` is that controller,
its own gains at ``omega``, and refuses rows of another reference speed (their wheel-angle error
is measured against another reference). :class:`TrimLQRPolicy` and :class:`SplitLQRPolicy` are
the policies without a fixed speed, each row's own ω_ref (the in-batch controller's behaviour);
``CONTROLLERS`` names the in-batch controllers (``"trim_lqr"``, ``"split_lqr"``, ``"mpc"``,
``"orbit_lqr"``, ``"muscle_lqr"``).
- :class:`MPC`: predictive sampling around the trim LQR (or the orbit LQR), planning on copies of the rider with
  the exact model and the pedal rule (what a controller can achieve from a start). It keeps a
  plan from step to step: ``act`` after ``reset``, ``predict`` on one rider's consecutive
  observations, ``controller=`` of ``Model.simulate``, or ``controller="mpc"`` in the env.
- :func:`orbit`: a periodic orbit over one crank revolution at wheel speed ω (spec §8.3):
  riding at human cadences is a periodic motion, not a still posture.
- :func:`transient`: the torques that take a rider from a start (the paper's upright one)
  onto that orbit, the orbit's margins met throughout.
- :class:`OrbitLQR`: the periodic discrete LQR around that orbit, scheduled by crank angle,
  with the trim LQR's push-only allocation; it rides 15 and 18.5 rad/s from the orbit's start
  plus the ``ride`` task's start noise (``controller="orbit_lqr"`` in the environment).
- :class:`MuscleLQR`: the trim LQR for a body with muscles (``actuator="muscle"``): the LQR
  on the state augmented with the muscles' net torque, whose command is the excitation that
  makes the muscles produce the allocated torque (``controller="muscle_lqr"`` in an
  environment with muscles; it refuses one without). It reads the activations: ``act`` is
  refused, ``act_with_muscles(q, qd, t, activations)`` and ``predict(obs)`` take them.
``model=None`` means the default ``unirider.Model()`` everywhere.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from unirider import _core
from unirider._core import (
    CONTROLLERS,
    MPC,
    Model,
    MuscleLQR,
    OrbitLQR,
    SplitLQR,
    TrimLQR,
    care,
    dare,
    linearize,
    zoh,
)

__all__ = [
    "CONTROLLERS",
    "MPC",
    "MuscleLQR",
    "OrbitLQR",
    "SplitLQR",
    "SplitLQRPolicy",
    "TrimLQR",
    "TrimLQRPolicy",
    "care",
    "dare",
    "linearize",
    "orbit",
    "trim",
    "transient",
    "trim_table",
    "zoh",
]


def trim(omega: float, theta_w: float, model: Model | None = None) -> dict[str, Any]:
    """The push-only trim at wheel speed ``omega`` [rad/s] and crank angle ``theta_w`` [rad].

    Returns a dict with ``q`` (4,), ``qd`` (4,), ``tau`` (3,) [N·m], ``qdd`` (4,),
    ``pedal_forces`` (2,) [N], ``f_saddle`` [N] and ``exact`` (False in the dead windows,
    where no posture gives q̈ = 0 with both feet pushing at least 20 N).
    """
    return _core.trim(omega, theta_w, model)


def trim_table(omega: float, n: int = 72, model: Model | None = None) -> list[dict[str, Any]]:
    """Trims at the crank angles 2πi/n, i = 0..n-1 (built once per parameters, ω, n)."""
    return _core.trim_table(omega, n, model)


def orbit(omega: float, model: Model | None = None, **options: Any) -> dict[str, Any]:
    """The periodic orbit at wheel speed ``omega`` [rad/s], solved in the Rust core.

    One crank revolution, ``period`` = 2π/ω (the mean wheel speed is exactly ω), in ``n``
    control steps of ``dt_control`` = period/n (n even, dt_control close to the environment's
    10 ms), each integrated by RK4 with ``substeps`` sub-steps under the torques held over it:
    ``Model.simulate(q[k], qd[k], tau=tau[k], t_end=dt_control, dt=dt_control/substeps)`` ends
    at ``q[k+1]``, ``qd[k+1]`` (within ``max_defect``). Returns a dict with ``q``, ``qd``
    (n+1, 4; the last row is the first with θw + 2π), ``tau`` (n, 3) [N·m], at the start of
    every sub-step ``pedal_forces`` (n·substeps, 2) [N], ``f_saddle`` [N] and ``cp`` [m], and
    ``max_defect``, ``feasible``, ``margins_met``, ``iterations``.

    Options (keywords) and their defaults: ``n=0`` (automatic), ``substeps=5``, and the margins
    met at every sub-step, ``pedal_min=5`` N (both feet push), ``saddle_min=150`` N (seated),
    ``cp_max=0.05`` m (|cp|, inside the 0.12 m half saddle), ``reach_max=0.97`` (leg span over
    leg length); ``cp_weight=1`` weighs cp² against torque² in the objective;
    ``max_iterations=150``; ``pedal_min`` and ``saddle_min`` below the weight of rider and
    unicycle. |τ| stays within the model's limits. ``feasible`` is False when the margins cannot
    be met at this speed (then the orbit is the least-violating one found) or the orbit does not
    close within 1e-9; ``margins_met`` is True when every margin and torque limit is met,
    however closely it closes. Every number argument refuses booleans.
    Orbits are cached per parameters, options and ω; speeds above 8 rad/s continue from the
    orbit at the multiple of 5 rad/s below (solved and cached the same way).
    """
    return _core.orbit(omega, model, **options)


def transient(
    omega: float, q0: ArrayLike, qd0: ArrayLike, steps: int, model: Model | None = None, **options: Any
) -> dict[str, Any]:
    """The transient of ``steps`` control steps from ``q0``, ``qd0`` onto the orbit at ``omega``.

    Torques held over each control step (the orbit's ``dt_control``, RK4 with its 5 sub-steps)
    that take the rider from the start to a state of :func:`orbit`'s orbit at its defaults (the
    environment's; the state at the crank angle the wheel reaches turning at ω), with a foot
    only pushing (``pedal_min`` = 0 N), the rider seated (``saddle_min`` = 1 N), cp on the saddle
    (``cp_max`` = 0.1 m) and the legs within reach (``reach_max`` = 0.97) at every sub-step, and
    the torques within the model's limits. These are the physics' margins, not the orbit's: a
    start off the orbit may not meet the orbit's at its first instant. Solved by the orbit's SQP
    with its ends fixed, by continuation in the start: from the orbit's own state toward the
    given one, in rungs, each from the one before (``max_iterations`` per rung). The
    environment replays it exactly where the orbit's steps are its 10 ms, at ω = 2π / (n · 10 ms)
    (10π: n = 20).

    Returns a dict with ``reached`` (α ∈ [0, 1]: the farthest rung solved, whose start is
    x̄ + α (start − x̄), x̄ the orbit's state; 1 when the given start itself is), ``tau``
    (steps, 3) [N·m], ``q``, ``qd`` (steps + 1, 4: the torques replayed from that rung's start,
    fewer rows when the replay left the model's reach), per sub-step ``pedal_forces``,
    ``f_saddle``, ``cp``, the orbit's ``end`` state and ``end_step``, ``max_defect``,
    ``max_violation``, ``end_miss`` (how far the replay ends from the orbit), ``least_margin``,
    ``feasible``, ``iterations`` (of the last rung), ``dt_control``, ``substeps``.
    """
    return _core.transient(omega, q0, qd0, steps, model, **options)


class _Policy:
    """An SB3-style policy of a baseline that reads the reference speed from each row."""

    _kind = ""

    def __init__(self, model: Model | None = None) -> None:
        self.model = model

    def predict(
        self,
        obs: ArrayLike,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[np.float32], None]:
        """Actions (n, 3) (or (3,) for one observation) for observations (n, 20)."""
        return _core.baseline_actions(self._kind, obs, self.model), None

    def __repr__(self) -> str:
        return f"unirider.control.{type(self).__name__}()"


class TrimLQRPolicy(_Policy):
    """:class:`TrimLQR` as a policy on observations, one schedule per reference speed seen."""

    _kind = "trim_lqr"


class SplitLQRPolicy(_Policy):
    """:class:`SplitLQR` as a policy on observations."""

    _kind = "split_lqr"
