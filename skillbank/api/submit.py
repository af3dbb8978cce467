"""Submitting work from a request: resolve, check and enqueue, never compute.

:func:`submit_composition` parses the query (syntax errors with their column), refuses more
than :data:`MAX_OPERANDS` distinct skills, resolves every reference to a pinned version
(unknown skills with close matches; archived versions refused), refuses a product automaton
that could exceed the registry's work limit (:func:`check_product_bound`), checks the operands'
compatibility on their manifests with the very check the composition runs
(:func:`skillbank.compose.service.check_compatible`) and that they were trained in one world
definition (:func:`check_one_world`), and creates the composition and its job
in one transaction, or returns the existing composition of the same pinned query, method and
options. Only manifests are read (a few kilobytes each), never critics or replay buffers.
A new composition records the references as written (:func:`resolve_references`);
:func:`submit_recomposition` composes a stale composition's references again.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from skillbank.budget import WorkLimits
from skillbank.compose.by_spec import SpecPlan
from skillbank.compose.query import parse_query
from skillbank.compose.service import (
    MAX_COMPONENTS,
    CompositionOptions,
    Operand,
    check_compatible,
    resolve_query,
)
from skillbank.compose.temporal import TemporalPlan
from skillbank.compose.validate import ValidationOptions
from skillbank.errors import ConfigError, ConflictError, IncompatibleSkillsError, WorkLimitError
from skillbank.registry import Registry, SkillVersion
from skillbank.registry.compositions import CompositionInfo, CompositionStore
from skillbank.registry.spec_catalog import plan_spec
from skillbank.registry.validations import ValidationInfo, ValidationStore
from skillbank.skills.bundle import MANIFEST_FILE, SkillBundle, parse_manifest

MAX_OPERANDS = MAX_COMPONENTS


@dataclass(frozen=True)
class Submission:
    """What a submission did: the composition, whether a job was queued, any validation."""

    composition: CompositionInfo
    queued: bool
    validation: ValidationInfo | None = None


def _options(options: Mapping[str, Any] | None, **fields: str | None) -> CompositionOptions:
    """The options, with top-level fields of the request (``method``, ``extraction``) merged."""
    data = dict(options or {})
    for name, value in fields.items():
        if value is None:
            continue
        if data.get(name, value) != value:
            raise ConfigError(f"{name} {value!r} disagrees with options.{name} {data[name]!r}")
        data[name] = value
    return CompositionOptions.from_dict(data)


def check_validation_options(options: Mapping[str, Any]) -> dict[str, Any]:
    """The options as a plain dict, refused now (:class:`ConfigError`) if they cannot run."""
    data = dict(options)
    try:
        ValidationOptions.from_dict(data)
    except (TypeError, ValueError) as exc:  # wrong types reach the dataclass's comparisons
        raise ConfigError(f"invalid validation options: {exc}") from None
    return data


def _manifest_operand(registry: Registry, version: SkillVersion) -> Operand:
    manifest = parse_manifest(registry.read_artifact(version, MANIFEST_FILE))
    # only the manifest is needed by the compatibility check; no tensors are loaded
    return Operand(version.name, version.version, SkillBundle(manifest, {}, None, {}, None))


@dataclass(frozen=True)
class Resolved:
    """A query resolved to versions: the query over pinned versions, the distinct versions
    (component order) and, for each component, the references written for it (in order of
    first appearance; several when more than one reference resolved to its version)."""

    pinned: str
    versions: list[SkillVersion]
    references: list[list[str]]


def resolve_references(registry: Registry, formula: str) -> Resolved:
    """:func:`resolve_formula`, keeping each component's references as written."""
    query = parse_query(formula)
    if len(query.refs) > MAX_OPERANDS:
        raise ConfigError(
            f"a composition combines at most {MAX_OPERANDS} distinct skills; this query names "
            f"{len(query.refs)}",
            limit=MAX_OPERANDS,
            count=len(query.refs),
        )
    versions = [registry.get_version(ref.name, ref.selector) for ref in query.refs]
    archived = [f"{v.name}@{v.version}" for v in versions if v.archived]
    if archived:
        raise ConflictError(
            f"archived version(s) cannot be composed: {', '.join(archived)}; "
            "pin a live version or use `latest`",
            archived=archived,
        )
    resolved = [(r, v.version) for r, v in zip(query.refs, versions, strict=True)]
    pinned, order = resolve_query(query, resolved)
    component = {(versions[i].name, versions[i].version): k for k, i in enumerate(order)}
    references: list[list[str]] = [[] for _ in order]
    for ref, v in zip(query.refs, versions, strict=True):
        references[component[v.name, v.version]].append(str(ref))
    return Resolved(str(pinned), [versions[i] for i in order], references)


