"""Where skills and compositions come from, drawn: skill versions -> composition -> fine-tuned.

A lineage picture is columns of linked boxes, left to right: the component versions of a
composition, the composition (with the one it recomposed above it and those that recomposed it
below), and the versions fine-tuned from it. Every box is a link
(``<a href="..."><g class="node version|composition" data-ref="...">``) to the page of what it
stands for, and every arrow a ``<g class="link component|recomposed|finetuned|parent">``. A
version page draws the same chain ending in itself; a version registered from a bundle whose
manifest names parents draws them before it.

The lineage document a version records (:attr:`SkillVersionRead.lineage`) is read as it is:
``method`` ``train`` (from scratch, with the ``request``/``command`` and ``config``),
``fine_tune`` (from ``composition``, with its ``components``), or a bundle manifest's lineage
(``method``, ``parents``, ``details``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any
from xml.sax.saxutils import quoteattr

from skillbank.api.schemas import CompositionRead, SkillVersionRead
from skillbank.ui.svg import Svg, shorten

_W, _H = 168.0, 40.0
_DX, _DY = 230.0, 58.0
_PAD = 16.0
#: Box labels longer than this are shortened (the tooltip keeps all of it).
MAX_LABEL = 22
#: Methods a lineage document names for training from scratch and for fine-tuning.
TRAINED = ("train", "scratch", "trained", "scratch-trained", "train_from_scratch")
FINETUNED = ("fine_tune", "fine-tune", "finetune", "fine-tuned", "finetuned")


@dataclass(frozen=True)
class Node:
    """A box: what it stands for (``version`` or ``composition``), its label, its page."""

    key: str
    kind: str
    label: str
    href: str
    note: str = ""
    here: bool = False


@dataclass(frozen=True)
class Link:
    """An arrow between two boxes (by key), of a kind (its CSS class)."""

    src: str
    dst: str
    kind: str
    label: str = ""


def version_node(name: str, version: int, *, here: bool = False, note: str = "") -> Node:
    """The box of a skill version."""
    return Node(
        f"v:{name}@{version}",
        "version",
        f"{name}@{version}",
        f"/skills/{name}/versions/{version}",
        note,
        here,
    )


def composition_node(
    composition_id: str, formula: str | None = None, *, note: str = "", here: bool = False
) -> Node:
    """The box of a composition, labelled with its formula (or its id when not known)."""
    return Node(
        f"c:{composition_id}",
        "composition",
        formula or f"composition {composition_id[:8]}",
        f"/compositions/{composition_id}",
        note or f"composition {composition_id[:8]}",
        here,
    )


def composition_chain(c: CompositionRead) -> str:
    """The lineage of a composition: its components, the compositions it was recomposed from
    and as, and the versions fine-tuned from it."""
    this = composition_node(c.id, c.formula, here=True)
    components = [version_node(op.skill, op.version) for op in c.operands]
    middle: list[Node] = []
    links = [Link(n.key, this.key, "component") for n in components]
    if c.recomposed_from:
        before = composition_node(c.recomposed_from, note="recomposed from")
        middle.append(before)
        links.append(Link(before.key, this.key, "recomposed", "recomposed as"))
    middle.append(this)
    for other in c.recomposed_as:
        after = composition_node(other, note="recomposed as")
        middle.append(after)
        links.append(Link(this.key, after.key, "recomposed", "recomposed as"))
    tuned = [version_node(v.name, v.version, note="fine-tuned") for v in c.finetuned]
    links += [Link(this.key, n.key, "finetuned", "fine-tuned") for n in tuned]
    columns = [components, middle, tuned] if tuned else [components, middle]
    label = f"lineage of composition {c.id}"
    return render_chain(columns, links, label)


def version_chain(v: SkillVersionRead, origin: CompositionRead | None) -> str | None:
    """The lineage of a version: the composition it was fine-tuned from and that
    composition's components before it, or the parents its manifest names (None: neither)."""
    this = version_node(v.name, v.version, here=True)
    if origin is not None:
        source = composition_node(origin.id, origin.formula)
        components = [version_node(op.skill, op.version) for op in origin.operands]
        links = [Link(n.key, source.key, "component") for n in components]
        links.append(Link(source.key, this.key, "finetuned", "fine-tuned"))
        return render_chain(
            [components, [source], [this]], links, f"lineage of {v.name}@{v.version}"
        )
    parents = [
        version_node(str(p["name"]), int(p["version"]), note=str(p.get("role") or "parent"))
        for p in lineage_parents(v.lineage)
    ]
    if not parents:
        return None
    links = [Link(p.key, this.key, "parent", p.note) for p in parents]
    return render_chain([parents, [this]], links, f"lineage of {v.name}@{v.version}")


def lineage_parents(lineage: Mapping[str, Any] | None) -> list[Mapping[str, Any]]:
    """The parents a lineage document names (``name`` and ``version`` each), else none."""
    found = (lineage or {}).get("parents") or []
    return [
        p
        for p in found
        if isinstance(p, Mapping)
        and isinstance(p.get("name"), str)
        and isinstance(p.get("version"), int)
    ]


