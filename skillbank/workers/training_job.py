"""The ``training`` job: train one seed of a training; the last seed registers the best.

From scratch it trains with :func:`~skillbank.skills.skill.train_skill`; from a composition
(``from_composition``) it fine-tunes the composition into a skill of the composition's own spec
(:func:`skillbank.compose.finetune.finetune`, its components' bundles read with their replay),
and the version records the composition (``finetuned_from``) and the exact component versions.

Payload: ``{"training_id": ..., "run_id": ..., "validate": {...} | None}``. The run trains with
the training's stored config (its seed the run's), reports its progress to the job (so that
heartbeats, the deadline ``SKILLBANK_TRAINING_SECONDS`` of each attempt and a cancel reach the
trainer: the :class:`JobAborted` or :class:`~skillbank.errors.WorkLimitError` the report raises
stops the training where it is) and to the run's row (steps done, the curve, the evaluated
success), and saves the trainer's state every ``SKILLBANK_CHECKPOINT_STEPS`` steps
(:mod:`skillbank.workers.training_checkpoints`). It then stores its candidate, and the run that
completes the training's set registers the best seed
(:mod:`skillbank.workers.training_seeds`): the version, the training's success, its alias and
the version's validation (``validate``) are stored in one registering transaction
(:meth:`TrainingStore.succeed_in`): a training cancelled meanwhile rolls the registration
back, and nothing is half-stored.

A run whose worker is lost (a killed process, a dead Ray node) is queued again while it has
attempts left (``SKILLBANK_TRAINING_ATTEMPTS``, :func:`training_resumes`) and resumes from its
last checkpoint; a run that stored its candidate before it was lost goes straight to the
choice. A failed job fails its training with the reason (:func:`training_failed`) and stops
its other seeds; a cancelled one leaves it cancelled.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Mapping
from typing import Any

from skillbank.compose.query import parse_query
from skillbank.compose.service import CompositionOptions, Operand
from skillbank.errors import ConfigError
from skillbank.registry import Registry, SkillVersion
from skillbank.registry.compositions import CompositionInfo, CompositionStore
from skillbank.registry.jobs import JobInfo
from skillbank.registry.training_runs import RunStore
from skillbank.registry.trainings import CurvePoint, TrainingInfo, TrainingRunInfo, TrainingStore
from skillbank.skills.config import TrainingConfig, config_from_dict
from skillbank.skills.record import TrainingProgress
from skillbank.skills.skill import TrainedSkill, train_skill
from skillbank.workers.composition_job import load_version_bundle
from skillbank.workers.handlers import Handler, JobAborted, JobContext, Result, json_safe
from skillbank.workers.identity import node_name
from skillbank.workers.training_checkpoints import StoredCheckpoints
from skillbank.workers.training_seeds import TRAINED, VALIDATED, register_best, store_candidate

logger = logging.getLogger(__name__)


class ProgressReporter:
    """The trainer's progress hook: the job's progress and the run's steps and curve.

    The job's report comes first: it raises :class:`JobAborted` once the job is no longer this
    worker's (cancelled, or recovered as lost) and past the job's deadline, before anything
    is written to the run.
    """

    def __init__(self, ctx: JobContext, store: TrainingStore, run_id: str) -> None:
        self.ctx = ctx
        self.store = store
        self.run_id = run_id
        self.last: TrainingProgress | None = None

    def __call__(self, report: TrainingProgress) -> None:
        """Record ``report`` (the trainer calls this)."""
        self.last = report
        done = min(report.step / max(report.total, 1), 1.0)
        message = f"training: step {report.step} of {report.total}"
        self.ctx.progress(TRAINED * done, message)
        point = CurvePoint(int(report.step), report.success_rate, report.mean_return)
        written = self.store.record_progress(
            self.run_id,
            self.ctx.worker_id,
            steps_done=int(report.step),
            points=[point],
            latest_success=report.success_rate,
        )
        if not written:
            self.ctx.lost.set()
            self.ctx.check()


def _ids(job: JobInfo) -> tuple[str, str]:
    training_id, run_id = job.payload.get("training_id"), job.payload.get("run_id")
    if not isinstance(training_id, str) or not isinstance(run_id, str):
        raise ConfigError(f"job {job.id} names no training run")
    return training_id, run_id


def run_config(training: TrainingInfo, run: TrainingRunInfo) -> TrainingConfig:
    """The config run ``run`` trains with: the training's, with the run's seed."""
    return config_from_dict({**dict(training.config), "seed": run.seed})


def scratch_lineage(
    training: TrainingInfo, config: TrainingConfig, seed: int
) -> tuple[dict[str, Any], dict[str, Any]]:
    """(the version's lineage, the bundle manifest's) of a training from scratch."""
    facts = {
        "training_id": training.id,
        "request": dict(training.request),
        "config": config.to_dict(),
        "seed": seed,
    }
    return {"method": "train", **facts}, {"method": "train", "parents": [], "details": facts}


@dataclasses.dataclass(frozen=True)
class Trained:
    """What a run trained, and where it came from."""

    skill: TrainedSkill
    lineage: Mapping[str, Any]
    manifest_lineage: Mapping[str, Any]
    finetuned_from: str | None = None
    report: Mapping[str, Any] | None = None


def _components(registry: Registry, composition: CompositionInfo) -> list[SkillVersion]:
    return [registry.get_version(op.skill, op.version) for op in composition.operands]


def finetune_lineage(
    training: TrainingInfo,
    composition: CompositionInfo,
    components: list[SkillVersion],
    config: TrainingConfig,
    seed: int,
    report: Mapping[str, Any],
) -> tuple[dict[str, Any], dict[str, Any]]:
    """(the version's lineage, the bundle manifest's) of a fine-tuning of ``composition``."""
    facts = {
        "training_id": training.id,
        "composition": composition.id,
        "formula": composition.formula,
        "composition_method": composition.method,
        "components": [
            {
                "name": v.name,
                "version": v.version,
                "fingerprint": v.fingerprint,
                "bundle_sha256": v.bundle_sha256,
            }
            for v in components
        ],
        "budget": training.budget,
        "request": dict(training.request),
        "config": config.to_dict(),
        "seed": seed,
        "report": dict(report),
    }
    parents = [
        {
            "name": v.name,
            "version": v.version,
            "role": "component",
            "bundle_sha256": v.bundle_sha256,
        }
        for v in components
    ]
    return {"method": "fine_tune", **facts}, {
        "method": "fine_tune",
        "parents": parents,
        "details": facts,
    }


def _finetune(
    ctx: JobContext,
    training: TrainingInfo,
    run: TrainingRunInfo,
    hook: ProgressReporter,
    checkpoints: StoredCheckpoints | None = None,
) -> Trained:
    # the fine-tuning module loads with the job (torch, the composition's machinery)
    from skillbank.compose.finetune import WarmStart, finetune  # noqa: PLC0415

    composition_id = str(training.from_composition_id)
    composition = CompositionStore(ctx.registry).get(composition_id)
    components = _components(ctx.registry, composition)
    operands = []
    for v in components:
        ctx.progress(0.0, f"loading {v.name}@{v.version}")
        bundle = load_version_bundle(ctx.registry, v, replay_data=True)
        operands.append(Operand(v.name, v.version, bundle))
    config = run_config(training, run)
    outcome = finetune(
        operands,
        parse_query(composition.formula),
        CompositionOptions.from_dict(dict(composition.options)),
        config,
        spec_text=training.spec,
        warm=WarmStart(),
        progress=hook,
        saver=checkpoints,
    )
    record = outcome.skill.record
    if hook.last is None or hook.last.success_rate is None:  # the run's evaluated success
        hook(
            TrainingProgress(
                record.budget, config.steps, record.eval_mean_return, record.eval_success_rate
            )
        )
    report = json_safe(outcome.report)
    lineage, manifest = finetune_lineage(
        training, composition, components, config, run.seed, report
    )
    return Trained(outcome.skill, lineage, manifest, finetuned_from=composition_id, report=report)


def _train(
    ctx: JobContext,
    training: TrainingInfo,
    run: TrainingRunInfo,
    hook: ProgressReporter,
    checkpoints: StoredCheckpoints | None = None,
) -> Trained:
    if training.from_composition_id is not None:
        return _finetune(ctx, training, run, hook, checkpoints)
    config = run_config(training, run)
    if checkpoints is None:
        skill = train_skill(training.world_id, training.spec, config, progress=hook)
    else:
        skill = train_skill(
            training.world_id, training.spec, config, progress=hook, checkpoints=checkpoints
        )
    lineage, manifest = scratch_lineage(training, config, run.seed)
    return Trained(skill, lineage, manifest)


def run_training(ctx: JobContext) -> Result:
    """Run the training run named by the job's payload: train (resuming from its checkpoint),
    store its candidate, and register the best seed when it is the last; the outcome."""
    training_id, run_id = _ids(ctx.job)
    store = TrainingStore(ctx.registry.db)
    training = store.get(training_id)
    run = store.start_run(training_id, run_id, ctx.worker_id, node_name())
    try:
        if run.result is None:
            ctx.progress(0.0, "training")
            every = ctx.registry.limits.checkpoint_steps
            checkpoints = StoredCheckpoints(ctx, run, every)
            hook = ProgressReporter(ctx, store, run_id)
            trained = _train(ctx, training, run, hook, checkpoints)
            ctx.progress(TRAINED, "storing the candidate")
            complete = store_candidate(
                ctx, training, run, trained, checkpoints.resumed_from, checkpoints.saved
            )
        else:  # stored before its worker was lost
            complete = all(r.result is not None for r in store.get(training_id).runs)
        if not complete:
            RunStore(ctx.registry.db).end_attempt(run_id, ctx.worker_id, "trained")
            return {"training_id": training_id, "run_id": run_id, "waiting_for_seeds": True}
        ctx.progress(VALIDATED, "registering the best seed")
        outcome = register_best(ctx, store, training, run_id)
        RunStore(ctx.registry.db).end_attempt(run_id, ctx.worker_id, "registered")
        return outcome
    except JobAborted:
        if ctx.store.get(ctx.job.id).status == "cancelled":
            store.mark_cancelled(training_id)  # a job cancelled by itself cancels its training
        raise


def training_resumes(registry: Registry, job: JobInfo, reason: str) -> bool:
    """Whether a training job whose worker was lost is queued again: its training is still
    live and its run has attempts left (``SKILLBANK_TRAINING_ATTEMPTS``); its attempt is
    marked lost either way."""
    runs = RunStore(registry.db)
    runs.note_lost(job.id, reason)
    attempts = runs.attempts(job.id)
    if attempts is None:
        return False
    training_id, _ = _ids(job)
    if TrainingStore(registry.db).get(training_id).done:
        return False
    return attempts < registry.limits.training_attempts


def training_failed(registry: Registry, job: JobInfo, error: str) -> None:
    """Record the failure (with its reason) on the training."""
    training_id, _ = _ids(job)
    TrainingStore(registry.db).fail(training_id, error)


TRAINING_HANDLER = Handler(
    run=run_training,
    on_failure=training_failed,
    seconds="training_seconds",
    resume=training_resumes,
)
