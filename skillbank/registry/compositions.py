"""The composition store: compositions of pinned skill versions, their jobs, policies, results.

A composition is identified by its *canonical key* (a digest of the query over pinned
versions, the method and the options, see :func:`canonical_key`): asking for the same one
again returns the stored composition instead of computing it twice. Creating a composition
writes the composition, its operands, its first job and the link between them in one
transaction, so a queued composition always has a job and a job never lacks its composition.

A composition's status is its own once it succeeded (its policy is stored), and otherwise
that of its newest job: a job failed by recovery (worker lost) fails its composition even
when no handler was left to say so.

The composed policy is a blob referenced from ``composition_artifacts`` (``RESTRICT`` on the
blob), so it cannot be deleted while its composition exists.

A composition keeps the references its request wrote (``traverse``, ``reach@prod``,
``reach@3``): each operand row holds those that resolved to its version
(``composition_operands.reference``, space-separated when several references resolved to the
same version and became one component), and the stored options hold the query as written
(under :data:`WRITTEN_FORMULA`, never part of the options the canonical key and the job read).
Reading a composition resolves its references again, for a whole page at once: each operand's
``latest`` comes with the operands' query, the aliases with one more query when there are any
(:func:`current_versions`), never a query per composition. A reference that now resolves to
another version (a newer ``latest``, a moved alias) makes the composition *stale*, which is
reported, never acted on; ``POST .../recompose`` composes the same references again.
Compositions stored before references were kept have none (their staleness is unknown). A
composition also lists the compositions recomposed from it and the skill versions fine-tuned
from it.
"""

from __future__ import annotations

import hashlib
import json
import logging
import uuid
import zlib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime
from typing import Any

import sqlalchemy as sa
from sqlalchemy.orm import Session, aliased

from skillbank.errors import ConfigError, ConflictError, JobError, NotFoundError
from skillbank.registry.blobs import insert_ignore
from skillbank.registry.jobs import JobInfo, JobStore, job_to_domain
from skillbank.registry.models import (
    AliasRow,
    CompositionOperandRow,
    CompositionRow,
    JobRow,
    SkillRow,
    VersionRow,
    utcnow,
)
from skillbank.registry.queries import aware, newest_first
from skillbank.registry.store import Registry
from skillbank.registry.work_models import CompositionArtifactRow, CompositionJobRow

logger = logging.getLogger(__name__)

COMPOSITION_JOB = "composition"
#: The key of a composition's stored options that holds its query as the request wrote it.
WRITTEN_FORMULA = "written_formula"
#: A component's references, space-separated, fit ``composition_operands.reference``.
MAX_REFERENCES_CHARS = 200
POLICY_ROLE = "policy"
POLICY_FILE = "policy.zip"
#: The id of :meth:`CompositionStore.warm_reads`'s probe (the nil UUID: no composition's id).
PROBE_ID = str(uuid.UUID(int=0))


@dataclass(frozen=True)
class OperandInfo:
    """Component ``position`` of a composition is version ``version`` of ``skill``.

    ``references``: the references written for it (``reach``, ``reach@prod``), more than one
    when several resolved to this version; None when they were not recorded.
    """

    position: int
    skill: str
    version: int
    version_id: int
    references: tuple[str, ...] | None = None


def split_reference(reference: str) -> tuple[str, str]:
    """``(skill, selector)`` of a reference as written: ``reach`` is ``(reach, latest)``."""
    name, _, selector = reference.partition("@")
    return name, selector or "latest"


def is_pinned(selector: str) -> bool:
    """Whether a selector is a version number (it never resolves to another version)."""
    return selector.isascii() and selector.isdigit()


@dataclass(frozen=True)
class ReferenceInfo:
    """A reference as written, the version it resolved to when composed (``was``, that of
    component ``position``) and the one it resolves to now (``now``; None when it resolves to
    none, ``reason`` says why). ``now_archived``: the version it names now is archived (a
    composition of it would be refused)."""

    reference: str
    skill: str
    position: int
    was: int
    now: int | None
    now_archived: bool = False
    reason: str | None = None

    @property
    def moved(self) -> bool:
        """Whether the reference resolves to another version (or to none) now."""
        return self.now != self.was


