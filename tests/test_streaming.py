"""Evaluations that stream (issue 18, item 4): episodes run in chunks of riders, each chunk's
rows go to the CSV as it ends, the summary comes from per-episode numbers, and memory does not
grow with the number of episodes; the results are those of one batch of every episode."""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from unirider.evaluation import bodies, rollouts
from unirider.evaluation import cli as evaluate
from unirider.evaluation.compare import from_rows
from unirider.evaluation.metrics import EpisodeRows, episode_metrics, summarize
from unirider.evaluation.policies import Policy, baseline
from unirider.evaluation.rollouts import episode_chunks, run_episodes

SHORT = {"time_limit": 0.3}

#: A child that evaluates ``--episodes`` balance episodes of the LQR and prints its peak RSS (MiB).
PEAK = """
import resource, sys
from unirider.evaluation import cli
code = cli.main(["--policy", "lqr", "--task", "balance", "--episodes", sys.argv[1], "--out", sys.argv[2],
                        "--config", '{"time_limit": 0.5}', "--no-progress"])
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
sys.exit(code)
"""


def peak_mib(episodes: int, out: Path) -> float:
    r = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(PEAK), str(episodes), str(out)],
        capture_output=True, text=True, timeout=120, env={**os.environ, "RUST_BACKTRACE": "0"},
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    return float(r.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="ru_maxrss is in KiB on Linux")
def test_memory_does_not_grow_with_the_episodes(tmp_path):
    # 50 steps an episode: kept whole, the trajectories and rows of 1500 more episodes took
    # about 70 MiB more; streamed, a few floats an episode (0.5 MiB) and allocator noise.
    small, large = peak_mib(500, tmp_path / "small"), peak_mib(2000, tmp_path / "large")
    assert large - small < 20, (small, large)
    rows = (tmp_path / "large" / "episodes_lqr.csv").read_text().splitlines()
    assert len(rows) == 2001 and rows[1].startswith("0,") and rows[-1].startswith("1999,")


def test_chunks_are_the_episodes_of_one_batch():
    whole = run_episodes(baseline("lqr"), "ride", 7, first=3, config=SHORT)
    chunks = list(episode_chunks(baseline("lqr"), "ride", 7, first=3, config=SHORT, chunk=3))
    assert [len(c) for c in chunks] == [3, 3, 1]
    parts = [ep for c in chunks for ep in c]
    assert [ep.index for ep in parts] == list(range(3, 10))
    for a, b in zip(whole, parts, strict=True):
        assert a.stats == b.stats and a.terminated == b.terminated and a.truncated == b.truncated
        for key in ("obs", "info", "states", "actions", "rewards"):
            np.testing.assert_array_equal(getattr(a, key), getattr(b, key))


def test_chunks_refuse_a_bad_size():
    with pytest.raises(ValueError, match=r"chunk must be >= 1 rider \(got 0\)"):
        next(episode_chunks(baseline("lqr"), episodes=2, chunk=0))


def test_an_evaluation_in_chunks_writes_the_files_of_one_batch(tmp_path, monkeypatch):
    args = dict(episodes=11, config=SHORT, progress=False, quiet=True, against="lqr")
    evaluate.evaluate(["lqr", "split-lqr"], out=tmp_path / "whole", **args)
    monkeypatch.setattr(rollouts, "EPISODE_CHUNK", 4)
    evaluate.evaluate(["lqr", "split-lqr"], out=tmp_path / "chunks", **args)
    names = sorted(p.name for p in (tmp_path / "whole").iterdir())
    assert names == sorted(p.name for p in (tmp_path / "chunks").iterdir())
    assert "episodes_split-lqr.csv" in names and "comparison.json" in names
    for name in names:
        a, b = (tmp_path / "whole" / name).read_text(), (tmp_path / "chunks" / name).read_text()
        if name == "summary.json":  # the wall times differ
            a, b = (json.loads(t) for t in (a, b))
            for s in (*a.values(), *b.values()):
                del s["wall_s"]
        assert a == b, name


def test_episode_rows_summarize_as_the_row_dicts():
    model = evaluate.unirider.Model()
    eps = run_episodes(baseline("split-lqr"), episodes=5, config=SHORT)
    rows = [episode_metrics(model, ep) for ep in eps]
    table = EpisodeRows(rows)
    # (repr: the split LQR's falls leave NaNs, work per metre over no distance, equal as text)
    assert len(table) == 5 and repr(list(table)) == repr(rows) and repr(table[-1]) == repr(rows[-1])
    assert repr(summarize(table)) == repr(summarize(rows))
    a, b = from_rows("x", {}, table, {}), from_rows("x", {}, rows, {})
    assert a.ids == b.ids and (a.survived == b.survived).all() and (a.length_s == b.length_s).all()
    with pytest.raises(ValueError, match="keys"):
        table.append({"episode": 5})


def test_rows_reach_the_csv_as_chunks_end_and_an_interrupt_leaves_the_old_run(tmp_path, monkeypatch):
    out = tmp_path / "results"
    evaluate.evaluate(["lqr"], episodes=2, out=out, config=SHORT, progress=False, quiet=True)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    monkeypatch.setattr(rollouts, "EPISODE_CHUNK", 3)
    seen: list[list[str]] = []

    def act(obs: np.ndarray) -> np.ndarray:
        if obs.shape[0] == 1:  # the last chunk (7 = 3 + 3 + 1): what is on disk by now?
            stage = [p for p in tmp_path.iterdir() if p.name.startswith("results.tmp-")]
            seen.append((stage[0] / "episodes_halted.csv").read_text().splitlines())
            raise KeyboardInterrupt
        return np.zeros((obs.shape[0], 3))

    with pytest.raises(KeyboardInterrupt):
        evaluate.evaluate([Policy("halted", "trim_lqr", act)], episodes=7, out=out, config=SHORT,
                          progress=False, quiet=True, overwrite=True)  # fmt: skip
    # The first two chunks' rows were on disk, in order, before the third chunk ran.
    assert [line.split(",")[0] for line in seen[0][1:]] == ["0", "1", "2", "3", "4", "5"]
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(tmp_path.iterdir()) == [out]


def test_a_body_grid_in_chunks_is_the_grid_of_one_batch(monkeypatch):
    args = ([baseline("lqr")], [1.5, 1.7], [60.0], "ride", 5, 0, 2, SHORT, False)
    whole = bodies.evaluate_grid(*args)
    monkeypatch.setattr(rollouts, "EPISODE_CHUNK", 2)
    chunked = bodies.evaluate_grid(*args)
    for r in (whole, chunked):
        for entry in r["policies"].values():
            entry.pop("wall_s")
    assert whole == chunked


def test_one_progress_bar_runs_over_every_chunk():
    class Bar:
        total, n = None, 0

        def reset(self, total):
            self.total, self.n = total, 0

        def update(self, k):
            self.n += k

    bar = Bar()
    chunks = list(episode_chunks(baseline("lqr"), episodes=5, config={"time_limit": 0.05}, progress=bar, chunk=2))
    assert len(chunks) == 3 and bar.total == bar.n == 3 * 5  # 3 chunks of 5 control steps
