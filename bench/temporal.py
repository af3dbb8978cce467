"""Temporal composition: new sequential and until-style specs served from stored primitives.

The bench's registry (a fresh SQLite database) holds only the primitives, ``F p`` for every
actionable predicate, and the avoid skills named below; each generated spec is planned by the
registry (``plan_spec(..., temporal=True)``: exact reuse by the residual index, options
elsewhere), composed with no new environment step, and judged:

* grid world: the composed policy's exact success probability on the model against the
  optimum value iteration gives for the spec (target: within 0.05 for >= 90% of the specs);
* PlatesEE-v0: validated success on 200 seeded episodes (seeds 0-199) with Wilson intervals
  (target: >= 0.80 for >= 80% of the specs).

Specs come from a grammar over the world's reach predicates ``P`` (``seq(p1..pk) =
F(p1 & F(p2 & ... F pk))``, consecutive predicates distinct):

    seq(k = 2..4)            "visit p1, then p2, ..."
    !x U seq(k = 2..3)       "never x before p1"           (x not p1)
    F(p1 & (!x U seq(p2..))) "after p1, never x before p2"  (x not p1, p2)

drawn with ``--seed``; a draw that is stored, or that a Boolean combination of stored specs
already serves (``plan_by_spec`` succeeds), is left out and drawn again.

    .venv/bin/python bench/temporal.py --world grid --specs 24 --seed 0
    .venv/bin/python bench/temporal.py --world ee --specs 10 --seed 0 --skills bench/out/primitives
"""

from __future__ import annotations

import os

# one torch thread per process: the validation's two worker processes share two cores, and
# more threads than cores made each small critic batch four times slower here
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import json
import random
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from skillbank.compose.query import parse_query
from skillbank.compose.service import CompositionOptions, Operand, compose
from skillbank.compose.temporal import TemporalPlan
from skillbank.compose.validate import ValidationOptions, validate_policy
from skillbank.errors import SkillbankError, SpecNotCoveredError
from skillbank.registry import Database, Registry, migrate
from skillbank.registry.spec_catalog import plan_by_spec, plan_spec
from skillbank.skills.bundle import load_bundle, save_bundle
from skillbank.skills.config import ValueIterationConfig
from skillbank.skills.skill import to_bundle, train_skill

GRID = "skillbank/GridWorld-v0"
EE = "skillbank/PlatesEE-v0"
WORLDS: dict[str, dict[str, Any]] = {
    "grid": {
        "id": GRID,
        "predicates": ["r", "g", "b"],
        "primitives": {"reach_r": "F r", "reach_g": "F g", "reach_b": "F b"},
        "avoid": {"r_avoid_b": "!b U r", "g_avoid_r": "!r U g", "b_avoid_g": "!g U b"},
    },
    "ee": {
        "id": EE,
        "predicates": ["psi_r", "psi_g", "psi_b"],
        # the specs are over the plates; the hand's primitive (F psi_h) is not one they need
        "primitives": {"reach_red": "F psi_r", "reach_green": "F psi_g", "reach_blue": "F psi_b"},
        "avoid": {},
    },
}


def seq(ps: list[str]) -> str:
    """``F(p1 & F(p2 & ... F pk))``."""
    if len(ps) == 1:
        return f"F {ps[0]}"
    return f"F({ps[0]} & {seq(ps[1:])})"


def _walk(rng: random.Random, preds: list[str], k: int) -> list[str]:
    out = [rng.choice(preds)]
    while len(out) < k:
        out.append(rng.choice([p for p in preds if p != out[-1]]))
    return out


def draw_spec(rng: random.Random, preds: list[str]) -> str:
    """One spec of the module docstring's grammar."""
    form = rng.choice(["seq", "seq", "never_before", "after_never"])
    if form == "seq":
        return seq(_walk(rng, preds, rng.choice([2, 3, 4])))
    if form == "never_before":
        ps = _walk(rng, preds, rng.choice([2, 3]))
        x = rng.choice([p for p in preds if p != ps[0]])
        return f"!{x} U ({ps[0]} & {seq(ps[1:])})"
    ps = _walk(rng, preds, rng.choice([2, 3]))
    x = rng.choice([p for p in preds if p not in ps[:2]])
    rest = ps[1] if len(ps) == 2 else f"({ps[1]} & {seq(ps[2:])})"
    return f"F({ps[0]} & (!{x} U {rest}))"


def specs_for(registry: Registry, world: dict[str, Any], n: int, seed: int) -> list[str]:
    """``n`` distinct drawn specs that no Boolean combination of stored specs serves."""
    rng = random.Random(seed)
    stored = set(world["primitives"].values()) | set(world["avoid"].values())
    out: list[str] = []
    for _ in range(50 * n):
        spec = draw_spec(rng, world["predicates"])
        if spec in out or spec in stored:
            continue
        try:
            plan_by_spec(registry, spec, world["id"])
        except SpecNotCoveredError:
            out.append(spec)
        if len(out) == n:
            break
    return out


def fresh_registry(tmp: Path) -> Registry:
    db = Database(f"sqlite:///{tmp / 'registry.db'}")
    migrate.upgrade(db)
    return Registry(db)


def grid_bundles(world: dict[str, Any]) -> dict[str, Any]:
    """The grid primitives and avoid skills, by value iteration (exact critics)."""
    specs = {**world["primitives"], **world["avoid"]}
    return {
        name: to_bundle(train_skill(GRID, spec, ValueIterationConfig()), name)
        for name, spec in specs.items()
    }


