"""``unirider-live``: a page on localhost where a rider rides in real time and you push it.

    unirider-live --policy trim_lqr            # then open http://127.0.0.1:8080
    unirider-live --policy agent:ppo-ride --task push --port 8090

The rider is one rider of the Rust batch under a policy (``trim_lqr``, ``orbit_lqr``, ``mpc``,
``split_lqr``, ``zero``, ``agent:NAME``, a trained ``.zip``; ``unirider.viewer.session``),
stepped with the wall clock. The page (viser: its scene, its controls and its websocket, one
maintained library for all three) shows the rider as the renderer draws it, the camera on
the wheel, with the pedal and saddle forces and any push as arrows and the MBP (blue) and CP
(red) on the ground line; beside it the controls and a plot of the last 5 s of MBP and CP:

- **push**: an impulse (N·s) and a direction, on the upper body over the task's
  ``push_duration`` (the core's ``Batch.push``);
- **reference speed**: a slider over the task's speed grid (``Batch.set_speed``);
- **policy**: rides on from the same state with another policy;
- **pause / play**, **step** (one control step while paused), **replay start** (the
  episode's start again), **reset** (the next start); an episode that ends (a fall, or the
  task's time limit: ``--time-limit`` changes it) restarts after 2 s unless told not to.

The state line says how fast the ride runs: ``real time 1.00×``, or, for a policy slower than
real time on this core (the planner), that it cannot hold real time and how far it falls
behind. It binds 127.0.0.1 unless ``--host`` says otherwise.
"""

from __future__ import annotations

import argparse
import math
import sys
import threading
from collections.abc import Sequence
from typing import Any

import numpy as np

import unirider
from unirider.evaluation.agents import limit_torch_threads, shipped_agents
from unirider.evaluation.policies import BASELINES, canonical, is_baseline
from unirider.render import PART_COLOURS, ground_ticks
from unirider.viewer.session import FPS, LiveRider, RealTimeLoop

#: Arrow length per newton (m/N), as in the recordings: the pedal and saddle forces, and the
#: pushes (a tenth of the body's weight and less, drawn four times longer).
FORCE_SCALE = 0.5e-3
PUSH_SCALE = 2e-3
GROUND_HALF_WIDTH = 1.5
_FORCE_COLOURS = {"pedals": (200, 60, 160), "saddle": (120, 70, 20), "push": (230, 120, 0)}
#: The page's state text and plot are refreshed every this many frames (the scene every frame).
TEXT_EVERY = 3
#: The camera's x (m from the axle) and the plot's range of MBP and CP (± mm).
CAMERA_X = 0.35
PLOT_MM = 150.0


def require_viser() -> Any:
    try:
        import viser
    except ImportError as e:
        raise ImportError(f"unirider-live needs viser ({e}): pip install 'unirider[viewer]'") from None
    return viser


def _segments(polyline: np.ndarray) -> np.ndarray:
    """(n − 1, 2, 2) segments of an (n, 2) polyline."""
    return np.stack([polyline[:-1], polyline[1:]], axis=1)


def _arrow(origin: np.ndarray, vector: np.ndarray) -> list[np.ndarray]:
    """An arrow as three segments, the shaft and a two-stroke head (all of length 0 for a zero
    vector: the scene keeps its number of segments, so their colours are sent once)."""
    length = float(np.linalg.norm(vector))
    if length < 1e-6:
        return [np.stack([origin, origin])] * 3
    tip = origin + vector
    back = -vector / length * min(0.05, 0.4 * length)
    side = np.array([-back[1], back[0]]) * 0.5
    return [np.stack([origin, tip]), np.stack([tip, tip + back + side]), np.stack([tip, tip + back - side])]


