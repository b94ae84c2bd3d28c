"""A comparison users can trust (issue 12): three disjoint episode streams (training,
validation, test), single episodes re-run alone, 95 % intervals on every reported rate and mean,
paired comparisons on the same episodes, and the aggregate over training seeds."""

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from unirider.evaluation import cli as evaluate
from unirider.evaluation import compare, stats
from unirider.evaluation.compare import Evaluated
from unirider.evaluation.metrics import MEANS, summarize
from unirider.evaluation.policies import baseline
from unirider.evaluation.rollouts import episode_batch, run_episodes
from unirider.evaluation.streams import (
    STREAM_EPISODES,
    STREAMS,
    TEST_SEED,
    TRAINING_SEED_LIMIT,
    VALIDATION_SEED,
    episode_seeds,
)

from training import train as train_module
from training.train import TrainConfig

SHORT = {"time_limit": 0.5}
U64 = np.uint64


@pytest.fixture(autouse=True)
def one_torch_thread():
    import torch

    torch.set_num_threads(1)


def cli(entry, argv, capsys) -> tuple[int, str, str]:
    """(exit code, stdout, stderr) of a CLI's ``main(argv)``, whether it returns or argparse exits."""
    try:
        code = entry(argv)
    except SystemExit as e:
        code = e.code
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def evaluate_into(out: Path, *policies: str, extra: tuple[str, ...] = (), episodes: int = 3) -> None:
    flags = [a for p in policies for a in ("--policy", p)]
    argv = [
        *flags,
        "--episodes",
        str(episodes),
        "--out",
        str(out),
        "--config",
        json.dumps(SHORT),
        "--no-progress",
        *extra,
    ]
    assert evaluate.main(argv) == 0


def csv_lines(path: Path) -> list[str]:
    return path.read_text().splitlines()


# --- 1. the three streams -----------------------------------------------------------------------


def splitmix64(x: np.ndarray) -> np.ndarray:
    """The core's SplitMix64 output function (rust/unirider/src/env/rider.rs), on uint64 arrays."""
    z = np.atleast_1d(np.asarray(x, U64)) + U64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> U64(30))) * U64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> U64(27))) * U64(0x94D049BB133111EB)
    return z ^ (z >> U64(31))


def rider_keys(seeds: np.ndarray, index: np.ndarray) -> np.ndarray:
    """What the core seeds rider ``index`` of ``seed`` from, up to a bijection: seed ^ splitmix64(index)."""
    return np.asarray(seeds, U64) ^ splitmix64(np.asarray(index, U64))


def stream_keys(base: int, n: int) -> np.ndarray:
    i = np.arange(n, dtype=U64)
    return rider_keys(U64(base) + i, i)


