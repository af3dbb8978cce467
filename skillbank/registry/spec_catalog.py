"""The registry's side of composition by specification: its live skills as a
:class:`~skillbank.compose.by_spec.Catalog`, and :func:`plan_by_spec`."""

from __future__ import annotations

from collections.abc import Collection, Sequence
from typing import TYPE_CHECKING, Any, Literal

import sqlalchemy as sa
from sqlalchemy.orm import Session

from skillbank.automata.fspa import FSPA
from skillbank.automata.language import Language
from skillbank.compose.by_spec import Candidate, SpecPlan, plan_composition
from skillbank.compose.temporal import TemporalPlan, plan_temporal
from skillbank.errors import SpecNotCoveredError
from skillbank.registry.meaning import (
    COLUMNS,
    related_versions,
    search_budget,
    stored_languages,
    world_of_spec,
)
from skillbank.registry.models import SkillRow, VersionRow
from skillbank.registry.residual_models import VersionResidualRow
from skillbank.spec import parse

if TYPE_CHECKING:
    from skillbank.registry.store import Registry


class RegistryCatalog:
    """The live stored skills of one world, for :func:`skillbank.compose.by_spec.
    plan_composition`."""

    def __init__(self, registry: Registry, world_id: str) -> None:
        self.registry = registry
        self.world_id = world_id

    def _candidates(self, s: Session, rows: Sequence[Any]) -> list[Candidate]:
        first: dict[str, int] = {}
        for row in rows:
            first.setdefault(row[4], row[2])
        langs = stored_languages(s, first)
        return [
            Candidate(name, version, vid, spec, fp, langs[fp])
            for name, version, vid, spec, fp in rows
        ]

    def equivalent(self, fingerprints: Collection[str]) -> dict[str, list[Candidate]]:
        """Live versions of the world by fingerprint, for each of ``fingerprints`` (one query)."""
        out: dict[str, list[Candidate]] = {}
        if not fingerprints:
            return out
        with self.registry.session() as s:
            rows = s.execute(
                sa.select(*COLUMNS)
                .join(SkillRow, SkillRow.id == VersionRow.skill_id)
                .where(
                    VersionRow.world_id == self.world_id,
                    VersionRow.fingerprint.in_(sorted(fingerprints)),
                    ~VersionRow.archived,
                )
                .order_by(VersionRow.id.desc())
            ).all()
            for c in self._candidates(s, rows):
                out.setdefault(c.fingerprint, []).append(c)
        return out

    def residuals(self, fingerprints: Collection[str]) -> dict[str, list[tuple[Candidate, int]]]:
        """Live versions of the world having a state whose residual fingerprint is one of
        ``fingerprints``, by fingerprint, each with that state; newest version first, then
        by state (one query)."""
        out: dict[str, list[tuple[Candidate, int]]] = {}
        if not fingerprints:
            return out
        # The states with these residuals first, through the fingerprints' index, then their
        # versions by key: a world holds most versions, and without table statistics both
        # SQLite and PostgreSQL would walk every version of the world instead. OFFSET 0 keeps
        # the planners from merging the subquery back into the join.
        hits = (
            sa.select(VersionResidualRow)
            .where(VersionResidualRow.fingerprint.in_(sorted(fingerprints)))
            .offset(0)
            .subquery("hits")
        )
        with self.registry.session() as s:
            rows = s.execute(
                sa.select(*COLUMNS, hits.c.fingerprint, hits.c.state)
                .select_from(hits)
                .join(VersionRow, VersionRow.id == hits.c.version_id)
                .join(SkillRow, SkillRow.id == VersionRow.skill_id)
                .where(VersionRow.world_id == self.world_id, ~VersionRow.archived)
                .order_by(VersionRow.id.desc(), hits.c.state)
            ).all()
            candidates = self._candidates(s, [row[:5] for row in rows])
        for c, row in zip(candidates, rows, strict=True):
            out.setdefault(row[5], []).append((c, int(row[6])))
        return out

    def closest(
        self, language: Language, predicates: Sequence[str]
    ) -> list[tuple[Candidate, Literal["implies", "implied_by"]]]:
        """Live versions over ``predicates`` whose language implies ``language`` or is implied
        by it: what to point to when no stored skill serves a part of a spec."""
        with self.registry.session() as s:
            matches, _, _ = related_versions(
                s,
                self.world_id,
                language,
                ("implies", "implied_by"),
                predicates=predicates,
                max_scan=500,
            )
            rows = [(m.name, m.version, m.version_id, m.spec, m.fingerprint) for m in matches]
            candidates = self._candidates(s, rows)
        out: list[tuple[Candidate, Literal["implies", "implied_by"]]] = []
        for c, m in zip(candidates, matches, strict=True):
            if m.relation != "equivalent":
                out.append((c, m.relation))
        return out

    def fspa(self, candidate: Candidate) -> FSPA:
        """The stored FSPA of ``candidate``."""
        doc = self.registry.get_version(candidate.name, candidate.version).fspa
        return FSPA.from_json(doc)


def plan_by_spec(registry: Registry, spec: str, world: str) -> SpecPlan:
    """Which live skills of ``world``, composed how, have the language of ``spec``
    (:func:`skillbank.compose.by_spec.plan_composition`), within the registry's work limits."""
    world_id, signature = world_of_spec(world, spec)
    with search_budget(registry.limits, "composing by specification"):
        formula = parse(spec, signature)
        catalog = RegistryCatalog(registry, world_id)
        return plan_composition(formula, signature, world_id, catalog, text=spec)


def plan_spec(
    registry: Registry, spec: str, world: str, temporal: bool = False
) -> SpecPlan | TemporalPlan:
    """:func:`plan_by_spec`; when no Boolean combination exists and ``temporal`` allows it,
    the plan along the spec's own automaton (:func:`skillbank.compose.temporal.
    plan_temporal`), within the same work limits."""
    try:
        return plan_by_spec(registry, spec, world)
    except SpecNotCoveredError as boolean:
        if not temporal:
            raise
        world_id, signature = world_of_spec(world, spec)
        with search_budget(registry.limits, "composing along the spec's automaton"):
            formula = parse(spec, signature)
            catalog = RegistryCatalog(registry, world_id)
            try:
                return plan_temporal(formula, signature, world_id, catalog, text=spec)
            except SpecNotCoveredError as along:
                raise SpecNotCoveredError(
                    f"{boolean.message}; along its automaton: {along.message}",
                    spec=spec,
                    mode="temporal",
                    uncovered=[*boolean.details["uncovered"], *along.details["uncovered"]],
                ) from None
