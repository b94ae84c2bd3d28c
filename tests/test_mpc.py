"""The planner (``controller="mpc"``, ``unirider.control.MPC``): it rescues starts the trim LQR
loses, keeps the riders the LQR keeps, and its plans depend on the seed alone."""

import numpy as np
import pytest
from unirider import control
from unirider._core import Batch
from unirider.evaluation.policies import baseline
from unirider.evaluation.rollouts import run_episodes

#: Episodes of the test stream whose start the trim LQR loses within half a second.
LQR_LOSES = (37, 59)


@pytest.mark.parametrize("episode", LQR_LOSES)
def test_the_planner_rides_a_start_the_lqr_loses(episode):
    config = {"time_limit": 1.5}
    lqr = run_episodes(baseline("lqr"), episodes=1, first=episode, config=config)[0]
    assert lqr.terminated and lqr.length_s < 1.0
    mpc = run_episodes(baseline("mpc"), episodes=1, first=episode, config=config)[0]
    assert mpc.truncated and not mpc.terminated, (mpc.termination, mpc.length_s)


def test_plans_do_not_depend_on_the_thread_count():
    def run(threads):
        b = Batch(
            4,
            "ride",
            seed=11,
            num_threads=threads,
            autoreset="disabled",
            config={"controller": "mpc", "mpc_screen": False, "mpc_samples": 8},
        )
        b.reset()
        for _ in range(20):
            b.step(np.zeros((4, 3)))
        return b.states()

    np.testing.assert_array_equal(run(1), run(2))


def test_mpc_from_python():
    trim = control.trim(4.0, 0.4)
    mpc = control.MPC(4.0, samples=8, horizon=10)
    mpc.reset(trim["q"])
    tau = mpc.act(trim["q"], trim["qd"], 0.0)
    assert tau.shape == (3,) and np.all(np.isfinite(tau))
    with pytest.raises(ValueError, match="samples"):
        control.MPC(4.0, samples=1)
    with pytest.raises(ValueError, match="pedal_mode"):
        control.MPC(4.0, pedal_mode="glue")


def test_the_paper_sweep_reports_the_highest_speed_held(tmp_path):
    from training import paper

    speeds = paper.sweep(time_limit=0.05, pedal_modes=("project",))["project"]
    held = [t["omega"] for t in speeds["tried"] if t["held"]]
    assert speeds["highest_held_omega"] == (max(held) if held else None)
    assert speeds["tried"][0]["omega"] == paper.SWEEP_SPEEDS[0]


def test_the_settings_grid_runs_each_setting_on_the_hard_episodes():
    from tools import mpc_grid

    (row,) = mpc_grid.grid([LQR_LOSES[0]], 1, settings=((8, 30),))
    assert row["episodes"] == 1 and row["rides"] in (0, 1) and row["wall_s"] > 0
