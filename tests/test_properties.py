"""Property tests: random input at every public entry point of ``unirider._core`` and the
Python layer (``gymnasium.make``, the vector forms, ``unirider.sb3``).

The property, for every call: it either returns, and every float in what it returns is finite
(except the documented NaN outputs, :data:`NAN_OK`), or it refuses with ``ValueError``,
``TypeError`` or ``OverflowError`` carrying a message. Never ``pyo3_runtime.PanicException``
(a ``BaseException``), never ``RuntimeError`` (an internal error), never any other exception,
never a hang: each example runs under a ``SIGALRM`` timer (:data:`EXAMPLE_SECONDS`) whose
handler raises :class:`ExampleTimeout`, which the native calls' signal polling lets through,
and under a ``faulthandler`` watchdog that ends the process if even that does not come back.

Sizes are small (num_envs <= 8, short simulations, few trim points) and the search is
derandomized, so the file is reproducible and runs in about 30 s on 2 cores. Each API
family has one strategy and one test. ``test_bounds_*`` pin the input bounds one by one; the
few cases that could hang or crash a whole pytest process (special files, a runaway thread
count, a self-unwrapping controller) run in a child process with a hard timeout.
"""

from __future__ import annotations

import contextlib
import faulthandler
import json
import math
import os
import pickle
import signal
import subprocess
import sys
import textwrap
import warnings
from collections.abc import Callable, Mapping
from typing import Any, NamedTuple

import numpy as np
import pytest

pytest.importorskip("hypothesis", reason="the property tests need hypothesis (the 'test' extra)")

import gymnasium as gym  # noqa: E402
import unirider  # noqa: E402
from hypothesis import HealthCheck, Phase, currently_in_test_context, event, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.extra import numpy as hnp  # noqa: E402
from unirider import _core  # noqa: E402
from unirider._core import Batch, Model  # noqa: E402

# Building float32 inputs from huge float64 values overflows to inf on purpose.
pytestmark = pytest.mark.filterwarnings("ignore:overflow encountered in cast:RuntimeWarning")

# --------------------------------------------------------------------------------------------
# The property
# --------------------------------------------------------------------------------------------

#: Outputs documented as possibly NaN: the MBP family, undefined where the saddle force F <= 0
#: (``rust/unirider/src/saddle.rs``; in ``Model.saddle``, ``Model.simulate``, ``Batch.info``,
#: ``Batch.info_dicts`` and the environments' info). Everything else must be finite, the
#: observation included ("clipped into the box and never NaN"). And the rider's body in the
#: info, ``height`` and ``mass``: NaN where the parameters were given directly, which no body
#: describes (docs/environment.md, "Riders of different bodies").
NAN_OK = frozenset({"mbp", "mbp_w", "mbp_h", "mbp_b", "mbp_q", "height", "mass"})

#: The tasks drawn under the per-example timer: cruise solves its seven orbits when built, seconds
#: for every new parameter set (test_orbit.py tests its refusals).
TIMED_TASKS = tuple(t for t in unirider.TASKS if t != "cruise")

#: The refusals the API may raise.
REFUSALS = (ValueError, TypeError, OverflowError)

#: Per-example time bound (the slowest examples take ~0.3 s).
EXAMPLE_SECONDS = 5.0
#: If a native call ignores the timer, the watchdog dumps the stacks and ends the process.
HANG_SECONDS = 60.0


class ExampleTimeout(TimeoutError):
    """Raised by the SIGALRM handler when an example runs over its time bound."""


@contextlib.contextmanager
def time_limit(seconds: float = EXAMPLE_SECONDS):
    def on_alarm(signum, frame):
        raise ExampleTimeout(f"the example ran over {seconds} s (a native call did not return)")

    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    faulthandler.dump_traceback_later(HANG_SECONDS, exit=True)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        faulthandler.cancel_dump_traceback_later()
        signal.signal(signal.SIGALRM, previous)


def assert_finite(value: Any, where: str, nan_ok: bool = False) -> None:
    """Every float in `value` (scalars, arrays, dicts, lists, tuples) is finite; NaN is allowed
    under the keys of :data:`NAN_OK` (and where `nan_ok`)."""
    if value is None or isinstance(value, (bool, np.bool_, str, bytes, int, np.integer)):
        return
    if isinstance(value, (float, np.floating)):
        v = float(value)
        assert math.isfinite(v) or (nan_ok and math.isnan(v)), f"{where} = {v}"
        return
    if isinstance(value, np.ndarray):
        if value.dtype.kind in "fc":
            bad = ~np.isfinite(value)
            if nan_ok:
                bad &= ~np.isnan(value)
            if bad.any():
                first = tuple(int(i) for i in np.argwhere(bad)[0])
                raise AssertionError(f"{where}: {int(bad.sum())} non-finite entries, first {first} = {value[first]}")
        elif value.dtype == object:
            for i, v in np.ndenumerate(value):
                assert_finite(v, f"{where}[{i}]", nan_ok)
        return
    if isinstance(value, Mapping):
        for k, v in value.items():
            assert_finite(v, f"{where}[{k!r}]", nan_ok or k in NAN_OK)
        return
    if isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            assert_finite(v, f"{where}[{i}]", nan_ok)
    # Anything else (Model, Batch, controllers) is checked through its own methods.


REFUSED = object()


def note(what: str) -> None:
    """A statistic for ``pytest --hypothesis-show-statistics`` (how often calls are refused)."""
    if currently_in_test_context():
        event(what)


def call(where: str, fn: Callable[..., Any], *args: Any, check: bool = True, **kwargs: Any) -> Any:
    """`fn(*args, **kwargs)` under the property: its result (checked finite unless not `check`),
    or :data:`REFUSED` for a refusal with a message; anything else fails the example."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # ComplexWarning, gymnasium's checker: not our property
            out = fn(*args, **kwargs)
    except ExampleTimeout:
        raise
    except REFUSALS as e:
        assert str(e).strip(), f"{where}: {type(e).__name__} without a message"
        note(f"{where}: {type(e).__name__}")
        return REFUSED
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException as e:  # PanicException is a BaseException
        kind = f"{type(e).__module__}.{type(e).__qualname__}"
        raise AssertionError(f"{where} raised {kind}: {e}") from e
    if check:
        assert_finite(out, where)
    note(f"{where}: returned")
    return out


def ok(x: Any) -> bool:
    return x is not REFUSED


def check_batch(b: Batch, where: str) -> None:
    """The batch's output buffers are finite (the MBP info columns may be NaN)."""
    for name in ("obs", "rewards", "terminal_obs"):
        assert_finite(call(f"{where}.{name}", getattr, b, name), f"{where}.{name}")
    info = call(f"{where}.info", getattr, b, "info", check=False)
    if ok(info):
        for j, name in enumerate(Batch.info_names):
            assert_finite(info[:, j], f"{where}.info[:, {name!r}]", nan_ok=name in NAN_OK)


def budget(n: int, shrink: bool = True) -> settings:
    phases = (Phase.explicit, Phase.generate) + ((Phase.shrink,) if shrink else ())
    return settings(
        max_examples=n,
        deadline=None,
        derandomize=True,
        database=None,
        print_blob=False,
        phases=phases,
        suppress_health_check=list(HealthCheck),
    )


# --------------------------------------------------------------------------------------------
# Building blocks
# --------------------------------------------------------------------------------------------

SPECIAL_FLOATS = [
    math.nan,
    math.inf,
    -math.inf,
    0.0,
    -0.0,
    5e-324,
    1e-320,
    1e-300,
    1e-12,
    1e6,
    1.0000001e6,
    1e9,
    2e9,
    1e17,
    2.0**63,
    1e300,
    -1e300,
    1.7976931348623157e308,
]
SPECIAL = st.sampled_from(SPECIAL_FLOATS)
ANY_FLOAT = st.one_of(st.floats(allow_nan=True, allow_infinity=True), SPECIAL)


class Opaque:
    """A Python object of no numeric meaning."""

    def __repr__(self) -> str:
        return "Opaque()"


GARBAGE = st.sampled_from(
    [
        None,
        "x",
        "1.5",
        "",
        b"\x00\xff",
        [],
        [[]],
        {},
        {"a": 1},
        Opaque(),
        1j,
        [1.0, [2.0, 3.0]],
        (1.0, "a"),
        True,
        [None, None],
        range(3),
        np.datetime64("2020-01-01"),
    ]
)

#: Omitted optional argument.
ABSENT = st.just("<absent>")


class Arg(NamedTuple):
    """The values of one argument: meant to be accepted (mostly) and meant to be refused."""

    valid: st.SearchStrategy
    bad: st.SearchStrategy


@st.composite
def arguments(draw, spec: dict[str, Arg]) -> dict[str, Any]:
    """Keyword arguments: half the time all valid, mostly one bad otherwise (the rest valid),
    sometimes each bad or valid at random. Values equal to "<absent>" are left out."""
    names = list(spec)
    mode = draw(st.integers(0, 15))
    if mode < 8:
        bad: set[str] = set()
    elif mode < 14:
        bad = {draw(st.sampled_from(names))}
    else:
        bad = {n for n in names if draw(st.booleans())}
    out = {}
    for name in names:
        value = draw(spec[name].bad if name in bad else spec[name].valid)
        if not (isinstance(value, str) and value == "<absent>"):
            out[name] = value
    return out


#: Valid states of the default rider (tests/test_model.py), used as centers for near-valid input.
REST_Q, REST_QD, REST_TAU = [math.pi / 2, -0.05, -0.05, 0.0], [0.0] * 4, [0.0] * 3
MOVING_Q, MOVING_QD, MOVING_TAU = [0.7, -0.05, -0.04, 0.02], [4.0, 0.1, -0.2, 0.3], [3.0, 10.0, 2.0]


def as_kind(values: list[float], kind: str) -> Any:
    if kind == "list":
        return list(values)
    if kind == "tuple":
        return tuple(values)
    if kind == "int":
        return np.asarray(np.round(np.clip(values, -1e9, 1e9)), dtype=np.int64)
    return np.asarray(values, dtype=kind)


KINDS = st.sampled_from(["list", "tuple", "float64", "float64", "float32", "float16", "int"])


def near(center: list[float], scale: float) -> st.SearchStrategy:
    """Vectors near `center` as lists, tuples or arrays of several dtypes."""
    deltas = st.lists(st.floats(-scale, scale), min_size=len(center), max_size=len(center))
    values = deltas.map(lambda d: [c + x for c, x in zip(center, d, strict=True)])
    return st.tuples(values, KINDS).map(lambda t: as_kind(*t))


def bad_vectors(center: list[float], scale: float) -> st.SearchStrategy:
    """Array-likes that are not a vector of len(center) finite numbers, or barely one: a special
    value (NaN, inf, huge, subnormal) in a valid vector, wild values, the wrong length or shape,
    other dtypes (bool, complex, ints), or no numbers at all."""
    n = len(center)
    deltas = st.lists(st.floats(-scale, scale), min_size=n, max_size=n)

    def poke(d, i, x):
        v = [c + y for c, y in zip(center, d, strict=True)]
        v[i] = x
        return v

    poked = st.builds(poke, deltas, st.integers(0, n - 1), SPECIAL).flatmap(
        lambda v: st.sampled_from([v, np.asarray(v), np.asarray(v, dtype=np.float32)])
    )
    wild = st.lists(ANY_FLOAT, min_size=n, max_size=n)
    wrong_length = st.lists(st.floats(-1, 1), max_size=8).filter(lambda v: len(v) != n)
    shaped = hnp.arrays(
        dtype=st.one_of(hnp.floating_dtypes(), hnp.integer_dtypes(), hnp.boolean_dtypes(), hnp.complex_number_dtypes()),
        shape=hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=n + 1),
    )
    return st.one_of(poked, poked, wild, wrong_length, shaped, GARBAGE)


