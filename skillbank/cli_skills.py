"""``skillbank train``, ``skillbank skill export`` and ``skillbank validate`` (the CI gate).

``validate`` takes a local composed policy (e.g. downloaded) or skill bundle (e.g. trained), a
skill version (``name@version``, fetched from the server) or a composition id (its policy
fetched from the server). It exits 0 when the policy passes, 1 when it fails the threshold, 2
on bad input (saying what the argument was taken for; ``--junit-xml`` then writes an error).

``train`` checks every argument (name, world, spec, algorithm and options, output path) before
it starts training, and records in the bundle's lineage the command that trained it and the
config it ran with. With ``--remote`` the server trains and registers the skill instead
(:mod:`skillbank.cli_trainings`).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from skillbank.cli import Groups, add_client_options, add_output_options
from skillbank.cli_trainings import add_remote_options, check_skill_name, parse_config
from skillbank.errors import ConfigError, SkillbankError

EXIT_FAILED = 1
EXIT_ERROR = 2


def register(groups: Groups) -> None:
    """Add the skill commands (train, export, register, skill ...) to the parser groups."""
    top = groups[""]
    train = top.add_parser("train", help="train a skill and write its bundle")
    train.add_argument("world", help="world id or alias (grid, plates, plates_ee)")
    train.add_argument("spec", help="TLTL specification")
    train.add_argument(
        "--name",
        required=True,
        help="skill name stored in the bundle: a letter, then letters, digits or _ (64 at most)",
    )
    train.add_argument(
        "--algorithm",
        default="tabular_q",
        help="tabular_q, value_iteration, dqn, sac, td3 or ddpg",
    )
    train.add_argument("--config", default="{}", help="JSON object of training options")
    train.add_argument(
        "--steps",
        "--budget",
        dest="budget",
        type=int,
        metavar="N",
        help="the budget: environment steps, updates (tabular_q) or iterations "
        "(value_iteration); default the config's",
    )
    train.add_argument("--seed", type=int, help="the run's seed (default the config's, 0)")
    train.add_argument("-o", "--out", help="bundle path (.zip, else a directory); or --remote")
    add_remote_options(train)
    add_client_options(train)
    train.set_defaults(func=cmd_train)

    find = groups["skill"].add_parser(
        "find",
        help="find skills by what their specs mean",
        description="Skills of a world whose spec has the language of SPEC (or, with --implies,\n"
        "whose every accepted trajectory satisfies SPEC), decided exactly on their automata.",
    )
    find.add_argument("spec", help='a TLTL spec, e.g. "F g & F r"')
    find.add_argument("--world", required=True, help="the world id or alias (grid, plates, ...)")
    find.add_argument(
        "--implies", action="store_true", help="skills that imply SPEC instead of equal ones"
    )
    find.add_argument("--uses", help="only skills whose spec uses this predicate")
    find.add_argument("--limit", type=int, default=50, help="list at most this many skills")
    add_client_options(find)
    find.set_defaults(func=cmd_find)

    export = groups["skill"].add_parser("export", help="turn a trained SB3 model into a bundle")
    export.add_argument(
        "model", help="your own SB3 model .zip (SB3 unpickles it: never a file from elsewhere)"
    )
    export.add_argument("spec", help="the TLTL specification it was trained for")
    export.add_argument("--world", required=True, help="the world id or alias it was trained in")
    export.add_argument("--name", required=True, help="skill name stored in the bundle")
    export.add_argument(
        "--eval-episodes", type=int, default=0, help="episodes to evaluate the skill on"
    )
    export.add_argument("-o", "--out", required=True, help="bundle path (.zip, else a directory)")
    add_output_options(export)
    export.set_defaults(func=cmd_export)

    validate = top.add_parser(
        "validate",
        help="validate a policy in simulation (CI gate)",
        description="Roll a policy out in its world for seeded episodes and judge its success\n"
        "rate. Exit status: 0 passed, 1 below --min-success, 2 could not validate (with\n"
        "--junit-xml, the report then holds an error test case saying why).",
    )
    validate.add_argument(
        "target",
        help="what to validate: a local file or directory (a composed policy, e.g. from "
        "`skillbank policy download`, or a skill bundle, e.g. from `skillbank train`), a "
        "composition id (a UUID) or a registered skill version NAME@VERSION (VERSION: a number, "
        "an alias or latest)",
    )
    validate.add_argument(
        "--episodes", type=int, default=200, help="episodes to roll out (the most, with --sprt)"
    )
    validate.add_argument(
        "--min-success", type=float, help="fail when the interval's lower bound is below this"
    )
    validate.add_argument("--seed", type=int, default=0, help="episode i resets with seed + i")
    validate.add_argument("--sprt", action="store_true", help="stop once the test decides")
    validate.add_argument(
        "--interval",
        default="wilson",
        choices=["wilson", "clopper-pearson"],
        help="the 95%% confidence interval of the success rate",
    )
    validate.add_argument("--workers", type=int, default=1, help="rollout processes")
    validate.add_argument("--junit-xml", help="write a JUnit report here (also when exiting 2)")
    add_client_options(validate)
    validate.set_defaults(func=cmd_validate)


def _check_out(out: str) -> None:
    """Refuse now an output path that ``save_bundle`` would refuse after training."""
    path = Path(out)
    parent = path.parent if path.parent != Path("") else Path(".")
    if not parent.is_dir():
        raise ConfigError(f"-o {out}: the directory {parent} does not exist")
    if path.suffix.lower() == ".zip" and path.is_dir():
        raise ConfigError(f"-o {out}: a directory is there, not a .zip file")
    if path.suffix.lower() != ".zip" and path.exists() and not path.is_dir():
        raise ConfigError(f"-o {out}: a file is there; a bundle is a .zip file or a directory")


def cmd_find(args: argparse.Namespace) -> int:
    """``skill find SPEC --world W [--implies] [--uses P]``: the matching versions."""
    from skillbank.cli import emit
    from skillbank.client import Client

    with Client(args.url, token=args.token) as client:
        found = client.find_skills(
            args.world,
            equivalent_to=None if args.implies else args.spec,
            implies=args.spec if args.implies else None,
            uses=args.uses,
            limit=args.limit,
        )
    rows = [
        {
            "name": m.name,
            "version": m.version,
            "relation": m.relation,
            "spec": m.spec,
            "fingerprint": m.fingerprint[:16],
        }
        for m in found.matches
    ]
    emit(
        args,
        found.model_dump(mode="json"),
        rows,
        ["name", "version", "relation", "spec", "fingerprint"],
    )
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    """``skillbank train``: train a skill for a spec on a world and write its bundle (or, with
    ``--remote``, have the server train and register it)."""
    import dataclasses

    from skillbank.skills.bundle import save_bundle
    from skillbank.skills.config import training_config
    from skillbank.skills.skill import build_fspa, to_bundle, train_skill

    options = parse_config(args.config)
    if args.remote:
        if args.out:
            raise ConfigError("-o writes a local bundle; --remote registers the skill instead")
        from skillbank.cli_trainings import submit_remote

        check_skill_name(args.name)
        return submit_remote(args, options)
    remote_only = [
        flag
        for flag, value in (
            ("--version-label", args.version_label),
            ("--alias", args.alias),
            ("--no-wait", args.no_wait),
            ("--no-validate", args.no_validate),
            ("--seeds", args.seeds),
        )
        if value
    ]
    if remote_only:
        raise ConfigError(f"{', '.join(remote_only)}: only with --remote")
    if not args.out:
        raise ConfigError("give -o OUT (the bundle to write), or --remote to train on the server")
    # every argument is checked before training starts (training may take hours)
    check_skill_name(args.name)
    config = training_config(args.algorithm, options, args.budget, args.seed)
    build_fspa(args.world, args.spec)
    _check_out(args.out)
    skill = train_skill(args.world, args.spec, config, show_progress_bar=not args.json)
    command = list(getattr(args, "argv", None) or ["skillbank", *sys.argv[1:]])
    lineage = {
        "method": "train",
        "parents": [],
        "details": {"command": command, "config": config.to_dict()},
    }
    skill = dataclasses.replace(skill, lineage=lineage)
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
    """``skillbank export``: write a bundle for the user's own SB3 model and its spec."""
    from skillbank.skills.export import export_sb3
    from skillbank.skills.skill import build_fspa

    check_skill_name(args.name)
    build_fspa(args.world, args.spec)
    _check_out(args.out)

    digest = export_sb3(
        args.model, args.spec, args.world, args.name, args.out, eval_episodes=args.eval_episodes
    )
    data = {"name": args.name, "out": args.out, "sha256": digest}
    print(json.dumps(data) if args.json else f"bundle written to {args.out} (sha256 {digest})")
    return 0


