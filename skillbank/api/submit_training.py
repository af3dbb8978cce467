"""Submitting a training from a request: check everything, then enqueue; never train here.

:func:`submit_training` refuses, before anything is stored, a name a bundle could not carry, an
alias that cannot be set, a world this process does not know, a spec that does not parse over
it or whose automaton exceeds the registry's work limits, an unknown algorithm or config key
(with close matches), a budget outside ``1..SKILLBANK_MAX_TRAINING_STEPS``, a seed that is no
integer, seeds repeated or more than :data:`MAX_SEEDS` of them, and a composition to start
from that is unknown (404) or has not succeeded (422), or whose spec or world the request
contradicts (a fine-tuning trains for the composition's own spec, :func:`finetune_task`, with
tabular Q-learning or SAC); then it stores the training with its runs and jobs (one per seed)
in one transaction (:meth:`skillbank.registry.trainings.TrainingStore.create`).

The budget is the config's budget field (``n_updates`` of tabular Q-learning,
``max_iterations`` of value iteration, ``budget`` of the SB3 learners): given both ways they
must agree; given neither, the config's default is the budget (and bounded as well).
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from skillbank.api.submit import check_validation_options
from skillbank.bounds import MAX_DB_INT
from skillbank.budget import MAX_TRAINING_STEPS
from skillbank.compose.query import parse_query
from skillbank.errors import ConfigError, SpecNotCoveredError, WorkLimitError
from skillbank.registry import Registry, SkillVersion
from skillbank.registry.compositions import CompositionInfo, CompositionStore
from skillbank.registry.store import RESERVED_REFS
from skillbank.registry.trainings import TrainingInfo, TrainingStore
from skillbank.sim import get_world
from skillbank.skills.bundle.manifest import NAME_PATTERN
from skillbank.skills.config import budget_field, training_config
from skillbank.skills.skill import build_fspa

#: The algorithm of a training from scratch that names none (as ``skillbank train``'s).
DEFAULT_ALGORITHM = "tabular_q"
#: What fine-tuning trains (:func:`skillbank.compose.finetune.finetune`): tabular Q-learning
#: on worlds with an exact model (discrete skills), SAC otherwise; the default by the skills.
FINETUNE_ALGORITHMS = ("tabular_q", "sac")
MAX_LABEL = 128
#: The most seeds one training may run (each is a job of its own).
MAX_SEEDS = 64
_ALIAS = re.compile(r"^[A-Za-z][A-Za-z0-9_\-]{0,63}$")


@dataclass(frozen=True)
class TrainingRequest:
    """What a training asks for, as the request wrote it (None: not given)."""

    name: str
    world: str | None = None
    spec: str | None = None
    version_label: str = ""
    alias: str | None = None
    algorithm: str | None = None
    config: Mapping[str, Any] | None = None
    budget: int | None = None
    seed: int | None = None
    seeds: tuple[int, ...] | None = None
    from_composition: str | None = None
    validate: bool | Mapping[str, Any] | None = True


def _check_names(request: TrainingRequest) -> None:
    if not isinstance(request.name, str) or not re.match(NAME_PATTERN, request.name):
        raise ConfigError(
            f"name {request.name!r} is not a skill name: a letter, then letters, digits or _ "
            "(64 characters at most), e.g. reach_b",
            field="name",
        )
    if len(request.version_label) > MAX_LABEL:
        raise ConfigError(
            f"version_label has {len(request.version_label)} characters; at most {MAX_LABEL}",
            field="version_label",
        )
    alias = request.alias
    if alias is not None and (not _ALIAS.match(alias) or alias in RESERVED_REFS or alias.isdigit()):
        raise ConfigError(
            f"alias {alias!r} cannot be set: a letter, then letters, digits, _ or - (64 at "
            f"most), and not {', '.join(RESERVED_REFS)}",
            field="alias",
        )


def _check_int(value: Any, what: str, low: int, high: int) -> int:
    if not isinstance(value, int) or isinstance(value, bool):
        raise ConfigError(f"{what} must be an integer, got {value!r}", field=what)
    if not low <= value <= high:
        raise ConfigError(f"{what} must lie in {low}..{high}, got {value}", field=what)
    return value


def check_budget(registry: Registry, steps: Any, algorithm: str) -> int:
    """``steps``, the budget of a training of ``algorithm``, refused (:class:`WorkLimitError`,
    422) outside ``1..`` the registry's ``training_steps``."""
    if not isinstance(steps, int) or isinstance(steps, bool):
        raise ConfigError(f"budget must be an integer, got {steps!r}", field="budget")
    limit = registry.limits.training_steps
    if not 1 <= steps <= limit:
        raise WorkLimitError(
            f"a training's budget ({budget_field(algorithm)} of {algorithm}) must lie in "
            f"1..{limit}, got {steps} (setting SKILLBANK_MAX_TRAINING_STEPS)",
            resource="training_steps",
            size=steps,
            limit=limit,
            setting="SKILLBANK_MAX_TRAINING_STEPS",
        )
    return steps


