"""Stick-figure frames of a rider, drawn with Pillow; a matplotlib window for ``"human"``.

The camera follows the wheel; the ground (with a tick every 25 cm) moves under it. The
saddle is drawn from the seat-post top along its surface, with the CP (red) and the MBP
(blue) marked on it.

The figure itself (``rider_figure``: wheel, crank, seat post and saddle, hip arc, legs, upper
body, in metres, from the core's ``Model.positions``) is one object that every drawing of a
rider reads: these frames, the Rerun recordings and the live page.
"""

from __future__ import annotations

import logging
import math
import os
import sys
from dataclasses import dataclass
from typing import Any

import numpy as np
from PIL import Image, ImageDraw

__all__ = ["PART_COLOURS", "Renderer", "RiderFigure", "display_available", "ground_ticks", "rider_figure"]

#: Half the angle of the hip's arc drawn around its saddle contact (rad).
HIP_ARC_HALF = math.radians(55.0)
#: Spokes drawn on the wheel (they turn with θw).
SPOKES = 6
#: The ground's ticks: one every this many metres of world x.
TICK_SPACING = 0.25
#: Head radius (m), and how far its centre sits beyond the body line's top.
HEAD_RADIUS = 0.1
HEAD_OFFSET = 0.11

_BACKGROUND = (250, 250, 247)
_GROUND = (120, 110, 100)
_FRAME = (60, 60, 60)
_WHEEL = (40, 40, 40)
_SADDLE = (30, 30, 30)
_HIP = (150, 90, 40)
_BODY = (40, 90, 160)
_LEG = ((30, 140, 90), (200, 120, 40))  # left, right
_CP = (210, 40, 40)
_MBP = (40, 70, 220)
_TEXT = (20, 20, 20)
#: The colour of each part of ``RiderFigure.strips``, and of the ground and the CP and MBP marks.
PART_COLOURS = {
    "wheel": _WHEEL,
    "crank": _WHEEL,
    "seat_post": _FRAME,
    "saddle": _SADDLE,
    "hip": _HIP,
    "leg_L": _LEG[0],
    "leg_R": _LEG[1],
    "body": _BODY,
    "ground": _GROUND,
    "cp": _CP,
    "mbp": _MBP,
}


def display_available() -> bool:
    """Whether a window can be opened (always on macOS/Windows; X11 or Wayland on Linux)."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


#: The largest frame side and supersampling the renderer takes (a frame is drawn at their product).
MAX_SIZE = 8192
MAX_SUPERSAMPLE = 8


def _count(name: str, value: Any, hi: int) -> int:
    """An integer argument in [1, hi], refused (``ValueError``) naming it otherwise."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or not 1 <= value <= hi:
        raise ValueError(f"{name} = {value!r} must be an integer from 1 to {hi}")
    return int(value)


def _arc(centre: np.ndarray, radius: float, start: float, stop: float, n: int) -> np.ndarray:
    """(n, 2) points of the arc from angle ``start`` to ``stop`` (rad, counter-clockwise)."""
    a = np.linspace(start, stop, n)
    return centre + radius * np.stack([np.cos(a), np.sin(a)], axis=1)


