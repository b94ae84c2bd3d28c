"""The paper's figures 11–16 for one episode of a policy, plus an animation.

    python -m unirider.evaluation.figures --policy trim_lqr --task ride --episode 0 --out results/figures
    python -m unirider.evaluation.figures --policy runs/ppo/model.zip --seconds 3 --animation gif

Writes ``fig11_angles.png`` (θs, θh, θb), ``fig12_wheel.png`` (θw), ``fig13_torques.png``
(τb, τtL, τtR), ``fig14_saddle_force.png`` (f_saddle and the paper's F), ``fig15_mbp_parts.png``
(MBP_w, MBP_h, MBP_b), ``fig16_mbp_cp.png`` (MBP and CP against time, and MBP against CP),
``episode.npz`` (the recorded arrays) and ``animation.gif``, ``animation.mp4`` or both
(``--animation gif|mp4|both|none``) from the environment's renderer (MP4 through imageio's
ffmpeg plugin: ``pip install 'unirider[video]'``). The episode is episode ``--episode`` of the
test stream (``--stream``, or ``--seed``): the same start as that row of ``unirider.evaluation``.
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from unirider._core import TASKS, Batch
from unirider.evaluation.agents import limit_torch_threads, load_policy
from unirider.evaluation.outputs import staged_files
from unirider.evaluation.policies import BASELINES, Policy
from unirider.evaluation.rollouts import Episode, run_episodes
from unirider.evaluation.streams import TEST_SEED, add_stream_args, chosen_seed, int_at_least, int_in, positive_float

FIGURES = (
    "fig11_angles.png",
    "fig12_wheel.png",
    "fig13_torques.png",
    "fig14_saddle_force.png",
    "fig15_mbp_parts.png",
    "fig16_mbp_cp.png",
)
#: What ``make_figures`` writes into its folder (and replaces there with ``overwrite``).
FIGURE_FILES = (*FIGURES, "episode.npz", "animation.*")


def record(
    policy: Policy,
    task: str = "ride",
    episode: int = 0,
    seed: int = TEST_SEED,
    config: dict | None = None,
    params: dict | None = None,
) -> Episode:
    """Episode ``episode`` of ``seed`` under ``policy``."""
    return run_episodes(policy, task, 1, seed, episode, 1, config, params)[0]


def _window(ep: Episode, seconds: float | None) -> slice:
    if seconds is None:
        return slice(None)
    return slice(0, int(round(seconds / ep.control_period)) + 1)


def _robust_limit(*arrays: np.ndarray, floor: float = 5.0) -> float:
    """A y-range that shows the typical values: MBP = cp + τs/F spikes where F dips."""
    v = np.abs(np.concatenate([a[np.isfinite(a)] for a in arrays])) if arrays else np.zeros(1)
    if not len(v):
        return floor
    return float(max(floor, min(v.max(), 3.0 * np.percentile(v, 90)))) * 1.05


def _clip_axis(ax: Any, lim: float, *arrays: np.ndarray) -> None:
    ax.set_ylim(-lim, lim)
    if any(np.nanmax(np.abs(a)) > lim for a in arrays if np.isfinite(a).any()):
        ax.text(
            0.01, 0.02, "y-axis clipped (MBP spikes where F dips)", transform=ax.transAxes, fontsize=7, color="gray"
        )


def _save(fig: Any, path: Path) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    import matplotlib.pyplot as plt

    plt.close(fig)


def _axes(figsize: tuple[float, float] = (7, 3.6)) -> tuple[Any, Any]:
    import matplotlib.pyplot as plt

    return plt.subplots(figsize=figsize)


def _finish(fig: Any, ax: Any, path: Path, **labels: str) -> None:
    ax.set(**labels)
    ax.legend()
    ax.grid(alpha=0.3)
    _save(fig, path)


def fig11_angles(ep: Episode, w: slice, path: Path, title: str) -> None:
    fig, ax = _axes()
    t, q = ep.t[w], ep.states[w, :4]
    for k, label in [(1, r"$\theta_s$ saddle"), (2, r"$\theta_h$ hip"), (3, r"$\theta_b$ body")]:
        ax.plot(t, q[:, k], label=label)
    ended = f" (ended: {ep.termination})" if ep.terminated else ""
    _finish(fig, ax, path, xlabel="t [s]", ylabel="angle [rad]", title=f"Fig. 11 — angles: {title}{ended}")


def fig12_wheel(ep: Episode, w: slice, path: Path) -> None:
    fig, ax = _axes()
    t, q = ep.t[w], ep.states[w, :4]
    ax.plot(t, q[:, 0], label=r"$\theta_w$")
    omega = ep.col("omega_ref")[0]
    ax.plot(t, q[0, 0] + omega * t, "--", color="gray", label=r"$\theta_{w0} + \omega_{ref} t$")
    _finish(fig, ax, path, xlabel="t [s]", ylabel="wheel angle [rad]", title="Fig. 12 — wheel angle")


def fig13_torques(ep: Episode, w: slice, path: Path, windowed: bool) -> None:
    fig, ax = _axes()
    tau = ep.tau
    tt = ep.t[1:][w][: len(tau)] if windowed else ep.t[1:]
    tau = tau[: len(tt)]
    for u, label in enumerate([r"$\tau_b$ body", r"$\tau_{tL}$ left thigh", r"$\tau_{tR}$ right thigh"]):
        ax.step(tt - ep.control_period, tau[:, u], where="post", label=label)
    ax.axhline(0, color="k", lw=0.5)
    _finish(fig, ax, path, xlabel="t [s]", ylabel="torque [N·m]", title="Fig. 13 — applied torques")


def fig14_saddle_force(ep: Episode, w: slice, path: Path) -> None:
    fig, ax = _axes()
    t = ep.t[w]
    ax.plot(t, ep.col("f_saddle")[w], label=r"$f_{saddle}$ (saddle contact force)")
    ax.plot(t, ep.col("f_paper")[w], label=r"$F$ of eq. 32 (hip load)")
    ax.axhline(0, color="k", lw=0.5)
    _finish(fig, ax, path, xlabel="t [s]", ylabel="force [N]", title="Fig. 14 — saddle force")


def fig15_mbp_parts(ep: Episode, w: slice, path: Path) -> None:
    fig, ax = _axes()
    t = ep.t[w]
    parts = [1000 * ep.col(name)[w] for name in ("mbp_w", "mbp_h", "mbp_b")]
    for values, label in zip(parts, [r"MBP$_w$", r"MBP$_h$", r"MBP$_b$"], strict=True):
        ax.plot(t, values, label=label)
    _clip_axis(ax, _robust_limit(*parts), *parts)
    ax.axhline(0, color="k", lw=0.5)
    _finish(fig, ax, path, xlabel="t [s]", ylabel="[mm]", title="Fig. 15 — MBP components (wheel, hip, body)")


def fig16_mbp_cp(ep: Episode, w: slice, path: Path) -> None:
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.8), gridspec_kw={"width_ratios": [2, 1]})
    t = ep.t[w]
    mbp, cp = 1000 * ep.col("mbp")[w], 1000 * ep.col("cp")[w]
    a1.plot(t, mbp, label="MBP")
    a1.plot(t, cp, label="CP")
    cross = np.flatnonzero(ep.col("crossing")[w] > 0)
    if len(cross):
        a1.plot(t[cross], cp[cross], "k|", ms=10, label=f"crossings ({len(cross)})")
    lim = _robust_limit(mbp, cp)
    _clip_axis(a1, lim, mbp, cp)
    a1.set(xlabel="t [s]", ylabel="[mm]", title="Fig. 16 — MBP and CP")
    a1.legend()
    a1.grid(alpha=0.3)
    a2.plot(cp, mbp, lw=0.7)
    a2.plot([-lim, lim], [-lim, lim], "k--", lw=0.5, label="MBP = CP")
    a2.set_ylim(-lim, lim)
    _finish(fig, a2, path, xlabel="CP [mm]", ylabel="MBP [mm]", title="MBP against CP")


def plot_episode(ep: Episode, out: str | Path, seconds: float | None = None, title: str | None = None) -> list[Path]:
    """The six figures of the paper's §V for this episode; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    w = _window(ep, seconds)
    paths = [out / name for name in FIGURES]
    fig11_angles(ep, w, paths[0], title or f"{ep.policy}, task {ep.task}, episode {ep.index}")
    fig12_wheel(ep, w, paths[1])
    fig13_torques(ep, w, paths[2], seconds is not None)
    fig14_saddle_force(ep, w, paths[3])
    fig15_mbp_parts(ep, w, paths[4])
    fig16_mbp_cp(ep, w, paths[5])
    return paths