def vector_arg(center: list[float], scale: float) -> Arg:
    return Arg(near(center, scale), bad_vectors(center, scale))


STATES = {
    "rest": (vector_arg(REST_Q, 0.05), vector_arg(REST_QD, 1.0), vector_arg(REST_TAU, 150.0)),
    "moving": (vector_arg(MOVING_Q, 0.05), vector_arg(MOVING_QD, 1.0), vector_arg(MOVING_TAU, 150.0)),
}


@st.composite
def state_arguments(draw, names: tuple[str, ...] = ("q", "qd", "tau"), extra: dict[str, Arg] | None = None):
    """q, qd, tau (by `names`) around one of the valid states, with `extra` arguments."""
    q, qd, tau = STATES[draw(st.sampled_from(sorted(STATES)))]
    spec = dict(zip(names, (q, qd, tau)[: len(names)], strict=True))  # names: the first two or all three
    spec.update(extra or {})
    return draw(arguments(spec))


#: A few valid models, shared by the examples (trims and controllers are cached per model).
MODEL_POOL = [Model(), Model({"mbp_force": "paper"}), Model({"m_b": 40.0})]
MODEL_ARG = Arg(
    st.one_of(ABSENT, st.none(), st.sampled_from(MODEL_POOL)),
    st.sampled_from(["model", 3, {}, Opaque(), unirider.control.TrimLQRPolicy()]),
)

PARAM_NAMES = list(Model().params)
NUMERIC_PARAMS = [k for k, v in Model().params.items() if isinstance(v, float)]
DEFAULTS = Model().params


@st.composite
def param_overrides(draw, valid: bool) -> Any:
    """Model overrides: small changes of a few parameters (`valid`, though some geometry may not
    close), or one bad entry (bad value, bad key) among them, or not a dict at all."""
    d: dict[Any, Any] = {}
    for key in draw(st.lists(st.sampled_from(PARAM_NAMES), max_size=3, unique=True)):
        if key == "mbp_force":
            d[key] = draw(st.sampled_from(["saddle", "paper"]))
        else:
            d[key] = DEFAULTS[key] * draw(st.one_of(st.just(1.0), st.floats(0.9, 1.1)))
    if valid:
        return d
    kind = draw(st.integers(0, 4))
    if kind == 0:
        return draw(st.sampled_from([[], "m_b", 3, [("m_b", 30.0)], Opaque()]))
    if kind == 1:
        d[draw(st.sampled_from(["bogus", "M_B", "", 7, None, ("m_b",)]))] = 1.0
        return d
    key = draw(st.sampled_from(PARAM_NAMES))
    if key == "mbp_force":
        d[key] = draw(st.sampled_from(["glue", "PAPER", "", 1.0, None]))
    else:
        d[key] = draw(
            st.one_of(
                SPECIAL,
                st.floats(-10, 10),
                GARBAGE,
                st.integers(-(2**70), 2**70),
                st.just(DEFAULTS[key] * 10),
                st.just(-DEFAULTS[key]),
            )
        )
    return d


PARAMS_ARG = Arg(param_overrides(True), param_overrides(False))

# --------------------------------------------------------------------------------------------
# Model
# --------------------------------------------------------------------------------------------


@budget(150)
@given(args=arguments({"overrides": Arg(st.one_of(ABSENT, st.none(), param_overrides(True)), param_overrides(False))}))
def test_model_construction(args):
    with time_limit():
        m = call("Model(overrides)", Model, **args)
        if ok(m):
            params = call("Model.params", lambda: m.params)
            assert set(params) == set(PARAM_NAMES)
            again = call("pickle(Model)", lambda: pickle.loads(pickle.dumps(m)))
            assert ok(again) and again.params == params
            call("repr(Model)", repr, m)


METHOD_ARGUMENTS = {
    "accelerations": ("q", "qd", "tau"),
    "saddle": ("q", "qd", "tau"),
    "pedal_forces": ("q", "qd", "tau"),
    "constraint_forces": ("q", "qd", "tau"),
    "pedal_affine": ("q", "qd"),
    "energy": ("q", "qd"),
    "positions": ("q",),
}


@budget(400)
@given(model=st.sampled_from(MODEL_POOL), method=st.sampled_from(sorted(METHOD_ARGUMENTS)), data=st.data())
def test_model_methods(model, method, data):
    args = data.draw(state_arguments(METHOD_ARGUMENTS[method]), "args")
    with time_limit():
        call(f"Model.{method}", getattr(model, method), **args)


class Unwraps:
    """A friendly wrapper (like ``unirider.control``'s) that keeps a controller in ``_native``."""

    def __init__(self, inner: Any) -> None:
        self._native = inner

    def __repr__(self) -> str:
        return f"Unwraps({self._native!r})"


class SelfWrapped:
    @property
    def _native(self):
        return self


class BrokenWrapper:
    @property
    def _native(self):
        raise KeyError("no controller here")


CONTROLLER_POOL: dict[tuple[str, float], Any] = {}


def pooled_controller(kind: str, omega: float):
    key = (kind, omega)
    if key not in CONTROLLER_POOL:
        CONTROLLER_POOL[key] = (_core.TrimLQR if kind == "trim" else _core.SplitLQR)(omega)
    return CONTROLLER_POOL[key]


@st.composite
def wrapped_controllers(draw):
    c = pooled_controller(draw(st.sampled_from(["trim", "split"])), draw(st.sampled_from([0.0, 2.0, 4.0])))
    for _ in range(draw(st.sampled_from([0, 0, 1, 3]))):  # finite chains of wrappers
        c = Unwraps(c)
    return c


CONTROLLER_ARG = Arg(
    wrapped_controllers(),
    st.sampled_from(
        [
            SelfWrapped(),
            BrokenWrapper(),
            Unwraps(None),
            Unwraps("trim_lqr"),
            "trim_lqr",
            3,
            Opaque(),
            unirider.control.TrimLQRPolicy(),
        ]
    ),
)

#: t_end and dt: a short run (<= 2000 steps) or values refused whatever the other is (a valid
#: but long run, t_end/dt up to 1e7 samples, would only measure this machine).
T_END_ARG = Arg(
    st.one_of(ABSENT, st.floats(0.0, 0.05), st.just(0.0)),
    st.one_of(st.sampled_from([-1.0, -1e-9, math.nan, math.inf, -math.inf, 1e300]), GARBAGE),
)
DT_ARG = Arg(
    st.one_of(st.floats(2.5e-5, 0.05), st.sampled_from([0.001, 0.002])),
    st.one_of(st.sampled_from([0.0, -0.0, -1e-3, math.nan, math.inf, 1e-300, 5e-324]), GARBAGE),
)
PEDAL_MODE_ARG = Arg(
    st.one_of(ABSENT, ABSENT, st.sampled_from([None, "project", "clip", "free"])),
    st.sampled_from(["glue", "", "Project", 3, 1.0]),
)
PERIOD_ARG = Arg(
    st.one_of(ABSENT, st.sampled_from([0.01, 0.002, 0.05, 1.0, 1e300])),
    st.one_of(st.sampled_from([0.0, -0.01, math.nan, math.inf, -math.inf, 1e-300]), GARBAGE),
)


@budget(200)
@given(data=st.data())
def test_model_simulate(data):
    model = data.draw(st.sampled_from(MODEL_POOL), "model")
    mode = data.draw(st.sampled_from(["tau", "steps", "controller", "none", "both"]), "mode")
    extra = {"t_end": T_END_ARG, "dt": DT_ARG, "pedal_mode": PEDAL_MODE_ARG}
    if mode in ("controller", "both"):
        extra.update(controller=CONTROLLER_ARG, control_period=PERIOD_ARG)
    args = data.draw(state_arguments(("q0", "qd0", "tau"), extra), "args")
    if mode in ("controller", "none"):
        args.pop("tau", None)
    if mode == "steps":  # one torque row per step, sometimes one row too many or too few
        t_end, dt = args.get("t_end", 1.0), args["dt"]
        finite = isinstance(t_end, float) and isinstance(dt, float) and dt > 1e-6 and math.isfinite(t_end / dt)
        steps = round(t_end / dt) if finite else 3  # a NaN or infinite t_end: any rows, refused all the same
        steps = max(0, min(steps, 2000) + data.draw(st.sampled_from([0, 0, 0, 1, -1]), "off by"))
        args["tau"] = data.draw(
            hnp.arrays(
                np.float64,
                (steps, 3),
                elements=st.one_of(st.floats(-200, 200), st.floats(-200, 200), st.floats(-200, 200), SPECIAL),
            ),
            "tau rows",
        )
    with time_limit():
        run = call("Model.simulate", model.simulate, **args)
        if ok(run):
            assert run["stopped"] is None or isinstance(run["stopped"], str)
            n = len(run["t"])
            assert all(len(v) == n for k, v in run.items() if k != "stopped")


# --------------------------------------------------------------------------------------------
# Model.from_file, on generated temporary files
# --------------------------------------------------------------------------------------------

JSON_VALUES = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(-(2**70), 2**70), st.floats(allow_nan=False), st.text(max_size=5)),
    lambda children: st.one_of(
        st.lists(children, max_size=3), st.dictionaries(st.text(max_size=5), children, max_size=3)
    ),
    max_leaves=8,
)


def toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf"))
    return json.dumps(str(v))


def jsonable(v: Any) -> Any:
    return v if v is None or isinstance(v, (int, float, str, bool)) else str(v)


@st.composite
def parameter_files(draw) -> tuple[str, bytes]:
    suffix = draw(st.sampled_from([".toml", ".json", ".toml", ".json", ".TOML", ".Json", ".yaml", "", ".toml.bak"]))
    kind = draw(st.integers(0, 7))
    if kind <= 1:  # overrides, as the suffix says (or not)
        overrides = draw(st.one_of(param_overrides(True), param_overrides(True), param_overrides(False)))
        if not isinstance(overrides, dict):
            overrides = {"m_b": overrides}
        if suffix.lower() == ".json" or draw(st.booleans()):
            text = json.dumps({str(k): jsonable(v) for k, v in overrides.items()})
        else:
            text = "".join(f"{k} = {toml_value(v)}\n" for k, v in overrides.items())
    elif kind == 2:  # JSON of any shape (objects, lists, scalars)
        text = json.dumps(draw(JSON_VALUES))
    elif kind == 3:  # one TOML line of anything
        key = draw(st.sampled_from(PARAM_NAMES + ["bogus"]))
        value = draw(st.one_of(st.floats(-100, 100), SPECIAL, st.text(max_size=4), st.booleans()))
        text = f"{key} = {toml_value(value)}\n"
    elif kind == 4:  # random text
        text = draw(st.text(max_size=50))
    elif kind == 5:  # random bytes (invalid UTF-8 among them)
        return suffix, draw(st.binary(max_size=50))
    elif kind == 6:  # a valid file padded past 1 MiB
        text = (
            ("m_b = 30.0\n" + "#" * (1 << 20) + "\n")
            if suffix.lower().startswith(".toml")
            else ('{"m_b": 30.0' + " " * (1 << 20) + "}")
        )
    else:
        text = ""
    return suffix, text.encode("utf-8", "surrogatepass")


