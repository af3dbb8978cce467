from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from skillbank.acceptance import Acceptance
from skillbank.automata import to_fspa
from skillbank.compose.package import PolicyComponent, policy_bundle_bytes
from skillbank.compose.service import Operand
from skillbank.sim.signatures import grid_signature
from skillbank.skills.bundle import load_bundle
from skillbank.skills.config import TabularQConfig
from skillbank.skills.critics import TabularCritic
from skillbank.skills.skill import TrainedSkill, to_bundle, train_skill
from skillbank.zoo import zoo_entry

GRID = "skillbank/GridWorld-v0"


@pytest.fixture(scope="session")
def grid_skills() -> dict[str, TrainedSkill]:
    """The thesis' grid-world skills, learned by tabular Q-learning (about a second each)."""
    config = TabularQConfig(n_updates=1_000_000, seed=0)
    return {
        "phi1": train_skill(GRID, "F r & F g", config),
        "phi2": train_skill(GRID, "F b", config),
    }


@pytest.fixture(scope="session")
def zoo_plates_operands() -> list[Operand]:
    """The zoo's trained ``traverse`` and ``interrupt`` skills (the plates world, end-effector
    control; SAC 300-200-100 with shaping), with their replay buffers, as operands: the robot
    skills that a composition test needs, without training any (tests/skills trains)."""
    return [
        Operand(name, 1, load_bundle(zoo_entry(name).path, replay_data=True))
        for name in ("traverse", "interrupt")
    ]


@pytest.fixture(scope="session")
def grid_operands(grid_skills: dict[str, TrainedSkill]) -> dict[str, Operand]:
    return {name: Operand(name, 1, to_bundle(s, name)) for name, s in grid_skills.items()}


@pytest.fixture(scope="session")
def stay_policy() -> Callable[[str], bytes]:
    """A factory of "stay" policies (see :func:`make_stay_policy`)."""
    return make_stay_policy


def make_stay_policy(spec: str) -> bytes:
    """A greedy policy that always chooses "stay": it succeeds only by slipping into place."""
    sig = grid_signature()
    from skillbank.spec import parse

    fspa = to_fspa(parse(spec, sig), sig)
    table = np.zeros((80, fspa.n_states, 5), dtype=np.float32)
    table[..., 4] = 1.0
    return policy_bundle_bytes(
        formula="stay",
        acceptance=Acceptance.var(0),
        method="max",
        alpha=1.0,
        world_id=GRID,
        action_space={"type": "discrete", "n": 5},
        components=[PolicyComponent("stay", 1, fspa, TabularCritic(table, 8, 10, "y_major"))],
    )
