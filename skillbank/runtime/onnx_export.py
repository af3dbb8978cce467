"""Export a composed policy for deployment without Python's torch: ONNX graphs and JSON.

:func:`export_onnx` reads a policy bundle (what ``skillbank policy download`` fetches), loads it
as :class:`~skillbank.runtime.policy.ComposedPolicy` does, and writes a directory of

* one ONNX graph per network (``torch.onnx``, opset 18, the batch dimension free):
  ``critic_<i>.onnx`` per component (greedy and gpi policies), ``actor_<i>.onnx`` per component
  (gpi), ``actor.onnx`` (an extracted actor). Every graph takes the world's state vectors
  ``obs`` (float32 ``(n, obs_dim)``) and automaton states as integers (int64): a component's
  ``q`` ``(n,)``, or, for an extracted actor, every component's ``qs`` ``(n, k)``; the graph
  makes the one-hot codes itself. A discrete critic answers ``q_values`` ``(n, n_actions)``, a
  continuous one the ``value`` ``(n,)`` of the ``actions`` (float32 ``(n, A)``, world units)
  it is given; an actor answers ``actions`` in world units.
* ``onnx_policy.json`` (:data:`ONNX_MANIFEST`), what a runner needs besides the graphs: the
  ``observation_layout`` (world observation -> state vector), the predicate ``atoms`` as JSON
  trees (:mod:`skillbank.runtime.predicates`), the automaton (the components' FSPA documents
  and the ``acceptance`` tree: :mod:`skillbank.runtime.automaton`), the combination
  ``method`` and ``alpha`` (:mod:`skillbank.runtime.combine`), each critic's shaping
  ``potential`` (:mod:`skillbank.runtime.shaping`), the ``selection`` rule, for a temporal
  composition its per-state choice (``temporal``: the spec's own FSPA and every state's terms,
  :mod:`skillbank.runtime.temporal`, which the runner follows instead of the product), and
  every file's sha256.

``selection`` is ``{"rule": "greedy"}`` (``argmax_a`` of the combined critics), ``{"rule":
"actor", "actor": {...}}`` or ``{"rule": "gpi", "gpi": {...}, "noise_table": [...]}`` (the
zero-shot search, with its fixed perturbation draws written out so that a runner in any
language draws the same candidates). A runner refuses a rule it does not know; a new rule (a
per-automaton-state table naming the component that acts, say) is a new ``rule`` with its own
fields, read by runners that know it.

:mod:`skillbank.runtime.onnx` runs the directory with numpy and onnxruntime.
"""

from __future__ import annotations

import hashlib
import json
import logging
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from skillbank.errors import ArtifactError, ConfigError
from skillbank.runtime.files import read_policy_files, verified_manifest
from skillbank.runtime.onnx import ONNX_KIND, ONNX_MANIFEST, ONNX_SCHEMA_VERSION
from skillbank.runtime.policy import ComposedPolicy
from skillbank.skills.actors import Actor
from skillbank.skills.critics import Critic, MLPQCritic, TabularCritic, TwinQCritic

logger = logging.getLogger(__name__)

__all__ = ["ONNX_KIND", "ONNX_MANIFEST", "ONNX_SCHEMA_VERSION", "export_onnx", "onnx_manifest"]
OPSET = 18
_EXAMPLE_ROWS = 3


class _Eye(nn.Module):
    """One-hot codes of integer states, as a constant table (``eye[q]``)."""

    def __init__(self, n: int) -> None:
        super().__init__()
        self.register_buffer("eye", torch.eye(n, dtype=torch.float32))

    def forward(self, q: torch.Tensor) -> torch.Tensor:
        return self.get_buffer("eye")[q]