@budget(100)
@given(file=parameter_files(), as_str=st.booleans())
def test_model_from_file(tmp_path_factory, file, as_str):
    suffix, content = file
    path = tmp_path_factory.mktemp("params") / f"rider{suffix}"
    path.write_bytes(content)
    with time_limit():
        m = call("Model.from_file", Model.from_file, str(path) if as_str else path)
        if ok(m):
            call("Model.params", lambda: m.params)


@budget(25)
@given(
    path=st.one_of(
        GARBAGE, st.sampled_from(["", "/nonexistent/rider.toml", "/", ".", "\x00.toml", "/tmp", b"/tmp/x.toml"])
    )
)
def test_model_from_file_odd_paths(path):
    with time_limit():
        call("Model.from_file", Model.from_file, path)


# --------------------------------------------------------------------------------------------
# Control functions
# --------------------------------------------------------------------------------------------

OMEGA_ARG = Arg(
    st.one_of(st.floats(-5.0, 35.0), st.sampled_from([0.0, 2.0, 4.0, 10 * math.pi])),
    st.one_of(SPECIAL, GARBAGE, st.sampled_from([1e3, -1e3, 1e9]), st.just(np.float64("nan"))),
)
ANGLE_ARG = Arg(
    st.one_of(st.floats(-10.0, 10.0), st.sampled_from([0.0, math.pi / 2, math.pi])),
    st.one_of(SPECIAL, GARBAGE, st.sampled_from([1e9, 1.0000001e9, -1e10])),
)


@budget(150)
@given(args=arguments({"omega": OMEGA_ARG, "theta_w": ANGLE_ARG, "model": MODEL_ARG}))
def test_trim(args):
    with time_limit():
        t = call("trim", _core.trim, **args)
        if ok(t):
            assert isinstance(t["exact"], bool)
            call("control.trim", unirider.control.trim, **args)


TRIM_POINTS_ARG = Arg(
    st.one_of(ABSENT, st.integers(4, 16), st.just(np.int64(8))),
    st.sampled_from([3, 2, 0, -1, 10_001, 2**63, 2**64, 2**70, 1.5, "8", None, True]),
)


@budget(100)
@given(args=arguments({"omega": OMEGA_ARG, "n": TRIM_POINTS_ARG, "model": MODEL_ARG}))
def test_trim_table(args):
    with time_limit():
        table = call("trim_table", _core.trim_table, **args)
        if ok(table):
            assert len(table) == args.get("n", 72)
            call("control.trim_table", unirider.control.trim_table, **args)


@budget(200)
@given(args=state_arguments(extra={"model": MODEL_ARG}))
def test_linearize(args):
    with time_limit():
        call("linearize", _core.linearize, **args)


def matrix_arg(shape: tuple[int, ...], scale: float = 3.0) -> Arg:
    valid = hnp.arrays(np.float64, shape, elements=st.floats(-scale, scale))
    values = st.one_of(st.floats(-scale, scale), SPECIAL)
    bad = st.one_of(
        hnp.arrays(np.float64, shape, elements=st.floats(-scale, scale))
        .flatmap(lambda a: st.tuples(st.just(a), st.integers(0, max(a.size - 1, 0)), SPECIAL))
        .map(poke_array),
        hnp.arrays(np.float64, hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=9), elements=values),
        valid.map(lambda a: a.tolist()).map(lambda rows: rows[:-1] + [rows[-1][:-1]] if rows and rows[-1] else rows),
        GARBAGE,
    )
    return Arg(valid, bad)


def poke_array(t):
    a, i, x = t
    a = a.copy()
    if a.size:
        a.flat[i] = x
    return a


@budget(100)
@given(
    args=arguments(
        {
            "a": matrix_arg((8, 8)),
            "b": matrix_arg((8, 3)),
            "ts": Arg(st.sampled_from([0.01, 0.002, 1.0, 1e-6]), st.one_of(ANY_FLOAT, GARBAGE)),
        }
    )
)
def test_zoh(args):
    with time_limit():
        call("zoh", _core.zoh, **args)


@st.composite
def riccati_problems(draw):
    """(A, B, Q, R) of a random size (0 included): Q, R usually positive definite, so that many
    problems are solvable; one argument sometimes of the wrong shape, values or type."""
    n, m = draw(st.integers(0, 4)), draw(st.integers(0, 3))
    q_arg = Arg(st.floats(0.01, 10).map(lambda x: np.eye(n) * x), matrix_arg((n, n)).bad)
    r_arg = Arg(st.floats(0.01, 10).map(lambda x: np.eye(m) * x), matrix_arg((m, m)).bad)
    args = draw(arguments({"a": matrix_arg((n, n)), "b": matrix_arg((n, m)), "q": q_arg, "r": r_arg}))
    return args


@budget(250)
@given(args=riccati_problems(), solver=st.sampled_from(["dare", "care"]))
def test_riccati(args, solver):
    with time_limit():
        call(solver, getattr(_core, solver), **args)


#: Reference speeds of observation rows: each new one builds (and caches) a controller.
OBS_SPEEDS = st.sampled_from([0.0, 2.0, 4.0, 2.2222222222222223])


@st.composite
def observations(draw, valid: bool):
    """Observation rows (n, 20) or one (20,) row; `valid`: plausible values, a common speed.
    Otherwise anything (NaN, inf, huge, a new or absurd speed), the wrong shape or type."""
    n = draw(st.integers(0, 4))
    if valid:
        rows = draw(hnp.arrays(np.float64, (n, 20), elements=st.floats(-2, 2)))
        rows[:, 9] = draw(st.lists(OBS_SPEEDS, min_size=n, max_size=n))
    else:
        kind = draw(st.integers(0, 3))
        if kind == 0:
            return draw(
                st.one_of(GARBAGE, hnp.arrays(np.float64, hnp.array_shapes(min_dims=0, max_dims=3, max_side=21)))
            )
        n = max(n, 1)
        rows = draw(hnp.arrays(np.float64, (n, 20), elements=st.one_of(st.floats(-2, 2), st.floats(-2, 2), ANY_FLOAT)))
        rows[:, 9] = draw(st.lists(st.one_of(OBS_SPEEDS, OBS_SPEEDS, ANY_FLOAT), min_size=n, max_size=n))
    rows = rows.astype(draw(st.sampled_from([np.float64, np.float32, np.float64])))
    if n and draw(st.integers(0, 3)) == 0:
        return rows[0]
    return rows


OBS_ARG = Arg(observations(True), observations(False))
#: The baselines' names and the older names that alias them (the orbit LQR's solve is too slow here).
FAST_KINDS = ["trim_lqr", "split_lqr"] + [
    a for a, k in _core.CONTROLLER_ALIASES.items() if k in ("trim_lqr", "split_lqr")
]
KIND_ARG = Arg(st.sampled_from(FAST_KINDS), st.one_of(st.sampled_from(["trim-lqr", "", "TRIM_LQR"]), GARBAGE))


@budget(150)
@given(args=arguments({"kind": KIND_ARG, "obs": OBS_ARG, "model": MODEL_ARG}))
def test_baseline_actions(args):
    with time_limit():
        actions = call("baseline_actions", _core.baseline_actions, **args)
        if ok(actions):
            assert actions.dtype == np.float32 and (np.abs(actions) <= 1.0).all()
        kind = args.get("kind")
        kind = _core.CONTROLLER_ALIASES.get(kind, kind) if isinstance(kind, str) else kind
        if ok(actions) and kind != args["kind"]:  # an alias acts as the baseline it names
            assert np.array_equal(actions, _core.baseline_actions(**{**args, "kind": kind}))
        if kind in ("trim_lqr", "split_lqr") and "obs" in args:
            model = args.get("model")
            cls = unirider.control.TrimLQRPolicy if kind == "trim_lqr" else unirider.control.SplitLQRPolicy
            policy = cls(model if isinstance(model, Model) else None)
            call("Policy.predict", policy.predict, args["obs"])


T_ARG = Arg(st.one_of(st.floats(0, 20), st.just(0.0)), st.one_of(ANY_FLOAT, GARBAGE))


def exercise_controller(data: st.DataObject, c: Any, methods: list[str]) -> None:
    """Calls a drawn sequence of ``methods`` of the controller ``c`` with drawn arguments (valid
    mostly), then its properties and repr."""
    call("omega", lambda: c.omega)
    for method in data.draw(st.lists(st.sampled_from(methods), max_size=6), "methods"):
        if method == "reset":
            call(
                "reset",
                c.reset,
                **data.draw(
                    state_arguments(("q0", "qd", "tau")).map(lambda a: {k: v for k, v in a.items() if k == "q0"}),
                    "reset",
                ),
            )
        elif method in ("act", "step"):
            margs = data.draw(state_arguments(("q", "qd", "tau"), {"t": T_ARG}), method)
            margs.pop("tau", None)
            out = call(method, getattr(c, method), **margs)
            if ok(out) and method == "act":
                assert out.shape == (3,)
        elif method == "predict":
            extra = data.draw(
                st.fixed_dictionaries(
                    {},
                    optional={
                        "state": st.one_of(st.none(), GARBAGE),
                        "episode_start": st.one_of(st.none(), GARBAGE),
                        "deterministic": st.one_of(st.booleans(), st.sampled_from([np.bool_(True), 1, "yes", None])),
                    },
                ),
                "predict options",
            )
            out = call(
                "predict", c.predict, data.draw(st.one_of(OBS_ARG.valid, OBS_ARG.valid, OBS_ARG.bad), "obs"), **extra
            )
            if ok(out):
                assert out[1] is None
        elif method == "theta_w0":
            call("theta_w0", lambda: c.theta_w0)
        else:
            call(method, getattr(c, method))
    call("repr", repr, c)


@budget(150)
@given(data=st.data())
def test_lqr_controllers(data):
    cls = data.draw(st.sampled_from([_core.TrimLQR, _core.SplitLQR]), "class")
    omega = Arg(st.sampled_from([0.0, 2.0, 4.0, 6.0, 10 * math.pi, 3.3]), OMEGA_ARG.bad)
    args = data.draw(arguments({"omega": omega, "model": MODEL_ARG}), "args")
    with time_limit():
        c = call(f"{cls.__name__}()", cls, **args)
        if not ok(c):
            return
        methods = ["reset", "act", "act", "gains", "predict"] + (
            ["step", "step", "angles", "theta_w0"] if hasattr(c, "step") else []
        )
        exercise_controller(data, c, methods)


# --------------------------------------------------------------------------------------------
# Batch
# --------------------------------------------------------------------------------------------

BAD_FLOATS = st.one_of(
    st.sampled_from([math.nan, math.inf, -math.inf, -1.0, -1e-12, -1e300, 1.0000001e6, 1e7, 1e300]), GARBAGE
)
#: Bad periods stay cheap even on a build without the sub-step bound (a ratio like 0.01/1e-300
#: would be a whole number of sub-steps there: test_bounds_config has those).
BAD_PERIODS = st.one_of(st.sampled_from([math.nan, math.inf, -math.inf, -0.01, 0.0, 0.011, 0.0123, 0.02 / 3]), GARBAGE)

#: The configuration's one declaration (name, type, names, bound, default per task).
DECLARED = {f["name"]: f for f in _core.CONFIG_FIELDS}


def ends(f: dict) -> tuple[tuple[float, bool], tuple[float, bool]]:
    """A number field's bound (an int without one: [0, 2**64 - 1])."""
    return f["low"] or (0.0, False), f["high"] or (2.0**64 - 1, False)


