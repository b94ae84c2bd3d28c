"""A live ride: one rider of the Rust batch stepped by a policy on a real-time clock, with a
user's hands on it (push, reference speed, policy, pause, step, replay, reset).

``LiveRider`` is the ride: the batch (``unirider.evaluation.rollouts.episode_batch``, one rider,
one thread), the policy acting on its observation (any of the evaluation's, agents included),
the user's pushes and speed changes (the core's ``Batch.push`` and ``Batch.set_speed``), the
policy switched on the same state (the batch's snapshot restored into the new policy's batch),
and what a page shows: the rider's figure (``unirider.render.rider_figure``), its state, and
the last seconds of MBP and CP in a bounded ring buffer.

``RealTimeLoop`` advances it with the wall clock at a frame rate: each frame takes the control
steps that the elapsed time asks for, within a budget of the frame, and measures the real-time
factor (simulated over wall seconds) and the frame rate it holds. A policy too slow for real
time (the planner, on a slow core) rides slower than real time: the loop says so
(``RealTimeLoop.behind``) instead of skipping steps. Neither class needs a page: the page is
``unirider.viewer.live``.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

import unirider
from unirider.evaluation.agents import load_policy
from unirider.evaluation.policies import Policy
from unirider.evaluation.rollouts import INFO, TERMINATIONS, episode_batch
from unirider.render import RiderFigure, rider_figure

#: Seconds of MBP and CP the page's plot scrolls over.
HISTORY_S = 5.0
#: The loop's default frame rate (frames/s) and the share of a frame the steps may take.
FPS = 30.0
STEP_BUDGET = 0.8
#: Below this real-time factor the loop reports that the policy cannot hold real time.
BEHIND = 0.95


@dataclass
class Snapshot:
    """What a page shows of the ride at one moment."""

    episode: int
    time: float
    time_limit: float
    speed: float
    reference: float
    theta_s: float
    theta_b: float
    theta_b_dot: float
    mbp: float
    cp: float
    push_force: float
    ended: str | None  # why the episode ended (a termination, or "time limit"), None while riding
    policy: str


class LiveRider:
    """One rider ridden by ``policy`` on ``task`` (module doc). ``seed``: the starts are those
    of reset seeds seed, seed + 1, … (``reset``); ``config``: environment overrides."""

    def __init__(
        self,
        policy: str | Policy = "trim_lqr",
        task: str = "ride",
        seed: int = 0,
        config: dict[str, Any] | None = None,
        trust: bool = False,
        history_s: float = HISTORY_S,
    ) -> None:
        self.task, self.seed, self.trust = task, int(seed), trust
        self.config = dict(config or {})
        self._batches: dict[str | None, Any] = {}
        self.policy = load_policy(policy, trust) if isinstance(policy, str) else policy
        self.batch = self._batch_for(self.policy.controller)
        self.dt = float(self.batch.config["control_period"])
        self.time_limit = float(self.batch.config["time_limit"])
        self.history: deque[tuple[float, float, float]] = deque(maxlen=max(2, round(history_s / self.dt)))
        self.episode = -1
        self.ended: str | None = None
        self.steps_taken = 0
        #: Counts every change of what a page shows (a step, a reset, a speed, a policy).
        self.version = 0
        self.reset()

    # --- the batches, one per in-batch controller ------------------------------------------

    def _batch_for(self, controller: str | None) -> Any:
        if controller not in self._batches:
            self._batches[controller] = episode_batch(1, self.task, controller, self.seed, 0, 1, self.config)
        return self._batches[controller]

    @property
    def speeds(self) -> list[float]:
        """The task's grid of reference ground speeds (m/s), the ones ``set_speed`` takes."""
        c = self.batch.config
        lo, hi, step = float(c["speed_min"]), float(c["speed_max"]), float(c["speed_step"])
        if hi == lo:
            return [lo]
        return [round(lo + k * step, 9) for k in range(int((hi - lo) / step + 1e-9) + 1)]

    # --- what the user does ----------------------------------------------------------------

    def reset(self, replay: bool = False) -> None:
        """A new start (the next reset seed), or with ``replay`` the current episode's again."""
        if not replay or self.episode < 0:
            self.episode += 1
        self.batch.reset(seed=[self.seed + self.episode])
        self.model = self._model()
        self.ended = None
        self.history.clear()
        self._record()

    def _model(self) -> Any:
        if self.batch.config.get("bodies"):
            return unirider.Model(self.batch.rider_params(0))
        return self.batch.model

    def push(self, impulse: float, direction: str = "backward") -> None:
        """A push of ``impulse`` N·s on the upper body, ``forward`` or ``backward``, from the next
        step on (over the task's ``push_duration``)."""
        if direction not in ("forward", "backward"):
            raise ValueError(f"direction {direction!r}: forward or backward")
        impulse = float(impulse)
        if not math.isfinite(impulse) or impulse < 0:
            raise ValueError(f"impulse = {impulse} N·s: a size, >= 0 (the direction gives the sign)")
        self.batch.push(0, impulse if direction == "forward" else -impulse)

    def set_speed(self, speed: float) -> None:
        """Moves the reference to the grid ground speed ``speed`` (m/s; one of ``speeds``) now."""
        self.batch.set_speed(0, float(speed))
        self.version += 1

    def prepare(self, policy: str | Policy) -> Policy:
        """Loads ``policy`` and builds its controller's batch: the slow part of ``switch`` (an
        agent's network, the orbit LQR's orbits: tens of seconds on a slow core), which leaves
        the ride alone and so may run beside it."""
        new = load_policy(policy, self.trust) if isinstance(policy, str) else policy
        self._batch_for(new.controller)
        return new

    def switch(self, policy: str | Policy) -> None:
        """Rides on with ``policy`` from the same state (the rider's snapshot, restored into the
        batch of the policy's in-batch controller; ``prepare`` it first to keep this quick)."""
        new = self.prepare(policy)
        batch = self._batch_for(new.controller)
        if batch is not self.batch:
            batch.restore(self.batch.snapshot())
        self.batch, self.policy = batch, new
        self.version += 1

    def step(self) -> None:
        """One control step under the policy (nothing once the episode has ended: ``reset``)."""
        if self.ended is not None:
            return
        action = np.asarray(self.policy.act(np.asarray(self.batch.obs)), dtype=np.float64).reshape(1, 3)
        self.batch.step(action)
        self.steps_taken += 1
        self._record()
        if self.batch.terminated[0]:
            self.ended = TERMINATIONS[int(self.batch.info[0, INFO["termination"]])]
        elif self.batch.truncated[0]:
            self.ended = "time limit"

    def _record(self) -> None:
        # A copy: the batch overwrites its row in place, and a switched-to batch's row is that
        # batch's last step, not this rider's.
        self.info = np.array(self.batch.info[0], dtype=np.float64)
        self.version += 1
        info = self.info
        self.history.append((float(info[INFO["time"]]), float(info[INFO["mbp"]]), float(info[INFO["cp"]])))

    # --- what a page shows -------------------------------------------------------------------

    def figure(self) -> RiderFigure:
        info = self.info
        q = self.batch.states()[0, :4]
        return rider_figure(self.model, q, float(info[INFO["cp"]]), float(info[INFO["mbp"]]))

    def snapshot(self) -> Snapshot:
        info = self.info
        state = self.batch.states()[0]
        r_w = float(self.model.params["r_w"])
        return Snapshot(
            episode=self.episode,
            time=float(info[INFO["time"]]),
            time_limit=self.time_limit,
            speed=float(info[INFO["speed"]]),
            # The core's reference now (a speed set by the user shows before the next step).
            reference=float(self.batch.omega_refs()[0]) * r_w,
            theta_s=float(state[1]),
            theta_b=float(state[3]),
            theta_b_dot=float(state[7]),
            mbp=float(info[INFO["mbp"]]),
            cp=float(info[INFO["cp"]]),
            push_force=float(info[INFO["push_force"]]),
            ended=self.ended,
            policy=self.policy.name,
        )

    def plot_data(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t, MBP, CP) over the last ``history_s`` seconds (MBP NaN where F ≤ 0)."""
        rows = np.array(self.history, dtype=np.float64).reshape(-1, 3)
        return rows[:, 0], rows[:, 1], rows[:, 2]


class RealTimeLoop:
    """Steps a ``LiveRider`` with the wall clock (module doc). Every call on the rider goes
    through ``lock`` (the page's callbacks run on other threads); ``on_frame(rider, loop)``
    draws each frame. ``restart_after``: seconds after an episode's end before the next one
    starts (None: wait for a reset)."""

    def __init__(
        self,
        rider: LiveRider,
        on_frame: Callable[[LiveRider, RealTimeLoop], None] | None = None,
        fps: float = FPS,
        restart_after: float | None = 2.0,
    ) -> None:
        if not fps > 0:
            raise ValueError(f"fps = {fps}: > 0")
        self.rider, self.on_frame, self.fps, self.restart_after = rider, on_frame, float(fps), restart_after
        self.lock = threading.RLock()
        self.playing = True
        self.pending_steps = 0
        self._owed = 0.0
        self._last: float | None = None
        self._ended_at: float | None = None
        self._frame_times: deque[float] = deque()  # the last second's frames
        self._riding: deque[tuple[float, float, float]] = deque()  # (time, wall, simulated) of riding frames
        self.factor = 1.0  # simulated over wall seconds, over the last second's riding frames
        self.frame_rate = 0.0

    def play(self, on: bool = True) -> None:
        with self.lock:
            self.playing = on
            self._owed = 0.0

    def request_step(self) -> None:
        """One control step at the next frame (for a paused ride)."""
        with self.lock:
            self.pending_steps += 1

    @property
    def behind(self) -> bool:
        """Whether the policy rides slower than real time (measured over the last second)."""
        return self.playing and self.rider.ended is None and self.factor < BEHIND

    def frame(self, now: float | None = None) -> None:
        """One frame: the steps due since the last one, then ``on_frame``."""
        now = time.perf_counter() if now is None else now
        wall = 0.0 if self._last is None else now - self._last
        self._last = now
        advanced = 0.0
        with self.lock:
            rider = self.rider
            if rider.ended is not None:
                self._owed = 0.0
                if self._ended_at is None:
                    self._ended_at = now
                if self.restart_after is not None and now - self._ended_at >= self.restart_after:
                    rider.reset()
            if rider.ended is None:
                self._ended_at = None
            riding = self.playing and rider.ended is None
            if riding:
                self._owed += wall
                deadline = now + STEP_BUDGET / self.fps
                while self._owed >= rider.dt and rider.ended is None and time.perf_counter() < deadline:
                    rider.step()
                    self._owed -= rider.dt
                    advanced += rider.dt
                # What the budget could not take is dropped (the ride slows down), not owed.
                self._owed = min(self._owed, rider.dt)
            while self.pending_steps > 0:
                self.pending_steps -= 1
                rider.step()
            self._measure(now, wall, advanced, riding)
            if self.on_frame is not None:
                self.on_frame(rider, self)

    def _measure(self, now: float, wall: float, advanced: float, riding: bool) -> None:
        """The frame rate over the last second, and the real-time factor over the riding frames
        of the last second (a pause or an episode's end is not a slow policy)."""
        self._frame_times.append(now)
        while now - self._frame_times[0] > 1.0:
            self._frame_times.popleft()
        span = now - self._frame_times[0]
        if span > 0.25:
            self.frame_rate = (len(self._frame_times) - 1) / span
        if riding and wall > 0:
            self._riding.append((now, wall, advanced))
        while self._riding and now - self._riding[0][0] > 1.0:
            self._riding.popleft()
        walls = sum(w for _, w, _ in self._riding)
        if walls > 0.25:
            self.factor = sum(a for _, _, a in self._riding) / walls

    def run(self, stop: threading.Event) -> None:
        """Frames at ``fps`` until ``stop`` is set."""
        period = 1.0 / self.fps
        while not stop.is_set():
            start = time.perf_counter()
            self.frame(start)
            stop.wait(max(0.0, period - (time.perf_counter() - start)))
