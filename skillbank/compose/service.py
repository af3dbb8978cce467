"""Compose stored skills: compatibility, product automaton, composed critic, policy, report.

This is the work a composition job does (``skillbank.workers`` runs it outside any request):

1. check that the operands can be combined (:func:`check_compatible`);
2. build the product FSPA of their automata under the query's acceptance (lazy when large);
3. compose their critics (``max`` by default, theory sec. 4);
4. extract a policy: greedy for discrete actions; for continuous ones the zero-shot search over
   the operands' own actors (``gpi``, the default: no training) or an actor trained against the
   frozen composed critic on the operands' replay observations (``actor``, warm-started by
   distilling the zero-shot policy);
5. on a world with a known model, report the composed policy's exact success probability and
   value next to the product optimum (the optimality gap);
6. write the policy bundle that :func:`skillbank.runtime.load_policy` runs.
"""

from __future__ import annotations

import hashlib
import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from skillbank.automata.product import ProductFSPA, product
from skillbank.compose.critic import ComposedCritic
from skillbank.compose.exact import exact_composition
from skillbank.compose.extract import OBJECTIVES, ExtractionConfig, extract_actor
from skillbank.compose.gpi import GPIPolicy
from skillbank.compose.package import PolicyComponent, policy_bundle_bytes, skill_layout
from skillbank.compose.query import Query, QueryAnd, QueryNode, QueryOr, SkillRef
from skillbank.compose.skill_reports import DISCRETE_CRITICS, own_report, skill_digest
from skillbank.compose.validate import world_model
from skillbank.errors import ConfigError, IncompatibleSkillsError
from skillbank.methods import check_method
from skillbank.runtime.gpi import GPIConfig
from skillbank.skills.bundle import SkillBundle
from skillbank.skills.skill import TrainedSkill, skill_from_bundle

logger = logging.getLogger(__name__)

ProgressFn = Callable[[float, str], None]
#: Products whose full state space could exceed this stay lazy (materialised as reached).
LAZY_LIMIT = 50_000
#: Composition of more distinct skills than this is refused (the product would not be usable).
MAX_COMPONENTS = 10
#: Policy extraction for continuous worlds (discrete ones are always greedy).
EXTRACTIONS: tuple[str, ...] = ("gpi", "actor")


@dataclass(frozen=True)
class Operand:
    """A pinned skill version and its loaded bundle."""

    skill: str
    version: int
    bundle: SkillBundle

    @property
    def label(self) -> str:
        """``skill@version``."""
        return f"{self.skill}@{self.version}"


