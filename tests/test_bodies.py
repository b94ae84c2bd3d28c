"""Riders as data: bodies from height and mass (``Model.from_body``), and batches whose riders
draw their bodies (``config={"bodies": ...}``)."""

import math
import re
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import unirider
from unirider._core import Batch

DOCS = Path(__file__).resolve().parents[1] / "docs"
HEIGHT = Batch.info_names.index("height")
MASS = Batch.info_names.index("mass")
OMEGA_REF = Batch.info_names.index("omega_ref")
F_SADDLE_INFO = Batch.info_names.index("f_saddle")
F_SADDLE_OBS = list(Batch(1, "balance", seed=0).observation_names).index("f_saddle")
#: A small grid at one speed: 9 bodies, one trim table each (fast to build).
BODIES = {"height": [1.3, 1.9], "mass": [30, 100], "height_step": 0.3, "mass_step": 35}
ONE_SPEED = {"speed_min": 1.0, "speed_max": 1.0}


def documented_differences() -> dict[str, float]:
    """The relative differences of from_body(1.70, 60) from the defaults, as docs/model.md states them."""
    text = (DOCS / "model.md").read_text(encoding="utf-8")
    block = text.split("<!-- from-body:begin -->")[1].split("<!-- from-body:end -->")[0]
    rows = {}
    for line in block.splitlines():
        m = re.match(r"\| `(\w+)` \| [^|]+ \| [^|]+ \| ([\d.]+) % \|", line)
        if m:
            rows[m.group(1)] = float(m.group(2)) / 100
    return rows


def test_the_spec_adult_gives_the_defaults_as_documented():
    derived, default = unirider.Model.from_body(1.70, 60.0).params, unirider.Model().params
    documented = documented_differences()
    assert set(documented) >= {"l_t", "l_c", "l_s", "J_t"}, documented
    for name, value in default.items():
        if isinstance(value, str):
            assert derived[name] == value
            continue
        rel = abs(derived[name] - value) / abs(value)
        if name in documented:
            # Documented to two decimals of a percent; every one is the rounding of spec §7.
            assert abs(100 * rel - 100 * documented[name]) < 0.006, (name, rel, documented[name])
            assert rel < 0.015, name
        else:
            assert rel < 1e-12, f"{name}: {rel:.2e} differs but is not in docs/model.md's table"


