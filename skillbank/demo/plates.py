"""The seed's robot case study (its section 6.6.2) on ``PlatesEE-v0``, through the REST API.

``traverse`` and ``interrupt`` are learned with SAC on the FSPA-augmented world, registered,
composed (``traverse & interrupt``, by max and by average) with an actor extracted from the
frozen composed critic on the skills' replay data, and validated in simulation.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from skillbank.demo.case import CaseStudy, run_case
from skillbank.skills.config import PLATES_SAC, SACConfig

TRAVERSE = "F(psi_r & F(psi_g & F psi_b))"
INTERRUPT = "(hand_in_sight -> F psi_h) U psi_b"
DEFAULT_BUDGET = 30_000


def plates_case(budget: int, extraction_updates: int) -> CaseStudy:
    config = SACConfig(budget=budget, seed=0, **PLATES_SAC)
    return CaseStudy(
        world="skillbank/PlatesEE-v0",
        skills={"traverse": (TRAVERSE, config), "interrupt": (INTERRUPT, config)},
        compositions=("traverse & interrupt",),
        composition_options={"extraction_updates": extraction_updates},
        methods=("max", "average"),
    )


def run_plates(out_dir: str, episodes: int, budget: int | None) -> dict[str, Any]:
    """The robot demo; ``budget`` SAC steps per skill (default :data:`DEFAULT_BUDGET`)."""
    steps = budget or DEFAULT_BUDGET
    return run_case(plates_case(steps, max(2_000, steps // 5)), Path(out_dir), episodes, None)