@dataclass(frozen=True)
class CompositionOptions:
    """:param method: ``max`` (the thesis'), ``average`` or ``soft``.
    :param alpha: temperature of ``soft``.
    :param extraction: continuous worlds: ``gpi`` (zero-shot search over the skills' actors)
        or ``actor`` (an actor trained against the frozen composed critic).
    :param gpi_samples, gpi_iterations, gpi_elite, gpi_noise: the zero-shot search
        (:class:`skillbank.runtime.gpi.GPIConfig`).
    :param extraction_updates: ``actor``: gradient steps ascending the critic (the thesis' 40K).
    :param distill_updates: ``actor``: steps imitating the zero-shot policy first (0: none).
    :param objective: ``ddpg`` or ``sac`` actor objective.
    :param exact: on a world with a known model, report the exact optimality gap.
    :param accept_mismatched_rewards: compose skills whose reward parameters differ (the
        composed critic is then a heuristic; the record says so).
    :param temporal: a TLTL spec: compose along its automaton, state by state
        (:mod:`skillbank.compose.temporal`), instead of the query's product.
    :param plan_rho, avoid_weight: the temporal plan's factor per option and the weight of
        the critics of the trap's predicates.
    """

    method: str = "max"
    alpha: float = 1.0
    extraction: str = "gpi"
    gpi_samples: int = GPIConfig.samples
    gpi_iterations: int = GPIConfig.iterations
    gpi_elite: int = GPIConfig.elite
    gpi_noise: float = GPIConfig.noise
    extraction_updates: int = 40_000
    distill_updates: int = 2_000
    objective: str = "ddpg"
    seed: int = 0
    exact: bool = True
    accept_mismatched_rewards: bool = False
    temporal: str | None = None
    plan_rho: float = 0.9
    avoid_weight: float = 0.5

    def __post_init__(self) -> None:
        check_method(self.method)
        if not (math.isfinite(self.plan_rho) and 0 < self.plan_rho <= 1):
            raise ConfigError(f"plan_rho must lie in (0, 1], got {self.plan_rho}")
        if not (math.isfinite(self.avoid_weight) and 0 <= self.avoid_weight <= 10):
            raise ConfigError(f"avoid_weight must lie in [0, 10], got {self.avoid_weight}")
        if self.temporal is not None and not 0 < len(self.temporal) <= 4096:
            raise ConfigError("temporal must be a spec of 1 to 4096 characters")
        if not (math.isfinite(self.alpha) and self.alpha > 0):
            raise ConfigError(f"alpha must be a positive number, got {self.alpha}")
        if not 0 <= self.extraction_updates <= 10_000_000:
            raise ConfigError("extraction_updates must lie in [0, 10_000_000]")
        if self.objective not in OBJECTIVES:
            raise ConfigError(f"unknown objective {self.objective!r} (use one of {OBJECTIVES})")
        if self.extraction not in EXTRACTIONS:
            raise ConfigError(f"unknown extraction {self.extraction!r} (use one of {EXTRACTIONS})")
        if not 0 <= self.distill_updates <= 10_000_000:
            raise ConfigError("distill_updates must lie in [0, 10_000_000]")
        self.gpi_config()  # the search's own checks

    def gpi_config(self) -> GPIConfig:
        """The GPI extraction's settings taken from these options."""
        return GPIConfig(
            samples=self.gpi_samples,
            iterations=self.gpi_iterations,
            elite=self.gpi_elite,
            noise=self.gpi_noise,
            seed=self.seed,
        )

    @staticmethod
    def from_dict(data: dict[str, Any] | None) -> CompositionOptions:
        """Options from JSON, refusing unknown keys and wrong types."""
        data = dict(data or {})
        known = {f.name: f for f in fields(CompositionOptions)}
        unknown = sorted(set(data) - set(known))
        if unknown:
            raise ConfigError(f"unknown composition option(s) {unknown}; known: {sorted(known)}")
        types: dict[str, Any] = {
            "method": str,
            "objective": str,
            "extraction": str,
            "exact": bool,
            "accept_mismatched_rewards": bool,
            "alpha": (int, float),
            "gpi_noise": (int, float),
            "plan_rho": (int, float),
            "avoid_weight": (int, float),
            "temporal": (str, type(None)),
        }
        for key, value in data.items():
            want = types.get(key, int)
            if isinstance(value, bool) and want is not bool:
                raise ConfigError(f"option {key!r} must not be a boolean")
            if not isinstance(value, want):
                raise ConfigError(f"option {key!r} has the wrong type: {value!r}")
        return CompositionOptions(**data)

    def to_dict(self) -> dict[str, Any]:
        """The options as JSON (what a composition stores)."""
        return asdict(self)


@dataclass(frozen=True)
class CompositionOutcome:
    """What composing produced: the product's summary, the policy zip and its sha256, and the
    extraction record (with the exact report on a world with a model)."""

    product: dict[str, Any]
    policy_zip: bytes
    policy_sha256: str
    record: dict[str, Any]


def _describe(value: Any) -> str:
    text = str(value)
    return text if len(text) < 80 else text[:77] + "..."


#: Training-config fields that enter a critic's values: the reward the critic estimates and its
#: discount. Composition by max or average compares values, so these must agree (theory sec.
#: 3: only a shared reward form keeps the product identity).
REWARD_FIELDS: tuple[str, ...] = (
    "reward_mode",
    "step_penalty",
    "terminal_bonus",
    "trap_penalty",
    "discount",
)


def reward_parameters(operand: Operand) -> dict[str, Any]:
    """The reward parameters of a skill: its manifest's, with the training config's defaults
    (a config without a field, e.g. tabular Q-learning's terminal bonus, pays none: 0)."""
    m = operand.bundle.manifest
    config = dict(m.config or {})
    out: dict[str, Any] = {}
    for name in REWARD_FIELDS:
        if name in ("reward_mode", "discount"):
            out[name] = getattr(m, name)
        else:
            value = config.get(name, 0.0)
            out[name] = float(value) if isinstance(value, int | float) else value
    return out


def reward_mismatches(operands: Sequence[Operand]) -> list[dict[str, Any]]:
    """Every (skill, field) whose reward parameter differs from the first operand's."""
    first = reward_parameters(operands[0])
    out = []
    for other in operands[1:]:
        theirs = reward_parameters(other)
        for name in REWARD_FIELDS:
            if theirs[name] != first[name]:
                out.append(
                    {
                        "field": name,
                        "skills": [operands[0].label, other.label],
                        "values": [first[name], theirs[name]],
                    }
                )
    return out