def _not_a_target(target: str) -> ConfigError:
    import re

    from skillbank.skills.bundle.manifest import NAME_PATTERN

    message = f"{target!r} is not a file, a composition id (UUID) or a skill reference NAME@VERSION"
    if re.match(NAME_PATTERN, target):
        message += f"; to validate the registered skill {target!r}, give {target}@latest"
    elif "/" in target or "\\" in target or target.lower().endswith(".zip"):
        message += f"; there is no file {Path(target).resolve()}"
    return ConfigError(message)


def _local_kind(path: Path) -> str:
    """``policy`` or ``skill``: what the bundle at ``path`` is, by its ``manifest.json``."""
    import zipfile

    from skillbank.runtime.policy import MANIFEST, POLICY_KIND

    what = f"{path} is neither a composed policy nor a skill bundle"
    try:
        if path.is_dir():
            if not (path / MANIFEST).is_file():
                raise ConfigError(f"{what}: the directory has no {MANIFEST}")
            raw = (path / MANIFEST).read_bytes()
        else:
            with zipfile.ZipFile(path) as archive:
                info = archive.getinfo(MANIFEST)
                if info.file_size > 64 * 1024 * 1024:
                    raise ConfigError(f"{what}: its {MANIFEST} is too large")
                raw = archive.read(info)
        manifest = json.loads(raw)
    except zipfile.BadZipFile:
        raise ConfigError(f"{what}: it is not a zip file") from None
    except KeyError:
        raise ConfigError(f"{what}: the zip has no {MANIFEST}") from None
    except (UnicodeDecodeError, json.JSONDecodeError, OSError) as exc:
        raise ConfigError(f"{what}: its {MANIFEST} does not read ({exc})") from None
    if not isinstance(manifest, dict):
        raise ConfigError(f"{what}: its {MANIFEST} is not a JSON object")
    return "policy" if manifest.get("kind") == POLICY_KIND else "skill"


