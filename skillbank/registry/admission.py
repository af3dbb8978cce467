"""What a verified bundle must also satisfy to be registered: a sound spec and its own FSPA.

The bundle's signature must be its world's; its spec is re-parsed against that signature and
translated again, and the FSPA so rebuilt must equal the one the bundle carries (a bundle
trained on another automaton than its spec's would compose into nonsense).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

from skillbank.errors import ArtifactError, WorldError, close_matches
from skillbank.skills.bundle import BundleManifest


@dataclass(frozen=True)
class Admission:
    """Facts derived from a bundle's spec, stored with the version."""

    world_id: str
    signature: dict[str, Any]
    canonical_spec: str
    predicates: tuple[str, ...]


def _canonical(doc: Any) -> str:
    return json.dumps(doc, sort_keys=True, separators=(",", ":"))


def world_signature_dict(world_id: str) -> dict[str, Any]:
    """The signature of a world skillbank.sim knows; :class:`WorldError` otherwise."""
    from skillbank import sim

    if world_id not in sim.WORLDS:
        matches = close_matches(world_id, sim.WORLDS)
        hint = f"; did you mean {', '.join(repr(m) for m in matches)}?" if matches else ""
        raise WorldError(
            f"unknown world {world_id!r}{hint} (known: {', '.join(sim.WORLDS)})",
            world_id=world_id,
            close_matches=matches,
        )
    return sim.world_signature(world_id).to_dict()


def admit(manifest: BundleManifest) -> Admission:
    """Check a manifest's world, signature, spec and FSPA; return the derived facts.

    Raises :class:`WorldError`, :class:`SpecError` subclasses or :class:`ArtifactError`.
    """
    from skillbank.automata import to_fspa
    from skillbank.spec import Atom, StateSignature, atoms, parse

    expected = world_signature_dict(manifest.world_id)
    signature = StateSignature.from_dict(manifest.signature)
    if _canonical(signature.to_dict()) != _canonical(expected):
        raise ArtifactError(
            f"the bundle's signature differs from the signature of world {manifest.world_id!r}",
            world_id=manifest.world_id,
        )
    formula = parse(manifest.spec, signature)
    rebuilt = to_fspa(formula, signature).to_json()
    if _canonical(rebuilt) != _canonical(manifest.fspa):
        raise ArtifactError(
            "the bundle's FSPA differs from the FSPA built from its spec "
            f"{manifest.spec!r}: it was trained on another automaton",
            spec=manifest.spec,
        )
    predicates = tuple(sorted({a.name for a in atoms(formula) if isinstance(a, Atom)}))
    return Admission(manifest.world_id, expected, str(formula), predicates)


def check_models(source: Any, manifest: BundleManifest, limits: Any) -> None:
    """Rebuild the bundle's critic, actor and training config from what it holds.

    A bundle whose tensors match its manifest but whose critic description does not fit them
    (or names an unknown kind, or a config no trainer reads) could be stored but never
    composed: refuse it now. Only the critic and actor files are read (they are small);
    safetensors parses them without unpickling anything.
    """
    from safetensors import SafetensorError
    from safetensors.numpy import load as load_tensors

    from skillbank.errors import SkillbankError
    from skillbank.skills.actors import actor_from_arrays
    from skillbank.skills.bundle import ACTOR_FILE, CRITIC_FILE
    from skillbank.skills.bundle.zipformat import open_source
    from skillbank.skills.config import config_from_dict
    from skillbank.skills.critics import critic_from_arrays

    src = open_source(source, limits)
    try:

        def tensors(name: str) -> dict[str, Any]:
            try:
                return dict(load_tensors(b"".join(src.iter_chunks(name))))
            except SafetensorError as exc:
                raise ArtifactError(f"{name}: {exc}") from None

        try:
            critic_from_arrays(manifest.critic.kind, manifest.critic.arch, tensors(CRITIC_FILE))
            if manifest.actor is not None:
                actor_from_arrays(manifest.actor.kind, manifest.actor.arch, tensors(ACTOR_FILE))
            config_from_dict({**manifest.config, "algorithm": manifest.algorithm})
        except SkillbankError as exc:
            raise ArtifactError(f"the bundle's models cannot be rebuilt: {exc.message}") from exc
    finally:
        src.close()
