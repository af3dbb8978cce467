"""Skill bundle: round trips, canonical zip identity, and every corruption refused."""

from __future__ import annotations

import hashlib
import io
import json
import pickle
import stat
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import safetensors.numpy

from skillbank.bounds import MAX_NESTING_DEPTH
from skillbank.errors import ArtifactError
from skillbank.skills.bundle import (
    BundleLimits,
    SkillBundle,
    load_bundle,
    save_bundle,
    verify_bundle,
)

BundleFactory = Callable[..., SkillBundle]


def _assert_same(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> None:
    assert sorted(a) == sorted(b)
    for key in a:
        assert a[key].dtype == b[key].dtype
        np.testing.assert_array_equal(a[key], b[key])


def _rewrite_manifest(root: Path, edit: Any) -> None:
    manifest = json.loads((root / "manifest.json").read_text())
    edit(manifest)
    (root / "manifest.json").write_text(json.dumps(manifest))


def _redeclare(root: Path, name: str) -> None:
    """Make the manifest's hash and size match a tampered file (the attacker's best case)."""
    data = (root / name).read_bytes()

    def edit(m: dict[str, Any]) -> None:
        m["files"][name]["sha256"] = hashlib.sha256(data).hexdigest()
        m["files"][name]["size"] = len(data)

    _rewrite_manifest(root, edit)


@pytest.fixture
def bundle_dir(tmp_path: Path, bundle_factory: BundleFactory) -> Path:
    root = tmp_path / "skill"
    save_bundle(bundle_factory(with_actor=True), root)
    return root


@pytest.mark.parametrize("form", ["dir", "zip", "bytes", "fileobj"])
def test_round_trip_keeps_every_tensor(
    tmp_path: Path, form: str, bundle_factory: BundleFactory
) -> None:
    bundle = bundle_factory(with_actor=True)
    target = tmp_path / ("b.zip" if form != "dir" else "b")
    save_bundle(bundle, target)
    source: Any = target
    if form == "bytes":
        source = target.read_bytes()
    elif form == "fileobj":
        source = io.BytesIO(target.read_bytes())
    loaded = load_bundle(source)
    _assert_same(loaded.critic, bundle.critic)
    _assert_same(loaded.replay, bundle.replay)
    assert loaded.actor is not None and bundle.actor is not None
    _assert_same(loaded.actor, bundle.actor)
    assert loaded.metrics == bundle.metrics
    assert loaded.manifest.spec == "F b"
    assert loaded.manifest.files["critic.safetensors"].tensors["table"].dtype == "float32"


def test_dir_and_zip_have_the_same_canonical_digest(
    tmp_path: Path, bundle_factory: BundleFactory
) -> None:
    bundle = bundle_factory()
    digest_zip = save_bundle(bundle, tmp_path / "a.zip")
    digest_dir = save_bundle(bundle, tmp_path / "a")
    assert digest_zip == digest_dir == hashlib.sha256((tmp_path / "a.zip").read_bytes()).hexdigest()
    verified = verify_bundle(tmp_path / "a")
    assert verified.sha256 == digest_zip
    assert verified.size == (tmp_path / "a.zip").stat().st_size
    assert verified.files[0].name == "manifest.json"
    assert zipfile.ZipFile(tmp_path / "a.zip").testzip() is None


def test_a_different_tensor_changes_the_digest(
    tmp_path: Path, bundle_factory: BundleFactory
) -> None:
    assert save_bundle(bundle_factory(seed=1), tmp_path / "a.zip") != save_bundle(
        bundle_factory(seed=2), tmp_path / "b.zip"
    )


def test_bundle_without_actor_loads_with_none(
    tmp_path: Path, bundle_factory: BundleFactory
) -> None:
    save_bundle(bundle_factory(), tmp_path / "b")
    assert load_bundle(tmp_path / "b").actor is None
    assert not (tmp_path / "b" / "actor.safetensors").exists()


def test_flipped_byte_is_refused(bundle_dir: Path) -> None:
    path = bundle_dir / "replay.safetensors"
    data = bytearray(path.read_bytes())
    data[-3] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(ArtifactError, match=r"replay.safetensors is corrupt: sha256"):
        load_bundle(bundle_dir)
    with pytest.raises(ArtifactError, match=r"corrupt"):
        verify_bundle(bundle_dir)


def test_a_bundle_loaded_without_its_replay_data_is_checked_as_fully(bundle_dir: Path) -> None:
    full = load_bundle(bundle_dir)
    light = load_bundle(bundle_dir, replay_data=False)
    _assert_same(light.critic, full.critic)
    assert light.actor is not None and full.actor is not None
    _assert_same(light.actor, full.actor)
    assert light.metrics == full.metrics and light.manifest == full.manifest
    assert sorted(light.replay) == sorted(full.replay)
    for key, array in light.replay.items():
        assert (array.dtype, array.shape) == (full.replay[key].dtype, full.replay[key].shape)
        assert array.strides == (0,) * array.ndim and not array.flags.writeable  # holds no rows
    path = bundle_dir / "replay.safetensors"
    data = bytearray(path.read_bytes())
    data[-3] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(ArtifactError, match=r"replay.safetensors is corrupt: sha256"):
        load_bundle(bundle_dir, replay_data=False)


def test_flipped_byte_in_zip_is_refused(tmp_path: Path, bundle_factory: BundleFactory) -> None:
    save_bundle(bundle_factory(), tmp_path / "b.zip")
    data = bytearray((tmp_path / "b.zip").read_bytes())
    data[len(data) // 2] ^= 0x01
    with pytest.raises(ArtifactError, match="corrupt"):
        load_bundle(bytes(data))


def test_wrong_shape_is_refused(bundle_dir: Path) -> None:
    q = np.zeros((3, 5), np.float32)
    (bundle_dir / "critic.safetensors").write_bytes(safetensors.numpy.save({"table": q}))
    _redeclare(bundle_dir, "critic.safetensors")
    with pytest.raises(ArtifactError, match=r"tensor 'table' is float32\[3, 5\].*manifest says"):
        load_bundle(bundle_dir)
    with pytest.raises(ArtifactError, match="manifest says"):
        verify_bundle(bundle_dir)


def test_wrong_dtype_is_refused(bundle_dir: Path) -> None:
    loaded = load_bundle(bundle_dir)
    q = loaded.critic["table"].astype(np.float64)
    (bundle_dir / "critic.safetensors").write_bytes(safetensors.numpy.save({"table": q}))
    _redeclare(bundle_dir, "critic.safetensors")
    with pytest.raises(ArtifactError, match="float64"):
        load_bundle(bundle_dir)


def test_undeclared_tensor_is_refused(bundle_dir: Path) -> None:
    loaded = load_bundle(bundle_dir)
    tensors = {**loaded.critic, "extra": np.zeros(2, np.float32)}
    (bundle_dir / "critic.safetensors").write_bytes(safetensors.numpy.save(tensors))
    _redeclare(bundle_dir, "critic.safetensors")
    with pytest.raises(ArtifactError, match=r"undeclared \['extra'\]"):
        load_bundle(bundle_dir)


def test_truncated_file_is_refused(bundle_dir: Path) -> None:
    path = bundle_dir / "critic.safetensors"
    path.write_bytes(path.read_bytes()[:-10])
    with pytest.raises(ArtifactError, match="truncated"):
        load_bundle(bundle_dir)


def test_truncated_zip_is_refused(tmp_path: Path, bundle_factory: BundleFactory) -> None:
    save_bundle(bundle_factory(), tmp_path / "b.zip")
    data = (tmp_path / "b.zip").read_bytes()
    with pytest.raises(ArtifactError, match="not a valid bundle zip"):
        load_bundle(data[: len(data) - 40])


@pytest.mark.parametrize("redeclared", [False, True])
def test_pickle_renamed_safetensors_is_refused(bundle_dir: Path, redeclared: bool) -> None:
    payload = pickle.dumps({"table": np.zeros((4, 5), np.float32)})
    (bundle_dir / "critic.safetensors").write_bytes(payload)
    if redeclared:
        _redeclare(bundle_dir, "critic.safetensors")
        expected = "critic.safetensors is not a safetensors file"
    else:
        expected = "critic.safetensors"
    with pytest.raises(ArtifactError, match=expected):
        load_bundle(bundle_dir)
    with pytest.raises(ArtifactError, match=expected):
        verify_bundle(bundle_dir)


@pytest.mark.parametrize("version", [0, 3, "2", True])
def test_unknown_schema_version_is_refused(bundle_dir: Path, version: Any) -> None:
    _rewrite_manifest(bundle_dir, lambda m: m.update(schema_version=version))
    with pytest.raises(ArtifactError, match=f"unsupported bundle schema_version {version!r}"):
        load_bundle(bundle_dir)


def test_unknown_manifest_field_is_refused(bundle_dir: Path) -> None:
    _rewrite_manifest(bundle_dir, lambda m: m.update(pickled_policy="gASV"))
    with pytest.raises(ArtifactError, match="pickled_policy"):
        load_bundle(bundle_dir)


def test_manifest_that_is_not_json_is_refused(bundle_dir: Path) -> None:
    (bundle_dir / "manifest.json").write_bytes(b"\x80\x04not json")
    with pytest.raises(ArtifactError, match=r"manifest\.json is not valid JSON"):
        load_bundle(bundle_dir)


@pytest.mark.parametrize("name", ["critic.safetensors", "replay.safetensors", "manifest.json"])
def test_missing_file_is_refused(bundle_dir: Path, name: str) -> None:
    (bundle_dir / name).unlink()
    with pytest.raises(ArtifactError, match="missing"):
        load_bundle(bundle_dir)


def test_extra_file_is_refused(bundle_dir: Path) -> None:
    (bundle_dir / "policy.pkl").write_bytes(pickle.dumps([1, 2]))
    with pytest.raises(ArtifactError, match=r"unexpected file\(s\) \['policy.pkl'\]"):
        load_bundle(bundle_dir)


def test_symlink_in_bundle_is_refused(bundle_dir: Path, tmp_path: Path) -> None:
    (tmp_path / "secret").write_text("x")
    (bundle_dir / "metrics.json").unlink()
    (bundle_dir / "metrics.json").symlink_to(tmp_path / "secret")
    with pytest.raises(ArtifactError, match="symbolic link"):
        load_bundle(bundle_dir)


def test_missing_replay_tensor_is_refused(tmp_path: Path, bundle_factory: BundleFactory) -> None:
    bundle = bundle_factory()
    del bundle.replay["fspa_next_q"]
    with pytest.raises(ArtifactError, match="fspa_next_q"):
        save_bundle(bundle, tmp_path / "b")


def _zip_with(entries: dict[str, bytes], method: int = zipfile.ZIP_STORED) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=method) as zf:
        for name, data in entries.items():
            zf.writestr(zipfile.ZipInfo(name), data, compress_type=method)
    return buf.getvalue()


def _entries(bundle_dir: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(bundle_dir.iterdir())}


@pytest.mark.parametrize("bad", ["../critic.safetensors", "/etc/critic.safetensors", "a/../../x"])
def test_path_traversal_in_zip_is_refused(bundle_dir: Path, bad: str) -> None:
    entries = _entries(bundle_dir)
    entries[bad] = b"x"
    with pytest.raises(ArtifactError, match=r"absolute path|escapes the bundle"):
        load_bundle(_zip_with(entries))


def test_zip_bomb_ratio_is_refused(bundle_dir: Path) -> None:
    entries = _entries(bundle_dir)
    entries["replay.safetensors"] = b"\0" * (8 * 1024 * 1024)
    with pytest.raises(ArtifactError, match=r"compression ratio 10\d\d:1.*zip bomb"):
        load_bundle(_zip_with(entries, zipfile.ZIP_DEFLATED))


def test_zip_total_size_limit_is_enforced(bundle_dir: Path) -> None:
    data = _zip_with(_entries(bundle_dir), zipfile.ZIP_DEFLATED)
    with pytest.raises(ArtifactError, match="expands to"):
        load_bundle(data, limits=BundleLimits(max_total_bytes=1000))


def test_zip_with_a_top_directory_is_accepted(bundle_dir: Path) -> None:
    entries = {f"skill/{k}": v for k, v in _entries(bundle_dir).items()}
    loaded = load_bundle(_zip_with(entries, zipfile.ZIP_DEFLATED))
    assert loaded.manifest.name == "reach_b"


def test_not_a_zip_is_refused(tmp_path: Path) -> None:
    (tmp_path / "b.zip").write_bytes(pickle.dumps("hello"))
    with pytest.raises(ArtifactError, match="not a valid bundle zip"):
        load_bundle(tmp_path / "b.zip")


def _nested(levels: int) -> Any:
    value: Any = 1
    for _ in range(levels):
        value = [value]
    return value


def test_manifest_nested_beyond_the_bound_is_refused(bundle_dir: Path) -> None:
    # Below the manifest's own object: the training_record object, then the lists.
    record = {"deep": _nested(MAX_NESTING_DEPTH - 1)}
    _rewrite_manifest(bundle_dir, lambda m: m.update(training_record=record))
    assert load_bundle(bundle_dir).manifest.training_record == record
    deeper = {"deep": _nested(MAX_NESTING_DEPTH)}
    _rewrite_manifest(bundle_dir, lambda m: m.update(training_record=deeper))
    with pytest.raises(ArtifactError, match=rf"manifest\.json nests {MAX_NESTING_DEPTH + 1} "):
        load_bundle(bundle_dir)
    text = (bundle_dir / "manifest.json").read_text().rstrip()[:-1]  # the object's own "}"
    (bundle_dir / "manifest.json").write_text(text + ', "x": ' + "[" * 5000 + "]" * 5000 + "}")
    with pytest.raises(ArtifactError, match="nests 5000 levels deep"):
        verify_bundle(bundle_dir)
    (bundle_dir / "manifest.json").write_text("[" * 100_000)
    with pytest.raises(ArtifactError, match="nests 99999 levels deep"):
        verify_bundle(bundle_dir)


def test_metrics_nested_beyond_the_bound_is_refused(bundle_dir: Path) -> None:
    (bundle_dir / "metrics.json").write_text('{"m": ' + "[" * 5000 + "]" * 5000 + "}")
    _redeclare(bundle_dir, "metrics.json")
    with pytest.raises(ArtifactError, match=r"metrics\.json nests 5000 levels deep"):
        load_bundle(bundle_dir)


def test_safetensors_header_nested_beyond_the_bound_is_refused(bundle_dir: Path) -> None:
    header = ('{"__metadata__": {"x": ' + "[" * 5000 + "]" * 5000 + "}}").encode()
    (bundle_dir / "critic.safetensors").write_bytes(len(header).to_bytes(8, "little") + header)
    _redeclare(bundle_dir, "critic.safetensors")
    with pytest.raises(ArtifactError, match=r"header of critic\.safetensors nests 5001 levels"):
        verify_bundle(bundle_dir)


def _zip_with_modes(entries: dict[str, bytes], modes: dict[str, int]) -> bytes:
    """A zip of ``entries``, the Unix mode of some recorded in their external attributes."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for name, data in entries.items():
            info = zipfile.ZipInfo(name)
            info.create_system = 3
            info.external_attr = modes.get(name, stat.S_IFREG | 0o644) << 16
            zf.writestr(info, data)
    return buf.getvalue()


@pytest.mark.parametrize("name", ["metrics.json", "critic.safetensors", "manifest.json"])
def test_zip_entry_marked_as_symlink_is_refused(bundle_dir: Path, name: str) -> None:
    entries = _entries(bundle_dir)
    assert load_bundle(_zip_with_modes(entries, {})).manifest.name == "reach_b"
    link = _zip_with_modes(entries, {name: stat.S_IFLNK | 0o777})
    with pytest.raises(ArtifactError, match=f"zip entry '{name}' is a symbolic link"):
        verify_bundle(link)


def test_zip_entry_marked_as_a_link_outside_the_bundle_is_refused(bundle_dir: Path) -> None:
    entries = {**_entries(bundle_dir), "replay.link": b"../../etc/passwd"}
    with pytest.raises(ArtifactError, match="is a symbolic link"):
        verify_bundle(_zip_with_modes(entries, {"replay.link": stat.S_IFLNK | 0o777}))


@pytest.mark.parametrize("mode", [stat.S_IFIFO, stat.S_IFCHR, stat.S_IFBLK, stat.S_IFDIR])
def test_zip_entry_marked_as_a_special_file_is_refused(bundle_dir: Path, mode: int) -> None:
    entries = _entries(bundle_dir)
    with pytest.raises(ArtifactError, match="is not a regular file"):
        verify_bundle(_zip_with_modes(entries, {"metrics.json": mode | 0o644}))


def test_directory_entries_may_carry_a_directory_mode(bundle_dir: Path) -> None:
    entries = {"skill/": b"", **{f"skill/{k}": v for k, v in _entries(bundle_dir).items()}}
    zipped = _zip_with_modes(entries, {"skill/": stat.S_IFDIR | 0o755})
    assert load_bundle(zipped).manifest.name == "reach_b"
