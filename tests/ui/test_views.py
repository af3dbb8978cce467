"""The UI's own reads (the newest validated success per version, a version's validations) on
both backends, against what the validation store records."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from skillbank.registry.jobs import JobStore
from skillbank.registry.search import SkillFilter
from skillbank.registry.validations import ValidationStore
from skillbank.ui import views


def _report(k: int, n: int) -> dict[str, Any]:
    return {
        "successes": k,
        "episodes": n,
        "success_rate": k / n,
        "ci_low": 0.1,
        "ci_high": 0.9,
        "interval": "wilson",
    }


def test_latest_success_is_the_newest_report_of_that_version(
    registry: Any, bundle_factory: Callable[..., Any], tmp_path: Path
) -> None:
    from skillbank.skills.bundle import save_bundle

    def register(name: str, seed: int) -> Any:
        path = tmp_path / f"{name}-{seed}.zip"
        save_bundle(bundle_factory(name=name, seed=seed), path)
        return registry.register_bundle(path)

    first, second, other = register("reach_b", 0), register("reach_b", 1), register("other", 0)
    store, jobs = ValidationStore(registry.db), JobStore(registry.db)
    ids = []
    for version, (k, n) in ((first, (1, 4)), (second, (2, 4)), (second, (3, 4)), (other, (4, 4))):
        v = store.create(options={"episodes": n}, version_id=version.id)
        store.record(v.id, _report(k, n), None)
        ids.append(v.id)
    store.create(options={}, version_id=second.id)  # queued: no report yet
    found = views.latest_success(registry, {("reach_b", 2), ("other", 1), ("reach_b", 1)})
    assert {key: s.successes for key, s in found.items()} == {
        ("reach_b", 1): 1,
        ("reach_b", 2): 3,
        ("other", 1): 4,
    }
    assert views.latest_success(registry, set()) == {}
    listed = views.version_validations(registry, second.id)
    assert [v.id for v in listed[:2]] == ids[1:3]
    assert [v.status for v in listed] == ["queued", "queued", "queued"]
    assert listed[1].report is not None and listed[1].report["successes"] == 3
    # the five validations' jobs (beside them, the registrations' jobs of each skill's figures)
    assert len(jobs.list(status="queued", kind="validation")) == 5
    listing = views.list_skills(registry, SkillFilter(), offset=0, limit=50)
    assert [(r.skill.name, r.success and r.success.successes) for r in listing.rows] == [
        ("other", 4),
        ("reach_b", 3),
    ]
