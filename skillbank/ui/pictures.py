"""Pictures of policies as SVG.

* Grid world: the greedy action in every cell, one panel per non-terminal (product) automaton
  state with its ``D(q)``, as the demo's figures (:mod:`skillbank.demo.figures`) draw them;
  computed from the stored policy zip by the library's own greedy table.
* Worlds that declare a ``training.path_field`` (an end effector's position): its paths in
  the episodes a validation kept (``report["trajectories"]``), seen from above, with the
  world's goal fields and target constants (the plates scene: its plates, and the hand while
  in its sight box). Nothing is simulated here: only stored episodes are drawn.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from skillbank.errors import SkillbankError
from skillbank.ui.svg import Svg, shorten

GRID_WORLD = "skillbank/GridWorld-v0"
_CELL = 26.0
_ARROWS = {0: (0, -1), 1: (0, 1), 2: (-1, 0), 3: (1, 0)}  # action -> SVG (dx, dy), y down


@functools.cache
def _grid_layout() -> tuple[int, int, dict[str, tuple[int, ...]], Any]:
    """The grid's width, height, cells of each region, and the cells' observations."""
    # the worlds import gymnasium; pages load without it
    from skillbank.sim.gridworld import GridWorldEnv  # noqa: PLC0415

    env = GridWorldEnv()
    masks = {name: tuple(np.flatnonzero(m).tolist()) for name, m in env.region_cells().items()}
    return env.model.width, env.model.height, masks, env.exact_model().cell_obs


def _decided(state: Mapping[str, Any]) -> str:
    if state.get("final"):
        return "done"
    if state.get("trap"):
        return "failed"
    return str(state.get("progress") or "-")


def grid_panels(policy_zip: bytes) -> list[tuple[str, str, list[int]]]:
    """``(state label, D(q) text, greedy action per cell)`` per non-terminal product state."""
    # validation imports torch; pages load without it
    from skillbank.compose.validate import greedy_table, policy_product  # noqa: PLC0415

    # the runtime imports torch; pages load without it
    from skillbank.runtime import load_policy  # noqa: PLC0415

    policy = load_policy(policy_zip)
    manifest = policy.manifest
    prod = policy_product(manifest)
    table = greedy_table(policy, prod, _grid_layout()[3])
    # the automata the policy follows: its components', or a temporal policy's own spec's
    temporal = manifest.get("temporal")
    followed = (
        [c["fspa"] for c in manifest["components"]] if temporal is None else [temporal["fspa"]]
    )
    panels = []
    for q in prod.non_terminal_states():
        states = prod.component_states(q)
        todo = " ; ".join(
            _decided(doc["states"][qi]) for doc, qi in zip(followed, states, strict=True)
        )
        name = ",".join(map(str, states))
        panels.append((f"q = {q} ({name})" if len(states) > 1 else f"q = {q}", todo, table[:, q]))
    return [(label, todo, actions.tolist()) for label, todo, actions in panels]


_REGION_CLASS = {"r": "region-r", "g": "region-g", "b": "region-b"}


def grid_policy_svg(policy_zip: bytes) -> str:
    """All panels of :func:`grid_panels` side by side in one SVG."""
    width, height, masks, _ = _grid_layout()
    panels = grid_panels(policy_zip)
    pw, ph = width * _CELL, height * _CELL
    gap, head = 18.0, 40.0
    per_row = min(4, max(1, len(panels)))
    rows = -(-len(panels) // per_row)
    svg = Svg(
        per_row * (pw + gap) + gap,
        rows * (ph + head + gap) + gap,
        "policy grid-policy",
        f"greedy action per cell, {len(panels)} automaton states",
    )
    for i, (label, todo, actions) in enumerate(panels):
        ox = gap + (i % per_row) * (pw + gap)
        oy = gap + (i // per_row) * (ph + head + gap) + head
        svg.open(f'<g class="panel" data-panel="{i}">')
        svg.text(ox + pw / 2, oy - 24, label, "panel-title")
        svg.text(ox + pw / 2, oy - 9, shorten(f"D(q): {todo}", 44), "panel-note")
        svg.raw(f'<rect class="frame" x="{ox}" y="{oy}" width="{pw}" height="{ph}"/>')
        for name, cells in masks.items():
            css = _REGION_CLASS.get(name, "region")
            for c in cells:
                x, y = ox + (c % width) * _CELL, oy + (height - 1 - c // width) * _CELL
                svg.raw(f'<rect class="{css}" x="{x}" y="{y}" width="{_CELL}" height="{_CELL}"/>')
                svg.text(x + _CELL - 5, y + 9, name, "region-name")
        for c, a in enumerate(actions):
            cx = ox + (c % width + 0.5) * _CELL
            cy = oy + (height - 1 - c // width + 0.5) * _CELL
            _action(svg, cx, cy, int(a))
        svg.close_group()
    return svg.close()


def _action(svg: Svg, cx: float, cy: float, action: int) -> None:
    if action not in _ARROWS:  # stay
        svg.raw(f'<circle class="stay" cx="{cx:.1f}" cy="{cy:.1f}" r="2.5"/>')
        return
    dx, dy = _ARROWS[action]
    h = 0.32 * _CELL
    x1, y1, x2, y2 = cx - dx * h, cy - dy * h, cx + dx * h, cy + dy * h
    # the head: two short strokes back from the tip
    bx, by = x2 - dx * 6, y2 - dy * 6
    px, py = -dy * 4, dx * 4
    svg.raw(
        f'<path class="move" d="M{x1:.1f},{y1:.1f} L{x2:.1f},{y2:.1f} M{bx + px:.1f},'
        f'{by + py:.1f} L{x2:.1f},{y2:.1f} L{bx - px:.1f},{by - py:.1f}"/>'
    )


#: The default top view's extent (x, y in metres, the robot arm's reach as the demo's robot
#: figures show it); a world whose paths leave it is drawn around its own points.
_X_RANGE, _Y_RANGE = (0.1, 0.9), (-0.45, 0.45)
_SCALE = 300.0
_MAX_PANEL = 400.0
_TARGET_CLASS = {"p_r": "plate-r", "p_g": "plate-g", "p_b": "plate-b"}


@dataclass(frozen=True)
class PathLayout:
    """Where a world's stored states hold what its pictures draw.

    :param dim: the state vector's length.
    :param path: ``(start, stop)`` of the world's ``training.path_field`` (its first two
        values drawn: x to the right, y upwards).
    :param targets: ``(name, start, css class)`` of the points drawn under the paths: the
        world's goal fields and the constants as wide as the path field (targets).
    :param hand: start of the plates scene's hand (``p_h``, drawn while in its sight box),
        or None.
    :param label: the path field's name.
    """

    dim: int
    path: tuple[int, int]
    targets: tuple[tuple[str, int, str], ...]
    hand: int | None
    label: str


def path_layout(world_id: str) -> PathLayout | None:
    """The picture layout of a world that declares a ``training.path_field`` of at least two
    values (None for any other, and for a world this server does not know)."""
    # the worlds import gymnasium; pages load without it
    from skillbank.worlds import get_world  # noqa: PLC0415

    try:
        world = get_world(world_id)
        slots = world.signature.field_slots
    except SkillbankError:  # a world this server does not know: no picture, not a failed page
        return None
    name = world.definition.training.path_field
    start, stop = slots.get(name, (0, None))
    if not name or stop is None or stop - start < 2:
        return None
    width = stop - start
    targets = [
        (g, slots[g][0], _TARGET_CLASS.get(g, "target"))
        for g in world.definition.training.goal_fields
    ]
    for constant, value in world.definition.constants:
        if isinstance(value, tuple) and len(value) == width:
            targets.append((constant, slots[constant][0], "target"))
    hand = slots["p_h"][0] if slots.get("p_h", (0, None))[1] is not None else None
    return PathLayout(int(world.signature.dim), (start, stop), tuple(targets), hand, name)


def _extent(points: np.ndarray[Any, Any]) -> tuple[tuple[float, float], tuple[float, float]]:
    """The default view when every point is inside it, else the points' box with a margin."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    if (
        lo[0] >= _X_RANGE[0]
        and hi[0] <= _X_RANGE[1]
        and lo[1] >= _Y_RANGE[0]
        and hi[1] <= _Y_RANGE[1]
    ):
        return _X_RANGE, _Y_RANGE
    pad = max(0.05, 0.1 * float(np.max(hi - lo)))
    return (float(lo[0]) - pad, float(hi[0]) + pad), (float(lo[1]) - pad, float(hi[1]) + pad)


