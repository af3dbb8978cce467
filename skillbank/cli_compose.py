"""``skillbank compose``, ``compositions``, ``policy download`` and ``worker``.

* ``compose "traverse & interrupt" --method max [--option alpha=0.5] [--validate] [--wait]``
  queues a composition on the server (``--url`` / ``SKILLBANK_URL``) and, with ``--wait``,
  follows its job, and with ``--validate`` then its validation's, to the end (exit 1 if either
  failed) and prints the success rate with its interval.
* ``compositions list [--offset N] [--limit N]`` and ``compositions show ID`` (with each
  reference as written, the version it resolved to then and now, and whether it is stale).
* ``compositions recompose ID [--validate] [--wait]`` composes a stale composition's references
  again (a new composition; refused when nothing moved), following it like ``compose``.
* ``policy download <composition-id> -o policy.zip`` fetches the composed policy, checked
  against its sha256.
* ``worker [--once]`` runs jobs in this process against the shared database
  (``SKILLBANK_DATABASE_URL``), with the executor ``SKILLBANK_EXECUTOR`` names; ``--once``
  runs what is queued and exits.

An id that is not a composition's (a job's or a validation's) is answered with what it is and
which composition it belongs to (:func:`composition_call`).
"""

from __future__ import annotations

import argparse
import json
import re
import signal
import sys
import threading
from collections.abc import Callable
from typing import Any, TypeVar

from skillbank.cli import (
    Groups,
    add_client_options,
    add_database_option,
    add_output_options,
    emit,
    lazy_help,
    load_settings,
    open_registry,
    setting_default,
)
from skillbank.errors import ConfigError, NotFoundError
from skillbank.methods import METHODS

EXIT_JOB_FAILED = 1
_COLUMNS = ["id", "status", "formula", "method", "progress", "job", "error", "stale"]
_VALIDATION_COLUMNS = ["id", "status", "episodes", "success", "interval", "passed", "error"]
_DONE = ("succeeded", "failed", "cancelled")
#: A composition, job or validation id (the API's ``ID_PATTERN``).
UUID_RE = re.compile(r"^[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}$")
T = TypeVar("T")


def option_keys_help() -> str:
    """The help of ``--option``: every key of :class:`CompositionOptions` with its default."""
    from dataclasses import fields

    from skillbank.compose.service import CompositionOptions

    keys = ", ".join(f"{f.name} ({f.default})" for f in fields(CompositionOptions))
    return (
        "a composition option, repeatable; VALUE is read as JSON when it parses (1e-3, true), "
        f"else as text. Keys (default): {keys}"
    )


def _register_compose(top: Any) -> None:
    compose = top.add_parser("compose", help="compose stored skills into a policy (a job)")
    compose.add_argument(
        "formula",
        nargs="?",
        help='skills combined with & and |, e.g. "a & (b | c@2)" (or --spec and --world)',
    )
    compose.add_argument(
        "--spec",
        help='a TLTL task instead of FORMULA, e.g. "F r & F g & F b": the server finds the '
        "stored skills whose composition has exactly its language",
    )
    compose.add_argument("--world", help="the world --spec is over (an id, or grid, plates, ...)")
    compose.add_argument(
        "--temporal",
        action="store_true",
        help="with --spec: when no Boolean combination of stored skills has its language, "
        "compose along the spec's own automaton (exact states and options)",
    )
    compose.add_argument(
        "--dry-run",
        action="store_true",
        help="with --spec: print the plan (which stored skills serve which states) and stop",
    )
    compose.add_argument(
        "--method",
        choices=METHODS,
        help="how the critics are combined (default: the option method, max)",
    )
    compose.add_argument(
        "--extraction",
        help="continuous worlds: gpi (zero-shot, the default) or actor (trained on the critic)",
    )
    option = compose.add_argument(
        "--option", action="append", default=[], metavar="KEY=VALUE", help="composition option"
    )
    lazy_help(compose, option, option_keys_help)
    compose.add_argument(
        "--validate", action="store_true", help="validate the policy once composed (a job)"
    )
    compose.add_argument(
        "--wait",
        action="store_true",
        help="follow the composition's job, and with --validate the validation's, to the end",
    )
    compose.add_argument(
        "-q",
        "--quiet",
        action="store_true",
        help="print only the composition's id (for scripts: ID=$(skillbank compose ... -q))",
    )
    compose.add_argument(
        "--timeout", type=float, default=3600.0, help="seconds --wait waits for each job"
    )
    add_client_options(compose)
    compose.set_defaults(func=cmd_compose)


