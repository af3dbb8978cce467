"""The ``skillbank`` command.

Commands are grouped (``db``, ``skill``, ``token``); each leaf sets ``func(args) -> int``.
Other modules add commands by being listed in :data:`COMMAND_MODULES`: each exposes
``register(groups)`` where ``groups`` maps ``""`` (top level) and every group name to its
``argparse`` sub-parsers, e.g. ``groups["skill"].add_parser("export")``. Use
:func:`add_output_options` and :func:`emit` for the common ``--json`` / table output.

Errors are printed as one line on stderr with a non-zero exit status, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import json
import logging
import os
import sys
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from skillbank.errors import SkillbankError

logger = logging.getLogger(__name__)

#: Modules contributing commands (``register(groups)``), imported when the parser is built.
COMMAND_MODULES: list[str] = ["skillbank.cli_skills", "skillbank.cli_compose", "skillbank.cli_zoo"]

Groups = dict[str, "argparse._SubParsersAction[argparse.ArgumentParser]"]
DEFAULT_URL = "http://127.0.0.1:8000"


# -- output --------------------------------------------------------------------------------


def add_output_options(parser: argparse.ArgumentParser) -> None:
    """``--json`` for machine-readable output."""
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")


def format_table(rows: Sequence[Mapping[str, Any]], columns: Sequence[str]) -> str:
    """A plain text table of ``rows`` restricted to ``columns``."""
    cells = [[_cell(row.get(c)) for c in columns] for row in rows]
    widths = [max([len(c), *(len(r[i]) for r in cells)]) for i, c in enumerate(columns)]
    lines = ["  ".join(c.upper().ljust(w) for c, w in zip(columns, widths, strict=True))]
    lines += ["  ".join(v.ljust(w) for v, w in zip(r, widths, strict=True)) for r in cells]
    return "\n".join(line.rstrip() for line in lines)


def _cell(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, list | tuple):
        return ",".join(_cell(v) for v in value) or "-"
    if isinstance(value, dict):
        return ",".join(f"{k}={_cell(v)}" for k, v in value.items()) or "-"
    return str(value)


def emit(
    args: argparse.Namespace, data: Any, rows: Sequence[Mapping[str, Any]], columns: Sequence[str]
) -> None:
    """Print ``data`` as JSON with ``--json``, else ``rows`` as a table."""
    if getattr(args, "json", False):
        print(json.dumps(data, indent=2, sort_keys=True, default=str))
    else:
        print(format_table(rows, columns))


def _dump(model: Any) -> Any:
    return model.model_dump(mode="json")


# -- settings and clients -----------------------------------------------------------------


def _settings(args: argparse.Namespace) -> Any:
    from skillbank.config import Settings

    overrides = {"database_url": args.database_url} if getattr(args, "database_url", None) else {}
    return Settings(**overrides)


def _client(args: argparse.Namespace) -> Any:
    from skillbank.client import Client

    return Client(args.url, token=args.token)


def add_client_options(parser: argparse.ArgumentParser) -> None:
    """``--url`` and ``--token`` (defaults from SKILLBANK_URL and SKILLBANK_TOKEN)."""
    parser.add_argument("--url", default=os.environ.get("SKILLBANK_URL", DEFAULT_URL))
    parser.add_argument("--token", default=os.environ.get("SKILLBANK_TOKEN"))
    add_output_options(parser)


def _add_db_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--database-url", help="overrides SKILLBANK_DATABASE_URL")


# -- serve and db -------------------------------------------------------------------------


def cmd_serve(args: argparse.Namespace) -> int:
    """Run the API with uvicorn."""
    import uvicorn

    from skillbank.api import create_app
    from skillbank.api.protocol import SkillbankH11Protocol

    settings = _settings(args)
    app = create_app(settings)
    uvicorn.run(
        app,
        host=args.host or settings.host,
        port=args.port or settings.port,
        log_level=args.log_level,
        http=SkillbankH11Protocol,
        h11_max_incomplete_event_size=settings.max_header_bytes,
    )
    return 0


def _database(args: argparse.Namespace) -> Any:
    from skillbank.registry import Database

    settings = _settings(args)
    return Database(settings.database_url, busy_timeout_ms=settings.sqlite_busy_timeout_ms)


def cmd_db(args: argparse.Namespace) -> int:
    """db upgrade | downgrade | current | gc."""
    from skillbank.registry import BlobStore, migrate
    from skillbank.registry.scratch import ScratchDir, temp_dir_of

    db = _database(args)
    try:
        if args.db_command == "upgrade":
            migrate.upgrade(db, args.revision)
        elif args.db_command == "downgrade":
            migrate.downgrade(db, args.revision)
        elif args.db_command == "gc":
            settings = _settings(args)
            grace = (
                settings.blob_gc_grace_seconds if args.grace_seconds is None else args.grace_seconds
            )
            report = BlobStore(db, settings.chunk_size).gc(grace)
            cleaned = ScratchDir(temp_dir_of(settings)).clean()
            removed = {
                "blobs_removed": report.blobs_removed,
                "bytes_removed": report.bytes_removed,
                "temp_files_removed": cleaned.files_removed,
                "temp_bytes_removed": cleaned.bytes_removed,
            }
            emit(args, removed, [removed], list(removed))
            return 0
        data = {"current": migrate.current_revision(db), "head": migrate.head_revision()}
        emit(args, data, [data], ["current", "head"])
        return 0
    finally:
        db.dispose()


# -- skills -------------------------------------------------------------------------------

_VERSION_COLUMNS = [
    "name",
    "version",
    "spec",
    "world_id",
    "algorithm",
    "aliases",
    "archived",
    "bundle_sha256",
]


def cmd_skill(args: argparse.Namespace) -> int:
    """skill register | list | show | download."""
    with _client(args) as client:
        if args.skill_command == "register":
            v = client.register_skill(args.path)
            emit(args, _dump(v), [_dump(v)], _VERSION_COLUMNS)
        elif args.skill_command == "list":
            page = client.list_skills(
                world=args.world,
                predicate=args.predicate,
                prefix=args.prefix,
                offset=args.offset,
                limit=args.limit,
            )
            rows = [_dump(s) for s in page.data]
            emit(args, _dump(page), rows, ["name", "latest", "spec", "world_ids", "aliases"])
        elif args.skill_command == "show":
            if args.version is None:
                skill = client.get_skill(args.name)
                rows = [{"name": skill.name, **_dump(v)} for v in skill.versions]
                emit(
                    args,
                    _dump(skill),
                    rows,
                    ["name", "version", "version_label", "created_at", "archived", "bundle_sha256"],
                )
            else:
                v = client.get_version(args.name, args.version)
                emit(args, _dump(v), [_dump(v)], _VERSION_COLUMNS)
        else:
            path = client.download_bundle(args.name, args.version, args.dest)
            data = {"path": str(path), "size": path.stat().st_size}
            emit(args, data, [data], ["path", "size"])
    return 0


def cmd_token(args: argparse.Namespace) -> int:
    """token create | list | revoke (directly on the database)."""
    from skillbank.registry import tokens

    db = _database(args)
    try:
        if args.token_command == "create":
            secret, info = tokens.create_token(db, args.scope, args.name)
            data = {
                "id": info.id,
                "name": info.name,
                "scopes": sorted(info.scopes),
                "token": secret,
            }
            if args.quiet:
                print(secret)  # for TOKEN=$(skillbank token create ... --quiet)
            else:
                emit(args, data, [data], ["id", "name", "scopes", "token"])
        elif args.token_command == "list":
            rows = [
                {
                    "id": t.id,
                    "name": t.name,
                    "scopes": sorted(t.scopes),
                    "created_at": t.created_at.isoformat(),
                }
                for t in tokens.list_tokens(db)
            ]
            emit(args, rows, rows, ["id", "name", "scopes", "created_at"])
        else:
            tokens.revoke_token(db, args.id)
            emit(args, {"revoked": args.id}, [{"revoked": args.id}], ["revoked"])
        return 0
    finally:
        db.dispose()


# -- parser -------------------------------------------------------------------------------


def _register_builtin(groups: Groups) -> None:
    top = groups[""]
    serve = top.add_parser("serve", help="run the REST API")
    serve.add_argument("--host")
    serve.add_argument("--port", type=int)
    serve.add_argument("--log-level", default="info")
    _add_db_option(serve)
    serve.set_defaults(func=cmd_serve)

    db = top.add_parser("db", help="database schema and maintenance")
    groups["db"] = db_sub = db.add_subparsers(dest="db_command", required=True, metavar="COMMAND")
    for name, default, text in (
        ("upgrade", "head", "migrate up"),
        ("downgrade", "-1", "migrate down"),
    ):
        p = db_sub.add_parser(name, help=text)
        p.add_argument("--revision", default=default)
        _add_db_option(p)
        add_output_options(p)
        p.set_defaults(func=cmd_db)
    for name, text in (
        ("current", "show the schema revision"),
        ("gc", "remove blobs no version uses and temporary files of killed servers"),
    ):
        p = db_sub.add_parser(name, help=text)
        _add_db_option(p)
        add_output_options(p)
        p.set_defaults(func=cmd_db)
        if name == "gc":
            p.add_argument("--grace-seconds", type=float, help="spare blobs touched this recently")

    skill = top.add_parser("skill", help="register, list, show and download skills")
    groups["skill"] = skill_sub = skill.add_subparsers(
        dest="skill_command", required=True, metavar="COMMAND"
    )
    p = skill_sub.add_parser("register", help="upload a bundle (zip or directory)")
    p.add_argument("path")
    p = skill_sub.add_parser("list", help="list skills")
    p.add_argument("--world")
    p.add_argument("--predicate")
    p.add_argument("--prefix")
    p.add_argument("--offset", type=int, default=0)
    p.add_argument("--limit", type=int, default=50)
    p = skill_sub.add_parser("show", help="a skill, or one version with --version")
    p.add_argument("name")
    p.add_argument("--version")
    p = skill_sub.add_parser("download", help="download a version's bundle zip")
    p.add_argument("name")
    p.add_argument("--version", default="latest")
    p.add_argument("--dest", default=".")
    for leaf in skill_sub.choices.values():
        add_client_options(leaf)
        leaf.set_defaults(func=cmd_skill)

    token = top.add_parser("token", help="API tokens")
    groups["token"] = token_sub = token.add_subparsers(
        dest="token_command", required=True, metavar="COMMAND"
    )
    p = token_sub.add_parser("create", help="create a token (the secret is shown once)")
    p.add_argument("--scope", action="append", required=True, choices=["read", "write", "admin"])
    p.add_argument("--name", default="")
    p.add_argument("--quiet", action="store_true", help="print only the secret")
    token_sub.add_parser("list", help="tokens that are not revoked")
    p = token_sub.add_parser("revoke", help="revoke a token by id")
    p.add_argument("id", type=int)
    for leaf in token_sub.choices.values():
        _add_db_option(leaf)
        add_output_options(leaf)
        leaf.set_defaults(func=cmd_token)


def build_parser(modules: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The full parser: built-in commands, then those of ``modules`` (:data:`COMMAND_MODULES`)."""
    parser = argparse.ArgumentParser(
        prog="skillbank", description="skillbank: TLTL skills registry"
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    groups: Groups = {"": parser.add_subparsers(dest="command", required=True, metavar="COMMAND")}
    _register_builtin(groups)
    for name in COMMAND_MODULES if modules is None else modules:
        register: Callable[[Groups], None] = importlib.import_module(name).register
        register(groups)
    return parser


def _one_line(text: str) -> str:
    return " ".join(part.strip() for part in str(text).splitlines() if part.strip())


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``skillbank``; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        status: int = args.func(args)
        return status
    except SkillbankError as exc:
        print(f"error: {_one_line(exc.message)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # the CLI never shows a traceback; -v logs it
        import httpx

        logger.debug("unexpected error", exc_info=exc)
        if isinstance(exc, httpx.TransportError):
            print(f"error: cannot reach the registry: {_one_line(str(exc))}", file=sys.stderr)
        else:
            print(f"error: {type(exc).__name__}: {_one_line(str(exc))}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