def robot_paths_svg(trajectories: Sequence[Mapping[str, Any]], layout: PathLayout) -> str | None:
    """Paths of the path field in stored episodes (None when none has the layout's states)."""
    episodes = []
    for t in trajectories:
        states = np.asarray(t.get("states") or [], dtype=np.float64)
        if states.ndim == 2 and states.shape[1] == layout.dim and len(states):
            episodes.append((t, states))
    if not episodes:
        return None
    p0 = layout.path[0]
    points = np.concatenate(
        [s[:, p0 : p0 + 2] for _, s in episodes]
        + [s[:1, i : i + 2] for _, s in episodes for _, i, _ in layout.targets]
    )
    x_range, y_range = _extent(points)
    scale = min(_SCALE, _MAX_PANEL / max(x_range[1] - x_range[0], y_range[1] - y_range[0]))
    w, h = (x_range[1] - x_range[0]) * scale, (y_range[1] - y_range[0]) * scale
    gap, head = 16.0, 22.0

    def at(x: float, y: float, ox: float) -> tuple[float, float]:
        # seen from above: x to the right, y upwards
        return ox + (x - x_range[0]) * scale, head + gap + (y_range[1] - y) * scale

    svg = Svg(
        len(episodes) * (w + gap) + gap,
        h + head + 2 * gap,
        "policy robot-paths",
        f"{layout.label} paths of {len(episodes)} validation episodes",
    )
    for i, (t, states) in enumerate(episodes):
        ox = gap + i * (w + gap)
        _episode(svg, t, states, layout, ox, (w, h, head, gap, scale), at)
    return svg.close()