def register(groups: Groups) -> None:
    """Add ``compose``, ``compositions``, ``policy download`` and ``worker``."""
    top = groups[""]
    _register_compose(top)

    compositions = top.add_parser("compositions", help="list and show compositions")
    groups["compositions"] = comp_sub = compositions.add_subparsers(
        dest="compositions_command", required=True, metavar="COMMAND"
    )
    listing = comp_sub.add_parser("list", help="compositions, newest first (paged)")
    listing.add_argument("--offset", type=int, default=0, help="skip this many compositions")
    listing.add_argument("--limit", type=int, default=50, help="list at most this many (1-200)")
    add_client_options(listing)
    listing.set_defaults(func=cmd_compositions_list)
    show = comp_sub.add_parser("show", help="a composition: status, operands, validations")
    show.add_argument("composition_id", help="the composition's id (a UUID)")
    add_client_options(show)
    show.set_defaults(func=cmd_compositions_show)
    recompose = comp_sub.add_parser(
        "recompose",
        help="compose a stale composition's references again (a new composition)",
        description="Compose the references of a composition, as its request wrote them, "
        "again with its method and options: a new composition that records where it came "
        "from. Refused when no reference resolves to another version now.",
    )
    recompose.add_argument("composition_id", help="the composition's id (a UUID)")
    recompose.add_argument(
        "--validate", action="store_true", help="validate the new policy once composed (a job)"
    )
    recompose.add_argument(
        "--wait",
        action="store_true",
        help="follow the new composition's job, and with --validate the validation's, to the end",
    )
    recompose.add_argument(
        "-q", "--quiet", action="store_true", help="print only the new composition's id"
    )
    recompose.add_argument(
        "--timeout", type=float, default=3600.0, help="seconds --wait waits for each job"
    )
    add_client_options(recompose)
    recompose.set_defaults(func=cmd_compositions_recompose)

    policy = top.add_parser("policy", help="composed policies")
    groups["policy"] = policy_sub = policy.add_subparsers(
        dest="policy_command", required=True, metavar="COMMAND"
    )
    download = policy_sub.add_parser("download", help="download a composition's policy zip")
    download.add_argument("composition_id", help="the composition's id (a UUID)")
    download.add_argument("-o", "--out", default=".", help="file or directory")
    add_client_options(download)
    download.set_defaults(func=cmd_policy_download)

    worker = top.add_parser("worker", help="run jobs against the shared database")
    worker.add_argument("--once", action="store_true", help="run what is queued, then exit")
    threads = worker.add_argument("--workers", type=int, help="job threads")
    lazy_help(
        worker,
        threads,
        lambda: f"job threads (default: $SKILLBANK_WORKERS, else {setting_default('workers')})",
    )
    add_database_option(worker)
    add_output_options(worker)
    worker.set_defaults(func=cmd_worker)


def parse_options(pairs: list[str]) -> dict[str, Any]:
    """``KEY=VALUE`` pairs; each value read as JSON when it parses (numbers, true), else text."""
    options: dict[str, Any] = {}
    for pair in pairs:
        key, sep, text = pair.partition("=")
        if not sep or not key:
            raise ConfigError(
                f"--option wants KEY=VALUE, got {pair!r} (`skillbank compose --help` lists the "
                "keys)"
            )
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
        "stale": {True: "yes", False: "no", None: "unknown"}[composition.stale],
    }