class _TabularGraph(nn.Module):
    """``Q[cell(obs), q, :]`` of a tabular critic (cells checked by the runner)."""

    def __init__(self, critic: TabularCritic) -> None:
        super().__init__()
        table = torch.from_numpy(critic.table.copy())
        self.n_q = critic.n_fspa_states
        self.register_buffer("table", table.reshape(-1, critic.n_actions))
        self.width, self.height, self.x_major = (
            critic.width,
            critic.height,
            critic.order == "x_major",
        )

    def forward(self, obs: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
        xy = torch.round(obs).to(torch.int64)
        if self.x_major:
            cell = xy[:, 0] * self.height + xy[:, 1]
        else:
            cell = xy[:, 1] * self.width + xy[:, 0]
        return self.get_buffer("table")[cell * self.n_q + q]


class _DiscreteGraph(nn.Module):
    """DQN's values of ``obs ++ one_hot(q)``."""

    def __init__(self, critic: MLPQCritic) -> None:
        super().__init__()
        self.eye = _Eye(critic.n_fspa_states)
        self.net = critic.net

    def forward(self, obs: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
        out: torch.Tensor = self.net(torch.cat([obs, self.eye(q)], dim=1))
        return out


class _ContinuousGraph(nn.Module):
    """``min_k Q_k(obs ++ one_hot(q), a)`` of twin critics, actions in world units."""

    def __init__(self, critic: TwinQCritic) -> None:
        super().__init__()
        self.eye = _Eye(critic.n_fspa_states)
        self.critic = critic
        self.nets = critic.nets  # registered, so that the export sees the weights

    def forward(self, obs: torch.Tensor, q: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        return self.critic.torch_q(torch.cat([obs, self.eye(q)], dim=1), actions)


class _ActorGraph(nn.Module):
    """An actor's actions at ``obs`` and integer automaton states (one or every component's)."""

    def __init__(self, actor: Actor, sizes: list[int]) -> None:
        super().__init__()
        self.actor = actor
        self.parts = nn.ModuleList(
            [m for m in vars(actor).values() if isinstance(m, nn.Module)]
        )  # registered, so that the export sees the weights
        self.eyes = nn.ModuleList([_Eye(n) for n in sizes])
        self.single = len(sizes) == 1

    def forward(self, obs: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
        if self.single:
            codes = self.eyes[0](q)
        else:
            codes = torch.cat([eye(q[:, i]) for i, eye in enumerate(self.eyes)], dim=1)
        return self.actor.torch_act(torch.cat([obs, codes], dim=1))


def _export(module: nn.Module, inputs: dict[str, torch.Tensor], output: str) -> bytes:
    """The module's ONNX graph, the batch dimension of every input free."""
    module.eval()
    batch = torch.export.Dim("batch", min=1)
    shapes = tuple({0: batch} for _ in inputs)  # by position: graph and forward names differ
    quiet = logging.getLogger("torch.onnx")  # it notes optional packages it lacks
    level = quiet.level
    quiet.setLevel(logging.ERROR)
    try:
        with warnings.catch_warnings():
            # the exporter's notes on its own internals (deprecations, merged axis names)
            warnings.simplefilter("ignore", (FutureWarning, UserWarning, DeprecationWarning))
            program = torch.onnx.export(
                module,
                tuple(inputs.values()),
                input_names=list(inputs),
                output_names=[output],
                dynamic_shapes=shapes,
                opset_version=OPSET,
                dynamo=True,
                verbose=False,
            )
    except ImportError as exc:
        raise ConfigError(
            f"ONNX export needs the onnx extra (pip install 'skillbank[onnx]'): {exc}"
        ) from None
    finally:
        quiet.setLevel(level)
    if program is None:
        raise ArtifactError("torch.onnx.export returned no program")
    data: bytes = program.model_proto.SerializeToString()
    return data


def _example(policy: ComposedPolicy, n_q: int) -> dict[str, torch.Tensor]:
    obs = torch.zeros(_EXAMPLE_ROWS, policy.obs_dim, dtype=torch.float32)
    q = torch.arange(_EXAMPLE_ROWS, dtype=torch.int64) % n_q
    return {"obs": obs, "q": q}


def _critic_graph(policy: ComposedPolicy, critic: Critic) -> tuple[bytes, dict[str, Any]]:
    if isinstance(critic, TabularCritic):
        module: nn.Module = _TabularGraph(critic)
        n_q = critic.n_fspa_states
    elif isinstance(critic, MLPQCritic):
        module, n_q = _DiscreteGraph(critic), critic.n_fspa_states
    elif isinstance(critic, TwinQCritic):
        inputs = _example(policy, critic.n_fspa_states)
        inputs["actions"] = torch.zeros(_EXAMPLE_ROWS, critic.action_dim)
        data = _export(_ContinuousGraph(critic), inputs, "value")
        return data, {"inputs": list(inputs), "output": "value", "discrete": False}
    else:
        raise ArtifactError(f"no ONNX export for a {critic.kind!r} critic")
    inputs = _example(policy, n_q)
    data = _export(module, inputs, "q_values")
    return data, {"inputs": list(inputs), "output": "q_values", "discrete": True}


def _actor_graph(policy: ComposedPolicy, actor: Actor, sizes: list[int]) -> bytes:
    inputs = _example(policy, sizes[0])
    if len(sizes) > 1:
        inputs = {
            "obs": inputs["obs"],
            "qs": torch.zeros(_EXAMPLE_ROWS, len(sizes), dtype=torch.int64),
        }
    return _export(_ActorGraph(actor, sizes), inputs, "actions")


def onnx_manifest(policy: ComposedPolicy) -> tuple[dict[str, Any], dict[str, bytes]]:
    """The ONNX manifest (without ``files``) and the graphs of a loaded policy, by file name."""
    m = policy.manifest
    graphs: dict[str, bytes] = {}
    components = []
    for i, c in enumerate(m["components"]):
        entry = {k: v for k, v in c.items() if k not in ("critic", "actor")}
        if policy.torch_critics:
            spec = c["critic"]
            data, io_spec = _critic_graph(policy, policy.torch_critics[i])
            graphs[f"critic_{i}.onnx"] = data
            entry["critic"] = {
                "file": f"critic_{i}.onnx",
                "kind": spec["kind"],
                "arch": spec["arch"],
                **io_spec,
                **({"potential": spec["potential"]} if spec.get("potential") else {}),
            }
        if policy.torch_actors:
            n_q = int(c["actor"]["arch"]["n_fspa_states"])
            graphs[f"actor_{i}.onnx"] = _actor_graph(policy, policy.torch_actors[i], [n_q])
            entry["actor"] = {
                "file": f"actor_{i}.onnx",
                "kind": c["actor"]["kind"],
                "inputs": ["obs", "q"],
                "output": "actions",
            }
        components.append(entry)
    selection: dict[str, Any] = {"rule": policy.policy_type}
    if policy.policy_type == "gpi" and policy.gpi is not None:
        selection["gpi"] = policy.gpi.to_dict()
        selection["noise_table"] = np.asarray(policy.perturbations).tolist()
    elif policy.policy_type == "actor" and policy.actor is not None:
        sizes = [int(t.next.shape[0]) for t in policy.tracker.components]
        graphs["actor.onnx"] = _actor_graph(policy, policy.actor, sizes)
        selection["actor"] = {
            "file": "actor.onnx",
            "kind": policy.actor.kind,
            "inputs": ["obs", "qs" if len(sizes) > 1 else "q"],
            "output": "actions",
        }
    keep = (
        *("formula", "world_id", "signature", "obs_dim", "action_space", "observation_layout"),
        *("method", "alpha", "acceptance", "atoms", "record", "temporal"),
    )
    doc = {k: m[k] for k in keep if k in m}
    doc.update(
        schema_version=ONNX_SCHEMA_VERSION,
        kind=ONNX_KIND,
        opset=OPSET,
        components=components,
        selection=selection,
    )
    return doc, graphs


def export_onnx(source: str | Path | bytes, out: str | Path) -> Path:
    """Write a policy bundle (zip path, zip bytes or directory) as ONNX graphs and
    :data:`ONNX_MANIFEST` into the directory ``out`` (created; refused when not empty).
    Returns the manifest's path."""
    target = Path(out)
    if target.exists() and (not target.is_dir() or any(target.iterdir())):
        raise ConfigError(f"{target} exists and is not an empty directory; choose another -o")
    files = read_policy_files(source)
    policy = ComposedPolicy(verified_manifest(files), files, labels=_no_labels)
    doc, graphs = onnx_manifest(policy)
    doc["files"] = {
        name: {"sha256": hashlib.sha256(data).hexdigest(), "size": len(data)}
        for name, data in sorted(graphs.items())
    }
    target.mkdir(parents=True, exist_ok=True)
    for name, data in graphs.items():
        (target / name).write_bytes(data)
    path = target / ONNX_MANIFEST
    path.write_text(json.dumps(doc, indent=1, sort_keys=True, allow_nan=False) + "\n")
    logger.info("exported %d ONNX graph(s) to %s", len(graphs), target)
    return path


def _no_labels(obs: Any) -> Any:
    """Stands in for a world's label function: the export evaluates no observation."""
    raise ArtifactError("exporting a policy reads no observation")