def scene_segments(rider: LiveRider) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The scene of one frame, in the wheel's frame (x from the axle, y up, z = 0): line
    segments (N, 2, 3) with their colours (N, 2, 3), and the MBP and CP marks on the ground
    line (points (M, 3), colours (M, 3))."""
    fig = rider.figure()
    info = rider.info
    names = rider.batch.info_names

    def at(name: str) -> float:
        return float(info[names.index(name)])

    x0 = float(fig.wheel[0])
    segments: list[np.ndarray] = []
    colours: list[tuple[int, int, int]] = []

    def add(lines: list[np.ndarray], colour: tuple[int, int, int]) -> None:
        for line in lines:
            seg = _segments(np.asarray(line) - [x0, 0.0]) if len(line) > 2 else (np.asarray(line) - [x0, 0.0])[None]
            segments.extend(seg)
            colours.extend([colour] * len(seg))

    for part, lines in fig.strips().items():
        add(lines, PART_COLOURS[part])
    ground = [np.array([[x0 - GROUND_HALF_WIDTH, 0.0], [x0 + GROUND_HALF_WIDTH, 0.0]])]
    ground += [
        np.array([[x, 0.0], [x - 0.03, -0.04]]) for x in ground_ticks(x0 - GROUND_HALF_WIDTH, x0 + GROUND_HALF_WIDTH)
    ]
    add(ground, PART_COLOURS["ground"])
    ns = np.array([math.sin(rider.batch.states()[0, 1]), math.cos(rider.batch.states()[0, 1])])
    for side, name in enumerate(("pedal_force_L", "pedal_force_R")):
        along = fig.pedals[side] - fig.knees[side]
        along /= max(float(np.linalg.norm(along)), 1e-9)
        add(_arrow(fig.pedals[side], at(name) * FORCE_SCALE * along), _FORCE_COLOURS["pedals"])
    saddle = at("f_saddle") * ns + at("f_saddle_t") * fig.saddle_tangent
    add(_arrow(fig.contact, saddle * FORCE_SCALE), _FORCE_COLOURS["saddle"])
    add(_arrow(fig.body_cog, np.array([at("push_force"), 0.0]) * PUSH_SCALE), _FORCE_COLOURS["push"])
    seg = np.asarray(segments, dtype=np.float32).reshape(-1, 2, 2)
    seg3 = np.concatenate([seg, np.zeros((*seg.shape[:2], 1), np.float32)], axis=2)
    col3 = np.repeat(np.asarray(colours, dtype=np.uint8)[:, None, :], 2, axis=1)
    marks = [(p, PART_COLOURS[n]) for n, p in (("mbp", fig.mbp), ("cp", fig.cp)) if p is not None]
    points = np.array([[p[0] - x0, 0.0, 0.01] for p, _ in marks], dtype=np.float32).reshape(-1, 3)
    point_colours = np.array([c for _, c in marks], dtype=np.uint8).reshape(-1, 3)
    return seg3, col3, points, point_colours


def state_text(rider: LiveRider, loop: RealTimeLoop) -> str:
    """The page's state lines (markdown); the browser test reads its numbers."""
    s = rider.snapshot()
    status = "paused" if not loop.playing else "riding"
    if s.ended is not None:
        status = f"ended: {s.ended}" + (" (restarting)" if loop.restart_after is not None else " (reset to ride on)")
    diff = (s.mbp - s.cp) * 1000 if math.isfinite(s.mbp) else float("nan")
    if loop.behind:
        pace = f"**{s.policy} cannot hold real time here: {loop.factor:.2f}× real time**"
    else:
        pace = f"real time {loop.factor:.2f}×"
    return "\n\n".join(
        [
            f"**{s.policy}** · episode {s.episode} · t = {s.time:.2f} s of {s.time_limit:g} · {status}",
            f"speed {s.speed:+.3f} m/s · reference {s.reference:.3f} m/s",
            f"θs {s.theta_s:+.4f} rad · θb {s.theta_b:+.4f} rad · θ̇b {s.theta_b_dot:+.4f} rad/s",
            f"MBP − CP {diff:+.1f} mm · push {s.push_force:+.0f} N",
            f"{pace} · {loop.frame_rate:.0f} frames/s",
        ]
    )


def policy_choices(first: str) -> list[str]:
    """The policies the page offers: the baselines, the shipped agents, and ``first``."""
    names = [*BASELINES, *(f"agent:{n}" for n in shipped_agents())]
    return names if first in names else [first, *names]


