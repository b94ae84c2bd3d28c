"""CONTRIBUTING.md's Layout follows the tree, read at test time: every module folder of both
languages (``MODULE_ROOTS``: the crates' sources, the package, the recipes and the studies) has
its line, every module file of a folder is named on its line, and every name on a line is a
file or folder that exists. A line is ``folder/  what it is: name (what it holds), name, …``:
a module by its name without the suffix, another file with it, a subfolder with its ``/``."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
GUIDE = ROOT / "CONTRIBUTING.md"

#: Where the modules live, and their suffix.
MODULE_ROOTS = {
    "rust/unirider/src": ".rs",
    "rust/unirider-py/src": ".rs",
    "envs/unirider": ".py",
    "training": ".py",
    "tools": ".py",
}
#: A name on a line: a module, a file with its suffix, or a folder with its slash.
NAME = re.compile(r"^[\w.-]+/?$")


def layout_block(text: str) -> str:
    """The fenced block of the ``## Layout`` section."""
    section = text.split("\n## Layout\n", 1)[1].split("\n## ", 1)[0]
    match = re.search(r"^```[^\n]*\n(.*?)^```", section, re.M | re.S)
    assert match, "CONTRIBUTING.md: the Layout section has no fenced block"
    return match.group(1)


def entries(block: str) -> dict[str, str]:
    """Path → the rest of its line and its continuation lines (those that start indented)."""
    out: dict[str, str] = {}
    path = None
    for line in block.splitlines():
        if not line.strip():
            continue
        if not line[0].isspace():
            path, _, rest = line.partition(" ")
            assert path not in out, f"CONTRIBUTING.md: {path} has two lines"
            out[path] = rest
        else:
            assert path is not None, f"CONTRIBUTING.md: an indented line before any path: {line!r}"
            out[path] += " " + line
    return out


def without_parentheses(text: str) -> str:
    while True:
        stripped = re.sub(r"\([^()]*\)", "", text)
        if stripped == text:
            return text
        text = stripped


def listed(text: str) -> list[str]:
    """The names of an entry: after its description's colon, outside any parentheses."""
    names = without_parentheses(text)
    names = names.split(":", 1)[1] if ":" in names else names
    out = [n.strip() for n in names.split(",")]
    bad = [n for n in out if not NAME.match(n)]
    assert not bad, f"CONTRIBUTING.md: cannot read {bad} as names (a name, then its doc in parentheses)"
    return out


def module_root(folder: str) -> str | None:
    """The module root ``folder`` lies in (None: not a module folder)."""
    folder = folder.rstrip("/")
    return next((r for r in MODULE_ROOTS if folder == r or folder.startswith(r + "/")), None)


def module_folders() -> dict[str, set[str]]:
    """``folder/`` → the names of its module files, for every folder of a module root that
    holds one (read from the tree now, so a new file or folder fails until it has its name)."""
    out: dict[str, set[str]] = {}
    for root, suffix in MODULE_ROOTS.items():
        for path in sorted((ROOT / root).rglob(f"*{suffix}")):
            rel = path.relative_to(ROOT)
            if any(part.startswith((".", "__pycache__")) for part in rel.parts):
                continue
            out.setdefault(rel.parent.as_posix() + "/", set()).add(path.stem)
    return out


def layout() -> dict[str, str]:
    return entries(layout_block(GUIDE.read_text(encoding="utf-8")))


def checked() -> dict[str, list[str]]:
    """The Layout's lines of module folders, as their names."""
    return {path: listed(text) for path, text in layout().items() if module_root(path)}


def test_every_module_folder_has_its_line():
    missing = sorted(set(module_folders()) - set(checked()))
    assert not missing, f"CONTRIBUTING.md's Layout has no line for {missing}"


@pytest.mark.parametrize("folder", sorted(module_folders()))
def test_the_layout_names_every_module_of_its_folder(folder):
    names = checked().get(folder, [])
    missing = sorted(module_folders()[folder] - set(names))
    assert not missing, f"CONTRIBUTING.md's Layout, {folder}: no {missing}"
    twice = sorted({n for n in names if names.count(n) > 1})
    assert not twice, f"CONTRIBUTING.md's Layout, {folder}: {twice} named twice"


def test_every_name_of_the_layout_is_in_the_tree():
    absent = []
    for folder, names in checked().items():
        suffix = MODULE_ROOTS[module_root(folder)]
        if not (ROOT / folder).is_dir():
            absent.append(folder)
            continue
        for name in names:
            path = ROOT / folder / (name if name.endswith("/") or "." in name else name + suffix)
            if not (path.is_dir() if name.endswith("/") else path.is_file()):
                absent.append(f"{folder}{name}")
    assert not absent, f"CONTRIBUTING.md's Layout names what the tree does not have: {absent}"


def test_the_layout_reader_reads_what_it_should():
    block = (
        "Cargo.toml   workspace: two crates\n"
        "tools/       studies: __init__, benchmark (a table: N, threads), c_reference/,\n"
        "             soak (memory (RSS) over time), reference.c\n"
    )
    assert listed(entries(block)["tools/"]) == ["__init__", "benchmark", "c_reference/", "soak", "reference.c"]
    assert module_root("tools/c_reference/") == "tools" and module_root("rust/unirider/tests/") is None
    with pytest.raises(AssertionError, match="cannot read"):
        listed("studies: benchmark and soak")
