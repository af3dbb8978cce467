"""skillbank.sim: Gymnasium worlds of the thesis' experiments and the FSPA-augmented wrapper.

Importing this package registers ``skillbank/GridWorld-v0``, ``skillbank/Plates-v0`` and
``skillbank/PlatesEE-v0`` with Gymnasium. Simulators start only when an env is made; a world's
:class:`~skillbank.spec.StateSignature` is available without one (:func:`world_signature`), so a
spec can be checked against a world before anything runs.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import gymnasium as gym

from skillbank.errors import WorldError, close_matches
from skillbank.sim.signatures import grid_signature, plates_signature
from skillbank.spec import StateSignature


@dataclass(frozen=True)
class WorldInfo:
    """A registered world: its Gymnasium id, entry point, signature factory and the facts a
    trainer needs about it.

    :param episode_length_kwarg: the constructor argument that sets the episode length.
    :param curriculum_radii: the reverse curriculum's start and final radius, in the world's
        unit (cells; metres of end-effector distance). The plates' regions are 5 cm balls: a
        start radius of 5 cm lands most curriculum starts inside the region, so the automaton
        advances at reset and the start teaches nothing; 10 cm does not.
    """

    world_id: str
    entry_point: str
    signature: Callable[[], StateSignature]
    description: str
    episode_length_kwarg: str
    curriculum_radii: tuple[float, float]

    def episode_kwargs(self, horizon: int) -> dict[str, Any]:
        """Constructor arguments that set the world's episode length to ``horizon`` steps."""
        return {self.episode_length_kwarg: horizon}


WORLDS: Mapping[str, WorldInfo] = MappingProxyType(
    {
        "skillbank/GridWorld-v0": WorldInfo(
            "skillbank/GridWorld-v0",
            "skillbank.sim.gridworld:GridWorldEnv",
            grid_signature,
            "8 x 10 grid, 5 actions, slip 0.2, regions r, g, b (thesis 6.6.1)",
            "horizon",
            (1.0, 15.0),
        ),
        "skillbank/Plates-v0": WorldInfo(
            "skillbank/Plates-v0",
            "skillbank.sim.plates:PlatesEnv",
            plates_signature,
            "KUKA iiwa, joint velocities at 20 Hz, plates and a hand (thesis 6.6.2)",
            "episode_steps",
            (0.1, 0.6),
        ),
        "skillbank/PlatesEE-v0": WorldInfo(
            "skillbank/PlatesEE-v0",
            "skillbank.sim.plates:PlatesEEEnv",
            plates_signature,
            "the plates scene with Cartesian end-effector velocity control",
            "episode_steps",
            (0.1, 0.6),
        ),
    }
)

#: Short names accepted wherever a world id is (``make demo WORLD=grid``).
WORLD_ALIASES: Mapping[str, str] = MappingProxyType(
    {
        "grid": "skillbank/GridWorld-v0",
        "plates": "skillbank/Plates-v0",
        "plates_ee": "skillbank/PlatesEE-v0",
    }
)


def resolve_world_id(world_id: str) -> str:
    """The registered id for ``world_id`` or an alias of it; :class:`WorldError` otherwise."""
    if world_id in WORLDS:
        return world_id
    if world_id in WORLD_ALIASES:
        return WORLD_ALIASES[world_id]
    known = [*WORLDS, *WORLD_ALIASES]
    matches = close_matches(world_id, known)
    hint = f"; did you mean {', '.join(repr(m) for m in matches)}?" if matches else ""
    raise WorldError(
        f"unknown world {world_id!r}{hint} (known: {', '.join(known)})",
        world_id=world_id,
        close_matches=matches,
    )


def world_info(world_id: str) -> WorldInfo:
    """The registered facts of ``world_id`` or an alias of it; :class:`WorldError` otherwise."""
    return WORLDS[resolve_world_id(world_id)]


def world_signature(world_id: str) -> StateSignature:
    """The state signature of a registered world (its default configuration)."""
    return world_info(world_id).signature()


def _register() -> None:
    for info in WORLDS.values():
        if info.world_id not in gym.registry:
            gym.register(id=info.world_id, entry_point=info.entry_point)


_register()

from skillbank.sim.fspa_env import (  # noqa: E402  (the worlds are registered first)
    FSPAEnv,
    fspa_env_factory,
    make_fspa_env,
)
from skillbank.sim.starts import ReverseCurriculum  # noqa: E402

__all__ = [
    "WORLDS",
    "WORLD_ALIASES",
    "FSPAEnv",
    "ReverseCurriculum",
    "WorldInfo",
    "fspa_env_factory",
    "make_fspa_env",
    "resolve_world_id",
    "world_info",
    "world_signature",
]
