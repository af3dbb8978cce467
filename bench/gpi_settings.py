"""Benchmark: the zero-shot search's settings against success and time per step.

Run::

    .venv/bin/python bench/gpi_settings.py [--world PlatesEE-v0] [--episodes 100]

For ``traverse & interrupt`` (by max) from the zoo, each setting of the search (perturbations
per component, rounds of refinement) is packaged as a policy and validated on the same seeded
episodes (seeds 20000 on, apart from the benchmarks' other seeds). The baseline, measured in the
same run, is the plainest search: the components' own proposals and one perturbation each, one
round. Prints success with its Wilson interval, validation wall time and its ratio to the
baseline's; the defaults of ``skillbank.runtime.gpi.GPIConfig`` come from this table.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from skillbank.acceptance import Acceptance
from skillbank.compose.package import PolicyComponent, policy_bundle_bytes
from skillbank.compose.validate import ValidationOptions, validate_policy
from skillbank.runtime.gpi import GPIConfig
from skillbank.skills.bundle import load_bundle
from skillbank.skills.skill import skill_from_bundle
from skillbank.zoo import ZOO_DIR

SETTINGS = [(1, 1), (4, 1), (16, 1), (32, 1), (16, 2), (16, 3), (32, 3)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--world", default="PlatesEE-v0", choices=["PlatesEE-v0", "Plates-v0"])
    parser.add_argument("--skills", default=str(ZOO_DIR / "skills"))
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--method", default="max")
    parser.add_argument(
        "--settings",
        nargs="+",
        default=[f"{s}x{i}" for s, i in SETTINGS],
        help="SAMPLESxITERATIONS, the first is the baseline",
    )
    args = parser.parse_args()
    torch.set_num_threads(1)
    suffix = "_joints" if args.world == "Plates-v0" else ""
    names = [f"traverse{suffix}", f"interrupt{suffix}"]
    skills = [skill_from_bundle(load_bundle(Path(args.skills) / f"{n}.zip")) for n in names]
    options = ValidationOptions(
        episodes=args.episodes, seed=20_000, exact=False, keep_trajectories=0
    )
    rows = []
    settings = [tuple(int(v) for v in text.split("x")) for text in args.settings]
    for samples, iterations in settings:
        gpi = GPIConfig(samples=samples, iterations=iterations)
        policy = policy_bundle_bytes(
            formula=" & ".join(names),
            acceptance=Acceptance.all(2),
            method=args.method,
            alpha=1.0,
            world_id=skills[0].world_id,
            action_space=skills[0].action_space,
            components=[
                PolicyComponent(n, 1, s.fspa, s.critic, s.actor)
                for n, s in zip(names, skills, strict=True)
            ],
            gpi=gpi,
        )
        report = validate_policy(policy, options)
        rows.append((samples, iterations, report))
        print(
            f"  samples {samples:3d} iterations {iterations}: {report.successes}/"
            f"{report.episodes} = {report.success_rate:.3f} [{report.ci_low:.3f}, "
            f"{report.ci_high:.3f}]  {report.wall_time_s:.1f} s",
            flush=True,
        )
    base = rows[0][2].wall_time_s
    print(f"\n{' & '.join(names)} by {args.method} on {args.world}, {args.episodes} episodes")
    print("samples  iterations  actions scored/state  success  95% CI            wall s  x base")
    for samples, iterations, r in rows:
        scored = 2 * (1 + samples) + (iterations - 1) * samples  # two relevant components
        print(
            f"{samples:7d}  {iterations:10d}  {scored:20d}  "
            f"{r.success_rate:7.3f}  [{r.ci_low:.3f}, {r.ci_high:.3f}]  {r.wall_time_s:6.1f}  "
            f"{r.wall_time_s / base:6.2f}"
        )


if __name__ == "__main__":
    main()
