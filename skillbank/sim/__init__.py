"""skillbank.sim: the worlds of the thesis' experiments and the FSPA-augmented wrapper.

The grid world and the plates worlds are defined as every world is (TOML files shipped in
:mod:`skillbank.worlds`); importing this package registers every world this process knows
with Gymnasium (``skillbank/GridWorld-v0``, ``skillbank/Plates-v0``, ``skillbank/PlatesEE-v0``
and those of installed packages and ``SKILLBANK_WORLD_PATH``). Simulators start only when an
env is made; a world's :class:`~skillbank.spec.StateSignature` is available without one
(:func:`world_signature`), so a spec can be checked against a world before anything runs.
"""

from __future__ import annotations

from skillbank.worlds import default_catalog, get_world, make_world, resolve_world_id
from skillbank.worlds import world_signature as world_signature

default_catalog()  # registers the worlds with Gymnasium

from skillbank.sim.fspa_env import (  # noqa: E402  (the worlds are registered first)
    FSPAEnv,
    fspa_env_factory,
    make_fspa_env,
)
from skillbank.sim.starts import ReverseCurriculum  # noqa: E402

__all__ = [
    "FSPAEnv",
    "ReverseCurriculum",
    "fspa_env_factory",
    "get_world",
    "make_fspa_env",
    "make_world",
    "resolve_world_id",
    "world_signature",
]
