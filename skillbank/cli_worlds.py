"""``skillbank world list | show | check``: the worlds this installation knows, and a check of
a world file.

* ``world list``: id, aliases, source, world fingerprint (its first 12 digits) and
  description of every world this process knows (the built-ins, installed packages'
  ``skillbank.worlds`` entry points, the files of ``SKILLBANK_WORLD_PATH``).
* ``world show NAME``: one world (an id, an alias or a world file): fields, constants,
  predicates with their expressions, the env's spaces, capabilities, fingerprint and package
  versions.
* ``world check FILE [--spec SPEC] [--steps N]``: :func:`skillbank.worlds.check.check_world`
  on a world file (or a known world): Gymnasium's ``check_env`` on the FSPA-wrapped env, and
  how often each predicate held under random actions. Exit 1 when the file is wrong, the env
  fails to construct or ``check_env`` fails; a predicate that never held is flagged.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from skillbank.cli import Groups, add_output_options, emit, format_table

_LIST_COLUMNS = ["id", "aliases", "source", "fingerprint", "description"]
_FINGERPRINT_DIGITS = 12


def register(groups: Groups) -> None:
    """Add the ``world`` command group (``list``, ``show``, ``check``)."""
    world = groups[""].add_parser("world", help="the worlds this installation knows")
    groups["world"] = sub = world.add_subparsers(
        dest="world_command", required=True, metavar="COMMAND"
    )
    listing = sub.add_parser(
        "list", help="id, aliases, source, fingerprint and description of every known world"
    )
    add_output_options(listing)
    listing.set_defaults(func=cmd_world_list)
    show = sub.add_parser(
        "show", help="a world's fields, constants, predicates, spaces and fingerprint"
    )
    show.add_argument("name", help="a world id, an alias (grid, plates, ...) or a world file")
    add_output_options(show)
    show.set_defaults(func=cmd_world_show)
    check = sub.add_parser(
        "check",
        help="check a world file: Gymnasium's check_env and how often each predicate holds",
        description="Make the world's env, run Gymnasium's check_env on it wrapped with a\n"
        "spec's FSPA (render check skipped), then take random actions and count how often\n"
        "each predicate held. Exit status: 0 checked, 1 the file or the env is wrong.",
    )
    check.add_argument("file", help="a world file (*.toml), or a known world's id or alias")
    check.add_argument(
        "--spec",
        action="append",
        help='a TLTL spec to check the FSPA-wrapped env with, repeatable (default: "F p" for '
        "each actionable predicate p)",
    )
    check.add_argument("--steps", type=int, default=1000, help="random steps to take")
    check.add_argument("--seed", type=int, default=0, help="the random steps' seed")
    add_output_options(check)
    check.set_defaults(func=cmd_world_check)


def _world(name: str) -> Any:
    from skillbank.worlds import get_world, is_world_file

    if is_world_file(name):
        from skillbank.worlds import World, load_world_file

        # looked at, not added to this process's catalog
        return World(load_world_file(name), f"file {name}")
    return get_world(name)


def _space_text(space: Any) -> str:
    """A space on one line (a long Box as its shape and dtype)."""
    text = " ".join(str(space).split())
    if len(text) > 100 and hasattr(space, "shape"):
        return f"{type(space).__name__}(shape={space.shape}, {getattr(space, 'dtype', '')})"
    return text


def _prefix(fingerprint: str) -> str:
    return fingerprint[:_FINGERPRINT_DIGITS]


def cmd_world_list(args: argparse.Namespace) -> int:
    """``skillbank world list``: every world this process knows."""
    from skillbank.worlds import known_worlds

    worlds = known_worlds()
    data: list[dict[str, Any]] = [
        {
            "id": w.id,
            "aliases": list(w.definition.aliases),
            "source": w.source,
            "world_fingerprint": w.fingerprint,
            "description": w.definition.description,
        }
        for w in worlds
    ]
    rows = [{**d, "fingerprint": _prefix(w.fingerprint)} for d, w in zip(data, worlds, strict=True)]
    emit(args, data, rows, _LIST_COLUMNS)
    return 0


# -- show ----------------------------------------------------------------------------------------


def _space_json(space: Any) -> dict[str, Any]:
    from skillbank.errors import SkillbankError
    from skillbank.skills.spaces import space_to_dict

    try:
        return space_to_dict(space)
    except SkillbankError:
        return {"description": str(space)}


def _spaces(world: Any) -> dict[str, Any]:
    """The env's own observation space, the state vector's and the action space (the env is
    made to read them; a world whose env does not construct says why)."""
    from skillbank.errors import SkillbankError

    try:
        env = world.make()
    except SkillbankError as exc:
        return {"error": exc.message}
    try:
        return {
            "env_observation_space": str(env.inner.observation_space),
            "observation_space": _space_json(env.observation_space),
            "action_space": _space_json(env.action_space),
            "layout": env.layout.to_json(),
            "text": {
                "env observation": _space_text(env.inner.observation_space),
                "state vector": _space_text(env.observation_space),
                "actions": _space_text(env.action_space),
            },
        }
    finally:
        env.close()


def show_data(world: Any) -> dict[str, Any]:
    """What ``world show --json`` prints: the world's description and its spaces."""
    data: dict[str, Any] = world.describe()
    data["spaces"] = _spaces(world)
    return data


