"""Grid-world cases of the skills tests: the thesis' specs, their FSPAs and exact models."""

from __future__ import annotations

from functools import cache
from typing import Any

from skillbank.automata import to_fspa
from skillbank.sim.gridworld import build_grid_model, grid_signature
from skillbank.skills.exact import AugmentedModel, augment
from skillbank.spec import parse

PHI_1 = "F r & F g"
PHI_2 = "F b"


@cache
def grid_fspa(spec: str) -> Any:
    """The FSPA of ``spec`` over the grid world's signature."""
    signature = grid_signature()
    return to_fspa(parse(spec, signature), signature)


@cache
def grid_augmented(spec: str, slip: float = 0.2) -> AugmentedModel:
    """The augmented model of ``spec`` on the thesis' grid world."""
    return augment(build_grid_model(slip=slip), grid_fspa(spec))