@dataclass(frozen=True)
class VersionRef:
    """Version ``version`` of skill ``name``."""

    name: str
    version: int


@dataclass(frozen=True)
class PolicyInfo:
    """The stored composed-policy zip."""

    sha256: str
    size: int
    filename: str


@dataclass(frozen=True)
class CompositionInfo:
    """A composition as stored (frozen; never an ORM row)."""

    id: str
    formula: str
    canonical_key: str
    method: str
    options: Mapping[str, Any]
    status: str
    operands: tuple[OperandInfo, ...]
    product: Mapping[str, Any] | None
    record: Mapping[str, Any] | None
    error: str | None
    policy: PolicyInfo | None
    job: JobInfo | None
    created_by: str | None
    created_at: datetime
    updated_at: datetime
    #: asked for by specification: spec, world, chosen query, skills and equivalence proof
    by_spec: Mapping[str, Any] | None = None
    #: the query as its request wrote it (None: not recorded)
    written_formula: str | None = None
    #: every reference with the version it resolved to then and now (None: not recorded)
    references: tuple[ReferenceInfo, ...] | None = None
    #: the composition this one composed again, and those that composed this one again
    recomposed_from: str | None = None
    recomposed_as: tuple[str, ...] = ()
    #: the skill versions fine-tuned from this composition
    finetuned: tuple[VersionRef, ...] = ()

    @property
    def stale(self) -> bool | None:
        """Whether some reference resolves to another version now (None: not recorded)."""
        return None if self.references is None else any(r.moved for r in self.references)

    @property
    def moved(self) -> tuple[ReferenceInfo, ...]:
        """The references that resolve to another version (or to none) now."""
        return tuple(r for r in self.references or () if r.moved)

    @property
    def stale_note(self) -> str:
        """One sentence on whether the composition is stale and why."""
        if self.references is None:
            return (
                "its references were not recorded (composed before they were kept): whether "
                "it is stale is unknown"
            )
        if self.moved:
            return "; ".join(_moved_text(r) for r in self.moved)
        archived = [r for r in self.references if r.now_archived]
        if archived:
            names = ", ".join(f"{r.skill}@{r.now}" for r in archived)
            return f"nothing moved, but {names} is archived now"
        if self.by_spec is not None:
            return (
                "nothing moved: chosen by specification, its references pin versions, which "
                "never move"
            )
        return "nothing moved: every reference resolves to the version it was composed with"


def _moved_text(r: ReferenceInfo) -> str:
    if r.now is None:
        return f"{r.reference} resolves to no version now ({r.reason}; was {r.skill}@{r.was})"
    text = f"{r.reference} resolves to {r.skill}@{r.now} now (was {r.skill}@{r.was})"
    return f"{text}; {r.reason}" if r.reason else text


def canonical_key(pinned_formula: str, method: str, options: Mapping[str, Any]) -> str:
    """``sha256(json({query, method, options}))``: equal for the same composition.

    ``pinned_formula`` is the normalised query text over pinned versions (``a@3 & b@1``).
    """
    text = json.dumps(
        {"query": pinned_formula, "method": method, "options": dict(options)},
        sort_keys=True,
        separators=(",", ":"),
    )
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _effective(row: CompositionRow, job: JobInfo | None) -> tuple[str, str | None]:
    if row.status == "succeeded" or job is None:
        return row.status, row.error
    return job.status, job.error if job.status == "failed" else None


def composition_to_domain(s: Session, row: CompositionRow) -> CompositionInfo:
    """A composition row with its operands, newest job and policy, as a frozen value."""
    return compositions_to_domain(s, [row])[0]


def encode_references(references: Sequence[str]) -> str:
    """A component's references as ``composition_operands.reference`` holds them."""
    return " ".join(references)


def decode_references(column: str | None) -> tuple[str, ...] | None:
    """The references :func:`encode_references` wrote (None for a row without any)."""
    return None if column is None else tuple(column.split())


