"""Run an exported composed policy with numpy and onnxruntime (no torch).

:func:`load_onnx_policy` reads a directory written by ``skillbank policy export ID --format
onnx`` (:mod:`skillbank.runtime.onnx_export` describes its files), checks every file against
its sha256, and returns an :class:`OnnxPolicy`: the same automaton tracking, combination and
selection as :class:`~skillbank.runtime.policy.ComposedPolicy`
(:class:`~skillbank.runtime.core.PolicyCore`), with each network an onnxruntime session::

    policy = load_onnx_policy("policy_onnx")
    policy.reset(obs)
    while not policy.done:
        obs, *_ = env.step(policy.act(obs))

The zero-shot (gpi) search draws its candidates from the perturbation table the export wrote
out, so both runners score the same candidates.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from skillbank.errors import ArtifactError, ConfigError, ShapeError
from skillbank.layout import LabelFunction
from skillbank.runtime.core import SELECTION_RULES, PolicyCore
from skillbank.runtime.files import read_policy_files, verified_manifest
from skillbank.runtime.gpi import GPIConfig

ONNX_MANIFEST = "onnx_policy.json"
ONNX_KIND = "onnx_policy"
ONNX_SCHEMA_VERSION = 1


def _session(data: bytes, name: str) -> Any:
    try:
        import onnxruntime  # noqa: PLC0415 (an optional extra)
    except ImportError:
        raise ConfigError(
            "running an ONNX policy needs onnxruntime (pip install 'skillbank[onnx]')"
        ) from None
    options = onnxruntime.SessionOptions()
    options.log_severity_level = 3
    try:
        return onnxruntime.InferenceSession(
            data, sess_options=options, providers=["CPUExecutionProvider"]
        )
    except Exception as exc:  # onnxruntime raises its own exception types for a bad graph
        raise ArtifactError(f"{name} is not an ONNX graph onnxruntime runs: {exc}") from None


def _rows(obs: NDArray[Any], q: NDArray[Any], obs_dim: int, n_q: int, q_cols: int = 0) -> Any:
    """``obs`` as float32 ``(n, obs_dim)`` and integer states ``q`` (``(n,)`` or ``(n, k)``)
    in range, as the torch networks check them."""
    x = np.asarray(obs)
    states = np.asarray(q)
    if x.ndim != 2 or x.shape[1] != obs_dim:
        raise ShapeError(f"obs must have shape (n, {obs_dim}), got {x.shape}")
    want = (x.shape[0], q_cols) if q_cols else (x.shape[0],)
    if states.shape != want:
        raise ShapeError(f"q must have shape {want}, got {states.shape}")
    if states.size and not np.issubdtype(states.dtype, np.integer):
        raise ShapeError(f"q must hold integer automaton states, got dtype {states.dtype}")
    if states.size and (states.min() < 0 or states.max() >= n_q):
        raise ShapeError(f"q holds states outside 0..{n_q - 1}")
    return np.ascontiguousarray(x, dtype=np.float32), states.astype(np.int64)


class OnnxCritic:
    """A component's critic as an onnxruntime session (discrete or continuous)."""

    def __init__(self, spec: dict[str, Any], data: bytes) -> None:
        self.kind = str(spec["kind"])
        arch = spec["arch"]
        self.discrete = bool(spec["discrete"])
        self.n_q = int(arch["n_fspa_states"])
        self.obs_dim = 2 if self.kind == "tabular" else int(arch["obs_dim"])
        self.grid = (int(arch["width"]), int(arch["height"])) if self.kind == "tabular" else None
        self.output = str(spec["output"])
        self.session = _session(data, str(spec["file"]))

    @staticmethod
    def _check_cells(obs: NDArray[np.float32], grid: tuple[int, int]) -> None:
        width, height = grid
        xy = np.rint(obs).astype(np.int64)
        inside = (xy >= 0).all() and (xy[:, 0] < width).all() and (xy[:, 1] < height).all()
        if not np.allclose(xy, obs) or not inside:
            raise ShapeError(f"obs are not cells of the {width}x{height} grid")

    def q_values(
        self, obs: NDArray[Any], q: NDArray[Any], actions: NDArray[Any] | None = None
    ) -> NDArray[np.float64]:
        """Discrete: ``(n, n_actions)`` (or ``(n,)`` at ``actions``); continuous: ``(n,)``."""
        x, states = _rows(obs, q, self.obs_dim, self.n_q)
        feed: dict[str, Any] = {"obs": x, "q": states}
        if self.grid is not None:
            self._check_cells(x, self.grid)
        if not self.discrete:
            if actions is None:
                raise ShapeError("a continuous critic needs the actions to evaluate")
            a = np.ascontiguousarray(actions, dtype=np.float32)
            if a.ndim != 2 or a.shape[0] != x.shape[0]:
                raise ShapeError(f"actions must have shape (n, A), got {a.shape}")
            feed["actions"] = a
        values = np.asarray(self.session.run([self.output], feed)[0], dtype=np.float64)
        if self.discrete and actions is not None:
            chosen = np.asarray(actions).reshape(-1).astype(np.int64)
            if chosen.shape != (len(values),) or chosen.min(initial=0) < 0:
                raise ShapeError(f"actions must be {len(values)} ints in 0..{values.shape[1] - 1}")
            if chosen.max(initial=0) >= values.shape[1]:
                raise ShapeError(f"actions must be {len(values)} ints in 0..{values.shape[1] - 1}")
            return values[np.arange(len(chosen)), chosen]
        return values


