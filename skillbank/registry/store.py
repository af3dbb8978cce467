"""The registry store: skills, versions, aliases and their bundles.

Registration writes the bundle's files as blobs first (each blob in its own transaction),
then the version row, its predicates and its artifact links in one short transaction. A
crash in between leaves only unreachable blobs, which ``skillbank db gc`` removes; a version
is therefore visible with all its artifacts or not at all. A registration refused after its
blobs were written removes those it added (:meth:`BlobStore.discard_new`).

Before that transaction commits, the new version is read back from the database and rendered
as reads will render it (:data:`Presenter`; the API passes its own response models): a
version that could be stored but not served is refused and nothing of it is committed.

Version numbers come from a per-skill counter row incremented with ``UPDATE ... RETURNING``
inside the registering transaction: PostgreSQL holds the row lock until commit and SQLite
serialises writers (``BEGIN IMMEDIATE``), so concurrent registrations get 1, 2, 3, ... with
no gap and no duplicate.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import json
import logging
import os
from collections.abc import Callable, Iterator, Mapping
from contextlib import AbstractContextManager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import sqlalchemy as sa
from sqlalchemy.orm import Session

from skillbank.automata.language import language_of_document
from skillbank.bounds import db_int
from skillbank.budget import WorkBudget, WorkLimits, within
from skillbank.config import Settings
from skillbank.errors import (
    ArtifactError,
    ConflictError,
    SkillbankError,
    SkillNotFoundError,
    close_matches,
)
from skillbank.registry import queries, world_rows
from skillbank.registry.admission import Admission, admit, check_usable
from skillbank.registry.blobs import BlobStore, insert_ignore
from skillbank.registry.checkpoints import CheckpointStore
from skillbank.registry.db import Database
from skillbank.registry.domain import GcReport, Skill, SkillPage, SkillVersion, World
from skillbank.registry.jobs import SKILL_EXACT_JOB, JobStore
from skillbank.registry.meaning import Match, equivalent_versions
from skillbank.registry.models import (
    AliasRow,
    CompositionOperandRow,
    SkillRow,
    VersionArtifactRow,
    VersionPredicateRow,
    VersionRow,
    utcnow,
)
from skillbank.registry.residual_models import VersionResidualRow
from skillbank.registry.scratch import ScratchDir, default_temp_dir, temp_dir_of
from skillbank.registry.search import SkillFilter, search_skills
from skillbank.skills.bundle import (
    MANIFEST_FILE,
    BundleLimits,
    VerifiedBundle,
    ZipSegment,
    canonical_zip_layout,
    iter_zip_range,
    verify_bundle,
)
from skillbank.skills.bundle.zipformat import BundleFile, open_source
from skillbank.skills.record import check_supplement

logger = logging.getLogger(__name__)

RESERVED_REFS = ("latest",)

#: Renders a new version and its skill as reads will (raising whatever rendering raises).
Presenter = Callable[[SkillVersion, Skill], object]


@dataclass(frozen=True)
class Origin:
    """Where a version the registry makes itself comes from (a training job).

    :param lineage: recorded as the version's lineage instead of the manifest's.
    :param finetuned_from: the composition it was fine-tuned from.
    :param then: run in the registering transaction with the new version's id, so that what
        points at the version (the training marked done) commits with it or not at all.
    """

    lineage: Mapping[str, Any] | None = None
    finetuned_from: str | None = None
    then: Callable[[Session, int], None] | None = None


@dataclass(frozen=True)
class Registration:
    """What registering a bundle did.

    :param created: False when the byte-identical bundle was already a live version of the
        skill (``version`` is that one; nothing was stored).
    :param equivalent: live versions of other skills of the same world whose spec has the
        same language as this one's (the registration succeeded all the same).
    """

    version: SkillVersion
    created: bool
    equivalent: tuple[Match, ...] = ()


class _AlreadyStored(Exception):
    """Rolls back a registration whose bundle is already stored as ``version``."""

    def __init__(self, version: SkillVersion) -> None:
        super().__init__(version.name)
        self.version = version


def render_domain(version: SkillVersion, skill: Skill) -> bytes:
    """The registry's own rendering of a version and its skill: strict UTF-8 JSON."""
    values = [dataclasses.asdict(version), dataclasses.asdict(skill)]
    text = json.dumps(values, allow_nan=False, ensure_ascii=False, default=str)
    return text.encode("utf-8")


