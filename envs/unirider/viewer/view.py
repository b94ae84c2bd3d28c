"""``unirider-view``: opens a recording of ``--rerun`` in the Rerun viewer.

    unirider-view rides.rrd              # the native viewer
    unirider-view rides.rrd --web        # the web viewer, served on 127.0.0.1, in the browser

The recording opens arranged by its blueprint (``unirider.evaluation.recording``): a tab per
episode, the policies' scenes side by side, the plots below. The viewer is the ``rerun``
command of the Rerun SDK (the extra ``viewer``); ``--web`` serves the web viewer and the
recording on this machine only unless ``--bind`` says otherwise.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

from unirider.evaluation.recording import require_rerun


def check_recording(path: str | Path) -> Path:
    """``path`` if it is a readable Rerun recording (a ValueError or FileNotFoundError saying
    what it is otherwise)."""
    rr = require_rerun()
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such recording (unirider-evaluate … --rerun {path} writes one)")
    try:
        recordings = rr.chunk.RrdReader(path).recordings()
    except Exception as e:  # Rerun's reader raises its own errors for a file it cannot read
        raise ValueError(f"{path} is not a Rerun recording ({e})") from None
    if not recordings:
        raise ValueError(f"{path} holds no recording")
    return path


def viewer_command(
    path: Path, web: bool = False, bind: str = "127.0.0.1", port: int = 9876, web_port: int = 9090
) -> list[str]:
    """The ``rerun`` command line that opens ``path``."""
    command = [sys.executable, "-m", "rerun", str(path)]
    if web:
        command += ["--web-viewer", "--bind", bind, "--port", str(port), "--web-viewer-port", str(web_port)]
    return command


def main(argv: Sequence[str] | None = None, prog: str = "unirider-view") -> int:
    ap = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0])
    ap.add_argument("recording", help="a .rrd file written by --rerun")
    ap.add_argument("--web", action="store_true", help="the web viewer in the browser instead of the native one")
    ap.add_argument("--bind", default="127.0.0.1", help="with --web: the address to serve on (default 127.0.0.1)")
    ap.add_argument("--port", type=int, default=9876, help="with --web: the recording's gRPC port")
    ap.add_argument("--web-port", type=int, default=9090, help="with --web: the web viewer's HTTP port")
    args = ap.parse_args(argv)
    try:
        path = check_recording(args.recording)
    except (ValueError, OSError, ImportError) as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2
    try:
        return subprocess.call(viewer_command(path, args.web, args.bind, args.port, args.web_port))
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