def lineage_method(v: SkillVersionRead) -> str:
    """What made a version, in one word: ``fine-tuned`` (from a composition of this
    registry), ``trained`` (from scratch), ``registered`` (from a bundle, with the lineage its
    manifest or its registration recorded) or ``unrecorded``."""
    if v.finetuned_from is not None:
        return "fine-tuned"
    if v.lineage is None:
        return "unrecorded"
    method = str(v.lineage.get("method", "")).lower()
    if method in FINETUNED and v.lineage.get("composition"):
        return "fine-tuned"
    if method in TRAINED:
        return "trained"
    return "registered"


def version_lineage(v: SkillVersionRead, origin: CompositionRead | None) -> dict[str, Any]:
    """What a version page says of its lineage: the method, the drawing, the parents, the
    training config and the request or command it was trained by."""
    lineage: Mapping[str, Any] = v.lineage or {}
    request = lineage.get("request") or lineage.get("command")
    config, details = lineage.get("config"), lineage.get("details")
    return {
        "lineage_method": lineage_method(v),
        "lineage_name": str(lineage.get("method", "")),
        "lineage_svg": version_chain(v, origin),
        "lineage_origin": origin,
        "lineage_parents": lineage_parents(v.lineage),
        "lineage_config": config if isinstance(config, Mapping) else None,
        "lineage_request": request,
        "lineage_details": details if isinstance(details, Mapping) else None,
    }


def render_chain(columns: Sequence[Sequence[Node]], links: Sequence[Link], label: str) -> str:
    """The SVG of boxes in ``columns`` (left to right, each centred) and ``links``."""
    tallest = max((len(col) for col in columns), default=1) or 1
    at: dict[str, tuple[float, float]] = {}
    for i, column in enumerate(columns):
        top = _PAD + (tallest - len(column)) * _DY / 2
        for k, node in enumerate(column):
            at[node.key] = (_PAD + i * _DX, top + k * _DY)
    width = _PAD * 2 + (len(columns) - 1) * _DX + _W
    height = _PAD * 2 + (tallest - 1) * _DY + _H
    svg = Svg(width, height, "lineage", label)
    svg.raw(
        '<defs><marker id="lineage-arrow" viewBox="0 0 10 10" refX="9" refY="5" '
        'markerWidth="7" markerHeight="7" orient="auto-start-reverse">'
        '<path d="M0,0 L10,5 L0,10 z" class="arrowhead"/></marker></defs>'
    )
    for link in links:
        if link.src in at and link.dst in at:
            _link(svg, link, at[link.src], at[link.dst])
    for column in columns:
        for node in column:
            _node(svg, node, at[node.key])
    return svg.close()


def _link(svg: Svg, link: Link, a: tuple[float, float], b: tuple[float, float]) -> None:
    (x1, y1), (x2, y2) = a, b
    svg.open(f"<g class={quoteattr('link ' + link.kind)}>")
    svg.title(link.label or link.kind)
    if abs(x1 - x2) < 1:  # the same column: from the bottom of one box to the top of the next
        sx, sy, ex, ey = x1 + _W / 2, y1 + _H, x2 + _W / 2, y2 - 2
        if y2 < y1:
            sy, ey = y1, y2 + _H + 2
        svg.raw(
            f'<path d="M{sx:.1f},{sy:.1f} L{ex:.1f},{ey:.1f}" marker-end="url(#lineage-arrow)"/>'
        )
    else:
        sx, sy, ex, ey = x1 + _W, y1 + _H / 2, x2 - 2, y2 + _H / 2
        mx = (sx + ex) / 2
        svg.raw(
            f'<path d="M{sx:.1f},{sy:.1f} C{mx:.1f},{sy:.1f} {mx:.1f},{ey:.1f} {ex:.1f},{ey:.1f}" '
            'marker-end="url(#lineage-arrow)"/>'
        )
    svg.close_group()


def _node(svg: Svg, node: Node, at: tuple[float, float]) -> None:
    x, y = at
    classes = " ".join(["node", node.kind, *(["here"] if node.here else [])])
    svg.open(f"<a href={quoteattr(node.href)}>")
    svg.open(f"<g class={quoteattr(classes)} data-ref={quoteattr(node.label)}>")
    svg.title(f"{node.label}{f' ({node.note})' if node.note else ''}")
    svg.raw(f'<rect x="{x:.1f}" y="{y:.1f}" width="{_W:.0f}" height="{_H:.0f}" rx="6"/>')
    svg.text(x + _W / 2, y + (17 if node.note else 25), shorten(node.label, MAX_LABEL), "label")
    if node.note:
        svg.text(x + _W / 2, y + 32, shorten(node.note, MAX_LABEL + 6), "note")
    svg.close_group()
    svg.raw("</a>")
