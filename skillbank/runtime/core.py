"""What a composed policy does besides evaluating its networks (numpy only).

:class:`PolicyCore` reads observations into state vectors (the manifest's observation
layout), tracks the product automaton, decides which components are still relevant, combines
their values (:mod:`skillbank.runtime.combine`) and selects actions by the policy's rule:
``greedy`` (``argmax_a`` of the composed critic), ``actor`` (an extracted actor) or ``gpi``
(the zero-shot search of :mod:`skillbank.runtime.gpi`). The networks are objects with
``q_values`` and ``act`` (:class:`CriticNet`, :class:`ActorNet`): torch modules in
:mod:`skillbank.runtime.policy`, onnxruntime sessions in :mod:`skillbank.runtime.onnx`.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from skillbank.errors import ArtifactError, ShapeError, WorldError
from skillbank.layout import LabelFunction, ObservationLayout, box_layout
from skillbank.methods import check_method
from skillbank.runtime.automaton import ComponentTable, ProductTracker
from skillbank.runtime.combine import combine_values
from skillbank.runtime.gpi import GPIConfig, gpi_actions
from skillbank.runtime.predicates import evaluate_truth
from skillbank.runtime.shaping import TabulatedPotential
from skillbank.runtime.temporal import TemporalChoice

#: The selection rules a policy may name.
SELECTION_RULES = ("greedy", "actor", "gpi")


class CriticNet(Protocol):
    """A component's critic: discrete ``(n, n_actions)`` values, or ``(n,)`` at ``actions``."""

    def q_values(
        self, obs: NDArray[Any], q: NDArray[Any], actions: NDArray[Any] | None = None
    ) -> NDArray[np.float64]:
        """``Q(s, q, .)`` or ``Q(s, q, a)`` for batches."""
        ...


class ActorNet(Protocol):
    """A component's actor: ``(n, action_dim)`` actions in world units."""

    def act(self, obs: NDArray[Any], q: NDArray[Any]) -> NDArray[np.float32]:
        """``pi(s, q)`` for batches."""
        ...