class OnnxActor:
    """An actor as an onnxruntime session: ``(n, A)`` actions in world units."""

    def __init__(self, spec: dict[str, Any], data: bytes, obs_dim: int, sizes: list[int]) -> None:
        self.kind = str(spec["kind"])
        self.inputs = [str(i) for i in spec["inputs"]]
        self.obs_dim, self.sizes = obs_dim, sizes
        self.session = _session(data, str(spec["file"]))

    def act(self, obs: NDArray[Any], q: NDArray[Any]) -> NDArray[np.float32]:
        """The actions at ``obs`` and automaton state(s) ``q``."""
        cols = len(self.sizes) if self.inputs[1] == "qs" else 0
        n_q = max(self.sizes) if cols else self.sizes[0]
        x, states = _rows(obs, q, self.obs_dim, n_q, cols)
        if cols:
            too_big = (states >= np.asarray(self.sizes)[None, :]).any()
            if too_big:
                raise ShapeError(f"qs holds states outside the components' {self.sizes}")
        out = self.session.run(["actions"], {"obs": x, self.inputs[1]: states})[0]
        return np.asarray(out, dtype=np.float32)


class OnnxPolicy(PolicyCore):
    """A composed policy whose networks are ONNX graphs (see the module docstring)."""

    def __init__(
        self, manifest: dict[str, Any], files: dict[str, bytes], labels: LabelFunction | None
    ) -> None:
        try:
            rule = str(manifest["selection"]["rule"])
        except (KeyError, TypeError) as exc:
            raise ArtifactError(f"malformed ONNX policy manifest: {exc}") from None
        if rule not in SELECTION_RULES:
            raise ArtifactError(
                f"unknown selection rule {rule!r}: this skillbank runs {list(SELECTION_RULES)}"
            )
        super().__init__(manifest, rule, labels)
        self.actor: OnnxActor | None = None
        try:
            self._load(manifest, files)
        except (KeyError, TypeError, ValueError) as exc:
            raise ArtifactError(f"malformed ONNX policy manifest: {exc}") from None

    def _load(self, manifest: dict[str, Any], files: dict[str, bytes]) -> None:
        sizes = [int(t.next.shape[0]) for t in self.tracker.components]
        selection = manifest["selection"]
        for i, c in enumerate(manifest["components"]):
            if self.policy_type in ("greedy", "gpi"):
                spec = c["critic"]
                self.critics.append(OnnxCritic(spec, files[spec["file"]]))
                self.potentials.append(self.potential_of(spec.get("potential")))
            if self.policy_type == "gpi":
                spec = c["actor"]
                self.actors.append(OnnxActor(spec, files[spec["file"]], self.obs_dim, [sizes[i]]))
        if self.policy_type == "gpi":
            table = np.asarray(selection["noise_table"], dtype=np.float64)
            self.set_gpi(GPIConfig.from_dict(selection["gpi"]), table)
        elif self.policy_type == "actor":
            spec = selection["actor"]
            self.actor = OnnxActor(spec, files[spec["file"]], self.obs_dim, sizes)

    def extracted_actions(self, states: NDArray[np.float64], qs: NDArray[np.int64]) -> Any:
        """The extracted actor's actions at the states and every component's state."""
        if self.actor is None:
            raise ArtifactError("this policy has no extracted actor")
        return self.actor.act(states, qs if len(self.actor.sizes) > 1 else qs[:, 0])


def onnx_policy_manifest(source: str | Path) -> dict[str, Any]:
    """An exported policy's verified manifest (every file checked), without its graphs."""
    return verified_manifest(read_policy_files(source), ONNX_MANIFEST, ONNX_KIND)


def load_onnx_policy(source: str | Path, labels: LabelFunction | None = None) -> OnnxPolicy:
    """Load and verify an exported policy (a directory, or a zip of it).

    :param labels: the world's label function, when its predicates need one.
    """
    files = read_policy_files(source)
    manifest = verified_manifest(files, ONNX_MANIFEST, ONNX_KIND, ONNX_SCHEMA_VERSION)
    return OnnxPolicy(manifest, files, labels)
