"""The batch through SIMD lanes (``Batch.lanes``, the default where the CPU has AVX2) and one
rider at a time give the same steps bit for bit."""

from __future__ import annotations

import numpy as np
from unirider._core import Batch


def run(lanes: bool, n: int = 9, steps: int = 60) -> list[np.ndarray]:
    b = Batch(n, "ride", seed=3, num_threads=2)
    b.lanes = lanes
    assert b.lanes == (lanes and Batch(1, "ride", seed=0).lanes)
    b.reset()
    rng = np.random.default_rng(1)
    out = []
    for _ in range(steps):
        b.step(rng.uniform(-0.6, 0.6, (n, 3)))
        out += [b.obs.copy(), b.rewards.copy(), b.info.copy(), b.terminated.copy(), b.truncated.copy()]
    return out


def test_lanes_and_one_rider_at_a_time_step_alike() -> None:
    for a, b in zip(run(True), run(False), strict=True):
        assert a.tobytes() == b.tobytes()
