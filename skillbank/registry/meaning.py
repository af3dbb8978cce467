"""Skills found by what their specs mean: language fingerprints, equivalence and implication.

Every version row holds the fingerprint of its spec's language (:mod:`skillbank.automata.
language`), indexed with its world. A search by meaning parses and translates the asked spec
against the world's signature, then:

* ``equivalent_to``: the versions of that world with the spec's fingerprint (one index
  lookup), each confirmed equivalent by a search over pairs of states;
* ``implies``: the live versions of the world whose language is included in the spec's
  (every trajectory the skill accepts satisfies the spec), decided exactly per distinct
  fingerprint, over at most :data:`MAX_SCAN` versions (newest first; the answer says when
  more exist).

Canonical languages are cached by fingerprint: a fingerprint determines its canonical
automaton, so the cache is valid across databases, and stored documents are read once.
All the automaton work of one request runs within the registry's work limits.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Iterable, Sequence
from contextlib import AbstractContextManager
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import sqlalchemy as sa
from sqlalchemy.orm import Session

from skillbank.automata.fspa import to_fspa
from skillbank.automata.language import (
    Language,
    canonical,
    equivalent,
    fingerprint,
    includes,
    language_of,
    language_of_document,
)
from skillbank.budget import WorkBudget, within
from skillbank.errors import ConfigError
from skillbank.registry import queries
from skillbank.registry.domain import SkillPage
from skillbank.registry.models import SkillRow, VersionPredicateRow, VersionRow
from skillbank.spec import Atom, StateSignature, atoms, parse

if TYPE_CHECKING:
    from skillbank.registry.store import Registry

#: ``implies`` decides inclusion for at most this many versions of a world per request.
MAX_SCAN = 5000
#: Canonical languages kept in memory, by fingerprint.
CACHE_SIZE = 20_000
#: Specs longer than this are refused before they are parsed.
MAX_SPEC_CHARS = 4000

Relation = Literal["equivalent", "implies", "implied_by"]


@dataclass(frozen=True)
class SpecLanguage:
    """A spec parsed and translated against a world: its text, atoms, language, fingerprint."""

    world_id: str
    text: str
    predicates: tuple[str, ...]
    language: Language
    fingerprint: str
    n_states: int


@dataclass(frozen=True)
class Match:
    """A stored version and how its language relates to the asked spec's.

    :param states_searched: pairs of states the exact check visited.
    """

    name: str
    version: int
    version_id: int
    spec: str
    fingerprint: str
    relation: Relation
    states_searched: int


class LanguageCache:
    """Canonical languages by fingerprint (thread-safe, least recently used dropped)."""

    def __init__(self, size: int = CACHE_SIZE) -> None:
        self.size = size
        self._items: OrderedDict[str, Language] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: str) -> Language | None:
        """The cached language of fingerprint ``key`` (now the most recently used), if any."""
        with self._lock:
            found = self._items.get(key)
            if found is not None:
                self._items.move_to_end(key)
            return found

    def clear(self) -> None:
        """Forget every cached language."""
        with self._lock:
            self._items.clear()

    def put(self, key: str, lang: Language) -> None:
        """Cache ``lang`` under ``key``, dropping the least recently used past the size."""
        with self._lock:
            self._items[key] = lang
            self._items.move_to_end(key)
            while len(self._items) > self.size:
                self._items.popitem(last=False)


CACHE = LanguageCache()


def search_budget(
    limits: Any, what: str = "the search by meaning"
) -> AbstractContextManager[WorkBudget]:
    """The work bounds of one search (the admission's limits and deadline)."""
    return within(limits, limits.admission_seconds, what, "SKILLBANK_ADMISSION_SECONDS")


def world_of_spec(world: str, text: str) -> tuple[str, StateSignature]:
    """The world id and signature a spec is read against, once its length is checked
    (:class:`ConfigError` past :data:`MAX_SPEC_CHARS`, :class:`WorldError` for an unknown
    world)."""
    # the worlds import gymnasium; the registry loads without it
    from skillbank import worlds  # noqa: PLC0415

    if len(text) > MAX_SPEC_CHARS:
        raise ConfigError(
            f"the spec has {len(text)} characters; at most {MAX_SPEC_CHARS} are accepted",
            limit=MAX_SPEC_CHARS,
        )
    known = worlds.get_world(world)
    return known.id, known.signature


def spec_language(world: str, text: str) -> SpecLanguage:
    """Parse ``text`` against ``world``'s signature and translate it (bounded by the current
    work budget): :class:`SpecSyntaxError` with the position, :class:`UnknownPredicateError`,
    :class:`WorldError` for an unknown world."""
    world_id, signature = world_of_spec(world, text)
    formula = parse(text, signature)
    fspa = to_fspa(formula, signature)
    lang = language_of(fspa)
    predicates = tuple(sorted({a.name for a in atoms(formula) if isinstance(a, Atom)}))
    return SpecLanguage(world_id, str(formula), predicates, lang, fingerprint(lang), fspa.n_states)


def stored_languages(s: Session, by_fingerprint: dict[str, int]) -> dict[str, Language]:
    """Canonical languages of fingerprints, from the cache or from one stored document each
    (``by_fingerprint`` maps a fingerprint to a version id holding it)."""
    out: dict[str, Language] = {}
    missing: dict[int, str] = {}
    for fp, version_id in by_fingerprint.items():
        cached = CACHE.get(fp)
        if cached is None:
            missing[version_id] = fp
        else:
            out[fp] = cached
    ids = list(missing)
    for start in range(0, len(ids), 500):
        rows = s.execute(
            sa.select(VersionRow.id, VersionRow.fspa).where(VersionRow.id.in_(ids[start:][:500]))
        ).all()
        for version_id, doc in rows:
            lang = canonical(language_of_document(doc))
            CACHE.put(missing[version_id], lang)
            out[missing[version_id]] = lang
    return out


COLUMNS = (
    SkillRow.name,
    VersionRow.version,
    VersionRow.id,
    VersionRow.spec_text,
    VersionRow.fingerprint,
)


def equivalent_versions(
    s: Session,
    world_id: str,
    lang: Language,
    fp: str,
    *,
    exclude_skill: str | None = None,
    limit: int | None = None,
) -> list[Match]:
    """Live versions of ``world_id`` whose language equals ``lang`` (fingerprint ``fp``): the
    index finds them, a search over pairs of states confirms each; newest first."""
    query = (
        sa.select(*COLUMNS)
        .join(SkillRow, SkillRow.id == VersionRow.skill_id)
        .where(VersionRow.world_id == world_id, VersionRow.fingerprint == fp, ~VersionRow.archived)
        .order_by(VersionRow.id.desc())
    )
    if exclude_skill is not None:
        query = query.where(SkillRow.name != exclude_skill)
    if limit is not None:
        query = query.limit(limit)
    rows = s.execute(query).all()
    if not rows:
        return []
    stored = stored_languages(s, {fp: rows[0][2]})[fp]
    proof = equivalent(stored, lang)
    if not proof.holds:  # a sha256 collision: nothing is equivalent
        return []
    return [
        Match(name, version, vid, spec, fpr, "equivalent", proof.states_searched)
        for name, version, vid, spec, fpr in rows
    ]


def related_versions(
    s: Session,
    world_id: str,
    lang: Language,
    relations: Iterable[Relation],
    *,
    predicates: Sequence[str] | None = None,
    max_scan: int = MAX_SCAN,
) -> tuple[list[Match], int, bool]:
    """Live versions of ``world_id`` related to ``lang``: ``implies`` (their language is
    included in it) or ``implied_by`` (it is included in theirs), newest first.

    ``predicates`` restricts the scan to versions using one of them. Returns the matches, the
    versions scanned and whether more versions exist than were scanned.
    """
    wanted = tuple(relations)
    query = (
        sa.select(*COLUMNS)
        .join(SkillRow, SkillRow.id == VersionRow.skill_id)
        .where(VersionRow.world_id == world_id, ~VersionRow.archived)
        .order_by(VersionRow.id.desc())
        .limit(max_scan + 1)
    )
    if predicates is not None:
        query = query.where(
            sa.exists().where(
                VersionPredicateRow.version_id == VersionRow.id,
                VersionPredicateRow.predicate.in_(list(predicates)),
            )
        )
    rows = s.execute(query).all()
    truncated = len(rows) > max_scan
    rows = rows[:max_scan]
    first: dict[str, int] = {}
    for row in rows:
        first.setdefault(row[4], row[2])
    langs = stored_languages(s, first)
    verdicts: dict[tuple[str, Relation], int | None] = {}
    for fp, stored in langs.items():
        for relation in wanted:
            proof = includes(stored, lang) if relation == "implies" else includes(lang, stored)
            verdicts[(fp, relation)] = proof.states_searched if proof.holds else None
    out = []
    for name, version, vid, spec, fp in rows:
        for relation in wanted:
            searched = verdicts[(fp, relation)]
            if searched is not None:
                out.append(Match(name, version, vid, spec, fp, relation, searched))
                break
    return out, len(rows), truncated


@dataclass(frozen=True)
class SearchResult:
    """The answer of :func:`search`: the page of skills having a match, the matches (newest
    first), the asked spec and how much was scanned."""

    page: SkillPage
    matches: tuple[Match, ...]
    spec: SpecLanguage
    scanned: int
    truncated: bool


def search(
    registry: Registry,
    world: str,
    *,
    equivalent_to: str | None = None,
    implies: str | None = None,
    uses: str | None = None,
    prefix: str | None = None,
    offset: int = 0,
    limit: int = 50,
) -> SearchResult:
    """Versions of ``world`` whose language equals ``equivalent_to``'s or implies
    ``implies``' (both given: both hold), optionally using predicate ``uses`` and of skills
    named ``prefix*``; the skills holding them, paginated by name."""
    if (equivalent_to is None) == (implies is None):
        raise ConfigError("give exactly one of equivalent_to and implies")
    text = equivalent_to if equivalent_to is not None else implies or ""
    with search_budget(registry.limits), registry.session() as s:
        spec = spec_language(world, text)
        scanned, truncated = 0, False
        if equivalent_to is not None:
            matches = equivalent_versions(s, spec.world_id, spec.language, spec.fingerprint)
        else:
            matches, scanned, truncated = related_versions(
                s, spec.world_id, spec.language, ("implies",)
            )
        if uses is not None or prefix:
            names = set(_filter_names(s, [m.version_id for m in matches], uses, prefix))
            matches = [m for m in matches if m.name in names]
        skill_names = sorted({m.name for m in matches})
        page_names = skill_names[offset : offset + limit]
        rows = (
            s.execute(
                sa.select(SkillRow).where(SkillRow.name.in_(page_names)).order_by(SkillRow.name)
            )
            .scalars()
            .all()
        )
        page = SkillPage(tuple(queries.skills_to_domain(s, rows)), len(skill_names))
    return SearchResult(page, tuple(matches), spec, scanned, truncated)


def _filter_names(
    s: Session, version_ids: Sequence[int], uses: str | None, prefix: str | None
) -> list[str]:
    query = (
        sa.select(SkillRow.name)
        .join(VersionRow, VersionRow.skill_id == SkillRow.id)
        .where(VersionRow.id.in_(list(version_ids)))
    )
    if uses is not None:
        query = query.where(
            sa.exists().where(
                VersionPredicateRow.version_id == VersionRow.id,
                VersionPredicateRow.predicate == uses,
            )
        )
    if prefix:
        query = query.where(SkillRow.name.startswith(prefix, autoescape=True))
    return list(s.execute(query).scalars())
