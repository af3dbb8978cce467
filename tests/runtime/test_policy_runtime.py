"""The downloaded-policy runtime against the library it stands in for."""

from __future__ import annotations

import json
import stat
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from safetensors.numpy import save as save_safetensors

from skillbank.acceptance import Acceptance
from skillbank.automata import to_fspa
from skillbank.automata.product import product
from skillbank.compose.critic import ComposedCritic
from skillbank.compose.package import PolicyComponent, formula_tree, write_policy_bundle
from skillbank.errors import ArtifactError
from skillbank.runtime import load_policy
from skillbank.runtime.predicates import evaluate_truth
from skillbank.runtime.tensors import read_safetensors
from skillbank.sim.signatures import grid_signature, plates_signature
from skillbank.skills.critics import TabularCritic
from skillbank.spec import compile_atoms, parse

GRID_SPECS = ("F r & F g", "F b", "G !g & F r")


def _grid_setup(acceptance: str, seed: int = 0) -> tuple[object, ComposedCritic, list[object]]:
    sig = grid_signature()
    rng = np.random.default_rng(seed)
    fspas = [to_fspa(parse(text, sig), sig) for text in GRID_SPECS]
    critics = [
        TabularCritic(rng.normal(size=(80, f.n_states, 5)).astype(np.float32), 8, 10, "y_major")
        for f in fspas
    ]
    prod = product(fspas, acceptance)
    return prod, ComposedCritic(critics, prod, "max"), fspas


def _write(tmp_path: Path, acceptance: str) -> tuple[Path, object, ComposedCritic]:
    prod, composed, fspas = _grid_setup(acceptance)
    path = tmp_path / "policy.zip"
    write_policy_bundle(
        path,
        formula="a & (b | c)",
        acceptance=Acceptance.parse(acceptance),
        method="max",
        alpha=1.0,
        world_id="skillbank/GridWorld-v0",
        action_space={"type": "discrete", "n": 5},
        components=[
            PolicyComponent(f"s{i}", 1, f, c)
            for i, (f, c) in enumerate(zip(fspas, composed.critics, strict=True))
        ],
    )
    return path, prod, composed


def test_runtime_q_values_equal_the_composed_critic(tmp_path: Path) -> None:
    path, prod, composed = _write(tmp_path, "0 & (1 | 2)")
    policy = load_policy(path)
    cells = np.array([[x, y] for y in range(10) for x in range(8)], dtype=np.float64)
    for q in range(prod.n_states):  # type: ignore[attr-defined]
        tuples = np.tile(np.array(prod.component_states(q)), (len(cells), 1))  # type: ignore[attr-defined]
        expected = composed.q_values(cells, np.full(len(cells), q))
        np.testing.assert_allclose(policy.q_values(cells, tuples), expected, rtol=1e-6)


def test_runtime_tracks_the_product_like_the_library(tmp_path: Path) -> None:
    path, prod, _ = _write(tmp_path, "0 & (1 | 2)")
    policy = load_policy(path)
    rng = np.random.default_rng(3)
    walks = rng.integers(0, [8, 10], size=(64, 40, 2)).astype(np.float64)
    qs = prod.step_batch(np.zeros(64, dtype=np.int64), walks[:, 0])  # type: ignore[attr-defined]
    policy.reset(walks[:, 0])
    policy.act(walks[:, 0])  # the first observation was read at reset, not again here
    for t in range(1, 40):
        policy.act(walks[:, t])
        qs = prod.step_batch(qs, walks[:, t])  # type: ignore[attr-defined]
        expected = np.array([prod.component_states(q) for q in qs])  # type: ignore[attr-defined]
        got = policy.automaton_states
        terminal = np.array([prod.is_terminal(q) for q in qs])  # type: ignore[attr-defined]
        np.testing.assert_array_equal(got[~terminal], expected[~terminal])
        accepting = np.array([prod.is_accepting(q) for q in qs])  # type: ignore[attr-defined]
        np.testing.assert_array_equal(policy.satisfied, accepting)
        np.testing.assert_array_equal(policy.terminal, terminal)


