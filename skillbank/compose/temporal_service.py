"""Compose pinned skills along a spec's own automaton (the job's side of temporal composition).

The composition's options name the spec (``temporal``); its operands are the stored versions
the plan chose when it was asked for (:func:`skillbank.compose.temporal.plan_temporal`). The
job plans again over those operands alone (:class:`OperandCatalog`), which gives the same
per-state choice, writes the policy bundle with it, and on a world with an exact model
reports the policy's exact success next to the optimum of the spec (value iteration on the
spec's own augmented MDP).
"""

from __future__ import annotations

import hashlib
import time
from collections.abc import Collection, Sequence
from typing import TYPE_CHECKING, Any, Literal

from skillbank.acceptance import Acceptance
from skillbank.automata.fspa import FSPA
from skillbank.automata.language import Language, canonical, fingerprint, language_of
from skillbank.automata.residual import residual_fingerprints
from skillbank.compose.by_spec import Candidate
from skillbank.compose.exact import exact_report
from skillbank.compose.package import PolicyComponent, policy_bundle_bytes, skill_layout
from skillbank.compose.temporal import TemporalPlan, plan_temporal
from skillbank.compose.validate import world_model
from skillbank.compose.validate_exact import greedy_table, policy_product
from skillbank.errors import ConfigError
from skillbank.runtime import load_policy
from skillbank.skills.exact import augment
from skillbank.skills.skill import TrainedSkill, skill_from_bundle
from skillbank.spec import parse

if TYPE_CHECKING:
    from skillbank.compose.service import (
        CompositionOptions,
        CompositionOutcome,
        Operand,
        ProgressFn,
    )


class OperandCatalog:
    """Pinned operands as a :class:`~skillbank.compose.by_spec.Catalog` (no database):
    ``entries`` are (name, version, spec, FSPA), each state's residual fingerprint computed
    once here."""

    def __init__(self, entries: Sequence[tuple[str, int, str, FSPA]]) -> None:
        self.items: list[tuple[Candidate, FSPA, tuple[str, ...]]] = []
        for i, (name, version, spec, fspa) in enumerate(entries, start=1):
            lang = language_of(fspa)
            c = Candidate(name, version, i, spec, fingerprint(lang), canonical(lang))
            self.items.append((c, fspa, tuple(residual_fingerprints(lang))))

    @classmethod
    def of(cls, operands: Sequence[Operand], skills: Sequence[TrainedSkill]) -> OperandCatalog:
        """The catalog of a composition's pinned operands and their loaded skills."""
        return cls(
            [
                (op.skill, op.version, skill.fspa.formula_text, skill.fspa)
                for op, skill in zip(operands, skills, strict=True)
            ]
        )

    def equivalent(self, fingerprints: Collection[str]) -> dict[str, list[Candidate]]:
        """Operands by language fingerprint."""
        out: dict[str, list[Candidate]] = {}
        for c, _, _ in self.items:
            if c.fingerprint in fingerprints:
                out.setdefault(c.fingerprint, []).append(c)
        return out

    def residuals(self, fingerprints: Collection[str]) -> dict[str, list[tuple[Candidate, int]]]:
        """Operands' states by residual fingerprint."""
        out: dict[str, list[tuple[Candidate, int]]] = {}
        for c, _, prints in self.items:
            for q, fp in enumerate(prints):
                if fp in fingerprints:
                    out.setdefault(fp, []).append((c, q))
        return out

    def closest(
        self, language: Language, predicates: Sequence[str]
    ) -> list[tuple[Candidate, Literal["implies", "implied_by"]]]:
        """Nothing: the job only plans over operands the plan already chose."""
        return []

    def fspa(self, candidate: Candidate) -> FSPA:
        """The operand's FSPA."""
        return self.items[candidate.version_id - 1][1]


