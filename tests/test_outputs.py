"""Output folders (``unirider.evaluation.outputs``): the swap of a run folder cannot lose the
earlier run, whatever interrupts it, and one rule for every command's ``--out``."""

import os

import pytest
from unirider.evaluation import outputs
from unirider.evaluation.outputs import WHOLE, check_out, replace_folder, staged_run, write_files


def make_folder(path, **files):
    path.mkdir()
    for name, text in files.items():
        (path / name).write_text(text)
    return path


def contents(path):
    return {p.name: p.read_text() for p in sorted(path.iterdir()) if p.is_file()}


def interrupt_after(monkeypatch, calls):
    """``os.replace`` that does its rename, then raises ``KeyboardInterrupt`` after call number
    ``calls`` (1: right after the first rename of a swap, before the second)."""
    real, count = os.replace, [0]

    def replace(src, dst):
        real(src, dst)
        count[0] += 1
        if count[0] == calls:
            raise KeyboardInterrupt

    monkeypatch.setattr(outputs.os, "replace", replace)


def test_an_interrupt_between_the_two_renames_puts_the_old_run_back(tmp_path, monkeypatch):
    out = make_folder(tmp_path / "run", **{"model.zip": "old"})
    new = make_folder(tmp_path / "new", **{"model.zip": "new"})
    interrupt_after(monkeypatch, 1)
    with pytest.raises(KeyboardInterrupt):
        replace_folder(new, out)
    monkeypatch.undo()
    assert contents(out) == {"model.zip": "old"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["new", "run"]  # nothing left aside


def test_an_interrupt_after_the_second_rename_keeps_the_new_run(tmp_path, monkeypatch):
    out = make_folder(tmp_path / "run", **{"model.zip": "old"})
    new = make_folder(tmp_path / "new", **{"model.zip": "new"})
    interrupt_after(monkeypatch, 2)
    with pytest.raises(KeyboardInterrupt):
        replace_folder(new, out)
    monkeypatch.undo()
    assert contents(out) == {"model.zip": "new"} and sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_a_run_left_aside_by_a_killed_process_is_put_back_on_the_next_start(tmp_path):
    out = tmp_path / "run"
    make_folder(tmp_path / "run.old-abc123")
    make_folder(tmp_path / "run.old-abc123" / "run", **{"model.zip": "old"})
    with pytest.raises(FileExistsError, match="--overwrite"):
        check_out(out, False, WHOLE)
    assert contents(out) == {"model.zip": "old"} and sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_a_staged_run_is_closed_by_its_manifest_and_an_interrupt_leaves_nothing(tmp_path):
    out = tmp_path / "run"
    with staged_run(out, overwrite=False) as work:
        (work / "model.zip").write_text("m")
    assert sorted(p.name for p in out.iterdir()) == ["manifest.json", "model.zip"]
    with pytest.raises(KeyboardInterrupt):
        with staged_run(out, overwrite=True) as work:
            (work / "model.zip").write_text("half")
            raise KeyboardInterrupt
    assert contents(out)["model.zip"] == "m" and sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_one_rule_for_every_out(tmp_path):
    """An earlier output is refused unless overwrite, then replaced; other files are left alone."""
    owned = ("summary.json", "episodes_*.csv")
    out = make_folder(tmp_path / "out", **{"notes.txt": "mine", "episodes_old.csv": "1\n"})
    with pytest.raises(FileExistsError, match="episodes_old.csv.*--overwrite"):
        write_files(out, {"summary.json": "{}\n"}, False, owned)
    assert contents(out) == {"episodes_old.csv": "1\n", "notes.txt": "mine"}
    write_files(out, {"summary.json": "{}\n", "episodes_new.csv": "2\n"}, True, owned)
    assert contents(out) == {"episodes_new.csv": "2\n", "notes.txt": "mine", "summary.json": "{}\n"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    with pytest.raises(FileExistsError, match="not a folder"):
        check_out(out / "notes.txt", True, owned)


def test_the_benchmark_refuses_to_overwrite_an_earlier_run(tmp_path, capsys):
    from tools import benchmark

    earlier = tmp_path / "benchmark.json"
    earlier.write_text('{"runs": []}')
    with pytest.raises(SystemExit):
        benchmark.parse_args(["--json", str(earlier)])
    assert "earlier run" in capsys.readouterr().err and earlier.read_text() == '{"runs": []}'
    assert benchmark.parse_args(["--json", str(earlier), "--overwrite"]).overwrite
    assert benchmark.parse_args(["--json", str(tmp_path / "new.json")]).json == tmp_path / "new.json"