def validation_row(validation: Any) -> dict[str, Any]:
    """A validation as a table row: success rate and its interval once it ran."""
    report = validation.report or {}
    row: dict[str, Any] = {
        "id": validation.id,
        "status": validation.status,
        "episodes": report.get("episodes"),
        "success": None,
        "interval": None,
        "passed": validation.passed,
        "error": validation.error,
    }
    if report:
        row["success"] = (
            f"{report['successes']}/{report['episodes']} = {report['success_rate']:.3f}"
        )
        row["interval"] = (
            f"95% {report['interval']} [{report['ci_low']:.3f}, {report['ci_high']:.3f}]"
        )
    return row


def validation_line(validation: Any) -> str:
    """One line saying how a validation ended."""
    if validation.status != "succeeded" or not validation.report:
        reason = f": {validation.error}" if validation.error else ""
        return f"validation {validation.id} {validation.status}{reason}"
    row = validation_row(validation)
    verdict = {True: ", passed", False: ", FAILED the threshold", None: ""}[validation.passed]
    return f"validation {validation.id}: success {row['success']}, {row['interval']}{verdict}"


def _client(args: argparse.Namespace) -> Any:
    from skillbank.client import Client

    return Client(args.url, token=args.token)


def check_composition_id(value: str) -> None:
    """:class:`ConfigError` unless ``value`` has the form of a composition id (a UUID)."""
    if not UUID_RE.match(value):
        raise ConfigError(
            f"{value!r} is not a composition id (a UUID such as "
            "0b6f1c2e-5d4a-4f3e-9c8b-7a6d5e4f3a2b); `skillbank compositions list` shows them"
        )


def not_a_composition(client: Any, ident: str, original: NotFoundError) -> NotFoundError:
    """What ``ident`` is, when it is no composition's id: a job's or a validation's."""
    try:
        job = client.get_job(ident)
    except NotFoundError:
        job = None
    if job is not None:
        what = f"{ident} is the id of a {job.kind} job, not of a composition"
        composition_id = job.payload.get("composition_id")
        if job.kind == "validation" and job.payload.get("validation_id"):
            return _validation_says(client, str(job.payload["validation_id"]), what)
        if composition_id:
            return NotFoundError(
                f"{what}; its composition is {composition_id} "
                f"(`skillbank compositions show {composition_id}`)",
                job_id=ident,
                composition_id=composition_id,
            )
        return NotFoundError(f"{what}; the job has no composition (yet)", job_id=ident)
    try:
        client.get_validation(ident)
    except NotFoundError:
        return original
    return _validation_says(client, ident, f"{ident} is a validation id, not a composition's")


def _validation_says(client: Any, validation_id: str, what: str) -> NotFoundError:
    validation = client.get_validation(validation_id)
    if validation.composition_id:
        cid = validation.composition_id
        return NotFoundError(
            f"{what}; it validates composition {cid} (`skillbank compositions show {cid}`)",
            composition_id=cid,
        )
    return NotFoundError(
        f"{what}; it validates skill {validation.skill}@{validation.version}, which has no "
        "composition",
        skill=validation.skill,
    )


def composition_call(client: Any, ident: str, call: Callable[[], T]) -> T:
    """``call()``, a request about composition ``ident``; a job's or validation's id, or one
    that is no UUID, is refused saying what it is."""
    check_composition_id(ident)
    try:
        return call()
    except NotFoundError as exc:
        if "no composition" not in exc.message:
            raise
        raise not_a_composition(client, ident, exc) from None


def _follow(client: Any, job_id: str, args: argparse.Namespace, what: str) -> Any:
    def show(current: Any) -> None:
        if not args.json:
            line = f"{what}: {current.status} {current.progress:4.0%} {current.message}"
            print(f"\r{line[:100]:<100}", end="", file=sys.stderr, flush=True)

    job = client.wait_job(job_id, timeout=args.timeout, progress=show)
    if not args.json:
        print(file=sys.stderr)
    return job


def _show(args: argparse.Namespace, composition: Any) -> None:
    if args.quiet:
        print(composition.id)
    else:
        emit(args, composition.model_dump(mode="json"), [_row(composition)], _COLUMNS)


