"""Skill store: registration, lookups, listings, aliases, archiving, admission."""

from __future__ import annotations

import hashlib
import uuid
from pathlib import Path
from typing import Any

import pytest

from skillbank.errors import (
    ArtifactError,
    ConflictError,
    SkillNotFoundError,
    UnknownPredicateError,
    WorldError,
)
from skillbank.registry.models import CompositionOperandRow, CompositionRow
from skillbank.skills.bundle import SkillBundle, load_bundle, save_bundle


def _register(registry: Any, bundle: SkillBundle, tmp_path: Path, who: str | None = None) -> Any:
    path = tmp_path / f"{uuid.uuid4().hex}.zip"
    save_bundle(bundle, path)
    return registry.register_bundle(path, created_by=who)


def test_registered_bundle_is_served_byte_for_byte(
    registry: Any, bundle_factory: Any, tmp_path: Path
) -> None:
    bundle = bundle_factory(with_actor=True, replay_scale=500)
    digest = save_bundle(bundle, tmp_path / "b.zip")
    version = registry.register_bundle(tmp_path / "b.zip", created_by="alice")
    assert (version.name, version.version, version.created_by) == ("reach_b", 1, "alice")
    assert version.bundle_sha256 == digest
    served = b"".join(registry.iter_bundle(version))
    assert served == (tmp_path / "b.zip").read_bytes()
    assert hashlib.sha256(served).hexdigest() == digest
    middle = b"".join(registry.iter_bundle(version, 1000, 90_000))
    assert middle == served[1000:90_000]
    loaded = load_bundle(served)
    assert loaded.critic["table"].tobytes() == bundle.critic["table"].tobytes()


def test_registering_a_directory_gives_the_same_digest(
    registry: Any, bundle_factory: Any, tmp_path: Path
) -> None:
    digest = save_bundle(bundle_factory(), tmp_path / "dir")
    assert registry.register_bundle(tmp_path / "dir").bundle_sha256 == digest


def test_versions_are_numbered_per_name(registry: Any, bundle_factory: Any, tmp_path: Path) -> None:
    numbers = [_register(registry, bundle_factory(seed=i), tmp_path).version for i in range(3)]
    other = _register(registry, bundle_factory(name="reach_r", spec="F r"), tmp_path)
    assert numbers == [1, 2, 3]
    assert other.version == 1
    assert registry.get_version("reach_b", "latest").version == 3
    assert registry.get_version("reach_b", 2).version == 2
    assert registry.get_skill("reach_b").latest == 3


def test_spec_facts_are_derived(registry: Any, bundle_factory: Any, tmp_path: Path) -> None:
    version = _register(registry, bundle_factory(name="rg", spec="F r & F g"), tmp_path)
    assert version.predicates == ("g", "r")
    assert version.world_id == "skillbank/GridWorld-v0"
    assert version.critic["kind"] == "tabular"
    assert {a.role for a in version.artifacts} == {"manifest", "critic", "replay", "metrics"}


def test_listing_filters_and_pages(registry: Any, bundle_factory: Any, tmp_path: Path) -> None:
    for name, spec in [
        ("reach_b", "F b"),
        ("reach_r", "F r"),
        ("avoid_b", "G !b"),
        ("rg", "F r & F g"),
    ]:
        _register(registry, bundle_factory(name=name, spec=spec), tmp_path)
    assert [s.name for s in registry.list_skills().data] == ["avoid_b", "reach_b", "reach_r", "rg"]
    assert [s.name for s in registry.list_skills(predicate="b").data] == ["avoid_b", "reach_b"]
    assert [s.name for s in registry.list_skills(prefix="reach").data] == ["reach_b", "reach_r"]
    assert registry.list_skills(prefix="reach_%").count == 0  # LIKE wildcards are literal
    assert registry.list_skills(world="skillbank/Plates-v0").count == 0
    page = registry.list_skills(offset=1, limit=2)
    assert (page.count, [s.name for s in page.data]) == (4, ["reach_b", "reach_r"])


def test_unknown_names_suggest_close_matches(
    registry: Any, bundle_factory: Any, tmp_path: Path
) -> None:
    _register(registry, bundle_factory(), tmp_path)
    with pytest.raises(SkillNotFoundError, match="did you mean 'reach_b'") as err:
        registry.get_skill("reach_bb")
    assert err.value.close_matches == ["reach_b"]
    with pytest.raises(SkillNotFoundError, match="has no version '7'"):
        registry.get_version("reach_b", 7)


def test_find_skill_is_get_skill_or_none(
    registry: Any, bundle_factory: Any, tmp_path: Path
) -> None:
    _register(registry, bundle_factory(), tmp_path)
    assert registry.find_skill("reach_b") == registry.get_skill("reach_b")
    assert registry.find_skill("reach_bb") is None


def test_a_skill_read_alone_equals_the_skill_listed(
    registry: Any, bundle_factory: Any, tmp_path: Path
) -> None:
    """get_skill (one statement) and list_skills (per page) build the same skill."""
    for i in range(3):
        _register(registry, bundle_factory(seed=i), tmp_path)
    _register(registry, bundle_factory(name="reach_r", spec="F r"), tmp_path)
    registry.set_alias("reach_b", "production", 1)
    registry.set_alias("reach_b", "canary", 3)
    registry.set_alias("reach_r", "production", 1)
    registry.archive_version("reach_b", 3)
    listed = {s.name: s for s in registry.list_skills().data}
    for name in ("reach_b", "reach_r"):
        assert registry.get_skill(name) == listed[name]
    skill = registry.get_skill("reach_b")
    assert skill.aliases == {"canary": 3, "production": 1}
    assert [(v.version, v.archived) for v in skill.versions] == [(1, False), (2, False), (3, True)]
    assert skill.latest == 2
    assert registry.get_skill("reach_r").aliases == {"production": 1}


