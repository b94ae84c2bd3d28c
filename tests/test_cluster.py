"""The evaluation on a Ray cluster (``unirider.evaluation.cluster``), on the session's two nodes
of this machine (``ray_cluster``, tests/conftest.py): ``--ray`` writes the local run's files
byte for byte and records which node ran which chunk; a node killed mid-run loses no episode
and counts none twice; Ctrl-C cancels the tasks; an agent travels as bytes and is loaded on
the node through the same manifest checks; and no process of the cluster listens beyond
127.0.0.1."""

from __future__ import annotations

import dataclasses
import filecmp
import importlib.util
import json
import queue
import shutil
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("ray")
pytest.importorskip("stable_baselines3")

from unirider import IwaseAstromVectorEnv  # noqa: E402
from unirider.evaluation import cluster  # noqa: E402
from unirider.evaluation.agents import SHIPPED, UntrustedAgentError, hub_model_name, load_policy  # noqa: E402
from unirider.evaluation.bodies import evaluate_grid  # noqa: E402
from unirider.evaluation.cli import evaluate, main  # noqa: E402
from unirider.evaluation.datasets import write_dataset  # noqa: E402
from unirider.evaluation.outputs import write_manifest  # noqa: E402
from unirider.evaluation.policies import Policy, baseline  # noqa: E402
from unirider.evaluation.push_curve import push_curve  # noqa: E402
from unirider.evaluation.suite import suite  # noqa: E402

SHORT = {"time_limit": 0.5}


@pytest.fixture(scope="module")
def agent_run(tmp_path_factory) -> Path:
    """The shipped ``ppo-ride`` as a training run's folder (``model.zip``, its normaliser,
    ``config.json``, ``manifest.json``): an agent that only this machine's files hold."""
    hub = SHIPPED / "ppo-ride"
    run = tmp_path_factory.mktemp("agent") / "ppo-ride-s0"
    run.mkdir()
    shutil.copy(hub / hub_model_name("ppo", "unirider/IwaseAstrom-v1"), run / "model.zip")
    shutil.copy(hub / "vec_normalize.pkl", run / "model.vecnormalize.pkl")
    shutil.copy(hub / "config.json", run / "config.json")
    write_manifest(run)
    return run / "model.zip"


def evaluation_args(out: Path, policies: tuple[str, ...]) -> list[str]:
    argv = [a for p in policies for a in ("--policy", p)]
    return [
        *argv,
        "--episodes",
        "130",
        "--config",
        json.dumps(SHORT),
        "--against",
        "lqr",
        "--no-progress",
        "--out",
        str(out),
    ]


def without(obj: dict, *keys: str) -> dict:
    return {k: v for k, v in obj.items() if k not in keys}


def test_the_evaluation_on_two_nodes_writes_the_local_files(ray_cluster, agent_run, tmp_path):
    policies = ("lqr", str(agent_run))
    assert main(evaluation_args(tmp_path / "local", policies)) == 0  # here (torch is imported already)
    argv = [*evaluation_args(tmp_path / "ray", policies), "--ray", ray_cluster.address, "--num-threads", "1"]
    r = subprocess.run(
        [sys.executable, "-m", "unirider.evaluation", *argv], capture_output=True, text=True, timeout=300
    )
    assert r.returncode == 0, r.stderr[-3000:]  # a driver of its own, as a user's
    local, remote = tmp_path / "local", tmp_path / "ray"
    names = sorted(p.name for p in local.iterdir())
    assert names == sorted(p.name for p in remote.iterdir())
    assert {"episodes_lqr.csv", "episodes_ppo-ride.csv", "comparison.json"} <= set(names)
    timed = {"summary.json", "evaluation.json"}
    for name in set(names) - timed:
        assert filecmp.cmp(local / name, remote / name, shallow=False), f"{name} differs from the local run's"
    summary = [json.loads((folder / "summary.json").read_text()) for folder in (local, remote)]
    assert [{p: without(s, "wall_s") for p, s in x.items()} for x in summary[1:]] == [
        {p: without(s, "wall_s") for p, s in summary[0].items()}
    ]
    meta = json.loads((remote / "evaluation.json").read_text())
    assert without(meta, "ray") == json.loads((local / "evaluation.json").read_text())
    record = meta["ray"]
    assert record["episodes_per_task"] == 128 and set(record["nodes"]) == ray_cluster.node_ids
    assert [r["policy"] for r in record["runs"]] == ["lqr", "ppo-ride"]
    for run in record["runs"]:
        assert [(c["first"], c["episodes"]) for c in run["chunks"]] == [(0, 128), (128, 2)]
        assert {c["node"] for c in run["chunks"]} <= ray_cluster.node_ids
    assert len({c["node"] for r in record["runs"] for c in r["chunks"]}) == 2, "both nodes ran chunks"


