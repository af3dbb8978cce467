"""32 concurrent registrations under one name: versions 1..32, none lost, none duplicated."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import pytest

from skillbank.skills.bundle import save_bundle

N = 32


@pytest.mark.slow
def test_concurrent_registrations_get_distinct_consecutive_versions(
    registry: Any, bundle_factory: Any, tmp_path: Path
) -> None:
    paths = []
    for i in range(N):
        path = tmp_path / f"b{i}.zip"
        # two seeds only: the critics repeat, so concurrent uploads also race on shared blobs
        save_bundle(bundle_factory(seed=i % 2, n_transitions=8 + i), path)
        paths.append(path)
    with ThreadPoolExecutor(max_workers=N) as pool:
        versions = list(pool.map(registry.register_bundle, paths))
    numbers = sorted(v.version for v in versions)
    assert numbers == list(range(1, N + 1))
    skill = registry.get_skill("reach_b")
    assert [v.version for v in skill.versions] == list(range(1, N + 1))
    by_digest = {v.version: v.bundle_sha256 for v in versions}
    for summary in skill.versions:
        assert summary.bundle_sha256 == by_digest[summary.version]
    for version in versions[:4]:
        assert (
            b"".join(registry.iter_bundle(version)) == paths[versions.index(version)].read_bytes()
        )


def test_concurrent_uploads_of_the_same_bundle_store_one_version(
    registry: Any, bundle_factory: Any, tmp_path: Path
) -> None:
    path = tmp_path / "same.zip"
    save_bundle(bundle_factory(), path)
    with ThreadPoolExecutor(max_workers=8) as pool:
        outcomes = list(pool.map(registry.register_bundle_outcome, [path] * 8))
    assert {o.version.version for o in outcomes} == {1}
    assert sum(o.created for o in outcomes) == 1
    assert [v.version for v in registry.get_skill("reach_b").versions] == [1]
