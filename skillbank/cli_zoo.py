"""``skillbank zoo list`` and ``skillbank zoo register``: the robot skills the package ships."""

from __future__ import annotations

import argparse
import re
import sys
from dataclasses import asdict

from skillbank.cli import Groups, add_client_options, add_output_options, emit

_COLUMNS = ["name", "world", "spec", "success", "interval", "steps"]


def register(groups: Groups) -> None:
    """Add the ``zoo`` command group (``list``, ``register``) to the parser."""
    zoo = groups[""].add_parser("zoo", help="the trained robot skills shipped with skillbank")
    groups["zoo"] = sub = zoo.add_subparsers(dest="zoo_command", required=True, metavar="COMMAND")
    listing = sub.add_parser("list", help="name, world, spec and validated success")
    listing.add_argument("--world", help="only this world (e.g. PlatesEE-v0)")
    add_output_options(listing)
    listing.set_defaults(func=cmd_zoo_list)
    reg = sub.add_parser(
        "register",
        help="register the zoo's skills whose worlds the registry knows (idempotent); says "
        "which it skipped and why",
    )
    reg.add_argument("names", nargs="*", help="only these skills (default: all)")
    add_client_options(reg)
    reg.set_defaults(func=cmd_zoo_register)


def cmd_zoo_list(args: argparse.Namespace) -> int:
    """``skillbank zoo list``: the shipped skills and their validated success rates."""
    from skillbank.zoo import zoo_entries

    entries = zoo_entries(args.world)
    rows = []
    for e in entries:
        v = e.validation
        rows.append(
            {
                "name": e.name,
                "world": e.world_id.split("/")[-1],
                "spec": e.spec,
                "success": None
                if e.success is None
                else f"{v['successes']}/{v['episodes']} = {e.success:.3f}",
                "interval": None
                if not v.get("interval")
                else "[{:.3f}, {:.3f}]".format(*v["interval"]),
                "steps": e.training.get("budget"),
            }
        )
    emit(args, [asdict(e) for e in entries], rows, _COLUMNS)
    return 0


def _extra_of(module: str) -> str:
    """The extra of skillbank's distribution that installs ``module`` ("" when none does)."""
    import importlib.metadata

    def norm(name: str) -> str:
        return re.sub(r"[-_.]+", "_", name).lower()

    try:
        requirements = importlib.metadata.requires("skillbank") or []
    except importlib.metadata.PackageNotFoundError:
        return ""
    for line in requirements:
        found = re.match(r"^\s*([A-Za-z0-9_.-]+).*extra\s*==\s*['\"]([^'\"]+)['\"]", line)
        if found and norm(found.group(1)) == norm(module):
            return found.group(2)
    return ""


def world_advice(world_id: str) -> str:
    """How a server gets the world ``world_id``: the packages a world skillbank ships needs,
    else how an operator adds a world."""
    import importlib.resources

    from skillbank.worlds import ENTRY_POINT_GROUP, WORLD_PATH_VARIABLE, load_world_file

    folder = importlib.resources.files("skillbank.worlds") / "builtin"
    for item in folder.iterdir():
        if not item.name.endswith(".toml"):
            continue
        with importlib.resources.as_file(item) as path:
            definition = load_world_file(path)
        if definition.id == world_id and definition.imports:
            extras = sorted({e for e in map(_extra_of, definition.imports) if e})
            install = " or ".join(f"pip install 'skillbank[{e}]'" for e in extras)
            return (
                f"a world skillbank ships, made with {', '.join(definition.imports)}, which the "
                f"server lacks ({install or 'install it'} there and restart it)"
            )
    return (
        f"an operator adds a world with a world file in {WORLD_PATH_VARIABLE} or a package's "
        f"'{ENTRY_POINT_GROUP}' entry point"
    )


def cmd_zoo_register(args: argparse.Namespace) -> int:
    """``skillbank zoo register``: register the named skills (default: all) whose worlds the
    registry at ``--url`` knows; exit 1 when a skill named on the command line was skipped."""
    from skillbank.client import Client
    from skillbank.zoo import register_known_worlds

    with Client(args.url, token=args.token) as client:
        done = register_known_worlds(client, args.names or None, advice=world_advice)
    rows = [
        {"name": r.name, "version": r.version, "status": "registered" if r.created else "present"}
        for r in done.registered
    ]
    data = {
        "registered": [asdict(r) for r in done.registered],
        "skipped": [asdict(s) for s in done.skipped],
    }
    emit(args, data, rows, ["name", "version", "status"])
    for skipped in done.skipped:
        print(f"skipped {skipped.name} ({skipped.world_id}): {skipped.reason}", file=sys.stderr)
    return 1 if args.names and done.skipped else 0