class LivePage:
    """The page (module doc) over a ``RealTimeLoop``: viser's server, its scene and controls."""

    def __init__(self, loop: RealTimeLoop, policy: str, host: str = "127.0.0.1", port: int = 8080) -> None:
        viser = require_viser()
        self.loop = loop
        rider = loop.rider
        self.server = server = viser.ViserServer(host=host, port=port, label="unirider live", verbose=False)
        server.scene.set_up_direction("+y")
        # Side on, the wheel left of the middle (the controls take the right of the page).
        server.initial_camera.position = (CAMERA_X, 0.95, 1.9)
        server.initial_camera.look_at = (CAMERA_X, 0.95, 0.0)
        server.gui.configure_theme(control_width="large", dark_mode=False, show_logo=False)
        seg, col, points, point_colours = scene_segments(rider)
        self.lines = server.scene.add_line_segments("/rider", seg, col, thickness=0.012)
        self.marks = server.scene.add_point_cloud(
            "/marks", points, point_colours, point_size=0.05, point_shape="circle", precision="float32"
        )
        gui = server.gui
        self.state = gui.add_markdown(state_text(rider, loop))
        self.policy = gui.add_dropdown("policy", policy_choices(policy), initial_value=policy)
        self.impulse = gui.add_number("impulse (N·s)", 5.0, min=0.0, max=1000.0, step=1.0)
        self.direction = gui.add_dropdown("direction", ("backward", "forward"), initial_value="backward")
        self.push = gui.add_button("Push")
        speeds = rider.speeds
        step = speeds[1] - speeds[0] if len(speeds) > 1 else 1.0
        now = round(rider.snapshot().reference, 6)
        self.speed = gui.add_slider(
            "reference speed (m/s)", speeds[0], speeds[-1] if len(speeds) > 1 else speeds[0] + step, step, now
        )
        self.pause = gui.add_button("Pause")
        self.step = gui.add_button("Step")
        self.replay = gui.add_button("Replay start")
        self.reset = gui.add_button("Reset")
        self.restart = gui.add_checkbox("restart after an episode ends", loop.restart_after is not None)
        t, mbp, cp = rider.plot_data()
        self.plot = gui.add_uplot(
            (t, 1000 * mbp, 1000 * cp),
            ({"label": "t (s)"}, {"label": "MBP (mm)", "stroke": "#2846dc"}, {"label": "CP (mm)", "stroke": "#d22828"}),
            title="MBP and CP, the last 5 s",
            # MBP leaves any range as F → 0 (eq. 3): the plot holds the saddle's neighbourhood.
            scales={"x": {"time": False, "auto": True}, "y": {"auto": False, "range": [-PLOT_MM, PLOT_MM]}},
            aspect=1.5,
        )
        self.message = gui.add_markdown("")
        self._frames = 0
        self._drawn = self._plotted = -1
        self._episode = rider.episode
        self._wire()

    def _wire(self) -> None:
        loop, rider = self.loop, self.loop.rider

        def guarded(action: Any) -> Any:
            def run(_: Any) -> None:
                try:
                    with loop.lock:
                        action()
                    self.message.content = ""
                except (ValueError, OSError, ImportError) as e:  # bad input, an agent that will not load
                    self.message.content = f"**{e}**"

            return run

        self.push.on_click(guarded(lambda: rider.push(float(self.impulse.value), str(self.direction.value))))

        def set_speed() -> None:
            if abs(float(self.speed.value) - rider.snapshot().reference) > 1e-9:  # not the page's own echo
                rider.set_speed(float(self.speed.value))

        self.speed.on_update(guarded(set_speed))

        def switch(_: Any) -> None:
            name = str(self.policy.value)
            self.message.content = f"loading {name} …"
            try:
                prepared = rider.prepare(name)  # beside the ride: it may take a while
            except (ValueError, OSError, ImportError) as e:
                self.message.content = f"**{e}**"
                return
            guarded(lambda: rider.switch(prepared))(None)

        self.policy.on_update(switch)

        def toggle() -> None:
            loop.play(not loop.playing)
            self.pause.label = "Pause" if loop.playing else "Play"

        self.pause.on_click(guarded(toggle))
        self.step.on_click(guarded(loop.request_step))
        self.replay.on_click(guarded(lambda: rider.reset(replay=True)))
        self.reset.on_click(guarded(rider.reset))

        def restart() -> None:
            loop.restart_after = 2.0 if self.restart.value else None

        self.restart.on_update(guarded(restart))

    def draw(self, rider: LiveRider, loop: RealTimeLoop) -> None:
        """Called by the loop each frame (with its lock held): sends what changed."""
        self._frames += 1
        if rider.version != self._drawn:
            seg, col, points, point_colours = scene_segments(rider)
            with self.server.atomic():
                self.lines.points = seg
                if col.shape != self.lines.colors.shape:  # the ticks under the wheel: 12 or 13
                    self.lines.colors = col
                self.marks.points = points
                if point_colours.shape != self.marks.colors.shape:
                    self.marks.colors = point_colours
        if rider.episode != self._episode:  # a new start, at its own speed: the slider follows
            self._episode = rider.episode
            self.speed.value = round(rider.snapshot().reference, 6)
        if self._frames % TEXT_EVERY == 0 or rider.version != self._drawn:
            text = state_text(rider, loop)
            if text != self.state.content:
                self.state.content = text
            if rider.version != self._plotted:
                t, mbp, cp = rider.plot_data()
                self.plot.data = (t, 1000 * mbp, 1000 * cp)
                self._plotted = rider.version
        self._drawn = rider.version

    @property
    def url(self) -> str:
        return f"http://{self.server.get_host()}:{self.server.get_port()}"

    def stop(self) -> None:
        self.server.stop()