_ACC = st.recursive(
    st.integers(0, 3),
    lambda kids: st.tuples(st.sampled_from(["&", "|"]), kids, kids).map(list),
    max_leaves=6,
)


@settings(max_examples=150, deadline=None)
@given(tree=_ACC, done=st.integers(0, 15), failed=st.integers(0, 15))
def test_the_stored_tree_decides_status_by_the_definition(
    tree: object, done: int, failed: int
) -> None:
    failed &= ~done
    n = 4
    status = Acceptance.from_json(tree).status(n, done, failed)
    undecided = [i for i in range(n) if not (done | failed) >> i & 1]

    def value(accepted: int) -> bool:
        return _evaluate_list(tree, [bool(accepted >> i & 1) for i in range(n)])

    final = value(done)
    trap = not value(((1 << n) - 1) & ~failed)
    assert status.trap == trap
    assert status.final == (final and not trap)
    if final or trap:
        assert status.relevant == ()
        return
    free = [m for m in range(1 << n) if all(j in undecided for j in range(n) if m >> j & 1)]
    relevant = tuple(
        i for i in undecided if any(value(done | m) != value(done | m | 1 << i) for m in free)
    )
    assert status.relevant == relevant


def _evaluate_list(tree: object, values: list[bool]) -> bool:
    """The JSON tree's value, read directly (an independent reading of the stored form)."""
    if isinstance(tree, int):
        return values[tree]
    assert isinstance(tree, list)
    parts = [_evaluate_list(child, values) for child in tree[1:]]
    return all(parts) if tree[0] == "&" else any(parts)


@pytest.mark.parametrize(
    "text",
    [
        "norm(p_r - p_ee) < 0.05",
        "0.35 < p_h[0] < 0.65 & -0.25 < p_h[1] < 0.25",
        "max(p_ee) >= 0.3",
        "min(p_ee[0], p_r[1], 0.2) < 0.1",
        "dot(p_r, p_ee) > 0.1 | !(abs(p_b[2] - 0.05) <= 0.02)",
        "sqrt(norm(p_ee * 2 - p_g / 3)) < 0.6 -> -p_h[2] > -0.4",
    ],
)
def test_predicate_trees_agree_with_compiled_atoms(text: str) -> None:
    sig = plates_signature()
    formula = parse(text, sig)
    rng = np.random.default_rng(1)
    states = rng.uniform(-0.2, 0.8, size=(500, 22))
    compiled = compile_atoms([formula], sig) if _is_atomic(formula) else None
    tree = formula_tree(formula, sig)
    got = evaluate_truth(tree, states)
    if compiled is not None:
        np.testing.assert_array_equal(got, compiled.truth(states)[:, 0])
    from skillbank.spec import satisfies

    np.testing.assert_array_equal(got, satisfies(formula, sig, states[:, None, :]))


def _is_atomic(formula: object) -> bool:
    from skillbank.spec import ast

    return isinstance(formula, ast.Atom | ast.Compare)


def test_safetensors_reader_agrees_and_refuses_corruption() -> None:
    arrays = {"w": np.arange(12, dtype=np.float32).reshape(3, 4), "b": np.ones(2, np.int64)}
    data = save_safetensors(arrays)
    got = read_safetensors(data)
    for key, value in arrays.items():
        np.testing.assert_array_equal(got[key], value)
        assert got[key].dtype == value.dtype
    with pytest.raises(ArtifactError):
        read_safetensors(data[:-3])
    with pytest.raises(ArtifactError):
        read_safetensors(b"\x80\x04\x95" + b"pickle" * 10)
    header_len = int.from_bytes(data[:8], "little")
    bad = bytearray(data)
    bad[8 : 8 + header_len] = data[8 : 8 + header_len].replace(b"F32", b"X32")
    with pytest.raises(ArtifactError):
        read_safetensors(bytes(bad))
    deep = b"[" * 100_000 + b"]" * 100_000
    with pytest.raises(ArtifactError, match="the header nests 99999 levels deep"):
        read_safetensors(len(deep).to_bytes(8, "little") + deep)


