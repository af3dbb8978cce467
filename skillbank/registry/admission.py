"""What a verified bundle must also satisfy to be registered: a world the server knows, of
the same fingerprint, a sound spec and its own FSPA, and every file readable by the code that
reads it later.

The bundle's world is checked first (:mod:`skillbank.registry.world_check`); its signature
must be its world's; its spec is re-parsed against that signature and
translated again, and the FSPA so rebuilt must equal the one the bundle carries (a bundle
trained on another automaton than its spec's would compose into nonsense). Then the bundle is
read as compositions read it (:func:`check_usable`).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from contextlib import AbstractContextManager
from dataclasses import dataclass
from typing import Any

from skillbank.automata.fspa import ast_text, fspa_of_core
from skillbank.automata.language import fingerprint, language_of_document
from skillbank.automata.residual import state_residuals
from skillbank.automata.serialize import atoms_json, core_outline, fspa_outline
from skillbank.automata.translate import translate
from skillbank.errors import ArtifactError
from skillbank.registry.world_check import WorldCheck, check_world, server_world
from skillbank.skills.bundle import BundleManifest, load_bundle
from skillbank.spec import Atom, StateSignature, atoms, parse


@dataclass(frozen=True)
class Admission:
    """Facts derived from a bundle's spec, stored with the version."""

    world_id: str
    signature: dict[str, Any]
    canonical_spec: str
    predicates: tuple[str, ...]
    #: the language fingerprint (:func:`skillbank.automata.language.fingerprint_of_document`)
    fingerprint: str = ""
    #: the bundle's world against the server's (its record, the warnings, the server's world)
    world: WorldCheck | None = None
    #: every FSPA state's residual fingerprint and acceptance
    #: (:func:`skillbank.automata.residual.state_residuals`), in state order
    residuals: tuple[tuple[str, bool], ...] = ()


def _canonical(doc: Any) -> str:
    return json.dumps(doc, sort_keys=True, separators=(",", ":"))


def world_signature_dict(world_id: str) -> dict[str, Any]:
    """The signature of a world this server knows (by its id, not an alias);
    :class:`WorldError` otherwise, with close matches and how an operator adds a world."""
    signature: dict[str, Any] = server_world(world_id).signature.to_dict()
    return signature


def admit(manifest: BundleManifest, accept_world_mismatch: bool = False) -> Admission:
    """Check a manifest's world (:func:`~skillbank.registry.world_check.check_world`; a
    different world fingerprint only with ``accept_world_mismatch``), signature, spec and
    FSPA; return the derived facts.

    Raises :class:`WorldError`, :class:`SpecError` subclasses or :class:`ArtifactError`.
    """
    world = check_world(manifest, accept_world_mismatch)
    expected = world_signature_dict(manifest.world_id)
    signature = StateSignature.from_dict(manifest.signature)
    if _canonical(signature.to_dict()) != _canonical(expected):
        raise ArtifactError(
            f"the bundle's signature differs from the signature of world {manifest.world_id!r}",
            world_id=manifest.world_id,
        )
    formula = parse(manifest.spec, signature)
    check_own_fspa(manifest.spec, manifest.fspa, formula, signature)
    predicates = tuple(sorted({a.name for a in atoms(formula) if isinstance(a, Atom)}))
    lang = language_of_document(manifest.fspa)  # the document is the spec's own now
    return Admission(
        manifest.world_id,
        expected,
        str(formula),
        predicates,
        fingerprint(lang),
        world,
        state_residuals(lang),
    )


def check_own_fspa(spec_text: str, fspa: Mapping[str, Any], formula: Any, signature: Any) -> None:
    """Refuse a bundle whose FSPA document ``fspa`` is not the one its spec ``spec_text``
    (parsed: ``formula``) translates to, cheapest test first.

    The spec text and atoms are compared before anything is translated; the translated core
    (states, accepting states, truth tables) before any guard is minimised; the whole
    canonical document last. So a wrong automaton costs at most a translation, and every
    step is bounded by the current work budget (:mod:`skillbank.budget`).
    """
    signature.check(formula)
    atom_formulas = atoms(formula)
    claimed = fspa_outline(fspa)
    spec, atom_docs = str(formula), atoms_json(signature, atom_formulas)
    if claimed is None or claimed[:2] != (spec, atom_docs):
        raise _other_automaton(spec_text, "its spec or atoms")
    core = translate(formula, tuple(ast_text(a) for a in atom_formulas))
    if claimed != core_outline(spec, atom_docs, core):
        raise _other_automaton(spec_text, "its states or transitions")
    rebuilt = fspa_of_core(signature, formula, atom_formulas, core).to_json()
    if _canonical(rebuilt) != _canonical(fspa):
        raise _other_automaton(spec_text, "its guards or state flags")


def _other_automaton(spec_text: str, part: str) -> ArtifactError:
    return ArtifactError(
        "the bundle's FSPA differs from the FSPA built from its spec "
        f"{spec_text!r} ({part}): it was trained on another automaton",
        spec=spec_text,
        differs=part,
    )


def check_usable(
    source: Any, limits: Any, budget: Callable[[], AbstractContextManager[Any]]
) -> None:
    """Read the bundle the way compositions and validations will, refusing what fails.

    The same two readers run later on the stored bundle: :func:`load_bundle` (every file,
    ``metrics.json`` included, checked against the manifest and parsed; the replay's data,
    whose dtypes and shapes are all the readers check, streamed rather than held) and
    :func:`skill_from_bundle` (the FSPA, the training config and record, the critic, the actor
    and the replay rebuilt and checked against each other). A bundle they refuse could be
    stored but never used. The refusal names the file (``details["file"]``). ``budget``
    bounds the automaton work (:mod:`skillbank.budget`).
    """
    # it imports torch, needed only to check a bundle
    from skillbank.skills.skill import skill_from_bundle  # noqa: PLC0415

    bundle = load_bundle(source, limits, replay_data=False)  # checked, in bounded memory
    try:
        with budget():  # reading the FSPA back is work its size decides
            skill_from_bundle(bundle)
    except ArtifactError as exc:
        raise ArtifactError(
            f"the skill cannot be rebuilt from the bundle: {exc.message}", **exc.details
        ) from exc
