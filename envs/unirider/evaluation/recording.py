"""Rerun recordings of evaluation episodes: scrub through an episode, policies side by side.

    python -m unirider.evaluation --policy trim_lqr --policy mpc --episodes 2 --rerun rides.rrd
    unirider-view rides.rrd            # the Rerun viewer on it (--web: in the browser)

``--rerun FILE.rrd`` writes the first ``--rerun-episodes`` K episodes of every policy (of
every task, for the suite) into one Rerun recording (the optional extra ``viewer``:
``pip install 'unirider[viewer]'``). Each episode is on the simulation's own clock, the
timeline ``time`` (durations from its reset), under ``/{task}/episode_{index}/{policy}``:

- ``scene/…``: the rider as 2-D line strips (``wheel``, ``crank``, ``seat_post``, ``saddle``,
  ``hip``, ``leg_L``, ``leg_R``, ``body``: the renderer's figure, ``unirider.render.rider_figure``,
  drawn from the core's kinematics), the ``ground`` with its ticks, ``forces/pedals`` (each
  foot's push along its shank), ``forces/saddle`` (the saddle on the hip, normal and
  tangential) and ``forces/push`` as arrows (``FORCE_SCALE`` m per N, pushes ``PUSH_SCALE``), and ``mbp`` and ``cp``
  as points on the ground line under their places on the saddle. The camera follows the
  wheel, as in the renderer's frames: x is measured from the axle and the ground moves under
  it; y is the height, negated (Rerun's 2-D views point y down).
- ``plots/…``: time series, one row per recorded state (the reset and every step; ``reward``
  one row per step): ``torque_applied`` and ``torque_commanded`` (τb, τtL, τtR, N·m; the
  command is controller + action · τmax before the pedal rule), ``pedal_forces`` (P_L, P_R, N),
  ``saddle_force`` (normal, tangential, N), ``speed`` (the ground speed and its reference, m/s),
  ``reward`` (the step's total and its terms), ``mbp_minus_cp`` (m; a gap where F ≤ 0).
- ``events``: the pushes (start, impulse, direction) and the episode's end, as text logs.

The recording opens arranged (a blueprint): a tab per recorded episode, its policies' scenes
side by side on top and the plots below, each plot holding every policy's series.

The file follows the evaluation's output rules (``unirider.evaluation.outputs``): an existing
FILE is refused unless ``--overwrite``; the episodes are written as they end into
``FILE.partial-<pid>.rrd`` beside it (flushed after each episode, nothing of the
run buffered), which becomes FILE when the run completes. A failed or interrupted run leaves
FILE as it was, and the partial file, readable, holding the episodes finished (its name is
printed).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import uuid
from collections.abc import Iterable, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

import unirider
from unirider.evaluation.rollouts import INFO, TAU_NAMES, Episode
from unirider.evaluation.streams import int_at_least
from unirider.render import PART_COLOURS, TICK_SPACING, ground_ticks, rider_figure

#: How the recording's timeline is named (durations since the episode's reset, in s).
TIMELINE = "time"
#: Arrow length per newton of force (m/N): 1000 N is half a metre; a push, 2 mm per N.
FORCE_SCALE = 0.5e-3
PUSH_SCALE = 2e-3
#: The ground drawn around the wheel (m either side), and the scene's bounds.
GROUND_HALF_WIDTH = 1.5
SCENE_X = (-1.3, 1.3)
SCENE_Y = (-2.35, 0.25)  # heights negated: a 2.10 m rider's head stays in view
#: Points of the drawn circles: the rim (logged once) and the head (every step).
CIRCLE_POINTS = 48
HEAD_POINTS = 16
#: Episodes recorded per policy (and task) by default.
DEFAULT_EPISODES = 3
#: The rider's parts, in drawing order.
PARTS = ("wheel", "crank", "seat_post", "saddle", "hip", "leg_L", "leg_R", "body")
#: The time series: name → (unit, component names, info columns or a function of the episode).
REWARD_TERMS = ("r_upright", "r_speed", "r_crossing", "r_effort", "r_action_rate", "r_violation")
TAU_CMD_NAMES = ("tau_cmd_b", "tau_cmd_tL", "tau_cmd_tR")
PLOTS: dict[str, tuple[str, tuple[str, ...]]] = {
    "torque_applied": ("N·m", ("τb", "τtL", "τtR")),
    "torque_commanded": ("N·m", ("τb cmd", "τtL cmd", "τtR cmd")),
    "pedal_forces": ("N", ("P_L", "P_R")),
    "saddle_force": ("N", ("normal", "tangential")),
    "speed": ("m/s", ("speed", "reference")),
    "reward": ("reward", ("total", "upright", "speed", "crossing", "effort", "action rate", "violation")),
    "mbp_minus_cp": ("m", ("MBP − CP",)),
}
#: A colour per policy (its series and its name), cycling.
POLICY_COLOURS = ((31, 119, 180), (214, 39, 40), (44, 160, 44), (148, 103, 189), (255, 127, 14), (23, 190, 207))
_CP_COLOUR, _MBP_COLOUR = PART_COLOURS["cp"], PART_COLOURS["mbp"]
_FORCE_COLOURS = {"pedals": (200, 60, 160), "saddle": (120, 70, 20), "push": (230, 120, 0)}


def require_rerun() -> Any:
    """The ``rerun`` module, or an ImportError that says how to install it."""
    try:
        import rerun
    except ImportError as e:  # the optional extra
        raise ImportError(
            f"--rerun needs the Rerun SDK ({e}): pip install 'unirider[viewer]' (rerun-sdk 0.41)"
        ) from None
    return rerun


def partial_path(path: Path) -> Path:
    """Where a run writes ``path`` until it completes: ``NAME.partial-<pid>.rrd`` beside it."""
    return path.with_name(f"{path.stem}.partial-{os.getpid()}{path.suffix}")


def check_recording_path(path: str | Path, overwrite: bool = False) -> Path:
    """Refuses what the run could not write, before it runs: a name without ``.rrd``, a folder,
    or an existing file without ``overwrite`` (``FileExistsError``)."""
    path = Path(path)
    if path.suffix != ".rrd":
        raise ValueError(f"--rerun {path}: a Rerun recording's name ends in .rrd")
    if path.is_dir():
        raise FileExistsError(f"--rerun {path} is a folder: name a file")
    if path.exists() and not overwrite:
        raise FileExistsError(f"--rerun {path} already exists: pass --overwrite to replace it, or choose another name")
    return path


def episode_path(task: str, index: int, policy: str) -> str:
    """The entity path of one policy's episode."""
    rr = require_rerun()
    return f"/{task}/episode_{index:04d}/{rr.escape_entity_path_part(policy)}"