def in_bound(f: dict, v: float) -> bool:
    (lo, lo_open), (hi, hi_open) = ends(f)
    return math.isfinite(v) and (v > lo if lo_open else v >= lo) and (v < hi if hi_open else v <= hi)


def declared_valid(f: dict) -> st.SearchStrategy:
    """Values the declaration allows: the default, the closed ends, values inside the bound,
    the names, both booleans (numbers given as ints too)."""
    default = f["default"]["ride"]
    if f["type"] == "bool":
        return st.booleans()
    if f["names"]:
        return st.sampled_from(list(f["names"]) + ([None, "none"] if f["type"].endswith("null") else []))
    if f["type"] == "mapping or null":
        return st.none()
    (lo, lo_open), (hi, hi_open) = ends(f)
    closed = [v for v, is_open in ((lo, lo_open), (hi, hi_open)) if not is_open and math.isfinite(v)]
    if f["type"] == "int":
        return st.one_of(st.just(default), st.sampled_from(closed), st.integers(int(lo), min(int(hi), 2**64 - 1)))
    inside = st.floats(max(lo, -1e6), min(hi, 1e6), exclude_min=lo_open or lo < -1e6, exclude_max=hi_open or hi > 1e6)
    return st.one_of(
        st.just(default),
        st.sampled_from(closed or [default]),
        inside,
        inside.map(lambda v: int(v)).filter(lambda v: in_bound(f, v)),
    )


def declared_bad(f: dict) -> st.SearchStrategy:
    """Values the declaration refuses: booleans (Python and numpy) for every non-bool field,
    numbers for a bool, NaN and infinities, just outside either end, floats for an int, names
    that are not, garbage."""
    common = [True, False, np.True_, np.False_, "x", [1.0], {"a": 1}, Opaque(), 1j]
    if f["type"] == "bool":
        return st.sampled_from([0, 1, 1.0, "true", None, [True], Opaque()])
    if f["names"]:
        return st.sampled_from(
            [n.upper() + "x" for n in f["names"]]
            + [3, 1.5, True, np.True_, [f["names"][0]]]
            + ([] if f["type"].endswith("null") else [None])
        )
    if f["type"] == "mapping or null":
        return st.sampled_from(
            [
                True,
                np.True_,
                1.0,
                "x",
                [1.7, 60],
                {"height": True, "mass": 60},
                {"height": [1.7, 1.8]},
                {"height": math.nan, "mass": 60},
                {"height": 1.7, "mass": 60, "bogus": 1},
                {"height": [2.0, 1.0], "mass": 60},
            ]
        )
    (lo, lo_open), (hi, hi_open) = ends(f)
    outside = []
    if math.isfinite(lo):
        outside += [lo, np.nextafter(lo, -math.inf), lo - 1.0] if lo_open else [np.nextafter(lo, -math.inf), lo - 1.0]
    if math.isfinite(hi):
        outside += [hi, np.nextafter(hi, math.inf), hi * 2 + 1] if hi_open else [np.nextafter(hi, math.inf), hi * 2 + 1]
    outside = [float(v) for v in outside if not in_bound(f, float(v))]
    if f["type"] == "int":
        outside = [int(v) for v in outside if v == int(v)] + [1.5, 8.0, np.float64(8.0), -1, 2**64, 2**70]
    return st.sampled_from(common + outside + [math.nan, math.inf, -math.inf, None, np.float32(math.nan)])


#: Valid values that keep an example cheap, where the declared range is costly (trim tables of
#: 10000 crank angles, episodes of 1e6 s, planners of 4096 samples) or ties fields together
#: (control_period a whole multiple of physics_dt): these replace the declared ones.
CHEAP_VALID: dict[str, st.SearchStrategy] = {
    "control_period": st.sampled_from([0.01, 0.02, 0.004, 0.05]),
    "physics_dt": st.sampled_from([0.002, 0.001, 0.0005, 0.01, 1e-4]),
    "time_limit": st.one_of(st.sampled_from([10.0, 0.02, 0.05, 1.0, 1e5, 1e6]), st.floats(1e-3, 100)),
    "speed_min": st.sampled_from([0.0, 0.5, 1.0, -0.5, 1.5]),
    "speed_max": st.sampled_from([0.0, 0.5, 1.0, 1.5, 2.0]),
    "speed_step": st.sampled_from([0.25, 0.5, 1.0]),
    "trim_points": st.sampled_from([4, 5, 8, 16, 72]),
    "crossing_window": st.one_of(st.sampled_from([0.01, 0.05, 0.5, 1e6]), st.floats(0.01, 10)),
    "mpc_horizon": st.sampled_from([4, 5, 10, 30]),
    "mpc_samples": st.sampled_from([2, 3, 8]),
    "bodies": st.sampled_from(
        [
            None,
            {"height": 1.7, "mass": 60},
            {"height": [1.6, 1.7], "mass": [55, 60], "height_step": 0.1, "mass_step": 5},
        ]
    ),
}

CONFIG_FIELDS: dict[str, Arg] = {
    name: Arg(CHEAP_VALID.get(name, declared_valid(f)), declared_bad(f)) for name, f in DECLARED.items()
}


def test_every_declared_field_is_thrown_at():
    """The strategies cover the declaration: a new field is thrown at without a new line here."""
    assert set(CONFIG_FIELDS) == {f["name"] for f in _core.CONFIG_FIELDS}
    assert set(CHEAP_VALID) <= set(CONFIG_FIELDS), "CHEAP_VALID names a field the core no longer has"


def _bad_examples(f: dict) -> list[Any]:
    out = [True, np.True_]
    if f["type"] == "bool":
        out = [1, 1.0, np.float64(0.0)]
    if f["type"] in ("float", "int"):
        out += [math.nan, math.inf, -math.inf]
        (lo, lo_open), (hi, hi_open) = ends(f)
        if math.isfinite(lo):
            out.append(lo - 1 if f["type"] == "int" else (lo if lo_open else float(np.nextafter(lo, -math.inf))))
        if math.isfinite(hi) and f["name"] != "mpc_seed":
            out.append(hi + 1 if f["type"] == "int" else (hi if hi_open else float(np.nextafter(hi, math.inf))))
    return out


@pytest.mark.parametrize("field", sorted(DECLARED))
def test_every_field_refuses_booleans_nan_and_out_of_range_alike(field):
    """Each field's refusal names the field and the value (Python and numpy booleans included)."""
    f = DECLARED[field]
    for value in _bad_examples(f):
        with time_limit():
            message = refused(lambda value=value: Batch(1, seed=0, config={field: value}))
        assert f"{field} = " in message and "must be" in message, f"{field} = {value!r}: {message}"


@st.composite
def configs(draw, valid: bool) -> Any:
    """Config overrides: a few fields with values meant to be accepted (a combination may still
    be refused, e.g. trim_lqr at another control period), or one of them bad, or a bad key, or
    not a dict."""
    keys = draw(st.lists(st.sampled_from(sorted(CONFIG_FIELDS)), min_size=0 if valid else 1, max_size=4, unique=True))
    d: dict[Any, Any] = {k: draw(CONFIG_FIELDS[k].valid) for k in keys}
    if valid:
        return d
    kind = draw(st.integers(0, 7))
    if kind == 0:
        return draw(st.sampled_from([[], "ride", 3, [("time_limit", 1.0)], Opaque()]))
    if kind == 1:
        d[draw(st.sampled_from(["task", "bogus_option", 7, None, ""]))] = draw(st.one_of(st.floats(0, 1), GARBAGE))
        return d
    d[keys[0]] = draw(CONFIG_FIELDS[keys[0]].bad)
    return d


#: Parameter sets for batches: a small pool (trims are cached per parameter set) or bad ones.
BATCH_PARAM_POOL = [{}, {"mbp_force": "paper"}, {"m_b": 40.0}, {"tau_t_max": 60.0, "tau_b_max": 80.0}]
BATCH_PARAMS_ARG = Arg(
    st.one_of(ABSENT, st.none(), st.sampled_from(BATCH_PARAM_POOL)),
    st.one_of(
        st.fixed_dictionaries({"m_b": st.sampled_from([math.nan, math.inf, -1.0, 0.0, -5.0, "heavy", None, [1.0]])}),
        st.sampled_from(
            [{"bogus": 1.0}, {"pedal_mode": "glue"}, {"pedal_mode": "clip"}, {3: 1.0}, {"R": 0.1}, [], "m_b", Opaque()]
        ),
    ),
)

BATCH_ARGS = {
    "num_envs": Arg(
        st.one_of(st.integers(1, 8), st.just(np.int64(3))),
        st.sampled_from([0, -1, 2**20 + 1, 2**64, 2**70, 1.5, "2", None]),
    ),
    "task": Arg(st.one_of(ABSENT, st.sampled_from(TIMED_TASKS)), st.sampled_from(["bogus", "Ride", "", None, 3])),
    # Always an int when valid: None (or no seed) draws a fresh seed, and the test must be reproducible.
    "seed": Arg(
        st.one_of(st.integers(0, 2**64 - 1), st.just(np.int64(5))),
        st.sampled_from([2**64, -1, 1.5, "3", [1, 2], np.float64(2.0), Opaque()]),
    ),
    "first_rider": Arg(
        st.one_of(ABSENT, st.integers(0, 10**6), st.sampled_from([2**63, 2**64 - 8])),
        st.sampled_from([2**64 - 1, 2**64, -1, 1.5, "0", None]),
    ),
    "num_threads": Arg(st.one_of(ABSENT, st.integers(0, 3)), st.sampled_from([257, 1000, -1, 2**64, 1.5, "1", None])),
    "autoreset": Arg(
        st.one_of(ABSENT, st.sampled_from(["next_step", "same_step", "disabled"])),
        st.sampled_from(["bogus", "", None, 3]),
    ),
    "params": BATCH_PARAMS_ARG,
    "config": Arg(st.one_of(ABSENT, st.none(), configs(True)), configs(False)),
}


def batch_actions(n: int) -> st.SearchStrategy:
    values = st.one_of(st.floats(-1.5, 1.5), st.floats(-1.5, 1.5), st.floats(-1.5, 1.5), st.floats(-1e6, 1e6), SPECIAL)
    good = hnp.arrays(np.float64, (n, 3), elements=st.floats(-1.5, 1.5))
    mixed = hnp.arrays(np.float64, (n, 3), elements=values)
    typed = st.tuples(good, st.sampled_from([np.float32, np.float16, np.int64, np.bool_])).map(
        lambda t: t[0].astype(t[1])
    )
    shapes = st.sampled_from([(n,), (3,), (n, 4), (n + 1, 3), (0, 3), (n, 3, 1), (), (3, n) if n != 3 else (2, 3)])
    wrong = shapes.flatmap(lambda s: hnp.arrays(np.float64, s, elements=st.floats(-1, 1)))
    as_list = good.map(lambda a: a.tolist())
    return st.one_of(good, good, good, good, good, mixed, typed, as_list, wrong, GARBAGE)


