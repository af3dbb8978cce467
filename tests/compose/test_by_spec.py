"""The planner of composition by specification, on an in-memory catalog."""

from __future__ import annotations

from collections.abc import Collection, Sequence
from typing import Any, Literal

import pytest

from skillbank import budget
from skillbank.automata import FSPA, to_fspa
from skillbank.automata.language import canonical, fingerprint, includes, language_of
from skillbank.compose.by_spec import Candidate, plan_composition, split_spec
from skillbank.errors import AutomatonError, SpecNotCoveredError, WorkLimitError
from skillbank.sim.signatures import grid_signature
from skillbank.spec import parse

SIG = grid_signature()


class MemoryCatalog:
    """Stored skills as (name, version, spec); version ids in order of registration."""

    def __init__(self, skills: Sequence[tuple[str, int, str]]) -> None:
        self.fspas: dict[int, FSPA] = {}
        self.items: list[Candidate] = []
        self.lookups = 0
        for i, (name, version, spec) in enumerate(skills, start=1):
            fspa = to_fspa(parse(spec, SIG), SIG)
            lang = language_of(fspa)
            self.fspas[i] = fspa
            self.items.append(Candidate(name, version, i, spec, fingerprint(lang), canonical(lang)))

    def equivalent(self, fingerprints: Collection[str]) -> dict[str, list[Candidate]]:
        self.lookups += 1
        out: dict[str, list[Candidate]] = {}
        for c in self.items:
            if c.fingerprint in fingerprints:
                out.setdefault(c.fingerprint, []).append(c)
        return out

    def closest(
        self, language: Any, predicates: Sequence[str]
    ) -> list[tuple[Candidate, Literal["implies", "implied_by"]]]:
        out: list[tuple[Candidate, Literal["implies", "implied_by"]]] = []
        for c in self.items:
            if not set(predicates) & set(c.language.atoms):
                continue
            if includes(c.language, language).holds:
                out.append((c, "implies"))
            elif includes(language, c.language).holds:
                out.append((c, "implied_by"))
        return out

    def fspa(self, candidate: Candidate) -> FSPA:
        return self.fspas[candidate.version_id]


def _plan(spec: str, catalog: Any) -> Any:
    return plan_composition(parse(spec, SIG), SIG, "skillbank/GridWorld-v0", catalog)


def test_the_spec_is_split_at_its_boolean_structure() -> None:
    root = split_spec(parse("F r & (F g | G !b) & (F b & X r)", SIG))
    assert root.kind == "and"
    assert [str(c.formula) for c in root.children] == ["F r", "F g | G !b", "F b", "X r"]
    assert [c.kind for c in root.children] == ["leaf", "or", "leaf", "leaf"]


def test_fewest_skills_then_latest_versions() -> None:
    catalog = MemoryCatalog(
        [
            ("reach_r", 1, "F r"),
            ("reach_g", 1, "F g"),
            ("reach_b", 1, "F b"),
            ("gb", 1, "F(g & F b) | F(b & F g)"),
            ("rg", 1, "F r & F g"),
            ("rg", 2, "F g & F r"),
        ]
    )
    plan = _plan("F r & F g & F b", catalog)
    # rg@2 & reach_b and reach_r & gb both use two skills; rg@2 is the newest version
    assert str(plan.query) == "rg@2 & reach_b@1"
    assert plan.proof.equivalent and plan.proof.states_searched >= plan.proof.spec_states
    assert catalog.lookups == 1  # every group looked up in one query
    assert str(_plan("F b & F r & F g", catalog).query) == "reach_b@1 & rg@2"
    assert str(_plan("(F r | F b) & F g", catalog).query) == "(reach_r@1 | reach_b@1) & reach_g@1"


def test_the_choice_is_deterministic() -> None:
    skills = [("a", 1, "F r"), ("b", 1, "F r"), ("c", 1, "F g")]
    first = str(_plan("F r & F g", MemoryCatalog(skills)).query)
    assert first == "b@1 & c@1"  # the newest of the equal ones
    assert all(str(_plan("F r & F g", MemoryCatalog(skills)).query) == first for _ in range(3))


def test_uncovered_parts_are_named_with_the_closest_specs() -> None:
    catalog = MemoryCatalog([("reach_r", 1, "F r"), ("r_then_g", 1, "F(r & F g)")])
    with pytest.raises(SpecNotCoveredError) as err:
        _plan("F r & (F g | G !b)", catalog)
    # the parts of the junction no skill serves, each with the specs implying it
    f_g, g_not_b = err.value.details["uncovered"]
    assert (f_g["formula"], g_not_b["formula"]) == ("F g", "G !b")
    assert f_g["implies_it"] == [{"skill": "r_then_g@1", "spec": "F(r & F g)"}]
    assert g_not_b["implies_it"] == g_not_b["implied_by_it"] == []
    assert "F g; G !b" in err.value.message


def test_a_product_whose_language_differs_is_never_composed() -> None:
    catalog = MemoryCatalog([("rg", 1, "F r & F g"), ("reach_b", 1, "F b")])
    wrong = to_fspa(parse("F(r & F g)", SIG), SIG)
    catalog.fspas[1] = wrong  # the stored automaton is not the one its fingerprint says
    with pytest.raises(AutomatonError, match="does not have the language"):
        _plan("F r & F g & F b", catalog)


def test_planning_is_bounded_by_the_work_budget() -> None:
    catalog = MemoryCatalog([("reach_r", 1, "F r")])
    limits = budget.WorkLimits(automaton_states=3)
    with budget.within(limits, None, "planning", "X"), pytest.raises(WorkLimitError):
        _plan("F r & F g & F b", catalog)