def blueprint(tasks: Sequence[str], episodes: Sequence[int], policies: Sequence[str]) -> Any:
    """The layout: a tab per (task, episode); the policies' scenes side by side on top, the
    plots below (each with every policy's series), the events beside them."""
    rr = require_rerun()
    rrb = rr.blueprint
    tabs = []
    for task in tasks:
        for index in episodes:
            paths = [episode_path(task, index, p) for p in policies]
            scenes = [
                rrb.Spatial2DView(
                    origin=f"{path}/scene",
                    name=f"{policy} · {task} {index}",
                    visual_bounds=rrb.VisualBounds2D(x_range=SCENE_X, y_range=SCENE_Y),
                )
                for policy, path in zip(policies, paths, strict=True)
            ]
            plots = [
                rrb.TimeSeriesView(name=f"{name} ({unit})", origin="/", contents=[f"{p}/plots/{name}" for p in paths])
                for name, (unit, _) in PLOTS.items()
            ]
            events = rrb.TextLogView(name="events", origin="/", contents=[f"{p}/events" for p in paths])
            tabs.append(
                rrb.Vertical(
                    rrb.Horizontal(*scenes),
                    rrb.Grid(*plots, events, grid_columns=4),
                    row_shares=[1.0, 1.0],
                    name=f"{task} {index}",
                )
            )
    return rrb.Blueprint(rrb.Tabs(*tabs), collapse_panels=True)


