"""The end of a training run: its candidate stored, and the best seed registered.

A run that finished training stores its candidate (:func:`store_candidate`): the bundle of the
skill it trained as its ``candidate`` checkpoint, and its figures as the run's result: its
training record and, when the training has several seeds, its validation on the training's
validation options (the same episodes and seeds for every candidate; the default options when
the request asked for no validation of the version). The run whose candidate completes the set
chooses (:func:`~skillbank.registry.training_runs.best_run`) and registers the best candidate
(:func:`register_best`): its version's lineage names every seed's figures and the seed chosen,
and the version, the training's success, its alias, its validation and the release of the
checkpoints commit in the one registering transaction.
"""

from __future__ import annotations

import dataclasses
import logging
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from sqlalchemy.orm import Session

from skillbank.compose.package import skill_policy_bytes
from skillbank.compose.validate import ValidationOptions, validate_policy
from skillbank.registry.checkpoints import CheckpointStore
from skillbank.registry.store import Origin
from skillbank.registry.training_runs import RunStore, best_run
from skillbank.registry.trainings import TrainingInfo, TrainingRunInfo, TrainingStore
from skillbank.skills.bundle import save_bundle
from skillbank.skills.skill import TrainedSkill, to_bundle
from skillbank.workers.handlers import JobAborted, JobContext, Result, json_safe

logger = logging.getLogger(__name__)

__all__ = ["register_best", "selection_options", "store_candidate"]

#: The job's progress once the run has trained, and once its candidate is validated.
TRAINED, VALIDATED = 0.9, 0.97


def selection_options(ctx: JobContext, training: TrainingInfo) -> ValidationOptions | None:
    """The validation every candidate of ``training`` gets: None for a single seed (nothing
    to choose between), else the training's validation options or the defaults."""
    if len(training.seeds) < 2:
        return None
    validate = ctx.job.payload.get("validate")
    options = dict(validate) if isinstance(validate, Mapping) else {}
    return ValidationOptions.from_dict(options)


def _bundle_bytes(skill: TrainedSkill, training: TrainingInfo) -> tuple[Any, bytes]:
    bundle = to_bundle(skill, training.name, training.version_label)
    with tempfile.TemporaryDirectory(prefix="skillbank-training-") as tmp:
        path = Path(tmp) / "bundle.zip"
        save_bundle(bundle, path)
        return bundle, path.read_bytes()


def _validate(ctx: JobContext, bundle: Any, options: ValidationOptions) -> dict[str, Any]:
    def progress(fraction: float, message: str = "") -> None:
        ctx.progress(TRAINED + (VALIDATED - TRAINED) * fraction, f"validating: {message}")

    report = validate_policy(skill_policy_bytes(bundle), options, progress=progress)
    return {
        "episodes": report.episodes,
        "successes": report.successes,
        "success_rate": report.success_rate,
        "ci_low": report.ci_low,
        "ci_high": report.ci_high,
        "options": dataclasses.asdict(options),
    }


def store_candidate(
    ctx: JobContext,
    training: TrainingInfo,
    run: TrainingRunInfo,
    trained: Any,
    resumed_from: int | None,
    checkpoints_saved: int = 0,
) -> bool:
    """Store run ``run``'s candidate (``trained``: a
    :class:`~skillbank.workers.training_job.Trained`) and its figures (with the step its
    attempt resumed from and the checkpoints it saved); whether every run now has its
    candidate (the caller then registers the best)."""
    skill = dataclasses.replace(trained.skill, lineage=dict(trained.manifest_lineage))
    bundle, data = _bundle_bytes(skill, training)
    options = selection_options(ctx, training)
    selection = None if options is None else _validate(ctx, bundle, options)
    ctx.check()
    saved = CheckpointStore(ctx.registry.blobs).save(
        run.id,
        "candidate",
        data,
        step=int(skill.record.budget),
        attempt=run.attempts,
        job_id=ctx.job.id,
        worker_id=ctx.worker_id,
    )
    result: dict[str, Any] = {
        "record": skill.record.to_dict(),
        "selection": selection,
        "lineage": dict(trained.lineage),
        "finetuned_from": trained.finetuned_from,
        "candidate_sha256": None if saved is None else saved.sha256,
        "resumed_from": resumed_from,
        "checkpoints_saved": int(checkpoints_saved),
    }
    if trained.report is not None:
        result["report"] = dict(trained.report)
    complete = None
    if saved is not None:
        complete = RunStore(ctx.registry.db).store_candidate(
            training.id, run.id, ctx.worker_id, json_safe(result)
        )
    if complete is None:
        ctx.lost.set()
        ctx.check()
    return bool(complete)


def _figures(run: TrainingRunInfo) -> dict[str, Any]:
    result = run.result or {}
    record = result.get("record") or {}
    return {
        "seed": run.seed,
        "node_id": run.node_id,
        "attempts": run.attempts,
        "steps_done": run.steps_done,
        "eval_success_rate": record.get("eval_success_rate"),
        "wall_time_s": record.get("wall_time_s"),
        "validation": result.get("selection"),
        "resumed_from": result.get("resumed_from"),
    }


def register_best(
    ctx: JobContext, store: TrainingStore, training: TrainingInfo, run_id: str
) -> Result:
    """Register the best candidate of ``training`` (every run has one); the version."""
    final = store.get(training.id)
    best = best_run(final.runs)
    candidate = CheckpointStore(ctx.registry.blobs).latest(best.id, "candidate")
    if candidate is None or best.result is None:
        raise JobAborted(f"training {training.id}: the candidate of seed {best.seed} is gone")
    data = CheckpointStore(ctx.registry.blobs).read(candidate)
    lineage = {
        **dict(best.result.get("lineage") or {}),
        "selected_seed": best.seed,
        "seeds": [_figures(r) for r in final.runs],
    }
    validate = ctx.job.payload.get("validate")
    options = dict(validate) if isinstance(validate, Mapping) else None

    def then(s: Session, version_id: int) -> None:
        done = store.succeed_in(
            s,
            version_id,
            training_id=training.id,
            run_id=run_id,
            worker_id=ctx.worker_id,
            result={},
            validate=options,
            best_run_id=best.id,
        )
        if not done:
            raise JobAborted(f"training {training.id} was cancelled before its skill was stored")

    finetuned = best.result.get("finetuned_from")
    origin = Origin(
        lineage=json_safe(lineage),
        finetuned_from=finetuned if isinstance(finetuned, str) else None,
        then=then,
    )
    ctx.check()
    registration = ctx.registry.register_bundle_outcome(data, training.created_by, origin=origin)
    if not registration.created:  # the same bundle was a version already: it is the outcome
        with ctx.registry.db.session(write=True) as s:
            then(s, registration.version.id)
    after = store.get(training.id)
    version = registration.version
    logger.info(
        "training %s registered %s v%d (seed %d of %d)",
        training.id,
        version.name,
        version.version,
        best.seed,
        len(final.runs),
    )
    return {
        "training_id": training.id,
        "run_id": run_id,
        "version_id": version.id,
        "skill": version.name,
        "version": version.version,
        "selected_seed": best.seed,
        "validation_id": after.validation_id,
        "steps_done": max((r.steps_done for r in after.runs if r.id == run_id), default=0),
    }