class PolicyCore:
    """A composed policy's automaton tracking and action selection (see the module docstring).

    Subclasses fill :attr:`critics` (with :attr:`potentials`), :attr:`actors`, :attr:`gpi`
    (with :meth:`set_gpi`) and implement :meth:`extracted_actions` for ``actor`` policies.
    """

    def __init__(
        self, manifest: dict[str, Any], rule: str, labels: LabelFunction | None = None
    ) -> None:
        self.manifest = manifest
        try:
            self.method = str(manifest["method"])
            self.alpha = float(manifest.get("alpha", 1.0))
            self.obs_dim = int(manifest["obs_dim"])
            self.atom_trees: dict[str, Any] = dict(manifest["atoms"])
            layout = manifest.get("observation_layout")
            self.layout = (
                box_layout(self.obs_dim) if layout is None else ObservationLayout.from_json(layout)
            )
            tables = [ComponentTable.from_fspa_json(c["fspa"]) for c in manifest["components"]]
        except (KeyError, TypeError, ValueError) as exc:
            raise ArtifactError(f"malformed policy manifest: {exc}") from None
        if rule not in SELECTION_RULES:
            raise ArtifactError(
                f"unknown selection rule {rule!r} (this skillbank knows {list(SELECTION_RULES)})"
            )
        self.policy_type = rule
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
        self.critics: list[CriticNet] = []
        self.potentials: list[TabulatedPotential | None] = []
        self.actors: list[ActorNet] = []
        self.gpi: GPIConfig | None = None
        self._qs = np.zeros((0, len(followed)), dtype=np.int64)
        self._fresh = False
        self._single = False

    def potential_of(self, doc: Any) -> TabulatedPotential | None:
        """A critic's shaping potential from its document (None without one)."""
        return None if doc is None else TabulatedPotential(doc, self.atom_trees)

    def set_gpi(self, config: GPIConfig, table: NDArray[np.float64]) -> None:
        """Make this a zero-shot policy: its search settings and perturbation table."""
        space = self.manifest["action_space"]
        self._low = np.asarray(space["low"], dtype=np.float64)
        self._high = np.asarray(space["high"], dtype=np.float64)
        expected = (config.iterations, config.samples, len(self._low))
        if table.shape != expected:
            raise ArtifactError(f"the gpi perturbation table is {table.shape}, not {expected}")
        self.gpi = config
        self._table = table

    @property
    def perturbations(self) -> NDArray[np.float64]:
        """The gpi search's fixed standard normal draws ``(iterations, samples, A)``."""
        if self.gpi is None:
            raise ArtifactError("this policy is not a zero-shot (gpi) policy")
        return self._table

    def extracted_actions(self, states: NDArray[np.float64], qs: NDArray[np.int64]) -> Any:
        """An extracted actor's actions at states ``(n, dim)`` and component states ``qs``."""
        raise ArtifactError("this policy has no extracted actor")

    # -- automaton ------------------------------------------------------------------------
    def _states(self, obs: Any) -> NDArray[np.float64]:
        if isinstance(obs, States):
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
    def relevant(self, qs: NDArray[np.int64]) -> NDArray[np.bool_]:
        """``(k, n)``: the components still relevant at each row's product state (for a
        temporal policy, those whose actors propose at the row's spec state)."""
        if self.temporal is not None:
            return self.temporal.relevant(qs[:, 0])
        mask = np.zeros((len(self.tracker.components), len(qs)), dtype=bool)
        for row, q in enumerate(qs.tolist()):
            mask[list(self.tracker.status(q).relevant), row] = True
        return mask

    def component_q(
        self, i: int, states: NDArray[np.float64], q: NDArray[np.int64], actions: Any = None
    ) -> NDArray[np.float64]:
        """Component ``i``'s task value (its critic's, plus its shaping potential)."""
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
            return self.temporal_q(states, qs[:, 0], actions)
        values = np.stack(
            [self.component_q(i, states, qs[:, i], actions) for i in range(len(self.critics))]
        )
        return combine_values(values, self.relevant(qs), self.method, self.alpha)

    def temporal_q(
        self, states: NDArray[np.float64], spec_qs: NDArray[np.int64], actions: Any = None
    ) -> NDArray[np.float64]:
        """A temporal policy's value at spec states ``spec_qs`` (:mod:`skillbank.runtime.
        temporal`): each state's terms over its components' values."""
        choice = self.temporal
        if choice is None:
            raise ArtifactError("this policy is not a temporal composition")

        def component(i: int, rows: NDArray[np.int64], cq: NDArray[np.int64]) -> Any:
            chosen = None if actions is None else np.asarray(actions)[rows]
            return self.component_q(i, states[rows], cq, chosen)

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
        relevant = self.relevant(qs)

        def score(rows: NDArray[np.int64], actions: NDArray[np.float64]) -> NDArray[np.float64]:
            if self.temporal is not None:
                return self.temporal_q(states[rows], qs[rows, 0], actions)
            values = np.stack(
                [self.component_q(i, states[rows], qs[rows, i], actions) for i in range(k)]
            )
            return combine_values(values, relevant[:, rows], self.method, self.alpha)

        return gpi_actions(
            proposals, relevant.T, score, self._low, self._high, self.gpi, self._table
        )

    def act(self, obs: Any) -> Any:
        """The action for each observation (the automata first read it, after the first)."""
        states = States(self._states(obs))
        if not self._fresh:
            self._read(states.array)
        self._fresh = False
        if self.policy_type == "actor":
            actions = self.extracted_actions(states.array, self._qs)
        elif self.gpi is not None:
            actions = self.gpi_act(states, self._qs).astype(np.float32)
        else:
            actions = np.argmax(self.q_values(states, self._qs), axis=1)
        return actions[0] if self._single else actions


class States:
    """State vectors already made from observations (so they are not converted twice)."""

    __slots__ = ("array",)

    def __init__(self, array: NDArray[np.float64]) -> None:
        self.array = array
