"""Tests for the train/test object sets (multifinger.objects and the shipped object_splits.json)."""

from __future__ import annotations

import json

import numpy as np
import pybullet
import pytest

from multifinger import objects
from multifinger.objects import ObjectEntry, SplitRule

TOL_M = 1e-6


@pytest.fixture(scope="module")
def splits() -> dict[str, list[ObjectEntry]]:
    return {name: objects.load_split(name) for name in ("train", "test")}


def test_data_file_is_small() -> None:
    assert objects.DATA_FILE.stat().st_size < 100 * 1024


@pytest.mark.parametrize("name", ["train", "test"])
def test_split_has_100_unique_entries(splits, name: str) -> None:
    entries = splits[name]
    ids = [e.object_id for e in entries]
    assert len(entries) == 100
    assert len(set(ids)) == 100
    assert ids == sorted(ids)
    assert all(e.split == name for e in entries)
    assert all(isinstance(e, ObjectEntry) for e in entries)


def test_test_ids_are_the_multiples_of_ten(splits) -> None:
    assert {e.object_id for e in splits["test"]} == set(range(0, 1000, 10))


def test_train_is_disjoint_and_has_no_multiple_of_ten(splits) -> None:
    train_ids = {e.object_id for e in splits["train"]}
    assert not train_ids & {e.object_id for e in splits["test"]}
    assert all(i % 10 != 0 for i in train_ids)
    assert all(0 <= i < 1000 for i in train_ids)


def test_train_ids_are_the_first_passing_ids(splits) -> None:
    data = json.loads(objects.DATA_FILE.read_text())
    pruned = {p["object_id"] for p in data["pruned"]}
    train_ids = [e.object_id for e in splits["train"]]
    expected = [i for i in range(train_ids[-1] + 1) if i % 10 and i not in pruned]
    assert train_ids == expected


@pytest.mark.parametrize("name", ["train", "test"])
def test_extents_and_scales(splits, name: str) -> None:
    rule = SplitRule()
    for e in splits[name]:
        assert len(e.extents_m) == 3
        assert list(e.extents_m) == sorted(e.extents_m, reverse=True)
        assert rule.min_largest_extent_m - TOL_M <= e.extents_m[0] <= rule.max_largest_extent_m + TOL_M, e
        assert e.extents_m[2] > 0
        assert 0 < e.scale
        if name == "train":
            assert e.extents_m[2] >= rule.min_train_smallest_extent_m, e


def test_scale_is_nominal_unless_clipped(splits) -> None:
    rule = SplitRule()
    for e in splits["train"] + splits["test"]:
        at_bound = min(abs(e.extents_m[0] - rule.max_largest_extent_m), abs(e.extents_m[0] - rule.min_largest_extent_m))
        assert e.scale == pytest.approx(rule.nominal_scale, abs=1e-12) or at_bound < TOL_M, e


def _independent_extents(urdf: str, scale: float) -> np.ndarray:
    """Re-measure with plain pybullet calls in a fresh client (not through multifinger.objects)."""
    cid = pybullet.connect(pybullet.DIRECT)
    try:
        body = pybullet.loadURDF(urdf, [0, 0, 0], [0, 0, 0, 1], globalScaling=scale, physicsClientId=cid)
        lo, hi = pybullet.getAABB(body, -1, physicsClientId=cid)
        mass = pybullet.getDynamicsInfo(body, -1, physicsClientId=cid)[0]
        assert mass == pytest.approx(0.1)
    finally:
        pybullet.disconnect(physicsClientId=cid)
    return np.sort(np.subtract(hi, lo))[::-1]


@pytest.mark.parametrize("object_id", [0, 350, 990, 1, 6, 111])
def test_recorded_extents_match_a_fresh_measurement(object_id: int) -> None:
    e = objects.get_entry(object_id)
    assert e.urdf_path.endswith(f"random_urdfs/{object_id:03d}/{object_id:03d}.urdf")
    measured = _independent_extents(e.urdf_path, e.scale)
    np.testing.assert_allclose(measured, e.extents_m, atol=1e-3)