def same_files(local: Path, remote: Path, settings: str) -> dict:
    """Every file of ``remote`` but ``settings`` is the one of ``local`` byte for byte, and
    ``settings`` is too but for its ``ray`` record, which is returned, and its wall times."""
    names = sorted(p.name for p in local.iterdir())
    assert names == sorted(p.name for p in remote.iterdir()) and settings in names
    for name in names:
        if name != settings:
            assert filecmp.cmp(local / name, remote / name, shallow=False), f"{name} differs from the local run's"
    record = json.loads((remote / settings).read_text())
    assert without(record, "ray", "wall_s") == without(json.loads((local / settings).read_text()), "wall_s")
    return record["ray"]


def test_the_other_commands_on_two_nodes_write_the_local_files(ray_cluster, tmp_path):
    """The recovery curve, the suite, the body grid and a dataset, in chunks of 2 episodes on
    the cluster against the local run's batches: a baseline's episodes do not depend on the
    chunking."""
    executor = cluster.RayExecutor(ray_cluster.address, chunk=2)
    kwargs = {"episodes": 5, "num_threads": 1, "impulses": [0.0, 25.0], "quiet": True}
    push_curve(["lqr"], out=str(tmp_path / "curve"), **kwargs)
    push_curve(["lqr"], out=str(tmp_path / "curve-ray"), executor=executor, **kwargs)
    record = same_files(tmp_path / "curve", tmp_path / "curve-ray", "push_curve_settings.json")
    assert [len(r["chunks"]) for r in record["runs"]] == [3, 3]
    kwargs = {"episodes": 3, "num_threads": 1, "floor": "lqr", "references": ["split-lqr"], "tasks": ["balance"],
              "bodies": None, "impulses": [0.0], "quiet": True}  # fmt: skip
    suite(["zero"], out=tmp_path / "suite", **kwargs)
    suite(["zero"], out=tmp_path / "suite-ray", executor=cluster.RayExecutor(ray_cluster.address, chunk=2), **kwargs)
    same_files(tmp_path / "suite", tmp_path / "suite-ray", "suite_settings.json")
    grid = [
        evaluate_grid(
            [baseline("lqr")],
            [1.5, 1.7],
            [45.0, 60.0],
            episodes=3,
            num_threads=1,
            config=SHORT,
            progress=False,
            executor=e,
        )  # fmt: skip
        for e in (None, cluster.RayExecutor(ray_cluster.address))
    ]
    assert "ray" in grid[1] and len(grid[1]["ray"]["runs"]) == 4
    for g in grid:
        g.pop("ray", None)
        for entry in g["policies"].values():
            entry.pop("wall_s")
    assert grid[0] == grid[1]
    if importlib.util.find_spec("minari") is None:
        return  # the datasets extra
    kwargs = {"episodes": 5, "task": "balance", "config": SHORT, "info": ["cp"], "num_threads": 1, "progress": False}
    write_dataset("lqr", tmp_path / "dataset", **kwargs)
    write_dataset("lqr", tmp_path / "dataset-ray", executor=cluster.RayExecutor(ray_cluster.address, chunk=2), **kwargs)
    local = sorted(p.relative_to(tmp_path / "dataset") for p in (tmp_path / "dataset").rglob("*") if p.is_file())
    for name in local:
        if name.as_posix() != "manifest.json":  # which lists ray.json too
            assert filecmp.cmp(tmp_path / "dataset" / name, tmp_path / "dataset-ray" / name, shallow=False), name
    record = json.loads((tmp_path / "dataset-ray" / "ray.json").read_text())
    assert [(c["first"], c["episodes"]) for c in record["runs"][0]["chunks"]] == [(0, 2), (2, 2), (4, 1)]


def staging(out: Path) -> list[Path]:
    return sorted(out.parent.glob(f"{out.name}.tmp-*"))