def resolve_formula(registry: Registry, formula: str) -> tuple[str, list[SkillVersion]]:
    """The query pinned to versions, and the versions: syntax errors at their column, at most
    :data:`MAX_OPERANDS` skills, unknown skills with close matches, archived versions refused."""
    resolved = resolve_references(registry, formula)
    return resolved.pinned, resolved.versions


def check_product_bound(limits: WorkLimits, versions: Sequence[SkillVersion]) -> None:
    """Refuse, before anything is queued, a composition whose product automaton could exceed
    ``limits.product_states``: its states are at most the product of its skills' states."""
    sizes = [int(v.fspa.get("n_states", 1)) for v in versions]
    bound = math.prod(sizes)
    if bound > limits.product_states:
        raise WorkLimitError(
            f"the product automaton of {' & '.join(f'{v.name}@{v.version}' for v in versions)} "
            f"may have up to {bound} states ({' x '.join(map(str, sizes))}); at most "
            f"{limits.product_states} are composed (setting SKILLBANK_WORK_MAX_PRODUCT_STATES)",
            resource="product_states",
            size=bound,
            limit=limits.product_states,
            setting="SKILLBANK_WORK_MAX_PRODUCT_STATES",
        )


def check_one_world(versions: Sequence[SkillVersion]) -> None:
    """Refuse versions trained in different definitions of their world (different world
    fingerprints, as their bundles recorded them): their critics value different MDPs."""
    first = versions[0] if versions else None
    for other in versions[1:]:
        if first is not None and other.world_fingerprint != first.world_fingerprint:
            a, b = f"{first.name}@{first.version}", f"{other.name}@{other.version}"
            raise IncompatibleSkillsError(
                f"{a} and {b} were trained in different definitions of world "
                f"{first.world_id!r} (world fingerprints {first.world_fingerprint[:12]}... and "
                f"{other.world_fingerprint[:12]}...): a composition needs one world "
                "fingerprint across its skills",
                skills=[a, b],
                field="world_fingerprint",
                world_fingerprints=[first.world_fingerprint, other.world_fingerprint],
            )


def submit_composition(
    registry: Registry,
    formula: str,
    *,
    method: str | None = None,
    extraction: str | None = None,
    options: Mapping[str, Any] | None = None,
    validate: Mapping[str, Any] | None = None,
    created_by: str | None = None,
    by_spec: Mapping[str, Any] | None = None,
    recomposed_from: str | None = None,
) -> Submission:
    """Queue the composition of ``formula`` (or return the same one composed before).

    ``validate`` (validation options) queues a validation once the policy is stored; for a
    composition that already succeeded, the validation is queued now. ``by_spec`` records
    the specification it was asked for (:func:`submit_composition_by_spec`). The references
    as written and ``formula`` itself are recorded with a new composition;
    ``recomposed_from`` names the composition it composes again (:func:`submit_recomposition`).
    """
    opts = _options(options, method=method, extraction=extraction)
    validation_options = None if validate is None else check_validation_options(validate)
    resolved = resolve_references(registry, formula)
    versions = resolved.versions
    check_product_bound(registry.limits, versions)
    check_compatible(
        [_manifest_operand(registry, v) for v in versions], opts.accept_mismatched_rewards
    )
    check_one_world(versions)
    composition, queued = CompositionStore(registry).create_or_get(
        formula=resolved.pinned,
        method=opts.method,
        options=opts.to_dict(),
        version_ids=[v.id for v in versions],
        payload={"validate": validation_options},
        created_by=created_by,
        by_spec=by_spec,
        references=resolved.references,
        written_formula=formula,
        recomposed_from=recomposed_from,
    )
    validation = None
    if validation_options is not None and composition.status == "succeeded":
        validation = ValidationStore(registry.db).create(
            options=validation_options, composition_id=composition.id, created_by=created_by
        )
    return Submission(composition, queued, validation)