def reset_args(n: int) -> st.SearchStrategy:
    seeds = Arg(
        st.one_of(
            ABSENT, st.none(), st.integers(0, 2**64 - 1), st.lists(st.integers(0, 2**64 - 1), min_size=n, max_size=n)
        ),
        st.one_of(
            st.sampled_from([2**64, -1, 1.5, "3", np.float64(2.0), Opaque()]),
            st.lists(st.one_of(st.integers(-2, 2**65), st.floats(0, 9), GARBAGE), min_size=n, max_size=n),
            st.lists(st.integers(0, 9), max_size=n + 2).filter(lambda s: len(s) != n),
        ),
    )
    masks = Arg(
        st.one_of(
            ABSENT,
            st.none(),
            st.lists(st.booleans(), min_size=n, max_size=n).map(np.array),
            st.lists(st.booleans(), min_size=n, max_size=n),
        ),
        st.one_of(
            st.lists(st.booleans(), max_size=n + 2).filter(lambda s: len(s) != n),
            hnp.arrays(np.float64, (n,), elements=st.one_of(st.floats(-1, 1), SPECIAL)),
            GARBAGE,
        ),
    )
    return arguments({"seed": seeds, "mask": masks})


SNAPSHOT_VALUES = st.one_of(
    st.integers(-(2**70), 2**70),
    st.sampled_from([0, 1, 2**64 - 1, 2**32, -1]),
    st.floats(allow_nan=False, allow_infinity=False),
    st.sampled_from([1e300, -1e300, 1e39, 1e9, 2e9]),
    st.booleans(),
    st.none(),
    st.text(max_size=3),
    st.lists(st.floats(-10, 10), max_size=21),
)


