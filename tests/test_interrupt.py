"""Ctrl-C in long native calls: SIGINT must raise KeyboardInterrupt within moments.

Each test runs a child Python that sets up, prints "ready", starts a call that takes many
seconds, and catches KeyboardInterrupt (printing "interrupted"). The parent sends SIGINT
0.3 s after "ready" and wants "interrupted" and the child's exit within 2 s of the signal (the
target is 0.5 s; 2 s leaves room for a slow CI machine). Without signal polling in the native
code, the signal is only seen when the call returns: tens of seconds to minutes for these calls
(measured on 2 cores without polling: the simulation ~15 s, the batch step ~90 s, the batch
construction several minutes), so such a build fails these tests after 2 s instead of hanging:
every child is killed at its deadline, and at the latest after HARD_TIMEOUT.
"""

from __future__ import annotations

import os
import queue
import signal
import subprocess
import sys
import textwrap
import threading
import time

import pytest

#: From SIGINT to "interrupted" and to the child's exit.
WITHIN = 2.0
#: Wait after "ready" before the signal, so that the long call is well under way.
SETTLE = 0.3
#: Longest a child may live in any case (it is killed then).
HARD_TIMEOUT = 60.0

PRELUDE = """
import signal, sys, time
# Python leaves SIGINT ignored if it was ignored at start (a background CI job): restore it.
signal.signal(signal.SIGINT, signal.default_int_handler)
import numpy as np
import unirider._core as core

def say(*words):
    print(*words, flush=True)
"""


