"""``skillbank trainings list|show|cancel`` and the server side of ``skillbank train --remote``.

* ``train WORLD SPEC --name N --remote [--steps N] [--seed S]`` queues the training on the
  server (``--url`` / ``SKILLBANK_URL``) and follows it with a progress bar of its steps to the
  end, then prints the version it registered (exit 1 if it failed or was cancelled);
  ``--no-wait`` prints the queued training and returns. Interrupting the wait leaves the
  training running on the server (``trainings cancel ID`` stops it).
* ``trainings list [--offset N] [--limit N]``, ``trainings show ID`` (its runs and curve) and
  ``trainings cancel ID``.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from skillbank.cli import Groups, add_client_options, emit
from skillbank.cli_compose import UUID_RE
from skillbank.errors import ConfigError

EXIT_FAILED = 1
_COLUMNS = ["id", "status", "name", "world", "algorithm", "steps", "success", "version", "error"]
_RUN_COLUMNS = ["seed", "status", "steps", "success", "attempts", "node", "job"]


def register(groups: Groups) -> None:
    """Add ``trainings list|show|cancel``."""
    top = groups[""]
    trainings = top.add_parser("trainings", help="list, show and cancel trainings on the server")
    groups["trainings"] = sub = trainings.add_subparsers(
        dest="trainings_command", required=True, metavar="COMMAND"
    )
    listing = sub.add_parser("list", help="trainings, newest first (paged)")
    listing.add_argument("--offset", type=int, default=0, help="skip this many trainings")
    listing.add_argument("--limit", type=int, default=50, help="list at most this many (1-200)")
    add_client_options(listing)
    listing.set_defaults(func=cmd_trainings_list)
    show = sub.add_parser("show", help="a training: status, request, runs and their curves")
    show.add_argument("training_id", help="the training's id (a UUID)")
    add_client_options(show)
    show.set_defaults(func=cmd_trainings_show)
    cancel = sub.add_parser("cancel", help="cancel a queued or running training")
    cancel.add_argument("training_id", help="the training's id (a UUID)")
    add_client_options(cancel)
    cancel.set_defaults(func=cmd_trainings_cancel)


def add_remote_options(parser: argparse.ArgumentParser) -> None:
    """The options of ``train`` that send it to the server (``--remote`` and its company)."""
    parser.add_argument(
        "--remote",
        action="store_true",
        help="train on the server (a job) and register the skill there, instead of writing -o",
    )
    parser.add_argument("--version-label", help="with --remote: the new version's label")
    parser.add_argument("--alias", help="with --remote: point this alias at the new version")
    parser.add_argument(
        "--no-wait", action="store_true", help="with --remote: print the queued training, return"
    )
    parser.add_argument(
        "--no-validate",
        action="store_true",
        help="with --remote: do not validate the new version (validated by default)",
    )
    parser.add_argument(
        "--timeout", type=float, default=4 * 3600.0, help="with --remote: seconds to wait"
    )


def check_training_id(value: str) -> None:
    """:class:`ConfigError` unless ``value`` has the form of a training id (a UUID)."""
    if not UUID_RE.match(value):
        raise ConfigError(
            f"{value!r} is not a training id (a UUID); `skillbank trainings list` shows them"
        )


def _client(args: argparse.Namespace) -> Any:
    from skillbank.client import Client

    return Client(args.url, token=args.token)


def _success(value: float | None) -> str | None:
    return None if value is None else f"{value:.3f}"


def training_row(t: Any) -> dict[str, Any]:
    """A training as a table row."""
    latest = [r.latest_success for r in t.runs if r.latest_success is not None]
    return {
        "id": t.id,
        "status": t.status,
        "name": t.name,
        "world": t.world_id,
        "algorithm": t.algorithm,
        "steps": f"{t.steps_done}/{t.budget}",
        "success": _success(latest[-1] if latest else None),
        "version": f"{t.skill}@{t.version}" if t.version is not None else None,
        "error": t.error,
    }


def outcome_line(t: Any) -> str:
    """One line saying how a training ended."""
    if t.status == "succeeded":
        line = f"registered {t.skill}@{t.version} (training {t.id})"
        latest = [r.latest_success for r in t.runs if r.latest_success is not None]
        if latest:
            line += f", evaluated success {latest[-1]:.3f}"
        if t.validation_id:
            line += f"; validation {t.validation_id} queued"
        return line
    reason = f": {t.error}" if t.error else ""
    return f"training {t.id} {t.status}{reason}"


def follow(client: Any, training: Any, args: argparse.Namespace) -> Any:
    """Follow ``training`` to its end with a progress bar of its steps (none with --json)."""
    from tqdm import tqdm

    bar = tqdm(
        total=training.budget,
        unit="step",
        desc=f"training {training.name}",
        disable=bool(args.json),
        file=sys.stderr,
    )

    def show(current: Any) -> None:
        bar.n = min(current.steps_done, bar.total)
        latest = [r.latest_success for r in current.runs if r.latest_success is not None]
        extra = f", success {latest[-1]:.3f}" if latest else ""
        bar.set_postfix_str(f"{current.status}{extra}", refresh=False)
        bar.refresh()

    try:
        return client.wait_training(training.id, timeout=args.timeout, progress=show)
    except KeyboardInterrupt:
        print(
            f"\nthe training goes on on the server; `skillbank trainings cancel {training.id}` "
            "stops it",
            file=sys.stderr,
        )
        raise
    finally:
        bar.close()


def submit_remote(args: argparse.Namespace, options: dict[str, Any]) -> int:
    """``train --remote``: queue the training, follow it unless ``--no-wait``."""
    with _client(args) as client:
        training = client.train(
            args.world,
            args.spec,
            args.name,
            algorithm=args.algorithm,
            config=options or None,
            budget=args.budget,
            seed=args.seed,
            version_label=args.version_label,
            alias=args.alias,
            validate=False if args.no_validate else None,
        )
        if args.no_wait:
            emit(args, training.model_dump(mode="json"), [training_row(training)], _COLUMNS)
            return 0
        final = follow(client, training, args)
    if args.json:
        emit(args, final.model_dump(mode="json"), [], [])
    else:
        print(outcome_line(final))
    return 0 if final.status == "succeeded" else EXIT_FAILED


def cmd_trainings_list(args: argparse.Namespace) -> int:
    """A page of trainings, newest first."""
    with _client(args) as client:
        page = client.list_trainings(offset=args.offset, limit=args.limit)
    emit(args, page.model_dump(mode="json"), [training_row(t) for t in page.data], _COLUMNS)
    if not args.json:
        shown = len(page.data)
        first = args.offset + 1 if shown else args.offset
        more = (
            f"; --offset {args.offset + shown} for more" if args.offset + shown < page.count else ""
        )
        print(f"trainings {first}-{args.offset + shown} of {page.count}{more}", file=sys.stderr)
    return 0


def _run_row(run: Any) -> dict[str, Any]:
    return {
        "seed": run.seed,
        "status": run.status,
        "steps": run.steps_done,
        "success": _success(run.latest_success),
        "attempts": run.attempts,
        "node": run.node_id,
        "job": run.job.id,
    }


def cmd_trainings_show(args: argparse.Namespace) -> int:
    """One training: its row, request, runs."""
    check_training_id(args.training_id)
    with _client(args) as client:
        training = client.get_training(args.training_id)
    data = training.model_dump(mode="json")
    if args.json:
        emit(args, data, [], [])
        return 0
    emit(args, data, [training_row(training)], _COLUMNS)
    print(f"\nspec: {training.spec}")
    if training.from_composition_id:
        print(f"from composition: {training.from_composition_id}")
    print()
    emit(args, data, [_run_row(r) for r in training.runs], _RUN_COLUMNS)
    if training.status in ("succeeded", "failed", "cancelled"):
        print(f"\n{outcome_line(training)}")
    return 0


def cmd_trainings_cancel(args: argparse.Namespace) -> int:
    """Cancel a queued or running training (409 once it finished)."""
    check_training_id(args.training_id)
    with _client(args) as client:
        training = client.cancel_training(args.training_id)
    emit(args, training.model_dump(mode="json"), [training_row(training)], _COLUMNS)
    return 0