def _facts(world: Any, spaces: dict[str, Any]) -> list[tuple[str, str]]:
    d = world.definition
    env = f"entry_point {d.entry_point}" if d.entry_point else f"Gymnasium id {d.env}"
    if d.kwargs:
        env += " " + json.dumps(dict(d.kwargs), sort_keys=True)
    facts = [
        ("id", world.id),
        ("aliases", ", ".join(d.aliases) or "-"),
        ("description", d.description or "-"),
        ("source", world.source),
        ("env", env),
        ("imports", ", ".join(d.imports) or "-"),
        ("episode", f"{d.episode_steps} steps, the env's termination: {d.termination}"),
        ("world fingerprint", world.fingerprint),
        ("packages", ", ".join(f"{k} {v}" for k, v in world.package_versions.items()) or "-"),
        (
            "capabilities",
            ", ".join(f"{k}={'yes' if v else 'no'}" for k, v in world.capabilities().items()),
        ),
    ]
    if "error" in spaces:
        facts.append(("spaces", f"not read: {spaces['error']}"))
    else:
        facts += [(k, v) for k, v in spaces["text"].items()]
    facts.append(("state vector size", str(world.signature.dim)))
    return facts


def _print_show(world: Any, spaces: dict[str, Any]) -> None:
    facts = _facts(world, spaces)
    width = max(len(k) for k, _ in facts)
    for key, value in facts:
        print(f"{key.ljust(width)}  {value}")
    sig = world.signature
    constants = {name for name, _ in world.definition.constants}
    fields = [
        {
            "field": f.name,
            "slot": str(f.start) if f.stop is None else f"[{f.start}, {f.stop})",
            "kind": "constant" if f.name in constants else "observation",
        }
        for f in sig.fields
    ]
    print("\n" + format_table(fields, ["field", "slot", "kind"]))
    if world.definition.constants:
        values = [{"constant": n, "value": v} for n, v in world.definition.constants]
        print("\n" + format_table(values, ["constant", "value"]))
    labelled = set(world.definition.label_names)
    predicates = [
        {
            "predicate": p.name,
            "actionable": "yes" if p.actionable else "no",
            "expression": p.text + (" (label function)" if p.name in labelled else ""),
        }
        for p in sig.predicates
    ]
    print("\n" + format_table(predicates, ["predicate", "actionable", "expression"]))


def cmd_world_show(args: argparse.Namespace) -> int:
    """``skillbank world show NAME``: one world in full."""
    world = _world(args.name)
    data = show_data(world)
    if args.json:
        data["spaces"].pop("text", None)
        print(json.dumps(data, indent=2, sort_keys=True, default=str))
    else:
        _print_show(world, data["spaces"])
    return 0


# -- check ---------------------------------------------------------------------------------------


def _print_check(report: Any) -> None:
    fingerprint = _prefix(report.world_fingerprint)
    print(f"world {report.world_id} ({report.source}), fingerprint {fingerprint}")
    print(f"state vector: {report.observation}")
    print(f"actions: {report.action_space}")
    print("\ncheck_env (gymnasium.utils.env_checker, render check skipped):")
    for check in report.checks:
        what = f"the world wrapped with the FSPA of {check.spec!r}" if check.spec else "the world"
        print(f"  {what}: {'passed' if check.passed else 'FAILED: ' + check.error}")
        for text in check.warnings:
            print(f"    warning: {text}")
    print(
        f"\n{report.steps} random steps ({report.episodes} episodes): how often each predicate held"
    )
    rows = [
        {
            "predicate": f.name,
            "actionable": "yes" if f.actionable else "no",
            "held": f"{f.held}/{f.states}",
            "rate": f"{f.rate:.3f}",
            "max_rho": f"{f.max_robustness:.4g}",
            "definition": f.definition,
            "note": "NEVER HELD" if f.held == 0 else "",
        }
        for f in report.frequencies
    ]
    print(
        format_table(
            rows, ["predicate", "actionable", "held", "rate", "max_rho", "definition", "note"]
        )
    )
    if report.never_held:
        print(
            f"\nnote: {', '.join(report.never_held)} never held in {report.steps} random steps: "
            "check the fields, constants, units and signs of the definition (max_rho: how "
            "close it came); a random policy may also just never get there"
        )


def cmd_world_check(args: argparse.Namespace) -> int:
    """``skillbank world check FILE``: exit 0 when every check_env run passed, else 1."""
    from skillbank.sim import FSPAEnv
    from skillbank.worlds.check import check_world

    report = check_world(
        _world(args.file), wrap=FSPAEnv, specs=args.spec, steps=args.steps, seed=args.seed
    )
    if args.json:
        print(json.dumps(report.to_dict(), indent=2, sort_keys=True, default=str))
    else:
        _print_check(report)
    return 0 if report.passed else 1
