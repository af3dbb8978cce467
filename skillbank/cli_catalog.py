"""``skillbank skill list`` (the search) and ``skillbank skill tag`` (set and remove tags).

* ``skill list [--tag KEY=VALUE ...] [--world W] [--q TEXT] ...``: the skills matching every
  filter given (``GET /api/v1/skills``), by name, with their tags.
* ``skill tag NAME KEY=VALUE [KEY=VALUE ...] [--remove KEY ...] [--version V]``: set and
  remove tags of a skill, or of one of its versions with ``--version``; prints the tags it
  then holds.
"""

from __future__ import annotations

import argparse
from datetime import datetime
from typing import Any

from skillbank.cli import Groups, add_client_options, emit
from skillbank.errors import ConfigError

_LIST_COLUMNS = ["name", "latest", "spec", "world_ids", "aliases", "tags"]


def register(groups: Groups) -> None:
    """Add ``skill list`` and ``skill tag`` to the ``skill`` group."""
    skill = groups["skill"]
    p = skill.add_parser(
        "list",
        help="list skills, filtered by world, tags, fingerprints, creator, time and text",
        description="Skills matching every filter given, by name.",
    )
    p.add_argument("--world", help="only skills with a version of this world id")
    p.add_argument("--predicate", help="only skills whose spec uses this predicate")
    p.add_argument("--prefix", help="only names starting with this")
    p.add_argument(
        "--tag",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="only skills holding this tag (on the skill or one of its versions); repeat: all",
    )
    p.add_argument("--world-fingerprint", help="only skills trained in a world of this fingerprint")
    p.add_argument("--fingerprint", help="only skills whose spec has this language fingerprint")
    p.add_argument("--creator", help="only skills with a version registered by this principal")
    p.add_argument("--created-after", type=_when, metavar="TIME", help="ISO 8601, e.g. 2026-01-31")
    p.add_argument("--created-before", type=_when, metavar="TIME", help="ISO 8601")
    p.add_argument("--q", help="only skills whose name or spec contains this (any case)")
    p.add_argument("--offset", type=int, default=0, help="skip this many skills")
    p.add_argument("--limit", type=int, default=50, help="list at most this many (1 to 200)")
    add_client_options(p)
    p.set_defaults(func=cmd_skill_list)

    p = skill.add_parser(
        "tag",
        help="set or remove tags of a skill (or of a version with --version)",
        description="Set each KEY=VALUE tag and remove each --remove KEY, then print the tags.\n"
        "The tags come right after NAME: skillbank skill tag NAME k=v --version 1",
    )
    p.add_argument("name", help="the skill's name")
    p.add_argument("tags", nargs="*", metavar="KEY=VALUE", help="tags to set")
    p.add_argument(
        "--remove", action="append", default=[], metavar="KEY", help="a tag to remove (repeat)"
    )
    p.add_argument("--version", help="tag this version (a number, alias or latest) instead")
    add_client_options(p)
    p.set_defaults(func=cmd_skill_tag)


def _client(args: argparse.Namespace) -> Any:
    from skillbank.client import Client  # the web stack, when the command runs

    return Client(args.url, token=args.token)


def _when(text: str) -> datetime:
    try:
        return datetime.fromisoformat(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an ISO 8601 time: {text!r}") from None


def _pair(text: str) -> tuple[str, str]:
    key, eq, value = text.partition("=")
    if not eq or not key:
        raise ConfigError(f"invalid tag {text!r}: write it KEY=VALUE")
    return key, value


def cmd_skill_list(args: argparse.Namespace) -> int:
    """skill list: the search."""
    for text in args.tag:
        _pair(text)
    with _client(args) as client:
        page = client.list_skills(
            world=args.world,
            predicate=args.predicate,
            prefix=args.prefix,
            tags=args.tag,
            world_fingerprint=args.world_fingerprint,
            fingerprint=args.fingerprint,
            creator=args.creator,
            created_after=args.created_after,
            created_before=args.created_before,
            q=args.q,
            offset=args.offset,
            limit=args.limit,
        )
    rows = [s.model_dump(mode="json") for s in page.data]
    emit(args, page.model_dump(mode="json"), rows, _LIST_COLUMNS)
    return 0


def cmd_skill_tag(args: argparse.Namespace) -> int:
    """skill tag: set, then remove, tags; print those held."""
    pairs = [_pair(t) for t in args.tags]
    if not pairs and not args.remove:
        raise ConfigError("give a KEY=VALUE tag to set or a --remove KEY")
    with _client(args) as client:
        held: dict[str, str] = {}
        for key, value in pairs:
            if args.version is None:
                held = client.set_skill_tag(args.name, key, value).tags
            else:
                held = client.set_version_tag(args.name, args.version, key, value).tags
        for key in args.remove:
            if args.version is None:
                held = client.remove_skill_tag(args.name, key).tags
            else:
                held = client.remove_version_tag(args.name, args.version, key).tags
    rows = [{"key": k, "value": v} for k, v in held.items()]
    emit(args, {"name": args.name, "version": args.version, "tags": held}, rows, ["key", "value"])
    return 0
