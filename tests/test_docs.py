"""The README and docs/ stand on their own, and the docs' tables follow the code.

Links: every markdown link in README.md and docs/*.md — inline ``[text](target)``, images,
reference definitions ``[id]: target`` and ``<…>`` autolinks — must point to a file or folder
inside this repository that exists and that git does not ignore (a generated file would be
missing from a fresh clone). Absolute paths, ``../`` that climbs out of the repository and URLs
of any scheme are refused: the README has no web links, and the rule is that the documentation
links only into the repository, so the paper is cited by its reference, not by a URL. Bare
``http(s)://`` text is refused as well (GitHub would turn it into a link). ``#anchor`` links
must name a heading of their target file. Code spans that spell a path out of the
repository (``../…`` escaping it, or an absolute path) count as links too.

Tables: the info-field table of docs/environment.md (between the ``info-fields`` markers) lists
exactly ``unirider._core.Batch.info_names``, in order, with each field's dtype as the Gymnasium
forms deliver it; the termination table lists ``Batch.termination_names`` by code; the
observation table covers every observation index once, in order; the configuration table names
exactly the fields of the effective configuration.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
DOC_FILES = [ROOT / "README.md", ROOT / "CONTRIBUTING.md", *sorted(DOCS.glob("*.md"))]
EXPECTED_DOCS = (
    "model.md",
    "controllers.md",
    "environment.md",
    "results.md",
    "bodies.md",
    "performance.md",
    "cluster.md",
    "viewer.md",
)

#: The command lines the docs quote: ``python -m MODULE`` of this project, and its console scripts.
MODULE_COMMAND = re.compile(r"(?:\bpython3?|/bin/python)\s+-m\s+(?P<module>(?:unirider|training|tools)(?:\.\w+)*)")
SCRIPT_COMMAND = re.compile(r"(?<![\w/.-])(?P<script>unirider-(?!py\b)[a-z]+)\b")  # (unirider-py: the binding crate)

FENCE = re.compile(r"^ {0,3}(```|~~~).*?^ {0,3}\1[^\n]*$", re.M | re.S)
CODE_SPAN = re.compile(r"(`+)(.+?)\1", re.S)
INLINE_LINK = re.compile(
    r"!?\[(?P<text>(?:[^\[\]]|\[[^\[\]]*\])*)\]\(\s*(?P<target><[^>]*>|[^)\s]*)(?:\s+(?:\"[^\"]*\"|'[^']*'|\([^)]*\)))?\s*\)"
)
REFERENCE_DEF = re.compile(r"^ {0,3}\[[^\]]+\]:\s*(?P<target><[^>]*>|\S+)", re.M)
AUTOLINK = re.compile(r"<(?P<target>[A-Za-z][A-Za-z0-9+.-]*:[^>\s]*)>")
BARE_URL = re.compile(r"\bhttps?://\S+")
SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*:")
PATHLIKE_CODE = re.compile(r"^(?:\.\./|/[A-Za-z~])\S*/\S*$")


def _without_code(text: str) -> str:
    """The prose of a markdown file: fenced blocks and code spans blanked (line numbers kept)."""
    text = FENCE.sub(lambda m: "\n" * m.group(0).count("\n"), text)
    return CODE_SPAN.sub(lambda m: " " * len(m.group(0)), text)


def _code_spans(text: str) -> list[str]:
    text = FENCE.sub("", text)
    return [m.group(2).strip() for m in CODE_SPAN.finditer(text)]


def _links(text: str) -> list[str]:
    prose = _without_code(text)
    targets = [m.group("target") for m in INLINE_LINK.finditer(prose)]
    targets += [m.group("target") for m in REFERENCE_DEF.finditer(prose)]
    targets += [m.group("target") for m in AUTOLINK.finditer(prose)]
    return [t[1:-1] if t.startswith("<") and t.endswith(">") else t for t in targets]


def _slug(heading: str) -> str:
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", heading)  # a link's text only
    text = re.sub(r"[^\w\- ]", "", text.strip().lower())
    return text.replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    seen: dict[str, int] = {}
    anchors = set()
    for line in FENCE.sub("", path.read_text(encoding="utf-8")).splitlines():
        m = re.match(r"^ {0,3}#{1,6}\s+(.*?)\s*#*\s*$", line)
        if not m:
            continue
        slug = _slug(m.group(1))
        n = seen.get(slug, 0)
        anchors.add(slug if n == 0 else f"{slug}-{n}")
        seen[slug] = n + 1
    return anchors


def _git_ignored(path: Path) -> bool:
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        return False
    r = subprocess.run(["git", "check-ignore", "-q", str(path)], cwd=ROOT, capture_output=True)
    return r.returncode == 0


def _config_reference_pending(path: Path) -> bool:
    """docs/config.md is generated from the core's declaration of the configuration
    (``unirider._core.CONFIG_FIELDS``): a link to it may wait for that declaration, no longer."""
    import unirider._core as core

    return path == DOCS / "config.md" and not path.exists() and not hasattr(core, "CONFIG_FIELDS")


def _problem(source: Path, target: str) -> str | None:
    """Why `target`, linked from `source`, is not a link into the repository (None if it is)."""
    if not target:
        return "empty link target"
    if SCHEME.match(target):
        return "a URL: the documentation links only to files inside the repository"
    path_part, _, anchor = target.partition("#")
    path_part = path_part.split("?", 1)[0]
    if not path_part:
        if anchor not in _anchors(source):
            return f"no heading #{anchor} in {source.name}"
        return None
    if path_part.startswith(("/", "~", "\\")):
        return "an absolute path"
    resolved = (source.parent / path_part).resolve()
    try:
        resolved.relative_to(ROOT)
    except ValueError:
        return "it leaves the repository"
    if not resolved.exists():
        return None if _config_reference_pending(resolved) else "no such file in the repository"
    if _git_ignored(resolved):
        return "the file is ignored by git (missing from a fresh clone)"
    if anchor and resolved.suffix == ".md" and anchor not in _anchors(resolved):
        return f"no heading #{anchor} in {path_part}"
    return None


def test_the_docs_exist() -> None:
    for name in EXPECTED_DOCS:
        assert (DOCS / name).is_file(), f"docs/{name} is missing"


@pytest.mark.parametrize("path", DOC_FILES, ids=[str(p.relative_to(ROOT)) for p in DOC_FILES])
def test_links_stay_inside_the_repository(path: Path) -> None:
    text = path.read_text(encoding="utf-8")
    bad = []
    for target in _links(text):
        why = _problem(path, target)
        if why:
            bad.append(f"({target}): {why}")
    for url in BARE_URL.findall(_without_code(text)):
        bad.append(f"{url}: a bare URL: the documentation links only to files inside the repository")
    for span in _code_spans(text):
        if PATHLIKE_CODE.match(span):
            why = _problem(path, span)
            if why in ("an absolute path", "it leaves the repository"):
                bad.append(
                    f"`{span}`: a path that {'is absolute' if why.startswith('an') else 'leaves the repository'}"
                )
    assert not bad, f"{path.relative_to(ROOT)}:\n  " + "\n  ".join(bad)


def test_the_link_checker_catches_what_it_should() -> None:
    source = ROOT / "README.md"
    assert _problem(source, "docs/model.md") is None
    assert _problem(source, "../shared/spec/MODEL.md") == "it leaves the repository"
    assert _problem(source, "/work/shared/spec/MODEL.md") == "an absolute path"
    assert _problem(source, "https://example.org/paper.pdf") is not None
    assert _problem(source, "docs/no-such-file.md") == "no such file in the repository"
    assert _problem(DOCS / "model.md", "../README.md") is None
    assert _problem(DOCS / "model.md", "../../README.md") == "it leaves the repository"
    assert _links('[a](x.md) `[b](y.md)` ![c](img.png "t")\n```\n[d](z.md)\n```\n[e]: <w.md>\n') == [
        "x.md",
        "img.png",
        "w.md",
    ]
    assert _slug("Pedal forces and the pedal rules") == "pedal-forces-and-the-pedal-rules"
    assert _slug("The environment: `unirider/IwaseAstrom-v0`") == "the-environment-unirideriwaseastrom-v0"


def test_the_readme_is_a_front_page() -> None:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(text.splitlines()) < 100, (
        "README.md is a front page of under a hundred lines: the manual belongs in docs/"
    )
    assert (ROOT / "CONTRIBUTING.md").resolve() in {(ROOT / t.partition("#")[0]).resolve() for t in _links(text)}


def _readme_commands() -> list[str]:
    """The command lines of the README's first bash block: the main job, then the test command."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = re.search(r"```bash\n(.*?)```", text, re.S).group(1)
    return [line for line in block.splitlines() if line.strip() and not line.lstrip().startswith("#")]


