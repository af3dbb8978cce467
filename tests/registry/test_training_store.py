"""The training store's run progress: a bounded curve that keeps the whole run, and writes
only from the worker that runs the job."""

from __future__ import annotations

import itertools
from typing import Any

from skillbank.registry.jobs import JobStore
from skillbank.registry.trainings import (
    MAX_CURVE_POINTS,
    CurvePoint,
    TrainingStore,
    append_curve,
)


def test_a_curve_past_its_bound_is_thinned_to_even_steps_keeping_its_ends() -> None:
    curve: list[list[Any]] = []
    for step in range(10, 10_001, 10):
        curve = append_curve(curve, [[step, None, float(step)]], limit=100)
        assert len(curve) <= 100
    steps = [p[0] for p in curve]
    assert steps[0] == 10 and steps[-1] == 10_000 and steps == sorted(steps)
    assert len(curve) >= 40
    # no stretch of the run is lost: no gap is much wider than an even spacing of half the bound
    even = (steps[-1] - steps[0]) / 49
    assert max(b - a for a, b in itertools.pairwise(steps)) <= 2 * even
    assert append_curve([[1, None, 0.0]], [[2, 0.5, 1.0]]) == [[1, None, 0.0], [2, 0.5, 1.0]]


def test_progress_is_written_by_the_running_worker_only_and_its_curve_is_bounded(
    registry: Any,
) -> None:
    store = TrainingStore(registry.db)
    training = store.create(
        name="reach_b",
        world_id="skillbank/GridWorld-v0",
        spec_text="F b",
        algorithm="value_iteration",
        config={"algorithm": "value_iteration"},
        budget=10,
        seeds=[0],
        request={},
    )
    run = training.runs[0]
    assert not store.record_progress(run.id, "w1", steps_done=1)  # queued: nobody runs it
    JobStore(registry.db).claim("w1")
    assert store.start_run(training.id, run.id, "w1").attempts == 1
    for step in range(1, MAX_CURVE_POINTS + 40):
        point = CurvePoint(step, None, 0.5)
        assert store.record_progress(run.id, "w1", steps_done=step, points=[point])
    assert not store.record_progress(run.id, "w2", steps_done=10_000)  # not its worker
    assert store.record_progress(run.id, "w1", steps_done=500, latest_success=0.75)
    after = store.get(training.id).runs[0]
    assert after.steps_done == 500 and after.latest_success == 0.75
    assert len(after.curve) <= MAX_CURVE_POINTS
    assert after.curve[0].step == 1 and after.curve[-1].step == MAX_CURVE_POINTS + 39
    assert store.get(training.id).status == "running"
    JobStore(registry.db).cancel(run.job.id)
    assert not store.record_progress(run.id, "w1", steps_done=600)  # cancelled: nothing written
    assert store.get(training.id).runs[0].steps_done == 500
    assert store.get(training.id).status == "cancelled"
