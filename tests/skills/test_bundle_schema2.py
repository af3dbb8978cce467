"""Bundle schema 2: the world's record, lineage and card; schema 1 bundles still read."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from skillbank.errors import ArtifactError
from skillbank.skills.bundle import (
    SCHEMA_VERSION,
    SkillBundle,
    identity_fingerprint,
    load_bundle,
    parse_manifest,
    save_bundle,
)
from skillbank.skills.config import ValueIterationConfig
from skillbank.skills.skill import skill_from_bundle, to_bundle, train_skill
from skillbank.worlds import get_world, known_worlds

BundleFactory = Callable[..., SkillBundle]
GRID = "skillbank/GridWorld-v0"
ZOO = Path(__file__).resolve().parents[2] / "skillbank" / "zoo"


def _manifest_doc(bundle: SkillBundle, **changes: Any) -> bytes:
    doc = bundle.manifest.model_dump(mode="json")
    doc.update(changes)
    return json.dumps(doc).encode()


@pytest.fixture(scope="module")
def trained() -> Any:
    return train_skill("grid", "F b", ValueIterationConfig(eval_episodes=1))


def test_a_trained_skill_records_its_world(trained: Any, tmp_path: Path) -> None:
    world = get_world(GRID)
    assert trained.world_fingerprint == world.fingerprint
    assert dict(trained.world_package_versions) == world.package_versions
    assert "gymnasium" in trained.world_package_versions
    assert trained.observation_layout == world.make().layout
    bundle = to_bundle(trained, "reach_b")
    m = bundle.manifest
    assert m.schema_version == SCHEMA_VERSION == 2
    assert m.world_fingerprint == world.fingerprint
    assert m.world_identity == world.definition.identity(world.signature)
    assert m.observation_layout == world.make().layout.to_json()
    save_bundle(bundle, tmp_path / "b.zip")
    back = skill_from_bundle(load_bundle(tmp_path / "b.zip"))
    assert back.world_fingerprint == trained.world_fingerprint
    assert dict(back.world_package_versions) == dict(trained.world_package_versions)
    assert back.observation_layout == trained.observation_layout
    assert back.world_identity == m.world_identity


def test_lineage_and_card_go_from_bundle_to_bundle(trained: Any, tmp_path: Path) -> None:
    bundle = to_bundle(trained, "reach_b")
    lineage = {
        "method": "fine_tune",
        "parents": [{"name": "reach_g", "version": 3, "role": "init", "bundle_sha256": ""}],
        "details": {"steps": 1000},
    }
    card = {"description": "reaches b", "license": "MIT", "citation": "Li et al. 2019"}
    data = _manifest_doc(bundle, lineage=lineage, **card)
    manifest = parse_manifest(data)
    assert manifest.lineage is not None and manifest.lineage.parents[0].name == "reach_g"
    skill = skill_from_bundle(SkillBundle(manifest, bundle.critic, None, bundle.replay))
    assert skill.lineage == lineage and dict(skill.card) == card
    again = to_bundle(skill, "reach_b").manifest
    assert again.lineage == manifest.lineage
    assert (again.description, again.license, again.citation) == tuple(card.values())


@pytest.mark.parametrize(
    "parents",
    [[{"name": "1bad", "version": 1}], [{"name": "ok", "version": 0}], [{"name": "ok"}]],
)
def test_lineage_parents_are_validated(trained: Any, parents: Any) -> None:
    data = _manifest_doc(
        to_bundle(trained, "x"), lineage={"method": "fine_tune", "parents": parents}
    )
    with pytest.raises(ArtifactError, match="lineage"):
        parse_manifest(data)


def test_a_world_identity_must_hash_to_the_fingerprint(trained: Any) -> None:
    bundle = to_bundle(trained, "x")
    identity = dict(bundle.manifest.world_identity or {}) | {"episode_steps": 7}
    with pytest.raises(ArtifactError, match="does not hash to world_fingerprint"):
        parse_manifest(_manifest_doc(bundle, world_identity=identity))
    fine = _manifest_doc(
        bundle, world_identity=identity, world_fingerprint=identity_fingerprint(identity)
    )
    assert parse_manifest(fine).world_identity == identity


@pytest.mark.parametrize(
    ("layout", "needle"),
    [
        ({"kind": "box", "size": 3}, "observation_layout gives 3 state values"),
        ({"kind": "box", "size": 2, "eval": "x"}, "unknown key"),
        ({"kind": "image", "size": 2}, "kind"),
        ({"kind": "discrete", "size": 2, "grid": [4096, 4096]}, "more than"),
        ({"kind": "discrete", "size": 2, "grid": [2**40, 2**40]}, "more than"),
        ({"kind": "dict", "size": 2, "keys": [["a", 1]]}, "add up"),
    ],
)
def test_an_observation_layout_is_validated(trained: Any, layout: Any, needle: str) -> None:
    data = _manifest_doc(to_bundle(trained, "x"), observation_layout=layout)
    with pytest.raises(ArtifactError, match=needle):
        parse_manifest(data)


def test_package_versions_are_bounded(trained: Any) -> None:
    bundle = to_bundle(trained, "x")
    with pytest.raises(ArtifactError, match="world_package_versions"):
        parse_manifest(_manifest_doc(bundle, world_package_versions={"../evil": "1"}))


def test_the_identity_hash_is_the_world_fingerprint() -> None:
    for world in known_worlds():
        identity = world.definition.identity(world.signature)
        assert identity_fingerprint(identity) == world.fingerprint


# ---- schema 1 ---------------------------------------------------------------------------------


def _zoo_entries() -> list[dict[str, Any]]:
    entries: list[dict[str, Any]] = json.loads((ZOO / "index.json").read_text())["entries"]
    return [e for e in entries if (ZOO / "skills" / e["file"]).is_file()]


def test_zoo_bundles_are_schema_1_and_still_load() -> None:
    entry = next(e for e in _zoo_entries() if e["name"] == "reach_green")
    path = ZOO / "skills" / entry["file"]
    bundle = load_bundle(path, replay_data=False)
    m = bundle.manifest
    assert m.schema_version == 1 and not m.records_world
    world = get_world(m.world_id)
    skill = skill_from_bundle(bundle)
    assert skill.world_fingerprint == world.fingerprint  # the built-in world's
    assert dict(skill.world_package_versions) == world.package_versions
    layout = skill.observation_layout
    assert layout is not None and layout.kind == "box" and layout.size == m.signature["dim"]
    assert layout.passthrough


def test_a_schema_1_bundle_is_written_back_byte_for_byte(tmp_path: Path) -> None:
    entry = next(e for e in _zoo_entries() if e["name"] == "reach_green")
    digest = save_bundle(load_bundle(ZOO / "skills" / entry["file"]), tmp_path / "again.zip")
    assert digest == entry["sha256"]
    assert hashlib.sha256((tmp_path / "again.zip").read_bytes()).hexdigest() == entry["sha256"]


@pytest.mark.parametrize("extra", ["world_fingerprint", "observation_layout", "lineage", "license"])
def test_a_schema_1_manifest_has_no_schema_2_field(
    bundle_factory: BundleFactory, extra: str
) -> None:
    doc = bundle_factory().manifest.model_dump(mode="json", exclude={"world_fingerprint"})
    for name in ("world_identity", "world_package_versions", "observation_layout", "lineage"):
        doc.pop(name, None)
    for name in ("description", "license", "citation"):
        doc.pop(name, None)
    doc["schema_version"] = 1
    assert parse_manifest(json.dumps(doc).encode()).schema_version == 1
    values = {
        "world_fingerprint": "0" * 64,
        "observation_layout": {"kind": "box", "size": 2},
        "lineage": None,
        "license": "MIT",
    }
    doc[extra] = values[extra]
    with pytest.raises(ArtifactError, match=f"schema_version 1 has no field.*{extra}"):
        parse_manifest(json.dumps(doc).encode())
