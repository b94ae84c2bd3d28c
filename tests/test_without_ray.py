"""Without Ray (issue 18): the RLlib paths say what to install instead of a bare
``ModuleNotFoundError``, and a bad name is a ``ValueError`` before anything is imported. Ray is
hidden from a fresh interpreter by a meta path finder."""

import json
import os
import subprocess
import sys
import textwrap

HIDE_RAY = textwrap.dedent(
    """
    import sys

    class HideRay:
        def find_spec(self, name, path=None, target=None):
            if name == "ray" or name.startswith("ray."):
                raise ModuleNotFoundError(f"No module named {name!r}", name=name)
            return None

    sys.meta_path.insert(0, HideRay())
    """
)
HINT = "pip install 'unirider[rllib]'"


def run_without_ray(code: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", HIDE_RAY + textwrap.dedent(code), *args], capture_output=True,
                          text=True, timeout=120, env={**os.environ, "PYTHONWARNINGS": "ignore"})  # fmt: skip


def test_register_names_the_install_and_checks_its_name_first():
    r = run_without_ray(
        """
        import sys
        from unirider import rllib
        try:
            rllib.register("")
        except ValueError as e:
            print("ValueError:", e, "ray" in sys.modules)
        try:
            rllib.register()
        except ModuleNotFoundError as e:
            print("ModuleNotFoundError:", e)
        env = rllib.make_env({"task": "balance", "num_envs": 2})
        print("make_env:", env.num_envs)
        """
    )
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0].startswith("ValueError: name must be a non-empty string") and lines[0].endswith("False")
    assert lines[1].startswith("ModuleNotFoundError:") and HINT in lines[1]
    assert lines[2] == "make_env: 2"


def test_the_trainer_says_what_to_install(tmp_path):
    code = (
        "import runpy, sys; sys.argv[0] = 'unirider-rllib'; "
        "runpy.run_module('unirider.evaluation.train_rllib', run_name='__main__')"
    )
    r = run_without_ray(code, "--iterations", "1", "--out", str(tmp_path / "run"))
    assert r.returncode == 2 and HINT in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "run").exists() and list(tmp_path.iterdir()) == []


def test_evaluating_an_rllib_run_says_what_to_install(tmp_path):
    run = tmp_path / "run"
    (run / "checkpoint").mkdir(parents=True)
    (run / "config.json").write_text(json.dumps({"framework": "rllib", "name": "run"}))
    (run / "checkpoint" / "rllib_checkpoint.json").write_text("{}")
    code = "import sys; from unirider.evaluation.cli import main; sys.exit(main(sys.argv[1:]))"
    r = run_without_ray(code, "--policy", str(run), "--trust", "--out", str(tmp_path / "eval"), "--no-progress")
    assert r.returncode == 2 and HINT in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_the_evaluation_on_a_cluster_says_what_to_install(tmp_path):
    code = "import sys; from unirider.evaluation.cli import main; sys.exit(main(sys.argv[1:]))"
    r = run_without_ray(code, "--policy", "lqr", "--episodes", "2", "--ray", "auto", "--out", str(tmp_path / "eval"))
    assert r.returncode == 2 and "pip install 'unirider[cluster]'" in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert list(tmp_path.iterdir()) == []
