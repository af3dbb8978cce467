"""The composed-policy bundle and the policy that runs it.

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
"""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from skillbank.bounds import check_json_depth
from skillbank.errors import ArtifactError, ShapeError, WorldError
from skillbank.layout import LabelFunction, ObservationLayout, box_layout
from skillbank.methods import check_method
from skillbank.runtime.automaton import ComponentTable, ProductTracker
from skillbank.runtime.combine import combine_values
from skillbank.runtime.gpi import GPIConfig, gpi_actions, noise_table
from skillbank.runtime.predicates import evaluate_truth
from skillbank.runtime.shaping import TabulatedPotential
from skillbank.runtime.temporal import TemporalChoice
from skillbank.runtime.tensors import read_safetensors
from skillbank.skills.actors import Actor, actor_from_arrays
from skillbank.skills.critics import Critic, critic_from_arrays
from skillbank.zipentry import check_regular_entry

POLICY_SCHEMA_VERSION = 1
POLICY_KIND = "composed_policy"
MANIFEST = "manifest.json"
_MAX_FILE = 1 << 30
_MAX_FILES = 256


def read_policy_files(source: str | Path | bytes) -> dict[str, bytes]:
    """The bundle's files by name, from a zip (path or bytes) or a directory, size-limited."""
    if isinstance(source, bytes | bytearray):
        return _read_zip(io.BytesIO(source))
    path = Path(source)
    if path.is_dir():
        files = {}
        for child in sorted(path.iterdir()):
            if child.is_symlink():
                raise ArtifactError(f"policy bundle entry {child.name!r} is a symbolic link")
            if child.is_file() and child.stat().st_size <= _MAX_FILE:
                files[child.name] = child.read_bytes()
        return files
    if not path.is_file():
        raise ArtifactError(f"no policy bundle at {path}")
    with path.open("rb") as handle:
        return _read_zip(handle)


def _read_zip(handle: Any) -> dict[str, bytes]:
    try:
        with zipfile.ZipFile(handle) as archive:
            infos = archive.infolist()
            if len(infos) > _MAX_FILES:
                raise ArtifactError(f"policy bundle has {len(infos)} entries; too many")
            files = {}
            for info in infos:
                name = info.filename
                if "/" in name or "\\" in name or name.startswith(".") or info.is_dir():
                    raise ArtifactError(f"policy bundle entry {name!r} is not a plain file name")
                check_regular_entry(info)
                if info.file_size > _MAX_FILE:
                    raise ArtifactError(f"policy bundle entry {name!r} is too large")
                files[name] = archive.read(info)
            return files
    except zipfile.BadZipFile as exc:
        raise ArtifactError(f"not a policy bundle (bad zip: {exc})") from None


def _manifest(files: dict[str, bytes]) -> dict[str, Any]:
    if MANIFEST not in files:
        raise ArtifactError("policy bundle has no manifest.json")
    try:
        text = files[MANIFEST].decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ArtifactError(f"policy manifest is not valid JSON: {exc}") from None
    check_json_depth(text, "policy manifest")
    try:
        manifest = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ArtifactError(f"policy manifest is not valid JSON: {exc}") from None
    if not isinstance(manifest, dict) or manifest.get("kind") != POLICY_KIND:
        raise ArtifactError("not a composed-policy manifest")
    if manifest.get("schema_version") != POLICY_SCHEMA_VERSION:
        raise ArtifactError(
            f"unknown policy schema version {manifest.get('schema_version')!r} "
            f"(this skillbank reads {POLICY_SCHEMA_VERSION})"
        )
    listed = manifest.get("files")
    if not isinstance(listed, dict):
        raise ArtifactError("policy manifest lists no files")
    extra = set(files) - set(listed) - {MANIFEST}
    if extra:
        raise ArtifactError(f"policy bundle holds unlisted files: {sorted(extra)}")
    for name, entry in listed.items():
        if name not in files:
            raise ArtifactError(f"policy bundle is missing {name}")
        if hashlib.sha256(files[name]).hexdigest() != entry.get("sha256"):
            raise ArtifactError(f"{name} does not match its sha256 in the manifest")
    return manifest


