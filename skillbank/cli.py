"""The ``skillbank`` command.

Commands are grouped (``db``, ``skill``, ``token``); each leaf sets ``func(args) -> int``.
Other modules add commands by being listed in :data:`COMMAND_MODULES`: each exposes
``register(groups)`` where ``groups`` maps ``""`` (top level) and every group name to its
``argparse`` sub-parsers, e.g. ``groups["skill"].add_parser("export")``. Use
:func:`add_output_options` and :func:`emit` for the common ``--json`` / table output.

Errors are printed as one line on stderr with a non-zero exit status, never a traceback;
pydantic's validation errors as ``field: message``
(:func:`skillbank.errors.format_validation_error`).
Every parser is a :class:`Parser`, whose help shows each option's default. Wherever a command
takes a world (``args.world``: ``train WORLD``, ``--world``), an existing ``*.toml`` path is a
world file and anything else a world id or alias (:func:`resolve_world_argument`, run before
the command): a local command gets the file's world id, its world added to this process's
catalog; a command that talks to a server refuses the file, saying why. Commands that open
the registry database directly use :func:`open_registry`: it says on stderr which database it
opened and brings it to the schema the server needs.
"""

from __future__ import annotations

import argparse
import importlib
import json
import logging
import os
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, cast

from skillbank.errors import ConfigError, DatabaseError, SkillbankError, format_validation_error

logger = logging.getLogger(__name__)

#: Modules contributing commands (``register(groups)``), imported when the parser is built.
COMMAND_MODULES: list[str] = [
    "skillbank.cli_skills",
    "skillbank.cli_compose",
    "skillbank.cli_zoo",
    "skillbank.cli_worlds",
    "skillbank.cli_trainings",
    "skillbank.cli_catalog",
    "skillbank.cli_export",
]

Groups = dict[str, "argparse._SubParsersAction[argparse.ArgumentParser]"]
DEFAULT_URL = "http://127.0.0.1:8000"
#: Where ``skillbank serve`` mounts the API, and its interactive docs below it.
API_PATH = "/api/v1"
DOCS_PATH = f"{API_PATH}/docs"


# -- parsers ---------------------------------------------------------------------------------


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Help that ends each option with ``(default: ...)`` when it has a default worth showing.

    Options whose help already says ``default:`` (those read from the environment, whose value
    may be a secret) and those defaulting to nothing (``None``, ``False``, ``[]``, ``""``) are
    left as they are. Descriptions and epilogs keep their own line breaks.
    """

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        default = action.default
        if (
            "%(default)" in text
            or "default:" in text
            or default is None
            or default is False
            or default == []
            or default == ""
            or default is argparse.SUPPRESS
        ):
            return text
        if action.option_strings or action.nargs in (argparse.OPTIONAL, argparse.ZERO_OR_MORE):
            return f"{text} (default: %(default)s)" if text else "(default: %(default)s)"
        return text


class Parser(argparse.ArgumentParser):
    """An argument parser with :class:`HelpFormatter`; its sub-parsers are ``Parser`` too.

    :meth:`lazy_help` sets an option's help text when help is shown, for texts generated from
    modules too slow to import on every command.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)
        self._on_help: list[Callable[[], None]] = []

    def on_help(self, hook: Callable[[], None]) -> None:
        """Run ``hook`` before this parser's help is first formatted."""
        self._on_help.append(hook)

    def lazy_help(self, action: argparse.Action, text: Callable[[], str]) -> None:
        """Set ``action.help`` to ``text()`` when this parser's help is formatted."""

        def hook() -> None:
            action.help = text().replace("%", "%%")

        self.on_help(hook)

    def format_help(self) -> str:
        """The help text, after running the hooks that fill it in (once)."""
        hooks, self._on_help = self._on_help, []
        for hook in hooks:
            hook()
        return super().format_help()


def lazy_help(
    parser: argparse.ArgumentParser, action: argparse.Action, text: Callable[[], str]
) -> None:
    """:meth:`Parser.lazy_help`, or the text now for a plain ``ArgumentParser``."""
    if isinstance(parser, Parser):
        parser.lazy_help(action, text)
    else:
        action.help = text().replace("%", "%%")


