"""The composed-policy bundle and the policy that runs it with torch.

A bundle (zip or directory) holds ``manifest.json`` and safetensors weights:

* ``manifest.json``: ``schema_version``, ``kind = "composed_policy"``, the query ``formula``,
  its ``acceptance`` tree over the components, the composition ``method`` and ``alpha``, the
  ``world_id`` and its ``signature``, ``obs_dim``, the ``action_space``, the predicate ``atoms``
  as JSON trees, the ``components`` (skill, version, FSPA document, critic description), the
  ``policy`` (``{"type": "greedy"}`` for discrete worlds: ``argmax_a`` of the composed critic;
  ``{"type": "actor", "actor": {...}}`` for an actor extracted for a continuous world;
  ``{"type": "gpi", "gpi": {...}}`` for the zero-shot search of :mod:`skillbank.runtime.gpi`
  over the components' own actors and critics), ``files`` with each file's sha256 and size,
  and an informational ``record``. A shaped component's critic carries its ``potential``
  (:mod:`skillbank.runtime.shaping`), so that it answers with the task reward's values.
* ``critic_<i>.safetensors`` per component (greedy and gpi policies), ``actor_<i>.safetensors``
  per component (gpi), ``actor.safetensors`` (an extracted actor).

What the policy does besides running its networks (automaton, relevance, combination,
selection) is :class:`~skillbank.runtime.core.PolicyCore`'s, shared with the ONNX runner.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from skillbank.errors import ArtifactError
from skillbank.layout import LabelFunction
from skillbank.runtime.core import PolicyCore
from skillbank.runtime.files import (
    MANIFEST,
    POLICY_KIND,
    POLICY_SCHEMA_VERSION,
    read_policy_files,
    verified_manifest,
)
from skillbank.runtime.gpi import GPIConfig, noise_table
from skillbank.runtime.tensors import read_safetensors
from skillbank.skills.actors import Actor, actor_from_arrays
from skillbank.skills.critics import Critic, critic_from_arrays

__all__ = [
    "MANIFEST",
    "POLICY_KIND",
    "POLICY_SCHEMA_VERSION",
    "ComposedPolicy",
    "load_policy",
    "policy_manifest",
    "read_policy_files",
]


class ComposedPolicy(PolicyCore):
    """A composed policy that tracks its product automaton from observations.

    Call :meth:`reset` with the first observation (the automaton reads ``s_0``), then
    :meth:`act` with every observation, the first included. Observations are the world's
    own, as its env returns them (a Box's array, a Dict, a Discrete index: the manifest's
    ``observation_layout`` turns them into state vectors), one or a batch; actions come back
    in the same form. A world whose predicates come partly from a label function needs that
    function (``labels``): a policy never imports code named in its bundle.
    """

    def __init__(
        self,
        manifest: dict[str, Any],
        files: dict[str, bytes],
        labels: LabelFunction | None = None,
    ) -> None:
        try:
            rule = str(manifest["policy"]["type"])
        except (KeyError, TypeError) as exc:
            raise ArtifactError(f"malformed policy manifest: {exc}") from None
        if rule not in ("greedy", "actor", "gpi"):
            raise ArtifactError(f"unknown policy type {rule!r}")
        super().__init__(manifest, rule, labels)
        self.torch_critics: list[Critic] = []
        self.torch_actors: list[Actor] = []
        self.actor: Actor | None = None
        try:
            self._load_weights(manifest, manifest["components"], files)
        except (KeyError, TypeError, ValueError) as exc:
            raise ArtifactError(f"malformed policy manifest: {exc}") from None

    def _load_weights(
        self, manifest: dict[str, Any], components: list[Any], files: dict[str, bytes]
    ) -> None:
        def arrays(spec: dict[str, Any]) -> dict[str, Any]:
            return read_safetensors(files[spec["file"]], spec["file"])

        if self.policy_type in ("greedy", "gpi"):
            for c in components:
                spec = c["critic"]
                critic = critic_from_arrays(spec["kind"], spec["arch"], arrays(spec))
                self.torch_critics.append(critic)
                self.critics.append(critic)
                self.potentials.append(self.potential_of(spec.get("potential")))
        if self.policy_type == "gpi":
            config = GPIConfig.from_dict(manifest["policy"]["gpi"])
            for c in components:
                spec = c["actor"]
                actor = actor_from_arrays(spec["kind"], spec["arch"], arrays(spec))
                self.torch_actors.append(actor)
                self.actors.append(actor)
            self.set_gpi(config, noise_table(config, len(manifest["action_space"]["low"])))
        elif self.policy_type == "actor":
            spec = manifest["policy"]["actor"]
            self.actor = actor_from_arrays(spec["kind"], spec["arch"], arrays(spec))

    def extracted_actions(self, states: NDArray[np.float64], qs: NDArray[np.int64]) -> Any:
        """The extracted actor's actions: it reads ``states ++ one_hots(qs)``."""
        if self.actor is None:
            raise ArtifactError("this policy has no extracted actor")
        codes = self.tracker.encode(qs)
        x = np.concatenate([states.astype(np.float32), codes], 1)
        with torch.no_grad():
            actions: NDArray[Any] = self.actor.torch_act(torch.from_numpy(x)).numpy()
        return actions


def policy_manifest(source: str | Path | bytes) -> dict[str, Any]:
    """A policy bundle's verified manifest, without loading its weights."""
    return verified_manifest(read_policy_files(source))


def load_policy(source: str | Path | bytes, labels: LabelFunction | None = None) -> ComposedPolicy:
    """Load and verify a composed-policy bundle (zip path, zip bytes or directory).

    :param labels: the world's label function, when its predicates need one (the policy
        refuses to load without it, naming the predicates).
    """
    files = read_policy_files(source)
    return ComposedPolicy(verified_manifest(files), files, labels)