def _local_policy(path: Path) -> bytes:
    """The policy zip to validate from a local composed policy or skill bundle."""
    import io
    import zipfile

    if _local_kind(path) == "policy":
        if path.is_file():
            return path.read_bytes()
        from skillbank.runtime.policy import read_policy_files

        buffer = io.BytesIO()
        with zipfile.ZipFile(buffer, "w") as archive:
            for name, data in read_policy_files(path).items():
                archive.writestr(name, data)
        return buffer.getvalue()
    from skillbank.compose.package import skill_policy_bytes
    from skillbank.skills.bundle import load_bundle

    try:
        bundle = load_bundle(path)
    except SkillbankError as exc:
        raise ConfigError(f"{path} is a skill bundle that does not load: {exc.message}") from None
    return skill_policy_bytes(bundle)


def _policy_bytes(args: argparse.Namespace) -> bytes:
    """The policy to validate: a local bundle, a skill version or a composition's policy."""
    import re
    import tempfile

    path = Path(args.target)
    if path.exists():
        return _local_policy(path)
    from skillbank.api.schemas import VERSION_REF_PATTERN
    from skillbank.cli_compose import UUID_RE, composition_call
    from skillbank.skills.bundle.manifest import NAME_PATTERN

    target = args.target
    name, at, version = target.partition("@")
    is_skill = bool(at) and re.match(NAME_PATTERN, name) and re.match(VERSION_REF_PATTERN, version)
    if not UUID_RE.match(target) and not is_skill:
        raise _not_a_target(target)
    from skillbank.client import Client

    client = Client(args.url, token=args.token)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            if not is_skill:
                out = Path(tmp) / "policy.zip"
                return composition_call(
                    client, target, lambda: client.download_policy(target, out)
                ).read_bytes()
            from skillbank.compose.package import skill_policy_bytes
            from skillbank.skills.bundle import load_bundle

            info = client.get_version(name, version)
            bundle_path = client.download_bundle(name, info.version, tmp)
            return skill_policy_bytes(load_bundle(bundle_path), info.version)
    finally:
        client.close()


def cmd_validate(args: argparse.Namespace) -> int:
    """Exit 0 (passed), 1 (failed the threshold) or 2 (could not validate).

    With ``--junit-xml``, exit 2 writes a report too: one test case in error with the reason.
    """
    import httpx
    from pydantic import ValidationError

    from skillbank.cli import error_message

    try:
        return _validate(args)
    except (SkillbankError, ValidationError) as exc:
        message = error_message(exc)
    except httpx.TransportError as exc:
        message = f"cannot reach {args.url}: {exc}"
    print(f"error: {message}", file=sys.stderr)
    if args.junit_xml:
        from skillbank.compose.gate import junit_error_xml

        Path(args.junit_xml).write_text(junit_error_xml(args.target, message), encoding="utf-8")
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
