"""Reset seeds are integers (issue 18, item 7): the VectorEnv and the SB3 VecEnv refuse float
and bool seeds instead of truncating them (``int(1.7) == 1``, ``int(True) == 1``), as the core
does, and a batch refuses an empty list of seeds instead of reading it as no seed."""

import gymnasium as gym
import numpy as np
import pytest
import unirider
from unirider._core import Batch


def vector_env(n: int = 2):
    return gym.make_vec(unirider.ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", num_threads=1)


@pytest.mark.parametrize(
    "seed, named",
    [
        ([1.7, 2.9], "seed[0] must be an int in [0, 2**64), got float 1.7"),
        ([True, False], "seed[0] must be an int in [0, 2**64), got bool True"),
        ([3, np.float64(2.0)], "seed[1] must be an int in [0, 2**64), got float64"),
        (np.array([1.0, 2.0]), "seed[0] must be an int in [0, 2**64), got float64"),
        (np.array([True, False]), "seed[0] must be an int in [0, 2**64), got bool"),
        ([4, 2**64], "seed[1] = 18446744073709551616 must be in [0, 2**64)"),
        ([-1, 0], "seed[0] = -1 must be in [0, 2**64)"),
        ([1], "a list of 2 ints, got 1 seeds"),
        ([], "a list of 2 ints, got 0 seeds"),
        (np.zeros((2, 1), np.int64), "got an array of shape (2, 1)"),
        (1.5, "seed must be an int in [0, 2**64), got float 1.5"),
        (True, "seed must be an int in [0, 2**64), got bool True"),
        (np.bool_(False), "seed must be an int in [0, 2**64), got bool"),
        (-3, "seed = -3 must be in [0, 2**64)"),
    ],
)
def test_the_vector_env_refuses_seeds_that_are_not_integers(seed, named):
    env = vector_env()
    try:
        env.reset(seed=0)
        before = env.unwrapped.batch.states().copy()
        with pytest.raises(ValueError) as e:
            env.reset(seed=seed)
        assert named in str(e.value)
        np.testing.assert_array_equal(env.unwrapped.batch.states(), before)
    finally:
        env.close()


@pytest.mark.parametrize("seeds", [[5, 9], [np.int64(5), np.uint64(9)], np.array([5, 9], np.uint64), (5, 9)])
def test_the_vector_env_takes_integer_seeds_as_the_core_does(seeds):
    env, plain = vector_env(), vector_env()
    try:
        obs, _ = env.reset(seed=seeds)
        np.testing.assert_array_equal(obs, plain.reset(seed=[5, 9])[0])
        one, _ = env.reset(seed=np.uint64(2**64 - 1))
        np.testing.assert_array_equal(one, plain.reset(seed=2**64 - 1)[0])
    finally:
        env.close()
        plain.close()


@pytest.mark.parametrize("mask", [None, np.zeros(4, bool), np.ones(4, bool)])
def test_a_batch_refuses_an_empty_list_of_seeds(mask):
    b = Batch(4, seed=0, num_threads=1)
    before = b.states().copy()
    with pytest.raises(ValueError, match=r"got 0 seeds, expected one per rider \(num_envs = 4\)"):
        b.reset(seed=[], mask=mask)
    np.testing.assert_array_equal(b.states(), before)
    with pytest.raises(ValueError, match=r"got 0 seeds"):
        b.reset(seed=np.array([], np.int64))


def test_a_batch_names_a_seed_that_is_neither_int_nor_list():
    with pytest.raises(ValueError, match=r"seed must be an int or a list of 2 ints, got float 1.7"):
        Batch(2, seed=0).reset(seed=1.7)


def test_the_sb3_vec_env_refuses_seeds_that_are_not_integers():
    sb3 = pytest.importorskip("unirider.sb3")
    venv, plain = sb3.make_vec_env(4, num_threads=1), sb3.make_vec_env(4, num_threads=1)
    try:
        for seed, named in [
            (1.7, "got float 1.7"),
            (True, "got bool True"),
            (np.float32(3.0), "got float32"),
            (-1, "seed = -1 must be in"),
            (2**64 - 2, "seed + 3 (the last rider's) = 18446744073709551617 must be in [0, 2**64)"),
        ]:
            with pytest.raises(ValueError) as e:
                venv.seed(seed)
            assert named in str(e.value), seed
        assert venv.seed(np.int64(7)) == [7, 8, 9, 10] and all(type(s) is int for s in venv.seed(np.int64(7)))
        obs = venv.reset()
        plain.seed(7)
        np.testing.assert_array_equal(obs, plain.reset())
        assert venv.seed(2**64 - 4) == [2**64 - 4, 2**64 - 3, 2**64 - 2, 2**64 - 1]
        venv.reset()
    finally:
        venv.close()
        plain.close()
