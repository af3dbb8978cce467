"""Write a composed policy as a bundle that :func:`skillbank.runtime.load_policy` runs.

Predicates are stored as JSON trees (see ``skillbank.runtime.predicates``) so that the runtime
needs no parser; weights are safetensors; every file is listed with its sha256.
"""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from safetensors.numpy import save as save_safetensors

from skillbank.acceptance import Acceptance
from skillbank.automata.fspa import FSPA
from skillbank.errors import ArtifactError
from skillbank.layout import box_layout
from skillbank.runtime.gpi import GPIConfig
from skillbank.runtime.policy import MANIFEST, POLICY_KIND, POLICY_SCHEMA_VERSION
from skillbank.skills.actors import Actor
from skillbank.skills.critics import Critic
from skillbank.skills.skill import skill_from_bundle
from skillbank.spec import ast
from skillbank.spec.signature import StateSignature

_EPOCH = (1980, 1, 1, 0, 0, 0)  # fixed zip timestamps: the same policy gives the same bytes


@dataclass(frozen=True)
class PolicyComponent:
    """One operand of a composition: the pinned skill version, its FSPA, its critic and (for
    zero-shot policies) its actor."""

    skill: str
    version: int
    fspa: FSPA
    critic: Critic | None
    actor: Actor | None = None


def _potential_doc(critic: Critic) -> dict[str, Any] | None:
    """A shaped critic's potential tabulated for the runtime; None for an unshaped critic."""
    potential = getattr(critic, "potential", None)
    return None if potential is None else dict(potential.tabulate())


def expr_tree(expr: ast.Expr, signature: StateSignature) -> dict[str, Any]:
    """The JSON tree of an arithmetic expression, with fields resolved to slices."""
    if isinstance(expr, ast.Num):
        return {"op": "num", "value": float(expr.value)}
    if isinstance(expr, ast.FieldRef):
        start, stop = signature.field_slots[expr.name]
        return {"op": "field", "start": start, "stop": stop}
    if isinstance(expr, ast.Index):
        return {"op": "index", "base": expr_tree(expr.base, signature), "index": expr.index}
    if isinstance(expr, ast.Neg):
        return {"op": "neg", "arg": expr_tree(expr.operand, signature)}
    if isinstance(expr, ast.BinOp):
        left, right = expr_tree(expr.left, signature), expr_tree(expr.right, signature)
        return {"op": expr.op, "left": left, "right": right}
    if isinstance(expr, ast.Call):
        args = [expr_tree(a, signature) for a in expr.args]
        return {"op": "call", "func": expr.func, "args": args}
    raise ArtifactError(f"cannot serialise expression {expr!r}")


def formula_tree(formula: ast.Formula, signature: StateSignature) -> dict[str, Any]:
    """The JSON tree of a propositional formula; named predicates are expanded."""
    if isinstance(formula, ast.TrueF):
        return {"op": "true"}
    if isinstance(formula, ast.FalseF):
        return {"op": "false"}
    if isinstance(formula, ast.Atom):
        return formula_tree(signature.predicate(formula.name).definition, signature)
    if isinstance(formula, ast.Compare):
        left, right = expr_tree(formula.left, signature), expr_tree(formula.right, signature)
        return {"op": "cmp", "cmp": formula.op, "left": left, "right": right}
    if isinstance(formula, ast.Not):
        return {"op": "not", "arg": formula_tree(formula.operand, signature)}
    if isinstance(formula, ast.And | ast.Or):
        op = "and" if isinstance(formula, ast.And) else "or"
        args = [formula_tree(formula.left, signature), formula_tree(formula.right, signature)]
        return {"op": op, "args": args}
    if isinstance(formula, ast.Implies):
        left = {"op": "not", "arg": formula_tree(formula.left, signature)}
        return {"op": "or", "args": [left, formula_tree(formula.right, signature)]}
    raise ArtifactError(f"a predicate must be propositional, got {formula}")


def _zip_bytes(files: dict[str, bytes]) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        for name in sorted(files):
            info = zipfile.ZipInfo(name, date_time=_EPOCH)
            info.compress_type = zipfile.ZIP_DEFLATED
            archive.writestr(info, files[name])
    return buffer.getvalue()


def _tensor_file(arrays: dict[str, np.ndarray[Any, Any]]) -> bytes:
    return save_safetensors({k: np.ascontiguousarray(v) for k, v in arrays.items()})


