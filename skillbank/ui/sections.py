"""The drawn parts of the pages: automata, curves, policy pictures, each cached by content.

A drawing depends only on immutable content (a bundle's sha256, a policy's sha256), so it is
computed once per content and kept in a small cache: pages answer fast after their first view.
"""

from __future__ import annotations

import logging
import threading
from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from skillbank.api.schemas import CompositionRead, TrainingRead, ValidationRead
from skillbank.compose.query import parse_query
from skillbank.errors import SkillbankError
from skillbank.registry import Registry
from skillbank.registry.compositions import CompositionStore
from skillbank.ui import views
from skillbank.ui.diagram import fspa_diagram, product_diagram, render_diagram
from skillbank.ui.lineage import composition_chain, version_lineage
from skillbank.ui.pictures import GRID_WORLD, grid_policy_svg, path_layout, robot_paths_svg
from skillbank.ui.plots import Series, render_plot, sparkline, training_series

logger = logging.getLogger(__name__)

#: Automata with more states than this are listed, not drawn.
MAX_DRAWN_STATES = 64
_CACHE_SIZE = 256


class DrawingCache:
    """A bounded, thread-safe map from content keys to drawings."""

    def __init__(self, size: int = _CACHE_SIZE) -> None:
        self._items: OrderedDict[tuple[str, ...], str | None] = OrderedDict()
        self._lock = threading.Lock()
        self._size = size

    def get(self, key: tuple[str, ...], draw: Callable[[], str | None]) -> str | None:
        """The drawing of ``key``, drawn by ``draw`` the first time."""
        with self._lock:
            if key in self._items:
                self._items.move_to_end(key)
                return self._items[key]
        drawing = draw()
        with self._lock:
            self._items[key] = drawing
            while len(self._items) > self._size:
                self._items.popitem(last=False)
        return drawing


_drawings = DrawingCache()


def version_sections(view: views.VersionView) -> dict[str, Any]:
    """A version page's automaton diagram and training curve."""
    v = view.version
    n_states = int(view.fspa.get("n_states", len(view.fspa.get("states", ()))))
    fspa_svg = None
    if n_states <= MAX_DRAWN_STATES:
        fspa_svg = _drawings.get(
            ("fspa", v.bundle_sha256), lambda: render_diagram(fspa_diagram(view.fspa))
        )
    series = training_series(v.training_record)
    curve_svg = None
    if series:
        curve_svg = _drawings.get(
            ("curve", v.bundle_sha256), lambda: render_plot(series, _x_label(v.algorithm))
        )
    return {
        "n_states": n_states,
        "fspa_svg": fspa_svg,
        "curve_svg": curve_svg,
        "paths_svg": _episode_paths(v.world_id, view.validations),
        "paths_legend": _paths_legend(v.world_id),
        "max_drawn": MAX_DRAWN_STATES,
        "fspa_states": list(view.fspa.get("states", ())),
        **version_lineage(v, view.origin),
    }


def _paths_legend(world: str) -> str:
    """What a world's path pictures show, said under them."""
    layout = path_layout(world)
    if layout is None:
        return ""
    if layout.hand is not None:
        return (
            "End-effector paths of the episodes the newest validation kept, seen from above: "
            "plates red, green, blue (the reach radius), the sight box dashed, the hand in grey "
            "while in sight; the path starts at the hollow dot."
        )
    targets = ", ".join(name for name, _, _ in layout.targets)
    return (
        f"Paths of {layout.label} in the episodes the newest validation kept, seen from above "
        f"(x to the right, y upwards){f', with {targets}' if targets else ''}; the path starts "
        "at the hollow dot."
    )


def _x_label(algorithm: str) -> str:
    return "updates" if algorithm.startswith("tabular") else "environment steps"


