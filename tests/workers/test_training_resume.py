"""A training whose worker is killed mid-training resumes from its checkpoint and ends where an
uninterrupted run ends (tabular Q-learning on the grid world, SAC on the plates arm); once its
attempts are spent it fails, nothing half-stored; `db gc` keeps a live training's checkpoints
and collects a finished one's."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import sqlalchemy as sa
import torch

from skillbank.budget import WorkLimits
from skillbank.registry import Registry
from skillbank.registry.checkpoints import CheckpointStore
from skillbank.registry.models import BlobRow, VersionRow
from skillbank.registry.trainings import TrainingInfo, TrainingStore
from skillbank.skills.config import SACConfig, TabularQConfig, TrainingConfig
from skillbank.skills.skill import skill_from_bundle, train_skill
from skillbank.workers import LocalExecutor, ProcessIdentity, default_handlers, recover_jobs
from skillbank.workers.composition_job import load_operand_bundle

GRID = "skillbank/GridWorld-v0"
EE = "skillbank/PlatesEE-v0"
CONFIG = TabularQConfig(n_updates=240_000, n_envs=16, eval_episodes=10, seed=5)
SAC = SACConfig(
    budget=1_500,
    learning_starts=100,
    batch_size=32,
    net_arch=(32, 32),
    horizon=30,
    eval_episodes=3,
    buffer_size=5_000,
    counterfactual=True,
    seed=5,
)
#: (world, spec, config, checkpoint steps, the config's steps)
TABULAR = (GRID, "F b", CONFIG, 20_000, CONFIG.n_updates)
DEEP = (EE, "F psi_g", SAC, 300, SAC.budget)

_WORKER = """
import sys
import torch
from skillbank.budget import WorkLimits
from skillbank.registry import Database, Registry
from skillbank.workers import LocalExecutor

torch.set_num_threads(1)
limits = WorkLimits(checkpoint_steps=int(sys.argv[2]))
LocalExecutor(Registry(Database(sys.argv[1]), limits=limits)).run_once()
"""


def queue(registry: Any, case: tuple[str, str, TrainingConfig, int, int] = TABULAR) -> TrainingInfo:
    world, spec, config, _, steps = case
    return TrainingStore(registry.db).create(
        name="reach_b",
        world_id=world,
        spec_text=spec,
        algorithm=config.algorithm,
        config=config.to_dict(),
        budget=steps,
        seeds=[config.seed],
        request={"world": world, "spec": spec, "name": "reach_b"},
        validate={"episodes": 5},
    )


def rows(registry: Any, table: Any) -> int:
    with registry.db.session() as s:
        return int(s.execute(sa.select(sa.func.count()).select_from(table)).scalar_one())


def kill_after_a_checkpoint(
    registry: Any, database_url: str, tmp_path: Path, run_id: str, every: int = TABULAR[3]
) -> int:
    """Run the queued training in a worker process (checkpoints every ``every`` steps) and
    SIGKILL it once it saved a checkpoint; the worker's pid."""
    script = tmp_path / "worker.py"
    script.write_text(_WORKER)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    proc = subprocess.Popen([sys.executable, str(script), database_url, str(every)], env=env)
    checkpoints = CheckpointStore(registry.blobs)
    try:
        deadline = time.monotonic() + 120
        while checkpoints.latest(run_id, "state") is None:
            assert proc.poll() is None, "the worker ended before its first checkpoint"
            assert time.monotonic() < deadline, "the worker saved no checkpoint"
            time.sleep(0.02)
        os.kill(proc.pid, signal.SIGKILL)
        assert proc.wait(timeout=30) == -signal.SIGKILL
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc.pid


@pytest.mark.parametrize(
    "case",
    [
        pytest.param(TABULAR, id="tabular_q"),
        pytest.param(DEEP, id="sac", marks=pytest.mark.pybullet),
    ],
)
def test_a_killed_worker_s_training_resumes_from_its_checkpoint(
    registry: Any, database_url: str, tmp_path: Path, case: Any
) -> None:
    world, spec, config, every, steps = case
    torch.set_num_threads(1)
    training = queue(registry, case)
    run = training.runs[0]
    store = TrainingStore(registry.db)
    pid = kill_after_a_checkpoint(registry, database_url, tmp_path, run.id, every)
    saved = CheckpointStore(registry.blobs).latest(run.id, "state")
    assert saved is not None and 0 < saved.step < steps
    lost = recover_jobs(registry, default_handlers(), ProcessIdentity())
    assert [(j.id, j.status) for j in lost] == [(run.job.id, "queued")]
    orphan = store.get(training.id).runs[0]
    assert orphan.attempts == 1 and orphan.history[0]["ended"].startswith(
        f"worker lost: process {pid} of "
    )
    assert rows(registry, VersionRow) == 0
    registry.gc(grace_seconds=0)  # a live training's checkpoints are kept
    kept = CheckpointStore(registry.blobs).latest(run.id, "state")
    assert kept is not None and registry.blobs.exists(kept.sha256)

    job = LocalExecutor(Registry(registry.db, limits=WorkLimits(checkpoint_steps=every))).run_once()
    assert job is not None and job.status == "succeeded", job.error
    after = store.get(training.id)
    resumed = after.runs[0]
    assert after.status == "succeeded" and resumed.attempts == 2
    assert resumed.history[1]["resumed_from"] >= saved.step
    assert resumed.result is not None and resumed.result["resumed_from"] >= saved.step
    # the resumed attempt saved checkpoints of its own past the one it resumed from
    assert resumed.result["checkpoints_saved"] == (steps - 1) // every - saved.step // every
    assert [p.step for p in resumed.curve] == sorted(p.step for p in resumed.curve)
    stored = skill_from_bundle(load_operand_bundle(registry, "reach_b", 1))
    whole = train_skill(world, spec, config)
    theirs = whole.critic.state_dict()
    mine = stored.critic.state_dict()
    assert mine.keys() == theirs.keys()
    for name, value in theirs.items():
        np.testing.assert_allclose(mine[name], value, rtol=0, atol=1e-6, err_msg=name)
    assert stored.record.eval_success_rate == whole.record.eval_success_rate
    assert stored.record.return_curve == whole.record.return_curve
    # its checkpoints were released with the registration: gc leaves the version's blobs only
    assert CheckpointStore(registry.blobs).of_training(training.id) == ()
    registry.gc(grace_seconds=0)
    version = registry.get_version("reach_b", 1)
    with registry.db.session() as s:
        blobs = set(s.execute(sa.select(BlobRow.sha256)).scalars())
    assert blobs == {a.sha256 for a in version.artifacts}


def test_a_run_out_of_attempts_fails_and_gc_collects_its_checkpoints(
    registry: Any, database_url: str, tmp_path: Path
) -> None:
    training = queue(registry)
    run = training.runs[0]
    pid = kill_after_a_checkpoint(registry, database_url, tmp_path, run.id)
    one_attempt = Registry(registry.db, limits=WorkLimits(training_attempts=1))
    lost = recover_jobs(one_attempt, default_handlers(), ProcessIdentity())
    assert [(j.id, j.status) for j in lost] == [(run.job.id, "failed")]
    after = TrainingStore(registry.db).get(training.id)
    assert after.status == "failed" and after.error is not None
    assert after.error.startswith(f"worker lost: process {pid} of ")
    assert after.runs[0].result is None and after.version_id is None
    assert rows(registry, VersionRow) == 0
    registry.gc(grace_seconds=0)
    assert CheckpointStore(registry.blobs).of_training(training.id) == ()
    assert rows(registry, BlobRow) == 0