def check_seeds(request: TrainingRequest) -> tuple[int, ...] | None:
    """The request's seeds (``seeds``, or ``seed`` alone), checked; None when it names none."""
    if request.seeds is not None and request.seed is not None:
        raise ConfigError("give seed or seeds, not both", field="seeds")
    if request.seeds is None:
        return None if request.seed is None else (_check_int(request.seed, "seed", 0, MAX_DB_INT),)
    seeds = tuple(_check_int(x, "seeds", 0, MAX_DB_INT) for x in request.seeds)
    if not 1 <= len(seeds) <= MAX_SEEDS:
        raise ConfigError(
            f"a training runs 1 to {MAX_SEEDS} seeds, not {len(seeds)}", field="seeds"
        )
    if len(set(seeds)) != len(seeds):
        raise ConfigError(f"seeds {list(seeds)} name a seed twice", field="seeds")
    return seeds


def _validation(validate: bool | Mapping[str, Any] | None) -> dict[str, Any] | None:
    if validate is None or validate is False:
        return None
    return check_validation_options({} if validate is True else validate)


@dataclass(frozen=True)
class FineTuneTask:
    """What a training from a composition trains for: the composition's spec and world."""

    composition: CompositionInfo
    spec: str
    world_id: str
    versions: tuple[SkillVersion, ...]

    @property
    def discrete(self) -> bool:
        """Whether the components act with discrete actions."""
        return all(v.action_space.get("type") == "discrete" for v in self.versions)


def _composition(registry: Registry, composition_id: str) -> CompositionInfo:
    composition = CompositionStore(registry).get(composition_id)  # 404 for an unknown id
    if composition.status != "succeeded":
        reason = f": {composition.error}" if composition.error else ""
        raise ConfigError(
            f"composition {composition_id} has {composition.status}{reason}; a training starts "
            "only from a composition that succeeded",
            composition_id=composition_id,
            status=composition.status,
        )
    return composition


def finetune_task(registry: Registry, composition_id: str) -> FineTuneTask:
    """The spec and world of a fine-tuning of ``composition_id``: its by-spec request's spec,
    else the spec its acceptance stands for (:func:`~skillbank.compose.finetune.composition_spec`),
    over its components' world. 404 for no such composition, 422 unless it succeeded."""
    # the fine-tuning module imports torch; a training from scratch does not need it
    from skillbank.compose.finetune import composition_spec  # noqa: PLC0415

    composition = _composition(registry, composition_id)
    versions = tuple(registry.get_version(op.skill, op.version) for op in composition.operands)
    if composition.by_spec is not None and isinstance(composition.by_spec.get("spec"), str):
        spec = str(composition.by_spec["spec"])
    else:
        specs = {f"{v.name}@{v.version}": v.spec for v in versions}
        spec = composition_spec(parse_query(composition.formula), specs)
    return FineTuneTask(composition, spec, versions[0].world_id, versions)


def _task(registry: Registry, request: TrainingRequest) -> tuple[str, str, FineTuneTask | None]:
    """(world, spec, fine-tuning task or None) of the request."""
    if request.from_composition is None:
        if request.world is None or request.spec is None:
            raise ConfigError("give the world and the spec to train for", field="spec")
        return request.world, request.spec, None
    task = finetune_task(registry, request.from_composition)
    if request.spec is not None and request.spec.strip() != task.spec:
        raise ConfigError(
            f"a training from composition {task.composition.id} trains for its spec "
            f"{task.spec!r}, not {request.spec!r}; leave spec out",
            field="spec",
        )
    if request.world is not None:
        world_id = get_world(request.world).id
        if world_id != task.world_id:
            raise ConfigError(
                f"composition {task.composition.id} is over world {task.world_id}, not "
                f"{world_id}; leave world out",
                field="world",
            )
    return task.world_id, task.spec, task


