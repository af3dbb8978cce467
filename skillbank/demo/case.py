"""A case study end to end through the REST API: train (or take from the zoo), register,
compose, validate, report."""

from __future__ import annotations

import os
import shutil
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from contextlib import closing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from skillbank.client import Client
from skillbank.compose.package import skill_policy_bytes
from skillbank.demo.report import row, text_table, write_results
from skillbank.demo.server import serve
from skillbank.errors import JobError
from skillbank.skills.bundle import load_bundle, save_bundle
from skillbank.skills.config import TrainingConfig
from skillbank.skills.skill import to_bundle, train_skill
from skillbank.zoo import zoo_entry

#: Where ``skillbank serve`` (default host and port) serves the registry's pages.
UI_URL = "http://127.0.0.1:8000/"

#: Draws a policy bundle's picture: (policy zip, title, path).
Drawer = Callable[[bytes, str, Path], None]


@dataclass(frozen=True)
class CaseStudy:
    """:param skills: name -> (spec, training config), or None for the zoo's skill of that name.
    :param compositions: composed with every one of ``methods``; ``extra``: (formula, method).
    :param by_spec: tasks composed by specification (``POST /compositions`` with ``spec``):
        the registry finds the stored skills whose composition has the task's language.
    :param temporal: tasks no Boolean combination serves, composed along their automata
        (``temporal: true``): exact states and options.
    """

    world: str
    skills: Mapping[str, tuple[str, TrainingConfig] | None]
    compositions: Sequence[str]
    composition_options: Mapping[str, Any] = field(default_factory=dict)
    methods: Sequence[str] = ("max",)
    threshold: float = 0.9
    extra: Sequence[tuple[str, str]] = ()
    validation_options: Mapping[str, Any] = field(default_factory=dict)
    by_spec: Sequence[str] = ()
    temporal: Sequence[str] = ()

    def submissions(self) -> list[tuple[str, str]]:
        """(formula, method) of every composition the case submits."""
        return [(f, m) for f in self.compositions for m in self.methods] + list(self.extra)


def _train(case: CaseStudy, out: Path) -> dict[str, Path]:
    paths = {}
    for name, trained in case.skills.items():
        if trained is None:
            entry = zoo_entry(name)
            entry.read_verified()
            paths[name] = entry.path
            rate = entry.success
            print(f"  {name} = {entry.spec!r}: from the zoo (validated success {rate})")
            continue
        spec, config = trained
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


def _compose_temporal(client: Client, case: CaseStudy) -> dict[str, Any]:
    """Compose each of ``case.temporal`` along its automaton; the plan's counts and, on a world
    with a model, the exact success against the spec's optimum."""
    out: dict[str, Any] = {}
    for spec in case.temporal:
        answer = client.compose(spec=spec, world=case.world, temporal=True)
        if answer.job is not None:
            _finished(client, answer.job.id, f"temporal composition of {spec!r}")
        comp = client.get_composition(answer.composition.id)
        record = comp.record or {}
        counts = (record.get("temporal") or {}).get("counts", {})
        exact = (record.get("exact") or {}).get("composed") or {}
        line = f"  {spec!r} along its automaton: {comp.formula} ({counts.get('exact')} exact "
        line += f"states, {counts.get('option')} option states)"
        if exact:
            line += (
                f", exact success {exact['success']:.4f} (optimum {exact['optimal_success']:.4f})"
            )
        print(line, flush=True)
        out[spec] = {"composition": comp.id, "counts": counts, "exact": exact or None}
    return out


def _compose_by_spec(client: Client, case: CaseStudy) -> dict[str, Any]:
    """Find the skills of each of ``case.by_spec`` and compose them; what was chosen."""
    out: dict[str, Any] = {}
    for spec in case.by_spec:
        found = client.find_skills(case.world, equivalent_to=spec)
        print(f"  skills equivalent to {spec!r}: {[m.name for m in found.matches] or 'none'}")
        answer = client.compose(spec=spec, world=case.world)
        chosen = answer.composition.by_spec or {}
        proof = chosen.get("proof", {})
        print(
            f"  composed by spec {spec!r}: {chosen.get('query')} (same language, "
            f"{proof.get('states_searched')} pairs of states searched)",
            flush=True,
        )
        for served in chosen.get("skills", []):
            print(
                f"    {served['skill']}@{served['version']} ({served['spec']!r}) serves "
                f"{served['formula']!r}"
            )
        if answer.job is not None:
            _finished(client, answer.job.id, f"composition of {spec!r}")
        comp = client.get_composition(answer.composition.id)
        exact = ((comp.record or {}).get("exact") or {}).get("composed") or {}
        if exact:
            print(f"  {spec!r}: exact success {exact.get('success'):.4f}")
        out[spec] = {"composition": comp.model_dump(mode="json"), "exact": exact}
    return out


