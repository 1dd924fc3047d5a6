"""Scenario terrain as solid primitives, and the true terrain height at any (x, y).

The scenario's terrain list (format in `shared/scenario.py`) becomes boxes, wedges and
heightfields; `services.sim.world` builds the same primitives in pybullet, so the height
function here is what the physics stands on. A flat floor at z = 0 is always there.

Decisions (the scenario format leaves them open):
- box: `yaw_deg` is optional (0); its top face is the height over its footprint.
- ramp: occupies [start, start + length_m] along `axis` (x or y, rising towards +; -x or -y
  rising from `start` towards -; the start key is `start_x_m` / `start_y_m`, the lateral
  centre `y_m` / `x_m`, default 0) and `width_m` across.
  Its height rises at `angle_deg` from 0 at the start until it reaches `top_m`, then stays
  flat to the end (a pitched box and a box, both proper solids). If top_m is not reached
  within length_m, the slope ends at length_m tan(angle) and its far face leans back down to
  the floor (see `Wedge`).
- rubble: `count` boxes, each with a footprint side in `size_m` (x and y drawn separately), a
  height in `height_m`, a yaw in [0, 180) deg and a centre uniform in `area_m` ([[x0, y0],
  [x1, y1]]), all from numpy's default_rng(seed), standing on the floor.
- heightfield: `heights_m[j][i]` is the height at (origin_x + i cell_m, origin_y + j cell_m)
  (rows along y, columns along x); between samples the surface is Bullet's triangulation
  (each cell split along the diagonal from (i + 1, j) to (i, j + 1)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Box:
    """A solid box: centre (m, world), size (m), yaw (rad)."""

    center: tuple[float, float, float]
    size: tuple[float, float, float]
    yaw: float = 0.0


@dataclass(frozen=True)
class Wedge:
    """A ramp's slope: rises from 0 at `start` (the centre of its low edge, m) to `rise` (m)
    over `run` (m) in direction `yaw` (rad), `width` (m) across. It is built as a box pitched
    up by the slope angle, buried below the floor except for a triangular prism: the slope,
    then the box's end face leaning back down to the floor over `lean` = rise tan(angle)."""

    start: tuple[float, float]
    yaw: float
    run: float
    width: float
    rise: float

    @property
    def lean(self) -> float:
        return self.rise * self.rise / self.run

    def slab(self) -> tuple[tuple[float, float, float], tuple[float, float, float], float]:
        """The pitched box: (centre, size, pitch angle up along `yaw`). Its top face is the
        slope; its thickness rise / cos(angle) puts its far bottom edge on the floor."""
        angle = math.atan2(self.rise, self.run)
        along = (self.run + self.lean) / 2
        center = (
            self.start[0] + along * math.cos(self.yaw),
            self.start[1] + along * math.sin(self.yaw),
            0.0,
        )
        size = (math.hypot(self.run, self.rise), self.width, self.rise / math.cos(angle))
        return center, size, angle


@dataclass(frozen=True)
class Heightfield:
    """Height samples `heights[j, i]` at (origin + (i, j) * cell) (m)."""

    origin: tuple[float, float]
    cell: float
    heights: np.ndarray

    @property
    def center(self) -> tuple[float, float, float]:
        """Where pybullet's heightfield shape goes: it is centred on its footprint and on the
        middle of its height range (REFERENCE.md)."""
        ny, nx = self.heights.shape
        return (
            self.origin[0] + (nx - 1) * self.cell / 2,
            self.origin[1] + (ny - 1) * self.cell / 2,
            float(self.heights.min() + self.heights.max()) / 2,
        )


@dataclass(frozen=True)
class Terrain:
    boxes: tuple[Box, ...] = ()
    wedges: tuple[Wedge, ...] = ()
    fields: tuple[Heightfield, ...] = ()


_GRID_SLACK = 1e-9  # in cells: the border samples count as inside despite rounding


class TerrainError(ValueError):
    """A terrain entry that cannot be built."""


def _box(t: dict[str, Any]) -> list[Box]:
    c, s = t["center_m"], t["size_m"]
    return [Box(tuple(map(float, c)), tuple(map(float, s)), math.radians(t.get("yaw_deg", 0.0)))]


RAMP_AXES = {"x": 0.0, "y": math.pi / 2, "-x": math.pi, "-y": -math.pi / 2}


def _ramp(t: dict[str, Any]) -> tuple[list[Wedge], list[Box]]:
    axis = t.get("axis", "x")
    if axis not in RAMP_AXES:
        raise TerrainError(f"ramp axis must be one of {list(RAMP_AXES)}, got {axis!r}")
    name = axis.lstrip("-")
    cross = "y" if name == "x" else "x"
    start, lateral = float(t[f"start_{name}_m"]), float(t.get(f"{cross}_m", 0.0))
    length, width = float(t["length_m"]), float(t["width_m"])
    slope = math.tan(math.radians(float(t["angle_deg"])))
    top = float(t["top_m"])
    if slope <= 0 or length <= 0 or width <= 0 or top <= 0:
        raise TerrainError(f"ramp needs positive angle, length, width and top: {t}")
    run = min(length, top / slope)  # the sloped part's length
    yaw = RAMP_AXES[axis]
    sign = -1.0 if axis.startswith("-") else 1.0

    def xy(along: float) -> tuple[float, float]:
        a = start + sign * along
        return (a, lateral) if name == "x" else (lateral, a)

    wedges = [Wedge(xy(0.0), yaw, run, width, run * slope)]
    flat = length - run
    if flat <= 0:
        return wedges, []
    size = (flat, width, top) if name == "x" else (width, flat, top)
    return wedges, [Box((*xy(run + flat / 2), top / 2), size)]