def prove_readable(present: Presenter, version: SkillVersion, skill: Skill) -> None:
    """Render a version about to be committed; ArtifactError (the transaction rolls back)
    when that fails, so that nothing is stored that every read would then fail on."""
    try:
        present(version, skill)
    except Exception as exc:  # whatever rendering raises, the version must not be stored
        logger.warning("refused %s v%d: it cannot be rendered", version.name, version.version)
        raise ArtifactError(
            f"the bundle would be stored but could not be read back: {type(exc).__name__}: "
            f"{str(exc)[:500]}",
            reason=type(exc).__name__,
        ) from exc


def _has_own_exact_figures(admission: Admission, critic_kind: str) -> bool:
    """Whether a skill has exact figures of its own to compute: a greedy critic (a table over
    cells and automaton states) on a world whose definition gives an exact model."""
    definition = admission.world.definition if admission.world is not None else {}
    model = definition.get("model")
    has_model = isinstance(model, Mapping) and bool(model.get("source"))
    return has_model and critic_kind in ("tabular", "mlp_q")


def _role(filename: str) -> str:
    return filename.split(".", 1)[0]


class StoredFiles:
    """The files of a stored version's bundle, each read from its blob (a
    :class:`~skillbank.skills.bundle.zipformat.BundleSource`): every chunk is checked against
    its digest as it is read, and the whole blob against its sha256, which
    :meth:`known_sha256` tells :func:`~skillbank.skills.bundle.load_bundle` (so that it
    compares the manifest's digest with it rather than hashing the bytes a second time)."""

    def __init__(self, blobs: BlobStore, version: SkillVersion) -> None:
        self._blobs = blobs
        self._by_name = {a.filename: a.sha256 for a in version.artifacts}

    def names(self) -> list[str]:
        """The bundle's file names, sorted."""
        return sorted(self._by_name)

    def iter_chunks(self, name: str, chunk_size: int = 4 * 1024 * 1024) -> Iterator[bytes]:
        """The file's bytes in pieces of at most ``chunk_size``."""
        for piece in self._blobs.iter_bytes(self._by_name[name]):
            if len(piece) <= chunk_size:
                yield piece  # the stored chunk as it is, not copied
                continue
            for start in range(0, len(piece), chunk_size):
                yield piece[start : start + chunk_size]

    def known_sha256(self, name: str) -> str:
        """The sha256 of the file's bytes, checked by the blob store as they are read (a read
        of all of them that ends without error has this digest)."""
        return self._by_name[name]

    def close(self) -> None:
        """Nothing to release: each blob is read only while it is iterated."""
        return None


def _version_query(skill_id: int, ref_text: str) -> sa.Select[VersionRow]:
    """The version ``ref_text`` (a number, ``latest`` or an alias) of skill ``skill_id``."""
    query = sa.select(VersionRow).where(VersionRow.skill_id == skill_id)
    if ref_text == "latest":
        return query.where(~VersionRow.archived).order_by(VersionRow.version.desc()).limit(1)
    if ref_text.isascii() and ref_text.isdigit():
        return query.where(VersionRow.version == db_int(ref_text, "version number"))
    alias = sa.select(AliasRow.version_id).where(
        AliasRow.skill_id == skill_id, AliasRow.alias == ref_text
    )
    return query.where(VersionRow.id.in_(alias.scalar_subquery()))


