"""What a verified bundle must also satisfy to be registered: a sound spec and its own FSPA,
and every file readable by the code that reads it later.

The bundle's signature must be its world's; its spec is re-parsed against that signature and
translated again, and the FSPA so rebuilt must equal the one the bundle carries (a bundle
trained on another automaton than its spec's would compose into nonsense). Then the bundle is
read as compositions read it (:func:`check_usable`).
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


def check_usable(source: Any, limits: Any) -> None:
    """Read the bundle the way compositions and validations will, refusing what fails.

    The same two readers run later on the stored bundle: :func:`load_bundle` (every file,
    ``metrics.json`` included, checked against the manifest and parsed) and
    :func:`skill_from_bundle` (the FSPA, the training config and record, the critic, the actor
    and the replay rebuilt and checked against each other). A bundle they refuse could be
    stored but never used. The refusal names the file (``details["file"]``).
    """
    from skillbank.skills.bundle import load_bundle
    from skillbank.skills.skill import skill_from_bundle

    bundle = load_bundle(source, limits)
    try:
        skill_from_bundle(bundle)
    except ArtifactError as exc:
        raise ArtifactError(
            f"the skill cannot be rebuilt from the bundle: {exc.message}", **exc.details
        ) from exc
