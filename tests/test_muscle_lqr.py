"""The muscle LQR, named end to end: the environment's controller, the evaluation's baseline,
the class on observations. With muscles (``actuator="muscle"``) it rides ``ride`` where the
trim LQR falls; without muscles it is refused (rust/unirider/tests/muscles.rs rides it in Rust)."""

from __future__ import annotations

import numpy as np
import pytest
from unirider import IwaseAstromVectorEnv, control
from unirider._core import CONTROLLER_ALIASES, CONTROLLERS
from unirider.evaluation.policies import baseline, canonical

MUSCLES = {"config": {"actuator": "muscle"}}


def fallen(controller: str, riders: int = 8, steps: int = 1000) -> int:
    """Riders of ``ride`` with muscles that fell within ``steps`` control steps (10 s) under
    ``controller``, each from its own start draw."""
    env = IwaseAstromVectorEnv(riders, task="ride", controller=controller, **MUSCLES)
    env.reset(seed=5)
    ended = np.zeros(riders, bool)
    for _ in range(steps):
        _, _, terminated, _, _ = env.step(np.zeros((riders, 3), np.float32))
        ended |= terminated
    env.close()
    return int(ended.sum())


def test_with_muscles_the_muscle_lqr_rides_where_the_trim_lqr_falls() -> None:
    # It rides 96 % [92, 98] of the test episodes (docs/controllers.md), the trim LQR none.
    assert fallen("muscle_lqr") <= 1
    assert fallen("trim_lqr") == 8


def test_it_is_named_as_every_controller_is() -> None:
    assert "muscle_lqr" in CONTROLLERS and CONTROLLER_ALIASES["muscle-lqr"] == "muscle_lqr"
    assert canonical("muscle-lqr") == "muscle_lqr"
    assert baseline("muscle-lqr").controller == "muscle_lqr"
    assert control.MuscleLQR(0.0).gains().shape == (72, 3, 11)


def test_without_muscles_it_is_refused_with_the_reason() -> None:
    with pytest.raises(ValueError, match='actuator = "muscle"'):
        IwaseAstromVectorEnv(1, task="ride", controller="muscle_lqr")
    c = control.MuscleLQR(0.0)
    with pytest.raises(ValueError, match='actuator = "muscle"'):
        c.act(np.zeros(4), np.zeros(4), 0.0)
    with pytest.raises(ValueError, match=r"in \[0, 1\]"):
        c.act_with_muscles(np.zeros(4), np.zeros(4), 0.0, [1.5, 0, 0, 0, 0, 0])


def test_predict_reads_the_activations_of_the_observation_as_the_environment_does() -> None:
    env = IwaseAstromVectorEnv(2, task="balance", controller="muscle_lqr", **MUSCLES)
    obs, _ = env.reset(seed=1)
    assert obs.shape == (2, 26)
    c = control.MuscleLQR(0.0)
    actions, _ = c.predict(obs)
    # The in-batch controller's command for the same state and activations (t = 0: the
    # wheel-angle error is 0 in both), as an action.
    tau_max = np.array([150.0, 150.0, 150.0])
    for k in range(2):
        q = [np.arctan2(obs[k, 0], obs[k, 1]) % (2 * np.pi), obs[k, 2], obs[k, 2] + obs[k, 3], obs[k, 4]]
        qd = [obs[k, 5], obs[k, 6], obs[k, 6] + obs[k, 7], obs[k, 8]]
        c.reset(q)
        tau = c.act_with_muscles(q, qd, 0.0, obs[k, 20:26])
        np.testing.assert_allclose(actions[k], np.clip(tau / tau_max, -1, 1), atol=1e-5)
    with pytest.raises(ValueError, match='actuator = "muscle"'):
        c.predict(obs[:, :20])
    env.close()


def test_the_evaluation_rides_it_on_muscles_unasked_and_refuses_direct_torques() -> None:
    from unirider.evaluation.metrics import evaluate_policy

    policy = baseline("muscle-lqr")
    summary, _ = evaluate_policy(policy, "ride", 2, progress=False, num_threads=1)
    assert summary["survival_rate"] == 1.0  # test episodes 0 and 1, as the suite of 200 has them
    same, _ = evaluate_policy(policy, "ride", 2, progress=False, num_threads=1, config={"actuator": "muscle"})
    assert same["mean_return"] == summary["mean_return"]
    with pytest.raises(ValueError, match='muscle-lqr rides with actuator = "muscle" .* sets actuator = "direct"'):
        evaluate_policy(policy, "ride", 1, progress=False, num_threads=1, config={"actuator": "direct"})
