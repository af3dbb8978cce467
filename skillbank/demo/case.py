"""A case study end to end through the REST API: train, register, compose, validate, report."""

from __future__ import annotations

import shutil
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from skillbank.demo.report import row, text_table, write_results
from skillbank.demo.server import Api, serve
from skillbank.skills.bundle import save_bundle
from skillbank.skills.config import TrainingConfig
from skillbank.skills.skill import to_bundle, train_skill

#: Draws a policy bundle's picture: (policy zip, title, path).
Drawer = Callable[[bytes, str, Path], None]


@dataclass(frozen=True)
class CaseStudy:
    world: str
    skills: Mapping[str, tuple[str, TrainingConfig]]
    compositions: Sequence[str]
    composition_options: Mapping[str, Any] = field(default_factory=dict)
    methods: Sequence[str] = ("max",)
    threshold: float = 0.9


def _train(case: CaseStudy, out: Path) -> dict[str, Path]:
    paths = {}
    for name, (spec, config) in case.skills.items():
        start = time.perf_counter()
        skill = train_skill(case.world, spec, config, show_progress_bar=False)
        paths[name] = out / f"{name}.zip"
        save_bundle(to_bundle(skill, name, "demo"), paths[name])
        took = time.perf_counter() - start
        print(
            f"  trained {name} = {spec!r}: {config.algorithm}, {took:.1f} s, "
            f"evaluation success {skill.record.eval_success_rate}",
            flush=True,
        )
    return paths


def _slug(formula: str, method: str) -> str:
    return formula.replace(" ", "").replace("&", "_and_").replace("|", "_or_") + f"_{method}"


def run_case(case: CaseStudy, out: Path, episodes: int, draw: Drawer | None) -> dict[str, Any]:
    """Run ``case``; writes bundles, policies, figures and results under ``out``."""
    if out.exists():
        shutil.rmtree(out)
    (out / "figures").mkdir(parents=True)
    start = time.perf_counter()
    print(f"1. training the skills on {case.world}", flush=True)
    bundles = _train(case, out)
    details: dict[str, Any] = {"skills": {}, "compositions": {}}
    skill_rows, composed_rows = [], []
    validate = {"episodes": episodes, "seed": 0, "threshold": case.threshold}
    with serve(f"sqlite:///{out / 'skillbank.db'}") as (url, token):
        api = Api(url, token)
        print(f"2. registering them with the registry at {url}", flush=True)
        for name, path in bundles.items():
            with path.open("rb") as fh:
                version = api.call("POST", "/skills", files={"bundle": (path.name, fh)})
            fspa = api.call("GET", f"/skills/{name}/versions/{version['version']}/fspa")
            print(f"  {name}@{version['version']}: FSPA with {fspa['n_states']} states")
        print("3. composing through POST /compositions, validating through POST /validations")
        submitted = {}
        for formula in case.compositions:
            for method in case.methods:
                body = {
                    "formula": formula,
                    "method": method,
                    "options": dict(case.composition_options),
                    "validate": validate,
                }
                answer = api.call("POST", "/compositions", json=body)
                submitted[(formula, method)] = answer["composition"]["id"]
        skill_validations = {
            name: api.call("POST", "/validations", json={"skill": name, **validate})["id"]
            for name in case.skills
        }
        exact_of_skill: dict[str, Any] = {}
        for (formula, method), cid in submitted.items():
            label = f"{formula} ({method})"
            comp = api.wait(f"/compositions/{cid}", f"composition {label}")
            exact = (comp["record"] or {}).get("exact") or {}
            for name, figures in zip(case.skills, exact.get("skills", []), strict=False):
                exact_of_skill.setdefault(name, figures)
            vid = comp["validations"][0]["id"]
            report = api.wait(f"/validations/{vid}", f"validation of {label}")["report"]
            policy = api.call("GET", f"/compositions/{cid}/policy").content
            slug = _slug(formula, method)
            (out / f"policy_{slug}.zip").write_bytes(policy)
            details["compositions"][label] = {"composition": comp, "validation": report}
            composed_rows.append(
                row(formula, f"composed ({method})", report, exact.get("composed"))
            )
            if draw is not None:
                draw(policy, f"{formula} (composed by {method})", out / "figures" / f"{slug}.png")
        for name, vid in skill_validations.items():
            report = api.wait(f"/validations/{vid}", f"validation of {name}")["report"]
            details["skills"][name] = {"validation": report, "exact": exact_of_skill.get(name)}
            skill_rows.append(row(name, "learned", report, exact_of_skill.get(name)))
            if draw is not None:
                from skillbank.compose.package import skill_policy_bytes
                from skillbank.skills.bundle import load_bundle

                policy = skill_policy_bytes(load_bundle(bundles[name]), 1)
                spec = case.skills[name][0]
                draw(policy, f"{name} = {spec} (learned)", out / "figures" / f"{name}.png")
    details["wall_time_s"] = time.perf_counter() - start
    rows = skill_rows + composed_rows
    write_results(out, rows, details)
    print()
    print(text_table(rows))
    print()
    print("success: validated episodes (seeded resets); 95% CI: Wilson interval;")
    print("exact: the policy's success probability computed on the world's model; optimum: the")
    print("optimal success probability of the (product) MDP; gap = optimum - exact; <=20: the")
    print("same within 20 steps; value gap: optimal minus achieved discounted value.")
    print(f"figures in {out / 'figures'}; results in {out / 'results.md'} and results.json")
    print(f"wall time {details['wall_time_s']:.1f} s")
    return details