def serve(
    policy: str = "trim_lqr",
    task: str = "ride",
    host: str = "127.0.0.1",
    port: int = 8080,
    seed: int = 0,
    config: dict[str, Any] | None = None,
    fps: float = FPS,
    trust: bool = False,
) -> tuple[LivePage, threading.Event, threading.Thread]:
    """Starts the page and its loop on a thread; returns (page, stop, thread): set ``stop``,
    join the thread, then ``page.stop()``."""
    rider = LiveRider(policy, task, seed, config, trust)
    loop = RealTimeLoop(rider, fps=fps)
    page = LivePage(loop, canonical(policy) if is_baseline(policy) else rider.policy.name, host, port)
    loop.on_frame = page.draw
    stop = threading.Event()
    thread = threading.Thread(target=loop.run, args=(stop,), name="unirider-live", daemon=True)
    thread.start()
    return page, stop, thread


def main(argv: Sequence[str] | None = None, prog: str = "unirider-live") -> int:
    ap = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--policy",
        default="trim_lqr",
        help=f"{', '.join(BASELINES)}, agent:NAME, PATH.zip or an RLlib run folder (default trim_lqr)",
    )
    ap.add_argument("--task", default="ride", choices=unirider.TASKS)
    ap.add_argument("--port", type=int, default=8080, help="the page's port (the next free one if taken; 0: any)")
    ap.add_argument("--host", default="127.0.0.1", help="the address to bind (default 127.0.0.1: this machine only)")
    ap.add_argument("--seed", type=int, default=0, help="the starts are those of reset seeds SEED, SEED + 1, …")
    ap.add_argument("--time-limit", type=float, help="seconds an episode lasts (default: the task's)")
    ap.add_argument("--fps", type=float, default=FPS, help=f"frames per second (default {FPS:g})")
    ap.add_argument("--trust", action="store_true", help="load agent folders whose files do not match their manifest")
    args = ap.parse_args(argv)
    if not is_baseline(args.policy):
        limit_torch_threads()
    config = {"time_limit": args.time_limit} if args.time_limit is not None else None
    try:
        page, stop, thread = serve(
            args.policy, args.task, args.host, args.port, args.seed, config, args.fps, args.trust
        )
    except (ValueError, OSError, ImportError) as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2
    print(f"{prog}: {page.loop.rider.policy.name} on {args.task} at {page.url} (Ctrl-C stops)", flush=True)
    try:
        while thread.is_alive():
            thread.join(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        stop.set()
        thread.join(5.0)
        page.stop()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