# Built once: constructing a statement costs more than running it on a small page; the
# expanding parameters take the lists.
_LATEST_OF = (
    sa.select(
        SkillRow.name,
        sa.literal("latest").label("selector"),
        sa.func.max(VersionRow.version).label("version"),
        sa.literal(False).label("archived"),
    )
    .join(VersionRow, VersionRow.skill_id == SkillRow.id)
    .where(SkillRow.name.in_(sa.bindparam("latest", expanding=True)), ~VersionRow.archived)
    .group_by(SkillRow.name)
)
_ALIASES_OF = (
    sa.select(SkillRow.name, AliasRow.alias, VersionRow.version, VersionRow.archived)
    .join(AliasRow, AliasRow.skill_id == SkillRow.id)
    .join(VersionRow, VersionRow.id == AliasRow.version_id)
    .where(
        SkillRow.name.in_(sa.bindparam("alias_names", expanding=True)),
        AliasRow.alias.in_(sa.bindparam("aliases", expanding=True)),
    )
)
_RESOLVE: dict[tuple[bool, bool], Any] = {
    (True, False): _LATEST_OF,
    (False, True): _ALIASES_OF,
    (True, True): sa.union_all(_LATEST_OF, _ALIASES_OF),
}


def current_versions(
    s: Session,
    references: Iterable[tuple[str, str]],
    known: Mapping[tuple[str, str], tuple[int, bool]] | None = None,
) -> dict[tuple[str, str], tuple[int, bool]]:
    """What each ``(skill, selector)`` resolves to now: ``(version, archived)``, by the rules
    of :meth:`Registry.get_version` (``latest``: the newest version not archived; an alias:
    the version it points at; a number: itself). ``known`` holds what was read already (the
    operands' query reads each skill's latest version). One query for the rest (none when
    nothing is left); a reference that resolves to nothing is left out."""
    wanted = set(references)
    out: dict[tuple[str, str], tuple[int, bool]] = {
        key: value for key, value in (known or {}).items() if key in wanted
    }
    for name, selector in wanted:
        if is_pinned(selector):
            out[name, selector] = (int(selector), False)
    left = wanted - set(out)
    latest = sorted({n for n, sel in left if sel == "latest"})
    aliases = {(n, sel) for n, sel in left if sel != "latest"}
    if not latest and not aliases:
        return out
    params = {
        "latest": latest,
        "alias_names": sorted({n for n, _ in aliases}),
        "aliases": sorted({a for _, a in aliases}),
    }
    statement = _RESOLVE[bool(latest), bool(aliases)]
    for name, selector, version, archived in s.execute(statement, params).all():
        key = (str(name), str(selector))
        if key in wanted:
            out[key] = (int(version), bool(archived))
    return out


def _references(
    operands: Sequence[OperandInfo], now: Mapping[tuple[str, str], tuple[int, bool]]
) -> tuple[ReferenceInfo, ...] | None:
    """Each reference of a composition's operands, with the version it resolves to now."""
    if not operands or any(op.references is None for op in operands):
        return None
    out = []
    for op in operands:
        for reference in op.references or ():
            name, selector = split_reference(reference)
            found = now.get((name, selector))
            reason = None
            if found is None:
                reason = (
                    f"{name} has no version that is not archived"
                    if selector == "latest"
                    else f"{name} has no alias {selector!r}"
                )
            elif found[1]:
                reason = f"{name}@{found[0]} is archived: a composition of it would be refused"
            out.append(
                ReferenceInfo(
                    reference=reference,
                    skill=op.skill,
                    position=op.position,
                    was=op.version,
                    now=None if found is None else found[0],
                    now_archived=found is not None and found[1],
                    reason=reason,
                )
            )
    return tuple(out)


