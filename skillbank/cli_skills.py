"""``skillbank train``, ``skillbank skill export`` and ``skillbank validate`` (the CI gate).

``validate`` takes a downloaded policy bundle (a path), a skill version (``name@version``,
fetched from the server) or a composition id (its policy fetched from the server). It exits 0
when the policy passes, 1 when it fails the threshold, 2 on bad input.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from skillbank.cli import Groups, add_client_options, add_output_options
from skillbank.errors import ConfigError, SkillbankError

EXIT_FAILED = 1
EXIT_ERROR = 2


def register(groups: Groups) -> None:
    top = groups[""]
    train = top.add_parser("train", help="train a skill and write its bundle")
    train.add_argument("world", help="world id or alias (grid, plates, plates_ee)")
    train.add_argument("spec", help="TLTL specification")
    train.add_argument("--name", required=True, help="skill name stored in the bundle")
    train.add_argument("--algorithm", default="tabular_q", help="tabular_q, dqn, sac, td3, ddpg")
    train.add_argument("--config", default="{}", help="JSON of training options")
    train.add_argument("-o", "--out", required=True, help="bundle path (.zip or directory)")
    add_output_options(train)
    train.set_defaults(func=cmd_train)

    export = groups["skill"].add_parser("export", help="turn a trained SB3 model into a bundle")
    export.add_argument(
        "model", help="your own SB3 model .zip (SB3 unpickles it: never a file from elsewhere)"
    )
    export.add_argument("spec", help="the TLTL specification it was trained for")
    export.add_argument("--world", required=True)
    export.add_argument("--name", required=True)
    export.add_argument("--eval-episodes", type=int, default=0)
    export.add_argument("-o", "--out", required=True)
    add_output_options(export)
    export.set_defaults(func=cmd_export)

    validate = top.add_parser("validate", help="validate a policy in simulation (CI gate)")
    validate.add_argument("target", help="policy.zip, skill@version or a composition id")
    validate.add_argument("--episodes", type=int, default=200)
    validate.add_argument("--min-success", type=float, help="fail below this lower bound")
    validate.add_argument("--seed", type=int, default=0)
    validate.add_argument("--sprt", action="store_true", help="stop once the test decides")
    validate.add_argument("--interval", default="wilson", choices=["wilson", "clopper-pearson"])
    validate.add_argument("--workers", type=int, default=1, help="rollout processes")
    validate.add_argument("--junit-xml", help="write a JUnit report here")
    add_client_options(validate)
    validate.set_defaults(func=cmd_validate)


def _options(text: str) -> dict[str, Any]:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"--config is not valid JSON: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError("--config must be a JSON object")
    return data


def cmd_train(args: argparse.Namespace) -> int:
    from skillbank.skills.bundle import save_bundle
    from skillbank.skills.config import config_from_dict
    from skillbank.skills.skill import to_bundle, train_skill

    config = config_from_dict({**_options(args.config), "algorithm": args.algorithm})
    skill = train_skill(args.world, args.spec, config, show_progress_bar=not args.json)
    digest = save_bundle(to_bundle(skill, args.name), args.out)
    record = skill.record.to_dict()
    data = {"name": args.name, "out": args.out, "sha256": digest, "record": record}
    if args.json:
        print(json.dumps(data, indent=2, default=str))
    else:
        r = skill.record
        rate = "not evaluated" if r.eval_success_rate is None else f"{r.eval_success_rate:.3f}"
        print(
            f"{args.name}: {args.algorithm} on {skill.world_id}, success rate {rate} "
            f"({r.eval_episodes} evaluation episodes)"
        )
        print(f"bundle written to {args.out} (sha256 {digest})")
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from skillbank.skills.export import export_sb3

    digest = export_sb3(
        args.model, args.spec, args.world, args.name, args.out, eval_episodes=args.eval_episodes
    )
    data = {"name": args.name, "out": args.out, "sha256": digest}
    print(json.dumps(data) if args.json else f"bundle written to {args.out} (sha256 {digest})")
    return 0


def _policy_bytes(args: argparse.Namespace) -> bytes:
    """The policy to validate: a local bundle, a skill version or a composition's policy."""
    import tempfile

    path = Path(args.target)
    if path.exists():
        return path.read_bytes()
    from skillbank.workers.client import CompositionClient

    client = CompositionClient(args.url, token=args.token)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            if "@" not in args.target:
                return client.download_policy(args.target, Path(tmp) / "policy.zip").read_bytes()
            from skillbank.compose.package import skill_policy_bytes
            from skillbank.skills.bundle import load_bundle

            name, version = args.target.split("@", 1)
            info = client.get_version(name, version)
            bundle_path = client.download_bundle(name, info.version, tmp)
            return skill_policy_bytes(load_bundle(bundle_path), info.version)
    finally:
        client.close()


def cmd_validate(args: argparse.Namespace) -> int:
    """Exit 0 (passed), 1 (failed the threshold) or 2 (could not validate)."""
    import httpx

    try:
        return _validate(args)
    except SkillbankError as exc:
        message = " ".join(exc.message.split())
    except httpx.TransportError as exc:
        message = f"cannot reach {args.url}: {exc}"
    print(f"error: {message}", file=sys.stderr)
    return EXIT_ERROR


def _validate(args: argparse.Namespace) -> int:
    from skillbank.compose.gate import junit_xml, passed, summary
    from skillbank.compose.validate import ValidationOptions, validate_policy

    options = ValidationOptions(
        episodes=args.episodes,
        seed=args.seed,
        threshold=args.min_success,
        sprt=args.sprt,
        interval=args.interval,
        workers=args.workers,
    )
    report = validate_policy(_policy_bytes(args), options)
    if args.junit_xml:
        Path(args.junit_xml).write_text(junit_xml(report, args.target), encoding="utf-8")
    if args.json:
        print(json.dumps(report.to_dict() | {"trajectories": []}, indent=2, default=str))
    else:
        print(summary(report, args.target))
    return 0 if passed(report) else EXIT_FAILED