class ComposedPolicy:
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
        self.manifest = manifest
        try:
            self.method = str(manifest["method"])
            self.alpha = float(manifest.get("alpha", 1.0))
            self.obs_dim = int(manifest["obs_dim"])
            self.policy_type = str(manifest["policy"]["type"])
            self.atom_trees: dict[str, Any] = dict(manifest["atoms"])
            layout = manifest.get("observation_layout")
            self.layout = (
                box_layout(self.obs_dim) if layout is None else ObservationLayout.from_json(layout)
            )
            components = manifest["components"]
            tables = [ComponentTable.from_fspa_json(c["fspa"]) for c in components]
        except (KeyError, TypeError, ValueError) as exc:
            raise ArtifactError(f"malformed policy manifest: {exc}") from None
        check_method(self.method, ArtifactError)
        if self.layout.dim != self.obs_dim:
            raise ArtifactError(
                f"the observation layout gives {self.layout.dim} values, the policy reads "
                f"{self.obs_dim}"
            )
        if self.layout.labels and labels is None:
            raise ArtifactError(
                f"this policy's world decides the predicates {list(self.layout.labels)} with a "
                "label function: pass it, load_policy(path, labels=function)"
            )
        self.labels = labels
        # a temporal policy follows its spec's own automaton, its components read per state
        self.temporal = (
            None
            if "temporal" not in manifest
            else TemporalChoice(manifest["temporal"], len(tables))
        )
        followed = tables if self.temporal is None else [self.temporal.table]
        missing = {a for t in followed for a in t.atoms} - set(self.atom_trees)
        if missing:
            raise ArtifactError(f"policy manifest has no predicate tree for {sorted(missing)}")
        acceptance = 0 if self.temporal is not None else manifest.get("acceptance")
        self.tracker = ProductTracker(followed, acceptance)
        self.critics: list[Critic] = []
        self.potentials: list[TabulatedPotential | None] = []
        self.actor: Actor | None = None
        self.actors: list[Actor] = []
        self.gpi: GPIConfig | None = None
        try:
            self._load_weights(manifest, components, files)
        except (KeyError, TypeError, ValueError) as exc:
            raise ArtifactError(f"malformed policy manifest: {exc}") from None
        self._qs = np.zeros((0, len(tables)), dtype=np.int64)
        self._fresh = False
        self._single = False

    def _load_weights(
        self, manifest: dict[str, Any], components: list[Any], files: dict[str, bytes]
    ) -> None:
        def arrays(spec: dict[str, Any]) -> dict[str, Any]:
            return read_safetensors(files[spec["file"]], spec["file"])

        if self.policy_type in ("greedy", "gpi"):
            for c in components:
                spec = c["critic"]
                self.critics.append(critic_from_arrays(spec["kind"], spec["arch"], arrays(spec)))
                doc = spec.get("potential")
                potential = None if doc is None else TabulatedPotential(doc, self.atom_trees)
                self.potentials.append(potential)
        if self.policy_type == "gpi":
            self.gpi = GPIConfig.from_dict(manifest["policy"]["gpi"])
            for c in components:
                spec = c["actor"]
                self.actors.append(actor_from_arrays(spec["kind"], spec["arch"], arrays(spec)))
            space = manifest["action_space"]
            self._low = np.asarray(space["low"], dtype=np.float64)
            self._high = np.asarray(space["high"], dtype=np.float64)
            self._table = noise_table(self.gpi, len(self._low))
        elif self.policy_type == "actor":
            spec = manifest["policy"]["actor"]
            self.actor = actor_from_arrays(spec["kind"], spec["arch"], arrays(spec))
        elif self.policy_type != "greedy":
            raise ArtifactError(f"unknown policy type {self.policy_type!r}")

    # -- automaton ------------------------------------------------------------------------
    def _states(self, obs: Any) -> NDArray[np.float64]:
        if isinstance(obs, _States):
            return obs.array
        if not self.layout.passthrough and not self._is_state_vector(obs):
            try:
                return self.layout.states(obs, self.labels)[0]
            except WorldError as exc:
                raise ShapeError(f"not an observation of this policy's world: {exc}") from None
        array = np.asarray(obs, dtype=np.float64)
        single = array.ndim == 1
        array = array[None, :] if single else array
        if array.ndim != 2 or array.shape[1] != self.obs_dim:
            raise ShapeError(f"observations must be ({self.obs_dim},) or (n, {self.obs_dim})")
        return array

    def _is_state_vector(self, obs: Any) -> bool:
        """Whether ``obs`` already is state vectors (what ``gymnasium.make(world_id)``
        returns: floats, ``dim`` of them), not the world's own observations."""
        return (
            isinstance(obs, np.ndarray)
            and np.issubdtype(obs.dtype, np.floating)
            and obs.ndim in (1, 2)
            and obs.shape[-1] == self.obs_dim
            and (self.layout.kind != "box" or self.layout.size != self.obs_dim)
        )

    def _is_single(self, obs: Any) -> bool:
        if self.layout.passthrough or self._is_state_vector(obs):
            return bool(np.asarray(obs).ndim == 1)
        return self.layout.states(obs, self.labels)[1]

    def _read(self, states: NDArray[np.float64]) -> None:
        if len(states) != len(self._qs):
            raise ShapeError(f"{len(states)} observations for {len(self._qs)} tracked episodes")
        truth = {atom: evaluate_truth(tree, states) for atom, tree in self.atom_trees.items()}
        self._qs = self.tracker.step(self._qs, truth)

    def reset(self, obs: Any) -> None:
        """Start new episodes: the automata read the first observation."""
        states = self._states(obs)
        self._single = self._is_single(obs)
        self._qs = np.tile(np.array(self.tracker.initial(), dtype=np.int64), (len(states), 1))
        self._read(states)
        self._fresh = True

    def observe(self, obs: Any) -> None:
        """Read an observation without acting (the next :meth:`act` will not read it again)."""
        self._read(self._states(obs))
        self._fresh = True

    @property
    def automaton_states(self) -> NDArray[np.int64]:
        """Component states ``(n, k)`` of the tracked episodes."""
        return self._qs.copy()

    @property
    def done(self) -> bool:
        """Whether every tracked episode's product state is terminal."""
        return all(self.tracker.status(row).terminal for row in self._qs.tolist())

    @property
    def satisfied(self) -> NDArray[np.bool_]:
        """Per episode: whether the trajectory so far satisfies the composed formula."""
        return np.array([self.tracker.accepting(row) for row in self._qs.tolist()], dtype=bool)

    @property
    def terminal(self) -> NDArray[np.bool_]:
        """Per episode: whether the product automaton is final or trapped (nothing can change)."""
        return np.array(
            [self.tracker.status(row).terminal for row in self._qs.tolist()], dtype=bool
        )

    # -- acting ---------------------------------------------------------------------------
    def _relevant(self, qs: NDArray[np.int64]) -> NDArray[np.bool_]:
        """``(k, n)``: the components still relevant at each row's product state."""
        if self.temporal is not None:
            return self.temporal.relevant(qs[:, 0])
        mask = np.zeros((len(self.tracker.components), len(qs)), dtype=bool)
        for row, q in enumerate(qs.tolist()):
            mask[list(self.tracker.status(q).relevant), row] = True
        return mask

    def _component_q(
        self, i: int, states: NDArray[np.float64], q: NDArray[np.int64], actions: Any = None
    ) -> NDArray[np.float64]:
        values = self.critics[i].q_values(states, q, actions)
        potential = self.potentials[i]
        if potential is None:
            return values
        phi = potential(q, states)
        return values + (phi[:, None] if values.ndim == 2 else phi)

    def q_values(self, obs: Any, qs: NDArray[np.int64], actions: Any = None) -> NDArray[np.float64]:
        """Composed ``Q(s, ., q)`` for component states ``qs (n, k)``: ``(n, n_actions)`` for
        discrete critics, ``(n,)`` for continuous ones at ``actions (n, A)``."""
        states = self._states(obs)
        if self.temporal is not None:
            return self._temporal_q(states, qs[:, 0], actions)
        values = np.stack(
            [self._component_q(i, states, qs[:, i], actions) for i in range(len(self.critics))]
        )
        return combine_values(values, self._relevant(qs), self.method, self.alpha)

    def _temporal_q(
        self, states: NDArray[np.float64], spec_qs: NDArray[np.int64], actions: Any = None
    ) -> NDArray[np.float64]:
        """The temporal composition's value at spec states ``spec_qs`` (module
        :mod:`skillbank.runtime.temporal`)."""
        choice = self.temporal
        if choice is None:
            raise ArtifactError("this policy is not a temporal composition")

        def component(i: int, rows: NDArray[np.int64], cq: NDArray[np.int64]) -> Any:
            chosen = None if actions is None else np.asarray(actions)[rows]
            return self._component_q(i, states[rows], cq, chosen)

        n = len(states)
        shape = (n,) if actions is not None else (n, int(self.manifest["action_space"]["n"]))
        return choice.values(component, spec_qs, shape)

    def gpi_act(self, obs: Any, qs: NDArray[np.int64]) -> NDArray[np.float64]:
        """The zero-shot action at component states ``qs (n, k)`` (gpi policies)."""
        if self.gpi is None:
            raise ArtifactError("this policy is not a zero-shot (gpi) policy")
        states = self._states(obs)
        k = len(self.actors)
        cqs = qs if self.temporal is None else self.temporal.component_states(qs[:, 0])
        proposals = np.stack(
            [self.actors[i].act(states.astype(np.float32), cqs[:, i]) for i in range(k)], axis=1
        ).astype(np.float64)
        relevant = self._relevant(qs)

        def score(rows: NDArray[np.int64], actions: NDArray[np.float64]) -> NDArray[np.float64]:
            if self.temporal is not None:
                return self._temporal_q(states[rows], qs[rows, 0], actions)
            values = np.stack(
                [self._component_q(i, states[rows], qs[rows, i], actions) for i in range(k)]
            )
            return combine_values(values, relevant[:, rows], self.method, self.alpha)

        return gpi_actions(
            proposals, relevant.T, score, self._low, self._high, self.gpi, self._table
        )

    def act(self, obs: Any) -> Any:
        """The action for each observation (the automata first read it, after the first)."""
        states = _States(self._states(obs))
        if not self._fresh:
            self._read(states.array)
        self._fresh = False
        if self.actor is not None:
            codes = self.tracker.encode(self._qs)
            x = np.concatenate([states.array.astype(np.float32), codes], 1)
            with torch.no_grad():
                actions: NDArray[Any] = self.actor.torch_act(torch.from_numpy(x)).numpy()
        elif self.gpi is not None:
            actions = self.gpi_act(states, self._qs).astype(np.float32)
        else:
            actions = np.argmax(self.q_values(states, self._qs), axis=1)
        return actions[0] if self._single else actions


class _States:
    """State vectors already made from observations (so they are not converted twice)."""

    __slots__ = ("array",)

    def __init__(self, array: NDArray[np.float64]) -> None:
        self.array = array


def policy_manifest(source: str | Path | bytes) -> dict[str, Any]:
    """A policy bundle's verified manifest, without loading its weights."""
    return _manifest(read_policy_files(source))


def load_policy(source: str | Path | bytes, labels: LabelFunction | None = None) -> ComposedPolicy:
    """Load and verify a composed-policy bundle (zip path, zip bytes or directory).

    :param labels: the world's label function, when its predicates need one (the policy
        refuses to load without it, naming the predicates).
    """
    files = read_policy_files(source)
    return ComposedPolicy(_manifest(files), files, labels)
