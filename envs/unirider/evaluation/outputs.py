"""Every file the commands write: strict JSON text, files written atomically, output folders
filled as a whole, and the manifest of a run folder.

One rule for every command's ``--out`` (``check_out``): an ``--out`` that already holds what the
command writes (its ``owned`` names, glob patterns; ``WHOLE``: everything, for a run folder) is
refused unless ``overwrite``; the new files are written into a folder beside it first and moved
in only once complete (``write_files``, ``staged_run``), so a failed or interrupted command leaves
the earlier output as it was; with ``overwrite`` what the earlier output wrote is replaced, and
anything else in ``--out`` is left alone.

A destination is held for the whole run (``claim_out``, ``locked``): a second command on the
same ``--out`` while the first runs is refused (``OutInUseError``) instead of both reporting
success and one's files being moved aside by the other. The lock is ``flock`` on a file beside
the destination (``lock_path``), released when the run ends or its process dies, and removed
by the run that held it. Folders moved into place are created with the user's umask, as
``mkdir`` would create them.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import math
import os
import re
import secrets
import shutil
import socket
import threading
import time
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

#: ``owned`` of an output that is the whole folder (a training run).
WHOLE = ("*",)

#: The file a run folder is closed with: the sha256 of every other file in it.
MANIFEST = "manifest.json"

try:
    import fcntl
except ImportError:  # Windows: a byte-range lock on the lock file instead of flock
    fcntl = None  # type: ignore[assignment]
    import msvcrt


def safe_name(name: str) -> str:
    """A policy name as part of a file name (``episodes_<name>.csv``)."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)