def _specs(case: CaseStudy) -> dict[str, str]:
    return {n: zoo_entry(n).spec if t is None else t[0] for n, t in case.skills.items()}


def _slug(formula: str, method: str) -> str:
    return formula.replace(" ", "").replace("&", "_and_").replace("|", "_or_") + f"_{method}"


def _waiter(label: str) -> Callable[[Any], None]:
    """A progress printer for ``Client.wait_job``: one line per change."""
    last = [""]

    def show(job: Any) -> None:
        line = f"  {label}: {job.status} {100 * job.progress:.0f}%"
        if line != last[0]:
            print(line, flush=True)
            last[0] = line

    return show


def _finished(client: Client, job_id: str, label: str) -> None:
    job = client.wait_job(job_id, poll=0.25, progress=_waiter(label))
    if job.status != "succeeded":
        raise JobError(f"{label} failed: {job.error}")


def _register(client: Client, bundles: Mapping[str, Path]) -> None:
    for name, path in bundles.items():
        version = client.register_skill(path)
        fspa = client.get_fspa(name, version.version)
        print(f"  {name}@{version.version}: FSPA with {fspa['n_states']} states")


def run_case(
    cases: CaseStudy | Sequence[CaseStudy], out: Path, episodes: int, draw: Drawer | None
) -> dict[str, Any]:
    """Run the case studies in one registry; writes bundles, policies, figures and results
    under ``out``."""
    cases = [cases] if isinstance(cases, CaseStudy) else list(cases)
    if out.exists():
        shutil.rmtree(out)
    (out / "figures").mkdir(parents=True)
    start = time.perf_counter()
    bundles: dict[str, Path] = {}
    for case in cases:
        print(f"1. the skills on {case.world}", flush=True)
        bundles.update(_train(case, out))
    details: dict[str, Any] = {"skills": {}, "compositions": {}}
    validate: dict[str, Any] = {"episodes": episodes, "seed": 0}
    specs = {name: spec for case in cases for name, spec in _specs(case).items()}
    with (
        serve(f"sqlite:///{out / 'skillbank.db'}") as (url, token),
        closing(Client(url, token=token)) as client,
    ):
        print(f"2. registering them with the registry at {url} (its pages at {url}/)", flush=True)
        _register(client, bundles)
        print("3. composing through POST /compositions, validating through POST /validations")
        submitted = {
            (formula, method): client.compose(
                formula,
                method=method,
                options=case.composition_options,
                validate={**validate, **case.validation_options, "threshold": case.threshold},
            )
            for case in cases
            for formula, method in case.submissions()
        }
        skill_validations = {
            name: client.create_validation(
                skill=name, **validate, **case.validation_options, threshold=case.threshold
            )
            for case in cases
            for name in case.skills
        }
        exact_of_skill: dict[str, Any] = {}
        if any(case.by_spec for case in cases):
            print("4. composing by specification (the registry finds the skills)", flush=True)
            details["by_spec"] = {
                spec: found
                for case in cases
                for spec, found in _compose_by_spec(client, case).items()
            }
        if any(case.temporal for case in cases):
            print(
                "5. composing along a new spec's automaton (exact states and options)", flush=True
            )
            details["temporal"] = {
                spec: found
                for case in cases
                for spec, found in _compose_temporal(client, case).items()
            }
        composed_rows = _collect_compositions(client, submitted, out, draw, details, exact_of_skill)
        skill_rows = _collect_skills(
            client, skill_validations, bundles, specs, out, draw, details, exact_of_skill
        )
    details["wall_time_s"] = time.perf_counter() - start
    rows = skill_rows + composed_rows
    write_results(out, rows, details)
    _print_summary(out, rows, details)
    return details