_POLICY, _RECOMPOSED, _FINETUNED = 0, 1, 2
# The rows related to compositions ``ids``, in one statement (built once): the policy
# (``item`` its filename, ``sha256``, ``number`` its size), the compositions recomposed from
# each (``item`` their id) and the versions fine-tuned from each (``item`` the skill, ``number``
# the version), oldest first.
_RELATED: sa.CompoundSelect[*tuple[Any, ...]] = sa.union_all(
    sa.select(
        sa.literal(_POLICY).label("kind"),
        CompositionArtifactRow.composition_id.label("source"),
        CompositionArtifactRow.filename.label("item"),
        CompositionArtifactRow.blob_sha256.label("sha256"),
        CompositionArtifactRow.size.label("number"),
        CompositionArtifactRow.created_at.label("created_at"),
    ).where(
        CompositionArtifactRow.composition_id.in_(sa.bindparam("ids", expanding=True)),
        CompositionArtifactRow.role == POLICY_ROLE,
    ),
    sa.select(
        sa.literal(_RECOMPOSED),
        CompositionRow.recomposed_from,
        CompositionRow.id,
        sa.cast(sa.null(), sa.String),
        sa.cast(sa.null(), sa.BigInteger),
        CompositionRow.created_at,
    ).where(CompositionRow.recomposed_from.in_(sa.bindparam("ids", expanding=True))),
    sa.select(
        sa.literal(_FINETUNED),
        VersionRow.finetuned_from,
        SkillRow.name,
        sa.cast(sa.null(), sa.String),
        sa.cast(VersionRow.version, sa.BigInteger),
        VersionRow.created_at,
    )
    .join(SkillRow, SkillRow.id == VersionRow.skill_id)
    .where(VersionRow.finetuned_from.in_(sa.bindparam("ids", expanding=True))),
).order_by(
    sa.literal_column("kind"),
    sa.literal_column("created_at"),
    sa.literal_column("item"),
    sa.literal_column("number"),
)


@dataclass
class _Related:
    policies: dict[str, PolicyInfo]
    recomposed_as: dict[str, list[str]]
    finetuned: dict[str, list[VersionRef]]


def _related(s: Session, ids: Sequence[str]) -> _Related:
    """The policies of compositions ``ids``, the compositions recomposed from each and the
    versions fine-tuned from each (one query)."""
    found = _Related({}, {}, {})
    for kind, source, item, sha256, number, _ in s.execute(_RELATED, {"ids": list(ids)}).all():
        if kind == _POLICY:
            found.policies[str(source)] = PolicyInfo(str(sha256), int(number), str(item))
        elif kind == _RECOMPOSED:
            found.recomposed_as.setdefault(str(source), []).append(str(item))
        else:
            found.finetuned.setdefault(str(source), []).append(VersionRef(str(item), int(number)))
    return found


_NEWER = aliased(VersionRow)
# The operands of compositions ``ids`` with their references as written and the newest version
# of each one's skill that is not archived (what its ``latest`` resolves to now).
_OPERANDS_OF = (
    sa.select(
        CompositionOperandRow.composition_id,
        CompositionOperandRow.position,
        SkillRow.name,
        VersionRow.version,
        VersionRow.id,
        CompositionOperandRow.reference,
        sa.select(sa.func.max(_NEWER.version))
        .where(_NEWER.skill_id == VersionRow.skill_id, ~_NEWER.archived)
        .scalar_subquery(),
    )
    .join(VersionRow, VersionRow.id == CompositionOperandRow.version_id)
    .join(SkillRow, SkillRow.id == VersionRow.skill_id)
    .where(CompositionOperandRow.composition_id.in_(sa.bindparam("ids", expanding=True)))
    .order_by(CompositionOperandRow.composition_id, CompositionOperandRow.position)
)