def jsonable(x: Any) -> Any:
    """NaN/inf → None, numpy scalars → Python, recursively (strict JSON)."""
    if isinstance(x, dict):
        return {k: jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def json_text(obj: Any) -> str:
    """Strict, indented JSON (NaN → null) with a final newline."""
    return json.dumps(jsonable(obj), indent=2, allow_nan=False) + "\n"


def write_text(path: Path, text: str) -> None:
    """Writes ``text`` to ``path`` through a temporary file and ``os.replace`` (never half a file)."""
    _write_whole(Path(path), lambda tmp: tmp.write_text(text))


def write_bytes(path: Path, data: bytes) -> None:
    """Writes ``data`` to ``path`` as ``write_text`` writes text (a figure's PNG, say)."""
    _write_whole(Path(path), lambda tmp: tmp.write_bytes(data))


def png_bytes(fig: Any, dpi: float | None = None) -> bytes:
    """A matplotlib figure as PNG bytes; the figure is closed."""
    import matplotlib.pyplot as plt  # only where a figure exists, so matplotlib is loaded already

    png = io.BytesIO()
    fig.savefig(png, format="png", dpi=dpi)
    plt.close(fig)
    return png.getvalue()


def _write_whole(path: Path, write: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_json(path: Path, obj: Any) -> None:
    write_text(path, json_text(obj))


# --------------------------------------------------------------------------------------------
# Output folders
# --------------------------------------------------------------------------------------------


def new_folder(parent: Path, prefix: str) -> Path:
    """A new empty folder ``parent/<prefix><random>``, with the permissions ``mkdir`` gives
    under the user's umask (``tempfile.mkdtemp``'s are 0700, and a folder renamed into place
    keeps them: nobody else could read the results)."""
    parent.mkdir(parents=True, exist_ok=True)
    while True:
        path = parent / f"{prefix}{secrets.token_hex(4)}"
        try:
            path.mkdir()
        except FileExistsError:
            continue
        return path


def staging_folder(out: Path) -> Path:
    """A new empty folder beside ``out`` (same file system, so it can be renamed onto it)."""
    return new_folder(out.parent, f"{out.name}.tmp-")


# --------------------------------------------------------------------------------------------
# Holding a destination for a run
# --------------------------------------------------------------------------------------------


class OutInUseError(FileExistsError):
    """Another run holds the destination (``locked``)."""


def lock_path(out: Path) -> Path:
    """The lock file of the destination ``out``: beside it (``.<name>.lock``), so that moving a
    folder onto ``out`` never moves the lock."""
    return out.parent / f".{out.name}.lock"


#: The locks this process holds: (lock file, thread) → depth, so that a command's steps (a
#: claim, then ``write_files`` on the same ``out``) nest. Another thread takes its own
#: ``flock``, which the first one's refuses as another process's would.
_HELD: dict[tuple[str, int], int] = {}


def _holder(path: Path) -> str:
    with contextlib.suppress(OSError, UnicodeDecodeError):
        text = path.read_text().strip()
        if text:
            return text
    return "another process"


def _try_lock(fd: int) -> bool:
    try:
        if fcntl is not None:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        else:
            msvcrt.locking(fd, msvcrt.LK_NBLCK, 1)
    except OSError:  # BlockingIOError (flock), PermissionError (msvcrt)
        return False
    return True


def _acquire(path: Path, out: Path) -> int:
    """An open descriptor of ``path`` holding its lock; ``OutInUseError`` if another holds it."""
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
        if not _try_lock(fd):
            os.close(fd)
            raise OutInUseError(
                f"--out {out} is in use by another run ({_holder(path)}, lock {path}): wait for it to end "
                "or choose another --out"
            )
        # Its last holder removes the file as it ends: if that happened between the open and
        # the lock, this lock is on a file nobody else will open; take the new one.
        try:
            current = os.stat(path)
        except FileNotFoundError:
            current = None
        if current is not None and os.path.samestat(os.fstat(fd), current):
            break
        os.close(fd)
    os.ftruncate(fd, 0)
    stamp = time.strftime("%Y-%m-%d %H:%M:%S")
    os.write(fd, f"pid {os.getpid()} on {socket.gethostname()} since {stamp}\n".encode())
    return fd


def _release(path: Path, fd: int) -> None:
    if fcntl is not None:  # removed while still held, so that no one locks a file being removed
        with contextlib.suppress(OSError):
            os.unlink(path)
    os.close(fd)


@contextlib.contextmanager
def locked(out: Path) -> Iterator[None]:
    """Holds the destination ``out`` (a folder or a file) for the block: a second run on it
    meanwhile, in this process or another, gets ``OutInUseError`` naming the holder. The lock
    goes with the process if it dies (``flock``), so a killed run never leaves ``out`` locked;
    a run's steps that take it again on the same thread nest."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    path = lock_path(out.parent.resolve() / out.name)
    key = (str(path), threading.get_ident())
    if key in _HELD:
        _HELD[key] += 1
        try:
            yield
        finally:
            _HELD[key] -= 1
        return
    fd = _acquire(path, out)
    _HELD[key] = 1
    try:
        yield
    finally:
        del _HELD[key]
        _release(path, fd)


@contextlib.contextmanager
def claim_out(out: Path, overwrite: bool, owned: Sequence[str]) -> Iterator[Path]:
    """Holds ``out`` for the block (``locked``) and applies the rule of every ``--out``
    (``check_out``) once it is held: what a command wraps its whole run in, so that the second
    of two runs on one ``--out`` is refused before it does any work."""
    out = Path(out)
    with locked(out):
        check_out(out, overwrite, owned)
        yield out


def previous_output(out: Path, owned: Sequence[str]) -> list[Path]:
    """What an earlier command wrote into ``out``: its entries matching ``owned`` (none if
    ``out`` is missing)."""
    if not out.is_dir():
        return []
    return sorted({p for pattern in owned for p in out.glob(pattern)})


def check_out(out: Path, overwrite: bool, owned: Sequence[str]) -> None:
    """The rule of every ``--out`` (module doc): refuses a file, or a folder holding an earlier
    output (``owned``) unless ``overwrite`` (``FileExistsError``). Puts back an earlier run
    that an interrupted replacement left aside (``recover``)."""
    out = Path(out)
    recover(out)
    if out.exists() and not out.is_dir():
        raise FileExistsError(f"--out {out} exists and is not a folder: choose another --out")
    found = previous_output(out, owned)
    if found and not overwrite:
        if tuple(owned) == WHOLE:
            what = (
                "exists and is not empty (an earlier run?): pass --overwrite to replace it once the new run completes"
            )
        else:
            names = ", ".join(p.name for p in found[:3]) + (", …" if len(found) > 3 else "")
            what = f"already holds an earlier output ({names}): pass --overwrite to replace it"
        raise FileExistsError(f"--out {out} {what}, or choose another --out")


@contextlib.contextmanager
def staged_files(out: Path, overwrite: bool, owned: Sequence[str]) -> Iterator[Path]:
    """Yields an empty folder beside ``out`` to write a command's files into; when the block
    completes, they are moved into ``out`` together (``move_in``). Nothing in ``out`` changes
    if the block fails; an earlier output (``owned``) is refused unless ``overwrite``; ``out``
    is held for the block (``locked``)."""
    out = Path(out)
    with locked(out):
        check_out(out, overwrite, owned)
        stage = staging_folder(out)
        try:
            yield stage
            move_in(stage, out, owned)
        finally:
            shutil.rmtree(stage, ignore_errors=True)


def write_files(out: Path, files: Mapping[str, str | bytes], overwrite: bool, owned: Sequence[str]) -> None:
    """Writes ``files`` (name → text or bytes) into ``out`` as one step (``staged_files``)."""
    with staged_files(out, overwrite, owned) as stage:
        write_into(stage, files)


def write_into(folder: Path, files: Mapping[str, str | bytes]) -> None:
    """Writes ``files`` (name → text or bytes) into ``folder`` (a staging folder: the files
    are not yet where they will be read)."""
    for name, data in files.items():
        if isinstance(data, bytes):
            (folder / name).write_bytes(data)
        else:
            (folder / name).write_text(data, newline="" if name.endswith(".csv") else None)


def move_in(stage: Path, out: Path, owned: Sequence[str]) -> None:
    """Moves every entry of ``stage`` into ``out`` (``stage`` itself where ``out`` is missing),
    the earlier output (``owned``) moved aside first and put back if that fails."""
    if not out.exists():
        os.replace(stage, out)
        return
    aside = stage / ".previous"
    aside.mkdir()
    old = previous_output(out, owned)
    names = sorted(p.name for p in stage.iterdir() if p != aside)
    moved_in: list[str] = []
    try:
        for path in old:
            os.replace(path, aside / path.name)
        for name in names:
            os.replace(stage / name, out / name)
            moved_in.append(name)
    except BaseException:
        for name in moved_in:
            os.replace(out / name, stage / name)
        for path in old:
            if (aside / path.name).exists():
                os.replace(aside / path.name, path)
        raise


def _aside_folders(out: Path) -> list[Path]:
    return sorted(out.parent.glob(f"{glob_escape(out.name)}.old-*")) if out.parent.is_dir() else []


def glob_escape(name: str) -> str:
    return re.sub(r"([*?\[])", r"[\1]", name)


def recover(out: Path) -> bool:
    """Puts back the earlier folder that an interrupted ``replace_folder`` left aside in
    ``out.old-*/`` while ``out`` is missing; True if it did. (A later start of any command on
    ``out`` calls it, through ``check_out``.)"""
    out = Path(out)
    for aside in reversed(_aside_folders(out)):
        kept = aside / out.name
        if not out.exists() and kept.exists():
            os.replace(kept, out)
            with contextlib.suppress(OSError):
                aside.rmdir()
            return True
    return False


def replace_folder(new: Path, out: Path) -> None:
    """Puts the folder ``new`` at ``out``; an existing ``out`` is removed only once ``new`` is
    there. Whatever interrupts the swap (an error, ``KeyboardInterrupt`` between the two
    renames), ``out`` is the earlier folder or the new one, never missing: the earlier one is
    put back here, or on the next ``check_out`` of ``out`` if the process died."""
    if not out.exists():
        os.replace(new, out)
        return
    aside = new_folder(out.parent, f"{out.name}.old-")
    kept = aside / out.name
    try:
        os.replace(out, kept)
        os.replace(new, out)
    finally:
        # Decided by what is on disk, not by which rename returned: an interrupt may land
        # between a rename and the next statement.
        if not out.exists() and kept.exists():
            os.replace(kept, out)
        if out.exists():
            shutil.rmtree(aside, ignore_errors=True)


@contextlib.contextmanager
def staged_run(out: Path, overwrite: bool) -> Iterator[Path]:
    """A run folder written as a whole: yields an empty folder beside ``out`` to write the run
    into; when the block completes, closes it with ``manifest.json`` and puts it at ``out``
    (``replace_folder``). On any failure or interrupt the new folder is removed and an earlier
    run at ``out`` is left as it was. ``out`` holding a run is refused unless ``overwrite``,
    before the block and again at the end (a run of an older version, which took no lock, may
    have appeared meanwhile); ``out`` is held for the block (``locked``)."""
    out = Path(out)
    with locked(out):
        check_out(out, overwrite, WHOLE)
        work = staging_folder(out)
        keep = False
        try:
            yield work
            write_manifest(work)
            try:
                check_out(out, overwrite, WHOLE)
            except FileExistsError as e:
                keep = True
                raise FileExistsError(f"{e} (another run appeared there meanwhile; this run is in {work})") from None
            replace_folder(work, out)
        finally:
            if not keep and work.exists():
                shutil.rmtree(work, ignore_errors=True)


# --------------------------------------------------------------------------------------------
# Manifests
# --------------------------------------------------------------------------------------------


class ManifestError(ValueError):
    """Files that do not agree with their folder's ``manifest.json`` (or no readable manifest)."""


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def write_manifest(folder: Path) -> Path:
    """Writes ``folder/manifest.json``: the sha256 of every file under ``folder`` (written last)."""
    files = {
        p.relative_to(folder).as_posix(): sha256_file(p)
        for p in sorted(folder.rglob("*"))
        if p.is_file() and p.relative_to(folder).as_posix() != MANIFEST
    }
    path = folder / MANIFEST
    write_json(path, {"format": 1, "hash": "sha256", "files": files})
    return path


def read_manifest(folder: Path) -> dict[str, str]:
    """The listed files (path → sha256) of ``folder/manifest.json``; ``ManifestError`` if it
    is missing or unreadable."""
    path = folder / MANIFEST
    if not path.is_file():
        raise ManifestError(f"no {MANIFEST} in {folder}")
    try:
        files = json.loads(path.read_text())["files"]
    except (ValueError, KeyError, TypeError) as e:
        raise ManifestError(f"unreadable {path} ({e})") from None
    if not isinstance(files, dict):
        raise ManifestError(f"unreadable {path}")
    return files


def verify_files(folder: Path, paths: Sequence[Path]) -> None:
    """``ManifestError`` unless each of ``paths`` (present or not) agrees with the manifest of
    ``folder``: listed and present with the listed sha256, or neither listed nor present."""
    files = read_manifest(folder)
    for path in paths:
        try:
            key = path.resolve().relative_to(folder.resolve()).as_posix()
        except ValueError:
            key = None
        listed = files.get(key) if key is not None else None
        if not path.is_file() and listed is None:
            continue
        if listed is None:
            problem = f"{path} is not in {folder / MANIFEST}"
        elif not path.is_file():
            problem = f"{path} is listed in {folder / MANIFEST} but missing"
        elif sha256_file(path) != listed:
            problem = f"{path} does not match its sha256 in {folder / MANIFEST}"
        else:
            continue
        raise ManifestError(problem)