def _collect_compositions(
    client: Client,
    submitted: Mapping[tuple[str, str], Any],
    out: Path,
    draw: Drawer | None,
    details: dict[str, Any],
    exact_of_skill: dict[str, Any],
) -> list[list[str]]:
    """Wait for each composition and its validation; their rows, details, policies, figures."""
    composed_rows: list[list[str]] = []
    for (formula, method), answer in submitted.items():
        label = f"{formula} ({method})"
        cid = answer.composition.id
        if answer.job is not None:
            _finished(client, answer.job.id, f"composition {label}")
        comp = client.get_composition(cid)
        exact = (comp.record or {}).get("exact") or {}
        operands = [op.skill for op in comp.operands]
        for name, figures in zip(operands, exact.get("skills", []), strict=False):
            exact_of_skill.setdefault(name, figures)
        validation = comp.validations[0]
        _finished(client, validation.job.id, f"validation of {label}")
        report = client.get_validation(validation.id).report or {}
        slug = _slug(formula, method)
        policy = client.download_policy(cid, out / f"policy_{slug}.zip").read_bytes()
        details["compositions"][label] = {
            "composition": comp.model_dump(mode="json"),
            "validation": report,
        }
        extraction = (comp.record or {}).get("extraction", {}).get("kind", "greedy")
        kind = (
            f"composed ({method})"
            if extraction == "greedy"
            else (f"composed ({method}, {'zero-shot' if extraction == 'gpi' else extraction})")
        )
        composed_rows.append(row(formula, kind, report, exact.get("composed")))
        if draw is not None:
            draw(policy, f"{formula} (composed by {method})", out / "figures" / f"{slug}.png")
    return composed_rows


def _collect_skills(
    client: Client,
    skill_validations: Mapping[str, Any],
    bundles: Mapping[str, Path],
    specs: Mapping[str, str],
    out: Path,
    draw: Drawer | None,
    details: dict[str, Any],
    exact_of_skill: Mapping[str, Any],
) -> list[list[str]]:
    """Wait for each skill's own validation; their rows, details and figures."""
    skill_rows: list[list[str]] = []
    for name, validation in skill_validations.items():
        _finished(client, validation.job.id, f"validation of {name}")
        report = client.get_validation(validation.id).report or {}
        details["skills"][name] = {"validation": report, "exact": exact_of_skill.get(name)}
        skill_rows.append(row(name, "learned", report, exact_of_skill.get(name)))
        if draw is not None:
            policy = skill_policy_bytes(load_bundle(bundles[name]), 1)
            draw(policy, f"{name} = {specs[name]} (learned)", out / "figures" / f"{name}.png")
    return skill_rows


def _print_summary(out: Path, rows: list[list[str]], details: Mapping[str, Any]) -> None:
    """The results table, what its columns mean, and where everything was written."""
    print()
    print(text_table(rows))
    print()
    print("success: validated episodes (seeded resets); 95% CI: Wilson interval;")
    print("exact: the policy's success probability computed on the world's model; optimum: the")
    print("optimal success probability of the (product) MDP; gap = optimum - exact; <=20: the")
    print("same within 20 steps; value gap: optimal minus achieved discounted value.")
    print(f"figures in {out / 'figures'}; results in {out / 'results.md'} and results.json")
    print(f"wall time {details['wall_time_s']:.1f} s")
    print(
        f"browse the registry: SKILLBANK_DATABASE_URL=sqlite:///{out / 'skillbank.db'} "
        f"{skillbank_command()} serve, then open {UI_URL}"
    )


def skillbank_command() -> str:
    """How a new shell in the current directory runs this installation's ``skillbank``.

    ``make demo`` installs into ``.venv`` and puts nothing on the PATH: the command beside
    this interpreter, by a path relative to the current directory when it is below it
    (``.venv/bin/skillbank``); plain ``skillbank`` when that is what the PATH finds anyway.
    """
    script = Path(sys.executable).parent / "skillbank"
    found = shutil.which("skillbank")
    if not script.is_file() or (found is not None and Path(found) == script):
        return "skillbank"
    # the interpreter's own path, not its target: .venv may be a link to the environment
    relative = os.path.relpath(script)
    return str(script) if relative.startswith("..") else relative
