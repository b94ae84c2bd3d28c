"""The sympy-generated C reference (tools/c_reference) against the core: q̈ on random states and
torques, one RK4 step, and the out-of-reach case. The C is derived from the spec independently
of the Rust code (its own leg closure, D by symbolic differentiation), so agreement checks both.

Tolerance: ‖q̈_C − q̈_core‖∞ ≤ 1e-9 ‖q̈_core‖∞ (measured: about 1e-14), and the RK4 step's new
state within 1e-12 of the core's (relative to ‖(q, q̇)‖∞)."""

from __future__ import annotations

import numpy as np
import pytest
import unirider

from tools.c_reference import PARAMS
from tools.c_reference.build import CReference, body_parameters, compiler

TOLERANCE = 1e-9
TERMS = ["model_terms.c", "model_terms_acos.c"]

pytestmark = pytest.mark.skipif(
    compiler() is None, reason="no C compiler (cc, gcc or clang, or $CC) found: the C reference cannot be built"
)


@pytest.fixture(scope="module", params=TERMS)
def reference(request: pytest.FixtureRequest) -> CReference:
    return CReference(request.param)


def random_cases(rng: np.random.Generator, count: int) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """States over the whole crank circle, postures and rates wider than a rider's, torques to ±150 N·m."""
    cases = []
    for _ in range(count):
        th_s = rng.uniform(-0.2, 0.2)
        q = np.array([rng.uniform(-4 * np.pi, 4 * np.pi), th_s, th_s + rng.uniform(-0.3, 0.3), rng.uniform(-0.4, 0.4)])
        qd = rng.uniform(-1, 1, 4) * [30.0, 3.0, 3.0, 3.0]
        cases.append((q, qd, rng.uniform(-150, 150, 3)))
    return cases


def worst_relative_error(ref: CReference, model: unirider.Model, cases: list) -> tuple[float, int]:
    p, worst, compared = body_parameters(model.params), 0.0, 0
    for q, qd, tau in cases:
        try:
            core = model.accelerations(q, qd, tau)
        except ValueError:  # a leg out of reach: the C must refuse it too
            with pytest.raises(ValueError, match="out of reach"):
                ref.accelerations(p, q, qd, tau)
            continue
        c = ref.accelerations(p, q, qd, tau)
        worst = max(worst, float(np.max(np.abs(c - core)) / np.max(np.abs(core))))
        compared += 1
    return worst, compared


def test_accelerations_match_the_core(reference: CReference) -> None:
    worst, compared = worst_relative_error(reference, unirider.Model(), random_cases(np.random.default_rng(21), 400))
    assert compared >= 350, f"only {compared} of 400 random states in reach"
    assert worst <= TOLERANCE, f"{reference.terms}: relative error {worst:.3g} > {TOLERANCE}"


@pytest.mark.parametrize("body", [{"height": 1.5, "mass": 45.0}, {"height": 1.95, "mass": 100.0}])
def test_accelerations_match_the_core_for_other_bodies(reference: CReference, body: dict[str, float]) -> None:
    model = unirider.Model.from_body(**body)
    assert body_parameters(model.params).shape == (len(PARAMS),)
    worst, compared = worst_relative_error(reference, model, random_cases(np.random.default_rng(7), 100))
    assert compared >= 80
    assert worst <= TOLERANCE, f"{reference.terms}, {body}: relative error {worst:.3g} > {TOLERANCE}"


def test_one_rk4_step_matches_the_core(reference: CReference) -> None:
    model = unirider.Model()
    p, dt = body_parameters(model.params), 0.002
    for q0, qd0, tau in random_cases(np.random.default_rng(3), 20):
        run = model.simulate(q0, qd0, tau, t_end=dt, dt=dt)
        if run["stopped"] is not None or len(run["t"]) != 2:
            continue
        q, qd = reference.rk4(p, q0, qd0, tau, dt)
        scale = max(np.max(np.abs(run["q"][1])), np.max(np.abs(run["qd"][1])))
        assert np.max(np.abs(q - run["q"][1])) <= 1e-12 * scale
        assert np.max(np.abs(qd - run["qd"][1])) <= 1e-12 * scale


def test_a_leg_out_of_reach_is_refused(reference: CReference) -> None:
    # The hip rolled 0.375 m forward on the saddle with the left crank pointing away from it.
    q, qd, tau = np.array([0.45 + np.pi, 0.0, 2.5, 0.0]), np.zeros(4), np.zeros(3)
    with pytest.raises(ValueError, match="cannot reach"):
        unirider.Model().accelerations(q, qd, tau)
    with pytest.raises(ValueError, match="out of reach"):
        reference.accelerations(body_parameters(unirider.Model().params), q, qd, tau)


def test_the_timing_loop_runs_from_the_trim(reference: CReference) -> None:
    trim = unirider.control.trim(4.0, 0.0)
    p = body_parameters(unirider.Model().params)
    assert reference.bench(p, trim["q"], trim["qd"], trim["tau"], 0.002, 1000, 100) > 0.0


def test_the_generated_files_name_their_command() -> None:
    from tools.c_reference.build import HERE

    for terms, legs in zip(TERMS, ("algebraic", "acos"), strict=True):
        head = (HERE / terms).read_text().splitlines()[0]
        assert f"python -m tools.c_reference.generate --legs {legs}" in head, head


def test_the_timing_loop_refuses_a_restart_below_one(reference: CReference) -> None:
    trim = unirider.control.trim(4.0, 0.0)
    with pytest.raises(ValueError, match="restart must be >= 1"):
        reference.bench(body_parameters(unirider.Model().params), trim["q"], trim["qd"], trim["tau"], 0.002, 10, 0)