def cmd_compose(args: argparse.Namespace) -> int:
    """Queue a composition; with ``--wait``, follow it (and its validation) to the end."""
    options = parse_options(args.option)
    if (args.formula is None) == (args.spec is None):
        raise ConfigError("give a FORMULA over skill names, or --spec (with --world)")
    if (args.spec is None) != (args.world is None):
        raise ConfigError("--spec and --world go together")
    if args.spec is None and (args.temporal or args.dry_run):
        raise ConfigError("--temporal and --dry-run go with --spec")
    with _client(args) as client:
        if args.dry_run:
            planned = client.plan(args.spec, args.world, temporal=args.temporal)
            _print_plan(args, planned.plan)
            return 0
        submitted = client.compose(
            args.formula,
            method=args.method,
            extraction=args.extraction,
            options=options,
            validate=True if args.validate else None,
            spec=args.spec,
            world=args.world,
            temporal=args.temporal,
        )
        if submitted.composition.by_spec is not None and not args.quiet and not args.json:
            _tell_choice(submitted.composition.by_spec)
        return _finish(client, args, submitted)


def _finish(client: Any, args: argparse.Namespace, submitted: Any) -> int:
    """Show a submitted composition; with ``--wait`` once it (and its validation) ended. The
    exit status: 1 when either failed (or the validation missed its threshold)."""
    composition = submitted.composition
    if not args.wait:
        _show(args, composition)
        return EXIT_JOB_FAILED if composition.status == "failed" else 0
    composition, validation = _wait_composed(client, args, submitted)
    _show(args, composition)
    if validation is not None and not args.json:
        print(validation_line(validation), file=sys.stderr if args.quiet else sys.stdout)
    if composition.status == "failed":
        return EXIT_JOB_FAILED
    if validation is not None and (validation.status == "failed" or validation.passed is False):
        return EXIT_JOB_FAILED
    return 0


def _print_plan(args: argparse.Namespace, plan: dict[str, Any]) -> None:
    """A dry run's plan: JSON with ``--json``, else the query and, for a temporal plan, one
    line per state of the spec's automaton."""
    if args.json:
        print(json.dumps(plan, indent=2, sort_keys=True))
        return
    print(f"{plan['spec']!r} over {plan['world']}: {plan['query']} ({plan.get('mode', 'boolean')})")
    for state in plan.get("states", ()):
        served = "; ".join(
            f"{t['kind']} {'/'.join(t['skills'])}"
            + (f" -> {t['target']}" if t["kind"] != "exact" else "")
            for t in state["terms"]
        )
        print(
            f"  state {state['state']}: {state['kind']:8s} {served or '-'}  ({state['guarantee']})"
        )


def _tell_choice(chosen: Any) -> None:
    """Say which stored skills a composition by specification chose, and the proof's size."""
    if chosen.get("mode") == "temporal":
        counts = chosen["counts"]
        print(
            f"{chosen['spec']!r} over {chosen['world']}: along its automaton with "
            f"{chosen['query']} ({counts['exact']} exact states, {counts['option']} option "
            "states: validated only)",
            file=sys.stderr,
        )
        return
    proof = chosen["proof"]
    print(
        f"{chosen['spec']!r} over {chosen['world']}: {chosen['query']} (same language, "
        f"{proof['states_searched']} pairs of states searched)",
        file=sys.stderr,
    )


def _wait_composed(client: Any, args: argparse.Namespace, submitted: Any) -> tuple[Any, Any]:
    """Follow a submitted composition's job, then its validation when one was asked for: the
    composition and the validation (None without ``--validate``) as they ended."""
    composition, validation = submitted.composition, submitted.validation
    job = composition.job
    validation_id = None if validation is None else validation.id
    if job is not None and job.status not in _DONE:
        job = _follow(client, job.id, args, "composition")
    if validation_id is None and job is not None and job.result:
        validation_id = job.result.get("validation_id")
    composition = client.get_composition(composition.id)
    if not (args.validate and composition.status == "succeeded"):
        return composition, None
    if validation_id is None:
        print(
            "note: no validation was queued (the same composition was being composed "
            f"without --validate); run `skillbank validate {composition.id}`",
            file=sys.stderr,
        )
        return composition, None
    validation = client.get_validation(validation_id)
    if validation.status not in _DONE:
        _follow(client, validation.job.id, args, "validation")
    return client.get_composition(composition.id), client.get_validation(validation_id)