def test_aliases_move_and_resolve(registry: Any, bundle_factory: Any, tmp_path: Path) -> None:
    for i in range(2):
        _register(registry, bundle_factory(seed=i), tmp_path)
    registry.set_alias("reach_b", "production", 1)
    assert registry.get_version("reach_b", "production").version == 1
    registry.set_alias("reach_b", "production", 2)
    assert registry.get_version("reach_b", "production").version == 2
    assert registry.get_skill("reach_b").aliases == {"production": 2}
    with pytest.raises(ConflictError, match="reserved"):
        registry.set_alias("reach_b", "latest", 1)


def test_archiving_hides_from_latest_and_is_refused_while_composed(
    registry: Any, bundle_factory: Any, tmp_path: Path
) -> None:
    v1 = _register(registry, bundle_factory(seed=1), tmp_path)
    _register(registry, bundle_factory(seed=2), tmp_path)
    assert registry.archive_version("reach_b", 2).archived
    assert registry.get_version("reach_b", "latest").version == 1
    assert registry.get_version("reach_b", 2).archived  # still readable by number
    with registry.session(write=True) as s:
        s.add(CompositionRow(id="c1", formula="reach_b", canonical_key="k", method="m", options={}))
        s.flush()
        s.add(CompositionOperandRow(composition_id="c1", position=0, version_id=v1.id))
    with pytest.raises(ConflictError, match=r"used by composition\(s\) \['c1'\]"):
        registry.archive_version("reach_b", 1)
    assert not registry.get_version("reach_b", 1).archived


def test_fspa_other_than_the_specs_is_refused(
    registry: Any, bundle_factory: Any, tmp_path: Path
) -> None:
    wrong = bundle_factory(name="reach_r", spec="F r").manifest.fspa
    with pytest.raises(ArtifactError, match="FSPA differs"):
        _register(registry, bundle_factory(fspa=wrong), tmp_path)
    assert registry.list_skills().count == 0


def test_unknown_world_and_predicate_are_refused(
    registry: Any, bundle_factory: Any, tmp_path: Path
) -> None:
    bundle = bundle_factory()
    moved = bundle.manifest.model_copy(update={"world_id": "skillbank/GridWorld-v1"})
    with pytest.raises(WorldError, match="did you mean 'skillbank/GridWorld-v0'"):
        _register(registry, SkillBundle(moved, bundle.critic, None, bundle.replay), tmp_path)
    bad_spec = bundle.manifest.model_copy(update={"spec": "F bb"})
    with pytest.raises(UnknownPredicateError, match="did you mean 'b'"):
        _register(registry, SkillBundle(bad_spec, bundle.critic, None, bundle.replay), tmp_path)
    assert registry.list_skills().count == 0


def test_a_skill_is_read_while_every_shared_connection_is_held(
    registry: Any, bundle_factory: Any, tmp_path: Path
) -> None:
    """GET /skills/{name} reads in the event loop: it must never wait for a connection that
    thread-pool routes hold (it has a pool of its own)."""
    version = _register(registry, bundle_factory(), tmp_path)
    engine = registry.db.engine
    if registry.db.is_sqlite and engine.pool.__class__.__name__ == "StaticPool":
        pytest.skip("an in-memory database has one connection for everything")
    engine.pool._timeout = 0.5  # waiting for the shared pool fails fast instead of hanging
    held = []
    try:
        with pytest.raises(Exception, match="QueuePool limit"):
            while True:
                held.append(engine.connect())
        assert registry.get_skill(version.name).latest == version.version
    finally:
        for conn in held:
            conn.close()


def _end_the_loop_pool_connections(registry: Any, bundle_factory: Any, tmp_path: Path) -> None:
    """Register a skill, read it (the loop's pool then holds a connection), and have
    PostgreSQL end every other connection to the database, as a restart would."""
    import sqlalchemy as sa

    if registry.db.is_sqlite:
        pytest.skip("a PostgreSQL server's connections can be ended from outside")
    _register(registry, bundle_factory(), tmp_path)
    assert registry.find_skill("reach_b") is not None
    kill = sa.text(
        "SELECT count(pg_terminate_backend(pid)) FROM pg_stat_activity "
        "WHERE datname = current_database() AND pid <> pg_backend_pid()"
    )
    with registry.db.engine.connect() as conn:
        assert conn.execute(kill).scalar_one() >= 1


def test_a_read_after_idling_survives_the_death_of_its_pooled_connection(
    registry: Any, bundle_factory: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from skillbank.registry import db as db_module

    _end_the_loop_pool_connections(registry, bundle_factory, tmp_path)
    monkeypatch.setattr(db_module, "LOOP_PING_AFTER_IDLE_S", 0.0)  # every reuse is after idling
    assert registry.find_skill("reach_b") == registry.get_skill("reach_b")


def test_a_read_right_after_use_survives_the_death_of_its_pooled_connection(
    registry: Any, bundle_factory: Any, tmp_path: Path
) -> None:
    # a connection used within the idle threshold is not pinged: when the database ended it
    # meanwhile (a restart), the read finds it dead and runs once more on a new connection
    import sqlalchemy as sa

    _end_the_loop_pool_connections(registry, bundle_factory, tmp_path)
    assert registry.find_skill("reach_b") == registry.get_skill("reach_b")
    statements = []

    def failing(conn: sa.Connection) -> None:
        statements.append(conn)
        conn.execute(sa.text("SELECT no_such_column FROM skills"))

    with pytest.raises(sa.exc.ProgrammingError):  # an error of the statement is not retried
        registry.db.read(failing)
    assert len(statements) == 1