def start(seed: int, first: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(start states, reference speeds) of episodes first … first + n − 1 of ``seed``, as
    ``run_episodes`` resets them."""
    batch = episode_batch(n, "ride", None, seed, first, 1)
    batch.reset(seed=episode_seeds(seed, first, n))
    return np.array(batch.states()), np.array(batch.omega_refs())


def test_the_streams_are_disjoint_seed_ranges():
    assert STREAMS == {"test": TEST_SEED, "validation": VALIDATION_SEED}
    # Training (seed + i, i) pairs stay below 2**32 + num_envs; validation, then test, fill the
    # upper half of the 64-bit seeds, 2**62 episodes each.
    assert TRAINING_SEED_LIMIT == 2**32 < 2**63 == VALIDATION_SEED
    assert VALIDATION_SEED + STREAM_EPISODES == TEST_SEED
    assert TEST_SEED + STREAM_EPISODES == 2**64
    with pytest.raises(ValueError, match="the validation stream has"):
        run_episodes(None, episodes=2, seed=VALIDATION_SEED, first=STREAM_EPISODES - 1)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="not a 64-bit seed"):
        run_episodes(None, episodes=2, seed=2**64 - 1)  # type: ignore[arg-type]


def test_the_key_replica_is_the_cores():
    # Two (seed, index) pairs with the same key give the same rider: the Python replica of the
    # core's seeding is right, so the exhaustive key check below is about the real riders.
    s1, i1, i2 = TEST_SEED + 3, 3, 11
    s2 = int((rider_keys(U64(s1), U64(i1)) ^ splitmix64(U64(i2)))[0])
    a = episode_batch(1, "ride", None, s1, i1, 1)
    b = episode_batch(1, "ride", None, s2, i2, 1)
    a.reset(seed=[s1])
    b.reset(seed=[s2])
    np.testing.assert_array_equal(a.states(), b.states())
    np.testing.assert_array_equal(a.omega_refs(), b.omega_refs())
    b.reset(seed=[s2 + 1])
    assert not np.array_equal(a.states(), b.states())


def test_no_validation_or_test_key_is_a_training_or_other_stream_key():
    # Exhaustive for the first 10 000 episodes of each stream against every training rider:
    # any training seed t < 2**32, any VecEnv of up to 1024 riders, keyed (t + i) ^ h(i) after
    # SB3's seeding or t ^ h(i) at construction — both below 2**32 + 1024 once h(i) is undone.
    n, riders = 10_000, 1024
    h = splitmix64(np.arange(riders, dtype=U64))
    val, test = stream_keys(VALIDATION_SEED, n), stream_keys(TEST_SEED, n)
    for keys in (val, test):
        undone = keys[:, None] ^ h[None, :]
        assert not (undone < U64(TRAINING_SEED_LIMIT + riders)).any()
    assert not set(val.tolist()) & set(test.tolist())
    assert len(set(val.tolist())) == len(set(test.tolist())) == n


def test_the_streams_give_different_riders():
    n = 32
    val_states, val_refs = start(VALIDATION_SEED, 0, n)
    test_states, test_refs = start(TEST_SEED, 0, n)
    training = []
    for seed in (0, 1, 2):
        cfg = TrainConfig(seed=seed, num_envs=n, num_threads=1, residual="lqr", env_config=SHORT).resolved()
        raw = train_module.make_vec_env(cfg)
        # The model seeds its VecEnv (rider i: seed + i) and the first reset uses it.
        model = train_module.build_model(cfg, train_module.wrap(raw, cfg), None)
        model.env.reset()
        training.append((np.array(raw.batch.states()), np.array(raw.batch.omega_refs())))
        again = train_module.make_vec_env(cfg)
        again.seed(seed)
        again.reset()
        np.testing.assert_array_equal(training[-1][0], again.batch.states())
    streams = [(val_states, val_refs), (test_states, test_refs), *training]
    for a in range(len(streams)):
        for b in range(a + 1, len(streams)):
            (sa, ra), (sb, rb) = streams[a], streams[b]
            # No start state of one stream is any of the other's ...
            assert not (sa[:, None, :] == sb[None, :, :]).all(axis=2).any(), (a, b)
            # ... and the reference speeds (drawn from a grid of trims, so single values
            # repeat) agree no more often than chance would have them.
            assert (ra == rb).mean() < 0.4, (a, b)


def test_the_training_callback_evaluates_on_the_validation_stream(tmp_path, monkeypatch):
    seeds = []
    real = train_module.run_episodes

    def recording(policy, task, episodes, seed, *args, **kwargs):
        seeds.append(seed)
        return real(policy, task, episodes, seed, *args, **kwargs)

    monkeypatch.setattr(train_module, "run_episodes", recording)
    cfg = TrainConfig(timesteps=64, num_envs=2, num_threads=1, n_steps=32, batch_size=32, n_epochs=1, residual="lqr",
                      eval_freq=32, eval_episodes=1, checkpoint_freq=0, env_config=SHORT, out=str(tmp_path / "run"),
                      progress_bar=False)  # fmt: skip
    train_module.train(cfg)
    assert seeds and set(seeds) == {VALIDATION_SEED}
    assert json.loads((tmp_path / "run" / "config.json").read_text())["validation_seed"] == VALIDATION_SEED


def test_evaluate_chooses_the_stream(tmp_path):
    for extra, seed in [
        ((), TEST_SEED),
        (("--stream", "validation"), VALIDATION_SEED),
        (("--seed", "20240501"), 20240501),
    ]:
        out = tmp_path / str(seed)
        evaluate_into(out, "zero", extra=extra, episodes=1)
        meta = json.loads((out / "evaluation.json").read_text())
        assert meta["seed"] == seed and meta["first_episode"] == 0
        assert meta["stream"] == {TEST_SEED: "test", VALIDATION_SEED: "validation"}.get(seed)
        row = next(csv.DictReader(open(out / "episodes_zero.csv")))
        assert int(row["seed"]) == seed and row["episode"] == "0"


def test_first_episode_reruns_that_episode_bit_for_bit(tmp_path):
    evaluate_into(tmp_path / "all", "lqr", "zero", episodes=4)
    evaluate_into(tmp_path / "one", "lqr", "zero", extra=("--first-episode", "2"), episodes=1)
    for name in ("lqr", "zero"):
        full, alone = (
            csv_lines(tmp_path / "all" / f"episodes_{name}.csv"),
            csv_lines(tmp_path / "one" / f"episodes_{name}.csv"),
        )
        assert alone[0] == full[0] and len(alone) == 2
        assert alone[1] == full[3]  # row of episode 2: every metric, as text, identical
    meta = json.loads((tmp_path / "one" / "evaluation.json").read_text())
    assert meta["first_episode"] == 2 and meta["episodes"] == 1
    assert "1 episode (2–2) of the test stream" in (tmp_path / "one" / "summary.md").read_text()


# --- 2. intervals -------------------------------------------------------------------------------


def test_wilson_against_its_closed_form():
    z = 1.959963984540054
    lo, hi = stats.wilson(93, 100)
    # (p + z²/2n ± z √(p(1−p)/n + z²/4n²)) / (1 + z²/n), by hand.
    p, n = 0.93, 100
    centre, half = p + z * z / (2 * n), z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    assert lo == pytest.approx((centre - half) / (1 + z * z / n), abs=1e-15)
    assert hi == pytest.approx((centre + half) / (1 + z * z / n), abs=1e-15)
    assert (round(lo, 4), round(hi, 4)) == (0.8625, 0.9657)
    # At the ends: 0 or 1 exactly, the other bound z² / (n + z²) from it.
    assert stats.wilson(0, 20) == (0.0, pytest.approx(z * z / (20 + z * z)))
    assert stats.wilson(20, 20) == (pytest.approx(20 / (20 + z * z)), 1.0)


def test_newcombe_paired_interval_against_a_published_example():
    # Fagerland, Lydersen & Laake (2017), Table 8.x (Cavo et al. 2012): 59, 6 / 16, 80.
    diff, lo, hi = stats.newcombe_paired(59, 6, 16, 80)
    assert (round(diff, 4), round(lo, 4), round(hi, 4)) == (-0.0621, -0.1186, -0.0046)
    # Swapping the two policies mirrors the interval.
    d2, lo2, hi2 = stats.newcombe_paired(59, 16, 6, 80)
    assert (d2, lo2, hi2) == pytest.approx((-diff, -hi, -lo))
    # No discordant pair: the difference is 0 and the interval still has width.
    d0, lo0, hi0 = stats.newcombe_paired(93, 0, 0, 7)
    assert d0 == 0 and lo0 < 0 < hi0


def test_mcnemar_exact_is_the_binomial_test_of_the_discordant_pairs():
    # 6 against 16: P = 2 · Σ_{k ≤ 6} C(22, k) / 2²² by hand.
    by_hand = 2 * sum(math.comb(22, k) for k in range(7)) / 2**22
    assert stats.mcnemar_exact(6, 16) == by_hand == stats.mcnemar_exact(16, 6)
    assert round(by_hand, 4) == 0.0525  # the textbook's exact conditional McNemar P
    assert stats.mcnemar_exact(0, 5) == 2 / 32
    assert stats.mcnemar_exact(3, 3) == 1.0 and stats.mcnemar_exact(0, 0) == 1.0


def test_the_bootstrap_is_reproducible():
    rng = np.random.default_rng(5)
    values = rng.normal(size=(50, 3))
    values[4, 1] = np.nan  # skipped, as the summary's means skip it
    a, b = stats.bootstrap_means(values), stats.bootstrap_means(values)
    np.testing.assert_array_equal(a, b)
    assert a.shape == (stats.RESAMPLES, 3)
    assert not np.array_equal(a, stats.bootstrap_means(values, seed=stats.BOOTSTRAP_SEED + 1))
    lo, hi = stats.percentile_interval(a)
    means = np.nanmean(values, axis=0)
    assert (lo < means).all() and (means < hi).all()


def test_iqm_and_its_bootstrap():
    assert stats.iqm(np.arange(8.0)) == 3.5  # mean of 2, 3, 4, 5
    assert stats.iqm(np.array([0.9, 0.5, 0.95])) == pytest.approx(0.7833333333333333)  # 3 runs: no trim
    scores = (np.random.default_rng(1).random((4, 60)) < 0.9).astype(float)
    ref = np.random.default_rng(2).random(60) < 0.85
    a, b = stats.iqm_bootstrap(scores, ref), stats.iqm_bootstrap(scores, ref)
    assert a == b
    assert a["iqm_ci95"][0] <= a["iqm"] <= a["iqm_ci95"][1]
    assert a["iqm_difference"] == pytest.approx(a["iqm"] - ref.mean())
    assert a["iqm_difference_ci95"][0] <= a["iqm_difference"] <= a["iqm_difference_ci95"][1]


def test_the_summary_has_an_interval_next_to_every_rate_and_mean(tmp_path):
    evaluate_into(tmp_path, "lqr", "zero", episodes=4)
    summary = json.loads((tmp_path / "summary.json").read_text())
    rows = {name: list(csv.DictReader(open(tmp_path / f"episodes_{name}.csv"))) for name in summary}
    for name, s in summary.items():
        keys = list(s)
        assert keys[keys.index("survival_rate") + 1] == "survival_ci95"
        survived = sum(r["survived"] == "True" for r in rows[name])
        assert s["survival_ci95"] == list(stats.wilson(survived, 4))
        for key in [*MEANS, "crossings_per_s"]:
            lo, hi = s[f"{key}_ci95"]
            if s[key] is None:  # no episode has the measure (the pedalling ones: no whole revolution)
                assert lo is None and hi is None, (name, key)
                continue
            assert lo - 1e-12 <= s[key] <= hi + 1e-12, (name, key)
        assert "max_abs_theta_s_ci95" not in s and "pedal_violations_ci95" not in s
    table = (tmp_path / "summary.md").read_text()
    lo, hi = summary["lqr"]["survival_ci95"]
    assert f"| lqr | {100 * summary['lqr']['survival_rate']:.0f} % [{100 * lo:.0f}, {100 * hi:.0f}] |" in table


def test_summaries_are_reproducible():
    eps = run_episodes(baseline("lqr"), episodes=3, config=SHORT)
    import unirider
    from unirider.evaluation.metrics import episode_metrics

    rows = [episode_metrics(unirider.Model(), e) for e in eps]
    # Compared as JSON text: a measure no episode has (NaN) equals itself there.
    assert json.dumps(summarize(rows)) == json.dumps(summarize(rows))
    plain = summarize(rows, with_ci=False)
    assert all(not k.endswith("_ci95") for k in plain)
    assert json.dumps({k: v for k, v in summarize(rows).items() if not k.endswith("_ci95")}) == json.dumps(plain)


# --- 3. paired comparisons ----------------------------------------------------------------------


def evaluated(name: str, survived, seed: int = TEST_SEED, first: int = 0, settings=None) -> Evaluated:
    n = len(survived)
    return Evaluated(
        name=name,
        source=name,
        folder=None,
        settings=settings or {"task": "ride", "config": {}, "params": {}},
        ids=[(seed, first + i) for i in range(n)],
        survived=np.array(survived, bool),
        length_s=np.where(np.array(survived, bool), 10.0, 0.5),
    )


def test_a_paired_comparison_counts_the_discordant_pairs():
    ref = evaluated("lqr", [1] * 90 + [0] * 10)
    ppo = evaluated("ppo-s0", [1] * 88 + [0] * 2 + [1] * 5 + [0] * 5)
    (p,) = compare.compare([ref, ppo], "lqr")["pairs"]
    assert (p["both_survived"], p["only_policy_survived"], p["only_reference_survived"], p["neither_survived"]) == (
        88,
        5,
        2,
        5,
    )
    assert p["survival_difference"] == pytest.approx(0.03)
    assert p["survival_difference_ci95"] == pytest.approx(list(stats.newcombe_paired(88, 5, 2, 5)[1:]))
    assert p["mcnemar_p"] == stats.mcnemar_exact(5, 2)
    assert p["survival_ci95"] == list(stats.wilson(93, 100))


@pytest.mark.parametrize(
    "other, message",
    [
        (dict(first=1), "not the same episodes"),
        (dict(seed=VALIDATION_SEED), "not the same episodes"),
        (dict(settings={"task": "ride", "config": {"time_limit": 1.0}, "params": {}}), "different settings"),
    ],
)
def test_pairing_refuses_other_episodes(other, message):
    ref = evaluated("lqr", [1, 1, 0])
    with pytest.raises(ValueError, match=message) as e:
        compare.compare([ref, evaluated("zero", [0, 0, 0], **other)], "lqr")
    assert "cannot pair 'zero'" in str(e.value)


def test_compare_cli_refuses_mismatched_evaluations(tmp_path, capsys):
    evaluate_into(tmp_path / "a", "lqr")
    evaluate_into(tmp_path / "b", "zero", extra=("--first-episode", "1"))
    code, _, err = cli(compare.main, [str(tmp_path / "a"), str(tmp_path / "b"), "--against", "lqr"], capsys)
    assert code == 2 and "cannot pair 'zero'" in err and "not the same episodes" in err and "Traceback" not in err
    assert "3 episodes (1–3) of the test stream" in err and "3 episodes (0–2) of the test stream" in err
    assert not (tmp_path / "a" / "comparison.json").exists()
    code, _, err = cli(compare.main, [str(tmp_path / "a"), "--against", "nosuch"], capsys)
    assert code == 2 and "no policy named 'nosuch'" in err


def test_compare_cli_pairs_groups_and_refuses_to_overwrite(tmp_path, capsys):
    evaluate_into(tmp_path / "a", "lqr", "zero")
    evaluate_into(tmp_path / "b", "lqr", "split-lqr")
    capsys.readouterr()
    argv = [str(tmp_path / "a"), str(tmp_path / "b" / "summary.json"), "--against", "lqr",
            "--group", "no control=zero,split-lqr", "--out", str(tmp_path / "c")]  # fmt: skip
    code, out, _ = cli(compare.main, argv, capsys)
    assert code == 0
    result = json.loads((tmp_path / "c" / "comparison.json").read_text())
    assert [p["policy"] for p in result["pairs"]] == ["zero", "split-lqr"]
    assert all(p["reference"].startswith("lqr") for p in result["pairs"])
    (g,) = result["groups"]
    assert g["group"] == "no control" and g["seeds"] == 2 and g["runs"] == ["zero", "split-lqr"]
    assert len(g["per_run"]) == 2 and g["iqm_survival_ci95"][0] <= g["iqm_survival"] <= g["iqm_survival_ci95"][1]
    assert "no control (2 seeds): IQM survival" in out and out == (tmp_path / "c" / "comparison.md").read_text() + "\n"
    code, _, err = cli(compare.main, argv, capsys)
    assert code == 2 and "--overwrite" in err
    assert cli(compare.main, [*argv, "--overwrite", "--quiet"], capsys)[0] == 0


def test_groups_by_seed_suffix_and_by_folder():
    ref = evaluated("lqr", [1] * 9 + [0])
    runs = [evaluated(f"ppo-ride-s{k}", [1] * (8 + k % 2) + [0] * (2 - k % 2)) for k in range(3)]
    result = compare.compare([ref, *runs, evaluated("sac-ride-s0", [1] * 10)], "lqr", group_seeds=True)
    (g,) = result["groups"]  # a single sac seed is no group
    assert g["group"] == "ppo-ride" and g["runs"] == ["ppo-ride-s0", "ppo-ride-s1", "ppo-ride-s2"]
    assert g["iqm_survival"] == pytest.approx(np.mean([0.8, 0.9, 0.8]))
    assert g["iqm_survival_difference"] == pytest.approx(g["iqm_survival"] - 0.9)
    with pytest.raises(ValueError, match="member 'nosuch' matches no policy"):
        compare.compare([ref, *runs], "lqr", [compare.Group("g", ["nosuch"])])
    with pytest.raises(ValueError, match="cannot pair"):
        compare.compare([ref, runs[0], evaluated("ppo-ride-s9", [1] * 10, first=5)], "lqr", group_seeds=True)


def test_evaluate_against_writes_the_comparison(tmp_path, capsys):
    evaluate_into(tmp_path / "e", "lqr", "split-lqr", "zero", extra=("--against", "lqr"))
    written = json.loads((tmp_path / "e" / "comparison.json").read_text())
    assert [p["policy"] for p in written["pairs"]] == ["split-lqr", "zero"]
    assert "Paired against `lqr`" in capsys.readouterr().out
    # The same numbers as compare on the folder.
    assert cli(compare.main, [str(tmp_path / "e"), "--out", str(tmp_path / "c"), "--quiet"], capsys)[0] == 0
    again = json.loads((tmp_path / "c" / "comparison.json").read_text())
    assert again["pairs"] == written["pairs"]
    # A reference that is not evaluated is refused before anything runs.
    code, _, err = cli(
        evaluate.main, ["--policy", "zero", "--against", "lqr", "--out", str(tmp_path / "x"), "--no-progress"], capsys
    )
    assert code == 2 and "--against lqr: no such policy" in err and not (tmp_path / "x").exists()
    # A new evaluation replaces the old comparison with it.
    evaluate_into(tmp_path / "e", "lqr", extra=("--overwrite",))
    assert not (tmp_path / "e" / "comparison.json").exists()
