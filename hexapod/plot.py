"""Small PNG plots drawn with OpenCV (the stack has no matplotlib): a titled figure with axes,
ticks, grid, axis labels with units, a legend; lines, scatter markers, segments, rectangles,
and a shaded background field (terrain seen from above)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

Color = tuple[int, int, int]  # BGR
BLACK: Color = (0, 0, 0)
GREY: Color = (200, 200, 200)
WHITE: Color = (255, 255, 255)
# One colour per leg 1..6 (blue, orange, green, red, purple, brown), then any series.
PALETTE: tuple[Color, ...] = (
    (180, 119, 31),
    (14, 127, 255),
    (44, 160, 44),
    (40, 39, 214),
    (189, 103, 148),
    (75, 86, 140),
)
SHADE_DEPTH = 130  # grey levels (of 255) from a shaded field's 0 to its maximum
SHADE_LEGEND: Color = (190, 190, 190)  # the legend swatch of a shaded field
FONT = cv2.FONT_HERSHEY_SIMPLEX
TITLE_SCALE, MIN_TITLE_SCALE = 0.7, 0.4  # font scales of a title, and of a long one
MARGIN_L, MARGIN_R, MARGIN_T, MARGIN_B = 90, 25, 50, 60


def nice_ticks(lo: float, hi: float, n: int = 6) -> np.ndarray:
    """About `n` round tick values (steps 1, 2, 2.5 or 5 x 10^k) covering [lo, hi]."""
    span = hi - lo
    raw = span / n
    mag = 10.0 ** math.floor(math.log10(raw))
    step = next(s * mag for s in (1, 2, 2.5, 5, 10) if s * mag >= raw * 0.999)
    first = math.ceil(lo / step - 1e-9) * step
    return np.arange(first, hi + step * 1e-6, step)


def tick_label(value: float, step: float) -> str:
    """A tick value with as many decimals as the step needs."""
    decimals = max(0, -math.floor(math.log10(step) + 1e-9))
    decimals += step < 10 and round(step / 10.0 ** math.floor(math.log10(step) + 1e-9), 6) == 2.5
    return f"{0.0 if abs(value) < step / 2 else value:.{decimals}f}"


@dataclass
class _Item:
    kind: str  # line | scatter | cross | segments | rect | shade
    data: tuple[np.ndarray, ...]
    color: Color
    label: str | None
    size: int


@dataclass
class Figure:
    """One plot panel; add series, then `render()` or `save()`."""

    title: str
    xlabel: str
    ylabel: str
    width: int = 900
    height: int = 560
    equal_aspect: bool = False
    yticks: list[tuple[float, str]] | None = None  # fixed (value, label) ticks, e.g. legs
    legend_above: bool = False
    items: list[_Item] = field(default_factory=list)

    def line(
        self,
        x: np.ndarray,
        y: np.ndarray,
        color: Color,
        label: str | None = None,
        thickness: int = 2,
    ) -> None:
        self.items.append(
            _Item("line", (np.asarray(x, float), np.asarray(y, float)), color, label, thickness)
        )

    def scatter(
        self,
        x: np.ndarray,
        y: np.ndarray,
        color: Color,
        label: str | None = None,
        size: int = 4,
        cross: bool = False,
    ) -> None:
        kind = "cross" if cross else "scatter"
        self.items.append(
            _Item(kind, (np.asarray(x, float), np.asarray(y, float)), color, label, size)
        )

    def segments(
        self, xy0: np.ndarray, xy1: np.ndarray, color: Color, label: str | None = None
    ) -> None:
        xy0, xy1 = np.asarray(xy0, float).reshape(-1, 2), np.asarray(xy1, float).reshape(-1, 2)
        self.items.append(_Item("segments", (xy0, xy1), color, label, 1))

    def rect(
        self, x0: float, x1: float, y0: float, y1: float, color: Color, label: str | None = None
    ) -> None:
        self.items.append(_Item("rect", (np.array([x0, x1]), np.array([y0, y1])), color, label, 0))

    def shade(
        self, x: np.ndarray, y: np.ndarray, values: np.ndarray, label: str | None = None
    ) -> None:
        """A background of grey levels, white at 0 to dark grey at `values.max()`, sampled
        at grid centres `x` (nx,) and `y` (ny,): `values` (ny, nx). It sets no axis limits:
        give it a grid wider than the data and the panel shows the part it covers."""
        top = max(float(np.max(values)), 1e-9)
        grey = (255 - SHADE_DEPTH * np.clip(np.asarray(values, float) / top, 0, 1)).astype(np.uint8)
        self.items.insert(0, _Item("shade", (np.asarray(x, float), np.asarray(y, float), grey),
                                   SHADE_LEGEND, label, 0))  # fmt: skip

    # --- rendering ----------------------------------------------------------------------------

    def _points(self) -> tuple[np.ndarray, np.ndarray]:
        xs, ys = [], []
        for it in self.items:
            if it.kind == "shade":
                continue
            if it.kind == "segments":
                for xy in it.data:
                    xs.append(xy[:, 0])
                    ys.append(xy[:, 1])
            else:
                xs.append(it.data[0])
                ys.append(it.data[1])
        x, y = (np.concatenate(v) if v else np.zeros(0) for v in (xs, ys))
        ok = np.isfinite(x) & np.isfinite(y)
        return x[ok], y[ok]

    def _limits(self, pw: int, ph: int) -> tuple[float, float, float, float]:
        x, y = self._points()
        if x.size == 0:
            x, y = np.array([0.0, 1.0]), np.array([0.0, 1.0])
        if self.yticks:
            y = np.concatenate([y, [v for v, _ in self.yticks]])
        x0, x1, y0, y1 = x.min(), x.max(), y.min(), y.max()
        if self.equal_aspect:  # same metres per pixel on both axes
            scale = max((x1 - x0) / pw, (y1 - y0) / ph, 1e-9)
            cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
            x0, x1 = cx - scale * pw / 2, cx + scale * pw / 2
            y0, y1 = cy - scale * ph / 2, cy + scale * ph / 2
        pad_x = 0.05 * (x1 - x0) or 0.5 * max(abs(x0), 1e-3)
        pad_y = 0.07 * (y1 - y0) or 0.5 * max(abs(y0), 1e-3)
        return x0 - pad_x, x1 + pad_x, y0 - pad_y, y1 + pad_y

    def render(self) -> np.ndarray:
        img = np.full((self.height, self.width, 3), 255, np.uint8)
        pw, ph = self.width - MARGIN_L - MARGIN_R, self.height - MARGIN_T - MARGIN_B
        x0, x1, y0, y1 = self._limits(pw, ph)

        def px(x: np.ndarray, y: np.ndarray) -> np.ndarray:
            u = MARGIN_L + (np.asarray(x) - x0) / (x1 - x0) * pw
            v = MARGIN_T + (y1 - np.asarray(y)) / (y1 - y0) * ph
            return np.stack([u, v], -1).round().astype(np.int32)

        for it in self.items:
            if it.kind == "shade":
                self._shade(img, it, (x0, x1, y0, y1), pw, ph)
        self._axes(img, px, (x0, x1, y0, y1), pw, ph)
        for it in self.items:
            self._draw(img, it, px)
        cv2.rectangle(img, (MARGIN_L, MARGIN_T), (MARGIN_L + pw, MARGIN_T + ph), BLACK, 1)
        self._legend(img, pw, ph, px(*self._points()))
        self._title(img)
        return img

    def _axes(
        self, img: np.ndarray, px, lim: tuple[float, float, float, float], pw: int, ph: int
    ) -> None:
        x0, x1, y0, y1 = lim
        xt = nice_ticks(x0, x1)
        for v in xt:
            u = int(px(v, y0)[0])
            cv2.line(img, (u, MARGIN_T), (u, MARGIN_T + ph), GREY, 1)
            cv2.line(img, (u, MARGIN_T + ph), (u, MARGIN_T + ph + 5), BLACK, 1)
            label = tick_label(v, xt[1] - xt[0] if len(xt) > 1 else 1.0)
            self._text(img, label, (u - 4 * len(label), MARGIN_T + ph + 22), 0.45)
        if self.yticks:
            yt = [(v, s) for v, s in self.yticks]
        else:
            ticks = nice_ticks(y0, y1)
            step = ticks[1] - ticks[0] if len(ticks) > 1 else 1.0
            yt = [(v, tick_label(v, step)) for v in ticks]
        for v, label in yt:
            w = int(px(x0, v)[1])
            cv2.line(img, (MARGIN_L, w), (MARGIN_L + pw, w), GREY, 1)
            cv2.line(img, (MARGIN_L - 5, w), (MARGIN_L, w), BLACK, 1)
            self._text(img, label, (MARGIN_L - 10 - 9 * len(label), w + 5), 0.45)
        self._text(
            img, self.xlabel, (MARGIN_L + pw // 2 - 5 * len(self.xlabel), self.height - 14), 0.55
        )
        label = np.full((24, 10 * len(self.ylabel) + 10, 3), 255, np.uint8)
        self._text(label, self.ylabel, (5, 17), 0.55)
        label = cv2.rotate(label, cv2.ROTATE_90_COUNTERCLOCKWISE)
        top = max(0, MARGIN_T + ph // 2 - label.shape[0] // 2)
        h = min(label.shape[0], img.shape[0] - top)
        img[top : top + h, 4 : 4 + label.shape[1]] = label[:h]

    @staticmethod
    def _shade(
        img: np.ndarray, it: _Item, lim: tuple[float, float, float, float], pw: int, ph: int
    ) -> None:
        """Each panel pixel takes the grey of the nearest grid sample (none outside the grid)."""
        x0, x1, y0, y1 = lim
        gx, gy, grey = it.data
        u = x0 + (np.arange(pw) + 0.5) / pw * (x1 - x0)
        v = y1 - (np.arange(ph) + 0.5) / ph * (y1 - y0)
        i = np.rint(np.interp(u, gx, np.arange(gx.size), left=-1, right=-1)).astype(int)
        j = np.rint(np.interp(v, gy, np.arange(gy.size), left=-1, right=-1)).astype(int)
        inside = (j[:, None] >= 0) & (i[None, :] >= 0)
        panel = img[MARGIN_T : MARGIN_T + ph, MARGIN_L : MARGIN_L + pw]
        panel[inside] = grey[j[:, None], i[None, :]][inside][:, None]

    def _draw(self, img: np.ndarray, it: _Item, px) -> None:
        if it.kind == "shade":
            return
        if it.kind == "line":
            x, y = it.data
            ok = np.isfinite(x) & np.isfinite(y)
            breaks = np.flatnonzero(np.diff(ok.astype(int)) != 0) + 1
            for part in np.split(np.arange(len(x)), breaks):
                if part.size > 1 and ok[part[0]]:
                    cv2.polylines(
                        img, [px(x[part], y[part])], False, it.color, it.size, cv2.LINE_AA
                    )
        elif it.kind in ("scatter", "cross"):
            for u, v in px(*it.data):
                if it.kind == "cross":
                    cv2.drawMarker(
                        img, (int(u), int(v)), it.color, cv2.MARKER_CROSS, 2 * it.size + 3, 2
                    )
                else:
                    cv2.circle(img, (int(u), int(v)), it.size, it.color, -1, cv2.LINE_AA)
        elif it.kind == "segments":
            a, b = px(it.data[0][:, 0], it.data[0][:, 1]), px(it.data[1][:, 0], it.data[1][:, 1])
            for p, q in zip(a, b, strict=True):
                cv2.line(img, tuple(map(int, p)), tuple(map(int, q)), it.color, 1, cv2.LINE_AA)
        else:
            (xa, xb), (ya, yb) = it.data
            p, q = px(np.array([xa, xb]), np.array([ya, yb]))
            cv2.rectangle(img, tuple(map(int, p)), tuple(map(int, q)), it.color, -1)

    def _legend(self, img: np.ndarray, pw: int, ph: int, data_px: np.ndarray) -> None:
        """The legend in the corner of the panel that hides the fewest data points, or in one
        row right of the title (`legend_above`) for plots that fill their panel."""
        entries = [(it.label, it) for it in self.items if it.label]
        if not entries:
            return
        if self.legend_above:
            left = MARGIN_L + pw
            for text, it in reversed(entries):
                left -= 35 + 8 * len(text)
                self._legend_entry(img, it, text, left, 32)
            return
        w, h = 30 + 8 * max(len(t) for t, _ in entries), 20 * len(entries) + 6
        corners = [
            (left, top)
            for top in (MARGIN_T + 8, MARGIN_T + ph - h - 8)
            for left in (MARGIN_L + pw - w - 8, MARGIN_L + 8)
        ]

        def hidden(corner: tuple[int, int]) -> int:
            u, v = data_px[:, 0] - corner[0], data_px[:, 1] - corner[1]
            return int(np.count_nonzero((u >= 0) & (u <= w) & (v >= 0) & (v <= h)))

        left, top = min(corners, key=hidden)
        cv2.rectangle(img, (left, top), (left + w, top + h), WHITE, -1)
        cv2.rectangle(img, (left, top), (left + w, top + h), GREY, 1)
        for i, (text, it) in enumerate(entries):
            self._legend_entry(img, it, text, left, top + 16 + 20 * i)

    def _legend_entry(self, img: np.ndarray, it: _Item, text: str, left: int, y: int) -> None:
        if it.kind == "line":
            cv2.line(img, (left + 5, y - 4), (left + 22, y - 4), it.color, 2)
        elif it.kind == "cross":
            cv2.drawMarker(img, (left + 13, y - 4), it.color, cv2.MARKER_CROSS, 9, 2)
        elif it.kind in ("rect", "shade"):
            cv2.rectangle(img, (left + 6, y - 9), (left + 20, y + 1), it.color, -1)
        else:
            cv2.circle(img, (left + 13, y - 4), 4, it.color, -1)
        self._text(img, text, (left + 27, y), 0.45)

    def _title(self, img: np.ndarray) -> None:
        """The title from the panel's left edge, its font shrunk until it fits the width."""
        scale, room = TITLE_SCALE, self.width - MARGIN_L - MARGIN_R // 2
        while scale > MIN_TITLE_SCALE and cv2.getTextSize(self.title, FONT, scale, 2)[0][0] > room:
            scale -= 0.05
        self._text(img, self.title, (MARGIN_L, 32), scale, 2 if scale >= 0.55 else 1)

    @staticmethod
    def _text(
        img: np.ndarray, text: str, org: tuple[int, int], scale: float, thick: int = 1
    ) -> None:
        cv2.putText(img, text, org, FONT, scale, BLACK, thick, cv2.LINE_AA)

    def save(self, path: Path) -> Path:
        cv2.imwrite(str(path), self.render())
        return path


def save_stacked(path: Path, *figures: Figure) -> Path:
    """Several panels one above the other in one PNG."""
    cv2.imwrite(str(path), np.vstack([f.render() for f in figures]))
    return path
