"""The ``skill_exact`` job: a registration on a world with a model queues it; it computes and
keeps the skill's own exact figures, which the skill's first composition then reads; when it
fails, the composition computes them itself and reports the same figures."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import pytest

from skillbank.compose import skill_reports
from skillbank.compose.query import parse_query
from skillbank.compose.service import CompositionOptions, Operand, compose
from skillbank.compose.skill_reports import SKILL_REPORTS, skill_digest
from skillbank.registry.jobs import SKILL_EXACT_JOB, JobStore
from skillbank.skills.bundle import SkillBundle
from skillbank.workers import LocalExecutor
from skillbank.workers.composition_job import load_operand_bundle


@pytest.fixture(autouse=True)
def no_figures_kept() -> Iterator[None]:
    """Each test starts, and leaves, with no skill's figures kept in this process."""
    SKILL_REPORTS.clear()
    yield
    SKILL_REPORTS.clear()


def _own_figures(registry: Any, names: list[str]) -> list[dict[str, float]]:
    """The skills' own exact figures as a composition of ``names`` reports them."""
    operands = [Operand(n, 1, load_operand_bundle(registry, n, 1)) for n in names]
    outcome = compose(operands, parse_query(" & ".join(names)), CompositionOptions())
    figures: list[dict[str, float]] = outcome.record["exact"]["skills"]
    return figures


def test_a_registration_queues_the_job_and_the_first_composition_reads_its_figures(
    registry: Any,
    register: Callable[[SkillBundle], Any],
    grid_bundles: dict[str, SkillBundle],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    for name in ("phi1", "phi2"):
        register(grid_bundles[name])
    store = JobStore(registry.db)
    queued = store.list(kind=SKILL_EXACT_JOB)
    assert sorted(j.payload["skill"] for j in queued) == ["phi1", "phi2"]
    assert all(j.payload["version"] == 1 and j.status == "queued" for j in queued)
    executor = LocalExecutor(registry)
    assert executor.drain() == 2
    done = {j.payload["skill"]: j for j in store.list(kind=SKILL_EXACT_JOB)}
    assert {j.status for j in done.values()} == {"succeeded"}
    for name, job in done.items():
        assert job.result["digest"] == skill_digest(grid_bundles[name])
        assert job.result["horizon"] > 0 and job.result["discount"] == 0.95
        assert 0.0 <= job.result["exact"]["success"] <= 1.0
        assert (job.result["digest"], 0.95, job.result["horizon"]) in SKILL_REPORTS

    # the composition computes none of them: the job's figures are what it reports
    def computed_again(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("a skill's own figures computed again")

    monkeypatch.setattr(skill_reports, "exact_report", computed_again)
    figures = _own_figures(registry, ["phi1", "phi2"])
    assert figures == [done["phi1"].result["exact"], done["phi2"].result["exact"]]


def test_a_failed_job_loses_nothing_the_composition_computes_the_figures(
    registry: Any,
    register: Callable[[SkillBundle], Any],
    grid_bundles: dict[str, SkillBundle],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    for name in ("phi1", "phi2"):
        register(grid_bundles[name])

    def broken(bundle: SkillBundle) -> None:
        raise RuntimeError("the model could not be built")

    monkeypatch.setattr("skillbank.workers.skill_exact_job.precompute_own_report", broken)
    LocalExecutor(registry).drain()
    failed = JobStore(registry.db).list(kind=SKILL_EXACT_JOB)
    assert [j.status for j in failed] == ["failed", "failed"]
    assert all("the model could not be built" in (j.error or "") for j in failed)
    assert len(SKILL_REPORTS) == 0
    monkeypatch.undo()
    figures = _own_figures(registry, ["phi1", "phi2"])
    assert len(SKILL_REPORTS) == 2  # computed by the composition, and kept
    SKILL_REPORTS.clear()
    fresh = [skill_reports.precompute_own_report(grid_bundles[n]) for n in ("phi1", "phi2")]
    assert figures == [f["exact"] for f in fresh if f is not None]


def test_no_job_for_a_skill_without_exact_figures(
    registry: Any,
    register: Callable[[SkillBundle], Any],
    grid_bundles: dict[str, SkillBundle],
    bundle_factory: Callable[..., SkillBundle],
) -> None:
    import dataclasses

    # a critic that is not a greedy table over cells and automaton states has none
    tabular = grid_bundles["phi2"]
    manifest = tabular.manifest.model_copy(
        update={"critic": tabular.manifest.critic.model_copy(update={"kind": "twin_q"})}
    )
    assert not skill_reports.precompute_own_report(dataclasses.replace(tabular, manifest=manifest))
    register(bundle_factory(name="reach_b"))  # a tabular grid skill: one job
    assert len(JobStore(registry.db).list(kind=SKILL_EXACT_JOB)) == 1


@pytest.mark.pybullet
def test_no_job_for_a_robot_skill(registry: Any) -> None:
    from skillbank.zoo import zoo_entry

    version = registry.register_bundle(zoo_entry("reach_green").path)
    assert version.world_id == "skillbank/PlatesEE-v0"  # no exact model, a continuous critic
    assert JobStore(registry.db).list(kind=SKILL_EXACT_JOB) == ()
