"""The thesis' grid-world case study (its section 6.6.1), end to end through the REST API."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from skillbank.demo.case import CaseStudy, run_case
from skillbank.runtime import load_policy
from skillbank.skills.config import TabularQConfig

GRID = CaseStudy(
    world="skillbank/GridWorld-v0",
    skills={
        "phi1": ("F r & F g", TabularQConfig(seed=0)),
        "phi2": ("F b", TabularQConfig(seed=0)),
        "reach_r": ("F r", TabularQConfig(seed=0)),
        "reach_g": ("F g", TabularQConfig(seed=0)),
    },
    compositions=("phi1 & phi2", "phi1 | phi2"),
    methods=("max", "average"),
    by_spec=("F b & F g & F r",),
    temporal=("F(b & F(r & F g))",),
)


def _draw(policy: bytes, title: str, path: Path) -> None:
    # matplotlib is a dev extra, imported to draw
    from skillbank.demo.figures import save_policy_figure  # noqa: PLC0415

    save_policy_figure(load_policy(policy), title, path)


def run_grid(out_dir: str, episodes: int) -> dict[str, Any]:
    """The grid-world demo; returns the details written to ``results.json``."""
    return run_case(GRID, Path(out_dir), episodes, _draw)