class EpisodeRecording:
    """A recording written as episodes end (``with EpisodeRecording(...) as rec: rec.add(ep, model)``).

    Written into ``partial_path(path)`` and flushed after every ``add``; the block's normal end
    moves it to ``path`` (the overwrite rule checked again), a failure or interrupt leaves it
    where it is, readable, and says so on stderr. ``episodes``: the episode indices recorded per
    policy (and task); ``add`` records only those, so a caller may pass every episode.
    """

    def __init__(
        self,
        path: str | Path,
        policies: Sequence[str],
        episodes: Iterable[int],
        tasks: Sequence[str] = ("ride",),
        overwrite: bool = False,
    ) -> None:
        self.rr = require_rerun()
        self.path = check_recording_path(path, overwrite)
        self.overwrite = overwrite
        self.partial = partial_path(self.path)
        self.policies = list(policies)
        self.episodes = sorted(set(episodes))
        self.tasks = list(tasks)
        self.recorded = 0
        self._stream: Any = None

    def __enter__(self) -> EpisodeRecording:
        rr = self.rr
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._stream = rr.RecordingStream("unirider", recording_id=str(uuid.uuid4()))
        self._stream.save(self.partial, default_blueprint=blueprint(self.tasks, self.episodes, self.policies))
        return self

    def wants(self, ep: Episode) -> bool:
        return ep.index in self.episodes

    def add(self, ep: Episode, model: Any) -> None:
        """Records one episode (if among ``episodes``), then flushes it to the file."""
        if not self.wants(ep):
            return
        policy_index = self.policies.index(ep.policy) if ep.policy in self.policies else len(self.policies)
        record_episode(self._stream, ep, model, POLICY_COLOURS[policy_index % len(POLICY_COLOURS)])
        self._stream.flush()
        self.recorded += 1

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None, tb: TracebackType | None) -> None:
        stream, self._stream = self._stream, None
        if stream is not None:
            stream.flush()
            stream.disconnect()  # closes the file (its footer written)
        if kind is None:
            if self.path.exists() and not self.overwrite:
                raise FileExistsError(
                    f"--rerun {self.path} appeared during the run: the recording is in {self.partial}"
                )
            os.replace(self.partial, self.path)
        elif self.partial.exists():
            print(
                f"the recording's {self.recorded} finished episodes are in {self.partial} ({self.path} left as it was)",
                file=sys.stderr,
            )


def record_episode(stream: Any, ep: Episode, model: Any, colour: Sequence[int]) -> None:
    """Sends one episode's columns: the scene, the plots, the events (module doc)."""
    rr = require_rerun()
    base = episode_path(ep.task, ep.index, ep.policy)
    if ep.params is not None:
        model = unirider.Model(ep.params)
    t = ep.t
    time = [rr.TimeColumn(TIMELINE, duration=t)]  # the reset and every step
    steps = [rr.TimeColumn(TIMELINE, duration=t[1:])]  # every step
    send = stream.send_columns
    scene = scene_columns(ep, model)
    # What does not change along the episode is logged once, static: the wheel's rim and the
    # ground line (the camera follows the axle), every colour, the marks' sizes and labels.

    def static(path: str, *archetypes: Any) -> None:
        for a in archetypes:
            stream.log(path, a, static=True)

    r_w = float(model.params["r_w"])
    rim = _flip(circle(np.array([0.0, r_w]), r_w), 0.0)
    static(f"{base}/scene/rim", rr.LineStrips2D([rim], colors=[PART_COLOURS["wheel"]]))
    ground = np.array([[-GROUND_HALF_WIDTH, 0.0], [GROUND_HALF_WIDTH, 0.0]])
    static(f"{base}/scene/ground_line", rr.LineStrips2D([ground], colors=[PART_COLOURS["ground"]]))
    # The ground's ticks, one every TICK_SPACING of world x, are one pattern moved under the
    # wheel: the pattern once, its offset (the axle's x modulo the spacing) every row.
    ticks = [
        _flip(np.array([[x, 0.0], [x - 0.03, -0.04]]), 0.0)
        for x in ground_ticks(-GROUND_HALF_WIDTH, GROUND_HALF_WIDTH + TICK_SPACING)
    ]
    static(f"{base}/scene/ground", rr.LineStrips2D(ticks, colors=[PART_COLOURS["ground"]]))
    offset = np.zeros((len(t), 3))
    offset[:, 0] = -np.mod(scene["axle_x"], TICK_SPACING)
    send(f"{base}/scene/ground", time, rr.Transform3D.columns(translation=offset))
    for part, (strips, lengths) in scene["strips"].items():
        send(f"{base}/scene/{part}", time, rr.LineStrips2D.columns(strips=strips).partition(lengths))
        static(f"{base}/scene/{part}", rr.LineStrips2D.from_fields(colors=[PART_COLOURS[part]]))
    for name, (origins, vectors, lengths) in scene["arrows"].items():
        send(
            f"{base}/scene/forces/{name}",
            time,
            rr.Arrows2D.columns(origins=origins, vectors=vectors).partition(lengths),
        )
        static(f"{base}/scene/forces/{name}", rr.Arrows2D.from_fields(colors=[_FORCE_COLOURS[name]]))
    for name, colour_ in (("mbp", _MBP_COLOUR), ("cp", _CP_COLOUR)):
        points, lengths = scene["points"][name]
        send(f"{base}/scene/{name}", time, rr.Points2D.columns(positions=points).partition(lengths))
        static(f"{base}/scene/{name}", rr.Points2D.from_fields(colors=[colour_], radii=[0.025], labels=[name.upper()]))

    for name, values in plot_values(ep, model).items():
        unit, components = PLOTS[name]
        rows = steps if name == "reward" else time
        send(f"{base}/plots/{name}", rows, rr.Scalars.columns(scalars=values))
        stream.log(
            f"{base}/plots/{name}",
            rr.SeriesLines(
                names=[f"{ep.policy} {c}" for c in components], colors=shades(colour, len(components)), widths=1.5
            ),
            static=True,
        )
    for at, level, text in events(ep):
        stream.set_time(TIMELINE, duration=at)
        stream.log(f"{base}/events", rr.TextLog(text, level=level))
    stream.reset_time()


