"""Entry point of ``python -m skillbank.demo`` (see the package docstring)."""

from __future__ import annotations

import argparse
import logging
import sys

from skillbank.errors import SkillbankError


def main(argv: list[str] | None = None) -> int:
    """`python -m skillbank.demo`: run the grid, plates or panda case study; 0 on success."""
    parser = argparse.ArgumentParser(prog="python -m skillbank.demo")
    parser.add_argument("--world", choices=["grid", "plates", "panda"], default="grid")
    parser.add_argument("--out", default="demo-out", help="folder for the database and figures")
    parser.add_argument("--episodes", type=int, default=200, help="validation episodes")
    parser.add_argument(
        "--retrain",
        action="store_true",
        help="plates, panda: train the world's zoo skills anew first (plates: about 95 minutes "
        "on 2 cores)",
    )
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        if args.world == "grid":
            # each demo imports its own world only
            from skillbank.demo.grid import run_grid  # noqa: PLC0415

            run_grid(args.out, args.episodes)
        elif args.world == "panda":
            # each demo imports its own world only
            from skillbank.demo.panda import run_panda  # noqa: PLC0415

            run_panda(args.out, args.episodes, args.retrain)
        else:
            # each demo imports its own world only
            from skillbank.demo.plates import run_plates  # noqa: PLC0415

            run_plates(args.out, args.episodes, args.retrain)
    except SkillbankError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