@dataclass(frozen=True)
class RiderFigure:
    """A rider's stick figure in world coordinates (m; x forward, y up): the points of the
    core's kinematics (``Model.positions``) plus the lines the drawing adds between them."""

    wheel: np.ndarray  # the axle
    wheel_radius: float
    spokes: np.ndarray  # (SPOKES, 2) rim ends of the spokes, from the axle
    pedals: tuple[np.ndarray, np.ndarray]  # left, right: the crank runs between them
    seat: np.ndarray  # the seat-post top, where the saddle's coordinate is measured from
    saddle_tangent: np.ndarray  # t(θs) = (cos θs, −sin θs)
    saddle_half_length: float
    contact: np.ndarray  # the hip's contact point on the saddle
    hip_centre: np.ndarray  # the centre of the hip's rolling arc
    hip_radius: float
    hip_arc: tuple[float, float]  # its drawn span (rad, counter-clockwise)
    hip_joint: np.ndarray
    knees: tuple[np.ndarray, np.ndarray]
    body_top: np.ndarray  # the upper body's line, from the hip joint through its CoG
    body_cog: np.ndarray
    head: np.ndarray  # the head's centre
    cp: np.ndarray | None  # the CP and the MBP on the saddle surface (None where not finite)
    mbp: np.ndarray | None

    @property
    def saddle(self) -> tuple[np.ndarray, np.ndarray]:
        half = self.saddle_half_length * self.saddle_tangent
        return self.seat - half, self.seat + half

    def leg(self, side: int) -> np.ndarray:
        """(3, 2) pedal → knee → hip joint of leg ``side`` (0 left, 1 right)."""
        return np.stack([self.pedals[side], self.knees[side], self.hip_joint])

    def strips(self, circle_points: int = 48) -> dict[str, list[np.ndarray]]:
        """The figure as polylines (each an (n, 2) array), by part: ``wheel`` (rim, spokes),
        ``crank`` (pedal to pedal), ``seat_post``, ``saddle``, ``hip`` (arc, link to the joint),
        ``leg_L`` and ``leg_R`` (pedal, knee, hip joint: shank and thigh), ``body`` (trunk, head)."""
        full = 2 * math.pi
        return {
            "wheel": [
                _arc(self.wheel, self.wheel_radius, 0.0, full, circle_points),
                *(np.stack([self.wheel, end]) for end in self.spokes),
            ],
            "crank": [np.stack(self.pedals)],
            "seat_post": [np.stack([self.wheel, self.seat])],
            "saddle": [np.stack(self.saddle)],
            "hip": [
                _arc(self.hip_centre, self.hip_radius, *self.hip_arc, max(8, circle_points // 4)),
                np.stack([self.hip_joint, self.hip_centre]),
            ],
            "leg_L": [self.leg(0)],
            "leg_R": [self.leg(1)],
            "body": [np.stack([self.hip_joint, self.body_top]), _arc(self.head, HEAD_RADIUS, 0.0, full, circle_points)],
        }


def rider_figure(
    model: Any, q: np.ndarray, cp: float = math.nan, mbp: float = math.nan, positions: dict | None = None
) -> RiderFigure:
    """The figure of a rider of ``model`` (a :class:`unirider.Model`) at q = (θw, θs, θh, θb),
    with the CP and MBP (m along the saddle from the seat-post top, clamped to twice the
    saddle's half length) marked where finite. ``positions``: ``model.positions(q)``, if at hand."""
    p = model.params
    q = np.asarray(q, dtype=np.float64)
    pos = model.positions(q) if positions is None else positions
    wheel = np.asarray(pos["wheel"], dtype=np.float64)
    spoke_angles = q[0] + np.arange(SPOKES) * (2 * math.pi / SPOKES)
    spokes = wheel + p["r_w"] * np.stack([np.sin(spoke_angles), np.cos(spoke_angles)], axis=1)
    ts = np.array([math.cos(q[1]), -math.sin(q[1])])
    ns = np.array([math.sin(q[1]), math.cos(q[1])])
    seat = wheel + p["l_s"] * ns
    half = p["saddle_half_length"]
    contact = np.asarray(pos["saddle_contact"], dtype=np.float64)
    centre = contact + p["R"] * ns
    down = math.atan2(contact[1] - centre[1], contact[0] - centre[0])
    joint = np.asarray(pos["hip_joint"], dtype=np.float64)
    cog = np.asarray(pos["body"], dtype=np.float64)
    top = joint + 2.0 * (cog - joint)
    eb = (top - joint) / max(float(np.linalg.norm(top - joint)), 1e-9)

    def on_saddle(value: float) -> np.ndarray | None:
        return seat + max(-2 * half, min(2 * half, value)) * ts if math.isfinite(value) else None

    return RiderFigure(
        wheel=wheel,
        wheel_radius=float(p["r_w"]),
        spokes=spokes,
        pedals=(np.asarray(pos["pedal_L"], dtype=np.float64), np.asarray(pos["pedal_R"], dtype=np.float64)),
        seat=seat,
        saddle_tangent=ts,
        saddle_half_length=float(half),
        contact=contact,
        hip_centre=centre,
        hip_radius=float(p["R"]),
        hip_arc=(down - HIP_ARC_HALF, down + HIP_ARC_HALF),
        hip_joint=joint,
        knees=(np.asarray(pos["knee_L"], dtype=np.float64), np.asarray(pos["knee_R"], dtype=np.float64)),
        body_top=top,
        body_cog=cog,
        head=top + HEAD_OFFSET * eb,
        cp=on_saddle(cp),
        mbp=on_saddle(mbp),
    )


def ground_ticks(x_min: float, x_max: float) -> np.ndarray:
    """The world x of the ground's ticks between ``x_min`` and ``x_max`` (one every ``TICK_SPACING``)."""
    return np.arange(math.ceil(x_min / TICK_SPACING), math.floor(x_max / TICK_SPACING) + 1) * TICK_SPACING


class Renderer:
    """Draws riders of a :class:`unirider.Model` as (height, width, 3) uint8 frames: ``width``
    and ``height`` in pixels (1 to ``MAX_SIZE``), drawn ``supersample`` times larger (1 to
    ``MAX_SUPERSAMPLE``) and scaled down; ``fps`` (> 0) is the window's frame rate."""

    def __init__(
        self, model: Any, width: int = 480, height: int = 480, fps: float = 100.0, supersample: int = 2
    ) -> None:
        self.width, self.height = _count("width", width, MAX_SIZE), _count("height", height, MAX_SIZE)
        self.ss = _count("supersample", supersample, MAX_SUPERSAMPLE)
        if isinstance(fps, (bool, np.bool_)) or not isinstance(fps, (int, float, np.integer, np.floating)):
            raise ValueError(f"fps = {fps!r} must be a number > 0")
        if not (math.isfinite(fps) and fps > 0):
            raise ValueError(f"fps = {fps!r} must be a finite number > 0")
        self.model = model
        self.params = model.params
        self.fps = fps
        # 1.9 m of height in view: the head of a 1.70 m rider on the saddle is near 1.75 m.
        self.scale = self.height * self.ss / 1.9
        self.ground_px = self.height * self.ss * 0.93
        self._figure: Any = None
        self._image: Any = None
        self._warned = False

    def _px(self, point: np.ndarray, x0: float) -> tuple[float, float]:
        """World (x, y) [m] to image pixels, with the wheel axle at x0 in the middle."""
        return (
            self.width * self.ss / 2 + (float(point[0]) - x0) * self.scale,
            self.ground_px - float(point[1]) * self.scale,
        )

    def draw(
        self, q: np.ndarray, cp: float = math.nan, mbp: float = math.nan, text: str = "", model: Any = None
    ) -> np.ndarray:
        """One frame of the rider at q = (θw, θs, θh, θb), of ``model`` (default: the renderer's)."""
        fig = rider_figure(self.model if model is None else model, q, cp, mbp)
        ss, s = self.ss, self.scale
        img = Image.new("RGB", (self.width * ss, self.height * ss), _BACKGROUND)
        d = ImageDraw.Draw(img)
        x0 = float(fig.wheel[0])

        def px(v: np.ndarray) -> np.ndarray:
            return self._px(v, x0)

        def lw(w: float) -> int:
            return max(1, round(w * ss))

        # Ground, moving under the wheel: ticks every 0.25 m of world x.
        d.line([(0, self.ground_px), (self.width * ss, self.ground_px)], fill=_GROUND, width=lw(2))
        half_view = self.width * ss / 2 / s
        for x_world in ground_ticks(x0 - half_view - TICK_SPACING, x0 + half_view + TICK_SPACING):
            x = px(np.array([x_world, 0.0]))[0]
            d.line([(x, self.ground_px), (x - 8 * ss, self.ground_px + 10 * ss)], fill=_GROUND, width=lw(1))

        # Wheel with spokes turning with θw, and the crank through the axle.
        wheel = px(fig.wheel)
        r = fig.wheel_radius * s
        d.ellipse([wheel[0] - r, wheel[1] - r, wheel[0] + r, wheel[1] + r], outline=_WHEEL, width=lw(4))
        for end in fig.spokes:
            d.line([wheel, px(end)], fill=(170, 170, 170), width=lw(1))
        d.line([px(fig.pedals[0]), px(fig.pedals[1])], fill=_WHEEL, width=lw(3))

        # Frame (seat post) and saddle, tangent t(θs) = (cos θs, −sin θs).
        d.line([wheel, px(fig.seat)], fill=_FRAME, width=lw(3))
        d.line([px(end) for end in fig.saddle], fill=_SADDLE, width=lw(5))

        # Hip: its rolling arc (radius R about the arc centre) around the contact point.
        c = px(fig.hip_centre)
        rr = fig.hip_radius * s
        # Pillow's angles run clockwise on the image (y down): the world's span, mirrored.
        start, stop = (-math.degrees(a) for a in reversed(fig.hip_arc))
        d.arc([c[0] - rr, c[1] - rr, c[0] + rr, c[1] + rr], start, stop, fill=_HIP, width=lw(4))
        d.line([px(fig.hip_joint), c], fill=_HIP, width=lw(2))

        # Legs: pedal → knee → hip joint.
        for side, colour in enumerate(_LEG):
            d.line([px(v) for v in fig.leg(side)], fill=colour, width=lw(4), joint="curve")
            k = px(fig.knees[side])
            d.ellipse([k[0] - 3 * ss, k[1] - 3 * ss, k[0] + 3 * ss, k[1] + 3 * ss], fill=colour)

        # Upper body from the hip joint through its CoG, with a head.
        d.line([px(fig.hip_joint), px(fig.body_top)], fill=_BODY, width=lw(7))
        head = px(fig.head)
        hr = HEAD_RADIUS * s
        d.ellipse([head[0] - hr, head[1] - hr, head[0] + hr, head[1] + hr], outline=_BODY, width=lw(3))

        # CP and MBP on the saddle surface, measured along t(θs) from the seat-post top.
        for point, colour in ((fig.cp, _CP), (fig.mbp, _MBP)):
            if point is not None:
                m = px(point)
                rad = 5 * ss
                d.ellipse([m[0] - rad, m[1] - rad, m[0] + rad, m[1] + rad], fill=colour)
        if text:
            d.text((8 * ss, 6 * ss), text, fill=_TEXT, font_size=13 * ss)
        if ss > 1:
            img = img.resize((self.width, self.height), Image.Resampling.LANCZOS)
        return np.asarray(img, dtype=np.uint8)

    def draw_rider(self, batch: Any, i: int, states: np.ndarray | None = None) -> np.ndarray:
        """The frame of rider i of a :class:`unirider._core.Batch`."""
        names = batch.info_names
        info = batch.info[i]
        states = batch.states() if states is None else states
        speed = info[names.index("speed")]
        t = info[names.index("time")]
        text = f"t = {t:5.2f} s   v = {speed:+.2f} m/s   CP (red) / MBP (blue)"
        model = None
        if batch.config.get("bodies") is not None:
            # Riders of different bodies: each is drawn with its own episode's parameters.
            from unirider._core import Model

            model = Model(batch.rider_params(i))
            text += f"   {info[names.index('height')]:.2f} m, {info[names.index('mass')]:.0f} kg"
        return self.draw(states[i, :4], info[names.index("cp")], info[names.index("mbp")], text, model)

    def show(self, frame: np.ndarray) -> None:
        """Shows a frame in a matplotlib window (nothing, with one warning, without a display)."""
        if not display_available():
            if not self._warned:
                # A log record, not a warning: headless runs (CI, check_env) stay warning-free.
                logging.getLogger("unirider").warning(
                    "render_mode='human' needs a display (DISPLAY/WAYLAND_DISPLAY is not set): nothing is shown"
                )
                self._warned = True
            return
        import matplotlib.pyplot as plt

        if self._figure is None or not plt.fignum_exists(self._figure.number):
            plt.ion()
            self._figure = plt.figure("unirider", figsize=(self.width / 100, self.height / 100), dpi=100)
            ax = self._figure.add_axes((0, 0, 1, 1))
            ax.set_axis_off()
            self._image = ax.imshow(frame)
        else:
            self._image.set_data(frame)
        self._figure.canvas.draw_idle()
        plt.pause(1.0 / self.fps)

    def close(self) -> None:
        if self._figure is not None:
            import matplotlib.pyplot as plt

            plt.close(self._figure)
            self._figure = None
            self._image = None