def shades(colour: Sequence[int], n: int) -> list[tuple[int, int, int]]:
    """``n`` colours from ``colour`` toward white and black: a policy's series, told apart."""
    base = np.asarray(colour, float)
    out = []
    for k in range(n):
        f = 0.0 if n == 1 else (k / (n - 1)) * 1.2 - 0.6  # −0.6 (darker) … 0.6 (lighter)
        c = base + f * (255 - base) if f > 0 else base * (1 + f)
        out.append(tuple(int(round(v)) for v in np.clip(c, 0, 255)))
    return out


def circle(centre: np.ndarray, radius: float, n: int = CIRCLE_POINTS) -> np.ndarray:
    """(n, 2) points around a closed circle."""
    a = np.linspace(0.0, 2 * math.pi, n)
    return centre + radius * np.stack([np.cos(a), np.sin(a)], axis=1)


def _flip(points: np.ndarray, x0: float) -> np.ndarray:
    """World points (m, y up) to the scene's: x from the axle, y negated."""
    out = np.array(points, dtype=np.float64, copy=True).reshape(-1, 2)
    out[:, 0] -= x0
    out[:, 1] *= -1.0
    return out


def scene_columns(ep: Episode, model: Any) -> dict[str, Any]:
    """The scene's per-row data: the axle's world x, line strips by part (strips and strips per
    row), arrows by force (origins, vectors, arrows per row), the MBP and CP points (points per
    row)."""
    info = ep.info
    strips: dict[str, tuple[list[np.ndarray], list[int]]] = {p: ([], []) for p in PARTS}
    axle_x: list[float] = []
    arrows: dict[str, tuple[list[np.ndarray], list[np.ndarray], list[int]]] = {
        n: ([], [], []) for n in ("pedals", "saddle", "push")
    }
    points: dict[str, tuple[list[np.ndarray], list[int]]] = {"mbp": ([], []), "cp": ([], [])}
    col = {name: info[:, INFO[name]] for name in ("cp", "mbp", "pedal_force_L", "pedal_force_R")}
    col.update({name: info[:, INFO[name]] for name in ("f_saddle", "f_saddle_t", "push_force")})
    for k in range(len(info)):
        q = ep.states[k, :4]
        fig = rider_figure(model, q, float(col["cp"][k]), float(col["mbp"][k]))
        x0 = float(fig.wheel[0])
        parts = fig.strips(HEAD_POINTS)
        parts["wheel"] = parts["wheel"][1:]  # the rim is static (the camera follows the axle)
        for part, lines in parts.items():
            strips[part][0].extend(_flip(line, x0) for line in lines)
            strips[part][1].append(len(lines))
        axle_x.append(x0)

        # The feet push along the shanks (knee → pedal); the saddle pushes on the hip along its
        # normal n(θs) and, by friction, its tangent t(θs); a push acts on the body's CoG.
        ns = np.array([math.sin(q[1]), math.cos(q[1])])
        pedal_vectors = []
        for side, name in enumerate(("pedal_force_L", "pedal_force_R")):
            along = fig.pedals[side] - fig.knees[side]
            along = along / max(float(np.linalg.norm(along)), 1e-9)
            pedal_vectors.append(float(col[name][k]) * along)
        forces = {
            "pedals": ([fig.pedals[0], fig.pedals[1]], pedal_vectors),
            "saddle": (
                [fig.contact],
                [float(col["f_saddle"][k]) * ns + float(col["f_saddle_t"][k]) * fig.saddle_tangent],
            ),
            "push": (
                ([fig.body_cog], [np.array([float(col["push_force"][k]), 0.0])]) if col["push_force"][k] else ([], [])
            ),
        }
        for name, (origins, vectors) in forces.items():
            scale = PUSH_SCALE if name == "push" else FORCE_SCALE
            arrows[name][0].extend(_flip(o, x0)[0] for o in origins)
            arrows[name][1].extend(_flip(v * scale, 0.0)[0] for v in vectors)
            arrows[name][2].append(len(origins))
        for name, at in (("mbp", fig.mbp), ("cp", fig.cp)):
            if at is None:
                points[name][1].append(0)
            else:
                points[name][0].append(_flip(np.array([at[0], 0.0]), x0)[0])
                points[name][1].append(1)
    return {
        "axle_x": np.array(axle_x),
        "strips": strips,
        "arrows": {n: (np.reshape(o, (-1, 2)), np.reshape(v, (-1, 2)), c) for n, (o, v, c) in arrows.items()},
        "points": {n: (np.reshape(p, (-1, 2)), c) for n, (p, c) in points.items()},
    }