def _episode(
    svg: Svg,
    t: Mapping[str, Any],
    states: np.ndarray[Any, Any],
    layout: PathLayout,
    ox: float,
    frame: tuple[float, float, float, float, float],
    at: Any,
) -> None:
    """One episode's panel: the targets, the hand while in sight, the path."""
    # the worlds import gymnasium; pages load without it
    from skillbank.sim.signatures import REACH, SIGHT_HIGH, SIGHT_LOW  # noqa: PLC0415

    w, h, head, gap, scale = frame
    ok = "satisfied" if t.get("satisfied") else "failed"
    svg.open(f'<g class="panel episode {ok}" data-seed="{int(t.get("seed", 0))}">')
    svg.text(
        ox + w / 2, head + 4, f"seed {t.get('seed')}: {ok} ({len(states) - 1} steps)", "panel-title"
    )
    svg.raw(f'<rect class="frame" x="{ox}" y="{head + gap}" width="{w}" height="{h}"/>')
    if layout.hand is not None:
        lx, ly = at(SIGHT_LOW[0], SIGHT_HIGH[1], ox)
        svg.raw(
            f'<rect class="sight" x="{lx:.1f}" y="{ly:.1f}" '
            f'width="{(SIGHT_HIGH[0] - SIGHT_LOW[0]) * scale:.1f}" '
            f'height="{(SIGHT_HIGH[1] - SIGHT_LOW[1]) * scale:.1f}"/>'
        )
    for _, start, css in layout.targets:
        px, py = at(states[0, start], states[0, start + 1], ox)
        svg.raw(f'<circle class="{css}" cx="{px:.1f}" cy="{py:.1f}" r="{REACH * scale:.1f}"/>')
    if layout.hand is not None:
        hand = states[:, layout.hand : layout.hand + 3]
        seen = np.all((hand > np.array(SIGHT_LOW)) & (hand < np.array(SIGHT_HIGH)), axis=1)
        for x, y in hand[seen, :2].tolist():
            hx, hy = at(x, y, ox)
            svg.raw(f'<circle class="hand" cx="{hx:.1f}" cy="{hy:.1f}" r="2"/>')
    p0 = layout.path[0]
    path = [at(x, y, ox) for x, y in states[:, p0 : p0 + 2].tolist()]
    svg.raw('<polyline class="ee" points="' + " ".join(f"{x:.1f},{y:.1f}" for x, y in path) + '"/>')
    (sx, sy), (ex, ey) = path[0], path[-1]
    svg.raw(f'<circle class="ee-start" cx="{sx:.1f}" cy="{sy:.1f}" r="4"/>')
    svg.raw(f'<circle class="ee-end" cx="{ex:.1f}" cy="{ey:.1f}" r="4"/>')
    svg.close_group()
