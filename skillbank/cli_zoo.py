"""``skillbank zoo list`` and ``skillbank zoo register``: the robot skills the package ships."""

from __future__ import annotations

import argparse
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
    reg = sub.add_parser("register", help="register the zoo's skills into a registry (idempotent)")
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


def cmd_zoo_register(args: argparse.Namespace) -> int:
    """``skillbank zoo register``: register the named skills (default: all) at ``--url``."""
    from skillbank.client import Client
    from skillbank.zoo import register_zoo

    with Client(args.url, token=args.token) as client:
        done = register_zoo(client, args.names or None)
    rows = [
        {"name": r.name, "version": r.version, "status": "registered" if r.created else "present"}
        for r in done
    ]
    emit(args, [asdict(r) for r in done], rows, ["name", "version", "status"])
    return 0
