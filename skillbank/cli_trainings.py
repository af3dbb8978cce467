"""``skillbank trainings list|show|cancel`` and the server side of ``skillbank train --remote``.

* ``train WORLD SPEC --name N --remote [--steps N] [--seed S | --seeds 0,1,2,3]`` queues the
  training on the server (``--url`` / ``SKILLBANK_URL``, one job per seed) and follows it with a
  progress bar per seed to the end, then prints the version it registered (the best seed;
  exit 1 if it failed or was cancelled); ``--no-wait`` prints the queued training and
  returns. Interrupting the wait leaves the training running on the server (``trainings
  cancel ID`` stops it).
* ``compositions finetune ID --name N [--steps N] [--algorithm sac] [--config JSON]`` queues
  and follows a training from a succeeded composition: a skill of the composition's own spec,
  warm-started from it (:mod:`skillbank.compose.finetune`).
* ``trainings list [--offset N] [--limit N]``, ``trainings show ID`` (its runs and curve) and
  ``trainings cancel ID``.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from skillbank.cli import Groups, add_client_options, emit
from skillbank.cli_compose import UUID_RE
from skillbank.errors import ConfigError

EXIT_FAILED = 1
_COLUMNS = [
    "id",
    "status",
    "name",
    "world",
    "algorithm",
    "seeds",
    "steps",
    "success",
    "version",
    "error",
]
_RUN_COLUMNS = [
    "seed",
    "status",
    "steps",
    "success",
    "validated",
    "attempts",
    "resumed",
    "checkpoints",
    "node",
    "job",
]


def register(groups: Groups) -> None:
    """Add ``trainings list|show|cancel`` and ``compositions finetune``."""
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
    if "compositions" in groups:  # the group of skillbank.cli_compose
        _register_finetune(groups)


def add_remote_options(parser: argparse.ArgumentParser) -> None:
    """The options of ``train`` that send it to the server (``--remote`` and its company)."""
    parser.add_argument(
        "--remote",
        action="store_true",
        help="train on the server (a job) and register the skill there, instead of writing -o",
    )
    parser.add_argument(
        "--seeds",
        type=parse_seeds,
        metavar="S,S,...",
        help="with --remote: train these seeds (one job each) and register the best by a "
        "validation (instead of --seed)",
    )
    add_submit_options(parser, "with --remote: ")


def parse_seeds(text: str) -> list[int]:
    """``--seeds 0,1,2,3``: the seeds, each a non-negative integer."""
    try:
        seeds = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a list of seeds such as 0,1,2") from None
    if not seeds or any(s < 0 for s in seeds):
        raise argparse.ArgumentTypeError(f"{text!r} is not a list of seeds such as 0,1,2")
    return seeds


def add_submit_options(parser: argparse.ArgumentParser, when: str = "") -> None:
    """The options of a training submitted to the server: label, alias, waiting, validation
    (their help starts with ``when``, e.g. ``with --remote: ``)."""
    parser.add_argument("--version-label", help=f"{when}the new version's label")
    parser.add_argument("--alias", help=f"{when}point this alias at the new version")
    parser.add_argument(
        "--no-wait", action="store_true", help=f"{when}print the queued training and return"
    )
    parser.add_argument(
        "--no-validate",
        action="store_true",
        help=f"{when}do not validate the new version (validated by default)",
    )
    parser.add_argument(
        "--timeout", type=float, default=4 * 3600.0, help=f"{when}seconds to wait for it"
    )


def _register_finetune(groups: Groups) -> None:
    """``compositions finetune ID --name N --steps S``: a training from a composition."""
    finetune = groups["compositions"].add_parser(
        "finetune",
        help="train a skill of a composition's own spec, warm-started from it (on the server)",
        description="Queue a training on the server that fine-tunes a succeeded composition\n"
        "into a skill of the composition's own spec (tabular_q on the grid, sac on robot\n"
        "worlds), registers it as NAME and follows it to the end (unless --no-wait).",
    )
    finetune.add_argument("composition_id", help="the composition's id (a UUID)")
    finetune.add_argument("--name", required=True, help="the skill the new version is stored as")
    finetune.add_argument(
        "--steps",
        "--budget",
        dest="budget",
        type=int,
        metavar="N",
        help="the budget: updates (tabular_q) or environment steps (sac); default the config's",
    )
    finetune.add_argument(
        "--algorithm", help="tabular_q or sac (default: by the composition's skills)"
    )
    finetune.add_argument("--config", default="{}", help="JSON object of training options")
    finetune.add_argument("--seed", type=int, help="the run's seed (default the config's, 0)")
    add_submit_options(finetune)
    add_client_options(finetune)
    finetune.set_defaults(func=cmd_compositions_finetune, world=None, spec=None)


def cmd_compositions_finetune(args: argparse.Namespace) -> int:
    """Queue the fine-tuning of a composition; follow it unless ``--no-wait``."""
    from skillbank.cli_compose import check_composition_id

    check_composition_id(args.composition_id)
    check_skill_name(args.name)
    return submit_remote(args, parse_config(args.config), from_composition=args.composition_id)


def parse_config(text: str) -> dict[str, Any]:
    """The ``--config`` JSON object of training options."""
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"--config is not valid JSON: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError("--config must be a JSON object")
    return data


def check_skill_name(name: str, option: str = "--name") -> None:
    """Refuse a name a bundle manifest would refuse (:data:`NAME_PATTERN`)."""
    import re

    from skillbank.skills.bundle.manifest import NAME_PATTERN

    if not re.match(NAME_PATTERN, name):
        raise ConfigError(
            f"{option} {name!r} is not a skill name: a letter, then letters, digits or _ "
            "(64 characters at most), e.g. reach_b"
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


def _seeds(t: Any) -> str:
    """The seeds and how many finished, the registered one starred: ``0,1*,2 (3/3)``."""
    marks = [f"{r.seed}*" if r.result and r.result.get("selected") else str(r.seed) for r in t.runs]
    done = sum(r.status == "succeeded" for r in t.runs)
    return f"{','.join(marks)} ({done}/{len(t.runs)})"


def training_row(t: Any) -> dict[str, Any]:
    """A training as a table row."""
    latest = [r.latest_success for r in t.runs if r.latest_success is not None]
    return {
        "id": t.id,
        "status": t.status,
        "name": t.name,
        "world": t.world_id,
        "algorithm": t.algorithm,
        "seeds": _seeds(t),
        "steps": f"{t.steps_done}/{t.budget * max(len(t.runs), 1)}",
        "success": _success(latest[-1] if latest else None),
        "version": f"{t.skill}@{t.version}" if t.version is not None else None,
        "error": t.error,
    }


def outcome_line(t: Any) -> str:
    """One line saying how a training ended."""
    if t.status == "succeeded":
        line = f"registered {t.skill}@{t.version} (training {t.id}"
        chosen = [r for r in t.runs if r.result and r.result.get("selected")]
        if len(t.runs) > 1 and chosen:
            line += f", seed {chosen[0].seed} the best of {len(t.runs)}"
        line += ")"
        latest = [r.latest_success for r in t.runs if r.latest_success is not None]
        if latest:
            line += f", evaluated success {latest[-1]:.3f}"
        if t.validation_id:
            line += f"; validation {t.validation_id} queued"
        return line
    reason = f": {t.error}" if t.error else ""
    return f"training {t.id} {t.status}{reason}"


def follow(client: Any, training: Any, args: argparse.Namespace) -> Any:
    """Follow ``training`` to its end with a progress bar per seed (none with --json)."""
    from tqdm import tqdm

    bars = {
        run.seed: tqdm(
            total=training.budget,
            unit="step",
            desc=f"{training.name} seed {run.seed}",
            disable=bool(args.json),
            file=sys.stderr,
            position=i,
        )
        for i, run in enumerate(training.runs)
    }

    def show(current: Any) -> None:
        for run in current.runs:
            bar = bars.get(run.seed)
            if bar is None:
                continue
            bar.n = min(run.steps_done, bar.total)
            extra = "" if run.latest_success is None else f", success {run.latest_success:.3f}"
            where = f", attempt {run.attempts}" if run.attempts > 1 else ""
            bar.set_postfix_str(f"{run.status}{extra}{where}", refresh=False)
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
        for bar in bars.values():
            bar.close()


def submit_remote(
    args: argparse.Namespace, options: dict[str, Any], from_composition: str | None = None
) -> int:
    """``train --remote`` (and ``compositions finetune``): queue the training, follow it
    unless ``--no-wait``."""
    with _client(args) as client:
        training = client.train(
            args.world,
            args.spec,
            args.name,
            from_composition=from_composition,
            algorithm=args.algorithm,
            config=options or None,
            budget=args.budget,
            seed=args.seed,
            seeds=getattr(args, "seeds", None),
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
    result = run.result or {}
    selection = result.get("selection") or {}
    validated = (
        f"{selection['successes']}/{selection['episodes']}"
        if "successes" in selection and "episodes" in selection
        else None
    )
    if result.get("selected"):
        validated = f"{validated or ''} (registered)".strip()
    return {
        "seed": run.seed,
        "status": run.status,
        "steps": run.steps_done,
        "success": _success(run.latest_success),
        "validated": validated,
        "attempts": run.attempts,
        "resumed": result.get("resumed_from"),
        "checkpoints": result.get("checkpoints_saved"),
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
