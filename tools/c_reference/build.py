"""Compiles the C reference (``reference.c`` with the generated ``model_terms.c``) at run time
into a temporary directory, never into the source tree, and calls it through ctypes.

    ref = CReference()                       # cc -O3 -march=native -shared -fPIC, in a temporary directory
    ref.accelerations(p, q, qd, tau)         # q̈, p = body_parameters(unirider.Model().params)
    ref.rk4(p, q, qd, tau, 0.002)            # one RK4 step
    ref.bench(p, q0, qd0, tau, 0.002, steps, restart)   # seconds for `steps` RK4 steps
"""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from tools.c_reference import PARAMS

HERE = Path(__file__).resolve().parent
FLAGS = ("-O3", "-march=native", "-shared", "-fPIC")


def compiler() -> str | None:
    """The C compiler to use: $CC, else cc, gcc or clang on the PATH; None if there is none."""
    for name in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if name and (path := shutil.which(name)):
            return path
    return None


def body_parameters(params: Mapping[str, float | str]) -> np.ndarray:
    """The C's parameter array, in `PARAMS` order, from a parameter dict (`Model().params`)."""
    return np.array([float(params[name]) for name in PARAMS], dtype=np.float64)


_D = ctypes.POINTER(ctypes.c_double)


def _ptr(a: np.ndarray) -> ctypes._Pointer:
    return a.ctypes.data_as(_D)


def _vector(v: object, n: int, name: str) -> np.ndarray:
    a = np.ascontiguousarray(v, dtype=np.float64)
    if a.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {a.shape}")
    return a


class CReference:
    """The compiled C reference, loaded through ctypes."""

    def __init__(self, terms: str = "model_terms.c", cc: str | None = None, flags: tuple[str, ...] = FLAGS) -> None:
        """Compiles ``reference.c`` with the generated ``terms`` (``model_terms.c``: the algebraic leg
        closure; ``model_terms_acos.c``: the literal one)."""
        if not (HERE / terms).is_file():
            raise ValueError(f"no generated terms {terms!r} in {HERE}")
        cc = cc or compiler()
        if cc is None:
            raise RuntimeError("no C compiler found (set CC, or install cc, gcc or clang)")
        self._dir = tempfile.TemporaryDirectory(prefix="unirider-cref-")
        lib = Path(self._dir.name) / "libunirider_cref.so"
        command = [cc, *flags, f'-DMODEL_TERMS="{terms}"', "-o", str(lib), str(HERE / "reference.c"), "-lm"]
        t0 = time.perf_counter()
        done = subprocess.run(command, capture_output=True, text=True)
        if done.returncode != 0:
            raise RuntimeError(f"{' '.join(command)} failed:\n{done.stderr}")
        self.terms = terms
        self.command = " ".join(command)
        self.compile_s = time.perf_counter() - t0
        self._lib = ctypes.CDLL(str(lib))
        self._lib.unirider_qdd.argtypes = [_D] * 5
        self._lib.unirider_qdd.restype = ctypes.c_int
        self._lib.unirider_rk4.argtypes = [_D] * 4 + [ctypes.c_double]
        self._lib.unirider_rk4.restype = ctypes.c_int
        self._lib.unirider_bench.argtypes = [_D] * 4 + [ctypes.c_double, ctypes.c_long, ctypes.c_long, _D, _D]
        self._lib.unirider_bench.restype = ctypes.c_long

    def accelerations(self, p: object, q: object, qd: object, tau: object) -> np.ndarray:
        """q̈ at (q, q̇) under torques τ = (τb, τtL, τtR)."""
        p, q, qd, tau = (
            _vector(v, n, name) for v, n, name in ((p, len(PARAMS), "p"), (q, 4, "q"), (qd, 4, "qd"), (tau, 3, "tau"))
        )
        out = np.empty(4)
        if self._lib.unirider_qdd(_ptr(p), _ptr(q), _ptr(qd), _ptr(tau), _ptr(out)):
            raise ValueError(f"the C reference cannot evaluate q = {q.tolist()}, qd = {qd.tolist()} (out of reach)")
        return out

    def rk4(self, p: object, q: object, qd: object, tau: object, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """One RK4 step of length dt: the new (q, q̇)."""
        p, tau = _vector(p, len(PARAMS), "p"), _vector(tau, 3, "tau")
        q, qd = _vector(q, 4, "q").copy(), _vector(qd, 4, "qd").copy()
        if self._lib.unirider_rk4(_ptr(p), _ptr(q), _ptr(qd), _ptr(tau), float(dt)):
            raise ValueError("the C reference's RK4 step left the model's reach")
        return q, qd

    def bench(self, p: object, q0: object, qd0: object, tau: object, dt: float, steps: int, restart: int) -> float:
        """Seconds for `steps` RK4 steps (one thread), restarting from (q0, q̇0) every `restart`."""
        p, tau = _vector(p, len(PARAMS), "p"), _vector(tau, 3, "tau")
        q0, qd0 = _vector(q0, 4, "q0"), _vector(qd0, 4, "qd0")
        if restart < 1 or steps < 0:
            raise ValueError(f"restart must be >= 1 and steps >= 0, got restart = {restart}, steps = {steps}")
        q, qd = np.empty(4), np.empty(4)
        # In calls of whole restarts of about 10,000 steps (tens of ms), so that Ctrl-C stops it.
        chunk, failed, done = restart * max(1, 10_000 // restart), 0, 0
        t0 = time.perf_counter()
        while done < steps:
            n = min(chunk, steps - done)
            failed += self._lib.unirider_bench(
                _ptr(p), _ptr(q0), _ptr(qd0), _ptr(tau), float(dt), n, int(restart), _ptr(q), _ptr(qd)
            )
            done += n
        seconds = time.perf_counter() - t0
        if failed:
            raise ValueError(
                f"{failed} of {steps} RK4 steps of the C reference failed: choose a start that stays in reach"
            )
        return seconds