def test_bodies_from_children_to_heavy_adults_are_built_and_given_values_kept():
    for h, m in [(1.20, 25.0), (1.95, 110.0)]:
        p = unirider.Model.from_body(height=h, mass=m).params
        rider = p["m_h"] + p["m_b"] + 2 * (p["m_t"] + p["m_c"] + p["m_p"] - 0.15)
        assert rider == pytest.approx(m)
        assert (p["l_s"] + p["l_h"] + p["r_p"]) / (p["l_t"] + p["l_c"]) == pytest.approx(0.95)
        assert p["m_s"] == 1.643 and p["C_ws"] == 0.0677  # the paper's Table I
    given = unirider.Model.from_body(1.5, 45.0, r_w=0.2, r_p=0.09, mbp_force="paper").params
    assert (given["r_w"], given["r_p"], given["mbp_force"]) == (0.2, 0.09, "paper")


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"height": math.nan}, "height = NaN m is not finite"),
        ({"mass": math.inf}, "mass = inf kg is not finite"),
        ({"height": -1.7}, "height = -1.7 m must be positive"),
        ({"mass": -60.0}, "mass = -60 kg must be positive"),
        ({"height": 1.0}, "height = 1 m is below the smallest supported, 1.15 m"),
        ({"height": 2.3}, "height = 2.3 m is above the largest supported, 2.1 m"),
        ({"mass": 10.0}, "mass = 10 kg is below the smallest supported, 20 kg"),
        ({"mass": 200.0}, "mass = 200 kg is above the largest supported, 150 kg"),
        ({"r_p": math.nan}, "r_p = NaN is not finite"),
        ({"wheel": 0.2}, 'unknown parameter "wheel"'),
    ],
)
def test_bad_bodies_are_a_value_error_naming_the_field(kwargs, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        unirider.Model.from_body(**kwargs)


@pytest.mark.parametrize(
    "bodies, message",
    [
        ({"height": [math.nan, 1.7], "mass": 60}, 'config["bodies"]["height"] = NaN is not finite'),
        ({"height": [], "mass": 60}, "bodies.height must be [lo, hi] (two numbers) or one number, got []"),
        ({"height": [1.9, 1.5], "mass": 60}, "bodies.height = [1.9, 1.5] is empty: lo > hi"),
        ({"height": 1.7, "mass": [-10, 60]}, "bodies.mass = [-10, 60] must be positive"),
        ({"height": 1.7, "mass": [40, 400]}, "bodies.mass = [40, 400] kg leaves the supported [20, 150] kg"),
        ({"height": [0.5, 1.7], "mass": 60}, "bodies.height = [0.5, 1.7] m leaves the supported [1.15, 2.1] m"),
        ({"height": 1.7}, "bodies needs mass"),
        ({"height": 1.7, "mass": 60, "bmi": 20}, 'unknown bodies option "bmi"'),
        (
            {"height": [1.5, 1.9], "mass": 60, "height_step": -0.1},
            "bodies.height_step = -0.1 must be a positive number",
        ),
    ],
)
def test_bad_body_ranges_are_a_value_error_naming_the_field(bodies, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        Batch(2, "ride", seed=0, config={"bodies": bodies})


def bodies_batch(n, threads, first=0, bodies=BODIES):
    return Batch(n, "ride", seed=5, first_rider=first, num_threads=threads, config={**ONE_SPEED, "bodies": bodies})


def trace(batch, steps=120):
    batch.reset(seed=3)
    rng = np.random.default_rng(1)
    rows = []
    for _ in range(steps):
        batch.step(rng.uniform(-0.1, 0.1, (batch.num_envs, 3)))
        rows.append((batch.obs.copy(), batch.info.copy(), batch.rewards.copy()))
    return rows


def test_randomized_bodies_are_bit_identical_across_thread_counts():
    one, two = trace(bodies_batch(8, 1)), trace(bodies_batch(8, 2))
    for (o1, i1, r1), (o2, i2, r2) in zip(one, two, strict=True):
        assert np.array_equal(o1, o2) and np.array_equal(i1, i2, equal_nan=True) and np.array_equal(r1, r2)
    heights = {float(h) for _, info, _ in one for h in info[:, HEIGHT]}
    masses = {float(m) for _, info, _ in one for m in info[:, MASS]}
    assert len(heights) >= 2 and len(masses) >= 2, (heights, masses)


def test_a_bodys_controller_is_built_when_first_ridden_and_rides_as_it_would_among_others():
    # Riders 4-7 alone build their (body, speed) pairs' orbit LQRs in another order, on another
    # thread count, than among riders 0-7: their episodes are the same bit for bit.
    config = {"bodies": BODIES, "speed_min": 1.0, "speed_max": 1.5, "speed_step": 0.25, "controller": "orbit_lqr"}

    def ride(first: int, n: int, threads: int) -> list[np.ndarray]:
        batch = Batch(n, "ride", seed=5, first_rider=first, num_threads=threads, config=config)
        batch.reset(seed=3)
        rows = [batch.obs.copy()]
        for _ in range(60):
            batch.step(np.zeros((n, 3)))
            rows.append(batch.obs.copy())
        return rows

    among, alone = ride(0, 8, 2), ride(4, 4, 1)
    for a, b in zip(among, alone, strict=True):
        assert np.array_equal(a[4:], b)


def test_a_controller_that_cannot_be_built_fails_the_reset_that_needs_it_naming_it():
    # Thighs of 60 N·m have no orbit at 5 m/s: the batch is made (only the speeds are checked
    # then), the reset that needs that orbit LQR is refused, and nothing steps until a reset works.
    weak = Batch(
        2,
        "ride",
        seed=0,
        params={"tau_t_max": 60.0},
        config={"speed_min": 5.0, "speed_max": 5.0, "controller": "orbit_lqr"},
    )
    with pytest.raises(ValueError, match=r'controller "orbit_lqr" at ω = 22.222 rad/s: .*no feasible orbit'):
        weak.reset(seed=0)
    with pytest.raises(ValueError, match="call reset"):
        weak.step(np.zeros((2, 3)))
    # A speed without orbits at all is refused when the batch is made, as before.
    with pytest.raises(ValueError, match="orbits are solved for wheel speeds 1 to 100"):
        Batch(1, "balance", seed=0, config={"controller": "orbit_lqr"})


def test_each_rider_is_observed_and_informed_by_its_own_body():
    b = bodies_batch(12, 1)
    b.reset(seed=0)
    weights = b.rider_weights()
    for i in range(12):
        h, m = b.info[i, HEIGHT], b.info[i, MASS]
        p = b.rider_params(i)
        assert p == unirider.Model.from_body(h, m).params
        # Forces per the rider's own weight; the reference wheel speed for its own wheel.
        assert b.obs[i, F_SADDLE_OBS] * weights[i] == pytest.approx(b.info[i, F_SADDLE_INFO], rel=1e-5)
        assert b.info[i, OMEGA_REF] * p["r_w"] == pytest.approx(1.0)
    low, high = b.observation_bounds()
    assert (b.obs >= low).all() and (b.obs <= high).all()
    # Without bodies: the default parameter set is the spec's adult; given parameters are no body.
    plain = Batch(1, "balance", seed=0)
    plain.reset()
    assert (plain.info[0, HEIGHT], plain.info[0, MASS]) == (1.70, 60.0)
    other = Batch(1, "balance", seed=0, params={"m_b": 30.0})
    other.reset()
    assert math.isnan(other.info[0, HEIGHT]) and math.isnan(other.info[0, MASS])


def test_given_parameters_hold_for_every_body():
    b = Batch(6, "ride", seed=0, params={"r_w": 0.2}, config={**ONE_SPEED, "bodies": BODIES})
    b.reset()
    assert all(b.rider_params(i)["r_w"] == 0.2 for i in range(6))
    assert len({b.rider_params(i)["m_b"] for i in range(6)}) >= 2


@pytest.mark.parametrize("height, mass", [(1.30, 30.0), (1.90, 100.0)])
def test_the_trim_lqr_rides_a_child_and_a_heavy_adult_10_s_from_their_trims_at_4_rad_s(height, mass):
    r_w = unirider.Model.from_body(height, mass).params["r_w"]
    noise = {
        f"noise_{k}": 0.0 for k in ("theta_s", "phi", "theta_b", "theta_w_dot", "theta_s_dot", "phi_dot", "theta_b_dot")
    }
    config = {"bodies": {"height": height, "mass": mass}, "speed_min": 4.0 * r_w, "speed_max": 4.0 * r_w, **noise}
    env = gym.make_vec(unirider.ENV_ID, num_envs=4, vectorization_mode="vector_entry_point",
                       num_threads=1, controller="trim_lqr", config=config)  # fmt: skip
    _, info = env.reset(seed=11)
    assert np.allclose(info["omega_ref"], 4.0) and np.all(info["height"] == height)
    for step in range(1000):
        _, _, terminated, truncated, info = env.step(np.zeros((4, 3)))
        assert not terminated.any(), f"fell at step {step}: {info['termination']}"
    assert truncated.all() and np.all(info["mass"] == mass)
    env.close()


def test_observe_body_appends_height_and_mass_as_an_observation_block():
    b = Batch(4, "ride", seed=0, config={**ONE_SPEED, "bodies": BODIES, "observe_body": True})
    plain = Batch(4, "ride", seed=0, config={**ONE_SPEED, "bodies": BODIES})
    assert list(b.observation_names) == [*plain.observation_names, "body_height", "body_mass"]
    blocks = {f["name"]: f["block"] for f in unirider._core.OBSERVATION_FIELDS}
    assert blocks["body_height"] == blocks["body_mass"] == "body"
    b.reset(seed=2)
    plain.reset(seed=2)
    assert np.array_equal(b.obs[:, :-2], plain.obs), "the block changes nothing else"
    assert np.array_equal(b.obs[:, -2:], b.info[:, [HEIGHT, MASS]].astype(np.float32))
    low, high = b.observation_bounds()
    assert (low[-2:] == np.float32([1.15, 20.0])).all() and (high[-2:] == np.float32([2.1, 150.0])).all()
    with pytest.raises(ValueError, match="observe_body needs bodies"):
        Batch(1, "ride", seed=0, config={"observe_body": True})


def test_evaluation_measures_each_episode_with_its_own_wheel():
    from unirider.evaluation.metrics import episode_metrics
    from unirider.evaluation.policies import baseline
    from unirider.evaluation.rollouts import run_episodes

    eps = run_episodes(baseline("lqr"), "ride", 4, 0, config={**ONE_SPEED, "bodies": BODIES, "time_limit": 0.2})
    for ep in eps:
        r_w = unirider.Model.from_body(ep.col("height")[0], ep.col("mass")[0]).params["r_w"]
        assert ep.r_w == r_w
        row = episode_metrics(unirider.Model(), ep)
        assert row["distance_m"] == pytest.approx(r_w * abs(ep.states[-1, 0] - ep.states[0, 0]))
    assert len({ep.r_w for ep in eps}) >= 2


def test_a_batch_of_bodies_pickles_with_each_riders_body():
    import pickle

    b = bodies_batch(6, 1)
    b.reset(seed=8)
    b.step(np.zeros((6, 3)))
    copy = pickle.loads(pickle.dumps(b))
    assert copy.config["bodies"] == b.config["bodies"]
    assert [copy.rider_params(i) for i in range(6)] == [b.rider_params(i) for i in range(6)]
    for batch in (b, copy):
        batch.step(np.full((6, 3), 0.05))
    assert np.array_equal(copy.obs, b.obs) and np.array_equal(copy.info, b.info, equal_nan=True)


def test_the_grid_evaluation_writes_survival_per_body_and_its_heat_map():
    from unirider.evaluation import bodies
    from unirider.evaluation.policies import baseline

    config = {**ONE_SPEED, "time_limit": 0.3}
    policies = [baseline("lqr"), baseline("zero")]
    result = bodies.evaluate_grid(policies, [1.3, 1.7], [30.0, 60.0], episodes=3, seed=0, num_threads=1,
                                  config=config, progress=False)  # fmt: skip
    lqr = bodies.survival_matrix(result, "lqr")
    assert lqr.shape == (2, 2) and np.isfinite(lqr).all()
    cell = result["policies"]["zero"]["cells"][0]
    assert (cell["height"], cell["mass"], cell["episodes"]) == (1.3, 30.0, 3)
    assert cell["survived"] == sum(cell["outcomes"]) and sum(cell["terminations"].values()) == 3 - cell["survived"]
    assert bodies.heat_map(result, "lqr", {"height": [1.3, 1.7], "mass": 60}).startswith(b"\x89PNG")
    text = bodies.summary_text(result)
    assert "| every body | 4 |" in text and "zero − lqr" in text