def running_a_chunk(node: Any) -> bool:
    """Whether a worker of ``node`` runs a chunk now. Ray titles a worker process by the task it
    runs (``ray::run_task``, ``ray::IDLE`` between tasks): a fresh signal, where the cluster's
    view of free CPUs lags by up to a second under load."""
    import psutil
    import ray._private.ray_constants as ray_constants

    raylet = psutil.Process(node.all_processes[ray_constants.PROCESS_TYPE_RAYLET][0].process.pid)
    for worker in raylet.children(recursive=True):
        try:
            if worker.cmdline()[:1] == ["ray::run_task"]:
                return True
        except psutil.NoSuchProcess:
            pass
    return False


#: Runs of the node-loss scenario before it counts as failed: a run can end before the victim is
#: seen running a chunk after giving one back (the chunks are short, the timing the machine's).
NODE_LOSS_TRIES = 3


def test_a_node_lost_mid_run_loses_no_episode_and_counts_none_twice(ray_cluster, tmp_path):
    kwargs = {"episodes": 96, "config": {"time_limit": 8.0}, "progress": False, "quiet": True}
    for attempt in range(NODE_LOSS_TRIES):
        victim = ray_cluster.add_node()
        executor = cluster.RayExecutor(ray_cluster.address, chunk=8)
        killed: dict[str, Any] = {}

        def kill_when_busy(victim: Any = victim, executor: Any = executor, killed: dict = killed) -> None:
            """Once the victim has given back a chunk and runs another, its processes die."""
            deadline = time.monotonic() + 120
            try:
                while time.monotonic() < deadline and not killed.get("run_over"):
                    done = [c for r in executor.runs for c in r["chunks"]]
                    if any(c["node"] == victim.node_id for c in done) and running_a_chunk(victim):
                        killed["chunks_done"] = len(done)
                        ray_cluster.kill(victim)
                        return
                    time.sleep(0.02)
            except Exception as e:  # surfaced by the assertion below, not lost with the thread
                killed["error"] = repr(e)

        watcher = threading.Thread(target=kill_when_busy, daemon=True)
        watcher.start()
        out = tmp_path / f"ray-{attempt}"
        evaluate(["lqr"], out=out, num_threads=1, executor=executor, **kwargs)
        killed["run_over"] = True
        watcher.join(5)
        assert "error" not in killed, killed["error"]
        if "chunks_done" in killed:
            break
        ray_cluster.kill(victim)  # the run ended first: inconclusive, and the next run's cluster is the session's
    assert 0 < killed.get("chunks_done", 0) < 12, "the victim died while chunks were still to run"
    evaluate(["lqr"], out=tmp_path / "local", **kwargs)
    assert filecmp.cmp(tmp_path / "local" / "episodes_lqr.csv", out / "episodes_lqr.csv", shallow=False)
    lines = (out / "episodes_lqr.csv").read_text().splitlines()[1:]
    assert sorted(int(line.split(",")[0]) for line in lines) == list(range(96))
    chunks = json.loads((out / "evaluation.json").read_text())["ray"]["runs"][0]["chunks"]
    assert [c["first"] for c in chunks] == list(range(0, 96, 8))
    assert victim.node_id in {c["node"] for c in chunks}, "the victim ran chunks before it died"


CHILD = """
import signal, sys, time
signal.signal(signal.SIGINT, signal.default_int_handler)
from unirider.evaluation.cli import evaluate
from unirider.evaluation.cluster import RayExecutor
try:
    evaluate(["mpc"], episodes=8, config={"time_limit": 60.0}, num_threads=1, out=sys.argv[2], progress=False,
             quiet=True, executor=RayExecutor(sys.argv[1], chunk=1))
except KeyboardInterrupt:
    print("interrupted", flush=True)
    time.sleep(60)  # a driver that lives on (a notebook): its tasks must stop all the same
"""


def said(stream: Any, line: str, within: float) -> bool:
    """Whether ``stream`` gives the line ``line`` within ``within`` seconds (its other lines read
    and dropped; a reader thread, since a buffered text stream hides lines from ``select``)."""
    lines: queue.Queue[str] = queue.Queue()
    threading.Thread(target=lambda: [lines.put(text.strip()) for text in stream], daemon=True).start()
    deadline = time.monotonic() + within
    while (left := deadline - time.monotonic()) > 0:
        try:
            if lines.get(timeout=left) == line:
                return True
        except queue.Empty:
            return False
    return False


