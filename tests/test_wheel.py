"""The built wheel, outside the checkout: the one abi3 wheel installs into a fresh virtual
environment of CPython 3.11 (the tests' own) and runs the trim LQR's evaluation there with
nothing of the checkout on the path; the same wheel installs into fresh 3.12 and 3.13
environments and passes a smoke test (``tests/wheel_smoke.py``) in each.

The 3.11 environment sees the dependencies already installed for the tests (a ``.pth`` file,
after its own site-packages, so its own unirider comes first) and ``pip check`` confirms the
wheel's requirements are met; the 3.12 and 3.13 ones get numpy and gymnasium from the package
index (the smoke test needs no more). Those interpreters are found under pyenv's versions
folder (``$PYENV_ROOT/versions/3.12*``, the bare ``python3.12`` shim needs a selected version)
or on the PATH; a version that is not installed is skipped, and says so.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SMOKE = Path(__file__).resolve().parent / "wheel_smoke.py"
#: The Pythons beside the tests' own that the wheel is smoke-tested on (README: "Python versions").
OTHER_PYTHONS = ("3.12", "3.13")


def run(cmd: list[str], timeout: float = 600, **kw) -> subprocess.CompletedProcess:
    r = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=timeout, **kw)
    assert r.returncode == 0, (
        f"{' '.join(map(str, cmd))} failed ({r.returncode}):\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    )
    return r


def clean_env() -> dict[str, str]:
    """The environment without the variables that would point a fresh interpreter elsewhere."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV", "PYENV_VERSION")}
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    return env


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """The wheel of this checkout, built by maturin as pip builds it (cargo reuses the
    install's compiled crates)."""
    pytest.importorskip("maturin", reason="the test extra installs maturin to build the wheel")
    out = tmp_path_factory.mktemp("wheel")
    run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", out, ROOT], timeout=900)
    (found,) = out.glob("unirider-*.whl")
    return found


def test_the_wheel_is_the_one_abi3_wheel_for_every_cpython_from_3_11(wheel):
    assert "-cp311-abi3-" in wheel.name
    with zipfile.ZipFile(wheel) as z:
        names = z.namelist()
        metadata = z.read(next(n for n in names if n.endswith(".dist-info/METADATA"))).decode()
    native = [n for n in names if n.startswith("unirider/_core") and n.endswith(".so")]
    assert len(native) == 1 and native[0].endswith(".abi3.so"), native
    assert "Requires-Python: >=3.11" in metadata
    package = sorted(str(p.relative_to(ROOT / "envs").as_posix()) for p in (ROOT / "envs" / "unirider").rglob("*.py"))
    missing = [m for m in package if m not in names]
    assert "unirider/evaluation/__main__.py" in package and not missing, f"missing from the wheel: {missing}"
    assert not [n for n in names if n.startswith(("training/", "tools/", "tests/"))]
    # The shipped agents travel as package data (unirider.agents loads them from an install).
    shipped = sorted(
        p.relative_to(ROOT / "envs").as_posix()
        for p in (ROOT / "envs" / "unirider" / "agents").rglob("*")
        if p.is_file() and "__pycache__" not in p.parts
    )
    assert "unirider/agents/ppo-ride/manifest.json" in shipped
    assert not [m for m in shipped if m not in names], "shipped agents' files missing from the wheel"


def test_the_native_module_does_not_link_libpython(wheel, tmp_path):
    """Built as an extension module (maturin sets PYO3_BUILD_EXTENSION_MODULE; no deprecated
    ``pyo3/extension-module`` feature): Python's symbols come from the interpreter."""
    readelf = shutil.which("readelf")
    if readelf is None or not sys.platform.startswith("linux"):
        pytest.skip("needs readelf on Linux")
    with zipfile.ZipFile(wheel) as z:
        name = next(n for n in z.namelist() if n.startswith("unirider/_core") and n.endswith(".so"))
        so = Path(z.extract(name, tmp_path))
    dynamic = run([readelf, "-d", so]).stdout
    assert "NEEDED" in dynamic and "libpython" not in dynamic, dynamic


#: Run in the fresh environment: every requirement of the installed wheel (no extra) is met.
REQUIREMENTS_MET = """
from importlib.metadata import requires, version
from pip._vendor.packaging.requirements import Requirement
for text in requires("unirider"):
    req = Requirement(text)
    if req.marker is None or req.marker.evaluate({"extra": ""}):
        assert req.specifier.contains(version(req.name), prereleases=True), f"{req} is not met: {version(req.name)}"
"""