def save_arrays(ep: Episode, path: str | Path) -> None:
    np.savez_compressed(
        path,
        t=ep.t,
        states=ep.states,
        obs=ep.obs,
        info=ep.info,
        info_names=np.array(Batch.info_names),
        actions=ep.actions,
        rewards=ep.rewards,
    )


def animate(
    ep: Episode, path: str | Path, fps: int = 25, seconds: float | None = None, params: dict | None = None
) -> Path:
    """An animation of the recorded episode, drawn by the environment's renderer.

    GIF through Pillow (a dependency); MP4 (H.264) needs imageio with its ffmpeg plugin
    (``imageio-ffmpeg``, in the ``video`` extra).
    """
    from unirider import render

    path = Path(path)
    if path.suffix not in (".gif", ".mp4"):
        raise ValueError(f"animation {path.name}: use a .gif or .mp4 file")
    every = max(1, int(round(1.0 / (fps * ep.control_period))))
    rows = range(0, len(ep.states) if seconds is None else min(len(ep.states), _window(ep, seconds).stop), every)
    import unirider

    renderer = render.Renderer(unirider.Model(params))
    frames = [frame_of(renderer, ep, k) for k in rows]
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".gif":
        from PIL import Image

        images = [Image.fromarray(f) for f in frames]
        images[0].save(path, save_all=True, append_images=images[1:], duration=1000.0 / fps, loop=0)
    else:
        try:
            import imageio.v3 as iio
        except ImportError as e:
            raise ImportError(
                "an .mp4 animation needs imageio and its ffmpeg plugin: pip install 'unirider[video]'"
            ) from e
        if importlib.util.find_spec("imageio_ffmpeg") is None:
            raise ImportError("an .mp4 animation needs imageio's ffmpeg plugin: pip install 'unirider[video]'")
        iio.imwrite(path, np.stack(frames), fps=fps)
    return path


