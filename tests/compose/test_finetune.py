"""Fine-tuning a composition into a skill of its own spec (skillbank.compose.finetune)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from skillbank.automata.language import fingerprint_of
from skillbank.compose.exact import exact_report
from skillbank.compose.finetune import WarmStart, composition_spec, finetune
from skillbank.compose.query import parse_query
from skillbank.compose.service import CompositionOptions, Operand, compose
from skillbank.errors import AutomatonError, ConfigError
from skillbank.sim.models import world_model
from skillbank.skills.bundle import load_bundle
from skillbank.skills.config import SACConfig, TabularQConfig
from skillbank.skills.exact import augment, greedy_policy_of
from skillbank.skills.skill import TrainedSkill, build_fspa, skill_from_bundle, to_bundle

GRID = "skillbank/GridWorld-v0"
ZOO = Path(__file__).resolve().parents[2] / "skillbank" / "zoo" / "skills"


def _exact(skill: TrainedSkill) -> dict[str, float]:
    model, horizon = world_model(GRID)
    aug = augment(model, skill.fspa, reward_mode=skill.reward_mode)
    policy = greedy_policy_of(skill.critic, aug.cell_obs, aug.n_q)
    return exact_report(policy, aug, skill.discount, horizon).to_dict()


def test_the_spec_of_a_composition_combines_its_operands_specs() -> None:
    query = parse_query("a@1 & (b@2 | c@1)")
    specs = {"a@1": "F r", "b@2": "F g & F b", "c@1": "G !b"}
    assert composition_spec(query, specs) == "(F r) & ((F g & F b) | (G !b))"
    assert composition_spec(parse_query("b@2"), specs) == "F g & F b"  # one skill: its own
    with pytest.raises(ConfigError, match="no spec given for the operand c@1"):
        composition_spec(query, {"a@1": "F r", "b@2": "F g"})


@pytest.fixture(scope="module")
def zero_shot(grid_operands: dict[str, Operand]) -> tuple[list[Operand], object, dict[str, float]]:
    operands = [grid_operands["phi1"], grid_operands["phi2"]]
    query = parse_query("phi1@1 & phi2@1")
    outcome = compose(operands, query, CompositionOptions())
    return operands, query, outcome.record["exact"]["composed"]


def test_a_fine_tuned_grid_composition_is_exactly_as_good_as_the_zero_shot_one_or_better(
    zero_shot: tuple[list[Operand], object, dict[str, float]],
) -> None:
    operands, query, composed = zero_shot
    config = TabularQConfig(n_updates=400_000, seed=1, lr_final=0.01, learning_rate=0.05)
    out = finetune(operands, query, CompositionOptions(), config)  # type: ignore[arg-type]
    skill = out.skill
    # a skill of the composition's own spec, with that spec's minimal automaton
    assert skill.spec == "(F r & F g) & (F b)"
    _, _, spec_fspa = build_fspa(GRID, skill.spec)
    assert fingerprint_of(skill.fspa) == fingerprint_of(spec_fspa)
    assert skill.fspa.n_states == spec_fspa.n_states
    figures = _exact(skill)
    assert figures["success"] >= composed["success"] - 0.01
    assert figures["success_short"] >= composed["success_short"] - 0.01
    assert figures["optimal_success"] == pytest.approx(composed["optimal_success"], abs=1e-9)
    # the warm start alone already is the composition read in the spec's states
    assert out.report["warm_exact_success_probability"] >= composed["success"] - 1e-9
    assert out.report["product_states"] >= out.report["spec_states"] - 1
    # and the new skill composes again like any other
    again = compose(
        [Operand("both", 1, to_bundle(skill, "both")), operands[1]],
        parse_query("both@1 | phi2@1"),
        CompositionOptions(),
    )
    assert again.record["exact"]["composed"]["success"] >= figures["success"] - 0.01


def test_warm_started_learning_beats_learning_from_nothing_on_the_same_small_budget(
    zero_shot: tuple[list[Operand], object, dict[str, float]],
) -> None:
    operands, query, _ = zero_shot
    config = TabularQConfig(n_updates=20_000, seed=2)
    warm = finetune(operands, query, CompositionOptions(), config)  # type: ignore[arg-type]
    cold = finetune(
        operands,
        query,  # type: ignore[arg-type]
        CompositionOptions(),
        config,
        warm=WarmStart(actor=False, critic=False, replay=False),
    )
    assert "warm_exact_success_probability" not in cold.report
    assert _exact(warm.skill)["success_short"] > _exact(cold.skill)["success_short"] + 0.1


def test_a_spec_of_another_language_is_refused(
    zero_shot: tuple[list[Operand], object, dict[str, float]],
) -> None:
    operands, query, _ = zero_shot
    with pytest.raises(AutomatonError, match="the languages differ"):
        finetune(
            operands,
            query,  # type: ignore[arg-type]
            CompositionOptions(),
            TabularQConfig(n_updates=1000),
            spec_text="F r & F g",
        )
    with pytest.raises(ConfigError, match="sac fine-tunes compositions of continuous skills"):
        finetune(operands, query, CompositionOptions(), SACConfig(budget=10))  # type: ignore[arg-type]


def test_a_robot_composition_fine_tunes_through_every_warm_start_part() -> None:
    operands = [
        Operand(name, 1, load_bundle(ZOO / f"{name}.zip", replay_data=True))
        for name in ("traverse", "interrupt")
    ]
    query = parse_query("traverse@1 & interrupt@1")
    config = SACConfig.from_dict(
        {**operands[0].bundle.manifest.config, "budget": 60, "eval_episodes": 1, "batch_size": 32}
    )
    warm = WarmStart(behaviour_steps=40, pairs=256, updates=20, critic_updates=10)
    seen: list[int] = []
    out = finetune(
        operands,
        query,
        CompositionOptions(),
        config,
        warm=warm,
        checkpoints=(0, 50),
        on_checkpoint=lambda n, skill: seen.append(n),
    )
    report = out.report
    assert seen == [0, 50]
    assert report["product_states"] == 14
    # the product's states and the spec's are paired by residual, and the run agrees
    for who in ("composition", "actor"):  # the composition acts, then the distilled actor
        assert report[f"behaviour_{who}"]["product_spec_mismatches"] == 0
        assert report[f"behaviour_{who}"]["steps"] == 20
    assert report["actor_fit"]["action_mse_after"] < report["actor_fit"]["action_mse_before"]
    assert report["critic_fit"]["q_mse_after"] < report["critic_fit"]["q_mse_before"]
    # every stored transition of both skills, from every non-terminal spec state
    n_sources = len(out.skill.fspa.non_terminal_states())
    stored = sum(len(skill_from_bundle(op.bundle).replay) for op in operands)
    assert stored > 0
    assert report["relabelled_transitions"] == stored * n_sources
    assert out.skill.fspa.n_states == report["spec_states"]
    assert out.skill.actor is not None
    # the model was evaluated after the behaviour steps, every fifth of the budget and at the
    # end, and the skill kept is the best of those
    steps = [point[0] for point in report["selection"]]
    assert steps[0] == 40 and steps[-1] == 60
    best = max(point[1] for point in report["selection"])
    assert out.skill.record.eval_success_rate == best
    assert report["kept_steps"] in steps
    assert np.isfinite(out.skill.record.eval_mean_return)
