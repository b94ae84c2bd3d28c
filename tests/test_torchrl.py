"""TorchRL's GymEnv over the registered environment passes TorchRL's own spec check (the
``torchrl`` extra; skipped, saying so, where torchrl is absent)."""

import gymnasium as gym
import pytest
import unirider  # noqa: F401 (registers unirider/IwaseAstrom-v1)


def test_an_unknown_keyword_is_refused_in_pythons_own_words():
    # TorchRL's GymEnv passes frameskip=1 and drops it when refused with Python's wording.
    with pytest.raises(TypeError, match=r"got an unexpected keyword argument 'frameskip': unknown environment option"):
        gym.make("unirider/IwaseAstrom-v1", frameskip=1)


def test_torchrl_gym_env_passes_check_env_specs():
    pytest.importorskip("torchrl", reason="torchrl is not installed (pip install 'unirider[torchrl]')")
    from torchrl.envs import GymEnv
    from torchrl.envs.utils import check_env_specs

    env = GymEnv("unirider/IwaseAstrom-v1", task="ride")
    try:
        check_env_specs(env, seed=0)
        rollout = env.rollout(20)  # random actions: it stops at the first fall
        steps = rollout.batch_size[0]
        assert 1 <= steps <= 20 and rollout["next", "observation"].shape == (steps, 20)
        assert rollout["action"].shape == (steps, 3)
        assert bool(rollout["next", "done"][-1]) or steps == 20
        assert env.action_spec.shape == (3,)
    finally:
        env.close()