def temporal_exact(
    policy_zip: bytes, plan: TemporalPlan, skill: TrainedSkill
) -> dict[str, Any] | None:
    """Exact success and value of the greedy temporal policy against the spec's optimum, on a
    world with a model (``None`` elsewhere)."""
    model, horizon = world_model(plan.world_id)
    if model is None:
        return None
    policy = load_policy(policy_zip)
    prod = policy_product(policy.manifest)  # the spec's own automaton, as validation reads it
    aug = augment(model, prod, reward_mode=skill.reward_mode)
    table = greedy_table(policy, prod, aug.cell_obs, aug.n_q)
    return exact_report(table, aug, skill.discount, horizon).to_dict()


def compose_temporal(
    operands: Sequence[Operand],
    options: CompositionOptions,
    progress: ProgressFn | None = None,
) -> CompositionOutcome:
    """The temporal composition of ``operands`` for the spec ``options.temporal``."""
    from skillbank.compose.service import (  # noqa: PLC0415 (that module dispatches here)
        CompositionOutcome,
        check_compatible,
    )

    say = progress or (lambda fraction, message: None)
    start = time.perf_counter()
    mismatches = check_compatible(operands, options.accept_mismatched_rewards)
    say(0.05, "loading skills")
    skills = [skill_from_bundle(op.bundle) for op in operands]
    first = skills[0]
    signature = first.fspa.signature
    spec = str(options.temporal)
    formula = parse(spec, signature)
    catalog = OperandCatalog.of(operands, skills)
    plan = plan_temporal(
        formula, signature, first.world_id, catalog, spec, options.plan_rho, options.avoid_weight
    )
    say(0.3, f"plan: {plan.counts()}")
    by_label = {f"{op.skill}@{op.version}": s for op, s in zip(operands, skills, strict=True)}
    chosen = [by_label[c.label] for c in plan.components]
    discrete = first.critic.discrete
    if not discrete and options.extraction != "gpi":
        raise ConfigError("a temporal composition of continuous skills extracts by gpi only")
    gpi = None if discrete else options.gpi_config()
    record: dict[str, Any] = {
        "method": "temporal",
        "options": options.to_dict(),
        "temporal": plan.to_dict(),
        "extraction": {"kind": "greedy"} if discrete else {"kind": "gpi", **gpi.to_dict()},  # type: ignore[union-attr]
    }
    if mismatches:
        record["mismatched_rewards"] = mismatches

    def bundle(rec: dict[str, Any]) -> bytes:
        return policy_bundle_bytes(
            formula=plan.query_text(),
            acceptance=Acceptance.var(0),
            method="max",
            alpha=1.0,
            world_id=first.world_id,
            action_space=first.action_space,
            components=[
                PolicyComponent(c.name, c.version, s.fspa, s.critic, s.actor)
                for c, s in zip(plan.components, chosen, strict=True)
            ],
            gpi=gpi,
            record=rec,
            observation_layout=skill_layout(first),
            temporal=plan.runtime_doc(),
            temporal_fspa=plan.fspa,
        )

    if discrete and options.exact:
        say(0.6, "exact evaluation on the world's model")
        report = temporal_exact(bundle(record), plan, first)
        record["exact"] = None if report is None else {"composed": report, "skills": []}
    record["wall_time_s"] = time.perf_counter() - start
    say(0.95, "writing the policy bundle")
    policy = bundle(record)
    counts = plan.counts()
    summary = {
        "n_components": len(plan.components),
        "n_states": plan.fspa.n_states,
        "lazy": False,
        "n_final": len(plan.fspa.final),
        "has_trap": plan.fspa.trap is not None,
        "acceptance": "temporal",
        "formula": plan.query_text(),
        "temporal": counts,
        "components": [
            {"skill": c.name, "version": c.version, "n_states": s.fspa.n_states}
            for c, s in zip(plan.components, chosen, strict=True)
        ],
    }
    say(1.0, "done")
    return CompositionOutcome(
        product=summary,
        policy_zip=policy,
        policy_sha256=hashlib.sha256(policy).hexdigest(),
        record=record,
    )