def test_tampered_bundles_are_refused(tmp_path: Path) -> None:
    path, _, _ = _write(tmp_path, "0 & 1 & 2")
    with zipfile.ZipFile(path) as archive:
        files = {name: archive.read(name) for name in archive.namelist()}

    def rewrite(name: str, mutate: dict[str, bytes]) -> Path:
        out = tmp_path / name
        with zipfile.ZipFile(out, "w") as archive:
            for key, value in {**files, **mutate}.items():
                archive.writestr(key, value)
        return out

    flipped = bytearray(files["critic_0.safetensors"])
    flipped[-1] ^= 0xFF
    manifest = json.loads(files["manifest.json"])
    manifest["schema_version"] = 99
    cases = {
        "flipped.zip": {"critic_0.safetensors": bytes(flipped)},
        "schema.zip": {"manifest.json": json.dumps(manifest).encode()},
        "extra.zip": {"notes.pkl": b"\x80\x04"},
    }
    for name, mutate in cases.items():
        with pytest.raises(ArtifactError):
            load_policy(rewrite(name, mutate))
    with pytest.raises(ArtifactError):
        load_policy(tmp_path / "missing.zip")


def test_deeply_nested_policy_manifest_is_refused(tmp_path: Path) -> None:
    path, _, _ = _write(tmp_path, "0 & 1")
    with zipfile.ZipFile(path) as archive:
        files = {name: archive.read(name) for name in archive.namelist()}
    text = files["manifest.json"].decode().rstrip().rstrip("}")
    files["manifest.json"] = (text + ', "nested": ' + "[" * 5000 + "]" * 5000 + "}").encode()
    deep = tmp_path / "deep.zip"
    with zipfile.ZipFile(deep, "w") as archive:
        for name, data in files.items():
            archive.writestr(name, data)
    with pytest.raises(ArtifactError, match="policy manifest nests 5000 levels deep"):
        load_policy(deep)


def test_policy_entries_marked_as_links_are_refused(tmp_path: Path) -> None:
    path, _, _ = _write(tmp_path, "0 & 1")
    with zipfile.ZipFile(path) as archive:
        files = {name: archive.read(name) for name in archive.namelist()}
    for mode, needle in [(stat.S_IFLNK | 0o777, "symbolic link"), (stat.S_IFIFO, "not a regular")]:
        linked = tmp_path / "linked.zip"
        with zipfile.ZipFile(linked, "w") as archive:
            for name, data in files.items():
                info = zipfile.ZipInfo(name)
                info.create_system = 3
                info.external_attr = (mode if name == "critic_0.safetensors" else 0o644) << 16
                archive.writestr(info, data)
        with pytest.raises(ArtifactError, match=needle):
            load_policy(linked)
    unpacked = tmp_path / "unpacked"
    unpacked.mkdir()
    for name, data in files.items():
        (unpacked / name).write_bytes(data)
    assert load_policy(unpacked).obs_dim == 2
    (unpacked / "critic_0.safetensors").rename(tmp_path / "elsewhere")
    (unpacked / "critic_0.safetensors").symlink_to(tmp_path / "elsewhere")
    with pytest.raises(ArtifactError, match="symbolic link"):
        load_policy(unpacked)


def test_policy_runs_in_a_process_without_the_rest_of_the_stack(
    tmp_path: Path, without_heavy_imports: Callable[[str, str], str]
) -> None:
    path, prod, composed = _write(tmp_path, "0 | 1 | 2")
    cells = np.array([[x, y] for y in range(10) for x in range(8)], dtype=np.float64)
    composed_actions = []
    qs = prod.step_batch(np.zeros(len(cells), dtype=np.int64), cells)  # type: ignore[attr-defined]
    composed_actions = composed.greedy_actions(cells, qs)
    out = without_heavy_imports(
        f"""
        import json
        import numpy as np
        from skillbank.runtime import load_policy
        policy = load_policy({str(path)!r})
        cells = np.array([[x, y] for y in range(10) for x in range(8)], dtype=np.float64)
        policy.reset(cells)
        print(json.dumps(policy.act(cells).tolist()))
        """,
        "",
    )
    assert json.loads(out) == composed_actions.tolist()
