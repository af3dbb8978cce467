"""The `skillbank` command: db, token and skill commands, tables and --json, one-line errors."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from skillbank.cli import build_parser, format_table, main
from skillbank.skills.bundle import save_bundle


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    status = main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


def test_db_commands(database_url: str, capsys: pytest.CaptureFixture[str]) -> None:
    db = ["--database-url", database_url]
    assert _run(capsys, "db", "upgrade", *db)[0] == 0
    status, out, _ = _run(capsys, "db", "current", "--json", *db)
    current = json.loads(out)
    assert status == 0 and current["current"] == current["head"]
    status, out, _ = _run(capsys, "db", "gc", "--grace-seconds", "0", *db)
    assert status == 0 and "BLOBS_REMOVED" in out
    assert _run(capsys, "db", "downgrade", "--revision", "base", *db)[0] == 0
    assert json.loads(_run(capsys, "db", "current", "--json", *db)[1])["current"] is None


def test_skill_commands_against_a_server(
    live_server: str,
    secrets: dict[str, str],
    bundle_factory: Any,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    digest = save_bundle(bundle_factory(), tmp_path / "b.zip")
    conn = ["--url", live_server, "--token", secrets["write"]]
    status, out, err = _run(capsys, "skill", "register", str(tmp_path / "b.zip"), *conn, "--json")
    assert status == 0, err
    assert json.loads(out)["bundle_sha256"] == digest
    status, out, _ = _run(capsys, "skill", "list", *conn)
    assert status == 0 and out.splitlines()[0].split() == [
        "NAME",
        "LATEST",
        "SPEC",
        "WORLD_IDS",
        "ALIASES",
    ]
    assert "reach_b" in out.splitlines()[1]
    status, out, _ = _run(capsys, "skill", "show", "reach_b", "--version", "1", *conn)
    assert status == 0 and digest in out
    status, out, _ = _run(
        capsys, "skill", "download", "reach_b", "--dest", str(tmp_path), *conn, "--json"
    )
    assert status == 0
    assert Path(json.loads(out)["path"]).read_bytes() == (tmp_path / "b.zip").read_bytes()


def test_errors_are_one_line_without_traceback(
    live_server: str, capsys: pytest.CaptureFixture[str]
) -> None:
    status, _, err = _run(capsys, "skill", "show", "nope", "--url", live_server)
    assert status == 1 and err.startswith("error: no skill named 'nope'") and err.count("\n") == 1
    status, _, err = _run(capsys, "skill", "list", "--url", "http://127.0.0.1:9")
    assert (
        status == 1
        and err.startswith("error: cannot reach the registry")
        and "Traceback" not in err
    )


def test_token_create_prints_the_secret_once(
    database_url: str, capsys: pytest.CaptureFixture[str]
) -> None:
    db = ["--database-url", database_url]
    _run(capsys, "db", "upgrade", *db)
    status, out, _ = _run(
        capsys, "token", "create", "--scope", "write", "--name", "ci", "--json", *db
    )
    created = json.loads(out)
    assert status == 0 and created["scopes"] == ["write"] and created["token"].startswith("sbk_")
    listed = json.loads(_run(capsys, "token", "list", "--json", *db)[1])
    assert [t["name"] for t in listed] == ["ci"] and "token" not in listed[0]
    status, out, _ = _run(capsys, "token", "create", "--scope", "read", "--quiet", *db)
    assert status == 0 and out.strip().startswith("sbk_") and len(out.strip().split()) == 1
    assert out.strip() != created["token"]


def test_parser_accepts_command_modules() -> None:
    import types

    module = types.ModuleType("extra_commands")

    def register(groups: dict[str, Any]) -> None:
        groups["skill"].add_parser("export").set_defaults(func=lambda args: 7)

    module.register = register  # type: ignore[attr-defined]
    import sys

    sys.modules["extra_commands"] = module
    try:
        args = build_parser(["extra_commands"]).parse_args(["skill", "export"])
        assert args.func(args) == 7
    finally:
        del sys.modules["extra_commands"]


def test_format_table_aligns_columns() -> None:
    table = format_table([{"a": 1, "b": ["x", "y"]}, {"a": 22, "b": None}], ["a", "b"])
    assert table.splitlines() == ["A   B", "1   x,y", "22  -"]