def check_compatible(
    operands: Sequence[Operand], accept_mismatched_rewards: bool = False
) -> list[dict[str, Any]]:
    """Refuse operands that cannot be composed, naming the offending pair and field.

    Same world and signature, same observation and action spaces, critics that are all
    discrete or all continuous, and the same reward parameters (:data:`REWARD_FIELDS`) unless
    ``accept_mismatched_rewards``. Returns the reward mismatches that were accepted.
    """
    if not operands:
        raise IncompatibleSkillsError("a composition needs at least one skill")
    if len(operands) > MAX_COMPONENTS:
        raise IncompatibleSkillsError(
            f"{len(operands)} skills exceed the limit of {MAX_COMPONENTS} per composition"
        )
    first = operands[0].bundle.manifest
    checks = ("world_id", "signature", "observation_space", "action_space")
    for other in operands[1:]:
        m = other.bundle.manifest
        for name in checks:
            if getattr(m, name) != getattr(first, name):
                mine, theirs = _describe(getattr(first, name)), _describe(getattr(m, name))
                raise IncompatibleSkillsError(
                    f"{operands[0].label} and {other.label} differ in {name}: {mine} vs {theirs}",
                    skills=[operands[0].label, other.label],
                    field=name,
                )
    kinds = {op.label: op.bundle.manifest.critic.kind for op in operands}
    discrete = {label for label, kind in kinds.items() if kind in DISCRETE_CRITICS}
    if discrete and len(discrete) != len(kinds):
        raise IncompatibleSkillsError(
            f"critics of kinds {kinds} cannot be combined: discrete and continuous mixed",
            skills=sorted(kinds),
            field="critic",
        )
    mismatches = reward_mismatches(operands)
    if mismatches and not accept_mismatched_rewards:
        first_bad = mismatches[0]
        a, b = first_bad["skills"]
        mine, theirs = first_bad["values"]
        raise IncompatibleSkillsError(
            f"{a} and {b} differ in {first_bad['field']}: {mine} vs {theirs} (their critics "
            "estimate different rewards; set the option accept_mismatched_rewards to compose "
            "them anyway, as a heuristic)",
            skills=list(first_bad["skills"]),
            field=first_bad["field"],
            mismatches=mismatches,
        )
    return mismatches


def resolve_query(
    query: Query, resolved: Sequence[tuple[SkillRef, int]]
) -> tuple[Query, list[int]]:
    """Rewrite ``query`` so refs that resolve to the same version become one component.

    ``resolved`` gives each of ``query.refs`` (in order) its version number. Returns the
    rewritten query (refs ``name@version``) and the distinct versions' positions in
    ``resolved`` (the operands to load, in component order).
    """
    pinned = {ref: SkillRef(ref.name, str(v)) for ref, v in resolved}
    order: list[int] = []
    seen: dict[SkillRef, int] = {}
    for i, (ref, _) in enumerate(resolved):
        if pinned[ref] not in seen:
            seen[pinned[ref]] = i
            order.append(i)

    def pin(node: QueryNode) -> QueryNode:
        if isinstance(node, SkillRef):
            return pinned[node]
        kind = QueryAnd if isinstance(node, QueryAnd) else QueryOr
        return kind(tuple(pin(child) for child in node.operands))

    tree = pin(query.tree)
    return Query(text=str(Query("", tree)), tree=tree), order


def _build_product(skills: Sequence[TrainedSkill], query: Query) -> ProductFSPA:
    acceptance = query.acceptance()
    size = math.prod(s.fspa.n_states for s in skills)
    return product([s.fspa for s in skills], acceptance, lazy=size > LAZY_LIMIT)


def product_summary(prod: ProductFSPA, query: Query, operands: Sequence[Operand]) -> dict[str, Any]:
    """The product automaton's figures a composition records (states, finals, trap, parts)."""
    states = range(prod.n_states)
    return {
        "n_components": len(prod.components),
        "n_states": prod.n_states,
        "lazy": prod.lazy,
        "n_final": sum(prod.is_final(q) for q in states),
        "has_trap": prod.trap is not None,
        "acceptance": str(prod.acceptance),
        "formula": str(query),
        "components": [
            {"skill": op.skill, "version": op.version, "n_states": c.n_states}
            for op, c in zip(operands, prod.components, strict=True)
        ],
    }


