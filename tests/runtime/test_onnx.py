"""The ONNX export against the torch runtime: the same networks' outputs, the same actions.

Policies are built from networks with random weights (what is compared is the export, not
what a network learnt): a grid policy of tabular critics, one of DQN critics, a zero-shot
(gpi) plates policy of SAC critics and actors, and one of an extracted actor.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from skillbank.acceptance import Acceptance
from skillbank.automata import to_fspa
from skillbank.compose.package import PolicyComponent, write_policy_bundle
from skillbank.errors import ArtifactError, ConfigError
from skillbank.runtime import load_policy
from skillbank.runtime.gpi import GPIConfig
from skillbank.sim.signatures import grid_signature, plates_signature
from skillbank.skills.actors import DeterministicActor, GaussianActor
from skillbank.skills.critics import MLPQCritic, TabularCritic, TwinQCritic
from skillbank.spec import parse

pytest.importorskip("onnxruntime")
pytest.importorskip("onnxscript")

from skillbank.runtime.onnx import ONNX_MANIFEST, load_onnx_policy
from skillbank.runtime.onnx_export import export_onnx

GRID_SPECS = ("F r & F g", "F b", "G !g & F r")
PLATES_SPECS = ("F(psi_r & F(psi_g & F psi_b))", "(hand_in_sight -> F psi_h) U psi_b")
LOW, HIGH = -np.ones(7), np.ones(7)
#: composed values closer than this (relative) are a near-tie: float32 rounding in either
#: runtime may order them either way
NEAR_TIE = 1e-5


def _grid_policy(tmp_path: Path, kind: str) -> Path:
    sig = grid_signature()
    rng = np.random.default_rng(0)
    torch.manual_seed(0)
    fspas = [to_fspa(parse(text, sig), sig) for text in GRID_SPECS]
    critics: list[Any] = []
    for f in fspas:
        if kind == "tabular":
            table = rng.normal(size=(80, f.n_states, 5)).astype(np.float32)
            critics.append(TabularCritic(table, 8, 10, "y_major"))
        else:
            critics.append(MLPQCritic(2, f.n_states, 5, [32, 32]))
    path = tmp_path / f"{kind}.zip"
    write_policy_bundle(
        path,
        formula="a & (b | c)",
        acceptance=Acceptance.parse("0 & (1 | 2)"),
        method="max",
        alpha=1.0,
        world_id="skillbank/GridWorld-v0",
        action_space={"type": "discrete", "n": 5},
        components=[
            PolicyComponent(f"s{i}", 1, f, c)
            for i, (f, c) in enumerate(zip(fspas, critics, strict=True))
        ],
    )
    return path


def _plates_policy(tmp_path: Path, rule: str, method: str = "max") -> Path:
    sig = plates_signature()
    torch.manual_seed(1)
    fspas = [to_fspa(parse(text, sig), sig) for text in PLATES_SPECS]
    components = [
        PolicyComponent(
            f"s{i}",
            1,
            f,
            TwinQCritic(22, f.n_states, 7, [64, 64], LOW, HIGH),
            GaussianActor(22, f.n_states, 7, [64, 64], LOW, HIGH),
        )
        for i, f in enumerate(fspas)
    ]
    extracted = None
    if rule == "actor":
        codes = sum(f.n_states for f in fspas)  # it reads states ++ every component's one-hot
        extracted = DeterministicActor(22, codes, 7, [64], LOW, HIGH)
    path = tmp_path / f"plates_{rule}_{method}.zip"
    write_policy_bundle(
        path,
        formula="traverse & interrupt",
        acceptance=Acceptance.parse("0 & 1"),
        method=method,
        alpha=0.5,
        world_id="skillbank/Plates-v0",
        action_space={"type": "box", "low": LOW.tolist(), "high": HIGH.tolist(), "shape": [7]},
        components=components,
        actor=extracted,
        gpi=GPIConfig(samples=8, iterations=2) if rule == "gpi" else None,
    )
    return path


def _random_rows(policy: Any, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """States and component states: grid cells, or plates states near the workspace."""
    rng = np.random.default_rng(seed)
    if policy.obs_dim == 2:
        states = np.stack([rng.integers(0, 8, n), rng.integers(0, 10, n)], 1).astype(np.float64)
    else:
        states = rng.uniform(-0.3, 0.7, size=(n, policy.obs_dim))
    sizes = [c.next.shape[0] for c in policy.tracker.components]
    qs = np.stack([rng.integers(0, size, n) for size in sizes], axis=1).astype(np.int64)
    return states, qs


@pytest.fixture(scope="module")
def grid_export(tmp_path_factory: pytest.TempPathFactory) -> Callable[[str], tuple[Path, Path]]:
    """``grid_export(kind)``: a grid policy of ``kind`` critics and its ONNX export, made once
    per module (an export takes seconds); tests that change an export change a copy."""
    made: dict[str, tuple[Path, Path]] = {}

    def get(kind: str) -> tuple[Path, Path]:
        if kind not in made:
            where = tmp_path_factory.mktemp(f"grid-{kind}")
            path = _grid_policy(where, kind)
            export_onnx(path, where / "onnx")
            made[kind] = (path, where / "onnx")
        return made[kind]

    return get


@pytest.mark.parametrize("kind", ["tabular", "mlp_q"])
def test_grid_export_gives_the_same_values_and_actions(
    grid_export: Callable[[str], tuple[Path, Path]], kind: str
) -> None:
    path, exported = grid_export(kind)
    torch_policy, onnx_policy = load_policy(path), load_onnx_policy(exported)
    states, qs = _random_rows(torch_policy, 500, seed=2)
    for i in range(len(torch_policy.critics)):
        np.testing.assert_allclose(
            onnx_policy.critics[i].q_values(states, qs[:, i]),
            torch_policy.critics[i].q_values(states, qs[:, i]),
            rtol=1e-5,
            atol=1e-5,
        )
    walks = _random_rows(torch_policy, 64 * 30, seed=3)[0].reshape(30, 64, 2)
    torch_policy.reset(walks[0])
    onnx_policy.reset(walks[0])
    for t in range(30):
        np.testing.assert_array_equal(onnx_policy.act(walks[t]), torch_policy.act(walks[t]))
        np.testing.assert_array_equal(onnx_policy.automaton_states, torch_policy.automaton_states)


def test_zero_shot_export_scores_and_chooses_like_the_torch_runtime(tmp_path: Path) -> None:
    path = _plates_policy(tmp_path, "gpi")
    export_onnx(path, tmp_path / "onnx")
    torch_policy, onnx_policy = load_policy(path), load_onnx_policy(tmp_path / "onnx")
    np.testing.assert_array_equal(onnx_policy.perturbations, torch_policy.perturbations)
    states, qs = _random_rows(torch_policy, 512, seed=4)
    actions = np.random.default_rng(5).uniform(-1, 1, size=(512, 7)).astype(np.float32)
    for i in range(2):
        np.testing.assert_allclose(
            onnx_policy.critics[i].q_values(states, qs[:, i], actions),
            torch_policy.critics[i].q_values(states, qs[:, i], actions),
            rtol=1e-5,
            atol=1e-5,
        )
        np.testing.assert_allclose(
            onnx_policy.actors[i].act(states.astype(np.float32), qs[:, i]),
            torch_policy.actors[i].act(states.astype(np.float32), qs[:, i]),
            rtol=1e-5,
            atol=1e-5,
        )
    live = ~np.array([torch_policy.tracker.status(r).terminal for r in qs.tolist()])
    states, qs = states[live], qs[live]
    ours, theirs = onnx_policy.gpi_act(states, qs), torch_policy.gpi_act(states, qs)
    # the proposals differ by float32 rounding, so the same candidate is equal within that
    differ = ~np.all(np.isclose(ours, theirs, rtol=1e-5, atol=1e-5), axis=1)
    # where the two choose different candidates, each choice is worth the other's: a near-tie
    v_ours = torch_policy.q_values(states, qs, ours.astype(np.float32))
    v_theirs = torch_policy.q_values(states, qs, theirs.astype(np.float32))
    gap = np.abs(v_ours - v_theirs) / (1.0 + np.abs(v_theirs))
    assert np.all(gap[differ] <= NEAR_TIE), gap[differ]
    print(f"gpi actions differ at {differ.sum()} of {len(states)} states (near-ties)")
    assert differ.sum() <= len(states) // 50


def test_extracted_actor_export_acts_like_the_torch_runtime(tmp_path: Path) -> None:
    path = _plates_policy(tmp_path, "actor")
    export_onnx(path, tmp_path / "onnx")
    torch_policy, onnx_policy = load_policy(path), load_onnx_policy(tmp_path / "onnx")
    states, _ = _random_rows(torch_policy, 256, seed=6)
    torch_policy.reset(states)
    onnx_policy.reset(states)
    for _ in range(3):
        np.testing.assert_allclose(
            onnx_policy.act(states), torch_policy.act(states), rtol=1e-5, atol=1e-5
        )
        states = states + 0.01


def test_the_manifest_carries_the_automaton_layout_and_selection(tmp_path: Path) -> None:
    path = _plates_policy(tmp_path, "gpi", method="soft")
    export_onnx(path, tmp_path / "onnx")
    doc = json.loads((tmp_path / "onnx" / ONNX_MANIFEST).read_text())
    source = load_policy(path).manifest
    assert doc["selection"]["rule"] == "gpi"
    assert doc["selection"]["gpi"] == source["policy"]["gpi"]
    assert np.asarray(doc["selection"]["noise_table"]).shape == (2, 8, 7)
    assert (doc["method"], doc["alpha"]) == ("soft", 0.5)
    assert doc["acceptance"] == source["acceptance"] and doc["atoms"] == source["atoms"]
    assert [c["fspa"] for c in doc["components"]] == [c["fspa"] for c in source["components"]]
    assert sorted(doc["files"]) == [
        "actor_0.onnx",
        "actor_1.onnx",
        "critic_0.onnx",
        "critic_1.onnx",
    ]


def test_unknown_rules_and_tampered_graphs_are_refused(
    tmp_path: Path, grid_export: Callable[[str], tuple[Path, Path]]
) -> None:
    shutil.copytree(grid_export("tabular")[1], tmp_path / "onnx")
    manifest = tmp_path / "onnx" / ONNX_MANIFEST
    doc = json.loads(manifest.read_text())
    doc["selection"] = {"rule": "temporal", "table": []}
    manifest.write_text(json.dumps(doc))
    with pytest.raises(ArtifactError, match="unknown selection rule 'temporal'"):
        load_onnx_policy(tmp_path / "onnx")
    graph = tmp_path / "onnx" / "critic_0.onnx"
    graph.write_bytes(graph.read_bytes()[:-1] + b"\0")
    with pytest.raises(ArtifactError, match="sha256"):
        load_onnx_policy(tmp_path / "onnx")
    with pytest.raises(ConfigError, match="not an empty directory"):
        export_onnx(_grid_policy(tmp_path, "tabular"), tmp_path / "onnx")


def test_the_onnx_runner_runs_without_torch(
    grid_export: Callable[[str], tuple[Path, Path]], without_heavy_imports: Callable[..., str]
) -> None:
    path, exported = grid_export("mlp_q")
    cells = np.array([[x, y] for y in range(10) for x in range(8)], dtype=np.float64)
    policy = load_policy(path)
    policy.reset(cells)
    expected = policy.act(cells)
    out = without_heavy_imports(
        f"""
        import json
        import numpy as np
        from skillbank.runtime.onnx import load_onnx_policy
        policy = load_onnx_policy({str(exported)!r})
        cells = np.array([[x, y] for y in range(10) for x in range(8)], dtype=np.float64)
        policy.reset(cells)
        print(json.dumps(policy.act(cells).tolist()))
        assert "torch" not in sys.modules
        """,
        "",
        also=("torch", "safetensors"),
    )
    assert json.loads(out) == expected.tolist()


def test_a_temporal_policy_exports_its_per_state_choice(tmp_path: Path) -> None:
    from skillbank.compose.query import parse_query
    from skillbank.compose.service import CompositionOptions, Operand, compose
    from skillbank.skills.config import ValueIterationConfig
    from skillbank.skills.skill import to_bundle, train_skill

    config = ValueIterationConfig(eval_episodes=4)
    names = {"reach_r": "F r", "reach_g": "F g", "reach_b": "F b"}
    operands = [
        Operand(n, 1, to_bundle(train_skill("skillbank/GridWorld-v0", s, config), n))
        for n, s in names.items()
    ]
    spec = "!b U (r & F(g & F b))"
    query = parse_query(" | ".join(f"{n}@1" for n in names))
    out = compose(operands, query, CompositionOptions(temporal=spec, exact=False))
    path = tmp_path / "temporal.zip"
    path.write_bytes(out.policy_zip)
    export_onnx(path, tmp_path / "onnx")
    doc = json.loads((tmp_path / "onnx" / ONNX_MANIFEST).read_text())
    assert doc["temporal"]["spec"] == spec
    torch_policy, onnx_policy = load_policy(path), load_onnx_policy(tmp_path / "onnx")
    assert onnx_policy.temporal is not None
    rng = np.random.default_rng(4)
    walks = rng.integers(0, [8, 10], size=(40, 64, 2)).astype(np.float64)
    torch_policy.reset(walks[0])
    onnx_policy.reset(walks[0])
    for t in range(40):
        np.testing.assert_array_equal(onnx_policy.act(walks[t]), torch_policy.act(walks[t]))
        np.testing.assert_array_equal(onnx_policy.automaton_states, torch_policy.automaton_states)
    assert len(np.unique(torch_policy.automaton_states)) > 1  # the walks moved the automaton