def compositions_to_domain(s: Session, rows: Sequence[CompositionRow]) -> list[CompositionInfo]:
    """:func:`composition_to_domain` of many rows with a fixed number of queries in all, not
    per row: their jobs; their operands (with each skill's latest version now); their
    policies, recompositions and fine-tuned versions; and, when some reference is an alias,
    what the aliases point at now."""
    ids = [r.id for r in rows]
    if not ids:
        return []
    jobs: dict[str, JobRow] = {}
    job_rows = s.execute(
        sa.select(CompositionJobRow.composition_id, JobRow)
        .join(JobRow, CompositionJobRow.job_id == JobRow.id)
        .where(CompositionJobRow.composition_id.in_(ids))
        .order_by(JobRow.created_at.desc(), JobRow.id.desc())
    ).all()
    for composition_id, newest in job_rows:
        jobs.setdefault(str(composition_id), newest)  # the first is the newest
    operands: dict[str, list[OperandInfo]] = {i: [] for i in ids}
    latest: dict[tuple[str, str], tuple[int, bool]] = {}
    for c, p, n, v, i, ref, newest in s.execute(_OPERANDS_OF, {"ids": ids}).all():
        operands[str(c)].append(OperandInfo(int(p), str(n), int(v), int(i), decode_references(ref)))
        if newest is not None:
            latest[str(n), "latest"] = (int(newest), False)
    now = current_versions(
        s,
        {
            split_reference(reference)
            for ops in operands.values()
            for op in ops
            for reference in op.references or ()
        },
        latest,
    )
    related = _related(s, ids)
    out = []
    for row in rows:
        job_row = jobs.get(row.id)
        job = None if job_row is None else job_to_domain(job_row)
        status, error = _effective(row, job)
        policy = related.policies.get(row.id)
        out.append(
            CompositionInfo(
                id=row.id,
                formula=row.formula,
                canonical_key=row.canonical_key,
                method=row.method,
                options={k: v for k, v in row.options.items() if k != WRITTEN_FORMULA},
                status=status,
                operands=tuple(operands[row.id]),
                product=None if row.product_fspa is None else dict(row.product_fspa),
                record=None if row.results is None else dict(row.results),
                error=error,
                policy=policy,
                job=job,
                created_by=row.created_by,
                created_at=aware(row.created_at),
                updated_at=aware(row.updated_at),
                by_spec=None if row.by_spec is None else dict(row.by_spec),
                written_formula=_written(row),
                references=_references(operands[row.id], now),
                recomposed_from=row.recomposed_from,
                recomposed_as=tuple(related.recomposed_as.get(row.id, ())),
                finetuned=tuple(related.finetuned.get(row.id, ())),
            )
        )
    return out


def _encoded_references(
    references: Sequence[Sequence[str]] | None, version_ids: Sequence[int]
) -> list[str] | None:
    """Each component's references as stored; :class:`ConfigError` when they do not fit."""
    if references is None:
        return None
    if len(references) != len(version_ids):
        raise ConfigError(
            f"{len(references)} lists of references for {len(version_ids)} components"
        )
    encoded = [encode_references(refs) for refs in references]
    for text in encoded:
        if not text or len(text) > MAX_REFERENCES_CHARS:
            raise ConfigError(
                f"the references {text!r} resolve to one skill version and exceed "
                f"{MAX_REFERENCES_CHARS} characters together; write fewer of them",
                limit=MAX_REFERENCES_CHARS,
            )
    return encoded


def _written(row: CompositionRow) -> str | None:
    value = row.options.get(WRITTEN_FORMULA)
    return value if isinstance(value, str) else None


