"""Composition end to end on the thesis' grid world, and the service's refusals."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from skillbank.automata import to_fspa
from skillbank.automata.product import product
from skillbank.compose.critic import ComposedCritic
from skillbank.compose.extract import ExtractionConfig, extract_actor
from skillbank.compose.query import SkillRef, parse_query
from skillbank.compose.service import (
    CompositionOptions,
    Operand,
    check_compatible,
    compose,
    resolve_query,
)
from skillbank.errors import ConfigError, IncompatibleSkillsError
from skillbank.runtime import load_policy
from skillbank.sim.signatures import grid_signature, plates_signature
from skillbank.skills.critics import TabularCritic, TwinQCritic
from skillbank.spec import parse


@pytest.mark.parametrize("formula", ["phi1 & phi2", "phi1 | phi2"])
def test_grid_case_study_is_near_the_product_optimum(
    grid_operands: dict[str, Operand], formula: str
) -> None:
    query = parse_query(formula)
    outcome = compose([grid_operands["phi1"], grid_operands["phi2"]], query, CompositionOptions())
    exact = outcome.record["exact"]["composed"]
    assert exact["optimal_success"] - exact["success"] <= 0.05
    # max-composition is a lower bound of the product optimum (theory sec. 4).
    assert exact["value"] <= exact["optimal_value"] + 1e-9
    assert exact["value_gap"] == pytest.approx(exact["optimal_value"] - exact["value"])
    assert outcome.product["n_states"] == 8
    assert outcome.product["n_final"] == (1 if "&" in formula else 5)
    policy = load_policy(outcome.policy_zip)
    assert policy.manifest["acceptance"] == (["&", 0, 1] if "&" in formula else ["|", 0, 1])


GRID_SPECS = ("F r & F g", "F b", "G !g & F r", "F(r & F b)", "!b U g")


@settings(max_examples=40, deadline=None)
@given(
    picks=st.lists(st.sampled_from(GRID_SPECS), min_size=2, max_size=3),
    conj=st.booleans(),
    seed=st.integers(0, 10_000),
)
def test_composed_q_is_the_max_over_relevant_components(
    picks: list[str], conj: bool, seed: int
) -> None:
    sig = grid_signature()
    rng = np.random.default_rng(seed)
    fspas = [to_fspa(parse(text, sig), sig) for text in picks]
    critics = [
        TabularCritic(rng.normal(size=(80, f.n_states, 5)).astype(np.float32), 8, 10, "y_major")
        for f in fspas
    ]
    prod = product(
        fspas,
        " & ".join(map(str, range(len(fspas))))
        if conj
        else " | ".join(map(str, range(len(fspas)))),
    )
    composed = ComposedCritic(critics, prod, "max")
    cells = rng.integers(0, [8, 10], size=(64, 2)).astype(np.float64)
    qs = rng.integers(0, prod.n_states, size=64)
    got = composed.q_values(cells, qs)
    for row in range(64):
        q = int(qs[row])
        relevant = prod.relevant(q)
        tuple_ = prod.component_states(q)
        if not relevant:
            assert np.all(got[row] == 0.0)
            continue
        values = [
            critics[i].q_values(cells[row : row + 1], np.array([tuple_[i]]))[0] for i in relevant
        ]
        np.testing.assert_allclose(got[row], np.max(values, axis=0), rtol=1e-6)


def test_incompatible_operands_are_named(grid_operands: dict[str, Operand]) -> None:
    a = grid_operands["phi1"]
    b = grid_operands["phi2"]
    for field, value in [
        ("discount", 0.5),
        ("reward_mode", "dense"),
        ("world_id", "skillbank/Plates-v0"),
    ]:
        manifest = b.bundle.manifest.model_copy(update={field: value})
        other = Operand(
            "other", 3, type(b.bundle)(manifest, b.bundle.critic, None, b.bundle.replay)
        )
        with pytest.raises(IncompatibleSkillsError) as info:
            check_compatible([a, other])
        assert "phi1@1" in str(info.value) and "other@3" in str(info.value)
        assert field in str(info.value)


def test_too_many_components_are_refused(grid_operands: dict[str, Operand]) -> None:
    many = [Operand(f"s{i}", 1, grid_operands["phi2"].bundle) for i in range(11)]
    with pytest.raises(IncompatibleSkillsError, match="limit"):
        check_compatible(many)


def test_options_are_validated() -> None:
    assert CompositionOptions.from_dict({"method": "soft", "alpha": 0.5}).alpha == 0.5
    for bad in ({"method": "min"}, {"alpha": -1.0}, {"colour": "red"}, {"seed": "1"}, {"exact": 1}):
        with pytest.raises(ConfigError):
            CompositionOptions.from_dict(bad)


def test_refs_resolving_to_one_version_become_one_component() -> None:
    query = parse_query("a & (b | a@1)")
    rewritten, order = resolve_query(
        query, [(SkillRef("a"), 1), (SkillRef("b"), 4), (SkillRef("a", "1"), 1)]
    )
    assert order == [0, 1]
    assert str(rewritten) == "a@1 & (b@4 | a@1)"
    assert str(rewritten.acceptance()) == "0 & (1 | 0)"


def test_actor_extraction_ascends_the_composed_critic() -> None:
    sig = plates_signature()
    specs = ["F(psi_r & F(psi_g & F psi_b))", "(hand_in_sight -> F psi_h) U psi_b"]
    fspas = [to_fspa(parse(text, sig), sig) for text in specs]
    prod = product(fspas, "0 & 1")
    torch_seed = np.random.default_rng(0)
    critics = [TwinQCritic(22, f.n_states, 3, [32, 32], -np.ones(3), np.ones(3)) for f in fspas]
    composed = ComposedCritic(critics, prod, "max")
    obs = torch_seed.uniform(-0.5, 0.8, size=(512, 22)).astype(np.float32)
    config = ExtractionConfig(updates=150, hidden=(32, 32), seed=0)
    actor, record = extract_actor(composed, obs, [-1.0] * 3, [1.0] * 3, config)
    assert record.updates == 150 and record.final_q == record.q_history[-1]
    qs = np.array(prod.non_terminal_states())[np.arange(512) % len(prod.non_terminal_states())]
    x = np.concatenate([obs, prod.encode(qs)], axis=1)
    import torch

    with torch.no_grad():
        learned = actor.torch_act(torch.from_numpy(x)).numpy()
    zero = np.zeros_like(learned)
    assert composed.q_values(obs, qs, learned).mean() > composed.q_values(obs, qs, zero).mean()
    assert np.all(np.abs(learned) <= 1.0 + 1e-6)
    with pytest.raises(ConfigError):
        ExtractionConfig(objective="ppo")


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("reward_mode", "dense"),
        ("step_penalty", 0.01),
        ("terminal_bonus", 10.0),
        ("trap_penalty", 1.0),
        ("discount", 0.9),
    ],
)
def test_mismatched_reward_parameters_are_refused_then_accepted_and_recorded(
    grid_operands: dict[str, Operand], field: str, value: Any
) -> None:
    a, b = grid_operands["phi1"], grid_operands["phi2"]
    manifest = b.bundle.manifest
    if field in ("reward_mode", "discount"):
        manifest = manifest.model_copy(update={field: value})
    else:
        manifest = manifest.model_copy(update={"config": {**manifest.config, field: value}})
    other = Operand("other", 3, type(b.bundle)(manifest, b.bundle.critic, None, b.bundle.replay))
    with pytest.raises(IncompatibleSkillsError) as info:
        check_compatible([a, other])
    assert info.value.details["field"] == field
    assert "phi1@1" in str(info.value) and "other@3" in str(info.value)
    assert "accept_mismatched_rewards" in str(info.value)
    accepted = check_compatible([a, other], accept_mismatched_rewards=True)
    assert [m["field"] for m in accepted] == [field]
    if field in ("terminal_bonus", "trap_penalty"):
        return  # a tabular config holds neither: the bundle would not load to be composed
    query = parse_query("phi1 & other@3")
    with pytest.raises(IncompatibleSkillsError):
        compose([a, other], query, CompositionOptions(exact=False))
    outcome = compose(
        [a, other], query, CompositionOptions(exact=False, accept_mismatched_rewards=True)
    )
    assert outcome.record["mismatched_rewards"] == accepted
    assert outcome.record["mismatched_rewards"][0]["skills"] == ["phi1@1", "other@3"]


def test_matching_reward_parameters_record_no_mismatch(grid_operands: dict[str, Operand]) -> None:
    operands = [grid_operands["phi1"], grid_operands["phi2"]]
    assert check_compatible(operands) == []
    outcome = compose(operands, parse_query("phi1 & phi2"), CompositionOptions(exact=False))
    assert "mismatched_rewards" not in outcome.record


def test_each_skill_s_own_figures_are_kept_by_its_content(
    grid_operands: dict[str, Operand],
) -> None:
    # a skill's own exact figures are the same in every composition that uses it: kept under a
    # digest of its content, a later composition reads what a fresh computation gives, and a
    # skill that differs only in its critic (same name, version, spec) gets figures of its own
    import dataclasses

    from skillbank.compose.skill_reports import SKILL_REPORTS, skill_digest

    a, b = grid_operands["phi1"], grid_operands["phi2"]
    query = parse_query("phi1 & phi2")

    def own_figures(operands: list[Operand], alpha: float) -> list[dict[str, float]]:
        options = CompositionOptions(alpha=alpha)
        figures: list[dict[str, float]] = compose(operands, query, options).record["exact"][
            "skills"
        ]
        return figures

    first = own_figures([a, b], 0.5)
    kept = own_figures([a, b], 0.6)
    assert kept == first
    SKILL_REPORTS.clear()
    assert own_figures([a, b], 0.7) == first  # computed afresh
    stay = {name: np.zeros_like(t) for name, t in a.bundle.critic.items()}
    for table in stay.values():
        table[..., -1] = 1.0  # always the last action ("stay")
    other = Operand(a.skill, a.version, dataclasses.replace(a.bundle, critic=stay))
    assert skill_digest(other.bundle) != skill_digest(a.bundle)
    mine = own_figures([other, b], 0.5)[0]
    assert mine != first[0] and mine["success"] < first[0]["success"]
    SKILL_REPORTS.clear()
    assert own_figures([other, b], 0.8)[0] == mine
