"""How a rider pedals, in cycling biomechanics' measures, from an episode's crank angle and the
info row's crank torques (``crank_torque_L/R``: each foot's force on its crank pin times its
lever about the axle, + driving the wheel forward) and total pedal forces (``pedal_total_L/R``).

Over the episode's whole revolutions from the start (the steps until the wheel has turned
⌊|θw(T) − θw(0)| / 2π⌋ turns net; none: every measure is NaN, as a rider that stands still or
rocks does not pedal a revolution), with each step's crank work W = τ̄ Δθw (τ̄ the step's
trapezoid mean, per foot):

- ``downstroke_work_frac``: the share of the feet's positive work done while their pedal goes
  down (the pedal's height r_p cos(θw + kπ) falls over the step: sin(θ) Δθw > 0 at the step's
  middle angle), whichever way the wheel turns. Elite cyclists do 96–99 % of their work in the
  downstroke (Kautz et al. 1991).
- ``force_effectiveness``: the index of effectiveness, the effective (tangential, along the
  crank's motion) force integrated over the crank angle over the total force integrated likewise,
  both feet together: Σ W / (r_p Σ |F| |Δθw|). About 48 % in trained cyclists and 32 % in novices
  at 90 rpm, falling with cadence (Bini et al. 2013).
- ``crank_work_J``: the feet's net work on the cranks over those revolutions, and
  ``pedal_revolutions`` how many there were.
"""

from __future__ import annotations

import math

import numpy as np

#: The episode row's pedalling columns, in order.
COLUMNS = ("pedal_revolutions", "crank_work_J", "downstroke_work_frac", "force_effectiveness")


def whole_revolutions(theta_w: np.ndarray) -> tuple[int, int]:
    """(turns, rows): the whole net turns of the crank from row 0, and how many rows (from row 0)
    it took the crank to complete them (0 rows where it never completed one)."""
    travel = np.abs(np.asarray(theta_w, np.float64) - theta_w[0])
    turns = int(travel[-1] // (2 * math.pi)) if len(travel) else 0
    if turns == 0:
        return 0, 0
    return turns, int(np.argmax(travel >= turns * 2 * math.pi)) + 1


def pedalling(theta_w: np.ndarray, torque: np.ndarray, total: np.ndarray, r_p: float) -> dict[str, float]:
    """The pedalling measures (``COLUMNS``) of one episode: ``theta_w`` the crank angle of every
    row (T+1, unwrapped: the wheel angle θw, the left crank's angle from top dead centre; the
    right crank is half a turn on), ``torque`` and ``total`` each foot's crank torque and total
    pedal force per row (T+1, 2), ``r_p`` the crank length (m)."""
    turns, rows = whole_revolutions(theta_w)
    if turns == 0:
        return {"pedal_revolutions": 0.0, **{k: float("nan") for k in COLUMNS[1:]}}
    theta = np.asarray(theta_w[:rows], np.float64)
    d_theta = np.diff(theta)[:, None]
    mid = 0.5 * (theta[1:] + theta[:-1])[:, None] + np.array([0.0, math.pi])
    tau = 0.5 * (torque[1:rows] + torque[: rows - 1])
    force = 0.5 * (total[1:rows] + total[: rows - 1])
    work = tau * d_theta
    positive = np.maximum(work, 0.0)
    down = np.sin(mid) * d_theta > 0
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = positive[down].sum() / positive.sum()
        effectiveness = work.sum() / (r_p * (force * np.abs(d_theta)).sum())
    return {
        "pedal_revolutions": float(turns),
        "crank_work_J": float(work.sum()),
        "downstroke_work_frac": float(frac),
        "force_effectiveness": float(effectiveness),
    }