#: The lint gates of the test command, in the order they run (the quick ones first).
LINTERS = (
    "cargo fmt --all -- --check",
    ".venv/bin/ruff format --check .",
    ".venv/bin/ruff check .",
    "cargo clippy --workspace --all-targets --release -- -D warnings",
)


def test_ci_runs_the_readmes_test_command_linters_first() -> None:
    """``.ci/run`` runs the README's test command as it is written, and that command lints
    both languages before any suite runs (a lint failure fails fast)."""
    commands = _readme_commands()
    assert len(commands) == 2, f"README.md's first bash block: the main job and the test command, got {commands}"
    test = commands[1]
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8").splitlines()
    assert test in ci, f".ci/run does not run the README's test command:\n  {test}"
    steps = [step.strip() for step in test.split("&&")]
    assert all(gate in steps for gate in LINTERS), f"the test command lacks {[g for g in LINTERS if g not in steps]}"
    gates = [steps.index(gate) for gate in LINTERS]
    assert gates == sorted(gates), f"the linters run out of order: {steps}"
    suites = [i for i, step in enumerate(steps) if step.startswith(("cargo test", ".venv/bin/python -m pytest"))]
    assert suites and max(gates) < min(suites), f"a test suite runs before a linter: {steps}"


def _quoted_commands() -> tuple[set[str], set[str]]:
    """(modules, console scripts) of every command quoted in the README, CONTRIBUTING.md and docs/."""
    modules: set[str] = set()
    scripts: set[str] = set()
    for path in DOC_FILES:
        text = path.read_text(encoding="utf-8")
        modules |= {m.group("module") for m in MODULE_COMMAND.finditer(text)}
        scripts |= {m.group("script") for m in SCRIPT_COMMAND.finditer(text)}
    return modules, scripts


