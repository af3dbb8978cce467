"""``skillbank skill card`` and ``skillbank policy export``: what a model hub's users take away.

* ``skill card NAME[@VERSION] [-o README.md]`` prints (or writes) the version's model card,
  the Markdown the server renders from its records (``GET .../versions/{v}/card``); VERSION
  is a number, an alias or ``latest`` (the default).
* ``policy export COMPOSITION_ID --format onnx -o DIR`` downloads the composition's policy
  (as ``policy download`` does, checked against its sha256) and writes its networks as ONNX
  graphs with the automaton, observation layout and selection rule as JSON beside them
  (:mod:`skillbank.runtime.onnx_export`), for :mod:`skillbank.runtime.onnx` or a runner in
  another language.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from skillbank.cli import Groups, add_client_options, emit
from skillbank.errors import ConfigError

EXPORT_FORMATS = ("onnx",)


def register(groups: Groups) -> None:
    """Add ``skill card`` and ``policy export``."""
    card = groups["skill"].add_parser("card", help="a version's model card (Markdown)")
    card.add_argument("ref", metavar="NAME[@VERSION]", help="the skill, e.g. traverse@2")
    card.add_argument("-o", "--out", help="write the card to this file (e.g. README.md)")
    add_client_options(card)
    card.set_defaults(func=cmd_skill_card)

    export = groups["policy"].add_parser(
        "export", help="export a composition's policy for deployment (ONNX graphs + JSON)"
    )
    export.add_argument("composition_id", help="the composition's id (a UUID)")
    export.add_argument("--format", choices=EXPORT_FORMATS, default="onnx", help="onnx")
    export.add_argument("-o", "--out", required=True, help="the directory to write (new or empty)")
    add_client_options(export)
    export.set_defaults(func=cmd_policy_export)


def split_reference(ref: str) -> tuple[str, str]:
    """``NAME[@VERSION]`` as ``(name, version)`` (version ``latest`` when not given)."""
    name, _, version = ref.partition("@")
    if not name or (ref.endswith("@") and not version):
        raise ConfigError(f"{ref!r} is not NAME or NAME@VERSION (e.g. traverse@2)")
    return name, version or "latest"


def cmd_skill_card(args: argparse.Namespace) -> int:
    """Print or write a version's model card."""
    from skillbank.client import Client

    name, version = split_reference(args.ref)
    with Client(args.url, token=args.token) as client:
        card = client.get_card(name, version)
    if args.out:
        Path(args.out).write_text(card, encoding="utf-8")
        print(f"card of {name}@{version} written to {args.out}", file=sys.stderr)
    else:
        sys.stdout.write(card)
    return 0


def cmd_policy_export(args: argparse.Namespace) -> int:
    """Download a composition's policy and export it (``--format onnx``)."""
    from skillbank.cli_compose import composition_call

    out = Path(args.out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise ConfigError(f"{out} exists and is not an empty directory; choose another -o")
    try:
        from skillbank.runtime.onnx_export import export_onnx
    except ImportError as exc:
        raise ConfigError(f"ONNX export needs pip install 'skillbank[onnx]' ({exc})") from None
    from skillbank.client import Client

    ident = args.composition_id
    with tempfile.TemporaryDirectory() as tmp, Client(args.url, token=args.token) as client:
        zipped = composition_call(
            client, ident, lambda: client.download_policy(ident, Path(tmp) / "policy.zip")
        )
        manifest = export_onnx(zipped, out)
    files = sorted(p.name for p in out.iterdir())
    data = {"out": str(out), "manifest": manifest.name, "files": files}
    emit(args, data, [{"file": f} for f in files], ["file"])
    return 0
