"""The runs of a training as its seeds finish: of the candidates stored, exactly the last sees
the set complete; a worker that lost its job stores nothing; the best seed is a function of
the figures; a resumed run's curve goes back to its checkpoint; checkpoints are guarded."""

from __future__ import annotations

import dataclasses
import hashlib
from typing import Any

from skillbank.registry.checkpoints import CheckpointStore
from skillbank.registry.jobs import JobStore
from skillbank.registry.training_runs import RunStore, best_run
from skillbank.registry.trainings import CurvePoint, TrainingInfo, TrainingStore


def queue(registry: Any, seeds: list[int]) -> TrainingInfo:
    return TrainingStore(registry.db).create(
        name="reach_b",
        world_id="skillbank/GridWorld-v0",
        spec_text="F b",
        algorithm="value_iteration",
        config={"algorithm": "value_iteration"},
        budget=10,
        seeds=seeds,
        request={},
    )


def start_all(registry: Any, training: TrainingInfo) -> dict[str, str]:
    """Claim and start every run's job; run id -> its worker."""
    workers = {}
    for i in range(len(training.runs)):
        worker = f"w{i}"
        job = JobStore(registry.db).claim(worker)
        assert job is not None
        owned = next(r for r in training.runs if r.job.id == job.id)
        TrainingStore(registry.db).start_run(training.id, owned.id, worker, f"node-{i}")
        workers[owned.id] = worker
    return workers


def test_exactly_the_last_candidate_completes_the_set(registry: Any) -> None:
    training = queue(registry, [0, 1, 2])
    workers = start_all(registry, training)
    runs = RunStore(registry.db)
    ids = [r.id for r in training.runs]
    assert runs.store_candidate(training.id, ids[0], "nobody", {"x": 1}) is None
    seen = [runs.store_candidate(training.id, i, workers[i], {"seed_of": i}) for i in ids]
    assert seen == [False, False, True]
    after = TrainingStore(registry.db).get(training.id)
    assert [r.result for r in after.runs] == [{"seed_of": i} for i in ids]
    assert [r.node_id for r in after.runs] == sorted(r.node_id or "" for r in after.runs)
    TrainingStore(registry.db).cancel(training.id)
    assert runs.store_candidate(training.id, ids[0], workers[ids[0]], {"late": True}) is None


def test_the_best_seed_is_the_validation_s_then_the_training_s_then_the_lowest(
    registry: Any,
) -> None:
    base = queue(registry, [3, 1, 2]).runs  # read in seed order: 1, 2, 3
    assert [r.seed for r in base] == [1, 2, 3]

    def run(i: int, rate: float | None, own: float) -> Any:
        selection = None if rate is None else {"success_rate": rate}
        result = {"selection": selection, "record": {"eval_success_rate": own}}
        return dataclasses.replace(base[i], result=result)

    assert best_run([run(0, 0.5, 0.9), run(1, 0.7, 0.1), run(2, 0.6, 1.0)]).seed == 2
    assert best_run([run(2, 0.7, 0.2), run(1, 0.7, 0.1), run(0, 0.7, 0.2)]).seed == 1
    assert best_run([run(0, None, 0.5), run(1, None, 0.9)]).seed == 2


def test_a_resumed_run_goes_back_to_its_checkpoint(registry: Any) -> None:
    training = queue(registry, [0])
    workers = start_all(registry, training)
    run = training.runs[0]
    store = TrainingStore(registry.db)
    for step in (100, 200, 300):
        assert store.record_progress(
            run.id, workers[run.id], steps_done=step, points=[CurvePoint(step, None, 1.0)]
        )
    checkpoints = CheckpointStore(registry.blobs)
    saved = checkpoints.save(
        run.id, "state", b"state at 200", step=200, attempt=1, job_id=run.job.id, worker_id="w0"
    )
    assert saved is not None and checkpoints.read(saved) == b"state at 200"
    refused = checkpoints.save(
        run.id, "state", b"someone else", step=300, attempt=1, job_id=run.job.id, worker_id="w9"
    )
    assert refused is None
    assert not registry.blobs.exists(hashlib.sha256(b"someone else").hexdigest())
    assert RunStore(registry.db).resume_at(run.id, "w0", 200)
    after = store.get(training.id).runs[0]
    assert [p.step for p in after.curve] == [100, 200] and after.steps_done == 200
    assert after.history[-1]["resumed_from"] == 200
    assert not RunStore(registry.db).resume_at(run.id, "w9", 100)  # not its worker
    latest = checkpoints.latest(run.id, "state")
    assert latest is not None and latest.step == 200
