"""Automata drawn as SVG: a deterministic layered layout computed here, no Graphviz.

States are placed in layers by the longest path to them from the initial state, cycles set
aside (left to right), and ordered within a layer by the mean position of their predecessors
in the layer before (one barycentre sweep), then by id. Edges are quadratic curves bent to one
side, so that the two directions between a pair of states never overlap; self-loops are drawn
above their state. The initial state has an entry arrow, final states a double ring, the trap
is grey.
Every state is a ``<g class="state" data-state="q">`` and every edge a ``<g class="edge">``
carrying its guard as text and as a tooltip.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from skillbank.automata import FSPA, Acceptance, product
from skillbank.automata.guards import Guard
from skillbank.ui.svg import Svg, shorten

#: Guards longer than this are shortened on the drawing (the tooltip keeps all of it).
MAX_LABEL = 34
_R = 20.0
_DX = 190.0
_DY = 110.0
_PAD = 48.0


@dataclass(frozen=True)
class StateNode:
    """A state to draw: its id, its label and its marks."""

    id: int
    label: str
    initial: bool = False
    final: bool = False
    trap: bool = False
    note: str = ""


@dataclass(frozen=True)
class EdgeLine:
    """An edge to draw, labelled with its guard."""

    src: int
    dst: int
    guard: str


@dataclass(frozen=True)
class Diagram:
    """An automaton as states and labelled edges (one edge per ordered pair of states)."""

    states: tuple[StateNode, ...]
    edges: tuple[EdgeLine, ...]
    title: str = ""

    @property
    def initial(self) -> int:
        """The initial state's id (the first one when none is marked)."""
        return next((s.id for s in self.states if s.initial), self.states[0].id)


def fspa_diagram(document: Mapping[str, Any]) -> Diagram:
    """The diagram of an FSPA JSON document (``skillbank.automata.FSPA.to_json``)."""
    states = tuple(
        StateNode(
            id=int(s["id"]),
            label=str(s["id"]),
            initial=bool(s.get("initial")),
            final=bool(s.get("final")),
            trap=bool(s.get("trap")),
            note=_progress_note(s),
        )
        for s in document.get("states", ())
    )
    edges = tuple(
        EdgeLine(int(e["src"]), int(e["dst"]), str(e.get("guard", "")))
        for e in document.get("edges", ())
    )
    return Diagram(states, edges, str(document.get("spec", "")))


def _progress_note(state: Mapping[str, Any]) -> str:
    if state.get("final"):
        return "final"
    if state.get("trap"):
        return "trap"
    progress = state.get("progress")
    return f"D(q): {progress}" if progress else ""


def product_diagram(components: Sequence[Mapping[str, Any]], acceptance: Acceptance) -> Diagram:
    """The diagram of the product of FSPA documents under ``acceptance``.

    Built with the library's eager product; every reachable state is materialised.
    """
    fspas = [FSPA.from_json(dict(c)) for c in components]
    prod = product(fspas, acceptance)
    edges: list[EdgeLine] = []
    q = 0
    while q < prod.n_states:  # successor_tables may add states: iterate to a fixpoint
        for dst, table in sorted(prod.successor_tables(q).items()):
            guard = Guard.from_table(table, len(prod.atoms)).text(prod.atoms)
            edges.append(EdgeLine(q, dst, guard))
        q += 1
    states = tuple(
        StateNode(
            id=s,
            label=str(s),
            initial=s == prod.initial,
            final=prod.is_final(s),
            trap=prod.is_trap(s),
            note="(" + ",".join(map(str, prod.component_states(s))) + ")",
        )
        for s in range(prod.n_states)
    )
    return Diagram(states, tuple(edges), str(acceptance))


def layers(diagram: Diagram) -> list[list[int]]:
    """States in layers, ordered within each.

    A state's layer is the length of the longest path to it from the initial state once the
    edges closing cycles (those a depth-first search from the initial state finds going back,
    successors visited by id) are set aside; automata built from specs mostly progress, so
    the layers read as stages of the task. States not reachable from the initial state form a
    last layer.
    """
    succ: dict[int, list[int]] = {s.id: [] for s in diagram.states}
    for e in diagram.edges:
        if e.src != e.dst and e.src in succ and e.dst in succ:
            succ[e.src].append(e.dst)
    for q in succ:
        succ[q] = sorted(set(succ[q]))
    order, back = _depth_first(diagram.initial, succ)
    forward = {q: [r for r in succ[q] if (q, r) not in back] for q in order}
    depth = dict.fromkeys(order, 0)
    for q in reversed(order):  # reverse post-order: a topological order of the forward edges
        for r in forward[q]:
            depth[r] = max(depth[r], depth[q] + 1)
    out: list[list[int]] = [[] for _ in range(max(depth.values()) + 1)]
    for q in sorted(depth):
        out[depth[q]].append(q)
    unreached = sorted(set(succ) - set(depth))
    if unreached:
        out.append(unreached)
    pred: dict[int, list[int]] = {q: [] for q in succ}
    for q, rs in forward.items():
        for r in rs:
            pred[r].append(q)
    for i in range(1, len(out)):  # one barycentre sweep: fewer crossings, still deterministic
        place = {q: k for k, q in enumerate(out[i - 1])}

        def centre(q: int, place: dict[int, int] = place) -> tuple[float, int]:
            ks = [place[p] for p in pred[q] if p in place]
            return (sum(ks) / len(ks) if ks else math.inf, q)

        out[i].sort(key=centre)
    return out