def ee_bundles(world: dict[str, Any], skills: Path) -> dict[str, Any]:
    """The PlatesEE primitives from ``skills`` (``<name>.zip``), the zoo's reach_green else."""
    out = {}
    for name in world["primitives"]:
        path = skills / f"{name}.zip"
        if not path.is_file():
            path = Path("skillbank/zoo/skills") / f"{name}.zip"
        if path.is_file():
            out[name] = load_bundle(path)
        else:
            print(f"  no bundle for {name} (looked in {skills} and the zoo)", file=sys.stderr)
    return out


def run_spec(
    registry: Registry,
    bundles: dict[str, Any],
    world: dict[str, Any],
    spec: str,
    episodes: int,
    workers: int = 1,
) -> dict[str, Any]:
    """Plan, compose and judge one spec; its row of the table."""
    row: dict[str, Any] = {"spec": spec}
    start = time.perf_counter()
    try:
        plan = plan_spec(registry, spec, world["id"], temporal=True)
    except SkillbankError as exc:
        row.update(composed=False, error=exc.message)
        return row
    if not isinstance(plan, TemporalPlan):
        row.update(composed=False, error=f"served by a Boolean combination: {plan.query}")
        return row
    operands = [Operand(c.name, c.version, bundles[c.name]) for c in plan.components]
    query = parse_query(plan.query_text())
    out = compose(operands, query, CompositionOptions(temporal=spec))
    row["compose_s"] = time.perf_counter() - start
    counts = plan.counts()
    row.update(
        composed=True,
        exact_states=counts["exact"],
        option_states=counts["option"],
        states=plan.fspa.n_states,
        non_terminal=plan.fspa.n_states - counts["final"] - counts["trap"],
        skills=[c.label for c in plan.components],
    )
    exact = (out.record.get("exact") or {}).get("composed")
    if exact is not None:
        row.update(success=exact["success"], optimum=exact["optimal_success"])
        row["gap"] = exact["optimal_success"] - exact["success"]
    else:
        options = ValidationOptions(episodes=episodes, seed=0, workers=workers, keep_trajectories=0)
        report = validate_policy(out.policy_zip, options)
        row.update(
            success=report.success_rate,
            successes=report.successes,
            episodes=report.episodes,
            interval=[report.ci_low, report.ci_high],
            validate_s=report.wall_time_s,
        )
    return row


def summary(rows: list[dict[str, Any]], world: str) -> dict[str, Any]:
    composed = [r for r in rows if r["composed"]]
    states = sum(r["states"] for r in composed)
    options = sum(r["option_states"] for r in composed)
    non_terminal = sum(r["non_terminal"] for r in composed)
    out: dict[str, Any] = {
        "specs": len(rows),
        "composed": len(composed),
        "option_states": options,
        "states": states,
        "option_fraction": options / states if states else 0.0,
        "option_fraction_non_terminal": options / non_terminal if non_terminal else 0.0,
    }
    if world == "grid":
        near = [r for r in composed if r["gap"] <= 0.05]
        out["within_0.05"] = len(near)
        out["target_met"] = len(near) >= 0.9 * len(rows) and out["option_fraction"] >= 0.3
    else:
        good = [r for r in composed if r["success"] >= 0.80]
        out["success_0.80"] = len(good)
        out["target_met"] = len(good) >= 0.8 * len(rows) and out["option_fraction"] >= 0.3
    return out


def print_table(rows: list[dict[str, Any]], world: str) -> None:
    print(f"{'spec':42s} exact  option  success          optimum  compose s")
    for r in rows:
        if not r["composed"]:
            print(f"{r['spec']:42s} not composed: {r['error'][:60]}")
            continue
        if world == "grid":
            judged = f"{r['success']:.4f}          {r['optimum']:.4f}"
        else:
            lo, hi = r["interval"]
            judged = f"{r['successes']}/{r['episodes']} [{lo:.2f}, {hi:.2f}]  -     "
        print(
            f"{r['spec']:42s} {r['exact_states']:5d}  {r['option_states']:6d}  {judged}  "
            f"{r['compose_s']:8.2f}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    parser.add_argument("--world", choices=sorted(WORLDS), default="grid")
    parser.add_argument("--specs", type=int, default=24)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--skills", type=Path, default=Path("bench/out/primitives"))
    parser.add_argument("--workers", type=int, default=2, help="validation worker processes")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    world = WORLDS[args.world]
    with tempfile.TemporaryDirectory() as tmp:
        registry = fresh_registry(Path(tmp))
        bundles = grid_bundles(world) if args.world == "grid" else ee_bundles(world, args.skills)
        for name, bundle in bundles.items():
            path = Path(tmp) / f"{name}.zip"
            save_bundle(bundle, path)
            registry.register_bundle(path)
        specs = specs_for(registry, world, args.specs, args.seed)
        rows = []
        for spec in specs:
            rows.append(run_spec(registry, bundles, world, spec, args.episodes, args.workers))
            print(json.dumps(rows[-1]), flush=True)
        registry.db.dispose()
    print_table(rows, args.world)
    result = summary(rows, args.world)
    print(json.dumps(result, indent=1))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"rows": rows, "summary": result}, indent=1))


if __name__ == "__main__":
    main()