def setting_default(name: str) -> Any:
    """The default of a :class:`skillbank.config.Settings` field (for help texts)."""
    from skillbank.config import Settings

    return Settings.model_fields[name].default


ENVIRONMENT = """\
environment:
  SKILLBANK_URL           the registry the client commands (skill, compose, compositions,
                          policy, validate, zoo register) talk to; --url overrides it
                          (default {url})
  SKILLBANK_TOKEN         their API token (create one with `skillbank token create --scope
                          write --quiet`); --token overrides it
  SKILLBANK_DATABASE_URL  the database that serve, worker, db and token open directly;
                          --database-url overrides it (default {database},
                          a file in the current directory)
  SKILLBANK_WORLD_PATH    world files (or directories of them, separated by :) this process
                          knows beside the built-in worlds; a command taking a world also
                          takes a world file's path (local commands only)
  SKILLBANK_<SETTING>     any other setting of skillbank.config.Settings (e.g. SKILLBANK_PORT)
"""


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


def load_settings(args: argparse.Namespace, **extra: Any) -> Any:
    """The settings from the environment, with ``--database-url`` and ``extra`` over them."""
    from pydantic import ValidationError

    from skillbank.config import Settings

    overrides = {"database_url": args.database_url} if getattr(args, "database_url", None) else {}
    try:
        return Settings(**overrides, **extra)
    except ValidationError as exc:
        raise ConfigError(
            format_validation_error(exc, "settings (SKILLBANK_<SETTING> environment variables)")
        ) from None


def _client(args: argparse.Namespace) -> Any:
    from skillbank.client import Client

    return Client(args.url, token=args.token)


def add_client_options(parser: argparse.ArgumentParser) -> None:
    """``--url`` and ``--token`` (defaults from SKILLBANK_URL and SKILLBANK_TOKEN)."""
    parser.add_argument(
        "--url",
        default=os.environ.get("SKILLBANK_URL", DEFAULT_URL),
        help=f"the registry's base URL (default: $SKILLBANK_URL, else {DEFAULT_URL})",
    )
    parser.add_argument(
        "--token",
        default=os.environ.get("SKILLBANK_TOKEN"),
        help="API token (default: $SKILLBANK_TOKEN, else none: anonymous reads only); "
        "`skillbank token create --quiet` makes one",
    )
    add_output_options(parser)


def add_database_option(parser: argparse.ArgumentParser) -> None:
    """``--database-url`` (default from SKILLBANK_DATABASE_URL)."""
    action = parser.add_argument("--database-url", help="SQLAlchemy URL of the registry database")
    lazy_help(
        parser,
        action,
        lambda: (
            "SQLAlchemy URL of the registry database (default: $SKILLBANK_DATABASE_URL, "
            f"else {setting_default('database_url')}, relative to the current directory)"
        ),
    )


_add_db_option = add_database_option


def describe_database(url: str) -> str:
    """The database URL without its password; a relative SQLite file also as absolute path."""
    import sqlalchemy as sa

    parsed = sa.make_url(url)
    text = parsed.render_as_string(hide_password=True)
    path = parsed.database
    local = parsed.get_backend_name() == "sqlite" and path not in (None, "", ":memory:")
    if local and not Path(str(path)).is_absolute():
        text += f" ({Path(str(path)).resolve()})"
    return text


def announce_database(settings: Any) -> None:
    """Say on stderr which database a command opens (stdout stays the command's output)."""
    print(f"database: {describe_database(settings.database_url)}", file=sys.stderr)