@st.composite
def mutated_snapshot(draw, snapshot: str) -> Any:
    kind = draw(st.integers(0, 9))
    if kind <= 2:
        return snapshot
    if kind == 3:
        return draw(
            st.one_of(
                st.sampled_from([snapshot[: len(snapshot) // 2], "", "[]", "{}", "null", "[{}]", "[1]"]),
                st.text(max_size=20),
                st.sampled_from([None, 3, b"[]", ["x"]]),
            )
        )
    riders = json.loads(snapshot)
    if kind == 4:
        return json.dumps(draw(st.sampled_from([riders[:-1], riders + riders[:1], riders[::-1]])))
    i = draw(st.integers(0, len(riders) - 1))
    field = draw(st.sampled_from(sorted(riders[i])))
    value = riders[i][field]
    if isinstance(value, list) and value and draw(st.booleans()):
        value[draw(st.integers(0, len(value) - 1))] = draw(SNAPSHOT_VALUES)
    elif isinstance(value, dict) and value and draw(st.booleans()):
        sub = draw(st.sampled_from(sorted(value)))
        value[sub] = draw(st.one_of(SNAPSHOT_VALUES, st.lists(st.integers(0, 2**64), min_size=4, max_size=4)))
    else:
        value = draw(SNAPSHOT_VALUES)
    riders[i][field] = value
    return json.dumps(riders)


BATCH_OPS = ["step", "step", "step", "step", "step", "reset", "reset", "getters", "snapshot", "pickle"]


@budget(150, shrink=False)
@given(data=st.data())
def test_batch(data):
    args = data.draw(arguments(BATCH_ARGS), "args")
    with time_limit():
        b = call("Batch()", Batch, **args)
        if not ok(b):
            return
        n = b.num_envs
        assert 1 <= n <= 8
        check_batch(b, "Batch()")
        for op in data.draw(st.lists(st.sampled_from(BATCH_OPS), max_size=8), "ops"):
            if op == "step":
                call("Batch.step", b.step, data.draw(batch_actions(n), "actions"))
            elif op == "reset":
                call("Batch.reset", b.reset, **data.draw(reset_args(n), "reset"))
            elif op == "getters":
                for name in (
                    "num_envs",
                    "num_threads",
                    "first_rider",
                    "autoreset",
                    "task",
                    "config",
                    "params",
                    "model",
                    "substeps",
                    "weight",
                    "info_names",
                    "termination_names",
                ):
                    call(f"Batch.{name}", getattr, b, name)
                for name in ("observation_bounds", "states", "omega_refs", "episode_steps", "info_dicts"):
                    call(f"Batch.{name}()", getattr(b, name))
            elif op == "snapshot":
                snap = call("Batch.snapshot", b.snapshot)
                restored = call("Batch.restore", b.restore, data.draw(mutated_snapshot(snap), "snapshot"))
                if ok(restored):
                    call("Batch.states()", b.states)
                    check_batch(b, "Batch.restore")
                    call("Batch.step after restore", b.step, np.zeros((n, 3)))
            else:
                try:
                    copy = pickle.loads(pickle.dumps(b))
                except BaseException as e:
                    raise AssertionError(f"a working batch must pickle: {type(e).__name__}: {e}") from e
                check_batch(copy, "pickle(Batch)")
                np.testing.assert_array_equal(copy.states(), b.states())
            check_batch(b, f"Batch.{op}")


# --------------------------------------------------------------------------------------------
# The Python layer: gymnasium.make, the native VectorEnv, the SB3 VecEnv
# --------------------------------------------------------------------------------------------

ENV_ARGS = {
    "task": Arg(st.one_of(ABSENT, st.sampled_from(TIMED_TASKS)), st.sampled_from(["bogus", None, 3])),
    "pedal_mode": Arg(
        st.one_of(ABSENT, st.sampled_from([None, "project", "clip", "free"])), st.sampled_from(["glue", 3])
    ),
    "controller": Arg(
        st.one_of(ABSENT, st.sampled_from([None, "trim_lqr", "split_lqr", "none"])), st.sampled_from(["bogus", 3])
    ),
    "control_period": Arg(
        st.one_of(ABSENT, st.sampled_from([None, 0.01, 0.02])), st.sampled_from([-1.0, math.nan, "x"])
    ),
    "physics_dt": Arg(
        st.one_of(ABSENT, st.sampled_from([None, 0.002, 0.001])), st.sampled_from([0.0, math.nan, 0.003])
    ),
    "time_limit": Arg(
        st.one_of(ABSENT, st.sampled_from([None, 0.05, 1.0, 10.0])), st.sampled_from([0.0, -1.0, math.inf])
    ),
    "params": Arg(
        st.one_of(ABSENT, st.sampled_from(BATCH_PARAM_POOL)),
        st.sampled_from([{"bogus": 1.0}, {"m_b": math.nan}, "x", [1]]),
    ),
    "config": Arg(
        st.one_of(ABSENT, st.sampled_from([None, {}, {"time_limit": 0.1}, {"trim_points": 8}])),
        st.sampled_from([{"bogus": 1}, {"trim_points": 3}, [1], {"w_upright": -1.0}]),
    ),
}


def single_actions() -> st.SearchStrategy:
    good = st.tuples(
        hnp.arrays(np.float64, (3,), elements=st.floats(-1.5, 1.5)), st.sampled_from([np.float64, np.float32])
    ).map(lambda t: t[0].astype(t[1]))
    return st.one_of(good, good, good, good, good.map(list), bad_vectors([0.0, 0.0, 0.0], 1.0))


#: Non-negative int seeds (gymnasium itself raises gymnasium.error.Error for negative or float
#: seeds, before the environment sees them): from 2**64 on the batch refuses. No None: a first
#: reset without a seed draws one from the OS, and the test must be reproducible.
ENV_SEEDS = st.one_of(st.integers(0, 2**64 - 1), st.sampled_from([0, 2**64 - 1, 2**64, 2**70]))


@budget(60, shrink=False)
@given(data=st.data())
def test_gymnasium_env(data):
    args = data.draw(
        arguments(
            {
                **ENV_ARGS,
                "render_mode": Arg(st.sampled_from([None, None, "rgb_array"]), st.just("bogus")),
                "bogus_argument": Arg(ABSENT, st.just(1)),
            }
        ),
        "args",
    )
    with time_limit():
        # gymnasium 1.4's PassiveEnvChecker raises TypeError ("cannot unpack non-iterable
        # NoneType") at the first step after a refused first reset: its bug, not the property's.
        env = call("gymnasium.make", gym.make, unirider.ENV_ID, disable_env_checker=True, **args)
        if not ok(env):
            return
        try:
            options = data.draw(
                st.sampled_from([None, None, None, {}, {"reset_mask": [True]}, {"x": 1}, "opts"]), "options"
            )
            if not ok(call("env.reset", env.reset, seed=data.draw(ENV_SEEDS, "seed"), options=options)):
                if not ok(call("env.reset", env.reset, seed=0)):
                    return
            for _ in range(data.draw(st.integers(0, 8), "steps")):
                out = call("env.step", env.step, data.draw(single_actions(), "action"))
                if ok(out) and (out[2] or out[3]):
                    call("env.reset", env.reset)
            if args.get("render_mode") == "rgb_array" and data.draw(st.booleans(), "render"):
                call("env.render", env.render)
        finally:
            env.close()


@budget(30, shrink=False)
@given(render_mode=st.one_of(st.sampled_from([None, "rgb_array", "human", "bogus", ""]), GARBAGE))
def test_env_render_mode_argument(render_mode):
    # gymnasium.make itself calls render_mode.endswith(), so non-str render modes reach ours only here.
    with time_limit():
        env = call("IwaseAstromEnv(render_mode)", unirider.IwaseAstromEnv, render_mode=render_mode)
        if ok(env):
            env.close()


@budget(50, shrink=False)
@given(data=st.data())
def test_vector_env(data):
    args = data.draw(
        arguments(
            {
                **ENV_ARGS,
                "num_envs": BATCH_ARGS["num_envs"],
                "num_threads": Arg(
                    st.one_of(ABSENT, st.none(), st.integers(0, 2)), st.sampled_from([-1, 2**64, 1.5, "1", True])
                ),
            }
        ),
        "args",
    )
    with time_limit():
        env = call("gymnasium.make_vec", gym.make_vec, unirider.ENV_ID, vectorization_mode="vector_entry_point", **args)
        if not ok(env):
            return
        try:
            n = env.num_envs
            seed = data.draw(st.one_of(ENV_SEEDS, st.lists(st.integers(0, 9), min_size=n, max_size=n)), "seed")
            if not ok(call("VectorEnv.reset", env.reset, seed=seed)):
                if not ok(call("VectorEnv.reset", env.reset, seed=0)):
                    return
            for _ in range(data.draw(st.integers(0, 6), "steps")):
                call("VectorEnv.step", env.step, data.draw(batch_actions(n), "actions"))
        finally:
            env.close()


@budget(40, shrink=False)
@given(data=st.data())
def test_sb3_vec_env(data):
    sb3 = pytest.importorskip("unirider.sb3")
    args = data.draw(
        arguments(
            {
                **ENV_ARGS,
                "num_envs": BATCH_ARGS["num_envs"],
                "full_info": Arg(st.booleans(), ABSENT),
                "seed": Arg(st.integers(0, 2**64 - 1), st.sampled_from([2**64, -1, 1.5])),
            }
        ),
        "args",
    )
    with time_limit():
        venv = call("make_vec_env", sb3.make_vec_env, **args)
        if not ok(venv):
            return
        try:
            n = venv.num_envs
            if not ok(call("VecEnv.reset", venv.reset)):
                return
            for _ in range(data.draw(st.integers(0, 6), "steps")):
                out = call("VecEnv.step", venv.step, data.draw(batch_actions(n), "actions"))
                if ok(out):
                    for info in out[3]:
                        assert_finite(info.get("terminal_observation"), "terminal_observation")
        finally:
            venv.close()


# --------------------------------------------------------------------------------------------
# The input bounds, one by one (each a ValueError with a message)
# --------------------------------------------------------------------------------------------


def refused(fn: Callable[[], Any], *kinds: type[BaseException]) -> str:
    """The message of the refusal of fn(); fails on a return or on another exception."""
    kinds = kinds or (ValueError,)
    try:
        fn()
    except kinds as e:
        assert str(e).strip()
        return str(e)
    except BaseException as e:  # noqa: BLE001 - PanicException included
        if isinstance(e, (KeyboardInterrupt, SystemExit)):
            raise
        pytest.fail(f"raised {type(e).__module__}.{type(e).__qualname__}: {e}")
    pytest.fail("accepted")


@pytest.mark.parametrize(
    "config",
    [
        {"control_period": 0.2, "physics_dt": 1e-5},  # 20,000 sub-steps per control step
        {"control_period": 0.01, "physics_dt": 1e-300},  # 1e298 sub-steps
        {"control_period": 1e7, "physics_dt": 0.01},
        {"time_limit": 1.0000001e6},
        {"time_limit": 1e300},
        *({w: 1.0000001e6} for w in ("w_upright", "w_speed", "w_crossing", "w_effort", "w_action_rate", "w_violation")),
        {"w_upright": 1e308},
    ],
    ids=lambda c: ",".join(f"{k}={v:g}" for k, v in c.items()),
)
def test_bounds_config(config):
    with time_limit():
        refused(lambda: Batch(1, seed=0, config=config))


def test_bounds_config_edges_accepted():
    with time_limit():
        Batch(1, seed=0, config={"control_period": 0.1, "physics_dt": 1e-5, "time_limit": 1e6, "w_upright": 1e6})


@pytest.mark.parametrize("num_envs, first_rider", [(2, 2**64 - 1), (8, 2**64 - 4), (8, 2**64 - 7)])
def test_bounds_first_rider_overflow(num_envs, first_rider):
    """Rider indices first_rider .. first_rider + num_envs - 1 must fit in a u64 (no wrap)."""
    with time_limit():
        refused(lambda: Batch(num_envs, seed=0, first_rider=first_rider))
        assert Batch(num_envs, seed=0, first_rider=2**64 - num_envs).first_rider == 2**64 - num_envs


def test_bounds_num_threads():
    with time_limit():
        Batch(2, seed=0, num_threads=256)
        refused(lambda: Batch(2, seed=0, num_threads=257))


@pytest.mark.parametrize("name", ["m_b", "J_w", "g", "tau_t_max", "C_ws", "m_p"])
def test_bounds_parameters(name):
    with time_limit():
        refused(lambda: Model({name: 1.0000001e6}))
        refused(lambda: Model({name: 1e300}))


@pytest.mark.parametrize("x", [1.0000001e9, -2e9, 1e17, 1e300])
def test_bounds_angles(x):
    m = Model()
    q = [x, -0.05, -0.05, 0.0]
    with time_limit():
        refused(lambda: m.accelerations(q, REST_QD, REST_TAU))
        refused(lambda: m.positions(q))
        refused(lambda: m.energy(q, REST_QD))
        refused(lambda: m.simulate(q, REST_QD, t_end=0.01))


@pytest.mark.parametrize("seed", [1.0, 2.5, np.float64(3.0), "3", [1.0]])
def test_bounds_seeds_must_be_ints(seed):
    with time_limit():
        refused(lambda: Batch(1, seed=seed), ValueError, TypeError)
        b = Batch(1, seed=0)
        refused(lambda: b.reset(seed=seed), ValueError, TypeError)


@pytest.mark.parametrize("content", ["[]", "[9.81]", "3", '"m_b"', "null", "true"])
def test_bounds_json_file_must_be_an_object(tmp_path, content):
    path = tmp_path / "rider.json"
    path.write_text(content)
    with time_limit():
        refused(lambda: Model.from_file(path))


def test_bounds_file_size_and_kind(tmp_path):
    big = tmp_path / "big.toml"
    big.write_text("m_b = 30.0\n" + "#" * (1 << 20) + "\n")
    folder = tmp_path / "folder.toml"
    folder.mkdir()
    null = tmp_path / "null.toml"
    null.symlink_to("/dev/null")
    with time_limit():
        refused(lambda: Model.from_file(big))
        refused(lambda: Model.from_file(folder))
        refused(lambda: Model.from_file(null))  # a character device, not a regular file
        small = tmp_path / "small.toml"
        small.write_text("m_b = 30.0\n")
        assert Model.from_file(small).params["m_b"] == 30.0


@pytest.mark.parametrize("solver", ["dare", "care"])
@pytest.mark.parametrize("n, m", [(0, 0), (0, 1), (2, 0)])
def test_bounds_riccati_empty(solver, n, m):
    with time_limit():
        refused(lambda: getattr(_core, solver)(np.zeros((n, n)), np.zeros((n, m)), np.eye(n), np.eye(m)))


@pytest.mark.parametrize(
    "field, value",
    [
        ("steps", "limit+1"),
        ("steps", 2**64 - 1),
        ("grid", 10**6),
        ("obs", [0.0] * 19),
        ("q", [1e300] * 4),
        ("prev_action", [5.0, 0.0, 0.0]),
    ],
)
def test_bounds_restore_validates(field, value):
    b = Batch(1, seed=0, config={"time_limit": 0.05})
    b.reset()
    riders = json.loads(b.snapshot())
    riders[0][field] = 6 if value == "limit+1" else value  # 5 steps per episode
    with time_limit():
        refused(lambda: b.restore(json.dumps(riders)))
        b.step(np.zeros((1, 3)))  # the refused snapshot left the batch usable
        check_batch(b, "after a refused restore")


@pytest.mark.parametrize("task", unirider.TASKS)
def test_fresh_batch_pickles(task):
    """A batch pickles (and restores) before its first reset, as after it."""
    with time_limit():
        b = Batch(2, task, seed=0)
        copy = pickle.loads(pickle.dumps(b))
        np.testing.assert_array_equal(copy.states(), b.states())
        b.reset()
        copy = pickle.loads(pickle.dumps(b))
        np.testing.assert_array_equal(copy.obs, b.obs)


# Cases that would hang or crash this process on a build without the checks: in a child.
ISOLATED = {
    "from_file_fifo": """
        path = os.path.join(tmp, "fifo.toml"); os.mkfifo(path)
        core.Model.from_file(path)""",
    "from_file_dev_zero": """
        path = os.path.join(tmp, "zero.toml"); os.symlink("/dev/zero", path)
        core.Model.from_file(path)""",
    "num_threads_2_32": """
        core.Batch(2, seed=0, num_threads=2**32)""",
    "controller_unwrapping_forever": """
        class Chain:
            @property
            def _native(self):
                return Chain()
        core.Model().simulate([1.5707963, -0.05, -0.05, 0.0], [0.0] * 4, controller=Chain(), t_end=0.01)""",
}


@pytest.mark.parametrize("case", sorted(ISOLATED))
def test_bounds_isolated(tmp_path, case):
    code = textwrap.dedent(
        """
        import os, resource, sys
        resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))
        import unirider._core as core
        tmp = sys.argv[1]
        try:
        {body}
        except (ValueError, TypeError) as e:
            print("REFUSED", type(e).__name__, str(e).replace(chr(10), " "), flush=True)
        else:
            print("RETURNED", flush=True)
        """
    ).format(body=textwrap.indent(textwrap.dedent(ISOLATED[case]).strip(), "    "))
    try:
        r = subprocess.run(
            [sys.executable, "-c", code, str(tmp_path)],
            capture_output=True,
            text=True,
            timeout=15,
            env={**os.environ, "RUST_BACKTRACE": "0"},
        )
    except subprocess.TimeoutExpired:
        pytest.fail(f"{case}: hung (killed after 15 s)")
    out = (r.stdout + r.stderr).strip()
    assert r.returncode == 0, f"{case}: exit code {r.returncode} ({signal_name(r.returncode)}): {out[-800:]}"
    assert r.stdout.startswith("REFUSED"), f"{case}: {out[-800:]}"
    assert len(r.stdout.split(maxsplit=2)) == 3, f"{case}: a refusal without a message"


def signal_name(rc: int) -> str:
    if rc < 0:
        with contextlib.suppress(ValueError):
            return signal.Signals(-rc).name
    return "exit"


# --------------------------------------------------------------------------------------------
# Model.from_body and the planner (MPC)
# --------------------------------------------------------------------------------------------

#: Heights and masses the body model supports are [1.15, 2.10] m and [20, 150] kg.
FROM_BODY_ARGS = {
    "height": Arg(
        st.one_of(ABSENT, st.floats(1.15, 2.10), st.sampled_from([1.15, 2.10, 2, np.float64(1.7)])),
        st.one_of(SPECIAL, st.sampled_from([1.1, 2.2, -1.7, True, np.True_, "1.7", [1.7], Opaque()])),
    ),
    "mass": Arg(
        st.one_of(ABSENT, st.floats(20, 150), st.sampled_from([20, 150, np.int64(60)])),
        st.one_of(SPECIAL, st.sampled_from([19.0, 151.0, -60.0, False, np.False_, "60", [60.0], None])),
    ),
    "r_w": Arg(ABSENT, st.one_of(SPECIAL, st.sampled_from([True, np.True_, "big", None, -0.3, 1e6]))),
    "m_b": Arg(st.one_of(ABSENT, st.floats(30, 50)), st.one_of(SPECIAL, st.sampled_from([True, np.False_, "x", -1.0]))),
    "mbp_force": Arg(
        st.one_of(ABSENT, st.sampled_from(["saddle", "paper"])), st.sampled_from(["glue", 1.0, True, None])
    ),
}


@budget(80)
@given(args=arguments(FROM_BODY_ARGS))
def test_model_from_body(args):
    with time_limit():
        m = call("Model.from_body", Model.from_body, **args)
        if ok(m):
            call("Model.from_body().params", lambda: m.params)
            call("Model.from_body().energy", m.energy, REST_Q, REST_QD)


MPC_ARGS = {
    "omega": Arg(st.sampled_from([0.0, 1.0, 4.0, 2.5]), st.one_of(SPECIAL, st.sampled_from(["4", None, True, [4.0]]))),
    "horizon": Arg(
        st.one_of(ABSENT, st.sampled_from([4, 5, 10])),
        st.sampled_from([0, -1, 1001, 2**64, 2**70, 1.5, "8", None, True]),
    ),
    "samples": Arg(
        st.one_of(ABSENT, st.sampled_from([2, 3, 8])), st.sampled_from([0, 1, 4097, -1, 2**64, 2.5, None, True])
    ),
    "sigma": Arg(st.one_of(ABSENT, st.floats(0, 2)), st.one_of(SPECIAL, st.sampled_from([-0.1, 2.5, "x", None]))),
    "knots": Arg(st.one_of(ABSENT, st.sampled_from([1, 2, 4])), st.sampled_from([0, 11, -1, 1.5, None])),
    "relax": Arg(st.one_of(ABSENT, st.floats(0, 1)), st.one_of(SPECIAL, st.sampled_from([-0.5, 1.5, "x"]))),
    "screen": Arg(st.one_of(ABSENT, st.booleans()), st.sampled_from(["yes", None, 2])),
    "seed": Arg(st.one_of(ABSENT, st.integers(0, 2**64 - 1)), st.sampled_from([-1, 2**64, 1.5, "0", None])),
    "pedal_mode": Arg(
        st.one_of(ABSENT, st.sampled_from(["project", "clip", "free"])), st.sampled_from(["glue", None, 3])
    ),
    # (the orbit LQR's nominal is ridden in test_orbit.py: these speeds mostly have no orbit)
    "nominal": Arg(st.one_of(ABSENT, st.just("trim_lqr")), st.sampled_from(["orbit", "TrimLqr", "", None, 3])),
    "model": MODEL_ARG,
}


@budget(60, shrink=False)
@given(data=st.data())
def test_mpc(data):
    args = data.draw(arguments(MPC_ARGS), "args")
    with time_limit():
        mpc = call("MPC()", _core.MPC, **args)
        if not ok(mpc):
            return
        q, qd, _ = STATES[data.draw(st.sampled_from(sorted(STATES)), "state")]
        if ok(call("MPC.reset", mpc.reset, data.draw(q.valid, "q0"))):
            for k in range(data.draw(st.integers(1, 3), "steps")):
                bad = data.draw(st.integers(0, 4), "bad") == 0
                call(
                    "MPC.act",
                    mpc.act,
                    data.draw(q.bad if bad else q.valid, "q"),
                    data.draw(qd.valid, "qd"),
                    data.draw(st.one_of(st.just(0.01 * k), SPECIAL) if bad else st.just(0.01 * k), "t"),
                )


# --------------------------------------------------------------------------------------------
# Booleans are not numbers (Python's True == 1 notwithstanding)
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("true", [True, np.True_], ids=["True", "np.True_"])
@pytest.mark.parametrize(
    "case",
    [
        "Model({m_b})",
        "Model.from_body(r_w)",
        "Model.from_body(height)",
        "Model.from_body(mass)",
        "Batch(params)",
        "Batch(config w_effort)",
        "Batch(config trim_points)",
    ],
)
def test_booleans_are_refused_where_numbers_are_read(case, true):
    calls = {
        "Model({m_b})": lambda: Model({"m_b": true}),
        "Model.from_body(r_w)": lambda: Model.from_body(1.7, 60, r_w=true),
        "Model.from_body(height)": lambda: Model.from_body(true, 60),
        "Model.from_body(mass)": lambda: Model.from_body(1.7, true),
        "Batch(params)": lambda: Batch(1, seed=0, params={"tau_b_max": true}),
        "Batch(config w_effort)": lambda: Batch(1, seed=0, config={"w_effort": true}),
        "Batch(config trim_points)": lambda: Batch(1, seed=0, config={"trim_points": true}),
    }
    with time_limit():
        message = refused(calls[case])
    assert "boolean" in message or "= true must be" in message, message


def test_numpy_and_large_ints_are_ints_in_config():
    """An int field takes numpy ints and ints up to 2**64 - 1, as MPC(seed=...) does."""
    with time_limit():
        b = Batch(
            1, seed=0, config={"trim_points": np.int64(8), "mpc_seed": np.uint64(2**63), "mpc_horizon": np.int32(8)}
        )
        assert (b.config["trim_points"], b.config["mpc_seed"], b.config["mpc_horizon"]) == (8, 2**63, 8)
        assert Batch(1, seed=0, config={"mpc_seed": 2**64 - 1}).config["mpc_seed"] == 2**64 - 1
        assert "mpc_seed = " in refused(lambda: Batch(1, seed=0, config={"mpc_seed": 2**64}))


# --------------------------------------------------------------------------------------------
# Periodic orbits and the orbit LQR
# --------------------------------------------------------------------------------------------

#: Valid speeds whose orbits the first example solves and the cache keeps (a new speed or new
#: margins cost up to seconds of solving); every option's valid value is its default, so that
#: the valid calls hit the cache and the refusals are what is explored.
ORBIT_OMEGA = Arg(
    st.sampled_from([5.0, 15.0]), st.one_of(SPECIAL, GARBAGE, st.sampled_from([0.0, 0.5, -15.0, 101.0, 1e9]))
)
#: Margins no orbit can have (a tiny positive one is valid, and may cost a long solve).
NO_MARGIN = st.sampled_from([math.nan, math.inf, -math.inf, -1e300, 1e300, 1.7976931348623157e308])
ORBIT_OPTIONS = {
    "n": Arg(st.one_of(ABSENT, st.just(0)), st.sampled_from([-1, 1, 3, 2**64, 1.5, "8", None, True])),
    "substeps": Arg(st.one_of(ABSENT, st.just(5)), st.sampled_from([0, -1, 10**6, 2**64, 2.5, None, True])),
    "pedal_min": Arg(
        st.one_of(ABSENT, st.just(5.0)), st.one_of(NO_MARGIN, st.sampled_from([-1.0, 1e7, "5", None, True]))
    ),
    "saddle_min": Arg(
        st.one_of(ABSENT, st.just(150.0)), st.one_of(NO_MARGIN, st.sampled_from([-1.0, 1e7, "x", None, True]))
    ),
    "cp_max": Arg(
        st.one_of(ABSENT, st.just(0.05)), st.one_of(NO_MARGIN, st.sampled_from([0.0, -0.05, 1.0, "x", None, True]))
    ),
    "reach_max": Arg(
        st.one_of(ABSENT, st.just(0.97)), st.one_of(NO_MARGIN, st.sampled_from([0.0, 1.5, -1.0, None, True]))
    ),
    "cp_weight": Arg(st.one_of(ABSENT, st.just(1.0)), st.one_of(NO_MARGIN, st.sampled_from([-1.0, "x", None, True]))),
    "max_iterations": Arg(st.one_of(ABSENT, st.just(150)), st.sampled_from([0, -1, 2**64, 1.5, None, True])),
}
ORBIT_MODEL = Arg(st.one_of(ABSENT, st.none(), st.just(MODEL_POOL[0])), MODEL_ARG.bad)


@budget(40, shrink=False)
@given(args=arguments({"omega": ORBIT_OMEGA, "model": ORBIT_MODEL, **ORBIT_OPTIONS}))
def test_orbit(args):
    with time_limit(30.0):
        o = call("orbit", _core.orbit, **args)
        if ok(o):
            assert o["feasible"] and o["tau"].shape == (o["n"], 3)


#: A transient's start: valid, or not four finite numbers.
BAD_VECTOR = st.sampled_from([[math.nan, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [math.inf] * 4, "x", None, [True] * 4])
TRANSIENT_ARGS = {
    "omega": ORBIT_OMEGA,
    "q0": Arg(st.just([0.0, 0.0, 0.0, 0.0]), BAD_VECTOR),
    "qd0": Arg(st.just([5.0, 0.0, 0.0, 0.0]), BAD_VECTOR),
    "steps": Arg(st.sampled_from([1, 2]), st.sampled_from([0, -1, 2001, 2**64, 1.5, None, True])),
    "model": ORBIT_MODEL,
    **{k: v for k, v in ORBIT_OPTIONS.items() if k not in ("n", "substeps", "max_iterations")},
    # A few iterations a rung: the valid calls stay short, the refusals are what is explored.
    "max_iterations": Arg(st.just(3), st.sampled_from([0, -1, 2**64, 1.5, None, True])),
}


@budget(25, shrink=False)
@given(args=arguments(TRANSIENT_ARGS))
def test_transient(args):
    with time_limit(60.0):
        t = call("transient", _core.transient, **args)
        if ok(t):
            assert 0.0 <= t["reached"] <= 1.0 and t["tau"].shape[1] == 3


@budget(25, shrink=False)
@given(data=st.data())
def test_orbit_lqr(data):
    args = data.draw(arguments({"omega": ORBIT_OMEGA, "model": ORBIT_MODEL}), "args")
    with time_limit(30.0):
        c = call("OrbitLQR()", _core.OrbitLQR, **args)
        if not ok(c):
            return
        exercise_controller(data, c, ["reset", "act", "act", "predict", "orbit", "gains", "theta_w0"])


#: The six muscle activations: in [0, 1] (mostly), or anything.
ACTIVATIONS_ARG = Arg(
    hnp.arrays(np.float64, (6,), elements=st.floats(0, 1)),
    st.one_of(GARBAGE, hnp.arrays(np.float64, st.sampled_from([(6,), (5,), (2, 3)]), elements=ANY_FLOAT)),
)


@budget(60)
@given(data=st.data())
def test_muscle_lqr(data):
    omega = Arg(st.sampled_from([0.0, 2.0, 4.0]), OMEGA_ARG.bad)
    args = data.draw(arguments({"omega": omega, "model": MODEL_ARG}), "args")
    with time_limit():
        c = call("MuscleLQR()", _core.MuscleLQR, **args)
        if not ok(c):
            return
        # act needs the activations it is not given: always refused, with a message.
        assert not ok(call("act", c.act, np.zeros(4), np.zeros(4), 0.0))
        exercise_controller(data, c, ["reset", "gains", "predict", "theta_w0"])
        for _ in range(data.draw(st.integers(0, 3), "calls")):
            margs = data.draw(state_arguments(("q", "qd"), {"t": T_ARG, "activations": ACTIVATIONS_ARG}), "act")
            out = call("act_with_muscles", c.act_with_muscles, **margs)
            if ok(out):
                assert out.shape == (3,)
        # Observations with the activation block (width 26), read as the environment writes them.
        rows = data.draw(hnp.arrays(np.float64, (2, 26), elements=st.floats(-2, 2)), "muscle rows")
        rows[:, 9] = c.omega
        rows[:, 20:] = data.draw(hnp.arrays(np.float64, (2, 6), elements=st.floats(-0.5, 1.5)), "activations")
        call("predict", c.predict, rows.astype(np.float32))


#: Every public name of ``_core`` and the test above that throws values at it (the schema
#: tables are data, read by the tests of the environment that uses them).
COVERED = {
    "Batch": test_batch, "Model": test_model_construction, "MPC": test_mpc, "OrbitLQR": test_orbit_lqr,
    "MuscleLQR": test_muscle_lqr,
    "SplitLQR": test_lqr_controllers, "TrimLQR": test_lqr_controllers, "baseline_actions": test_baseline_actions,
    "care": test_riccati, "dare": test_riccati, "linearize": test_linearize, "orbit": test_orbit, "trim": test_trim,
    "trim_table": test_trim_table, "zoh": test_zoh, "transient": test_transient,
    "CONFIG_FIELDS": test_every_declared_field_is_thrown_at, "CONTROLLERS": test_batch, "EPISODE_FIELDS": test_batch,
    "CONTROLLER_ALIASES": test_baseline_actions,
    "INFO_FIELDS": test_batch, "OBSERVATION_FIELDS": test_batch, "TERMINATION_NAMES": test_batch,
    "TASKS": test_gymnasium_env,
}  # fmt: skip


def test_every_public_name_of_the_core_is_thrown_at():
    public = {name for name in dir(_core) if not name.startswith("_") and name != "__version__"}
    assert public == set(COVERED), (
        f"not covered: {sorted(public - set(COVERED))}; gone: {sorted(set(COVERED) - public)}"
    )


# --------------------------------------------------------------------------------------------
# The command lines: every argument of the evaluation's commands and subcommands
# --------------------------------------------------------------------------------------------
#
# The property, for every command line drawn from the declared arguments (argparse's actions:
# a new flag is thrown at without a new line here, unless its type is a plain string): the
# command either gets past every check to its work (stubbed: ``ReachedCommandWork``), or it
# refuses with exit code 2 and one message, before any work; never a traceback. And every
# argument's bad values are refused by name (``test_every_command_argument_refuses_...``).

import argparse  # noqa: E402
import importlib.util  # noqa: E402
import io  # noqa: E402
from unittest import mock  # noqa: E402

from unirider.evaluation import bodies as bodies_cli  # noqa: E402
from unirider.evaluation import ceiling as ceiling_cli  # noqa: E402
from unirider.evaluation import cli as evaluation_cli  # noqa: E402
from unirider.evaluation import cluster  # noqa: E402
from unirider.evaluation import datasets as datasets_cli  # noqa: E402
from unirider.evaluation import figures as figures_cli  # noqa: E402
from unirider.evaluation import push_curve as push_curve_cli  # noqa: E402
from unirider.evaluation import suite as suite_cli  # noqa: E402
from unirider.evaluation.rollouts import parse_json  # noqa: E402

HAS_MINARI = importlib.util.find_spec("minari") is not None


class ReachedCommandWork(Exception):
    """Raised by the stand-in of a command's work: every check came before it and passed."""


def _reached(*args: Any, **kwargs: Any) -> Any:
    raise ReachedCommandWork


def _grid_parser() -> argparse.ArgumentParser:
    subparsers = next(a for a in bodies_cli.parser()._actions if isinstance(a, argparse._SubParsersAction))
    return subparsers.choices["grid"]


#: Command → (its main, the argv before its own arguments, its parser, the work its checks
#: must come before, as (object, attribute) to stub).
CLI_COMMANDS: dict[str, tuple[Callable[..., int], list[str], argparse.ArgumentParser, list[tuple[Any, str]]]] = {
    "evaluation": (evaluation_cli.main, [], evaluation_cli.parser(), [(evaluation_cli, "evaluate_policy")]),
    "suite": (evaluation_cli.main, ["suite"], suite_cli.parser(),
              [(suite_cli, "evaluate_policy"), (suite_cli, "curve")]),
    "push-curve": (evaluation_cli.main, ["push-curve"], push_curve_cli.parser(), [(push_curve_cli, "survivals")]),
    "ceiling": (evaluation_cli.main, ["ceiling"], ceiling_cli.parser(), [(ceiling_cli, "compute")]),
    "dataset": (evaluation_cli.main, ["dataset"], datasets_cli.parser(), [(datasets_cli.Recorder, "record")]),
    "bodies grid": (bodies_cli.main, ["grid"], _grid_parser(), [(bodies_cli, "evaluate_grid")]),
    "figures": (figures_cli.main, [], figures_cli.parser(), [(figures_cli, "record")]),
}  # fmt: skip

#: The policies drawn as valid: the baselines that build in milliseconds (the planner and the
#: orbit LQR build per grid speed, for seconds; they are ridden in their own tests).
CHEAP_POLICIES = ["zero", "trim_lqr", "split_lqr", "lqr", "split-lqr"]  # the core's names and their older ones
#: An existing regular file: not an --out folder.
NOT_A_FOLDER = "<a file>"

#: The arguments of a plain string type, which the declaration does not describe: dest →
#: (valid values, bad values) as strings ("<out>": a fresh folder, NOT_A_FOLDER: a file).
STRING_ARGS: dict[str, tuple[list[str], list[str]]] = {
    "policy": (CHEAP_POLICIES, ["bogus", "agent:nope", "/nonexistent/model.zip", ""]),
    "out": (["<out>"], [NOT_A_FOLDER]),
    "against": (["zero"], ["nope"]),
    "floor": (["zero", "trim_lqr", "lqr"], ["bogus"]),
    "reference": (["trim_lqr", "split_lqr", "split-lqr"], ["bogus"]),
    "info": (["cp", "termination"], ["bogus"]),
    "dataset_id": (["unirider/ride/test-v0"], ["no version", "x-v0-"]),
    # A recording costs a viewer's import and a file per run: only its absence is drawn as valid.
    "rerun": ([], ["rides.txt", "/", "rides"]),
}


def _type_name(action: argparse.Action) -> str:
    t = action.type
    return getattr(t, "__name__", "") if t is not None else ""


def _bounds(name: str) -> tuple[int, int | None]:
    """(lo, hi) of an ``integer >= lo`` or ``integer in [lo, hi]`` type."""
    if name.startswith("integer >= "):
        return int(name.removeprefix("integer >= ")), None
    lo, hi = name.removeprefix("integer in [").rstrip("]").split(", ")
    return int(lo), int(hi)


def _axis_values(action: argparse.Action) -> tuple[list[str], list[str]]:
    """--heights and --masses: LO HI STEP triples (a few bodies) and bad ones."""
    lo, hi = (1.7, 1.8) if action.dest == "heights" else (60.0, 65.0)
    step = hi - lo
    valid = [f"{lo} {lo} 0", f"{lo} {hi} {step}"]
    bad = [
        f"{hi} {lo} {step}",
        f"{lo} {hi} 0",
        f"nan {hi} {step}",
        f"{lo} inf {step}",
        f"{lo} {hi} -{step}",
        "0.1 0.2 0.05",
    ]
    return valid, bad


def argument_values(action: argparse.Action) -> tuple[list[list[str]], list[list[str]]]:
    """(valid, bad) ways to give one argument, each as the argv words ([] leaves it out)."""
    flag = action.option_strings[0]

    def as_words(values):
        return [[flag, *v.split(" ")] if action.nargs == 3 else [flag, v] for v in values]

    absent = [] if action.required else [[]]
    if isinstance(action, argparse.BooleanOptionalAction):
        return [[], [flag], [action.option_strings[1]]], [[f"{flag}=yes"]]
    if action.nargs == 0:  # store_true
        return [[], [flag]], [[f"{flag}=1"]]
    if action.choices is not None:
        names = [c for c in action.choices if c != "cruise"]  # cruise solves seven orbits when built
        return absent + as_words(names), as_words(["bogus", ""])
    name = _type_name(action)
    if name.startswith("integer"):
        lo, hi = _bounds(name)
        valid = [lo, lo + 1] if hi is None else [lo, hi, (lo + hi) // 2]
        bad = [lo - 1, "x", "1.5", "nan", ""] + ([] if hi is None else [hi + 1])
        return absent + as_words([str(v) for v in valid]), as_words([str(v) for v in bad])
    if name == "seed":
        return absent + as_words(["0", "7"]), as_words(["-1", str(2**64), "x", "1e3"])
    if name == "number > 0":
        return absent + as_words(["0.5", "2"]), as_words(["0", "-1", "nan", "inf", "x"])
    if action.type is push_curve_cli.parse_impulses:
        return absent + as_words(["0", "0,5", "10,0"]), as_words(["5000", "-1", "nan", "x,1", ""])
    if action.type is parse_json:
        return absent + as_words(['{"time_limit": 0.3}', "{}"]), as_words(["[]", "{", "3", '"ride"'])
    if isinstance(action, bodies_cli.AxisAction):
        valid, bad = _axis_values(action)
        return absent + as_words(valid), as_words(bad)
    if action.type is cluster.ray_address:  # no cluster here: only the flag's absence is valid
        return absent, as_words(["", "localhost", "host:0", "host:70000", "a b:1", "ray://:1"])
    if action.type is None and action.dest in STRING_ARGS:
        valid, bad = STRING_ARGS[action.dest]
        return absent + as_words(valid), as_words(bad)
    raise KeyError(f"{flag}: no values to throw at it (type {name or action.type!r}): add them to STRING_ARGS")


def command_arguments(command: str) -> dict[str, tuple[list[list[str]], list[list[str]]]]:
    """Every argument of ``command`` (but --help) → its (valid, bad) words."""
    parser = CLI_COMMANDS[command][2]
    return {a.option_strings[0]: argument_values(a) for a in parser._actions if not isinstance(a, argparse._HelpAction)}


def test_every_command_argument_is_thrown_at():
    """Each argument of each command has values to throw at it, from its declaration where the
    type says what it takes; and the commands are the console script's (``cli.SUBCOMMANDS``)."""
    assert set(evaluation_cli.SUBCOMMANDS) <= set(CLI_COMMANDS)
    for command in CLI_COMMANDS:
        for flag, (valid, bad) in command_arguments(command).items():
            assert valid and bad, f"{command} {flag}"


def _command_argv(words: list[list[str]], folder: Any) -> list[str]:
    """The argv of the drawn words, with "<out>" a fresh folder and NOT_A_FOLDER a file."""
    argv = [w for group in words for w in group]
    fresh = folder / f"out{len(list(folder.iterdir()))}"
    afile = folder / "a-file"
    afile.touch()
    return [str(fresh) if w == "<out>" else str(afile) if w == NOT_A_FOLDER else w for w in argv]


def run_command(command: str, argv: list[str]) -> tuple[Any, str]:
    """(exit code or "work", stderr) of the command on ``argv``, its work stubbed."""
    main, prefix, _, work = CLI_COMMANDS[command]
    err = io.StringIO()
    with contextlib.ExitStack() as stack:
        for owner, name in work:
            stack.enter_context(mock.patch.object(owner, name, _reached))
        stack.enter_context(contextlib.redirect_stderr(err))
        stack.enter_context(contextlib.redirect_stdout(io.StringIO()))
        try:
            code: Any = main([*prefix, *argv])
        except SystemExit as e:
            code = e.code
        except ReachedCommandWork:
            code = "work"
    return code, err.getvalue()


def check_refusal(command: str, argv: list[str], code: Any, err: str) -> None:
    assert code in ("work", 0, 2), f"{command} {argv}: exit {code!r}: {err[-600:]}"
    assert "Traceback" not in err, f"{command} {argv}: {err[-1500:]}"
    if code == 2:
        assert err.strip().splitlines()[-1].split(": error: ", 1)[-1].strip(), f"{command} {argv}: no message"


def _commands_here() -> list[str]:
    return [c for c in CLI_COMMANDS if c != "dataset" or HAS_MINARI]


@pytest.mark.parametrize("command", _commands_here())
@budget(25, shrink=False)
@given(data=st.data())
def test_command_lines(tmp_path_factory, command, data):
    folder = tmp_path_factory.mktemp("cli")
    arguments = command_arguments(command)
    flags = sorted(arguments)
    mode = data.draw(st.integers(0, 3), "mode")
    bad = {data.draw(st.sampled_from(flags), "bad flag")} if mode == 0 else set()
    words = []
    for flag in flags:
        valid, wrong = arguments[flag]
        words.append(data.draw(st.sampled_from(wrong if flag in bad else valid), flag))
    argv = _command_argv(words, folder)
    with time_limit(30.0):  # the first batch of a task builds its trims (cached after)
        code, err = run_command(command, argv)
    check_refusal(command, argv, code, err)
    note(f"{command}: {code}")


def _bad_argument_cases() -> list[tuple[str, str, list[str]]]:
    return [
        (command, flag, bad)
        for command in _commands_here()
        for flag, (_, wrong) in command_arguments(command).items()
        for bad in wrong
    ]


#: The arguments every command needs, besides the one under test (a valid run otherwise).
REQUIRED = {"dataset": ["--policy", "lqr", "--out", "<out>"]}


@pytest.mark.parametrize(
    ("command", "flag", "bad"), _bad_argument_cases(), ids=lambda v: " ".join(v) if isinstance(v, list) else str(v)
)
def test_every_command_argument_refuses_its_bad_values_by_name_before_any_work(tmp_path, command, flag, bad):
    """A bad value of one argument (the rest valid) is refused with exit code 2 and a message
    naming the argument or the value, before the command's work."""
    given = [] if flag in ("--policy", "--out") else REQUIRED.get(command, [])
    out = [] if flag == "--out" or "--out" in given else ["--out", "<out>"]
    argv = _command_argv([bad, given, out], tmp_path)
    with time_limit(30.0):
        code, err = run_command(command, argv)
    check_refusal(command, argv, code, err)
    value = (bad[-1] if len(bad) > 1 else bad[0]).removeprefix("agent:")  # a shipped agent is named without it
    assert code == 2, f"{command} {argv}: accepted ({code})"
    assert flag in err or (value and value in err), f"{command} {argv}: the message names neither: {err[-400:]}"
