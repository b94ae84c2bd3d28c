"""Stick-figure frames of a rider, drawn with Pillow; a matplotlib window for ``"human"``.

The camera follows the wheel; the ground (with a tick every 25 cm) moves under it. The
saddle is drawn from the seat-post top along its surface, with the CP (red) and the MBP
(blue) marked on it.
"""

from __future__ import annotations

import logging
import math
import os
import sys
from typing import Any

import numpy as np
from PIL import Image, ImageDraw

__all__ = ["Renderer", "display_available"]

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
        model = self.model if model is None else model
        p = self.params if model is self.model else model.params
        q = np.asarray(q, dtype=np.float64)
        pos = model.positions(q)
        ss, s = self.ss, self.scale
        img = Image.new("RGB", (self.width * ss, self.height * ss), _BACKGROUND)
        d = ImageDraw.Draw(img)
        x0 = float(pos["wheel"][0])
        px = lambda v: self._px(v, x0)  # noqa: E731
        lw = lambda w: max(1, round(w * ss))  # noqa: E731

        # Ground, moving under the wheel: ticks every 0.25 m of world x.
        d.line([(0, self.ground_px), (self.width * ss, self.ground_px)], fill=_GROUND, width=lw(2))
        half_view = self.width * ss / 2 / s
        first = math.floor((x0 - half_view) / 0.25)
        for k in range(first, first + int(2 * half_view / 0.25) + 2):
            x = px(np.array([k * 0.25, 0.0]))[0]
            d.line([(x, self.ground_px), (x - 8 * ss, self.ground_px + 10 * ss)], fill=_GROUND, width=lw(1))

        # Wheel with spokes turning with θw, and the crank through the axle.
        wheel = px(pos["wheel"])
        r = p["r_w"] * s
        d.ellipse([wheel[0] - r, wheel[1] - r, wheel[0] + r, wheel[1] + r], outline=_WHEEL, width=lw(4))
        for k in range(6):
            a = q[0] + k * math.pi / 3
            d.line([wheel, (wheel[0] + r * math.sin(a), wheel[1] - r * math.cos(a))], fill=(170, 170, 170), width=lw(1))
        d.line([px(pos["pedal_L"]), px(pos["pedal_R"])], fill=_WHEEL, width=lw(3))

        # Frame (seat post) and saddle, tangent t(θs) = (cos θs, −sin θs).
        ts, ns = np.array([math.cos(q[1]), -math.sin(q[1])]), np.array([math.sin(q[1]), math.cos(q[1])])
        seat = np.asarray(pos["wheel"]) + p["l_s"] * ns
        d.line([wheel, px(seat)], fill=_FRAME, width=lw(3))
        half = p["saddle_half_length"]
        d.line([px(seat - half * ts), px(seat + half * ts)], fill=_SADDLE, width=lw(5))

        # Hip: its rolling arc (radius R about the arc centre) around the contact point.
        contact = np.asarray(pos["saddle_contact"])
        centre = contact + p["R"] * ns
        c = px(centre)
        rr = p["R"] * s
        down = math.degrees(math.atan2(px(contact)[1] - c[1], px(contact)[0] - c[0]))
        d.arc([c[0] - rr, c[1] - rr, c[0] + rr, c[1] + rr], down - 55, down + 55, fill=_HIP, width=lw(4))
        d.line([px(pos["hip_joint"]), c], fill=_HIP, width=lw(2))

        # Legs: pedal → knee → hip joint.
        for side, colour in zip("LR", _LEG):
            d.line(
                [px(pos[f"pedal_{side}"]), px(pos[f"knee_{side}"]), px(pos["hip_joint"])],
                fill=colour,
                width=lw(4),
                joint="curve",
            )
            k = px(pos[f"knee_{side}"])
            d.ellipse([k[0] - 3 * ss, k[1] - 3 * ss, k[0] + 3 * ss, k[1] + 3 * ss], fill=colour)

        # Upper body from the hip joint through its CoG, with a head.
        joint = np.asarray(pos["hip_joint"])
        top = joint + 2.0 * (np.asarray(pos["body"]) - joint)
        d.line([px(joint), px(top)], fill=_BODY, width=lw(7))
        eb = (top - joint) / max(np.linalg.norm(top - joint), 1e-9)
        head = px(top + 0.11 * eb)
        hr = 0.1 * s
        d.ellipse([head[0] - hr, head[1] - hr, head[0] + hr, head[1] + hr], outline=_BODY, width=lw(3))

        # CP and MBP on the saddle surface, measured along t(θs) from the seat-post top.
        for value, colour in ((cp, _CP), (mbp, _MBP)):
            if math.isfinite(value):
                m = px(seat + max(-2 * half, min(2 * half, value)) * ts)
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
