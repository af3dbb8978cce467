"""Trainings: queue one (POST), follow it, list them, cancel one.

``POST /trainings`` only checks and enqueues
(:func:`skillbank.api.submit_training.submit_training`): ``202`` with the training and its
``Location``. Every bad input is refused before anything is
stored: ``422`` naming what is wrong (name, world, spec, algorithm or config key, budget
beyond ``SKILLBANK_MAX_TRAINING_STEPS``, a composition that has not succeeded), ``404`` for an
unknown composition. ``POST /trainings/{id}/cancel`` answers ``202`` when it cancelled a queued
or running training, ``200`` for one cancelled before, ``409`` for one that finished.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Body, Path, Query, Request, Response

from skillbank.api.deps import ReadAccess, RegistryDep, WriteAccess, principal
from skillbank.api.errors import error_responses
from skillbank.api.executor import wake_executor
from skillbank.api.schemas import ID_PATTERN, TrainingCreate, TrainingPage, TrainingRead
from skillbank.registry.trainings import TrainingStore

router = APIRouter(tags=["trainings"])

TrainingPath = Annotated[str, Path(pattern=ID_PATTERN, description="A training id")]


@router.post(
    "/trainings",
    status_code=202,
    response_model=TrainingRead,
    responses=error_responses(401, 403, 404, 422),
)
def create_training(
    body: Annotated[TrainingCreate, Body()],
    request: Request,
    response: Response,
    registry: RegistryDep,
    token: WriteAccess,
) -> TrainingRead:
    """Queue the training of a skill for ``spec`` on ``world`` (or fine-tuned from a
    succeeded composition); the new version is registered as ``name`` when it is done."""
    # imported on first use: checking specs and configs imports torch and the worlds
    from skillbank.api.submit_training import TrainingRequest, submit_training  # noqa: PLC0415

    training = submit_training(
        registry,
        TrainingRequest(
            name=body.name,
            world=body.world,
            spec=body.spec,
            version_label=body.version_label,
            alias=body.alias,
            algorithm=body.algorithm,
            config=body.config,
            budget=body.budget,
            seed=body.seed,
            seeds=None if body.seeds is None else tuple(body.seeds),
            from_composition=body.from_composition,
            validate=body.validate_,
        ),
        written=body.model_dump(mode="json", exclude_unset=True, by_alias=True),
        created_by=principal(token),
    )
    wake_executor(request)
    response.headers["Location"] = f"{request.url.path}/{training.id}"
    return TrainingRead.of(training)


@router.get("/trainings", response_model=TrainingPage, responses=error_responses(401, 403, 422))
def list_trainings(
    registry: RegistryDep,
    _token: ReadAccess,
    offset: Annotated[int, Query(ge=0, le=1_000_000)] = 0,
    limit: Annotated[int, Query(ge=1, le=200)] = 50,
) -> TrainingPage:
    """Trainings, newest first."""
    items, count = TrainingStore(registry.db).list(offset=offset, limit=limit)
    return TrainingPage(data=[TrainingRead.of(t) for t in items], count=count)


@router.get(
    "/trainings/{training_id}",
    response_model=TrainingRead,
    responses=error_responses(401, 403, 404, 422),
)
def get_training(
    training_id: TrainingPath, registry: RegistryDep, _token: ReadAccess
) -> TrainingRead:
    """Status, request and config, runs (steps done, latest success, curve), the version it
    registered and its validation, or why it stopped."""
    return TrainingRead.of(TrainingStore(registry.db).get(training_id))


@router.post(
    "/trainings/{training_id}/cancel",
    status_code=202,
    response_model=TrainingRead,
    responses={
        200: {"model": TrainingRead, "description": "The training was cancelled before"},
        **error_responses(401, 403, 404, 409, 422),
    },
)
def cancel_training(
    training_id: TrainingPath, response: Response, registry: RegistryDep, token: WriteAccess
) -> TrainingRead:
    """Cancel a queued or running training: its job stops at its next progress report and
    nothing it trained is stored. 409 once it succeeded or failed."""
    training, cancelled = TrainingStore(registry.db).cancel(training_id, principal(token))
    response.status_code = 202 if cancelled else 200
    return TrainingRead.of(training)
