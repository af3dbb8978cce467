"""Latency of a small composition queued while a heavy one runs, in the in-process executor.

For each configuration, a fresh SQLite registry holds ``--heavy`` grid-world skills of four
automaton states each (``F (x < i) & F (y < i)``, solved exactly); the composition of all of
them (a ``4**heavy``-state product, evaluated exactly on the world's model) is queued, and once
it runs, the composition of one skill alone. Printed per configuration: the small job's
latency (queued to finished), the heavy job's outcome and wall time.

Configurations, in one run so that the figures compare: one worker and no deadline (the
defaults before: the small job waits for the heavy one), the defaults now (two workers, the
job deadline of ``Settings.job_seconds``), and one worker with a short job deadline.

    python bench/job_fairness.py                  # heavy = 5 skills (a 1024-state product)
    python bench/job_fairness.py --heavy 6 --deadline 20
"""

from __future__ import annotations

import argparse
import tempfile
import time
from datetime import datetime
from pathlib import Path

from skillbank.api.submit import submit_composition
from skillbank.budget import WorkLimits
from skillbank.config import Settings
from skillbank.registry import Database, Registry, migrate
from skillbank.registry.jobs import JobInfo, JobStore
from skillbank.skills.bundle import save_bundle
from skillbank.skills.config import ValueIterationConfig
from skillbank.skills.skill import to_bundle, train_skill
from skillbank.workers import LocalExecutor, Timing

WORLD = "skillbank/GridWorld-v0"


def _bundles(count: int, directory: Path) -> list[Path]:
    config = ValueIterationConfig(discount=0.95, tol=1e-6, eval_episodes=4)
    paths = []
    for i in range(count):
        skill = train_skill(WORLD, f"F (x < {i + 1}) & F (y < {i + 1})", config)
        path = directory / f"s{i}.zip"
        save_bundle(to_bundle(skill, f"s{i}"), path)
        paths.append(path)
    return paths


def _seconds(start: datetime | None, end: datetime | None) -> float:
    if start is None or end is None:
        raise RuntimeError("the job has no start or end time")
    return (end - start).total_seconds()


def _job_of(job: JobInfo | None) -> str:
    if job is None:
        raise RuntimeError("the composition was not queued")
    return job.id


def _wait(store: JobStore, job_id: str, until: tuple[str, ...], within_s: float) -> JobInfo:
    deadline = time.monotonic() + within_s
    while (job := store.get(job_id)).status not in until:
        if time.monotonic() > deadline:
            raise TimeoutError(f"job {job_id} still {job.status} after {within_s} s")
        time.sleep(0.02)
    return job


def run(bundles: list[Path], workers: int, job_seconds: float | None, directory: Path) -> str:
    """One configuration: the small job's latency and the heavy job's outcome, as text."""
    db = Database(f"sqlite:///{directory / f'fair-{workers}-{job_seconds}.db'}")
    migrate.upgrade(db)
    registry = Registry(db, limits=WorkLimits(job_seconds=job_seconds))
    for path in bundles:
        registry.register_bundle(path)
    store = JobStore(db)
    heavy_formula = " & ".join(f"s{i}" for i in range(len(bundles)))
    timing = Timing(poll_interval=0.02)
    with LocalExecutor(registry, workers=workers, timing=timing) as executor:
        heavy = _job_of(submit_composition(registry, heavy_formula).composition.job)
        executor.wake()
        _wait(store, heavy, ("running", "succeeded", "failed"), 60)
        small = _job_of(submit_composition(registry, "s0").composition.job)
        executor.wake()
        small_done = _wait(store, small, ("succeeded", "failed"), 3600)
        heavy_done = _wait(store, heavy, ("succeeded", "failed"), 3600)
    db.dispose()
    latency = _seconds(small_done.created_at, small_done.finished_at)
    heavy_s = _seconds(heavy_done.started_at, heavy_done.finished_at)
    reason = "" if heavy_done.error is None else f" ({heavy_done.error.split(':')[0]})"
    return (
        f"workers={workers} job_seconds={job_seconds}: small job latency {latency:6.1f} s "
        f"({small_done.status}); heavy job {heavy_done.status}{reason} after {heavy_s:6.1f} s"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--heavy", type=int, default=5, help="skills in the heavy composition")
    parser.add_argument("--deadline", type=float, default=10.0, help="the short job deadline")
    args = parser.parse_args()
    now = Settings()
    with tempfile.TemporaryDirectory() as tmp:
        directory = Path(tmp)
        bundles = _bundles(args.heavy, directory)
        print(f"heavy: {args.heavy} skills, a {4**args.heavy}-state product; small: one skill")
        print("before (1 worker, no deadline)  ", run(bundles, 1, None, directory))
        print(
            "now (the defaults)              ",
            run(bundles, now.workers, now.job_seconds, directory),
        )
        print("1 worker, a short job deadline  ", run(bundles, 1, args.deadline, directory))


if __name__ == "__main__":
    main()
