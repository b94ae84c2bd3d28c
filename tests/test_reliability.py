"""The defects a hostile probe found in the native layer, each pinned by a test that failed
before its fix: unbounded sub-steps and threads, wrapped rider indices and clocks, truncated
seeds, panics and NaN crossing into Python, trajectories thrown away."""

import pickle

import gymnasium as gym
import numpy as np
import pytest
import unirider
from unirider import ENV_ID, control
from unirider._core import Batch, Model


class _Crafted:
    """Pickles as an arbitrary reconstructor call: what a hostile or corrupted pickle holds."""

    def __init__(self, reduce_value):
        self.reduce_value = reduce_value

    def __reduce__(self):
        return self.reduce_value


def test_sub_steps_per_control_step_are_bounded():
    # physics_dt = 1e-300 used to mean 2**64 - 1 sub-steps: a step that never returned.
    with pytest.raises(ValueError, match=r"sub-steps per control step: at most 10000"):
        gym.make(ENV_ID, physics_dt=1e-300)
    with pytest.raises(ValueError, match="raise physics_dt"):
        Batch(1, config={"control_period": 1.0, "physics_dt": 1e-6})
    assert Batch(1, config={"control_period": 0.1, "physics_dt": 1e-5}).substeps == 10_000


def test_an_unpickled_batch_is_validated_like_a_new_one():
    cls, args, state = Batch(1, seed=0).__reduce__()
    args = list(args)
    args[7] = {**args[7], "physics_dt": 1e-300}
    payload = pickle.dumps(_Crafted((cls, tuple(args), state)))
    with pytest.raises(ValueError, match="sub-steps"):
        pickle.loads(payload)


def test_thread_counts_are_bounded():
    with pytest.raises(ValueError, match=r"num_threads = 3000 must be at most 256"):
        Batch(4, num_threads=3000)
    assert Batch(2, num_threads=8).num_threads == 2


def test_rider_indices_do_not_wrap():
    with pytest.raises(ValueError, match="wrap"):
        Batch(2, seed=1, first_rider=2**64 - 1)
    Batch(1, seed=1, first_rider=2**64 - 1)


def test_a_snapshot_cannot_wrap_the_clock():
    import json

    b = Batch(1, seed=3)
    b.reset()
    b.step(np.zeros((1, 3)))
    snap = json.loads(b.snapshot())
    snap[0]["steps"] = 2**64 - 1
    before = b.states().copy()
    with pytest.raises(ValueError, match="past the episode's end"):
        b.restore(json.dumps(snap))
    np.testing.assert_array_equal(b.states(), before)


@pytest.mark.parametrize("seed", [[1.5, 2, 3], 1.5, np.float64(2.0), True])
def test_seeds_must_be_integers(seed):
    b = Batch(3, seed=0)
    with pytest.raises(ValueError, match="int"):
        b.reset(seed=seed)
    with pytest.raises(ValueError, match="int"):
        Batch(3, seed=seed if not isinstance(seed, list) else seed[0])


def test_numpy_integer_seeds_still_work():
    b = Batch(2, seed=np.int64(4))
    b.reset(seed=np.uint32(7))
    b.reset(seed=[np.int64(1), 2])


@pytest.mark.parametrize("solver", [control.dare, control.care])
def test_riccati_with_empty_matrices_is_an_error_not_a_panic(solver):
    empty = np.zeros((0, 0))
    # This used to raise pyo3's PanicException, which is not an Exception.
    with pytest.raises(ValueError, match="states and inputs"):
        solver(empty, empty, empty, empty)


def test_simulate_returns_the_samples_before_the_model_leaves_its_reach():
    # 10 ms of fast random motion from valid starts: some runs leave the legs' reach at the
    # last RK4 step, which used to raise and lose the trajectory.
    model = Model()
    rng = np.random.default_rng(0)
    stopped = 0
    for _ in range(400):
        q0 = rng.uniform([-3.2, -0.6, -0.6, -0.9], [3.2, 0.6, 0.6, 0.9])
        qd0 = rng.uniform(-60, 60, 4)
        tau = rng.uniform(-150, 150, 3)
        try:
            model.pedal_forces(q0, qd0, tau)
        except ValueError:
            continue
        run = model.simulate(q0, qd0, tau=tau, t_end=0.01, dt=0.001)
        assert len(run["t"]) == len(run["q"]) >= 1
        if run["stopped"] is not None:
            stopped += 1
            assert len(run["t"]) < 11
            assert np.all(np.isfinite(run["q"]))
    assert stopped > 0, "no run left the model's reach: the test proves nothing"


def test_huge_values_are_errors_not_inf_or_nan():
    with pytest.raises(ValueError, match="J_w"):
        Model({"J_w": 1e308})
    with pytest.raises(ValueError, match="precision"):
        Model().pedal_affine([1e17, 0, 0, 0], [0, 0, 0, 0])
    with pytest.raises(ValueError, match="w_upright"):
        Batch(1, config={"w_upright": 1e308})
    with pytest.raises(ValueError, match="time_limit"):
        Batch(1, config={"time_limit": 1e300})


def test_parameter_files(tmp_path):
    array = tmp_path / "p.json"
    array.write_text("[1.0]")
    # A JSON array used to set parameters by position ([1.0] set g = 1).
    with pytest.raises(ValueError, match="must hold an object"):
        Model.from_file(array)
    with pytest.raises(ValueError, match="not a regular file"):
        Model.from_file("/dev/zero")
    ok = tmp_path / "p.toml"
    ok.write_text("m_b = 30.0\n")
    assert Model.from_file(ok).params["m_b"] == 30.0


def test_an_interrupted_step_asks_for_a_reset():
    """A KeyboardInterrupt part-way through a batch step leaves riders at different times."""
    import signal

    b = Batch(40, seed=0, num_threads=1, config={"control_period": 0.1, "physics_dt": 1e-5})
    b.reset()
    # SIGALRM's handler raises from inside the native step (the binding polls signal handlers).
    signal.signal(signal.SIGALRM, lambda *_: (_ for _ in ()).throw(TimeoutError("alarm")))
    try:
        signal.setitimer(signal.ITIMER_REAL, 0.2)
        with pytest.raises(TimeoutError):
            b.step(np.zeros((40, 3)))
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, signal.SIG_DFL)
    with pytest.raises(ValueError, match="call reset"):
        b.step(np.zeros((40, 3)))
    b.reset()
    assert unirider  # the package front imports the same module