def open_registry(args: argparse.Namespace, command: str, settings: Any = None) -> Any:
    """The registry on the settings' database, at the schema the server needs.

    Says on stderr which database it is, then prepares it as ``skillbank serve`` does
    (:func:`skillbank.api.app.prepare_database`): SQLite is created or upgraded to head,
    PostgreSQL not at head is refused with the ``skillbank db upgrade`` to run.
    """
    from skillbank.api.app import prepare_database
    from skillbank.registry import Registry

    settings = settings or load_settings(args)
    announce_database(settings)
    registry = Registry.from_settings(settings)
    try:
        prepare_database(registry)
    except DatabaseError as exc:
        registry.db.dispose()
        if "head" not in exc.details:
            raise
        current = exc.details.get("current")
        raise DatabaseError(
            f"the database schema is at {current or 'nothing (empty database)'}, not at head "
            f"{exc.details['head']}; run `skillbank db upgrade` (with the same "
            f"SKILLBANK_DATABASE_URL or --database-url) before `skillbank {command}`",
            **exc.details,
        ) from None
    return registry


# -- serve and db -------------------------------------------------------------------------


def _default_processes() -> int:
    from skillbank.api.serve import default_processes

    return default_processes()


def cmd_serve(args: argparse.Namespace) -> int:
    """Run the API with uvicorn, on ``--workers`` processes."""
    import uvicorn

    from skillbank.api import create_app
    from skillbank.api.app import prepare_database
    from skillbank.api.protocol import protocol_options
    from skillbank.api.serve import (
        PARENT_ENV,
        WORKER_APP,
        reuse_port_available,
        run_processes,
    )
    from skillbank.registry import Registry

    settings = load_settings(args)
    announce_database(settings)
    processes = _default_processes() if args.workers is None else args.workers
    if processes < 1:
        raise ConfigError(f"--workers must be at least 1, got {processes}")
    host = args.host or settings.host
    port = settings.port if args.port is None else args.port
    base = f"http://{_url_host(host)}:{port}"
    # protocol errors (an oversized head among them) answered in the error shape
    protocol = protocol_options(settings.http_parser, settings.max_header_bytes)
    if processes == 1:
        app = create_app(settings)
        print(f"skillbank API at {base}{API_PATH}, docs at {base}{DOCS_PATH}", file=sys.stderr)
        uvicorn.run(app, host=host, port=port, log_level=args.log_level, **protocol)
        return 0
    # Prepare the database once here (an SQLite file is created or upgraded, a PostgreSQL
    # schema not at head refused) before the processes start; they read these settings.
    registry = Registry.from_settings(settings)
    try:
        prepare_database(registry)
    finally:
        registry.db.dispose()
    os.environ["SKILLBANK_DATABASE_URL"] = settings.database_url
    os.environ[PARENT_ENV] = str(os.getpid())
    print(
        f"skillbank API at {base}{API_PATH}, docs at {base}{DOCS_PATH} ({processes} processes)",
        file=sys.stderr,
    )
    if reuse_port_available():
        run_processes(processes, host, port, args.log_level, protocol)
        return 0
    uvicorn.run(
        WORKER_APP,
        factory=True,
        workers=processes,
        host=host,
        port=port,
        log_level=args.log_level,
        **protocol,
    )
    return 0


def _url_host(host: str) -> str:
    return f"[{host}]" if ":" in host and not host.startswith("[") else host


def _database(args: argparse.Namespace) -> Any:
    from skillbank.registry import Database

    settings = load_settings(args)
    announce_database(settings)
    return Database(settings.database_url, busy_timeout_ms=settings.sqlite_busy_timeout_ms)


def cmd_db(args: argparse.Namespace) -> int:
    """db upgrade | downgrade | current | gc."""
    from skillbank.registry import BlobStore, migrate
    from skillbank.registry.checkpoints import CheckpointStore
    from skillbank.registry.scratch import ScratchDir, temp_dir_of

    # gc needs the tables; the migration commands are what brings them
    db = open_registry(args, "db gc").db if args.db_command == "gc" else _database(args)
    try:
        if args.db_command == "upgrade":
            migrate.upgrade(db, args.revision)
        elif args.db_command == "downgrade":
            migrate.downgrade(db, args.revision)
        elif args.db_command == "gc":
            settings = load_settings(args)
            grace = (
                settings.blob_gc_grace_seconds if args.grace_seconds is None else args.grace_seconds
            )
            blobs = BlobStore(db, settings.chunk_size)
            CheckpointStore(blobs).release_finished()  # a finished training's are garbage
            report = blobs.gc(grace)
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
    """skill register | show | download (``skill list`` and ``tag``: :mod:`.cli_catalog`)."""
    with _client(args) as client:
        if args.skill_command == "register":
            v = client.register_skill(args.path, accept_world_mismatch=args.accept_world_mismatch)
            emit(args, _dump(v), [_dump(v)], _VERSION_COLUMNS)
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

    db = open_registry(args, f"token {args.token_command}").db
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
    _register_serve(groups)
    _register_db(groups)
    _register_skill(groups)
    _register_token(groups)


