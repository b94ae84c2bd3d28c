"""A short smoke test of an installed unirider wheel, run by tests/test_wheel.py in a fresh
virtual environment of each tested Python: the native module loads, steps and answers in every
form (no checkout on the path). Prints one JSON line of what it saw."""

import json
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import unirider
from unirider._core import Batch

checkout = Path(sys.argv[1]).resolve() if len(sys.argv) > 1 else None
native = Path(unirider._core.__file__).resolve()
assert checkout is None or checkout not in native.parents, f"unirider came from the checkout: {native}"

model = unirider.Model()
qdd = np.asarray(model.accelerations([1.57, -0.05, -0.05, 0.0], [0.0] * 4, [0.0] * 3))
assert qdd.shape == (4,) and np.all(np.isfinite(qdd))

batch = Batch(4, "ride", seed=0, num_threads=2)
batch.reset()
for _ in range(20):
    batch.step(np.zeros((4, 3)))
assert np.all(np.isfinite(batch.obs))

env = gym.make(unirider.ENV_ID, task="balance")
obs, _ = env.reset(seed=1)
obs, reward, *_ = env.step(env.action_space.sample())
assert env.observation_space.contains(obs) and np.isfinite(reward)

venv = gym.make_vec(unirider.ENV_ID, num_envs=3, vectorization_mode="vector_entry_point", num_threads=1)
obs, info = venv.reset(seed=2)
obs, *_ = venv.step(np.zeros((3, 3), np.float32))
assert obs.shape[0] == 3 and "cp" in info

print(
    json.dumps(
        {"python": sys.version.split()[0], "unirider": unirider.__version__, "native": native.name, "path": str(native)}
    )
)