#: The most frames per second: a GIF stores each frame's duration in hundredths of a second,
#: and the episode is recorded every control period (10 ms by default).
MAX_FPS = 100


def check_window(seconds: float | None, fps: int) -> None:
    """``ValueError`` unless ``seconds`` is None or finite and > 0, and ``fps`` an int in
    [1, ``MAX_FPS``]: checked before the episode is recorded."""
    if seconds is not None and (
        isinstance(seconds, bool)
        or not isinstance(seconds, (int, float))
        or not (math.isfinite(seconds) and seconds > 0)
    ):
        raise ValueError(f"seconds = {seconds!r} must be a finite number > 0 (or None: the whole episode)")
    if isinstance(fps, bool) or not isinstance(fps, (int, np.integer)) or not 1 <= fps <= MAX_FPS:
        raise ValueError(f"fps = {fps!r} must be an integer in [1, {MAX_FPS}]")


#: ``--animation`` → the animation files' suffixes.
ANIMATIONS: dict[str, tuple[str, ...]] = {"gif": ("gif",), "mp4": ("mp4",), "both": ("gif", "mp4"), "none": ()}


def animation_formats(animation: str | None) -> tuple[str, ...]:
    """The suffixes of ``--animation`` (None: none); ``ValueError`` naming an unknown one."""
    if animation is None:
        return ()
    if animation not in ANIMATIONS:
        raise ValueError(f"animation {animation!r}: use one of {', '.join(ANIMATIONS)}")
    return ANIMATIONS[animation]