def _register_serve(groups: Groups) -> None:
    top = groups[""]
    serve = top.add_parser("serve", help="run the REST API")
    host = serve.add_argument("--host", help="address to bind")
    lazy_help(
        serve,
        host,
        lambda: f"address to bind (default: $SKILLBANK_HOST, else {setting_default('host')})",
    )
    port = serve.add_argument("--port", type=int, help="port to listen on")
    lazy_help(
        serve,
        port,
        lambda: f"port to listen on (default: $SKILLBANK_PORT, else {setting_default('port')})",
    )
    serve.add_argument(
        "--log-level",
        default="info",
        choices=["critical", "error", "warning", "info", "debug", "trace"],
        help="uvicorn's log level",
    )
    workers = serve.add_argument("--workers", type=int, help="server processes")
    lazy_help(
        serve,
        workers,
        lambda: (
            "server processes sharing the port, each with its own $SKILLBANK_WORKERS job "
            f"threads (default: the cores this machine gives, here {_default_processes()})"
        ),
    )
    _add_db_option(serve)
    serve.set_defaults(func=cmd_serve)


def _register_db(groups: Groups) -> None:
    top = groups[""]
    db = top.add_parser("db", help="database schema and maintenance")
    groups["db"] = db_sub = db.add_subparsers(dest="db_command", required=True, metavar="COMMAND")
    for name, default, text in (
        ("upgrade", "head", "migrate up"),
        ("downgrade", "-1", "migrate down"),
    ):
        p = db_sub.add_parser(name, help=text)
        p.add_argument("--revision", default=default, help="Alembic revision to reach")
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
            grace = p.add_argument(
                "--grace-seconds", type=float, help="spare blobs touched this recently"
            )
            lazy_help(
                p,
                grace,
                lambda: (
                    "spare blobs touched this recently, in seconds (default: "
                    "$SKILLBANK_BLOB_GC_GRACE_SECONDS, else "
                    f"{setting_default('blob_gc_grace_seconds')})"
                ),
            )


def _register_skill(groups: Groups) -> None:
    top = groups[""]
    skill = top.add_parser("skill", help="register, list, show and download skills")
    groups["skill"] = skill_sub = skill.add_subparsers(
        dest="skill_command", required=True, metavar="COMMAND"
    )
    p = skill_sub.add_parser("register", help="upload a bundle (zip or directory)")
    p.add_argument("path", help="the bundle: a .zip file or a directory")
    p.add_argument(
        "--accept-world-mismatch",
        action="store_true",
        help="register it even if it was trained in another definition of its world than the "
        "server's (recorded as a warning on the version)",
    )
    p = skill_sub.add_parser("show", help="a skill, or one version with --version")
    p.add_argument("name", help="the skill's name")
    p.add_argument("--version", help="a version number, alias or latest (default: all versions)")
    p = skill_sub.add_parser("download", help="download a version's bundle zip")
    p.add_argument("name", help="the skill's name")
    p.add_argument("--version", default="latest", help="a version number, alias or latest")
    p.add_argument("--dest", default=".", help="file or directory to write the zip to")
    for leaf in skill_sub.choices.values():
        add_client_options(leaf)
        leaf.set_defaults(func=cmd_skill)