def product_dot(operands: Sequence[Operand], query: Query) -> str:
    """DOT of the product automaton of the operands under the query's acceptance."""
    skills = [skill_from_bundle(op.bundle) for op in operands]
    return _build_product(skills, query).to_dot()


def _exact_figures(
    skills: Sequence[TrainedSkill],
    critic: ComposedCritic,
    world_id: str,
    digests: Sequence[str],
) -> dict[str, Any] | None:
    """Exact composed-vs-optimal figures, and each skill's own, on a world with a model
    (``digests``: the skills' :func:`skill_digest`, under which their own reports are kept)."""
    if critic.product.lazy:
        return None
    model, horizon = world_model(world_id)
    if model is None:
        return None
    discount = skills[0].discount
    report, composed, optimal = exact_composition(model, critic, discount, horizon)
    per_skill = [
        own_report(s, d, model, discount, horizon) for s, d in zip(skills, digests, strict=True)
    ]
    agreement = float(np.mean(composed == optimal))
    return {"composed": report.to_dict(), "skills": per_skill, "policy_agreement": agreement}


def compose(
    operands: Sequence[Operand],
    query: Query,
    options: CompositionOptions,
    progress: ProgressFn | None = None,
) -> CompositionOutcome:
    """Run a composition; see the module docstring for the steps."""
    if options.temporal is not None:
        from skillbank.compose.temporal_service import compose_temporal  # noqa: PLC0415

        return compose_temporal(operands, options, progress)
    say = progress or (lambda fraction, message: None)
    start = time.perf_counter()
    mismatches = check_compatible(operands, options.accept_mismatched_rewards)
    if len(query.refs) != len(operands):
        raise ConfigError(f"the query names {len(query.refs)} skills, {len(operands)} given")
    say(0.02, "loading skills")
    skills = [skill_from_bundle(op.bundle) for op in operands]
    prod = _build_product(skills, query)
    say(0.1, f"product automaton: {prod.n_states} states{' (lazy)' if prod.lazy else ''}")
    critic = ComposedCritic([s.critic for s in skills], prod, options.method, options.alpha)
    world_id = skills[0].world_id
    record: dict[str, Any] = {"method": options.method, "options": options.to_dict()}
    if mismatches:
        record["mismatched_rewards"] = mismatches
    actor = None
    if critic.discrete:
        record["extraction"] = {"kind": "greedy"}
        if options.exact:
            say(0.3, "exact evaluation on the world's model")
            digests = [skill_digest(op.bundle) for op in operands]
            record["exact"] = _exact_figures(skills, critic, world_id, digests)
    else:
        space = skills[0].action_space
        gpi = options.gpi_config()
        teacher = GPIPolicy(critic, [s.actor for s in skills], space["low"], space["high"], gpi)
        if options.extraction == "gpi":
            record["extraction"] = {"kind": "gpi", **gpi.to_dict()}
        else:
            observations = np.concatenate([s.replay.obs for s in skills], axis=0)
            config = ExtractionConfig(
                updates=options.extraction_updates,
                objective=options.objective,
                seed=options.seed,
                distill_updates=options.distill_updates,
            )

            def extraction_progress(fraction: float, message: str) -> None:
                say(0.1 + 0.8 * fraction, message)

            actor, extraction = extract_actor(
                critic,
                observations,
                space["low"],
                space["high"],
                config,
                extraction_progress,
                teacher=teacher if options.distill_updates else None,
            )
            record["extraction"] = {"kind": "actor", **extraction.to_dict()}
    record["wall_time_s"] = time.perf_counter() - start
    say(0.95, "writing the policy bundle")
    policy = policy_bundle_bytes(
        formula=str(query),
        acceptance=prod.acceptance,
        method=options.method,
        alpha=options.alpha,
        world_id=world_id,
        action_space=skills[0].action_space,
        components=[
            PolicyComponent(op.skill, op.version, s.fspa, s.critic, s.actor)
            for op, s in zip(operands, skills, strict=True)
        ],
        actor=actor,
        gpi=gpi if not critic.discrete and options.extraction == "gpi" else None,
        record=record,
        observation_layout=skill_layout(skills[0]),
    )
    say(1.0, "done")
    return CompositionOutcome(
        product=product_summary(prod, query, operands),
        policy_zip=policy,
        policy_sha256=hashlib.sha256(policy).hexdigest(),
        record=record,
    )
