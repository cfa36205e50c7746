"""Drawing of the plant for ``render_mode="rgb_array"`` and ``"human"`` (pygame, imported lazily).

The frame has two panels, each to its own scale (a scale bar is drawn in each):

- left, *top view*: the arm from the motor axis to the pendulum pivot (radius l1/2) at angle θ1,
  the arm's travel limits, and the pendulum's shadow on the horizontal plane (length·sin θ2,
  perpendicular to the arm);
- right, *swing plane*: the pendulum at θ2 (0 upright) with its base link and the extension at
  d, to scale, and the stroke marked as the track that the tip travels over d ∈ [0, stroke].

A text strip below gives the simulated time, θ1, θ2, d (and its target) and the motor current
(with a bar against ±i_max).

Lengths drawn: the base link is a slender rod of length 2·ab; the extension is the slender rod
whose inertia about its centre of mass is Ie, i.e. of length √(12·Ie/me), centred at ae + d.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np
from gymnasium.error import DependencyNotInstalled
from numpy.typing import NDArray

from rip_env.errors import InvalidOptionError
from rip_env.params import PlantParams

WIDTH, HEIGHT = 800, 500
"""Frame size [px]: two 400 × 400 panels above a 100 px text strip."""
PANEL = 400
_BG = (250, 250, 247)
_GRID = (215, 215, 210)
_INK = (35, 35, 40)
_ARM = (40, 90, 170)
_BASE = (70, 70, 80)
_EXT = (205, 85, 35)
_TRACK = (240, 200, 170)
_SHADOW = (160, 160, 165)
_LIMIT = (200, 60, 60)


def _import_pygame() -> Any:
    """pygame, or ``DependencyNotInstalled`` saying how to install it."""
    # Keep pygame's greeting off stdout; it would mix into test and benchmark output.
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    try:
        import pygame
    except ImportError as e:
        raise DependencyNotInstalled(
            "rendering needs pygame, which is not installed; run `pip install rip-env[render]`"
        ) from e
    return pygame


def pendulum_geometry(params: PlantParams, extension: float) -> tuple[float, float, float]:
    """(base link end, extension inner end, extension outer end) along the pendulum [m from pivot].

    The extension outer end is the tip, so the pendulum's total length at ``extension`` = d [m].
    """
    base_end = 2.0 * params.base_com
    half = 0.5 * math.sqrt(12.0 * params.extension_inertia / params.extension_mass)
    centre = params.extension_com + extension
    return base_end, max(centre - half, 0.0), max(centre + half, base_end)


class Renderer:
    """Draws frames of the plant; one per env.

    Parameters
    ----------
    render_mode
        ``"rgb_array"`` (``draw`` returns the frame; no display needed) or ``"human"`` (a
        window, refreshed at most ``fps`` times per second; ``draw`` returns ``None``).
    fps
        Frame rate of the human window [1/s].

    Raises
    ------
    gymnasium.error.DependencyNotInstalled
        If pygame is not installed.
    InvalidOptionError
        If ``render_mode`` is not one of the two modes.
    """

    def __init__(self, render_mode: str, fps: float = 50) -> None:
        if render_mode not in ("rgb_array", "human"):
            raise InvalidOptionError(
                f"render_mode: expected 'rgb_array' or 'human', found {render_mode!r}"
            )
        self.pygame = _import_pygame()
        self.render_mode = render_mode
        self.fps = float(fps)
        pg = self.pygame
        pg.font.init()
        self._font = pg.font.Font(None, 26)
        self._small = pg.font.Font(None, 20)
        self._surface = pg.Surface((WIDTH, HEIGHT))
        self._window: Any = None
        self._clock: Any = None

    # ------------------------------------------------------------------ public
    def draw(
        self,
        theta1: float,
        theta2: float,
        extension: float,
        params: PlantParams,
        current: float,
        *,
        time: float | None = None,
        extension_target: float | None = None,
    ) -> NDArray[np.uint8] | None:
        """Draw one frame.

        Parameters
        ----------
        theta1, theta2
            Arm and pendulum angles [rad] (θ2 = 0 upright).
        extension
            d [m].
        params
            The plant's geometry (arm length, link lengths, stroke, travel, i_max).
        current
            Motor current [A] (shown as text and a bar).
        time
            Simulated time [s] since the reset, shown in the text strip (``None``: not shown).
        extension_target
            The extension profile's target [m], shown beside d (``None``: not shown).

        Returns
        -------
        The frame, shape (HEIGHT, WIDTH, 3), dtype uint8, in ``rgb_array`` mode; ``None`` in
        ``human`` mode.
        """
        s = self._surface
        s.fill(_BG)
        self._top_view(theta1, theta2, extension, params)
        self._swing_plane(theta2, extension, params)
        self._text(theta1, theta2, extension, params, current, time, extension_target)
        if self.render_mode == "rgb_array":
            return np.transpose(np.array(self.pygame.surfarray.array3d(s), dtype=np.uint8), (1, 0, 2))
        self._show()
        return None

    def close(self) -> None:
        """Close the window (if any). Safe to call more than once."""
        if self._window is not None:
            self.pygame.display.quit()
            self._window = None

    # ------------------------------------------------------------------ panels
    def _scale_bar(self, x0: int, y0: int, scale: float) -> None:
        pg = self.pygame
        length = 0.25 if scale * 0.25 >= 30 else 0.5
        px = int(round(length * scale))
        pg.draw.line(self._surface, _INK, (x0, y0), (x0 + px, y0), 2)
        for x in (x0, x0 + px):
            pg.draw.line(self._surface, _INK, (x, y0 - 4), (x, y0 + 4), 2)
        self._label(f"{length:g} m", (x0 + px + 6, y0 - 7), self._small)

    def _label(self, text: str, pos: tuple[float, float], font: Any, colour: tuple[int, int, int] = _INK) -> None:
        self._surface.blit(font.render(text, True, colour), (int(pos[0]), int(pos[1])))

    def _top_view(self, theta1: float, theta2: float, extension: float, p: PlantParams) -> None:
        pg = self.pygame
        s = self._surface
        cx, cy = PANEL // 2, PANEL // 2 + 10
        radius = 0.5 * p.arm_length
        # The arm fills the panel; the long pendulum's shadow may leave it and is clipped.
        scale = 110.0 / radius
        s.set_clip(pg.Rect(0, 0, PANEL, PANEL))
        self._label("top view (arm, θ1)", (10, 8), self._font)
        pg.draw.circle(s, _GRID, (cx, cy), int(radius * scale), 1)
        # Travel limits: rays at ±arm_travel; at a full half turn both meet behind the axis.
        for sgn in (-1.0, 1.0):
            a = sgn * min(p.arm_travel, math.pi)
            r0, r1 = 0.8 * radius * scale, 1.2 * radius * scale
            pg.draw.line(
                s, _LIMIT,
                (cx + r0 * math.sin(a), cy - r0 * math.cos(a)),
                (cx + r1 * math.sin(a), cy - r1 * math.cos(a)), 3,
            )
        # θ1 = 0 points up the panel; positive θ1 turns clockwise as seen from above the motor.
        ux, uy = math.sin(theta1), -math.cos(theta1)
        pivot = (cx + radius * scale * ux, cy + radius * scale * uy)
        _, _, tip = pendulum_geometry(p, extension)
        # Shadow of the pendulum: it swings in the plane perpendicular to the arm.
        shadow = tip * math.sin(theta2) * scale
        end = (pivot[0] - uy * shadow, pivot[1] + ux * shadow)
        pg.draw.line(s, _SHADOW, pivot, end, 5)
        pg.draw.line(s, _ARM, (cx, cy), pivot, 10)
        pg.draw.circle(s, _INK, (cx, cy), 12)
        pg.draw.circle(s, _BASE, (int(pivot[0]), int(pivot[1])), 8)
        self._scale_bar(14, PANEL - 18, scale)
        self._label("grey: pendulum seen from above", (14, PANEL - 66), self._small, _SHADOW)
        self._label(f"red: arm travel ±{p.arm_travel:.2f} rad", (14, PANEL - 46), self._small, _LIMIT)
        s.set_clip(None)

    def _swing_plane(self, theta2: float, extension: float, p: PlantParams) -> None:
        pg = self.pygame
        s = self._surface
        x_off = PANEL
        cx, cy = x_off + PANEL // 2, PANEL // 2 + 10
        base_end, ext_in, tip = pendulum_geometry(p, extension)
        _, _, tip_min = pendulum_geometry(p, 0.0)
        _, _, tip_max = pendulum_geometry(p, p.stroke)
        scale = 170.0 / tip_max
        self._label("swing plane (pendulum, θ2, d)", (x_off + 10, 8), self._font)
        pg.draw.line(s, _GRID, (x_off, 0), (x_off, PANEL), 1)
        pg.draw.circle(s, _GRID, (cx, cy), int(tip_max * scale), 1)
        pg.draw.line(s, _GRID, (cx, cy - int(tip_max * scale)), (cx, cy + int(tip_max * scale)), 1)
        # Unit vector along the pendulum: θ2 = 0 is straight up, positive θ2 leans right.
        ux, uy = math.sin(theta2), -math.cos(theta2)

        def at(r: float) -> tuple[float, float]:
            return cx + r * scale * ux, cy + r * scale * uy

        # Stroke: the track the tip covers from d = 0 to d = stroke, drawn beside the pendulum.
        nx, ny = -uy * 12.0, ux * 12.0
        a, b = at(tip_min), at(tip_max)
        pg.draw.line(s, _TRACK, (a[0] + nx, a[1] + ny), (b[0] + nx, b[1] + ny), 6)
        for q in (a, b):
            pg.draw.line(s, _EXT, (q[0] + 0.4 * nx, q[1] + 0.4 * ny), (q[0] + 1.6 * nx, q[1] + 1.6 * ny), 2)
        # The rack joins base link and extension, so the pendulum reads as one body.
        pg.draw.line(s, _BASE, at(0.0), at(tip), 2)
        pg.draw.line(s, _EXT, at(ext_in), at(tip), 7)
        pg.draw.line(s, _BASE, at(0.0), at(base_end), 11)
        pg.draw.circle(s, _EXT, [int(v) for v in at(tip)], 6)
        # The arm, seen end-on, carries the pivot.
        pg.draw.rect(s, _ARM, (cx - 16, cy - 6, 32, 12))
        pg.draw.circle(s, _INK, (cx, cy), 5)
        self._scale_bar(x_off + 14, PANEL - 18, scale)
        self._label(
            f"length {tip:.3f} m; pale band: tip over the {p.stroke:g} m stroke",
            (x_off + 14, PANEL - 46), self._small, _EXT,
        )

    def _text(
        self, theta1: float, theta2: float, extension: float, p: PlantParams, current: float,
        time: float | None = None, extension_target: float | None = None,
    ) -> None:
        pg = self.pygame
        s = self._surface
        y = PANEL + 12
        pg.draw.line(s, _GRID, (0, PANEL), (WIDTH, PANEL), 1)
        th2w = (theta2 + math.pi) % (2.0 * math.pi) - math.pi
        x_off = PANEL + 14
        self._label(f"θ1 = {theta1:+.3f} rad ({math.degrees(theta1):+7.1f}°)", (14, y), self._font)
        self._label(f"θ2 = {th2w:+.3f} rad ({math.degrees(th2w):+7.1f}°)", (14, y + 30), self._font)
        d_text = f"d = {extension:.3f} m of {p.stroke:g} m"
        if extension_target is not None:
            d_text += f" (target {extension_target:.3f} m)"
        self._label(d_text, (x_off, y), self._font)
        if time is not None:
            self._label(f"t = {time:6.2f} s (simulated)", (14, y + 60), self._font)
        self._label(f"i = {current:+.2f} A", (x_off, y + 30), self._font)
        # Current bar against ±i_max.
        bx, by, bw, bh = x_off + 130, y + 32, 190, 14
        pg.draw.rect(s, _GRID, (bx, by, bw, bh), 1)
        mid = bx + bw // 2
        frac = max(-1.0, min(1.0, current / p.current_max))
        w = int(round(frac * bw / 2))
        pg.draw.rect(s, _ARM, (min(mid, mid + w), by + 2, abs(w), bh - 4))
        pg.draw.line(s, _INK, (mid, by - 2), (mid, by + bh + 2), 1)
        self._label(f"±{p.current_max:g} A", (bx + bw + 6, by), self._small)

    # ------------------------------------------------------------------ window
    def _show(self) -> None:
        pg = self.pygame
        if self._window is None:
            pg.display.init()
            pg.display.set_caption("RotaryPendulumExtensible-v0")
            self._window = pg.display.set_mode((WIDTH, HEIGHT))
            self._clock = pg.time.Clock()
        # Keep the window responsive; the env has no other place to drain events.
        pg.event.pump()
        self._window.blit(self._surface, (0, 0))
        pg.display.flip()
        self._clock.tick(self.fps)
