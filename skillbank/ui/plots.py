"""Line plots as SVG: the training curves of a skill's record."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from skillbank.ui.svg import Svg

_W, _H = 560.0, 240.0
_LEFT, _RIGHT, _TOP, _BOTTOM = 58.0, 16.0, 18.0, 38.0


@dataclass(frozen=True)
class Series:
    """A named curve ``(x, y)``."""

    name: str
    points: tuple[tuple[float, float], ...]


def training_series(record: Mapping[str, Any]) -> list[Series]:
    """The curves a training record holds: its ``return_curve`` ``[[step, mean return], ...]``
    and, when present, a ``history`` of evaluations (``steps`` with ``return``/``success``)."""
    out: list[Series] = []
    curve = [p for p in record.get("return_curve") or () if _point(p)]
    if curve:
        out.append(Series("mean return", tuple((float(s), float(r)) for s, r in curve)))
    history = [h for h in record.get("history") or () if isinstance(h, Mapping)]
    for key, name in (("return", "evaluation return"), ("success", "evaluation success")):
        points = tuple(
            (float(h["steps"]), float(h[key]))
            for h in history
            if _number(h.get("steps")) and _number(h.get(key))
        )
        if points:
            out.append(Series(name, points))
    return out


def _number(v: object) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _point(p: object) -> bool:
    return isinstance(p, list | tuple) and len(p) == 2 and all(_number(v) for v in p)


def nice_ticks(low: float, high: float, count: int = 5) -> list[float]:
    """Round tick values covering ``[low, high]`` (1, 2, 5 times a power of ten apart)."""
    if not high > low:
        return [low]
    raw = (high - low) / max(1, count)
    power = 10 ** math.floor(math.log10(raw))
    step = next(m * power for m in (1, 2, 5, 10) if m * power >= raw)
    first = math.ceil(low / step) * step
    ticks = []
    v = first
    while v <= high + step * 1e-9:
        ticks.append(round(v, 10))
        v += step
    return ticks


def _fmt(v: float) -> str:
    if abs(v) >= 10_000:
        return f"{v / 1000:.0f}k"
    if abs(v) >= 100 or float(v).is_integer():
        return f"{v:.0f}"
    return f"{v:.2f}".rstrip("0").rstrip(".")


def render_plot(series: Sequence[Series], x_label: str, css_class: str = "plot") -> str:
    """The SVG of ``series`` on shared axes (one polyline each, with a legend)."""
    xs = [x for s in series for x, _ in s.points]
    ys = [y for s in series for _, y in s.points]
    x_lo, x_hi = min(xs), max(xs)
    y_lo, y_hi = min(0.0, min(ys)), max(ys)
    if x_hi == x_lo:
        x_hi = x_lo + 1
    if y_hi == y_lo:
        y_hi = y_lo + 1
    pw, ph = _W - _LEFT - _RIGHT, _H - _TOP - _BOTTOM

    def px(x: float) -> float:
        return _LEFT + (x - x_lo) / (x_hi - x_lo) * pw

    def py(y: float) -> float:
        return _TOP + ph - (y - y_lo) / (y_hi - y_lo) * ph

    svg = Svg(_W, _H, css_class, "training curve: " + ", ".join(s.name for s in series))
    svg.raw(f'<rect class="frame" x="{_LEFT}" y="{_TOP}" width="{pw}" height="{ph}"/>')
    for t in nice_ticks(y_lo, y_hi):
        svg.raw(
            f'<line class="grid" x1="{_LEFT}" x2="{_LEFT + pw}" y1="{py(t):.1f}" y2="{py(t):.1f}"/>'
        )
        svg.text(_LEFT - 6, py(t) + 4, _fmt(t), "tick", "end")
    for t in nice_ticks(x_lo, x_hi):
        svg.raw(
            f'<line class="grid" y1="{_TOP}" y2="{_TOP + ph}" x1="{px(t):.1f}" x2="{px(t):.1f}"/>'
        )
        svg.text(px(t), _TOP + ph + 15, _fmt(t), "tick")
    svg.text(_LEFT + pw / 2, _H - 4, x_label, "axis")
    for i, s in enumerate(series):
        points = " ".join(f"{px(x):.1f},{py(y):.1f}" for x, y in s.points)
        svg.open(f'<g class="series series-{i}">')
        svg.title(s.name)
        svg.raw(f'<polyline points="{points}"/>')
        svg.raw(f'<rect x="{_LEFT + 10}" y="{_TOP + 8 + 16 * i}" width="12" height="3"/>')
        svg.text(_LEFT + 28, _TOP + 13 + 16 * i, s.name, "legend", "start")
        svg.close_group()
    return svg.close()


def sparkline(series: Sequence[Series], width: float = 160.0, height: float = 36.0) -> str:
    """A small SVG of ``series`` (one polyline each, no axes; each scaled to its own range):
    the curves of a list's row, one per seed, named in their titles."""
    svg = Svg(width, height, "sparkline", "curves: " + ", ".join(s.name for s in series))
    for i, s in enumerate(series):
        xs = [x for x, _ in s.points]
        ys = [y for _, y in s.points]
        x_lo, x_hi = min(xs), max(xs) if max(xs) > min(xs) else min(xs) + 1
        y_lo, y_hi = min(ys), max(ys) if max(ys) > min(ys) else min(ys) + 1
        points = " ".join(
            f"{2 + (x - x_lo) / (x_hi - x_lo) * (width - 4):.1f},"
            f"{height - 2 - (y - y_lo) / (y_hi - y_lo) * (height - 4):.1f}"
            for x, y in s.points
        )
        svg.open(f'<g class="series series-{i}">')
        svg.title(s.name)
        svg.raw(f'<polyline points="{points}"/>')
        svg.close_group()
    return svg.close()