def fresh_venv(python: str | Path, where: Path) -> Path:
    """A new virtual environment of ``python`` at ``where`` (without its own pip: this one's
    installs into it with ``pip --python``, which runs under that interpreter)."""
    run([python, "-m", "venv", "--without-pip", where], env=clean_env(), timeout=300)
    return where / "bin" / "python"


def pip_into(py: Path, *args: str | Path) -> None:
    run([sys.executable, "-m", "pip", "--python", py, "install", "-q", *args], env=clean_env())


def test_the_installed_wheel_evaluates_the_trim_lqr_outside_the_checkout(wheel, tmp_path):
    py = fresh_venv(sys.executable, tmp_path / "venv")
    env = clean_env()
    pip_into(py, "--no-deps", "--no-index", wheel)  # before the .pth: pip must see no other unirider
    # The tests' dependencies, after the fresh environment's own site-packages.
    site = run([py, "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"]).stdout.strip()
    deps = [p for p in sys.path if p.endswith("site-packages") and Path(p).is_dir()]
    Path(site, "test_dependencies.pth").write_text("\n".join(deps) + "\n")
    run([py, "-c", REQUIREMENTS_MET], env=env)
    work = tmp_path / "elsewhere"
    work.mkdir()
    where = json.loads(
        run(
            [
                py,
                "-c",
                "import json, unirider, importlib.util; print(json.dumps("
                "[unirider.__file__, importlib.util.find_spec('training') is not None]))",
            ],  # fmt: skip
            cwd=work,
            env=env,
        ).stdout
    )
    assert Path(where[0]).resolve().is_relative_to((tmp_path / "venv").resolve()) and where[1] is False
    out = work / "results"
    config = json.dumps({"time_limit": 0.5})
    argv = ["--policy", "lqr", "--policy", "zero", "--episodes", "3", "--config", config, "--out", out, "--no-progress"]
    run([py, "-m", "unirider.evaluation", *argv], cwd=work, env=env)
    summary = json.loads((out / "summary.json").read_text())
    assert (
        summary["lqr"]["episodes"] == 3 and summary["lqr"]["survival_rate"] == 1.0 and summary["zero"]["episodes"] == 3
    )
    assert (out / "episodes_lqr.csv").is_file() and (out / "summary.md").is_file()
    # The console entry points are installed too.
    run(
        [tmp_path / "venv" / "bin" / "unirider-compare", out, "--against", "lqr", "--out", work / "cmp", "--quiet"],
        cwd=work,
        env=env,
    )
    assert (work / "cmp" / "comparison.json").is_file()


def find_python(version: str) -> str | None:
    """A CPython ``version`` interpreter: under pyenv's versions folder, else on the PATH."""
    root = Path(os.environ.get("PYENV_ROOT", Path.home() / ".pyenv")) / "versions"
    candidates = [str(p) for p in sorted(root.glob(f"{version}*/bin/python{version}"), reverse=True)]
    if shutil.which(f"python{version}"):
        candidates.append(shutil.which(f"python{version}"))
    for exe in candidates:
        r = subprocess.run(
            [exe, "-c", "import sys; print('%d.%d' % sys.version_info[:2])"],
            capture_output=True,
            text=True,
            env=clean_env(),
            timeout=60,
        )
        if r.returncode == 0 and r.stdout.strip() == version:  # a shim without a selected version fails here
            return exe
    return None


@pytest.mark.parametrize("version", OTHER_PYTHONS)
def test_the_same_wheel_runs_on_newer_pythons(wheel, tmp_path, version):
    exe = find_python(version)
    if exe is None:
        pytest.skip(f"CPython {version} is not installed (looked under pyenv's versions folder and on the PATH)")
    py = fresh_venv(exe, tmp_path / "venv")
    env = clean_env()
    pip_into(py, "numpy>=1.26", "gymnasium>=1.0,<2")
    pip_into(py, "--no-deps", "--no-index", wheel)
    seen = json.loads(run([py, SMOKE, ROOT], cwd=tmp_path, env=env).stdout.strip().splitlines()[-1])
    assert seen["python"].startswith(version + ".") and seen["native"].endswith(".abi3.so")
    assert Path(seen["path"]).is_relative_to((tmp_path / "venv").resolve())
