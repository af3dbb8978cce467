"""The zoo: shipped bundles that load and match their index, idempotent registration through a
real server, and a zero-shot composition of zoo skills that succeeds through the REST API."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterator
from contextlib import closing
from pathlib import Path

import pytest

from skillbank.cli import main as cli_main
from skillbank.client import Client
from skillbank.demo.server import serve
from skillbank.errors import ArtifactError, SkillNotFoundError
from skillbank.skills.bundle import load_bundle
from skillbank.zoo import ZOO_DIR, ZooEntry, register_zoo, zoo_entries, zoo_entry

pytestmark = pytest.mark.pybullet

EXPECTED = {
    "traverse",
    "interrupt",
    "reach_green",
    "reach_red",
    "reach_blue",
    "traverse_joints",
    "interrupt_joints",
    "reach_green_joints",
    "panda_reach_a",
    "panda_reach_b",
    "panda_reach_c",
    "panda_a_then_b",
}


@pytest.fixture
def registry(tmp_path: Path) -> Iterator[Client]:
    with (
        serve(f"sqlite:///{tmp_path / 'zoo.db'}") as (url, token),
        closing(Client(url, token=token)) as client,
    ):
        yield client


def test_every_shipped_bundle_loads_and_matches_its_index() -> None:
    entries = zoo_entries()
    assert {e.name for e in entries} == EXPECTED
    total = 0
    reward = set()
    for entry in entries:
        data = entry.read_verified()
        total += len(data)
        assert hashlib.sha256(data).hexdigest() == entry.sha256 and len(data) == entry.size
        manifest = load_bundle(entry.path).manifest
        assert (manifest.name, manifest.world_id, manifest.spec) == (
            entry.name,
            entry.world_id,
            entry.spec,
        )
        assert entry.name.endswith("_joints") == (entry.world_id == "skillbank/Plates-v0")
        config = manifest.config
        reward.add(
            tuple(config[k] for k in ("reward_mode", "step_penalty", "terminal_bonus", "discount"))
        )
        assert entry.validation["episodes"] >= 100
        assert entry.training["budget"] > 0
    assert len(reward) == 1, f"the zoo's skills must share one reward configuration: {reward}"
    assert total < 40 * 1024 * 1024
    assert {p.name for p in (ZOO_DIR / "skills").glob("*.zip")} == {e.file for e in entries}


def test_an_altered_bundle_is_refused(tmp_path: Path) -> None:
    entry = zoo_entry("traverse")
    fake = ZooEntry(**{**entry.__dict__, "sha256": "0" * 64})
    with pytest.raises(ArtifactError, match="sha256"):
        fake.read_verified()


def test_unknown_zoo_names_are_refused_before_anything_is_registered(
    registry: Client,
) -> None:
    with pytest.raises(SkillNotFoundError) as info:
        register_zoo(registry, ["traverse", "teleport"])
    assert "traverse" in info.value.details["known"]
    assert registry.list_skills().count == 0


def test_registration_is_idempotent(registry: Client) -> None:
    first = register_zoo(registry, ["traverse", "interrupt"])
    assert [r.created for r in first] == [True, True]
    again = register_zoo(registry, ["traverse", "interrupt"])
    assert [r.created for r in again] == [False, False]
    assert [r.version for r in again] == [r.version for r in first]
    assert [v.version for v in registry.get_skill("traverse").versions] == [1]


def test_a_zoo_composition_succeeds_zero_shot_through_the_api(
    registry: Client,
) -> None:
    register_zoo(registry, ["traverse", "interrupt"])
    answer = registry.compose(
        "traverse & interrupt", method="max", validate={"episodes": 24, "seed": 500}
    )
    job = registry.wait_job(answer.composition.job.id, poll=0.1)  # type: ignore[union-attr]
    assert job.status == "succeeded", job.error
    composition = registry.get_composition(answer.composition.id)
    assert composition.record["extraction"]["kind"] == "gpi"
    validation = composition.validations[0]
    assert registry.wait_job(validation.job.id, poll=0.1).status == "succeeded"  # type: ignore[union-attr]
    report = registry.get_validation(validation.id).report
    assert report is not None and report["episodes"] == 24
    # a modest bar for a short run: the benchmark's 200 episodes give the real figure
    assert report["success_rate"] >= 0.6, report


def test_zoo_list_prints_every_skill(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli_main(["zoo", "list", "--json"]) == 0
    listed = json.loads(capsys.readouterr().out)
    assert {e["name"] for e in listed} == EXPECTED
    assert cli_main(["zoo", "list", "--world", "Plates-v0"]) == 0
    out = capsys.readouterr().out
    assert "traverse_joints" in out and "interrupt " not in out


def test_registration_carries_the_index_history_into_the_stored_record(
    registry: Client, tmp_path: Path
) -> None:
    register_zoo(registry, ["traverse"])
    entry = zoo_entry("traverse")
    version = registry.get_version("traverse", 1)
    assert version.training_record["history"] == entry.training["history"]
    assert (
        version.training_record["command"]
        == json.loads((ZOO_DIR / "index.json").read_text())["command"]
    )
    # the bundle is stored as shipped: its bytes are the index's
    assert version.bundle_sha256 == entry.sha256
    path = registry.download_bundle("traverse", 1, tmp_path)
    assert hashlib.sha256(path.read_bytes()).hexdigest() == entry.sha256
    assert load_bundle(path).manifest.training_record["return_curve"] == []
    card = registry.get_card("traverse", 1)
    for point in entry.training["history"]:
        assert f"| {point['steps']} | {point['return']:.6g} | {point['success']:.6g} |" in card
    assert 'x-axis "steps" [' in card