class Child:
    """A child `python -c code` whose stdout lines arrive, timestamped, on a queue."""

    def __init__(self, code: str) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-c", textwrap.dedent(PRELUDE) + textwrap.dedent(code)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env={**os.environ, "RUST_BACKTRACE": "0"},
        )
        self.started = time.monotonic()
        self.lines: queue.Queue[tuple[float, str | None]] = queue.Queue()
        self.seen: list[str] = []
        self.stderr: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()
        threading.Thread(target=self._read_stderr, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.put((time.monotonic(), line.rstrip("\n")))
        self.lines.put((time.monotonic(), None))

    def _read_stderr(self) -> None:
        for line in self.proc.stderr:
            self.stderr.append(line)

    def transcript(self) -> str:
        err = "".join(self.stderr)[-2000:]
        return f"stdout: {self.seen}\nstderr: {err}"

    def expect(self, word: str, deadline: float) -> tuple[float, str]:
        """The next stdout line, which must start with `word`, before `deadline` (monotonic)."""
        deadline = min(deadline, self.started + HARD_TIMEOUT)
        try:
            at, line = self.lines.get(timeout=max(0.0, deadline - time.monotonic()))
        except queue.Empty:
            at, line = None, ""
        if at is None:
            pytest.fail(f"no {word!r} within the time allowed (the call did not stop)\n{self.transcript()}")
        if line is None:
            time.sleep(0.1)  # let stderr arrive
            pytest.fail(f"the child ended (exit code {self.proc.poll()}) before {word!r}\n{self.transcript()}")
        self.seen.append(line)
        if not line.startswith(word):
            pytest.fail(f"expected {word!r}, got {line!r}\n{self.transcript()}")
        return at, line

    def interrupt(self) -> float:
        self.proc.send_signal(signal.SIGINT)
        return time.monotonic()

    def exits(self, deadline: float) -> int:
        try:
            return self.proc.wait(timeout=max(0.0, min(deadline, self.started + HARD_TIMEOUT) - time.monotonic()))
        except subprocess.TimeoutExpired:
            pytest.fail(f"the child did not exit in time\n{self.transcript()}")

    def __enter__(self) -> Child:
        return self

    def __exit__(self, *exc) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()


def interrupt_after_ready(child: Child, ready_timeout: float = HARD_TIMEOUT) -> float:
    """Waits for "ready", lets the long call start, sends SIGINT; checks "interrupted" comes
    within WITHIN seconds. Returns the time of the signal."""
    child.expect("ready", time.monotonic() + ready_timeout)
    time.sleep(SETTLE)
    sent = child.interrupt()
    at, line = child.expect("interrupted", sent + WITHIN)
    assert at - sent <= WITHIN
    return sent


def test_ctrl_c_stops_a_long_simulation():
    # 2·10^6 RK4 steps with the trim LQR in the loop from its own trim (the rider keeps riding,
    # so the run does not stop early): ~15 s without polling.
    code = """
        trim = core.trim(0.0, 1.5707963267948966)
        lqr = core.TrimLQR(0.0)
        model = core.Model()
        say("ready")
        try:
            model.simulate(trim["q"], trim["qd"], controller=lqr, t_end=2000.0, dt=0.001)
            say("finished")
        except KeyboardInterrupt:
            say("interrupted")
        # The model still works afterwards.
        out = model.simulate(trim["q"], trim["qd"], controller=lqr, t_end=0.05, dt=0.001)
        say("simulated", len(out["t"]))
    """
    with Child(code) as child:
        sent = interrupt_after_ready(child)
        _, line = child.expect("simulated", sent + WITHIN)
        assert line == "simulated 51"
        assert child.exits(sent + WITHIN) == 0, child.transcript()


@pytest.mark.parametrize("threads", [1, 2])
def test_ctrl_c_stops_a_long_batch_step_and_reset_recovers(threads):
    # 2000 riders × 10^4 RK4 sub-steps per control step (control_period 0.1 s, physics_dt
    # 1e-5 s): ~90 s per step on one core without polling.
    code = f"""
        n = 2000
        batch = core.Batch(n, seed=0, num_threads={threads}, config={{"control_period": 0.1, "physics_dt": 1e-5}})
        batch.reset()
        actions = np.zeros((n, 3))
        say("ready")
        try:
            batch.step(actions)
            say("finished")
        except KeyboardInterrupt:
            say("interrupted")
        # Riders are now at different times: stepping on must be refused until a full reset.
        try:
            batch.step(actions)
            say("stepped", "without a reset")
        except ValueError as e:
            say("refused", str(e).replace(chr(10), " "))
        batch.reset()
        assert np.isfinite(batch.obs).all()
        say("reset")
        # Stepping works again (and can be interrupted again).
        try:
            batch.step(actions)
            say("finished")
        except KeyboardInterrupt:
            say("interrupted")
        batch.reset(seed=1)
        assert np.isfinite(batch.obs).all() and (batch.episode_steps() == 0).all()
        say("done")
    """
    with Child(code) as child:
        sent = interrupt_after_ready(child)
        _, line = child.expect("refused", sent + WITHIN)
        assert "reset" in line, f"the refusal should say to call reset(): {line!r}"
        _, _ = child.expect("reset", sent + WITHIN + 5.0)
        time.sleep(SETTLE)
        again = child.interrupt()
        child.expect("interrupted", again + WITHIN)
        child.expect("done", again + WITHIN + 5.0)
        assert child.exits(again + WITHIN + 5.0) == 0, child.transcript()


def test_ctrl_c_stops_a_long_batch_construction():
    # 1001 reference speeds × 2000 crank angles of trims: several minutes without polling.
    code = """
        say("ready")
        try:
            core.Batch(1, seed=0, config={"speed_min": 0.5, "speed_max": 1.5, "speed_step": 0.001, "trim_points": 2000})
            say("finished")
        except KeyboardInterrupt:
            say("interrupted")
        # The trim cache is not left broken: the first speed of that grid builds now.
        b = core.Batch(1, seed=0, config={"speed_min": 0.5, "speed_max": 0.5, "trim_points": 2000})
        b.reset()
        say("rebuilt", bool(np.isfinite(b.obs).all()))
    """
    with Child(code) as child:
        sent = interrupt_after_ready(child)
        _, line = child.expect("rebuilt", sent + WITHIN + 5.0)
        assert line == "rebuilt True"
        assert child.exits(sent + WITHIN + 5.0) == 0, child.transcript()


def test_ctrl_c_stops_the_preparation_of_a_grid_of_bodies_on_two_threads():
    # 418 bodies × 21 speeds of trims, built on the pool (whose workers see no hook): about a
    # minute of one core, polled between bodies on the calling thread.
    code = """
        say("ready")
        try:
            core.Batch(2, seed=0, num_threads=2, config={"bodies": {"height": [1.2, 1.95], "mass": [25, 110],
                                                                   "height_step": 0.04, "mass_step": 4.0}})
            say("finished")
        except KeyboardInterrupt:
            say("interrupted")
    """
    with Child(code) as child:
        sent = interrupt_after_ready(child)
        assert child.exits(sent + WITHIN) == 0, child.transcript()


def test_a_signal_handlers_exception_propagates_from_a_long_call():
    # What tests/test_properties.py relies on to bound each example: a SIGALRM handler's
    # exception comes out of the native call, not KeyboardInterrupt and not after it.
    code = """
        class Alarm(Exception):
            pass

        def on_alarm(signum, frame):
            raise Alarm("alarm")

        signal.signal(signal.SIGALRM, on_alarm)
        trim = core.trim(0.0, 1.5707963267948966)
        lqr = core.TrimLQR(0.0)
        say("ready")
        start = time.monotonic()
        signal.setitimer(signal.ITIMER_REAL, 0.3)
        try:
            core.Model().simulate(trim["q"], trim["qd"], controller=lqr, t_end=2000.0, dt=0.001)
            say("finished", time.monotonic() - start)
        except Alarm:
            say("alarm", round(time.monotonic() - start - 0.3, 3))
    """
    with Child(code) as child:
        at, _ = child.expect("ready", time.monotonic() + HARD_TIMEOUT)
        _, line = child.expect("alarm", at + 0.3 + WITHIN)
        assert child.exits(at + 0.3 + WITHIN + 2.0) == 0, child.transcript()


# --- Stop times inside body grids and planner steps (issue 18) --------------------------------

#: The target: Ctrl-C stops every native call within half a second. Asserted on the median of
#: TRIES signals, each sent SETTLE after the call began: one slow try on a loaded 2-core machine
#: (a descheduled process, a page fault storm) does not fail the test, a call that polls too
#: rarely does, since it misses the target on every try. Each try must also stop within WITHIN.
TARGET = 0.5
TRIES = 3

STOPWATCH = """
import os, statistics, threading

def stop_times(start_call, tries, settle):
    # start_call() prepares and returns the long call; SIGINT (process-directed, as Ctrl-C is)
    # comes `settle` s after it began. Says "stopped" and the seconds from signal to the
    # KeyboardInterrupt of each try, or "finished"/"error ..." when the call did not stop so.
    times = []
    for _ in range(tries):
        call = start_call()
        sent = []
        timer = threading.Timer(settle, lambda: (sent.append(time.monotonic()), os.kill(os.getpid(), signal.SIGINT)))
        timer.start()
        try:
            call()
            timer.cancel()
            say("finished")
            return
        except KeyboardInterrupt:
            times.append(time.monotonic() - sent[0])
        except Exception as e:
            timer.cancel()
            say("error", type(e).__name__, str(e).replace(chr(10), " "))
            return
    say("stopped", *(f"{t:.3f}" for t in times))
"""


def stop_times(code: str, threads: int, budget: float) -> list[float]:
    """Runs `code` (which calls `stop_times`) in a child whose rayon pool has `threads` threads;
    returns the stop times it reports, after checking each and their median."""
    with Child(STOPWATCH + textwrap.dedent(code)) as child:
        _, line = child.expect("stopped", time.monotonic() + budget)
        times = [float(t) for t in line.split()[1:]]
        assert len(times) == TRIES, line
        assert child.exits(time.monotonic() + WITHIN) == 0, child.transcript()
    print(f"stop times on {threads} thread(s): {times}")
    assert max(times) <= WITHIN, times
    assert sorted(times)[len(times) // 2] <= TARGET, f"median stop time over {TARGET} s: {times}"
    return times


@pytest.fixture
def rayon_threads(monkeypatch, request):
    monkeypatch.setenv("RAYON_NUM_THREADS", str(request.param))
    return request.param


@pytest.mark.parametrize("rayon_threads", [1, 2], indirect=True)
def test_ctrl_c_stops_a_planner_step_within_the_target(rayon_threads):
    # 400 riders planning 32 rollouts of 30 steps each: ~8 s per step on one core; polled by
    # riders only (thousands of sub-steps apart), it stopped 7.4 s after Ctrl-C.
    code = f"""
        n = 400
        b = core.Batch(n, seed=0, num_threads={rayon_threads}, autoreset="disabled",
                       config={{"controller": "mpc", "mpc_screen": False, "speed_min": 1.0, "speed_max": 1.0}})
        def start():
            b.reset(seed=0)
            return lambda: b.step(np.zeros((n, 3)))
        stop_times(start, {TRIES}, {SETTLE})
    """
    stop_times(code, rayon_threads, budget=60.0)


@pytest.mark.parametrize("rayon_threads", [1, 2], indirect=True)
def test_ctrl_c_stops_a_long_plan_within_the_target(rayon_threads):
    # One act of 4096 rollouts of 1000 steps (2·10^7 sub-steps, tens of seconds); its rollouts
    # run on rayon's global pool, whose threads see no hook: it stopped 2.4 s after Ctrl-C.
    code = f"""
        trim = core.trim(4.0, 0.4)
        mpc = core.MPC(4.0, horizon=1000, samples=4096, knots=50, screen=False)
        def start():
            mpc.reset(trim["q"])
            return lambda: mpc.act(trim["q"], trim["qd"], 0.0)
        stop_times(start, {TRIES}, {SETTLE})
    """
    stop_times(code, rayon_threads, budget=60.0)


@pytest.mark.parametrize("rayon_threads", [1, 2], indirect=True)
def test_ctrl_c_stops_an_orbit_solve_within_the_target(rayon_threads):
    # The orbit LQR at 10π with stronger thighs: an orbit continued from the trims through
    # 10, 15, … rad/s (about 10 s from an empty cache), then the periodic Riccati sweeps. Each
    # try has its own thigh limit, so no try finds the orbits of an earlier one in the cache.
    code = f"""
        import itertools, math
        limits = itertools.count(250.0)
        def start():
            model = core.Model({{"tau_t_max": next(limits)}})
            return lambda: core.OrbitLQR(10 * math.pi, model)
        stop_times(start, {TRIES}, {SETTLE})
    """
    stop_times(code, rayon_threads, budget=60.0)


#: 20 heights × 22 masses = 440 bodies of the ride task's speeds: about a minute of one core.
BODY_GRID = {"bodies": {"height": [1.15, 2.1], "mass": [20, 146], "mass_step": 6}}


@pytest.mark.parametrize("threads", [1, 2])
def test_ctrl_c_stops_a_grid_of_bodies_within_the_target(threads):
    # On one thread the trim solves' interruption came out as ValueError ("invalid input: body
    # 1.15 m, 92 kg: interrupted"). Each try builds the bodies the earlier ones did not (the
    # trims of those are cached).
    code = f"""
        def start():
            # As many riders as threads: a batch never starts more threads than riders.
            return lambda: core.Batch({threads}, seed=0, num_threads={threads}, config={BODY_GRID!r})
        stop_times(start, {TRIES}, {SETTLE})
    """
    stop_times(code, threads, budget=60.0)


def test_ctrl_c_in_a_grid_of_bodies_through_gym_make():
    code = f"""
        import gymnasium as gym
        import unirider
        def start():
            return lambda: gym.make(unirider.ENV_ID, config={BODY_GRID!r})
        stop_times(start, 1, {SETTLE})
    """
    with Child(STOPWATCH + textwrap.dedent(code)) as child:
        _, line = child.expect("stopped", time.monotonic() + 60.0)
        assert float(line.split()[1]) <= WITHIN, line
        assert child.exits(time.monotonic() + WITHIN) == 0, child.transcript()


@pytest.mark.parametrize("threads", [1, 2])
def test_a_custom_sigint_handlers_exception_comes_out_of_a_grid_of_bodies(threads):
    # The handler's exception was dropped on one thread: the call raised ValueError instead.
    code = f"""
        class Stop(Exception):
            pass

        def on_sigint(signum, frame):
            raise Stop("stop")

        signal.signal(signal.SIGINT, on_sigint)
        say("ready")
        try:
            core.Batch({threads}, seed=0, num_threads={threads}, config={BODY_GRID!r})
            say("finished")
        except Stop:
            say("interrupted")
        except Exception as e:
            say("error", type(e).__name__, str(e).replace(chr(10), " "))
    """
    with Child(code) as child:
        sent = interrupt_after_ready(child)
        assert child.exits(sent + WITHIN) == 0, child.transcript()