def _console_scripts() -> dict[str, str]:
    import tomllib

    return tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]


HELP_RUNNER = """
import contextlib, importlib, io, runpy, sys, warnings
warnings.simplefilter("ignore")
failed = []
for kind, name, target in [tuple(a.split("=", 2)) for a in sys.argv[1:]]:
    out = io.StringIO()
    sys.argv = [name, "--help"]
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
            if kind == "module":
                runpy.run_module(name, run_name="__main__", alter_sys=True)
            else:
                module, _, func = target.partition(":")
                sys.exit(getattr(importlib.import_module(module), func)())
        code = "returned without exiting"
    except SystemExit as e:
        code = e.code
    except BaseException as e:
        code = f"{type(e).__name__}: {e}"
    if code not in (0, None) or "usage:" not in out.getvalue():
        failed.append(f"{name} --help: {code}; {out.getvalue()[-300:]!r}")
print("\\n".join(failed))
"""


def test_every_quoted_command_runs() -> None:
    """Every ``python -m MODULE`` of this project and every ``unirider-*`` script quoted in the
    docs answers ``--help`` (the scripts through their entry points in pyproject.toml)."""
    modules, scripts = _quoted_commands()
    entry_points = _console_scripts()
    unknown = sorted(scripts - set(entry_points))
    assert not unknown, f"the docs quote console scripts that pyproject.toml does not declare: {unknown}"
    assert {"unirider.evaluation", "training.main", "training.train", "tools.benchmark"} <= modules
    args = [f"module={m}=" for m in sorted(modules)] + [f"script={s}={entry_points[s]}" for s in sorted(scripts)]
    r = subprocess.run(
        [sys.executable, "-c", HELP_RUNNER, *args], cwd=ROOT, capture_output=True, text=True, timeout=600
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert not r.stdout.strip(), "commands quoted in the docs that do not run:\n" + r.stdout


def test_the_command_finder_sees_what_it_should() -> None:
    text = (
        "`python -m unirider.evaluation --policy trim_lqr` and .venv/bin/python -m training.main; python -m pytest; "
        "unirider-rllib --x, runs/unirider-x"
    )
    assert {m.group("module") for m in MODULE_COMMAND.finditer(text)} == {"unirider.evaluation", "training.main"}
    assert {m.group("script") for m in SCRIPT_COMMAND.finditer(text)} == {"unirider-rllib"}


def test_the_readme_example_runs() -> None:
    """The README's first Python block (the four-line example), with a short evaluation."""
    pytest.importorskip("stable_baselines3")
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    assert "gym.make(" in code and "gym.make_vec(" in code and "make_vec_env(" in code and "evaluate(" in code
    code = code.replace(
        'evaluate(["trim_lqr", "mpc"], task="ride", episodes=20, out=None)',
        'evaluate(["trim_lqr", "mpc"], task="ride", episodes=2, out=None, config={"time_limit": 0.2}, progress=False)',
    )
    namespace: dict = {}
    exec(compile(code, "README.md", "exec"), namespace)
    assert set(namespace["summary"]) == {"trim_lqr", "mpc"}


def test_the_readme_points_to_every_doc() -> None:
    readme = ROOT / "README.md"
    linked = {(readme.parent / t.partition("#")[0]).resolve() for t in _links(readme.read_text(encoding="utf-8"))}
    missing = [p.name for p in sorted(DOCS.glob("*.md")) if p.resolve() not in linked]
    assert not missing, f"README.md does not link to docs/{missing}"


# --- tables that follow the code ---------------------------------------------------------------


def _table(path: Path, marker: str) -> list[list[str]]:
    """The body rows of the markdown table between <!-- marker:begin --> and <!-- marker:end -->."""
    text = path.read_text(encoding="utf-8")
    begin, end = f"<!-- {marker}:begin -->", f"<!-- {marker}:end -->"
    assert text.count(begin) == 1 and text.count(end) == 1, f"{path.name}: need one {begin} … {end}"
    block = text.split(begin, 1)[1].split(end, 1)[0]
    rows = [line.strip() for line in block.strip().splitlines() if line.strip()]
    assert all(r.startswith("|") and r.endswith("|") for r in rows), f"{marker}: only a table between the markers"
    cells = [[c.strip() for c in r[1:-1].split("|")] for r in rows]
    assert len(cells) >= 2 and all(set(c) <= set("-: ") for c in cells[1]), f"{marker}: no table header"
    return cells[2:]


def _name(cell: str) -> str:
    return cell.strip().strip("`")


@pytest.fixture(scope="module")
def batch():
    from unirider._core import Batch

    return Batch(1, "balance", seed=0, num_threads=1)


def test_info_table_lists_exactly_the_info_names_in_order(batch) -> None:
    from unirider._core import Batch

    rows = _table(DOCS / "environment.md", "info-fields")
    assert all(len(r) == 4 for r in rows), "info-fields: rows must be | name | dtype | unit | meaning |"
    assert [_name(r[0]) for r in rows] == list(Batch.info_names)
    assert all(r[2] and r[3] for r in rows), "info-fields: every field needs a unit and a meaning"


def test_info_table_dtypes_are_what_the_gymnasium_forms_deliver(batch) -> None:
    from unirider.env import info_arrays

    batch.reset(seed=0)
    arrays = info_arrays(batch.info)
    rows = _table(DOCS / "environment.md", "info-fields")
    wrong = {
        _name(r[0]): (r[1], str(arrays[_name(r[0])].dtype)) for r in rows if np.dtype(r[1]) != arrays[_name(r[0])].dtype
    }
    assert not wrong, f"info-fields: (documented, delivered) dtypes differ: {wrong}"


def test_termination_table_lists_the_codes_in_order() -> None:
    from unirider._core import Batch

    rows = _table(DOCS / "environment.md", "termination")
    assert [(int(r[0]), _name(r[1])) for r in rows] == list(enumerate(Batch.termination_names))


def test_observation_table_covers_every_index_in_order(batch) -> None:
    rows = _table(DOCS / "environment.md", "observation")
    indices = []
    for r in rows:
        indices += [int(i) for i in re.split(r"[,\s]+", r[0].strip()) if i]
    low, _ = batch.observation_bounds()
    assert indices == list(range(len(low)))


def test_config_table_names_exactly_the_configuration_fields(batch) -> None:
    rows = _table(DOCS / "environment.md", "config-fields")
    documented = [_name(r[0]) for r in rows]
    assert len(documented) == len(set(documented)), "config-fields: a field is listed twice"
    assert set(documented) == set(batch.config), (
        f"config-fields: undocumented {sorted(set(batch.config) - set(documented))}, "
        f"unknown {sorted(set(documented) - set(batch.config))}"
    )


def test_the_tables_the_core_declares_are_generated_from_its_schema() -> None:
    """docs/environment.md's info and episode tables, docs/config.md and the stub's ``_Config``
    are the core's declarations (python -m tools.doc_tables)."""
    from tools import doc_tables

    assert doc_tables.main(["--check"]) == 0, "run python -m tools.doc_tables"


def _cross_field_rules() -> list:
    from tools.doc_tables import CROSS_FIELD_RULES

    return list(CROSS_FIELD_RULES)


@pytest.mark.parametrize(("rule", "task", "config", "words"), _cross_field_rules(), ids=lambda v: str(v)[:40])
def test_every_cross_field_rule_of_docs_config_is_enforced(rule, task, config, words):
    """Each rule docs/config.md lists (``tools.doc_tables.CROSS_FIELD_RULES``) is refused on its
    example with a message naming its fields, and is in the page."""
    from unirider._core import Batch

    with pytest.raises(ValueError) as e:
        Batch(1, task, seed=0, config=config)
    assert all(w in str(e.value) for w in words), str(e.value)
    assert f"- {rule}" in (ROOT / "docs" / "config.md").read_text(encoding="utf-8")
