"""A bundle's world against the server's over HTTP: unknown worlds, fingerprint mismatches
refused or accepted and recorded, package versions warned, schema 1 bundles, the worlds'
reads, and nothing an upload names is ever imported."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from hostile import counts

from skillbank.client import Client
from skillbank.errors import WorldError
from skillbank.skills.bundle import SkillBundle, identity_fingerprint, save_bundle
from skillbank.worlds import get_world

V1 = "/api/v1"
GRID = "skillbank/GridWorld-v0"


def _grid_record() -> dict[str, Any]:
    world = get_world(GRID)
    return {
        "world_fingerprint": world.fingerprint,
        "world_identity": world.definition.identity(world.signature),
        "world_package_versions": dict(world.package_versions),
        "observation_layout": {"kind": "box", "size": 2},
    }


def _bundle(factory: Any, name: str = "reach_b", spec: str = "F b", **record: Any) -> SkillBundle:
    bundle: SkillBundle = factory(name=name, spec=spec)
    manifest = bundle.manifest.model_copy(update={**_grid_record(), **record})
    return dataclasses.replace(bundle, manifest=manifest)


def _other_world(**changes: Any) -> dict[str, Any]:
    identity = {**_grid_record()["world_identity"], **changes}
    return {"world_identity": identity, "world_fingerprint": identity_fingerprint(identity)}


def _upload(
    client: TestClient, bundle: SkillBundle, tmp_path: Path, headers: dict[str, str], **form: str
) -> Any:
    path = tmp_path / f"{bundle.manifest.name}-{len(list(tmp_path.iterdir()))}.zip"
    save_bundle(bundle, path)
    with open(path, "rb") as fh:
        return client.post(
            f"{V1}/skills",
            files={"bundle": ("b.zip", fh, "application/zip")},
            data=form or None,
            headers=headers,
        )


def test_a_recorded_world_of_the_server_registers_without_warnings(
    client: TestClient, auth: Any, bundle_factory: Any, tmp_path: Path
) -> None:
    created = _upload(client, _bundle(bundle_factory), tmp_path, auth["write"])
    assert created.status_code == 201, created.text
    body = created.json()
    assert body["world_fingerprint"] == get_world(GRID).fingerprint
    assert body["world_package_versions"] == get_world(GRID).package_versions
    assert body["world_warnings"] == []


def test_a_different_world_fingerprint_is_refused_field_by_field(
    client: TestClient, auth: Any, bundle_factory: Any, tmp_path: Path, error_of: Any, app: Any
) -> None:
    before = counts(app.state.registry.db)
    other = _other_world(episode_steps=100, kwargs={"slip": 0.3})
    refused = _upload(client, _bundle(bundle_factory, **other), tmp_path, auth["write"])
    assert refused.status_code == 422
    error = error_of(refused)
    assert error["code"] == "world_error"
    message = error["message"]
    assert "episode handling" in message and "kwargs" in message and GRID in message
    assert "accept_world_mismatch" in message
    details = error["details"]
    assert details["reason"] == "world_mismatch" and details["world_id"] == GRID
    assert details["parts"] == ["episode handling", "kwargs"]
    by_key = {d["key"]: d for d in details["differences"]}
    assert by_key["episode_steps"]["bundle"] == 100 and by_key["episode_steps"]["server"] == 200
    assert by_key["kwargs.slip"] == {
        "part": "kwargs",
        "key": "kwargs.slip",
        "bundle": 0.3,
        "server": None,
    }
    assert details["server_fingerprint"] == get_world(GRID).fingerprint
    assert counts(app.state.registry.db) == before


def test_a_mismatch_without_the_identity_says_so(
    client: TestClient, auth: Any, bundle_factory: Any, tmp_path: Path, error_of: Any
) -> None:
    bundle = _bundle(bundle_factory, world_identity=None, world_fingerprint="ab" * 32)
    error = error_of(_upload(client, bundle, tmp_path, auth["write"]))
    assert "records the fingerprint only" in error["message"]
    assert error["details"]["differences"] == []


def test_an_accepted_mismatch_is_recorded_on_the_version(
    client: TestClient, auth: Any, bundle_factory: Any, tmp_path: Path
) -> None:
    other = _other_world(termination="end")
    bundle = _bundle(bundle_factory, **other)
    created = _upload(client, bundle, tmp_path, auth["write"], accept_world_mismatch="true")
    assert created.status_code == 201, created.text
    body = created.json()
    assert body["world_fingerprint"] == other["world_fingerprint"]
    (warning,) = body["world_warnings"]
    assert warning["code"] == "world_mismatch_accepted"
    assert "episode handling" in warning["message"]
    assert warning["details"]["differences"][0]["key"] == "termination"
    read = client.get(f"{V1}/skills/reach_b/versions/1").json()
    assert read["world_warnings"] == body["world_warnings"]
    assert read["world_fingerprint"] == other["world_fingerprint"]


@pytest.mark.parametrize("value", ["false", "0", "no", ""])
def test_a_false_flag_accepts_nothing(
    client: TestClient, auth: Any, bundle_factory: Any, tmp_path: Path, value: str
) -> None:
    bundle = _bundle(bundle_factory, **_other_world(termination="end"))
    refused = _upload(client, bundle, tmp_path, auth["write"], accept_world_mismatch=value)
    assert refused.status_code == 422 and "world_mismatch" in refused.text


def test_a_flag_that_is_not_a_boolean_is_refused(
    client: TestClient, auth: Any, bundle_factory: Any, tmp_path: Path, error_of: Any
) -> None:
    bundle = _bundle(bundle_factory)
    refused = _upload(client, bundle, tmp_path, auth["write"], accept_world_mismatch="maybe")
    assert refused.status_code == 422
    assert "accept_world_mismatch" in error_of(refused)["message"]


def test_accepting_a_mismatch_does_not_admit_another_signature(
    client: TestClient, auth: Any, bundle_factory: Any, tmp_path: Path, error_of: Any
) -> None:
    record = _grid_record()["world_identity"]
    signature = {**record["signature"], "predicates": {**record["signature"]["predicates"]}}
    signature["predicates"]["b"] = {
        **signature["predicates"]["b"],
        "definition": "(1 < x < 3) & (5 < y < 8)",
    }
    other = _other_world(signature=signature)
    bundle = _bundle(bundle_factory, **other)
    bundle = dataclasses.replace(
        bundle, manifest=bundle.manifest.model_copy(update={"signature": signature})
    )
    refused = _upload(client, bundle, tmp_path, auth["write"])
    assert error_of(refused)["details"]["parts"] == ["predicates"]
    assert "signature.predicates.b" in error_of(refused)["message"]
    again = _upload(client, bundle, tmp_path, auth["write"], accept_world_mismatch="true")
    assert again.status_code == 422 and "signature differs" in error_of(again)["message"]


def test_different_package_versions_are_a_stored_warning(
    client: TestClient, auth: Any, bundle_factory: Any, tmp_path: Path
) -> None:
    packages = {**get_world(GRID).package_versions, "gymnasium": "0.0.1", "extra-dist": "2.0"}
    bundle = _bundle(bundle_factory, world_package_versions=packages)
    created = _upload(client, bundle, tmp_path, auth["write"])
    assert created.status_code == 201, created.text
    (warning,) = created.json()["world_warnings"]
    assert warning["code"] == "package_versions_differ"
    assert "gymnasium 0.0.1" in warning["message"]
    differing = {d["package"]: d for d in warning["details"]["differences"]}
    assert set(differing) == {"gymnasium", "extra-dist"}
    assert differing["extra-dist"]["server"] is None
    read = client.get(f"{V1}/skills/reach_b/versions/latest").json()
    assert read["world_warnings"] == created.json()["world_warnings"]
    assert read["world_package_versions"] == packages


def test_schema_1_bundles_register_as_of_the_built_in_world(
    client: TestClient, auth: Any, bundle_factory: Any, tmp_path: Path
) -> None:
    bundle: SkillBundle = bundle_factory()
    doc = bundle.manifest.model_dump(include=set(type(bundle.manifest).model_fields) - {
        "world_fingerprint", "world_identity", "world_package_versions", "observation_layout",
        "lineage", "description", "license", "citation",
    })  # fmt: skip
    old = type(bundle.manifest).model_validate({**doc, "schema_version": 1})
    created = _upload(client, dataclasses.replace(bundle, manifest=old), tmp_path, auth["write"])
    assert created.status_code == 201, created.text
    body = created.json()
    assert body["world_fingerprint"] == get_world(GRID).fingerprint
    assert body["world_package_versions"] == get_world(GRID).package_versions
    assert body["world_warnings"] == []


def test_a_zoo_bundle_still_registers(client: TestClient, auth: Any) -> None:
    zoo = Path(__file__).resolve().parents[2] / "skillbank" / "zoo" / "skills" / "reach_green.zip"
    with open(zoo, "rb") as fh:
        created = client.post(
            f"{V1}/skills",
            files={"bundle": ("z.zip", fh, "application/zip")},
            headers=auth["write"],
        )
    assert created.status_code == 201, created.text
    world = get_world(created.json()["world_id"])
    assert created.json()["world_fingerprint"] == world.fingerprint


def test_a_composition_needs_one_world_fingerprint(
    client: TestClient, auth: Any, bundle_factory: Any, tmp_path: Path, error_of: Any
) -> None:
    assert _upload(client, _bundle(bundle_factory), tmp_path, auth["write"]).status_code == 201
    other = _bundle(bundle_factory, name="reach_b2", **_other_world(episode_steps=150))
    created = _upload(client, other, tmp_path, auth["write"], accept_world_mismatch="1")
    assert created.status_code == 201, created.text
    refused = client.post(
        f"{V1}/compositions", json={"formula": "reach_b & reach_b2"}, headers=auth["write"]
    )
    assert refused.status_code == 422, refused.text
    error = error_of(refused)
    assert error["code"] == "incompatible_skills"
    assert error["details"]["field"] == "world_fingerprint"
    assert error["details"]["skills"] == ["reach_b@1", "reach_b2@1"]


# ---- worlds ----------------------------------------------------------------------------------


def test_worlds_list_their_identity(client: TestClient) -> None:
    worlds = {w["id"]: w for w in client.get(f"{V1}/worlds").json()["data"]}
    grid, world = worlds[GRID], get_world(GRID)
    assert grid["world_fingerprint"] == world.fingerprint
    assert grid["package_versions"] == world.package_versions
    assert grid["capabilities"] == world.capabilities()
    assert grid["definition"] == world.definition.to_json()
    assert grid["aliases"] == ["grid"] and grid["source"] == "built-in"


@pytest.mark.parametrize("name", [GRID, "grid"])
def test_one_world_by_id_with_a_slash_or_by_alias(client: TestClient, name: str) -> None:
    answer = client.get(f"{V1}/worlds/{name}")
    assert answer.status_code == 200, answer.text
    assert answer.json()["id"] == GRID
    assert answer.json()["world_fingerprint"] == get_world(GRID).fingerprint


def test_an_unknown_world_is_404_with_close_matches(client: TestClient, error_of: Any) -> None:
    answer = client.get(f"{V1}/worlds/skillbank/GridWorld-v1")
    assert answer.status_code == 404
    error = error_of(answer)
    assert error["code"] == "not_found" and GRID in error["details"]["close_matches"]


def test_a_world_of_the_database_only_is_still_described(
    client: TestClient, auth: Any, bundle_factory: Any, tmp_path: Path, app: Any
) -> None:
    import sqlalchemy as sa

    from skillbank.registry.models import WorldRow

    assert _upload(client, _bundle(bundle_factory), tmp_path, auth["write"]).status_code == 201
    with app.state.registry.db.session(write=True) as s:
        row = s.get_one(WorldRow, GRID)
        s.add(
            WorldRow(
                id="lab/Gone-v0",
                signature=row.signature,
                definition={"id": "lab/Gone-v0", "description": "its package was removed"},
                world_fingerprint="cd" * 32,
                package_versions={"lab-worlds": "1.0"},
            )
        )
        assert s.scalar(sa.select(sa.func.count()).select_from(WorldRow)) == 2
    gone = client.get(f"{V1}/worlds/lab/Gone-v0").json()
    assert gone["source"] == "database" and gone["world_fingerprint"] == "cd" * 32
    assert gone["description"] == "its package was removed"
    stored = client.get(f"{V1}/worlds").json()["data"]
    assert [w["id"] for w in stored][-1] == "lab/Gone-v0"


# ---- the never-import rule ----------------------------------------------------------------


MODULE_LIKE = [
    "os:system",
    "importlib:import_module",
    "json.tool",
    "json.tool:main",
    "evil_module_xyz",
    "evil_module_xyz:Env",
    "evil_module_xyz/Env-v0",
    "evil.toml",
    "worlds/evil.toml",
    "skillbank.sim.gridworld:GridWorldEnv",
]


def test_nothing_an_upload_names_is_imported(
    client: TestClient,
    auth: Any,
    bundle_factory: Any,
    tmp_path: Path,
    error_of: Any,
    monkeypatch: pytest.MonkeyPatch,
    app: Any,
) -> None:
    # a world file an upload names, here in the server's working directory: never read
    (tmp_path / "worlds").mkdir()
    for path in (tmp_path / "evil.toml", tmp_path / "worlds" / "evil.toml"):
        path.write_text(
            'id = "evil/Env-v0"\nentry_point = "evil_module_xyz:Env"\n'
            'imports = ["json.tool"]\nepisode_steps = 10\n'
        )
    monkeypatch.chdir(tmp_path)
    # the first refusals import what refusing takes; after them nothing may be imported
    assert _upload(client, _bundle(bundle_factory), tmp_path, auth["write"]).status_code == 201
    warm = _upload(
        client, _bundle(bundle_factory, world_id="lab/Unknown-v0"), tmp_path, auth["write"]
    )
    assert warm.status_code == 422
    assert client.get(f"{V1}/worlds/lab/Unknown-v0").status_code == 404
    before = set(sys.modules)
    stored = counts(app.state.registry.db)
    for name in MODULE_LIKE:
        refused = _upload(client, _bundle(bundle_factory, world_id=name), tmp_path, auth["write"])
        assert refused.status_code == 422, (name, refused.text)
        error = error_of(refused)
        assert error["code"] == "world_error" and error["details"]["world_id"] == name
        looked_up = client.get(f"{V1}/worlds/{name}")
        assert looked_up.status_code in (404, 422), (name, looked_up.text)
    assert set(sys.modules) - before == set()
    assert "json.tool" not in sys.modules and "evil_module_xyz" not in sys.modules
    assert counts(app.state.registry.db) == stored


def test_an_unknown_world_says_how_an_operator_adds_one(
    client: TestClient, auth: Any, bundle_factory: Any, tmp_path: Path, error_of: Any
) -> None:
    bundle = _bundle(bundle_factory, world_id="skillbank/GridWorld-v1")
    error = error_of(_upload(client, bundle, tmp_path, auth["write"]))
    assert error["details"]["world_id"] == "skillbank/GridWorld-v1"
    assert GRID in error["details"]["close_matches"]
    assert "SKILLBANK_WORLD_PATH" in error["message"] and "entry point" in error["message"]
    toml = error_of(
        _upload(client, _bundle(bundle_factory, world_id="lab/reach.toml"), tmp_path, auth["write"])
    )
    assert "world file" in toml["message"] and "local" in toml["message"]


def test_the_client_and_the_cli_accept_a_mismatch(
    live_server: str,
    secrets: dict[str, str],
    bundle_factory: Any,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    import json

    from skillbank.cli import main

    other = _bundle(bundle_factory, **_other_world(episode_steps=99))
    save_bundle(other, tmp_path / "other.zip")
    with Client(live_server, token=secrets["write"]) as client:
        with pytest.raises(WorldError, match="episode handling"):
            client.register_skill(tmp_path / "other.zip")
        assert client.get_world("grid").world_fingerprint == get_world(GRID).fingerprint
    conn = ["--url", live_server, "--token", secrets["write"], "--json"]
    assert main(["skill", "register", str(tmp_path / "other.zip"), *conn]) == 1
    assert "episode handling" in capsys.readouterr().err
    status = main(
        ["skill", "register", str(tmp_path / "other.zip"), "--accept-world-mismatch", *conn]
    )
    out = capsys.readouterr().out
    assert status == 0
    assert json.loads(out)["world_warnings"][0]["code"] == "world_mismatch_accepted"
