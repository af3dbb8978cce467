"""The ``skill_exact`` job: a registered skill's own exact figures, computed before any
composition asks for them.

Payload: ``{"skill": ..., "version": ...}``, queued by a registration on a world with a known
model (:meth:`skillbank.registry.Registry.register_outcome`). The figures are kept in this
process by the skill's digest (:mod:`skillbank.compose.skill_reports`), where the compositions
this process runs find them; the job's result holds them too. Nothing depends on the job: a
composition that finds no figures kept (the job failed, or ran in another process) computes
them itself.
"""

from __future__ import annotations

import logging
from typing import Any

from skillbank.compose.skill_reports import precompute_own_report
from skillbank.errors import ConfigError
from skillbank.workers.composition_job import load_operand_bundle
from skillbank.workers.handlers import Handler, JobContext, Result, json_safe

logger = logging.getLogger(__name__)

#: The job kind (:data:`skillbank.registry.SKILL_EXACT_JOB`, named where registration queues it).
KIND = "skill_exact"


def _pinned(ctx: JobContext) -> tuple[str, int]:
    skill, version = ctx.job.payload.get("skill"), ctx.job.payload.get("version")
    if not isinstance(skill, str) or not isinstance(version, int):
        raise ConfigError(f"job {ctx.job.id} names no skill version")
    return skill, version


def run_skill_exact(ctx: JobContext) -> Result:
    """Compute and keep the skill version's own exact figures; them (and its digest) as the
    job's result, or why there are none."""
    skill, version = _pinned(ctx)
    ctx.progress(0.0, f"loading {skill}@{version}")
    bundle = load_operand_bundle(ctx.registry, skill, version, replay_data=False)
    ctx.progress(0.2, "exact evaluation on the world's model")
    figures = precompute_own_report(bundle)
    result: dict[str, Any] = {"skill": skill, "version": version}
    if figures is None:
        result["skipped"] = "no exact model of the world, or no greedy critic"
    else:
        result.update(json_safe(figures))
    logger.info("%s@%d: own exact figures %s", skill, version, "kept" if figures else "none")
    return result


SKILL_EXACT_HANDLER = Handler(run=run_skill_exact)