def policy_bundle_bytes(
    *,
    formula: str,
    acceptance: Acceptance,
    method: str,
    alpha: float,
    world_id: str,
    action_space: dict[str, Any],
    components: Sequence[PolicyComponent],
    actor: Actor | None = None,
    gpi: GPIConfig | None = None,
    record: dict[str, Any] | None = None,
    observation_layout: dict[str, Any] | None = None,
    temporal: dict[str, Any] | None = None,
    temporal_fspa: FSPA | None = None,
) -> bytes:
    """The zip bytes of a composed-policy bundle: greedy (no ``actor``, no ``gpi``), an
    extracted ``actor``, or zero-shot ``gpi`` over the components' critics and actors.

    ``observation_layout`` (:meth:`skillbank.layout.ObservationLayout.to_json`) says how the
    world's own observation becomes the state vector; a policy takes the env's observation as
    the env returns it. Without one, the observation is the state vector (a flat Box).

    ``temporal`` (:meth:`skillbank.compose.temporal.TemporalPlan.runtime_doc`) makes the
    policy follow the automaton ``temporal_fspa`` of its spec, its components read state by
    state (:mod:`skillbank.runtime.temporal`)."""
    if actor is not None and gpi is not None:
        raise ArtifactError("a policy is an extracted actor or a zero-shot search, not both")
    signature = components[0].fspa.signature
    files: dict[str, bytes] = {}
    atoms: dict[str, Any] = {}
    described = []
    followed = [c.fspa for c in components] + ([temporal_fspa] if temporal_fspa else [])
    for fspa in followed:
        for text, atom in zip(fspa.atoms, fspa.atom_formulas, strict=True):
            atoms[text] = formula_tree(atom, signature)
    for i, comp in enumerate(components):
        critic_doc: dict[str, Any] | None = None
        entry: dict[str, Any] = {"skill": comp.skill, "version": comp.version}
        if actor is None:
            if comp.critic is None:
                raise ArtifactError(f"component {comp.skill} has no critic for this policy")
            name = f"critic_{i}.safetensors"
            files[name] = _tensor_file(comp.critic.state_dict())
            critic_doc = {"kind": comp.critic.kind, "arch": comp.critic.arch(), "file": name}
            potential = _potential_doc(comp.critic)
            if potential is not None:
                critic_doc["potential"] = potential
        if gpi is not None:
            if comp.actor is None:
                raise ArtifactError(f"component {comp.skill} has no actor for a zero-shot policy")
            name = f"actor_{i}.safetensors"
            files[name] = _tensor_file(comp.actor.state_dict())
            entry["actor"] = {"kind": comp.actor.kind, "arch": comp.actor.arch(), "file": name}
        described.append({**entry, "fspa": comp.fspa.to_json(), "critic": critic_doc})
    policy: dict[str, Any] = {"type": "greedy"}
    if gpi is not None:
        policy = {"type": "gpi", "gpi": gpi.to_dict()}
    if actor is not None:
        files["actor.safetensors"] = _tensor_file(actor.state_dict())
        actor_doc = {"kind": actor.kind, "arch": actor.arch(), "file": "actor.safetensors"}
        policy = {"type": "actor", "actor": actor_doc}
    manifest = {
        "schema_version": POLICY_SCHEMA_VERSION,
        "kind": POLICY_KIND,
        "formula": formula,
        "acceptance": acceptance.to_json(),
        "method": method,
        "alpha": float(alpha),
        "world_id": world_id,
        "signature": signature.to_dict(),
        "obs_dim": signature.dim,
        "observation_layout": observation_layout or box_layout(signature.dim).to_json(),
        "action_space": action_space,
        "atoms": atoms,
        "components": described,
        "policy": policy,
        "record": record or {},
        **({} if temporal is None else {"temporal": temporal}),
        "files": {
            name: {"sha256": hashlib.sha256(data).hexdigest(), "size": len(data)}
            for name, data in sorted(files.items())
        },
    }
    files[MANIFEST] = json.dumps(manifest, sort_keys=True, indent=1).encode("utf-8")
    return _zip_bytes(files)


def write_policy_bundle(path: str | Path, **kwargs: Any) -> str:
    """Write :func:`policy_bundle_bytes` to ``path``; returns the zip's sha256."""
    data = policy_bundle_bytes(**kwargs)
    Path(path).write_bytes(data)
    return hashlib.sha256(data).hexdigest()


def skill_policy_bytes(bundle: Any, version: int = 0) -> bytes:
    """A single skill as a policy bundle: greedy on its critic, or its own actor.

    A one-component product encodes its state as the skill's one-hot, so the skill's actor
    reads exactly what it was trained on.
    """
    skill = skill_from_bundle(bundle)
    name = bundle.manifest.name
    return policy_bundle_bytes(
        formula=f"{name}@{version}" if version else name,
        acceptance=Acceptance.var(0),
        method="max",
        alpha=1.0,
        world_id=skill.world_id,
        action_space=skill.action_space,
        components=[PolicyComponent(name, version, skill.fspa, skill.critic)],
        actor=skill.actor,
        record={"skill": name, "version": version, "training": skill.record.to_dict()},
        observation_layout=skill_layout(skill),
    )


def skill_layout(skill: Any) -> dict[str, Any] | None:
    """The observation layout a skill was trained with, as JSON (``None``: a flat Box)."""
    layout = skill.observation_layout
    return None if layout is None else dict(layout.to_json())