class Registry:
    """Skills, versions, aliases and bundles over one database."""

    def __init__(
        self,
        db: Database,
        *,
        chunk_size: int = 4 * 1024 * 1024,
        temp_dir: str | os.PathLike[str] | None = None,
        limits: WorkLimits | None = None,
    ) -> None:
        self.db = db
        self.blobs = BlobStore(db, chunk_size)
        url = db.url.render_as_string(hide_password=False)
        self.scratch = ScratchDir(default_temp_dir(url) if temp_dir is None else temp_dir)
        self.limits = limits or WorkLimits()

    @classmethod
    def from_settings(cls, settings: Settings) -> Registry:
        """A registry on ``settings.database_url``, its temporary files in ``temp_dir``, with
        its work limits."""
        db = Database(settings.database_url, busy_timeout_ms=settings.sqlite_busy_timeout_ms)
        return cls(
            db,
            chunk_size=settings.chunk_size,
            temp_dir=temp_dir_of(settings),
            limits=settings.work_limits(),
        )

    def admission_budget(self) -> AbstractContextManager[WorkBudget]:
        """The work bounds of one check of a bundle's automata (see :mod:`skillbank.budget`)."""
        return within(
            self.limits,
            self.limits.admission_seconds,
            "checking the bundle",
            "SKILLBANK_ADMISSION_SECONDS",
        )

    def session(self, *, write: bool = False) -> Any:
        """A managed session, for store extensions (compositions, jobs)."""
        return self.db.session(write=write)

    # -- worlds -------------------------------------------------------------------------

    def list_worlds(self) -> tuple[World, ...]:
        """Worlds this process knows, with those only the database knows after them
        (:mod:`skillbank.registry.world_rows`)."""
        return world_rows.list_worlds(self.db)

    def get_world(self, name: str) -> World:
        """One world by id or alias; :class:`NotFoundError` with close matches otherwise."""
        return world_rows.find_world(self.db, name)

    # -- registration -------------------------------------------------------------------

    def register_bundle(
        self,
        source: str | os.PathLike[str] | bytes,
        created_by: str | None = None,
        limits: BundleLimits | None = None,
        *,
        present: Presenter = render_domain,
        accept_world_mismatch: bool = False,
        origin: Origin | None = None,
        training_supplement: Mapping[str, Any] | None = None,
    ) -> SkillVersion:
        """Verify, admit and store a bundle (directory, zip path or zip bytes).

        ``present`` renders the new version as it will be read (see :func:`prove_readable`).
        A byte-identical bundle of a live version of the same skill returns that version.
        A bundle whose world fingerprint is not the server's is refused unless
        ``accept_world_mismatch`` (:mod:`skillbank.registry.world_check`). ``origin`` says
        where the version came from when the registry made it (a training job); else the
        bundle manifest's ``lineage`` is recorded. ``training_supplement`` adds to the stored
        training record what the bundle's lacks (:func:`~skillbank.skills.record.check_supplement`;
        the bundle itself is stored as it came).
        """
        return self.register_bundle_outcome(
            source,
            created_by,
            limits,
            present=present,
            accept_world_mismatch=accept_world_mismatch,
            origin=origin,
            training_supplement=training_supplement,
        ).version

    def register_bundle_outcome(
        self,
        source: str | os.PathLike[str] | bytes,
        created_by: str | None = None,
        limits: BundleLimits | None = None,
        *,
        present: Presenter = render_domain,
        accept_world_mismatch: bool = False,
        origin: Origin | None = None,
        training_supplement: Mapping[str, Any] | None = None,
    ) -> Registration:
        """:meth:`register_bundle`, saying whether a version was created and which skills of
        the same world have an equivalent spec (see :class:`Registration`)."""
        limits = limits or BundleLimits()
        verified = verify_bundle(source, limits)
        if training_supplement is not None:
            record = verified.manifest.training_record
            training_supplement = check_supplement(training_supplement, record)
        with self.admission_budget():
            admission = admit(verified.manifest, accept_world_mismatch)
        check_usable(source, limits, self.admission_budget)
        return self.register_outcome(
            verified,
            source,
            admission,
            created_by,
            limits,
            present=present,
            origin=origin,
            training_supplement=training_supplement,
        )

    def register_outcome(
        self,
        verified: VerifiedBundle,
        source: str | os.PathLike[str] | bytes,
        admission: Admission,
        created_by: str | None = None,
        limits: BundleLimits | None = None,
        *,
        present: Presenter = render_domain,
        origin: Origin | None = None,
        training_supplement: Mapping[str, Any] | None = None,
    ) -> Registration:
        """Store a verified, admitted bundle read from ``source``: the new version (or the live
        version holding the same bundle) and what the registration did (:class:`Registration`).
        ``training_supplement`` (checked) is added to the stored training record.

        The version is read back inside the registering transaction and rendered by
        ``present`` before the commit (:func:`prove_readable`).
        """
        new: list[str] = []
        try:
            src = open_source(source, limits or BundleLimits())
            try:
                for f in verified.files:
                    chunks = src.iter_chunks(f.name, self.blobs.chunk_size)
                    if self.blobs.put(f.sha256, f.size, f.crc32, chunks):
                        new.append(f.sha256)
            finally:
                src.close()
            return self._insert_version(
                verified, admission, created_by, present, origin, training_supplement
            )
        except _AlreadyStored as stored:
            self._discard(new)
            logger.info(
                "%s v%d: the same bundle again", stored.version.name, stored.version.version
            )
            return Registration(stored.version, created=False)
        except SkillbankError:
            self._discard(new)
            raise

    def _discard(self, new: list[str]) -> None:
        """Remove the blobs a refused registration stored (``db gc`` does if this fails)."""
        try:
            self.blobs.discard_new(new)
        except SkillbankError as exc:
            logger.warning("could not discard %d blob(s) of a refused bundle: %s", len(new), exc)

    def _insert_version(
        self,
        verified: VerifiedBundle,
        admission: Admission,
        created_by: str | None,
        present: Presenter,
        origin: Origin | None = None,
        training_supplement: Mapping[str, Any] | None = None,
    ) -> Registration:
        manifest = verified.manifest
        training_record = {**manifest.training_record, **(training_supplement or {})}
        if origin is not None and origin.lineage is not None:
            lineage: dict[str, Any] | None = dict(origin.lineage)
        elif manifest.lineage is not None:
            lineage = manifest.lineage.model_dump(mode="json")
        else:
            lineage = None
        world = admission.world
        with self.db.session(write=True) as s:
            world_rows.store_world_row(s, admission)
            insert_ignore(
                s,
                SkillRow,
                {"name": manifest.name, "next_version": 1, "created_at": utcnow()},
            )
            skill_id, number = s.execute(
                sa.update(SkillRow)
                .where(SkillRow.name == manifest.name)
                .values(next_version=SkillRow.next_version + 1)
                .returning(SkillRow.id, SkillRow.next_version - 1)
            ).one()
            # the skill row is locked now, so a concurrent upload of the same bundle sees
            # this one's version once it commits, or this one sees its
            same = s.execute(
                sa.select(VersionRow)
                .where(
                    VersionRow.skill_id == skill_id,
                    VersionRow.bundle_sha256 == verified.sha256,
                    ~VersionRow.archived,
                )
                .order_by(VersionRow.version)  # copies stored before this check: the first
                .limit(1)
            ).scalar_one_or_none()
            if same is not None:
                raise _AlreadyStored(queries.version_to_domain(s, same, manifest.name))
            row = VersionRow(
                skill_id=skill_id,
                version=number,
                version_label=manifest.version_label,
                spec_text=manifest.spec,
                canonical_spec=admission.canonical_spec,
                fspa=manifest.fspa,
                world_id=admission.world_id,
                observation_space=manifest.observation_space,
                action_space=manifest.action_space,
                algorithm=manifest.algorithm,
                config=manifest.config,
                discount=manifest.discount,
                reward_mode=manifest.reward_mode,
                critic_kind=manifest.critic.kind,
                critic_arch=manifest.critic.arch,
                actor_kind=manifest.actor.kind if manifest.actor else None,
                actor_arch=manifest.actor.arch if manifest.actor else None,
                training_record=training_record,
                bundle_sha256=verified.sha256,
                bundle_size=verified.size,
                created_at=utcnow(),
                created_by=created_by,
                archived=False,
                fingerprint=admission.fingerprint,
                world_fingerprint=world.world_fingerprint if world else "",
                world_package_versions=dict(world.package_versions) if world else {},
                world_warnings=[dict(w) for w in world.warnings] if world else [],
                lineage=lineage,
                finetuned_from=None if origin is None else origin.finetuned_from,
            )
            s.add(row)
            s.flush()
            s.add_all(
                VersionPredicateRow(version_id=row.id, predicate=p) for p in admission.predicates
            )
            s.add_all(
                VersionArtifactRow(
                    version_id=row.id, role=_role(f.name), filename=f.name, blob_sha256=f.sha256
                )
                for f in verified.files
            )
            s.add_all(
                VersionResidualRow(version_id=row.id, state=q, fingerprint=fp, accepting=acc)
                for q, (fp, acc) in enumerate(admission.residuals)
            )
            if origin is not None and origin.then is not None:
                origin.then(s, row.id)  # e.g. the training that made it marks itself done
            if _has_own_exact_figures(admission, manifest.critic.kind):
                # committed with the version: its first composition finds the figures kept
                JobStore.add(s, SKILL_EXACT_JOB, {"skill": manifest.name, "version": number})
            s.flush()
            s.expire(row)  # what follows reads the row back as the database holds it
            result = queries.version_to_domain(s, row, manifest.name)
            skill = queries.skills_to_domain(s, [s.get_one(SkillRow, skill_id)])[0]
            prove_readable(present, result, skill)
            equivalent = self._equivalent_elsewhere(s, admission, manifest.name, manifest.fspa)
        logger.info("registered %s v%d (%s)", manifest.name, number, verified.sha256)
        return Registration(result, created=True, equivalent=tuple(equivalent))

    def _equivalent_elsewhere(
        self, s: Session, admission: Admission, name: str, fspa: Any
    ) -> list[Match]:
        """Live versions of other skills of the world whose spec has this one's language."""
        with self.admission_budget():
            return equivalent_versions(
                s,
                admission.world_id,
                language_of_document(fspa),
                admission.fingerprint,
                exclude_skill=name,
                limit=20,
            )

    # -- reads --------------------------------------------------------------------------

    def _skill_row(self, s: Session, name: str) -> SkillRow:
        row = s.execute(queries.SKILL_BY_NAME, {"name": name}).scalar_one_or_none()
        if row is None:
            raise self._missing(s, name)
        return row

    def _missing(self, s: Session, name: str) -> SkillNotFoundError:
        names = s.execute(sa.select(SkillRow.name)).scalars().all()
        return SkillNotFoundError(
            f"no skill named {name!r}", close=close_matches(name, names), name=name
        )

    def locate_skill(self, s: Session, name: str) -> SkillRow:
        """Skill ``name``'s row in the caller's session (for store extensions: tags);
        :class:`SkillNotFoundError` with close matches otherwise."""
        return self._skill_row(s, name)

    def locate_version(self, s: Session, name: str, ref: str | int) -> tuple[SkillRow, VersionRow]:
        """The rows of skill ``name`` and of its version ``ref`` (number, ``latest`` or alias)
        in the caller's session (for store extensions: tags)."""
        return self._version_row(s, name, ref)

    def find_skill(self, name: str) -> Skill | None:
        """A skill with its versions and aliases; ``None`` when there is none of that name.

        The registry's most frequent read: one indexed statement on a plain connection.
        """
        return self.db.read(lambda conn: queries.skill_by_name(conn, name))

    def get_skill(self, name: str) -> Skill:
        """A skill with its versions and aliases; :class:`SkillNotFoundError` with close matches."""
        skill = self.find_skill(name)
        if skill is None:
            raise self.skill_not_found(name)
        return skill

    def skill_not_found(self, name: str) -> SkillNotFoundError:
        """The :class:`SkillNotFoundError` of ``name``, with the close matches among the skills'
        names (a read of every name: for a name that was just not found)."""
        with self.db.session() as s:
            return self._missing(s, name)

    def list_skills(
        self,
        where: SkillFilter | None = None,
        *,
        world: str | None = None,
        predicate: str | None = None,
        prefix: str | None = None,
        offset: int = 0,
        limit: int = 50,
    ) -> SkillPage:
        """Skills matching every filter of ``where`` (and ``world``, ``predicate``,
        ``prefix`` when given), by name; with the total count (:mod:`.search`)."""
        where = where or SkillFilter()
        where = dataclasses.replace(
            where,
            world=where.world if world is None else world,
            predicate=where.predicate if predicate is None else predicate,
            prefix=where.prefix if prefix is None else prefix,
        )
        return self.db.read(functools.partial(search_skills, f=where, offset=offset, limit=limit))

    def _version_row(self, s: Session, name: str, ref: str | int) -> tuple[SkillRow, VersionRow]:
        skill = self._skill_row(s, name)
        ref_text = str(ref)
        row = s.execute(_version_query(skill.id, ref_text)).scalar_one_or_none()
        if row is None:
            aliases = (
                s.execute(sa.select(AliasRow.alias).where(AliasRow.skill_id == skill.id))
                .scalars()
                .all()
            )
            numbers = (
                s.execute(sa.select(VersionRow.version).where(VersionRow.skill_id == skill.id))
                .scalars()
                .all()
            )
            refs = ["latest", *aliases, *(str(n) for n in numbers)]
            raise SkillNotFoundError(
                f"skill {name!r} has no version {ref_text!r}",
                close=close_matches(ref_text, refs),
                name=name,
                version=ref_text,
            )
        return skill, row

    def warm_reads(self) -> None:
        """Run once the reads that resolving a composition's operands makes, so that the first
        composition after a start does not compile them: the ``latest`` lookup (matching no
        skill), and a whole read of the newest stored version when there is one. Read-only."""
        with self.db.session() as s:
            s.execute(_version_query(0, "latest")).all()  # ids start at 1
            newest = s.execute(
                sa.select(SkillRow.name).order_by(SkillRow.id.desc()).limit(1)
            ).scalar_one_or_none()
        if newest is not None:
            with contextlib.suppress(SkillNotFoundError):  # every version of it is archived
                self.get_version(newest, "latest")

    def get_version(self, name: str, ref: str | int = "latest") -> SkillVersion:
        """A version by number, ``latest`` (newest not archived) or alias."""
        with self.db.session() as s:
            _, row = self._version_row(s, name, ref)
            return queries.version_to_domain(s, row, name)

    # -- changes ------------------------------------------------------------------------

    def set_alias(self, name: str, alias: str, ref: str | int) -> SkillVersion:
        """Point ``alias`` of skill ``name`` at a version (creating or moving it)."""
        if alias in RESERVED_REFS or alias.isdigit():
            raise ConflictError(f"alias {alias!r} is reserved", alias=alias)
        with self.db.session(write=True) as s:
            skill, row = self._version_row(s, name, ref)
            existing = s.get(AliasRow, (skill.id, alias))
            if existing is None:
                s.add(
                    AliasRow(skill_id=skill.id, alias=alias, version_id=row.id, updated_at=utcnow())
                )
            else:
                existing.version_id, existing.updated_at = row.id, utcnow()
            s.flush()
            return queries.version_to_domain(s, row, name)

    def archive_version(self, name: str, ref: str | int) -> SkillVersion:
        """Archive a version (it stays readable by number); refused while a composition uses it."""
        with self.db.session(write=True) as s:
            _, row = self._version_row(s, name, ref)
            # Lock the version row (PostgreSQL) so that a composition being created on it
            # waits for, or is seen by, this check; SQLite serialises writers already.
            s.execute(sa.select(VersionRow.id).where(VersionRow.id == row.id).with_for_update())
            users = (
                s.execute(
                    sa.select(CompositionOperandRow.composition_id).where(
                        CompositionOperandRow.version_id == row.id
                    )
                )
                .scalars()
                .all()
            )
            if users:
                raise ConflictError(
                    f"{name} v{row.version} is used by composition(s) {sorted(set(users))}",
                    compositions=sorted(set(users)),
                )
            row.archived = True
            s.flush()
            return queries.version_to_domain(s, row, name)

    # -- bundles ------------------------------------------------------------------------

    def bundle_layout(self, version: SkillVersion) -> tuple[ZipSegment, ...]:
        """Layout of the canonical zip of a version's bundle."""
        files = [BundleFile(a.filename, a.size, a.sha256, a.crc32) for a in version.artifacts]
        files.sort(key=lambda f: (f.name != MANIFEST_FILE, f.name))
        return canonical_zip_layout(files)

    def iter_bundle(
        self, version: SkillVersion, start: int = 0, stop: int | None = None
    ) -> Iterator[bytes]:
        """Bytes ``[start, stop)`` of a version's canonical bundle zip, read from its blobs."""
        by_name = {a.filename: a.sha256 for a in version.artifacts}

        def read(name: str, offset: int, length: int) -> Iterator[bytes]:
            return self.blobs.iter_bytes(by_name[name], offset, length)

        return iter_zip_range(self.bundle_layout(version), read, start, stop)

    def bundle_files(self, version: SkillVersion) -> StoredFiles:
        """A version's bundle files read straight from their blobs, for
        :func:`~skillbank.skills.bundle.load_bundle` (no zip is assembled around them)."""
        return StoredFiles(self.blobs, version)

    def read_artifact(self, version: SkillVersion, filename: str) -> bytes:
        """One file of a version's bundle, in memory (checked against its hash)."""
        for a in version.artifacts:
            if a.filename == filename:
                return self.blobs.read(a.sha256)
        raise SkillNotFoundError(f"{version.name} v{version.version} has no file {filename!r}")

    def export_bundle(self, version: SkillVersion, dest: str | os.PathLike[str]) -> Path:
        """Write a version's bundle zip to ``dest``."""
        path = Path(dest)
        with open(path, "wb") as out:
            for piece in self.iter_bundle(version):
                out.write(piece)
        return path

    def gc(self, grace_seconds: float = 3600.0) -> GcReport:
        """Release the checkpoints of finished trainings, then remove blobs nothing refers to
        (see :meth:`BlobStore.gc`)."""
        CheckpointStore(self.blobs).release_finished()
        return self.blobs.gc(grace_seconds)