def plot_values(ep: Episode, model: Any) -> dict[str, np.ndarray]:
    """The time series' values: (rows, components) per plot (``PLOTS``), read from the info
    rows the environment returned (``reward``: from step 1, the others from the reset)."""
    info = ep.info

    def cols(names: Sequence[str]) -> np.ndarray:
        return info[:, [INFO[n] for n in names]]

    r_w = model.params["r_w"] if ep.r_w is None else ep.r_w
    rewards = np.concatenate([ep.rewards[:, None], info[1:, [INFO[n] for n in REWARD_TERMS]]], axis=1)
    return {
        "torque_applied": cols(TAU_NAMES),
        "torque_commanded": cols(TAU_CMD_NAMES),
        "pedal_forces": cols(("pedal_force_L", "pedal_force_R")),
        "saddle_force": cols(("f_saddle", "f_saddle_t")),
        "speed": np.stack([info[:, INFO["speed"]], info[:, INFO["omega_ref"]] * r_w], axis=1),
        "reward": rewards,
        "mbp_minus_cp": (info[:, INFO["mbp"]] - info[:, INFO["cp"]])[:, None],
    }


def events(ep: Episode) -> list[tuple[float, str, str]]:
    """(time, level, text) of the episode's pushes (each at its start) and of its end."""
    push = ep.col("push_force")
    dt = ep.control_period
    out = []
    k = 1
    while k < len(push):
        if push[k] != 0.0:
            start = k
            while k < len(push) and push[k] == push[start]:
                k += 1
            impulse = float(push[start] * (k - start) * dt)
            direction = "forward" if impulse > 0 else "backward"
            out.append(
                ((start - 1) * dt, "WARN", f"push: {abs(impulse):.1f} N·s {direction} over {(k - start) * dt:.2f} s")
            )
        else:
            k += 1
    if ep.terminated:
        out.append((ep.length_s, "ERROR", f"fell: {ep.termination} at {ep.length_s:.2f} s"))
    else:
        out.append((ep.length_s, "INFO", f"rode to the time limit ({ep.length_s:.2f} s)"))
    return out


def add_rerun_args(ap: argparse.ArgumentParser) -> None:
    """``--rerun FILE.rrd`` and ``--rerun-episodes K``: the evaluation's and the suite's."""
    ap.add_argument(
        "--rerun",
        metavar="FILE.rrd",
        help="also write the first --rerun-episodes episodes of every policy into a Rerun recording "
        "(needs the extra viewer; open it with unirider-view FILE.rrd)",
    )
    ap.add_argument(
        "--rerun-episodes",
        type=int_at_least(1),
        default=DEFAULT_EPISODES,
        metavar="K",
        help=f"episodes recorded per policy (default {DEFAULT_EPISODES})",
    )