def composition_sections(registry: Registry, c: CompositionRead) -> dict[str, Any]:
    """A composition page's product diagram, exact report and policy picture."""
    versions = [registry.get_version(op.skill, op.version) for op in c.operands]
    world = versions[0].world_id if versions else ""
    product_svg, product_note = None, ""
    bound = 1
    for v in versions:
        bound *= int(v.fspa.get("n_states", 1))
    n_states = int((c.product or {}).get("n_states", bound))
    temporal = (c.record or {}).get("temporal")
    if temporal is not None:
        product_svg, product_note = _spec_drawing(registry, c)
    elif n_states > MAX_DRAWN_STATES:
        product_note = f"{n_states} states: only products of at most {MAX_DRAWN_STATES} are drawn"
    else:
        acceptance = parse_query(c.formula).acceptance()
        key = ("product", str(acceptance), *(v.bundle_sha256 for v in versions))
        try:
            product_svg = _drawings.get(
                key, lambda: render_diagram(product_diagram([v.fspa for v in versions], acceptance))
            )
        except SkillbankError as exc:
            product_note = f"not drawn: {exc.message}"
    picture, picture_note = _policy_picture(registry, c, world)
    record: Mapping[str, Any] = c.record or {}
    return {
        "world_id": world,
        "product_svg": product_svg,
        "product_note": product_note,
        "exact": record.get("exact") or None,
        "extraction": (record.get("extraction") or {}).get("kind"),
        "policy_svg": picture,
        "policy_note": picture_note,
        "paths_legend": _paths_legend(world),
        "lineage_svg": composition_chain(c),
        "temporal": temporal,
        "pending": c.status in ("queued", "running")
        or any(val.status in ("queued", "running") for val in c.validations),
    }


def _spec_drawing(registry: Registry, c: CompositionRead) -> tuple[str | None, str]:
    """A temporal composition's automaton: its spec's own FSPA (from the policy bundle)."""
    if c.policy is None:
        return None, "drawn once the policy is stored"
    sha = c.policy.sha256

    def draw() -> str:
        # the runtime imports torch; pages load without it
        from skillbank.runtime import policy_manifest  # noqa: PLC0415

        policy = CompositionStore(registry).policy_bytes(c.id)
        return render_diagram(fspa_diagram(policy_manifest(policy)["temporal"]["fspa"]))

    try:
        return _drawings.get(("temporal", sha), draw), ""
    except SkillbankError as exc:
        return None, f"not drawn: {exc.message}"


def _policy_picture(registry: Registry, c: CompositionRead, world: str) -> tuple[str | None, str]:
    """The grid's greedy-action panels, or a robot world's stored validation episodes."""
    if c.policy is None:
        return None, "no policy yet"
    if world == GRID_WORLD:
        sha = c.policy.sha256

        def draw() -> str:
            return grid_policy_svg(CompositionStore(registry).policy_bytes(c.id))

        return _drawings.get(("grid-policy", sha), draw), ""
    if path_layout(world) is not None:
        paths = _episode_paths(world, c.validations)
        return paths, "" if paths else "no validation has kept episodes yet (each keeps two)"
    return None, f"no picture for the world {world}"


def _episode_paths(world: str, validations: Sequence[ValidationRead]) -> str | None:
    """The path field's paths (a robot's end effector) in the episodes the newest validation
    kept, for a world that declares one."""
    layout = path_layout(world)
    if layout is None:
        return None
    kept = views.first_trajectories(validations)
    if not kept:
        return None
    key = ("paths", world, *(v.id for v in validations if v.report))
    return _drawings.get(key, lambda: robot_paths_svg(kept, layout))


def training_sections(t: TrainingRead) -> dict[str, Any]:
    """A training page's curve: each run's mean episode return and evaluated success as it
    reported them (drawn afresh: a running training's curve grows)."""
    series = []
    several = len(t.runs) > 1
    for run in t.runs:
        suffix = f" (seed {run.seed})" if several else ""
        returns = tuple(
            (float(p.step), float(p.mean_return)) for p in run.curve if p.mean_return is not None
        )
        success = tuple(
            (float(p.step), float(p.success)) for p in run.curve if p.success is not None
        )
        if returns:
            series.append(Series(f"mean return{suffix}", returns))
        if success:
            series.append(Series(f"evaluated success{suffix}", success))
    return {
        "curve_svg": render_plot(series, _x_label(t.algorithm)) if series else None,
        "pending": t.status in ("queued", "running"),
    }


def seed_curves(t: TrainingRead) -> str | None:
    """A training's row in the list: one small curve per seed, its evaluated success where
    it has one, else its mean episode return; None before any progress."""
    series = []
    for run in t.runs:
        success = tuple(
            (float(p.step), float(p.success)) for p in run.curve if p.success is not None
        )
        returns = tuple(
            (float(p.step), float(p.mean_return)) for p in run.curve if p.mean_return is not None
        )
        points, what = (success, "evaluated success") if len(success) > 1 else (returns, "return")
        if points:
            series.append(Series(f"seed {run.seed}: {what}", points))
    return sparkline(series) if series else None
