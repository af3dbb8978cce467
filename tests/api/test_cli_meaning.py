"""`skillbank skill find` and `skillbank compose --spec` against a server."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from skillbank.cli import main
from skillbank.skills.bundle import save_bundle


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    status = main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


@pytest.fixture
def conn(
    live_server: str, secrets: dict[str, str], bundle_factory: Any, tmp_path: Path
) -> list[str]:
    conn = ["--url", live_server, "--token", secrets["write"]]
    for name, spec in [("phi1", "F r & F g"), ("phi2", "F b"), ("gr", "F(g & F r) | F(r & F g)")]:
        save_bundle(bundle_factory(name=name, spec=spec), tmp_path / f"{name}.zip")
        assert main(["skill", "register", str(tmp_path / f"{name}.zip"), *conn]) == 0
    return conn


def test_skill_find(conn: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    capsys.readouterr()
    status, out, err = _run(capsys, "skill", "find", "F g & F r", "--world", "grid", *conn)
    assert status == 0, err
    lines = out.splitlines()
    assert lines[0].split() == ["NAME", "VERSION", "RELATION", "SPEC", "FINGERPRINT"]
    assert [line.split()[:3] for line in lines[1:]] == [
        ["gr", "1", "equivalent"],
        ["phi1", "1", "equivalent"],
    ]
    status, out, _ = _run(
        capsys, "skill", "find", "F b | F g", "--world", "grid", "--implies", "--json", *conn
    )
    assert status == 0
    assert sorted(m["name"] for m in json.loads(out)["matches"]) == ["gr", "phi1", "phi2"]
    status, _, err = _run(capsys, "skill", "find", "F (r", "--world", "grid", *conn)
    assert status == 1 and err.startswith("error: ") and "column" in err


def test_compose_by_spec(conn: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    capsys.readouterr()
    status, out, err = _run(
        capsys, "compose", "--spec", "F b & F r & F g", "--world", "grid", "--json", *conn
    )
    assert status == 0, err
    composition = json.loads(out)
    assert composition["formula"] == "phi2@1 & gr@1"  # gr is the newest of the equal two
    assert composition["by_spec"]["proof"]["equivalent"] is True
    status, _, err = _run(capsys, "compose", "--spec", "F b & G !r", "--world", "grid", *conn)
    assert status == 1 and "no skill for G !r " in err
    status, _, err = _run(capsys, "compose", "phi1", "--spec", "F r", "--world", "grid", *conn)
    assert status == 1 and "FORMULA" in err


def test_compose_along_the_automaton_with_a_dry_run(
    conn: list[str], capsys: pytest.CaptureFixture[str], bundle_factory: Any, tmp_path: Path
) -> None:
    spec = ["--spec", "F(b & F(r & F g))", "--world", "grid"]
    status, _, err = _run(capsys, "compose", *spec, "--temporal", "--dry-run", *conn)
    # phi2 leads out of the start, but nothing stored pursues r: only F r is missing
    assert status == 1 and "no skill for F r " in err, err
    for name, one in [("reach_r", "F r"), ("reach_g", "F g")]:
        save_bundle(bundle_factory(name=name, spec=one), tmp_path / f"{name}.zip")
        assert main(["skill", "register", str(tmp_path / f"{name}.zip"), *conn]) == 0
    capsys.readouterr()
    status, _, err = _run(capsys, "compose", *spec, *conn)
    assert status == 1 and "no combination" in err
    status, out, err = _run(capsys, "compose", *spec, "--temporal", "--dry-run", *conn)
    assert status == 0, err
    lines = out.splitlines()
    assert "(temporal)" in lines[0]
    kinds = [line.split()[2] for line in lines[1:]]
    assert sorted(kinds) == ["exact", "final", "option", "option"], out
    status, out, _ = _run(capsys, "compose", *spec, "--temporal", "--dry-run", "--json", *conn)
    assert status == 0 and json.loads(out)["mode"] == "temporal"
    status, out, err = _run(capsys, "compose", *spec, "--temporal", "--json", *conn)
    assert status == 0, err
    assert json.loads(out)["options"]["temporal"] == "F(b & F(r & F g))"
    status, _, err = _run(capsys, "compose", "phi1", "--dry-run", *conn)
    assert status == 1 and "--spec" in err
