"""The residual index: registration stores every FSPA state's residual fingerprint, and the
catalog finds the live versions of a world having a state with a given residual."""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import sqlalchemy as sa

from skillbank.automata import to_fspa
from skillbank.automata.language import language_of
from skillbank.automata.progression import residual_fingerprint_of_formula, residual_formulas
from skillbank.automata.residual import residual_fingerprint, residual_fingerprints
from skillbank.registry.models import WorldRow
from skillbank.registry.residual_models import VersionResidualRow
from skillbank.registry.spec_catalog import RegistryCatalog
from skillbank.skills.bundle import SkillBundle, save_bundle
from skillbank.spec import parse
from skillbank.worlds import get_world

GRID = "skillbank/GridWorld-v0"


def _register(registry: Any, bundle: SkillBundle, tmp_path: Path) -> Any:
    path = tmp_path / f"{bundle.manifest.name}.zip"
    save_bundle(bundle, path)
    return registry.register_bundle(path)


def _stored(registry: Any, version_id: int) -> list[tuple[int, str, bool]]:
    with registry.session() as s:
        rows = s.execute(
            sa.select(
                VersionResidualRow.state,
                VersionResidualRow.fingerprint,
                VersionResidualRow.accepting,
            )
            .where(VersionResidualRow.version_id == version_id)
            .order_by(VersionResidualRow.state)
        ).all()
    return [(int(q), str(fp), bool(acc)) for q, fp, acc in rows]


def _tail_print() -> str:
    """The residual fingerprint of ``F g``'s initial state (non-accepting: it is re-entered)."""
    signature = get_world(GRID).signature
    lang = language_of(to_fspa(parse("F g", signature), signature))
    assert not lang.accepting[0]
    return residual_fingerprint(lang, 0)


def test_registration_stores_every_state_residual(
    registry: Any, bundle_factory: Any, tmp_path: Path
) -> None:
    bundle = bundle_factory(name="seq", spec="F(r & F g)")
    version = _register(registry, bundle, tmp_path)
    lang = language_of(
        to_fspa(parse("F(r & F g)", get_world(GRID).signature), get_world(GRID).signature)
    )
    expected = [
        (q, fp, bool(lang.accepting[q])) for q, fp in enumerate(residual_fingerprints(lang))
    ]
    assert _stored(registry, version.id) == expected
    assert len(expected) == 3


def test_a_state_after_r_serves_the_start_of_its_tail(
    registry: Any, bundle_factory: Any, tmp_path: Path
) -> None:
    seq = _register(registry, bundle_factory(name="seq", spec="F(r & F g)"), tmp_path)
    _register(registry, bundle_factory(name="blue", spec="F b"), tmp_path)
    catalog = RegistryCatalog(registry, GRID)
    tail = _tail_print()
    found = catalog.residuals([tail, "0" * 64])
    assert set(found) == {tail}
    [(candidate, state)] = found[tail]
    assert (candidate.name, candidate.version, candidate.version_id) == ("seq", 1, seq.id)
    signature = get_world(GRID).signature
    fspa = to_fspa(parse("F(r & F g)", signature), signature)
    r_only = sum(1 << i for i, atom in enumerate(fspa.atoms) if atom == "r")
    assert state == int(fspa.next_table[0, r_only]) != 0
    # the formula route finds the same rows: F(r & F g)'s states by their progressed formulas
    states = residual_formulas(parse("F(r & F g)", signature), signature)
    prints = [residual_fingerprint_of_formula(f, acc, signature) for f, acc in states]
    by_print = catalog.residuals(prints)
    assert sorted(q for fp in prints for _, q in by_print.get(fp, []) if _.name == "seq") == [
        0,
        1,
        2,
    ]


def test_newest_first_archived_and_other_worlds_left_out(
    registry: Any, bundle_factory: Any, tmp_path: Path
) -> None:
    old = _register(registry, bundle_factory(name="tail", spec="F g"), tmp_path)
    new = _register(registry, bundle_factory(name="tail", spec="F g", seed=1), tmp_path)
    seq = _register(registry, bundle_factory(name="seq", spec="F(r & F g)"), tmp_path)
    gone = _register(registry, bundle_factory(name="gone", spec="F g", seed=2), tmp_path)
    away = _register(registry, bundle_factory(name="away", spec="F g", seed=3), tmp_path)
    registry.archive_version("gone", gone.version)
    with registry.db.session(write=True) as s:
        grid = s.get_one(WorldRow, GRID)
        s.add(
            WorldRow(
                id="lab/Other-v0",
                signature=grid.signature,
                created_at=datetime.now(UTC),
                definition=grid.definition,
                world_fingerprint="1" * 64,
                package_versions={},
            )
        )
        s.flush()
        s.execute(
            sa.text("UPDATE skill_versions SET world_id = 'lab/Other-v0' WHERE id = :i"),
            {"i": away.id},
        )
    tail = _tail_print()
    found = RegistryCatalog(registry, GRID).residuals([tail])
    assert [(c.version_id, q) for c, q in found[tail]] == [
        (seq.id, found[tail][0][1]),
        (new.id, 0),
        (old.id, 0),
    ]
    other = RegistryCatalog(registry, "lab/Other-v0").residuals([tail])
    assert [(c.name, q) for c, q in other[tail]] == [("away", 0)]
    assert RegistryCatalog(registry, GRID).residuals([]) == {}


def test_rows_go_with_their_version(registry: Any, bundle_factory: Any, tmp_path: Path) -> None:
    version = _register(registry, bundle_factory(name="tail", spec="F g"), tmp_path)
    assert _stored(registry, version.id)
    with registry.db.session(write=True) as s:
        for table in ("version_predicates", "version_artifacts"):
            s.execute(sa.text(f"DELETE FROM {table} WHERE version_id = :i"), {"i": version.id})
        s.execute(sa.text("DELETE FROM skill_versions WHERE id = :i"), {"i": version.id})
    assert _stored(registry, version.id) == []