def _algorithm(request: TrainingRequest, task: FineTuneTask | None) -> str:
    if task is None:
        return request.algorithm or DEFAULT_ALGORITHM
    default = "tabular_q" if task.discrete else "sac"
    algorithm = request.algorithm or default
    if algorithm not in FINETUNE_ALGORITHMS:
        raise ConfigError(
            f"fine-tuning trains {' or '.join(FINETUNE_ALGORITHMS)}, not {algorithm!r} "
            f"({default} for composition {task.composition.id})",
            field="algorithm",
        )
    return algorithm


def submit_training(
    registry: Registry,
    request: TrainingRequest,
    *,
    written: Mapping[str, Any],
    created_by: str | None = None,
) -> TrainingInfo:
    """Check ``request`` whole, then queue its training (one run per seed: ``request.seeds``,
    or ``request.seed`` alone, or the config's).

    ``written`` is the request as its author wrote it, stored with the training and recorded
    in the lineage of the version it registers.
    """
    _check_names(request)
    seeds = check_seeds(request)
    validate = _validation(request.validate)
    world, spec, task = _task(registry, request)
    algorithm = _algorithm(request, task)
    if request.budget is not None:
        check_budget(registry, request.budget, algorithm)
    first = None if seeds is None else seeds[0]
    config = training_config(algorithm, request.config, request.budget, first)
    budget = check_budget(registry, config.steps, config.algorithm)
    seed = _check_int(config.to_dict()["seed"], "seed", 0, MAX_DB_INT)
    seeds = (seed,) if seeds is None else seeds
    with registry.admission_budget():
        world_id, _, _ = build_fspa(world, spec)
    return TrainingStore(registry.db).create(
        name=request.name,
        world_id=world_id,
        spec_text=spec,
        algorithm=config.algorithm,
        config=config.to_dict(),
        budget=budget,
        seeds=list(seeds),
        request=dict(written),
        version_label=request.version_label,
        alias=request.alias,
        from_composition_id=None if task is None else task.composition.id,
        validate=validate,
        created_by=created_by,
    )


#: The seeds a training request made for a missing piece asks for.
REQUEST_SEEDS = (0, 1, 2, 3)
_WORDS = {"&": "and", "|": "or", "!": "not", "->": "then"}


def skill_name_for(spec: str) -> str:
    """A skill name made from a spec's text (``F r & F g`` -> ``f_r_and_f_g``), at most 64
    characters (a long one ends with 8 hex digits of the spec's sha256, so that two specs
    differing past the cut get two names)."""
    text = spec
    for symbol, word in _WORDS.items():
        text = text.replace(symbol, f" {word} ")
    name = re.sub(r"[^a-z0-9]+", "_", text.lower()).strip("_") or "skill"
    if not name[0].isalpha():
        name = f"s_{name}"
    if len(name) > 64:
        digest = hashlib.sha256(spec.encode()).hexdigest()[:8]
        name = f"{name[:55].rstrip('_')}_{digest}"
    return name


def training_request_for(piece_spec: str, world_id: str) -> dict[str, Any]:
    """A ``POST /api/v1/trainings`` body that trains a skill for ``piece_spec`` on
    ``world_id``: the piece a composition by spec lacks. Tabular Q-learning on a world with
    an exact model, SAC otherwise, with its config's default budget bounded by the default
    ``SKILLBANK_MAX_TRAINING_STEPS``, over :data:`REQUEST_SEEDS` (the best by validation
    registered); nothing is trained until it is posted. :class:`~skillbank.errors.WorldError`
    for an unknown world."""
    world = get_world(world_id)
    algorithm = "tabular_q" if world.capabilities()["exact_model"] else "sac"
    steps = min(training_config(algorithm, None, None, None).steps, MAX_TRAINING_STEPS)
    return {
        "world": world.id,
        "spec": piece_spec,
        "name": skill_name_for(piece_spec),
        "algorithm": algorithm,
        "budget": steps,
        "seeds": list(REQUEST_SEEDS),
        "validate": True,
    }


def with_training_requests(error: SpecNotCoveredError, world: str) -> SpecNotCoveredError:
    """``error`` with, beside each missing piece of its ``uncovered`` list, the
    :func:`training_request_for` it (``training_request``): a body to POST to
    ``/api/v1/trainings`` as it is. Nothing is trained unless it is posted."""
    for piece in error.details.get("uncovered", []):
        if isinstance(piece, dict) and isinstance(piece.get("formula"), str):
            piece["training_request"] = training_request_for(piece["formula"], world)
    return error
