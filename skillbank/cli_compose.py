"""``skillbank compose``, ``skillbank policy download`` and ``skillbank worker``.

* ``compose "traverse & interrupt" --method max [--option alpha=0.5] [--validate] [--wait]``
  queues a composition on the server (``--url`` / ``SKILLBANK_URL``) and, with ``--wait``,
  follows its job to the end (exit 1 if it failed).
* ``policy download <composition-id> -o policy.zip`` fetches the composed policy, checked
  against its sha256.
* ``worker [--once]`` runs jobs in this process against the shared database
  (``SKILLBANK_DATABASE_URL``), with the executor ``SKILLBANK_EXECUTOR`` names; ``--once``
  runs what is queued and exits.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
from typing import Any

from skillbank.cli import Groups, add_client_options, add_output_options, emit
from skillbank.errors import ConfigError

EXIT_JOB_FAILED = 1
_COLUMNS = ["id", "status", "formula", "method", "progress", "job", "error"]


def register(groups: Groups) -> None:
    """Add ``compose``, ``policy download`` and ``worker``."""
    top = groups[""]
    compose = top.add_parser("compose", help="compose stored skills into a policy (a job)")
    compose.add_argument("formula", help='skills combined with & and |, e.g. "a & (b | c@2)"')
    compose.add_argument("--method", choices=["max", "average", "soft"])
    compose.add_argument(
        "--extraction",
        help="continuous worlds: gpi (zero-shot, the default) or actor (trained on the critic)",
    )
    compose.add_argument(
        "--option", action="append", default=[], metavar="KEY=VALUE", help="composition option"
    )
    compose.add_argument("--validate", action="store_true", help="validate once composed")
    compose.add_argument("--wait", action="store_true", help="follow the job to its end")
    compose.add_argument("--timeout", type=float, default=3600.0, help="seconds --wait waits")
    add_client_options(compose)
    compose.set_defaults(func=cmd_compose)

    policy = top.add_parser("policy", help="composed policies")
    groups["policy"] = policy_sub = policy.add_subparsers(
        dest="policy_command", required=True, metavar="COMMAND"
    )
    download = policy_sub.add_parser("download", help="download a composition's policy zip")
    download.add_argument("composition_id")
    download.add_argument("-o", "--out", default=".", help="file or directory")
    add_client_options(download)
    download.set_defaults(func=cmd_policy_download)

    worker = top.add_parser("worker", help="run jobs against the shared database")
    worker.add_argument("--once", action="store_true", help="run what is queued, then exit")
    worker.add_argument("--workers", type=int, help="overrides SKILLBANK_WORKERS")
    worker.add_argument("--database-url", help="overrides SKILLBANK_DATABASE_URL")
    add_output_options(worker)
    worker.set_defaults(func=cmd_worker)


def parse_options(pairs: list[str]) -> dict[str, Any]:
    """``KEY=VALUE`` pairs; each value read as JSON when it parses (numbers, true), else text."""
    options: dict[str, Any] = {}
    for pair in pairs:
        key, sep, text = pair.partition("=")
        if not sep or not key:
            raise ConfigError(f"--option wants KEY=VALUE, got {pair!r}")
        try:
            options[key] = json.loads(text)
        except json.JSONDecodeError:
            options[key] = text
    return options


def _row(composition: Any) -> dict[str, Any]:
    return {
        "id": composition.id,
        "status": composition.status,
        "formula": composition.formula,
        "method": composition.method,
        "progress": f"{composition.progress:.0%}",
        "job": composition.job.id if composition.job else None,
        "error": composition.error,
    }


def _client(args: argparse.Namespace) -> Any:
    from skillbank.workers.client import CompositionClient

    return CompositionClient(args.url, token=args.token)


def cmd_compose(args: argparse.Namespace) -> int:
    """Queue a composition; with ``--wait``, follow it to its end."""
    with _client(args) as client:
        submitted = client.compose(
            args.formula,
            method=args.method,
            extraction=args.extraction,
            options=parse_options(args.option),
            validate=True if args.validate else None,
        )
        composition = submitted.composition
        job = composition.job
        if args.wait and job is not None and job.status not in ("succeeded", "failed"):

            def show(current: Any) -> None:
                if not args.json:
                    line = f"{current.status} {current.progress:4.0%} {current.message}"
                    print(f"\r{line[:100]:<100}", end="", file=sys.stderr, flush=True)

            client.wait_job(job.id, timeout=args.timeout, progress=show)
            if not args.json:
                print(file=sys.stderr)
            composition = client.get_composition(composition.id)
    emit(args, composition.model_dump(mode="json"), [_row(composition)], _COLUMNS)
    return EXIT_JOB_FAILED if composition.status == "failed" else 0


def cmd_policy_download(args: argparse.Namespace) -> int:
    """Download a composition's policy zip (checked against its sha256)."""
    with _client(args) as client:
        path = client.download_policy(args.composition_id, args.out)
    data = {"path": str(path), "size": path.stat().st_size}
    emit(args, data, [data], ["path", "size"])
    return 0


def cmd_worker(args: argparse.Namespace) -> int:
    """Run jobs in this process until interrupted (or, with ``--once``, until none is left)."""
    from skillbank.api.app import prepare_database
    from skillbank.config import Settings
    from skillbank.registry import Registry
    from skillbank.workers import LocalExecutor, make_executor

    overrides: dict[str, Any] = {}
    if args.database_url:
        overrides["database_url"] = args.database_url
    if args.workers is not None:
        overrides["workers"] = args.workers
    settings = Settings(**overrides)
    registry = Registry.from_settings(settings)
    try:
        prepare_database(registry)
        if args.once:
            executor = LocalExecutor(registry)
            lost = executor.recover()
            ran = executor.drain()
            data = {"jobs_run": ran, "jobs_recovered": len(lost)}
            emit(args, data, [data], ["jobs_run", "jobs_recovered"])
            return 0
        if settings.workers < 1:
            raise ConfigError("`skillbank worker` needs at least one worker (--workers)")
        _serve(make_executor(settings, registry))
        return 0
    finally:
        registry.db.dispose()


def _serve(executor: Any) -> None:
    stopping = threading.Event()

    def stop(_signum: int, _frame: Any) -> None:
        stopping.set()

    previous = signal.signal(signal.SIGTERM, stop)
    executor.start()
    print(f"worker running ({executor.kind}); Ctrl-C to stop", file=sys.stderr)
    try:
        while not stopping.wait(0.5):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        executor.stop()
        signal.signal(signal.SIGTERM, previous)
