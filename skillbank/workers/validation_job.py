"""The ``validation`` job: roll a composed policy or a skill out in its world, store the report.

Payload: ``{"validation_id": ...}``. A composition is validated through its stored policy
zip; a skill version through the policy bundle of that skill alone
(:func:`skillbank.compose.package.skill_policy_bytes`: its own actor, or the greedy policy of
its critic), so both are run by the same code a downloaded policy runs on.
"""

from __future__ import annotations

import logging
from typing import Any

from skillbank.compose.package import skill_policy_bytes
from skillbank.compose.validate import ValidationOptions, validate_policy
from skillbank.errors import ConfigError
from skillbank.registry import Registry
from skillbank.registry.compositions import CompositionStore
from skillbank.registry.validations import ValidationInfo, ValidationStore
from skillbank.workers.composition_job import load_operand_bundle
from skillbank.workers.handlers import Handler, JobContext, Result, json_safe

logger = logging.getLogger(__name__)


def _policy(registry: Registry, validation: ValidationInfo) -> bytes:
    if validation.composition_id is not None:
        return CompositionStore(registry).policy_bytes(validation.composition_id)
    if validation.skill is None or validation.version is None:
        raise ConfigError(f"validation {validation.id} names neither composition nor skill")
    bundle = load_operand_bundle(registry, validation.skill, validation.version)
    return skill_policy_bytes(bundle, validation.version)


def _validation_id(ctx: JobContext) -> str:
    value = ctx.job.payload.get("validation_id")
    if not isinstance(value, str):
        raise ConfigError(f"job {ctx.job.id} names no validation")
    return value


def run_validation(ctx: JobContext) -> Result:
    """Run the validation named by the job's payload; the headline figures as its result."""
    store = ValidationStore(ctx.registry.db)
    validation = store.get(_validation_id(ctx))
    options = ValidationOptions.from_dict(dict(validation.options))
    ctx.progress(0.0, "loading the policy")
    policy = _policy(ctx.registry, validation)
    report = validate_policy(policy, options, progress=ctx.progress)
    store.record(validation.id, json_safe(report.to_dict()), report.passed)
    result: dict[str, Any] = {
        "validation_id": validation.id,
        "episodes": report.episodes,
        "success_rate": report.success_rate,
        "ci_low": report.ci_low,
        "ci_high": report.ci_high,
        "passed": report.passed,
    }
    logger.info("validation %s: %d/%d", validation.id, report.successes, report.episodes)
    return result


VALIDATION_HANDLER = Handler(run=run_validation)