def frame_of(renderer: Any, ep: Episode, k: int) -> np.ndarray:
    """One RGB frame of row k (q, CP and MBP of that row)."""
    text = f"{ep.policy}  t = {k * ep.control_period:5.2f} s"
    return renderer.draw(ep.states[k, :4], cp=float(ep.col("cp")[k]), mbp=float(ep.col("mbp")[k]), text=text)


def make_figures(
    policy: str | Policy,
    task: str = "ride",
    episode: int = 0,
    out: str | Path = "results/figures",
    seconds: float | None = None,
    animation: str | None = "gif",
    fps: int = 25,
    seed: int = TEST_SEED,
    config: dict | None = None,
    params: dict | None = None,
    overwrite: bool = False,
) -> dict[str, Any]:
    """Records the episode, draws the figures and the animation into ``out`` together
    (``unirider.evaluation.outputs``' rule: earlier figures there are refused unless
    ``overwrite``); returns what it wrote."""
    check_window(seconds, fps)
    formats = animation_formats(animation)
    policy = load_policy(policy) if isinstance(policy, str) else policy
    out = Path(out)
    with staged_files(out, overwrite, FIGURE_FILES) as stage:
        ep = record(policy, task, episode, seed, config, params)
        plot_episode(ep, stage, seconds)
        save_arrays(ep, stage / "episode.npz")
        for suffix in formats:
            animate(ep, stage / f"animation.{suffix}", fps, seconds, params)
    written: dict[str, Any] = {"figures": [str(out / name) for name in FIGURES], "arrays": str(out / "episode.npz")}
    if formats:
        written["animation"] = str(out / f"animation.{formats[0]}")
        written["animations"] = [str(out / f"animation.{suffix}") for suffix in formats]
    written["episode"] = {"length_s": ep.length_s, "termination": ep.termination, "policy": ep.policy}
    return written


def parser(prog: str = "python -m unirider.evaluation.figures") -> argparse.ArgumentParser:
    """The command's arguments."""
    ap = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--policy",
        default="trim_lqr",
        help=f"{', '.join(BASELINES)}, agent:NAME, PATH.zip (SB3) or an RLlib run folder (default trim_lqr)",
    )
    ap.add_argument("--task", default="ride", choices=TASKS)
    ap.add_argument("--episode", type=int_at_least(0), default=0, help="episode index in the stream (or of --seed)")
    add_stream_args(ap)
    ap.add_argument("--out", default="results/figures")
    ap.add_argument(
        "--seconds", type=positive_float, default=None, help="plot and animate only the first seconds (> 0)"
    )
    ap.add_argument(
        "--animation", default="gif", choices=list(ANIMATIONS), help="gif, mp4 (needs the video extra), both, or none"
    )
    ap.add_argument(
        "--fps",
        type=int_in(1, MAX_FPS),
        default=25,
        help=f"frames per second of the animation, 1 to {MAX_FPS} (a GIF holds hundredths of a second)",
    )
    ap.add_argument(
        "--trust",
        action="store_true",
        help="load an agent folder that does not match its manifest.json (its pickles run code)",
    )
    ap.add_argument("--overwrite", action="store_true", help="replace earlier figures in --out")
    return ap


def main(argv: Sequence[str] | None = None, prog: str = "python -m unirider.evaluation.figures") -> int:
    ap = parser(prog)
    args = ap.parse_args(argv)
    limit_torch_threads()
    try:
        written = make_figures(load_policy(args.policy, args.trust), args.task, args.episode, args.out, args.seconds,
                               args.animation, args.fps, chosen_seed(args), overwrite=args.overwrite)  # fmt: skip
    except (ValueError, OSError, ImportError) as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2
    for p in written["figures"] + written.get("animations", []):
        print(p)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