def test_ctrl_c_cancels_the_tasks(ray_cluster, tmp_path):
    import ray._private.state as state

    def busy() -> set[str]:
        return {n for n, free in state.available_resources_per_node().items() if "CPU" not in free}

    out = tmp_path / "out"
    deadline = time.monotonic() + 60
    while busy() and time.monotonic() < deadline:  # the cluster idle first: what runs next is the child's
        time.sleep(0.05)
    child = subprocess.Popen([sys.executable, "-c", textwrap.dedent(CHILD), ray_cluster.address, str(out)],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        while busy() != ray_cluster.node_ids:
            assert child.poll() is None and time.monotonic() < deadline, child.stderr.read()[-3000:]
            time.sleep(0.05)
        time.sleep(0.5)  # the planner well under way
        assert busy() == ray_cluster.node_ids
        child.send_signal(signal.SIGINT)
        sent = time.monotonic()
        # Ray prints its own news to a driver's stdout too (a raylet of an earlier test that died):
        # the driver's word is its line "interrupted", whatever Ray printed before it.
        assert said(child.stdout, "interrupted", within=10.0), "no word from the driver 10 s after Ctrl-C"
        interrupted = time.monotonic() - sent
        while busy() and time.monotonic() - sent < 10:
            time.sleep(0.02)
        freed = time.monotonic() - sent
        assert child.poll() is None, "the driver lives on"
    finally:
        child.kill()
        child.wait()
    # The target is well under a second; 2 s leaves room for a loaded machine (as tests/test_interrupt.py).
    assert interrupted < 2.0 and freed < 2.0, (interrupted, freed)
    assert not out.exists() and not staging(out)


def test_an_agent_travels_as_bytes_through_the_same_checks(agent_run, tmp_path):
    policy = load_policy(str(agent_run))
    sent = cluster.shipment(policy)
    assert sent.folder == "ppo-ride-s0" and sent.entry == "model.zip"
    assert set(sent.files) == {"model.zip", "model.vecnormalize.pkl", "config.json", "manifest.json"}
    moved = tmp_path / "moved"
    shutil.move(agent_run.parent, moved)  # the node has none of this machine's files
    try:
        again = cluster.load_shipment(sent)
        obs = IwaseAstromVectorEnv(8, task="ride").reset(seed=3)[0]
        assert again.name == policy.name and np.array_equal(again.act(obs), policy.act(obs))
        model = bytearray(sent.files["model.zip"])
        model[len(model) // 2] ^= 1
        tampered = dict(sent.files, **{"model.zip": bytes(model)})
        with pytest.raises(UntrustedAgentError, match="does not match its sha256"):
            cluster.load_shipment(dataclasses.replace(sent, files=tampered))
    finally:
        shutil.move(moved, agent_run.parent)
    assert cluster.shipment(baseline("lqr")).files == {}
    with pytest.raises(ValueError, match="made in code"):
        cluster.shipment(Policy("mine", None, lambda obs: obs))


def test_an_address_where_no_cluster_answers_is_refused_at_once(tmp_path):
    """Not after ``ray.init``'s minutes of retries: the head's port is tried first."""
    argv = ["--policy", "lqr", "--episodes", "2", "--out", str(tmp_path / "out"), "--ray", "127.0.0.1:1"]
    r = subprocess.run([sys.executable, "-m", "unirider.evaluation", *argv], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "no Ray cluster answers at 127.0.0.1:1" in r.stderr, r.stderr[-2000:]
    assert list(tmp_path.iterdir()) == []


def test_a_node_of_another_build_is_refused():
    with pytest.raises(cluster.BuildMismatch, match="install the same unirider wheel on every node"):
        cluster.check_build({**cluster.build(), "core_sha256": "0" * 64})


def test_every_process_of_the_cluster_listens_on_127_0_0_1_only(ray_cluster):
    """The nodes (GCS, raylets, their workers) and this driver: every listening TCP socket of
    this process and its descendants is on the loopback address (what ``ss -tlnp`` shows)."""
    import psutil  # Ray's own dependency (vendored with it)

    me = psutil.Process()
    found: dict[str, list[str]] = {}
    for proc in [me, *me.children(recursive=True)]:
        try:
            sockets = proc.net_connections(kind="inet")
            name = proc.name()
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            continue
        for s in sockets:
            if s.status == psutil.CONN_LISTEN:
                found.setdefault(s.laddr.ip, []).append(f"{name}:{s.laddr.port}")
    assert any("raylet" in p for ps in found.values() for p in ps) and any(
        "gcs_server" in p for ps in found.values() for p in ps
    ), found
    assert set(found) <= {"127.0.0.1", "::ffff:127.0.0.1", "::1"}, found
