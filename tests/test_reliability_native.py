"""The native core's guards where state leaves and comes back, and its integer arguments.

- A batch whose step was interrupted part-way has riders at different times and refuses to step
  until a full reset; that guard belongs to its state, so a snapshot or a pickle of it carries
  it (a snapshot taken before the interruption restores a batch that steps).
- Every integer argument of the binding names itself when refused, and ``mpc_seed`` takes the
  range ``MPC(seed=...)`` takes: [0, 2**64).

The interruption here is a SIGALRM handler's exception, which the native call raises as it
would Ctrl-C's KeyboardInterrupt (``tests/test_interrupt.py`` covers SIGINT itself).
"""

from __future__ import annotations

import json
import pickle
import signal
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import numpy as np
import pytest
from unirider import _core
from unirider._core import MPC, Batch

#: 10^4 RK4 sub-steps a rider a control step (~20 ms of one core): a step of 200 riders takes
#: seconds, so an alarm after 0.3 s stops it with some riders stepped and others not.
SLOW = {"control_period": 0.1, "physics_dt": 1e-5, "speed_min": 1.0, "speed_max": 1.0}
N = 200


class Alarm(Exception):
    pass


@contextmanager
def alarm_after(seconds: float) -> Iterator[None]:
    def on_alarm(signum, frame):
        raise Alarm

    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def interrupted_step(b: Batch) -> None:
    with alarm_after(0.3), pytest.raises(Alarm):
        b.step(np.zeros((N, 3)))
    steps = b.episode_steps()
    assert 0 < steps.sum() < N, f"the alarm should stop the step part-way: {steps.sum()} of {N} riders stepped"


def refuses_to_step(b: Batch) -> None:
    with pytest.raises(ValueError, match=r"call reset\(\)"):
        b.step(np.zeros((N, 3)))


@pytest.fixture(scope="module")
def batch() -> Batch:
    return Batch(N, seed=0, num_threads=1, config=SLOW)


def test_the_interrupted_guard_survives_pickling_and_snapshots(batch):
    b = batch
    b.reset(seed=0)
    before = b.snapshot()
    interrupted_step(b)
    refuses_to_step(b)
    # Pickled, or snapshot into another batch: riders still at different times, still refused.
    refuses_to_step(pickle.loads(pickle.dumps(b)))
    other = Batch(N, seed=0, num_threads=1, config=SLOW)
    other.restore(b.snapshot())
    refuses_to_step(other)
    # A snapshot from before the interruption gives back a batch in step: it steps.
    b.restore(before)
    copy = pickle.loads(pickle.dumps(b))
    with alarm_after(60.0):  # a bound, not a timing: the step takes a few seconds
        copy.step(np.zeros((N, 3)))
    assert (copy.episode_steps() == 1).all()
    # A full reset clears the guard; snapshots of healthy batches do not mention it.
    interrupted_step(b)
    b.reset(seed=1)
    assert "interrupted" not in b.snapshot()
    assert all("interrupted" not in rider for rider in json.loads(b.snapshot()))


def test_a_partial_reset_does_not_clear_the_guard_of_a_restored_batch(batch):
    b = batch
    b.reset(seed=0)
    interrupted_step(b)
    restored = pickle.loads(pickle.dumps(b))
    restored.reset(mask=np.arange(N) % 2 == 0)
    refuses_to_step(restored)


# --- integer arguments ------------------------------------------------------------------------

INTEGER_ARGUMENTS: list[tuple[str, Callable[[object], object]]] = [
    ("horizon", lambda v: MPC(4.0, horizon=v)),
    ("samples", lambda v: MPC(4.0, samples=v)),
    ("knots", lambda v: MPC(4.0, knots=v)),
    ("seed", lambda v: MPC(4.0, seed=v)),
    ("num_envs", lambda v: Batch(v, seed=0)),
    ("first_rider", lambda v: Batch(1, seed=0, first_rider=v)),
    ("num_threads", lambda v: Batch(1, seed=0, num_threads=v)),
    ("seed", lambda v: Batch(1, seed=v)),
    ("i", lambda v: Batch(1, seed=0).rider_params(v)),
    ("n", lambda v: _core.trim_table(0.0, n=v)),
]


@pytest.mark.parametrize("value", [-1, 2**64, 2**70, 1.5, True, "3", None])
@pytest.mark.parametrize(
    "name, call", INTEGER_ARGUMENTS, ids=[f"{n}-{i}" for i, (n, _) in enumerate(INTEGER_ARGUMENTS)]
)
def test_every_integer_argument_names_itself_when_refused(name, call, value):
    if value is None and name == "seed":
        pytest.skip("seed=None means a fresh seed")
    with pytest.raises(ValueError) as refused:
        call(value)
    message = str(refused.value)
    assert message.startswith(f"{name} ") and ("must be an int" in message), message


@pytest.mark.parametrize("seed", [0, 2**63 - 1, 2**63, 2**64 - 1, np.uint64(2**64 - 1)])
def test_mpc_seed_takes_the_range_of_the_planners_seed(seed):
    MPC(1.0, seed=seed)
    Batch(1, seed=0, config={"controller": "mpc", "mpc_seed": seed, "speed_min": 1.0, "speed_max": 1.0})


@pytest.mark.parametrize("seed", [-1, 2**64])
def test_mpc_seed_refuses_what_the_planners_seed_refuses(seed):
    with pytest.raises(ValueError, match="seed"):
        MPC(1.0, seed=seed)
    with pytest.raises(ValueError):
        Batch(1, seed=0, config={"controller": "mpc", "mpc_seed": seed, "speed_min": 1.0, "speed_max": 1.0})