class CompositionStore:
    """Compositions over a :class:`Registry` (its database and blob store)."""

    def __init__(self, registry: Registry) -> None:
        self.registry = registry
        self.db = registry.db
        self.jobs = JobStore(registry.db)

    def _row(self, s: Session, composition_id: str) -> CompositionRow:
        row = s.get(CompositionRow, composition_id)
        if row is None:
            raise NotFoundError(f"no composition {composition_id!r}", composition_id=composition_id)
        return row

    def _by_key(self, key: str) -> sa.Select[CompositionRow]:
        existing = sa.select(CompositionRow).where(CompositionRow.canonical_key == key)
        if not self.db.is_sqlite:
            # two requests retrying the same failed composition queue one job, not two
            existing = existing.with_for_update()
        return existing

    def warm_reads(self) -> None:
        """Run once, matching nothing, the reads that submitting, running and reading a
        composition make, so that the first composition after a start does not compile them
        (SQLAlchemy compiles a statement on its first execution and caches it by shape).

        Read-only: an unstored probe row's id and key match no row.
        """
        now = utcnow()
        probe = CompositionRow(
            id=PROBE_ID,
            formula="",
            canonical_key="",
            method="",
            options={},
            status="queued",
            created_at=now,
            updated_at=now,
        )
        with self.db.session() as s:
            self._check_usable(s, [])
            s.execute(self._by_key(probe.canonical_key)).all()
            compositions_to_domain(s, [probe])
            s.get(CompositionRow, probe.id)
            s.get(CompositionArtifactRow, (probe.id, POLICY_ROLE))

    def _check_usable(self, s: Session, version_ids: Sequence[int]) -> None:
        query = sa.select(VersionRow, SkillRow.name).join(
            SkillRow, SkillRow.id == VersionRow.skill_id
        )
        query = query.where(VersionRow.id.in_(list(version_ids)))
        if not self.db.is_sqlite:
            # lock the versions so that none is archived while this composition is created
            query = query.with_for_update(of=VersionRow)
        rows = s.execute(query).all()
        found = {r.id for r, _ in rows}
        missing = sorted(set(version_ids) - found)
        if missing:
            raise NotFoundError(f"no skill version with id(s) {missing}")
        archived = sorted(f"{name}@{r.version}" for r, name in rows if r.archived)
        if archived:
            raise ConflictError(
                f"archived version(s) cannot be composed: {', '.join(archived)}; "
                "pin a live version or use `latest`",
                archived=archived,
            )

    def create_or_get(
        self,
        *,
        formula: str,
        method: str,
        options: Mapping[str, Any],
        version_ids: Sequence[int],
        payload: Mapping[str, Any] | None = None,
        created_by: str | None = None,
        by_spec: Mapping[str, Any] | None = None,
        references: Sequence[Sequence[str]] | None = None,
        written_formula: str | None = None,
        recomposed_from: str | None = None,
    ) -> tuple[CompositionInfo, bool]:
        """The composition of ``version_ids`` (component order) under the pinned ``formula``.

        Returns ``(composition, queued)``: ``queued`` is True when a job was queued for it
        (a new composition, or the retry of a failed one), False when an existing
        composition (queued, running or succeeded) is returned as is. Archived versions are
        refused with :class:`ConflictError`. ``by_spec`` records the specification the
        composition was asked for (kept on an existing composition that has none).

        ``references`` gives each component the references written for it, and
        ``written_formula`` the query as written; an existing composition keeps its own (those
        of the request that created it), or takes these when it has none. ``recomposed_from``
        names the composition this one composes again: recorded on a new composition, and on
        an existing one that has no such link yet (unless the link would close a cycle).
        """
        key = canonical_key(formula, method, options)
        encoded = _encoded_references(references, version_ids)
        stored_options = dict(options)
        if written_formula is not None:
            stored_options[WRITTEN_FORMULA] = written_formula
        now = utcnow()
        with self.db.session(write=True) as s:
            self._check_usable(s, version_ids)
            if recomposed_from is not None:
                self._row(s, recomposed_from)
            new_id = str(uuid.uuid4())
            values: dict[str, object] = {
                "id": new_id,
                "formula": formula,
                "canonical_key": key,
                "method": method,
                "options": stored_options,
                "status": "queued",
                "created_by": created_by,
                "created_at": now,
                "updated_at": now,
                "by_spec": None if by_spec is None else dict(by_spec),
                "recomposed_from": recomposed_from,
            }
            inserted = insert_ignore(s, CompositionRow, values)
            row = s.execute(self._by_key(key)).scalar_one()
            if inserted:
                s.add_all(
                    CompositionOperandRow(
                        composition_id=row.id,
                        position=i,
                        version_id=v,
                        reference=None if encoded is None else encoded[i],
                    )
                    for i, v in enumerate(version_ids)
                )
            else:
                if by_spec is not None and row.by_spec is None:
                    row.by_spec = dict(by_spec)
                if encoded is not None:
                    self._keep_references(s, row, encoded, written_formula)
                if recomposed_from is not None:
                    self._link_recomposed(s, row, recomposed_from)
                s.flush()
                current = composition_to_domain(s, row)
                if current.status != "failed":
                    return current, False
                row.status, row.error, row.updated_at = "queued", None, now
            self._queue(s, row.id, payload or {})
            s.flush()
            return composition_to_domain(s, row), True

    @staticmethod
    def _keep_references(
        s: Session, row: CompositionRow, encoded: Sequence[str], written: str | None
    ) -> None:
        """Record references on an existing composition that has none (stored before)."""
        operands = (
            s.execute(
                sa.select(CompositionOperandRow)
                .where(CompositionOperandRow.composition_id == row.id)
                .order_by(CompositionOperandRow.position)
            )
            .scalars()
            .all()
        )
        if len(operands) != len(encoded) or any(op.reference is not None for op in operands):
            return
        for op, text in zip(operands, encoded, strict=True):
            op.reference = text
        if written is not None and WRITTEN_FORMULA not in row.options:
            row.options = {**row.options, WRITTEN_FORMULA: written}

    def _link_recomposed(self, s: Session, row: CompositionRow, source: str) -> None:
        """Mark an existing composition as the recomposition of ``source`` when it has no
        link yet and is not ``source`` itself or one of the compositions ``source`` came from."""
        if row.recomposed_from is not None:
            return
        ancestor: str | None = source
        seen: set[str] = set()
        while ancestor is not None and ancestor not in seen:
            if ancestor == row.id:
                return
            seen.add(ancestor)
            ancestor = s.execute(
                sa.select(CompositionRow.recomposed_from).where(CompositionRow.id == ancestor)
            ).scalar_one_or_none()
        row.recomposed_from = source

    def _queue(self, s: Session, composition_id: str, payload: Mapping[str, Any]) -> JobRow:
        job = JobStore.add(s, COMPOSITION_JOB, {**payload, "composition_id": composition_id})
        s.add(CompositionJobRow(job_id=job.id, composition_id=composition_id, created_at=utcnow()))
        return job

    def get(self, composition_id: str) -> CompositionInfo:
        """A composition by id; :class:`NotFoundError` otherwise."""
        with self.db.session() as s:
            return composition_to_domain(s, self._row(s, composition_id))

    def list(self, *, offset: int = 0, limit: int = 50) -> tuple[tuple[CompositionInfo, ...], int]:
        """Compositions, newest first, and their total count."""
        with self.db.session() as s:
            rows, count = newest_first(s, CompositionRow, offset, limit)
            return tuple(compositions_to_domain(s, rows)), count

    # -- the worker's side ----------------------------------------------------------------

    def set_status(self, composition_id: str, status: str, error: str | None = None) -> None:
        """Record ``running`` or ``failed`` (with the reason) on the composition row."""
        with self.db.session(write=True) as s:
            row = self._row(s, composition_id)
            if row.status == "succeeded":
                return  # a succeeded composition keeps its policy and status
            row.status, row.error, row.updated_at = status, error, utcnow()

    def record_success(
        self,
        composition_id: str,
        *,
        product: Mapping[str, Any],
        record: Mapping[str, Any],
        policy_zip: bytes,
    ) -> PolicyInfo:
        """Store the policy zip as a blob and the results; the composition has succeeded."""
        sha = hashlib.sha256(policy_zip).hexdigest()
        size = len(policy_zip)
        # the blob is written (and touched) first, in its own transaction, as registration does
        self.registry.blobs.put(sha, size, zlib.crc32(policy_zip), [policy_zip])
        now = utcnow()
        with self.db.session(write=True) as s:
            row = self._row(s, composition_id)
            existing = s.get(CompositionArtifactRow, (composition_id, POLICY_ROLE))
            if existing is None:
                s.add(
                    CompositionArtifactRow(
                        composition_id=composition_id,
                        role=POLICY_ROLE,
                        filename=POLICY_FILE,
                        blob_sha256=sha,
                        size=size,
                        created_at=now,
                    )
                )
            else:
                existing.blob_sha256, existing.size, existing.created_at = sha, size, now
            row.product_fspa, row.results = dict(product), dict(record)
            row.status, row.error, row.updated_at = "succeeded", None, now
        return PolicyInfo(sha, size, POLICY_FILE)

    def policy(self, composition_id: str) -> PolicyInfo:
        """The stored policy; :class:`JobError` (409) while the composition is not ready."""
        info = self.get(composition_id)
        if info.policy is None:
            reason = f": {info.error}" if info.error else ""
            raise JobError(
                f"composition {composition_id} has no policy yet (status {info.status}{reason})",
                status=info.status,
                composition_id=composition_id,
            )
        return info.policy

    def policy_bytes(self, composition_id: str) -> bytes:
        """The policy zip, read from its blob and checked against its sha256."""
        return self.registry.blobs.read(self.policy(composition_id).sha256)
