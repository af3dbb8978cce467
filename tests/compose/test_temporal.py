"""Temporal composition: specs served along their own automata, checked on the exact model."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Literal

import numpy as np
import pytest

from skillbank import budget
from skillbank.automata import to_fspa
from skillbank.automata.language import includes
from skillbank.compose.by_spec import Candidate
from skillbank.compose.query import parse_query
from skillbank.compose.service import CompositionOptions, Operand, compose
from skillbank.compose.temporal import plan_temporal
from skillbank.compose.temporal_service import OperandCatalog
from skillbank.errors import ConfigError, SpecNotCoveredError, UnknownPredicateError, WorkLimitError
from skillbank.runtime import load_policy
from skillbank.sim.models import world_model
from skillbank.sim.signatures import grid_signature
from skillbank.skills.config import ValueIterationConfig
from skillbank.skills.exact import augment, success_values
from skillbank.skills.skill import TrainedSkill, to_bundle, train_skill
from skillbank.spec import parse

GRID = "skillbank/GridWorld-v0"
SIG = grid_signature()


class ResidualCatalog(OperandCatalog):
    """Stored specs as (name, version, spec), with every state's residual fingerprint, and
    the closest stored specs of a language (the service's catalog of operands has none)."""

    def __init__(self, skills: Sequence[tuple[str, int, str]]) -> None:
        super().__init__([(n, v, spec, to_fspa(parse(spec, SIG), SIG)) for n, v, spec in skills])

    def closest(
        self, language: Any, predicates: Sequence[str]
    ) -> list[tuple[Candidate, Literal["implies", "implied_by"]]]:
        out: list[tuple[Candidate, Literal["implies", "implied_by"]]] = []
        for c, _, _ in self.items:
            if set(predicates) & set(c.language.atoms):
                if includes(c.language, language).holds:
                    out.append((c, "implies"))
                elif includes(language, c.language).holds:
                    out.append((c, "implied_by"))
        return out


PRIMITIVES = [("reach_r", 1, "F r"), ("reach_g", 1, "F g"), ("reach_b", 1, "F b")]


def _plan(spec: str, catalog: Any) -> Any:
    return plan_temporal(parse(spec, SIG), SIG, GRID, catalog)


@pytest.fixture(scope="module")
def exact_skills() -> dict[str, TrainedSkill]:
    """Grid skills whose critics are the exact optimum (value iteration, well under a second)."""
    specs = {name: spec for name, _, spec in PRIMITIVES}
    specs["b_then_rg"] = "F(b & F(r & F g))"
    return {name: train_skill(GRID, spec, ValueIterationConfig()) for name, spec in specs.items()}


def _compose(skills: dict[str, TrainedSkill], names: Sequence[str], spec: str) -> Any:
    operands = [Operand(n, 1, to_bundle(skills[n], n)) for n in names]
    query = parse_query(" | ".join(f"{n}@1" for n in names))
    return compose(operands, query, CompositionOptions(temporal=spec))


def test_a_state_with_a_stored_residual_is_exact_the_others_options() -> None:
    plan = _plan("F(b & F r)", ResidualCatalog(PRIMITIVES))
    kinds = {s.state: s.kind for s in plan.states}
    assert sorted(kinds.values()) == ["exact", "final", "option"]
    start = plan.states[plan.fspa.initial]
    assert start.kind == "option"
    assert [plan.components[i].name for t in start.terms for i, _ in t.serve] == ["reach_b"]
    exact = next(s for s in plan.states if s.kind == "exact")
    (term,) = exact.terms
    assert plan.components[term.serve[0][0]].name == "reach_r"
    assert term.kind == "exact" and term.serve[0][1] == 0


def test_the_report_never_calls_an_option_state_exact() -> None:
    plan = _plan("!b U (r & F(g & F b))", ResidualCatalog(PRIMITIVES))
    doc = plan.to_dict()
    assert doc["counts"]["option"] >= 2
    for state in doc["states"]:
        if state["kind"] == "option":
            assert "exact" not in state["guarantee"]
            assert all(t["kind"] != "exact" for t in state["terms"])
        if state["kind"] == "exact":
            assert [t["kind"] for t in state["terms"]] == ["exact"]


def test_a_stored_until_skill_serves_its_guard_exactly_as_an_option() -> None:
    catalog = ResidualCatalog([*PRIMITIVES, ("r_avoid_b", 1, "!b U r")])
    plan = _plan("!b U (r & F g)", catalog)
    start = plan.states[plan.fspa.initial]
    assert [t.kind for t in start.terms] == ["until"]
    assert plan.components[start.terms[0].serve[0][0]].name == "r_avoid_b"


def test_a_spec_served_exactly_everywhere_has_the_optimal_value(
    exact_skills: dict[str, TrainedSkill],
) -> None:
    # F(r & F g) is nothing stored, but every state's residual is a state of F(b & F(r & F g))
    catalog = ResidualCatalog([("b_then_rg", 1, "F(b & F(r & F g))")])
    plan = _plan("F(r & F g)", catalog)
    assert plan.counts()["option"] == 0 and plan.counts()["exact"] == 2
    out = _compose(exact_skills, ["b_then_rg"], "F(r & F g)")
    exact = out.record["exact"]["composed"]
    assert exact["value"] == pytest.approx(exact["optimal_value"], abs=1e-6)
    assert exact["success"] == pytest.approx(exact["optimal_success"], abs=1e-9)


def test_option_chaining_on_a_three_step_sequence_is_near_optimal_from_every_start(
    exact_skills: dict[str, TrainedSkill],
) -> None:
    spec = "F(r & F(g & F b))"
    out = _compose(exact_skills, ["reach_r", "reach_g", "reach_b"], spec)
    assert out.record["temporal"]["counts"]["option"] == 2
    policy = load_policy(out.policy_zip)
    model, horizon = world_model(GRID)
    fspa = to_fspa(parse(spec, SIG), SIG)
    aug = augment(model, fspa)
    cells = np.asarray(aug.cell_obs, dtype=np.float64)
    table = np.zeros((len(cells), aug.n_q), dtype=np.int64)
    for q in fspa.non_terminal_states():
        qs = np.full((len(cells), 1), q)
        table[:, q] = np.argmax(policy.q_values(cells, qs), axis=1)
    starts = np.arange(len(cells)), aug.initial_q
    mine = success_values(aug, horizon, table)[starts]
    best = success_values(aug, horizon)[starts]
    assert (mine >= best - 0.05).all(), np.min(mine - best)


def test_the_downloaded_policy_follows_the_spec_automaton(
    exact_skills: dict[str, TrainedSkill],
) -> None:
    out = _compose(exact_skills, ["reach_r", "reach_g", "reach_b"], "F(b & F r)")
    policy = load_policy(out.policy_zip)
    path = np.array([[0.0, 0.0], [2.0, 7.0], [4.0, 4.0], [2.0, 2.0]])
    policy.reset(path[:1])
    assert policy.automaton_states.shape == (1, 1)
    seen = []
    for obs in path[1:]:
        policy.observe(obs[None])
        seen.append(bool(policy.satisfied[0]))
    assert seen == [False, False, True]
    assert policy.act(np.array([0.0, 0.0])) in range(5)


def test_no_skill_for_a_guard_names_the_missing_pieces() -> None:
    with pytest.raises(SpecNotCoveredError) as err:
        _plan("F(g & F b)", ResidualCatalog([("reach_r", 1, "F r"), ("reach_b", 1, "F b")]))
    details = err.value.details
    assert details["mode"] == "temporal"
    pieces = [m["formula"] for m in details["uncovered"]]
    assert pieces == ["F g"]
    assert all(m["kind"] == "guard" for m in details["uncovered"])


def test_bad_specs_are_refused_clearly() -> None:
    with pytest.raises(UnknownPredicateError):
        _plan("F(r & F purple)", ResidualCatalog(PRIMITIVES))
    from skillbank.sim.signatures import plates_signature

    sig = plates_signature()
    with pytest.raises(ConfigError, match="cannot make true"):
        plan_temporal(
            parse("F hand_in_sight", sig), sig, "skillbank/PlatesEE-v0", ResidualCatalog([])
        )
    limits = budget.WorkLimits(automaton_states=3)
    with budget.within(limits, None, "planning", "X"), pytest.raises(WorkLimitError):
        _plan("F(r & F(g & F(b & F(r & F g))))", ResidualCatalog(PRIMITIVES))


def test_a_validation_of_a_temporal_policy_reads_the_spec_automaton(
    exact_skills: dict[str, TrainedSkill],
) -> None:
    from skillbank.compose.validate import ValidationOptions, validate_policy

    out = _compose(exact_skills, ["reach_r", "reach_g", "reach_b"], "F(b & F r)")
    report = validate_policy(out.policy_zip, ValidationOptions(episodes=20, seed=0))
    assert report.exact_success == pytest.approx(
        out.record["exact"]["composed"]["success"], abs=1e-9
    )
    assert report.successes == 20


def test_an_option_never_avoids_what_it_pursues() -> None:
    # from the start of F(g & (!r U b)), reaching g on r is the trap: avoid r, not g
    plan = _plan("F(g & (!r U b))", ResidualCatalog(PRIMITIVES))
    start = plan.states[plan.fspa.initial]
    (term,) = [t for t in start.terms if t.kind == "reach"]
    served = {plan.components[i].name for i, _ in term.serve}
    avoided = {plan.components[i].name for i, _ in term.avoid}
    assert served == {"reach_g"} and "reach_g" not in avoided


def test_options_only_go_forward_and_avoid_the_way_back() -> None:
    # after g in F(g & (!r U b)), reaching r leads back to the start: no option pursues it,
    # and the option towards b keeps away from r
    plan = _plan("F(g & (!r U b))", ResidualCatalog(PRIMITIVES))
    after_g = next(s for s in plan.states if s.kind == "option" and s.state != plan.fspa.initial)
    (term,) = after_g.terms
    assert plan.components[term.serve[0][0]].name == "reach_b"
    assert {plan.components[i].name for i, _ in term.avoid} == {"reach_r"}