def _rubble(t: dict[str, Any]) -> list[Box]:
    rng = np.random.default_rng(int(t["seed"]))
    (x0, y0), (x1, y1) = t["area_m"]
    n = int(t["count"])
    xy = rng.uniform([x0, y0], [x1, y1], size=(n, 2))
    sides = rng.uniform(*t["size_m"], size=(n, 2))
    heights = rng.uniform(*t["height_m"], size=n)
    yaws = rng.uniform(0.0, math.pi, size=n)
    return [
        Box((float(x), float(y), float(h) / 2), (float(sx), float(sy), float(h)), float(a))
        for (x, y), (sx, sy), h, a in zip(xy, sides, heights, yaws, strict=True)
    ]


def _heightfield(t: dict[str, Any]) -> Heightfield:
    heights = np.asarray(t["heights_m"], dtype=float)
    if heights.ndim != 2 or min(heights.shape) < 2:
        raise TerrainError("heightfield heights_m must be at least 2 x 2 samples")
    ox, oy = t["origin_m"]
    return Heightfield((float(ox), float(oy)), float(t["cell_m"]), heights)


def build_terrain(entries: list[dict[str, Any]]) -> Terrain:
    """Scenario terrain entries -> primitives."""
    boxes: list[Box] = []
    wedges: list[Wedge] = []
    fields: list[Heightfield] = []
    for i, t in enumerate(entries):
        try:
            kind = t["type"]
            if kind == "box":
                boxes += _box(t)
            elif kind == "ramp":
                w, b = _ramp(t)
                wedges += w
                boxes += b
            elif kind == "rubble":
                boxes += _rubble(t)
            elif kind == "heightfield":
                fields.append(_heightfield(t))
            else:
                raise TerrainError(f"unknown terrain type {kind!r}")
        except (KeyError, TypeError, ValueError) as exc:
            raise TerrainError(f"terrain[{i}] ({t.get('type')}): {exc!r}") from None
    return Terrain(tuple(boxes), tuple(wedges), tuple(fields))


def _local(x: np.ndarray, y: np.ndarray, origin: tuple, yaw: float) -> np.ndarray:
    """World (x, y) -> coordinates in a frame at `origin` rotated by `yaw`: (2, ...)."""
    dx, dy = x - origin[0], y - origin[1]
    c, s = math.cos(yaw), math.sin(yaw)
    return np.stack([c * dx + s * dy, -s * dx + c * dy])


def _box_height(b: Box, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    u, v = _local(x, y, b.center, b.yaw)
    inside = (np.abs(u) <= b.size[0] / 2) & (np.abs(v) <= b.size[1] / 2)
    return np.where(inside, b.center[2] + b.size[2] / 2, -np.inf)


def _wedge_height(w: Wedge, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    u, v = _local(x, y, w.start, w.yaw)
    inside = (u >= 0) & (u <= w.run + w.lean) & (np.abs(v) <= w.width / 2)
    h = np.minimum(w.rise * u / w.run, w.rise * (w.run + w.lean - u) / w.lean)
    return np.where(inside, h, -np.inf)


def _field_height(f: Heightfield, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    ny, nx = f.heights.shape
    gx, gy = (x - f.origin[0]) / f.cell, (y - f.origin[1]) / f.cell
    e = _GRID_SLACK
    inside = (gx >= -e) & (gx <= nx - 1 + e) & (gy >= -e) & (gy <= ny - 1 + e)
    i = np.clip(np.floor(gx), 0, nx - 2).astype(int)
    j = np.clip(np.floor(gy), 0, ny - 2).astype(int)
    u, v = np.clip(gx - i, 0, 1), np.clip(gy - j, 0, 1)
    h = f.heights
    h00, h10, h01, h11 = h[j, i], h[j, i + 1], h[j + 1, i], h[j + 1, i + 1]
    # Bullet's cell split: triangle (00, 01, 10) below the anti-diagonal, (10, 01, 11) above.
    lower = h00 + u * (h10 - h00) + v * (h01 - h00)
    upper = h11 + (1 - u) * (h01 - h11) + (1 - v) * (h10 - h11)
    return np.where(inside, np.where(u + v <= 1, lower, upper), -np.inf)


def terrain_height(terrain: Terrain, x: float | np.ndarray, y: float | np.ndarray) -> np.ndarray:
    """True terrain height (m, world z of the topmost surface, floor = 0) at world (x, y)."""
    x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
    out = np.zeros(x.shape)
    for b in terrain.boxes:
        out = np.maximum(out, _box_height(b, x, y))
    for w in terrain.wedges:
        out = np.maximum(out, _wedge_height(w, x, y))
    for f in terrain.fields:
        out = np.maximum(out, _field_height(f, x, y))
    return out
