"""32 concurrent registrations under one name over HTTP (real uvicorn): versions 1..32."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import pytest

from skillbank.client import Client
from skillbank.skills.bundle import save_bundle

N = 32


@pytest.mark.slow
def test_concurrent_uploads_get_versions_1_to_32(
    live_server: str, secrets: dict[str, str], bundle_factory: Any, tmp_path: Path
) -> None:
    digests = {}
    for i in range(N):
        digests[i] = save_bundle(bundle_factory(seed=i), tmp_path / f"b{i}.zip")

    def upload(i: int) -> tuple[int, str]:
        with Client(live_server, token=secrets["write"]) as client:
            version = client.register_skill(tmp_path / f"b{i}.zip")
        assert version.bundle_sha256 == digests[i]
        return version.version, version.bundle_sha256

    with ThreadPoolExecutor(max_workers=N) as pool:
        results = list(pool.map(upload, range(N)))
    assert sorted(v for v, _ in results) == list(range(1, N + 1))
    with Client(live_server) as client:
        skill = client.get_skill("reach_b")
    assert {(v.version, v.bundle_sha256) for v in skill.versions} == set(results)