def cmd_compositions_list(args: argparse.Namespace) -> int:
    """A page of compositions, newest first."""
    with _client(args) as client:
        page = client.list_compositions(offset=args.offset, limit=args.limit)
    emit(args, page.model_dump(mode="json"), [_row(c) for c in page.data], _COLUMNS)
    if not args.json:
        shown = len(page.data)
        first = args.offset + 1 if shown else args.offset
        more = (
            f"; --offset {args.offset + shown} for more" if args.offset + shown < page.count else ""
        )
        print(f"compositions {first}-{args.offset + shown} of {page.count}{more}", file=sys.stderr)
    return 0


def cmd_compositions_show(args: argparse.Namespace) -> int:
    """One composition: its row, operands and validations."""
    ident = args.composition_id
    with _client(args) as client:
        composition = composition_call(client, ident, lambda: client.get_composition(ident))
    data = composition.model_dump(mode="json")
    if args.json:
        emit(args, data, [], [])
        return 0
    emit(args, data, [_row(composition)], _COLUMNS)
    operands = ", ".join(f"{o.skill}@{o.version}" for o in composition.operands)
    print(f"\noperands: {operands or '-'}")
    _print_lineage(composition)
    if composition.policy is not None:
        print(f"policy: {composition.policy.filename} ({composition.policy.size} bytes)")
    if composition.validations:
        print()
        emit(args, data, [validation_row(v) for v in composition.validations], _VALIDATION_COLUMNS)
    return 0


def _print_lineage(composition: Any) -> None:
    """The references as written (then and now), the staleness, and the compositions and
    versions linked to a composition."""
    if composition.written_formula is not None:
        print(f"written: {composition.written_formula}")
    for r in composition.references or ():
        now = "none" if r.now is None else f"{r.skill}@{r.now}"
        mark = " (moved)" if r.moved else ""
        print(f"  {r.reference}: composed {r.skill}@{r.was}, now {now}{mark}")
    state = {True: "STALE", False: "up to date", None: "unknown"}[composition.stale]
    print(f"stale: {state} ({composition.stale_note})")
    if composition.stale:
        print(f"  `skillbank compositions recompose {composition.id}` composes it again")
    if composition.recomposed_from:
        print(f"recomposed from: {composition.recomposed_from}")
    for other in composition.recomposed_as:
        print(f"recomposed as: {other}")
    for v in composition.finetuned:
        print(f"fine-tuned: {v.name}@{v.version}")


def cmd_compositions_recompose(args: argparse.Namespace) -> int:
    """Compose a stale composition's references again; with ``--wait``, follow the new one."""
    ident = args.composition_id
    with _client(args) as client:
        submitted = composition_call(
            client,
            ident,
            lambda: client.recompose(ident, validate=True if args.validate else None),
        )
        composition = submitted.composition
        if not args.quiet and not args.json:
            what = "recomposed as" if submitted.queued else "already composed as"
            print(f"{ident} {what} {composition.id}: {composition.formula}", file=sys.stderr)
        return _finish(client, args, submitted)


def cmd_policy_download(args: argparse.Namespace) -> int:
    """Download a composition's policy zip (checked against its sha256)."""
    ident = args.composition_id
    with _client(args) as client:
        path = composition_call(client, ident, lambda: client.download_policy(ident, args.out))
    data = {"path": str(path), "size": path.stat().st_size}
    emit(args, data, [data], ["path", "size"])
    return 0


def cmd_worker(args: argparse.Namespace) -> int:
    """Run jobs in this process until interrupted (or, with ``--once``, until none is left)."""
    from skillbank.workers import LocalExecutor, make_executor

    overrides: dict[str, Any] = {}
    if args.workers is not None:
        overrides["workers"] = args.workers
    settings = load_settings(args, **overrides)
    registry = open_registry(args, "worker", settings)
    try:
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