def _register_token(groups: Groups) -> None:
    top = groups[""]
    token = top.add_parser("token", help="API tokens (directly on the database)")
    groups["token"] = token_sub = token.add_subparsers(
        dest="token_command", required=True, metavar="COMMAND"
    )
    p = token_sub.add_parser("create", help="create a token (the secret is shown once)")
    p.add_argument(
        "--scope",
        action="append",
        required=True,
        choices=["read", "write", "admin"],
        help="a scope of the token (repeat for several)",
    )
    p.add_argument("--name", default="", help="a label to recognise the token by")
    p.add_argument("--quiet", action="store_true", help="print only the secret")
    token_sub.add_parser("list", help="tokens that are not revoked")
    p = token_sub.add_parser("revoke", help="revoke a token by id")
    p.add_argument("id", type=int, help="the token's id (see `skillbank token list`)")
    for leaf in token_sub.choices.values():
        _add_db_option(leaf)
        add_output_options(leaf)
        leaf.set_defaults(func=cmd_token)


def build_parser(modules: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The full parser: built-in commands, then those of ``modules`` (:data:`COMMAND_MODULES`)."""
    parser = Parser(prog="skillbank", description="skillbank: TLTL skills registry")

    def epilog() -> None:
        parser.epilog = ENVIRONMENT.format(
            url=DEFAULT_URL, database=setting_default("database_url")
        )

    parser.on_help(epilog)
    parser.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    groups: Groups = {"": cast("argparse._SubParsersAction[argparse.ArgumentParser]", commands)}
    _register_builtin(groups)
    for name in COMMAND_MODULES if modules is None else modules:
        register: Callable[[Groups], None] = importlib.import_module(name).register
        register(groups)
    return parser


def _one_line(text: str) -> str:
    return " ".join(part.strip() for part in str(text).splitlines() if part.strip())


def error_message(exc: BaseException) -> str:
    """The one line the CLI prints for an error (without the ``error: `` prefix)."""
    import httpx
    from pydantic import ValidationError

    if isinstance(exc, SkillbankError):
        return _one_line(exc.message)
    if isinstance(exc, ValidationError):
        return _one_line(format_validation_error(exc))
    if isinstance(exc, httpx.TransportError):
        return f"cannot reach the registry: {_one_line(str(exc))}"
    return f"{type(exc).__name__}: {_one_line(str(exc))}"


def talks_to_server(args: argparse.Namespace) -> bool:
    """Whether the command parsed into ``args`` talks to a registry server: it says so with
    ``remote``, else it has the client options (``--url``)."""
    remote = getattr(args, "remote", None)
    return bool(remote) if remote is not None else hasattr(args, "url")


def resolve_world_argument(args: argparse.Namespace) -> None:
    """Read ``args.world`` by the CLI's rule: an existing ``*.toml`` path is a world file,
    anything else a world id or alias (left for the command to resolve).

    A local command gets the file's world id in ``args.world`` (the world is added to this
    process's catalog, so training and validation find it by id). A command that talks to a
    server refuses the file (:class:`~skillbank.errors.WorldError`): the server takes worlds
    only from its own configuration. A ``*.toml`` name that is no file is refused too: no
    world id ends in ``.toml``.
    """
    name = getattr(args, "world", None)
    if not isinstance(name, str) or not name.endswith(".toml"):
        return
    if not Path(name).is_file():
        raise ConfigError(f"world {name!r}: there is no world file {Path(name).resolve()}")
    from skillbank.worlds import get_world

    if not talks_to_server(args):
        args.world = get_world(name, files=True).id
        return
    from skillbank.errors import WorldError

    url = getattr(args, "url", None) or "the server"
    raise WorldError(
        f"{name!r} is a world file, and a world file is local. This command asks the "
        f"registry at {url}, which takes worlds only from its own configuration: give the "
        f"id of a world it knows (GET {API_PATH}/worlds lists them), or ask its operator "
        "to add the file to SKILLBANK_WORLD_PATH",
        world_id=name,
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``skillbank``; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = ["skillbank", *(sys.argv[1:] if argv is None else argv)]  # the command as run
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        resolve_world_argument(args)
        status: int = args.func(args)
        return status
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # the CLI never shows a traceback; -v logs it
        if not isinstance(exc, SkillbankError):
            logger.debug("unexpected error", exc_info=exc)
        print(f"error: {error_message(exc)}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
