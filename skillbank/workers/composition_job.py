"""The ``composition`` job: compose the stored operands, store the policy and the results.

Payload: ``{"composition_id": ..., "validate": {...} | None}``. The operand bundles are read
from the registry's blobs (``Registry.bundle_files``, verified again by ``load_bundle``; the
replay buffers are read only when the extraction trains an actor on them), the
composition runs with its progress written to the job, and the policy zip is stored as a
blob referenced by the composition. With ``validate``, a validation job of the new policy is
queued once it is stored.
"""

from __future__ import annotations

import logging
from typing import Any

from skillbank.compose.query import parse_query
from skillbank.compose.service import CompositionOptions, Operand, compose
from skillbank.errors import ConfigError
from skillbank.registry import Registry, SkillVersion
from skillbank.registry.compositions import CompositionStore, OperandInfo
from skillbank.registry.jobs import JobInfo
from skillbank.registry.validations import ValidationStore
from skillbank.skills.bundle import SkillBundle, load_bundle
from skillbank.workers.handlers import Handler, JobContext, Result, json_safe

logger = logging.getLogger(__name__)

#: Fractions of the job's progress spent loading bundles, composing, storing.
_LOADED, _COMPOSED = 0.1, 0.95


def load_operand_bundle(
    registry: Registry, skill: str, version: int, *, replay_data: bool = True
) -> SkillBundle:
    """The bundle of a pinned version, read from the registry's blobs and verified.

    With ``replay_data=False`` the replay buffer is not read (see
    :func:`~skillbank.skills.bundle.load_bundle`): for a composition that does not use it.
    Admission checked it whole; whoever reads it later (actor extraction, a download) reads it
    against its hash.
    """
    return load_version_bundle(registry, registry.get_version(skill, version), replay_data)


def load_version_bundle(
    registry: Registry, stored: SkillVersion, replay_data: bool = True
) -> SkillBundle:
    """:func:`load_operand_bundle` of a version already read."""
    return load_bundle(
        registry.bundle_files(stored), replay_data=replay_data, check_replay=replay_data
    )


def _operands(
    ctx: JobContext, operands: tuple[OperandInfo, ...], replay_data: bool
) -> list[Operand]:
    loaded = []
    for i, op in enumerate(operands):
        ctx.progress(_LOADED * i / len(operands), f"loading {op.skill}@{op.version}")
        bundle = load_operand_bundle(ctx.registry, op.skill, op.version, replay_data=replay_data)
        loaded.append(Operand(op.skill, op.version, bundle))
    return loaded


def _composition_id(job: JobInfo) -> str:
    value = job.payload.get("composition_id")
    if not isinstance(value, str):
        raise ConfigError(f"job {job.id} names no composition")
    return value


def run_composition(ctx: JobContext) -> Result:
    """Run the composition named by the job's payload; its summary as the job's result."""
    store = CompositionStore(ctx.registry)
    composition = store.get(_composition_id(ctx.job))
    store.set_status(composition.id, "running")
    query = parse_query(composition.formula)
    options = CompositionOptions.from_dict(dict(composition.options))
    # only an actor trained on the skills' replay observations reads their replay buffers
    operands = _operands(ctx, composition.operands, replay_data=options.extraction == "actor")

    def progress(fraction: float, message: str) -> None:
        ctx.progress(_LOADED + (_COMPOSED - _LOADED) * fraction, message)

    outcome = compose(operands, query, options, progress)
    ctx.progress(_COMPOSED, "storing the policy")
    policy = store.record_success(
        composition.id,
        product=json_safe(outcome.product),
        record=json_safe(outcome.record),
        policy_zip=outcome.policy_zip,
    )
    result: dict[str, Any] = {
        "composition_id": composition.id,
        "policy_sha256": policy.sha256,
        "policy_size": policy.size,
        "n_states": outcome.product.get("n_states"),
    }
    validate = ctx.job.payload.get("validate")
    if isinstance(validate, dict):
        validation = ValidationStore(ctx.registry.db).create(
            options=validate, composition_id=composition.id, created_by=composition.created_by
        )
        result["validation_id"] = validation.id
    logger.info("composition %s succeeded (%s)", composition.id, composition.formula)
    return result


def composition_failed(registry: Registry, job: JobInfo, error: str) -> None:
    """Record the failure (with its reason) on the composition."""
    CompositionStore(registry).set_status(_composition_id(job), "failed", error)


COMPOSITION_HANDLER = Handler(run=run_composition, on_failure=composition_failed)
