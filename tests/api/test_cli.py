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
        "TAGS",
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
    live_server: str, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    status, _, err = _run(capsys, "skill", "show", "nope", "--url", live_server)
    assert status == 1 and err.startswith("error: no skill named 'nope'") and err.count("\n") == 1
    # a registry that never answers is waited for briefly (the wait: tests/api/test_client_connect)
    import skillbank.client

    class Brief(skillbank.client.Client):
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            super().__init__(*args, **{"connect_wait": 0.5, **kwargs})

    monkeypatch.setattr(skillbank.client, "Client", Brief)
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


def test_token_create_in_a_new_directory_creates_the_database(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("SKILLBANK_DATABASE_URL", raising=False)
    status, out, err = _run(capsys, "token", "create", "--scope", "write", "--quiet")
    assert status == 0, err
    assert out.strip().startswith("sbk_") and out.count("\n") == 1  # stdout: the secret only
    assert err == f"database: sqlite:///./skillbank.db ({tmp_path / 'skillbank.db'})\n"
    status, out, _ = _run(capsys, "token", "list", "--json")
    assert status == 0 and [t["scopes"] for t in json.loads(out)] == [["write"]]
    # the database is the server's: at head
    status, out, _ = _run(capsys, "db", "current", "--json")
    current = json.loads(out)
    assert current["current"] == current["head"]


def test_token_create_as_a_newcomer_runs_it(tmp_path: Path) -> None:
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if not k.startswith("SKILLBANK_")}
    env["PYTHONPATH"] = str(Path(__file__).resolve().parents[2])
    done = subprocess.run(
        [sys.executable, "-m", "skillbank", "token", "create", "--scope", "read", "--quiet"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("sbk_") and len(done.stdout.split()) == 1
    assert "database: sqlite:///./skillbank.db" in done.stderr
    assert (tmp_path / "skillbank.db").stat().st_size > 0


def test_token_commands_on_a_database_not_at_head(
    database_url: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """SQLite is brought to head as `serve` does; PostgreSQL is refused until `db upgrade`."""
    status, out, err = _run(
        capsys, "token", "create", "--scope", "read", "--database-url", database_url
    )
    if database_url.startswith("sqlite"):
        assert status == 0 and "sbk_" in out
    else:
        assert status == 1 and out == ""
        assert "run `skillbank db upgrade`" in err and "before `skillbank token create`" in err
    assert err.startswith("database: ")


def test_a_schema_refusal_names_the_command(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import skillbank.api.app as app_module
    from skillbank.errors import DatabaseError

    def refuse(_registry: Any) -> None:
        raise DatabaseError("not at head; before `skillbank serve`", current=None, head="abc123")

    monkeypatch.setattr(app_module, "prepare_database", refuse)
    url = "postgresql+psycopg://someone:hunter2@db.example/registry"
    monkeypatch.setenv("SKILLBANK_DATABASE_URL", url)
    status, _, err = _run(capsys, "token", "list")
    assert status == 1
    assert err.splitlines() == [
        "database: postgresql+psycopg://someone:***@db.example/registry",
        "error: the database schema is at nothing (empty database), not at head abc123; run "
        "`skillbank db upgrade` (with the same SKILLBANK_DATABASE_URL or --database-url) "
        "before `skillbank token list`",
    ]


def test_serve_prints_where_the_api_and_its_docs_are(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import uvicorn

    ran: dict[str, Any] = {}
    monkeypatch.setattr(uvicorn, "run", lambda app, **kwargs: ran.update(kwargs))
    url = f"sqlite:///{tmp_path / 'serve.db'}"
    where = (
        "skillbank API at http://127.0.0.1:8123/api/v1, docs at http://127.0.0.1:8123/api/v1/docs"
    )
    serve = ["serve", "--port", "8123", "--database-url", url]
    from skillbank.api.protocol import SkillbankH11Protocol, httptools_available

    http: type = SkillbankH11Protocol
    if httptools_available():
        from skillbank.api.protocol_httptools import SkillbankHttpToolsProtocol

        http = SkillbankHttpToolsProtocol
    protocol = {"http": http, "h11_max_incomplete_event_size": 16 * 1024}
    status, _, err = _run(capsys, *serve, "--workers", "1")
    assert status == 0
    assert ran == {"host": "127.0.0.1", "port": 8123, "log_level": "info", **protocol}
    assert err.splitlines() == [f"database: {url}", where]
    ran.clear()
    # on Linux a supervisor of its own: one SO_REUSEPORT socket per process
    import skillbank.api.serve as serving

    supervised: list[tuple[Any, ...]] = []
    monkeypatch.setattr(serving, "run_processes", lambda *args: supervised.append(args))
    monkeypatch.setattr(serving, "reuse_port_available", lambda: True)
    status, _, err = _run(capsys, *serve, "--workers", "3")
    assert status == 0 and not ran
    assert supervised == [(3, "127.0.0.1", 8123, "info", protocol)]
    assert err.splitlines() == [f"database: {url}", f"{where} (3 processes)"]
    # elsewhere uvicorn's supervisor, the processes sharing one socket
    monkeypatch.setattr(serving, "reuse_port_available", lambda: False)
    status, _, err = _run(capsys, *serve, "--workers", "3")
    assert status == 0 and ran == {
        "host": "127.0.0.1",
        "port": 8123,
        "log_level": "info",
        "factory": True,
        "workers": 3,
        **protocol,
    }
    assert err.splitlines() == [f"database: {url}", f"{where} (3 processes)"]
    assert _run(capsys, *serve, "--workers", "0")[0] != 0


def test_serve_runs_the_http_parser_of_the_settings(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import uvicorn

    from skillbank.api import protocol
    from skillbank.api.protocol import SkillbankH11Protocol

    ran: dict[str, Any] = {}
    monkeypatch.setattr(uvicorn, "run", lambda app, **kwargs: ran.update(kwargs))
    serve = ["serve", "--workers", "1", "--database-url", f"sqlite:///{tmp_path / 's.db'}"]
    monkeypatch.setenv("SKILLBANK_MAX_HEADER_BYTES", "4096")
    monkeypatch.setenv("SKILLBANK_HTTP_PARSER", "h11")
    assert _run(capsys, *serve)[0] == 0
    assert ran["http"] is SkillbankH11Protocol and ran["h11_max_incomplete_event_size"] == 4096
    # without httptools, auto falls back to h11 and asking for httptools is an error
    monkeypatch.setattr(protocol, "httptools_available", lambda: False)
    monkeypatch.setenv("SKILLBANK_HTTP_PARSER", "auto")
    ran.clear()
    assert _run(capsys, *serve)[0] == 0 and ran["http"] is SkillbankH11Protocol
    monkeypatch.setenv("SKILLBANK_HTTP_PARSER", "httptools")
    status, _, err = _run(capsys, *serve)
    assert status != 0 and "httptools is not installed" in err


def _leaf_parsers(parser: Any, path: tuple[str, ...] = ()) -> Any:
    import argparse

    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield path, parser
    for sub in subs:
        for name, child in sub.choices.items():
            yield from _leaf_parsers(child, (*path, name))


def test_every_option_has_help_and_shows_its_default(monkeypatch: pytest.MonkeyPatch) -> None:
    import argparse

    monkeypatch.setenv("SKILLBANK_TOKEN", "sbk_not_for_your_eyes")
    leaves = list(_leaf_parsers(build_parser()))
    assert len(leaves) > 20
    for path, parser in leaves:
        text = " ".join(parser.format_help().split())
        assert "sbk_not_for_your_eyes" not in text, path
        for action in parser._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            assert action.help, (path, action.dest)
            shown = action.default not in (None, False, [], "", argparse.SUPPRESS)
            if action.option_strings and shown and "default:" not in action.help:
                assert f"(default: {action.default})" in text, (path, action.dest)
    serve = dict(leaves)[("serve",)]
    text = " ".join(serve.format_help().split())
    assert "(default: $SKILLBANK_PORT, else 8000)" in text
    assert "(default: $SKILLBANK_HOST, else 127.0.0.1)" in text
    assert "(default: info)" in text
    listing = " ".join(dict(leaves)[("skill", "list")].format_help().split())
    assert "--url URL the registry's base URL (default: $SKILLBANK_URL" in listing
    assert "--token TOKEN API token (default: $SKILLBANK_TOKEN" in listing
    assert "(default: 50)" in listing


def test_top_level_help_documents_the_environment(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as done:
        main(["--help"])
    assert done.value.code == 0
    out = capsys.readouterr().out
    epilog = out[out.index("environment:") :]
    for name in ("SKILLBANK_URL", "SKILLBANK_TOKEN", "SKILLBANK_DATABASE_URL"):
        assert f"\n  {name} " in epilog
    assert "sqlite:///./skillbank.db" in epilog and "http://127.0.0.1:8000" in epilog


def test_pydantic_errors_are_field_and_message(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import sys
    import types

    from pydantic import BaseModel, Field

    import skillbank.cli as cli

    class Thing(BaseModel):
        name: str = Field(pattern=r"^[a-z]+$")
        size: int

    def command(_args: Any) -> int:
        Thing.model_validate({"name": "A B", "size": "big"})
        return 0

    module = types.ModuleType("thing_commands")
    module.register = lambda groups: groups[""].add_parser("thing").set_defaults(func=command)  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "thing_commands", module)
    monkeypatch.setattr(cli, "COMMAND_MODULES", [*cli.COMMAND_MODULES, "thing_commands"])
    status, _, err = _run(capsys, "thing")
    assert status == 1
    assert err == (
        "error: invalid Thing: name: String should match pattern '^[a-z]+$', got 'A B'; "
        "size: Input should be a valid integer, unable to parse string as an integer, "
        "got 'big'\n"
    )
    # settings from the environment say which variable
    monkeypatch.setenv("SKILLBANK_PORT", "99999")
    status, _, err = _run(capsys, "serve")
    assert status == 1 and err.startswith("error: invalid settings (SKILLBANK_<SETTING>")
    assert "port: Input should be less than or equal to 65535, got '99999'" in err
    assert "pydantic.dev" not in err and err.count("\n") == 1