def test_load_object_sets_scale_friction_and_mass() -> None:
    e = objects.get_entry(10)
    cid = pybullet.connect(pybullet.DIRECT)
    try:
        body = objects.load_object(cid, e, (0.1, -0.2, 0.3), (0, 0, 0, 1))
        pos, _ = pybullet.getBasePositionAndOrientation(body, physicsClientId=cid)
        np.testing.assert_allclose(pos, (0.1, -0.2, 0.3), atol=1e-9)
        mass, friction = pybullet.getDynamicsInfo(body, -1, physicsClientId=cid)[:2]
        assert mass == pytest.approx(objects.OBJECT_MASS_KG)
        assert friction == pytest.approx(objects.OBJECT_LATERAL_FRICTION)
        lo, hi = pybullet.getAABB(body, -1, physicsClientId=cid)
        np.testing.assert_allclose(np.sort(np.subtract(hi, lo))[::-1], e.extents_m, atol=1e-6)
    finally:
        pybullet.disconnect(physicsClientId=cid)


def test_unknown_split_names_the_value() -> None:
    with pytest.raises(ValueError, match=r"'validation'.*'train'.*'test'"):
        objects.load_split("validation")


@pytest.mark.parametrize("bad_id", [20 + 1000, 168, -1])
def test_unknown_id_names_the_value(bad_id: int) -> None:
    with pytest.raises(ValueError, match=rf"{bad_id}.*200 ids in the train/test splits"):
        objects.get_entry(bad_id)


def test_corrupt_data_file(tmp_path, monkeypatch) -> None:
    bad = tmp_path / "object_splits.json"
    bad.write_text("{not json")
    monkeypatch.setattr(objects, "DATA_FILE", bad)
    with pytest.raises(ValueError, match=r"corrupt.*compute_splits\.py") as info:
        objects.load_split("train")
    assert str(bad) in str(info.value)
    bad.write_text(json.dumps({"entries": [{"object_id": 1}]}))
    with pytest.raises(ValueError, match="corrupt"):
        objects.get_entry(1)


def test_missing_data_file(tmp_path, monkeypatch) -> None:
    missing = tmp_path / "nope.json"
    monkeypatch.setattr(objects, "DATA_FILE", missing)
    with pytest.raises(FileNotFoundError, match=r"nope\.json.*compute_splits\.py"):
        objects.load_split("test")


def test_recompute_subset_matches_shipped_file() -> None:
    ids = [0, 1, 2, 6, 10, 350, 111]
    data = objects.compute_splits(SplitRule(), ids=ids)
    got = {e["object_id"]: e for e in data["entries"]}
    assert sorted(got) == sorted(ids)
    for object_id, e in got.items():
        shipped = objects.get_entry(object_id)
        assert e["split"] == shipped.split
        assert e["scale"] == pytest.approx(shipped.scale, rel=1e-12)
        np.testing.assert_allclose(e["extents_m"], shipped.extents_m, atol=1e-9)


def test_broken_and_flat_objects_are_pruned_from_train() -> None:
    data = objects.compute_splits(SplitRule(), ids=[168, 824, 3])
    assert [e["object_id"] for e in data["entries"]] == [3]
    reasons = {p["object_id"]: p["reason"] for p in data["pruned"]}
    assert "broken" in reasons[168] and "NaN" in reasons[168]
    assert "too flat" in reasons[824]


def test_broken_test_object_raises() -> None:
    rule = SplitRule(test_id_modulus=8)  # makes 168 a "test" id
    with pytest.raises(RuntimeError, match="test object 168.*broken"):
        objects.compute_splits(rule, ids=[168])


def test_write_splits_is_atomic_and_round_trips(tmp_path, monkeypatch) -> None:
    data = objects.compute_splits(SplitRule(), ids=[1, 10])
    out = tmp_path / "sub" / "splits.json"
    objects.write_splits(out, data=data)
    assert [p.name for p in out.parent.iterdir()] == ["splits.json"]  # no temp file left behind
    monkeypatch.setattr(objects, "DATA_FILE", out)
    (test_entry,) = objects.load_split("test")
    (raw,) = [e for e in data["entries"] if e["object_id"] == 10]
    assert test_entry == ObjectEntry(10, "test", raw["scale"], tuple(raw["extents_m"]))
    assert [e.object_id for e in objects.load_split("train")] == [1]