def _depth_first(start: int, succ: dict[int, list[int]]) -> tuple[list[int], set[tuple[int, int]]]:
    """Post-order of the states reachable from ``start``, and the edges going back (cycles)."""
    post: list[int] = []
    back: set[tuple[int, int]] = set()
    on_path: set[int] = {start}
    seen: set[int] = {start}
    stack: list[tuple[int, int]] = [(start, 0)]
    while stack:  # iterative: no recursion limit on large automata
        q, i = stack.pop()
        if i < len(succ[q]):
            stack.append((q, i + 1))
            r = succ[q][i]
            if r in on_path:
                back.add((q, r))
            elif r not in seen:
                seen.add(r)
                on_path.add(r)
                stack.append((r, 0))
        else:
            on_path.discard(q)
            post.append(q)
    return post, back


def positions(diagram: Diagram) -> dict[int, tuple[float, float]]:
    """Centre of every state: layers left to right, each centred vertically."""
    stacks = layers(diagram)
    tallest = max(len(layer) for layer in stacks)
    out: dict[int, tuple[float, float]] = {}
    for i, layer in enumerate(stacks):
        top = _PAD + 30 + (tallest - len(layer)) * _DY / 2
        for k, q in enumerate(layer):
            out[q] = (_PAD + 30 + i * _DX, top + k * _DY)
    return out


def render_diagram(diagram: Diagram, *, css_class: str = "automaton") -> str:
    """The SVG document of ``diagram`` (see the module docstring)."""
    at = positions(diagram)
    width = max(x for x, _ in at.values()) + _PAD + 70
    height = max(y for _, y in at.values()) + _PAD + 20
    svg = Svg(width, height, css_class, f"automaton with {len(diagram.states)} states")
    svg.raw(
        '<defs><marker id="arrow" viewBox="0 0 10 10" refX="9" refY="5" markerWidth="7" '
        'markerHeight="7" orient="auto-start-reverse"><path d="M0,0 L10,5 L0,10 z" '
        'class="arrowhead"/></marker></defs>'
    )
    x0, y0 = at[diagram.initial]
    svg.raw(
        f'<line class="entry" x1="{x0 - _R - 28:.1f}" y1="{y0:.1f}" x2="{x0 - _R - 2:.1f}" '
        f'y2="{y0:.1f}" marker-end="url(#arrow)"/>'
    )
    for e in diagram.edges:
        if e.src in at and e.dst in at:
            _edge(svg, e, at[e.src], at[e.dst])
    for s in diagram.states:
        _state(svg, s, at[s.id])
    return svg.close()


def _edge(svg: Svg, e: EdgeLine, a: tuple[float, float], b: tuple[float, float]) -> None:
    label = shorten(e.guard, MAX_LABEL)
    svg.open(f'<g class="edge" data-src="{e.src}" data-dst="{e.dst}">')
    svg.title(f"{e.src} -> {e.dst}: {e.guard}")
    if e.src == e.dst:
        x, y = a
        svg.raw(
            f'<path d="M{x - 9:.1f},{y - _R + 3:.1f} C{x - 30:.1f},{y - _R - 38:.1f} '
            f'{x + 30:.1f},{y - _R - 38:.1f} {x + 9:.1f},{y - _R + 3:.1f}" '
            'marker-end="url(#arrow)"/>'
        )
        svg.text(x, y - _R - 33, label, "guard")
        svg.close_group()
        return
    (x1, y1), (x2, y2) = a, b
    dx, dy = x2 - x1, y2 - y1
    dist = math.hypot(dx, dy)
    nx, ny = -dy / dist, dx / dist  # the left normal: the two directions bend apart
    bend = 22.0 + 0.12 * max(0.0, dist - _DX)
    cx, cy = (x1 + x2) / 2 + nx * bend, (y1 + y2) / 2 + ny * bend
    sx, sy = _towards(x1, y1, cx, cy, _R)
    ex, ey = _towards(x2, y2, cx, cy, _R + 2)
    svg.raw(
        f'<path d="M{sx:.1f},{sy:.1f} Q{cx:.1f},{cy:.1f} {ex:.1f},{ey:.1f}" '
        'marker-end="url(#arrow)"/>'
    )
    mx, my = 0.25 * sx + 0.5 * cx + 0.25 * ex, 0.25 * sy + 0.5 * cy + 0.25 * ey
    svg.text(mx + nx * 4, my + ny * 4 - 3, label, "guard")
    svg.close_group()


def _towards(x: float, y: float, tx: float, ty: float, r: float) -> tuple[float, float]:
    d = math.hypot(tx - x, ty - y) or 1.0
    return x + (tx - x) * r / d, y + (ty - y) * r / d


def _state(svg: Svg, s: StateNode, at: tuple[float, float]) -> None:
    x, y = at
    marks = [m for m, on in (("initial", s.initial), ("final", s.final), ("trap", s.trap)) if on]
    classes = " ".join(["state", *marks])
    svg.open(f'<g class="{classes}" data-state="{s.id}">')
    svg.title(f"state {s.id}" + (f" ({', '.join(marks)})" if marks else "") + f" {s.note}")
    svg.raw(f'<circle cx="{x:.1f}" cy="{y:.1f}" r="{_R:.1f}"/>')
    if s.final:
        svg.raw(f'<circle class="ring" cx="{x:.1f}" cy="{y:.1f}" r="{_R - 4:.1f}"/>')
    svg.text(x, y + 4, s.label, "id")
    if s.note:
        svg.text(x, y + _R + 14, shorten(s.note, 28), "note")
    svg.close_group()
