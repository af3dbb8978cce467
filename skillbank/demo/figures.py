"""Pictures of greedy grid-world policies, like the thesis' Figure 6.2.

One panel per (product) automaton state that is not terminal: the grid with its regions and
the greedy action in every cell (arrows for moves, a dot for "stay").
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from skillbank.compose.validate import greedy_table, policy_product
from skillbank.runtime import ComposedPolicy
from skillbank.sim.gridworld import MOVES, REGION_COLORS, GridWorldEnv


def greedy_panels(policy: ComposedPolicy) -> list[tuple[str, NDArray[np.int64]]]:
    """``(label, action per cell)`` for each reachable non-terminal product state."""
    manifest = policy.manifest
    prod = policy_product(manifest)
    cells = GridWorldEnv().exact_model().cell_obs
    table = greedy_table(policy, prod, cells)
    panels = []
    for q in prod.non_terminal_states():
        states = prod.component_states(q)
        actions = table[:, q]
        todo = " ; ".join(
            _progress(c["fspa"]["states"][qi])
            for c, qi in zip(manifest["components"], states, strict=True)
        )
        name = states if len(states) > 1 else states[0]
        panels.append((f"q = {name}\nD(q): {todo}", actions))
    return panels


def _progress(state: dict[str, Any]) -> str:
    """What makes progress from an automaton state: its ``D(q)``, or that it is decided."""
    if state.get("final"):
        return "done"
    if state.get("trap"):
        return "failed"
    return str(state.get("progress") or "-")


def save_policy_figure(policy: ComposedPolicy, title: str, path: str | Path) -> Path:
    """Draw :func:`greedy_panels` into one PNG and return its path."""
    # matplotlib is a dev extra, imported to draw
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415
    from matplotlib.patches import Rectangle  # noqa: PLC0415

    env = GridWorldEnv()
    masks = env.region_cells()
    width, height = env.model.width, env.model.height
    panels = greedy_panels(policy)
    ncols = min(4, len(panels))
    nrows = -(-len(panels) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(2.6 * ncols, 3.2 * nrows), squeeze=False)
    for ax in axes.flat[len(panels) :]:
        ax.set_visible(False)
    for ax, (label, actions) in zip(axes.flat, panels, strict=False):
        for name, mask in masks.items():
            colour = np.array(REGION_COLORS.get(name, (200, 170, 60))) / 255
            for s in np.flatnonzero(mask):
                ax.add_patch(Rectangle((s % width - 0.5, s // width - 0.5), 1, 1, color=colour))
                ax.text(s % width, s // width + 0.3, name, ha="center", fontsize=7)
        for cell, a in enumerate(actions.tolist()):
            x, y = cell % width, cell // width
            dx, dy = (int(v) for v in MOVES[a])
            if dx == 0 and dy == 0:
                ax.plot(x, y, "o", color="#1f4e9c", markersize=3)
            else:
                ax.arrow(
                    x - 0.3 * dx,
                    y - 0.3 * dy,
                    0.45 * dx,
                    0.45 * dy,
                    head_width=0.18,
                    length_includes_head=True,
                    color="#222222",
                )
        ax.set_xlim(-0.5, width - 0.5)
        ax.set_ylim(-0.5, height - 0.5)
        ax.set_xticks(range(width))
        ax.set_yticks(range(height))
        ax.tick_params(labelsize=6)
        ax.grid(True, linewidth=0.3)
        ax.set_aspect("equal")
        ax.set_title(label, fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