def submit_composition_by_spec(
    registry: Registry,
    spec: str,
    world: str,
    *,
    method: str | None = None,
    extraction: str | None = None,
    options: Mapping[str, Any] | None = None,
    validate: Mapping[str, Any] | None = None,
    created_by: str | None = None,
    temporal: bool = False,
    dry_run: bool = False,
) -> tuple[Submission | None, SpecPlan | TemporalPlan]:
    """Queue the composition of the stored skills of ``world`` whose product has exactly the
    language of ``spec`` (:func:`skillbank.registry.spec_catalog.plan_by_spec`); from the chosen
    query on, exactly :func:`submit_composition`. The composition records the spec, the
    query and the proof (``by_spec``).

    With ``temporal``, a spec no Boolean combination serves is composed along its own
    automaton (:func:`skillbank.registry.spec_catalog.plan_spec`): the plan's stored
    versions are the composition's operands and the spec is its ``temporal`` option. With
    ``dry_run`` nothing is stored or queued: the plan alone comes back (no submission)."""
    opts = _options(options, method=method, extraction=extraction)  # before any search
    if opts.temporal is not None:
        raise ConfigError("the option temporal is set from the spec; give temporal: true")
    plan = plan_spec(registry, spec, world, temporal=temporal)
    if dry_run:
        return None, plan
    extra: dict[str, Any] = {}
    if isinstance(plan, TemporalPlan):
        extra = {"temporal": plan.spec}
        if opts.extraction == "actor":
            raise ConfigError("a temporal composition extracts by gpi only (not actor)")
    submission = submit_composition(
        registry,
        plan.query_text() if isinstance(plan, TemporalPlan) else str(plan.query),
        method=method,
        extraction=extraction,
        options={**dict(options or {}), **extra},
        validate=validate,
        created_by=created_by,
        by_spec=plan.to_dict(),
    )
    return submission, plan


def submit_recomposition(
    registry: Registry,
    composition_id: str,
    *,
    validate: Mapping[str, Any] | None = None,
    created_by: str | None = None,
) -> Submission:
    """Compose the references of composition ``composition_id`` again, with its method and
    options, as :func:`submit_composition` composes a query: a new composition recording
    ``recomposed_from`` (or the existing composition of the versions they resolve to now).

    Refused (:class:`ConflictError`, nothing queued) when its references were not recorded or
    when none of them resolves to another version now, whatever its status: nothing would
    change (``POST /compositions`` with its formula retries a failed composition). A
    reference that resolves to no version now is refused as composing it would be (an
    unknown alias, an archived version).
    """
    source = CompositionStore(registry).get(composition_id)
    if source.references is None or source.written_formula is None:
        raise ConflictError(
            f"composition {composition_id} cannot be recomposed: {source.stale_note}; compose "
            f"its formula {source.formula!r} again instead",
            composition_id=composition_id,
        )
    if not source.stale:
        hint = ""
        if source.status == "failed":
            hint = f"; composing {source.formula!r} again retries the failed composition"
        elif source.by_spec is not None:
            hint = "; composing its spec again chooses the skills anew"
        raise ConflictError(
            f"composition {composition_id} is not stale, recomposing would change nothing: "
            f"{source.stale_note}{hint}",
            composition_id=composition_id,
            status=source.status,
        )
    return submit_composition(
        registry,
        source.written_formula,
        options=source.options,
        validate=validate,
        created_by=created_by,
        recomposed_from=source.id,
    )


def submit_validation(
    registry: Registry,
    *,
    options: Mapping[str, Any],
    composition_id: str | None = None,
    skill: str | None = None,
    version: str | int | None = None,
    created_by: str | None = None,
) -> ValidationInfo:
    """Queue a validation of a composition (once its policy is stored) or of a skill version
    (``latest`` by default)."""
    options = check_validation_options(options)
    if (composition_id is None) == (skill is None):
        raise ConfigError("give exactly one of composition_id or skill (with an optional version)")
    store = ValidationStore(registry.db)
    if skill is None:
        # 404 for an unknown composition, 409 while its policy is not ready
        CompositionStore(registry).policy(composition_id or "")
        return store.create(options=options, composition_id=composition_id, created_by=created_by)
    stored = registry.get_version(skill, "latest" if version is None else version)
    return store.create(options=options, version_id=stored.id, created_by=created_by)
