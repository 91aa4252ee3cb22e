"""Train and test object sets drawn from PyBullet's ``random_urdfs``, scaled for the soft gripper.

Source objects
    ``pybullet_data/random_urdfs/NNN/NNN.urdf`` (NNN = 000..999) ship with the pybullet wheel: procedurally
    generated, convex-decomposed meshes, each 0.1 kg, mesh scale 0.015, lateral friction 1.0. At the stock
    scale their largest extent has a median of about 0.13 m, too large for our hand (a 6 cm cube palm with
    four 10 cm soft fingers at its lower vertices, enclosing diameter about 8.5 cm), so every object is
    loaded with a per-object ``globalScaling``.

Split rule (see :class:`SplitRule` for the numbers)
    * test = the 100 folders whose number ends in 0 (000, 010, ..., 990), the convention of PyBullet's own
      Kuka diverse-object grasping env (Quillen et al. 2018, the paper's ref. [4]). Test objects are never
      pruned, so the test set is always exactly those 100 ids; a broken test object is an error.
    * train = the first 100 ids, in ascending order, among the other 900 that pass the pruning rule:
      not broken (missing/empty files, load failure, degenerate geometry) and a scaled smallest extent of
      at least 1.5 cm (flatter objects cannot be pinched by the fingers).
    * scale: s = clip(0.6, 0.04/L, 0.08/L), L the object's largest stock extent, so the scaled largest
      extent lies in [4, 8] cm: at least 4 cm so the 10 cm fingers close on something larger than a
      fingertip, at most 8 cm so the object fits under the 6 cm palm inside the ~8.5 cm finger circle.

Extents
    Extents are read with ``getAABB`` on the object loaded at the identity orientation (union over links),
    each object in its own DIRECT client. PyBullet's AABB of a convex mesh is the mesh's vertex box grown
    by a constant 3 mm per side (collision margin plus contact threshold; it does not scale with
    ``globalScaling``; the contact surface itself lies ~1 mm outside the hull). So that the bounds above
    hold for the extents as loaded and recorded, the margin m is measured per object by loading it at two
    scales, L is taken as the margin-free (mesh) extent and the rule is applied as
    s = clip(0.6, (0.04 - m)/L, (0.08 - m)/L); with m = 0 this is exactly the formula above.

The result is shipped in ``multifinger/data/object_splits.json``; regenerate it with
``python scripts/compute_splits.py``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import re
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np
import pybullet
import pybullet_data

from multifinger.atomic import atomic_write_json

__all__ = [
    "DATA_FILE",
    "OBJECT_LATERAL_FRICTION",
    "OBJECT_MASS_KG",
    "ObjectEntry",
    "REGENERATE_COMMAND",
    "SPLIT_NAMES",
    "SplitRule",
    "compute_splits",
    "get_entry",
    "load_object",
    "load_split",
    "measure_object",
    "object_urdf_path",
    "write_splits",
]

DATA_FILE: Path = Path(__file__).resolve().parent / "data" / "object_splits.json"
REGENERATE_COMMAND = "python scripts/compute_splits.py"
SPLIT_NAMES: tuple[str, ...] = ("train", "test")
FORMAT_VERSION = 1

OBJECT_MASS_KG = 0.1  # as in every random_urdfs file
OBJECT_LATERAL_FRICTION = 1.0  # as in every random_urdfs file

# Second scale at which each object is loaded to separate the mesh extent from PyBullet's constant AABB margin.
_PROBE_SCALE = 0.5
# A mesh extent below this (after removing the margin) means the geometry is degenerate.
_DEGENERATE_EXTENT_M = 1e-5
# Slack allowed when checking the measured, scaled largest extent against the bounds.
_BOUND_SLACK_M = 1e-6
_EXTENT_DECIMALS = 9


def object_urdf_path(object_id: int) -> str:
    """Absolute path of ``random_urdfs/NNN/NNN.urdf`` inside the installed pybullet_data."""
    return os.path.join(pybullet_data.getDataPath(), "random_urdfs", f"{object_id:03d}", f"{object_id:03d}.urdf")


@dataclass(frozen=True)
class ObjectEntry:
    """One object of a split: its id, split name, globalScaling and scaled AABB extents (m, sorted descending)."""

    object_id: int
    split: str
    scale: float
    extents_m: tuple[float, float, float]

    @property
    def urdf_path(self) -> str:
        """Absolute path of this object's URDF in the installed pybullet_data."""
        return object_urdf_path(self.object_id)


@dataclass(frozen=True)
class SplitRule:
    """The rule that defines the object splits; all lengths in metres.

    * test ids: the ``n_test`` ids ``i`` in ``0..n_objects-1`` with ``i % test_id_modulus == 0`` (PyBullet's
      Kuka diverse-object env convention, Quillen et al. 2018); never pruned.
    * train ids: the first ``n_train`` other ids, ascending, that are not broken and whose scaled smallest
      extent is at least ``min_train_smallest_extent_m`` (too flat to be pinched otherwise).
    * scale s = clip(``nominal_scale``, lo/L, hi/L), lo/hi = ``min/max_largest_extent_m``, L = largest stock
      extent (margin-corrected, see the module docstring): the 10 cm fingers need at least 4 cm to close
      on, and at most 8 cm fits under the 6 cm palm inside the ~8.5 cm finger circle.
    """

    n_objects: int = 1000
    test_id_modulus: int = 10
    n_test: int = 100
    n_train: int = 100
    nominal_scale: float = 0.6
    min_largest_extent_m: float = 0.04
    max_largest_extent_m: float = 0.08
    min_train_smallest_extent_m: float = 0.015

    def is_test_id(self, object_id: int) -> bool:
        """Whether ``object_id`` belongs to the test split by number (ends in 0 for the default rule)."""
        return object_id % self.test_id_modulus == 0


def _regenerate_hint() -> str:
    return f"regenerate it with `{REGENERATE_COMMAND}` from the repository root"


def _mesh_files(urdf_path: str) -> list[str]:
    """Mesh files referenced by a URDF, resolved relative to its folder."""
    with open(urdf_path, encoding="utf-8") as f:
        text = f.read()
    folder = os.path.dirname(urdf_path)
    return [os.path.join(folder, name) for name in sorted(set(re.findall(r'filename="([^"]+)"', text)))]


def _count_nonfinite_vertices(obj_path: str) -> tuple[int, int]:
    """(non-finite, total) ``v`` lines of a Wavefront .obj file."""
    bad = total = 0
    with open(obj_path, encoding="utf-8", errors="replace") as f:
        for line in f:
            if line.startswith("v "):
                total += 1
                try:
                    if not all(math.isfinite(float(x)) for x in line.split()[1:4]):
                        bad += 1
                except ValueError:
                    bad += 1
    return bad, total


def _file_problem(object_id: int) -> str | None:
    """A reason string if the object's files are missing, empty or hold no finite vertices; else None."""
    urdf = object_urdf_path(object_id)
    if not os.path.isfile(urdf) or os.path.getsize(urdf) == 0:
        return f"URDF missing or empty: {urdf}"
    meshes = _mesh_files(urdf)
    if not meshes:
        return "URDF references no mesh file"
    for mesh in meshes:
        if not os.path.isfile(mesh) or os.path.getsize(mesh) == 0:
            return f"mesh missing or empty: {os.path.basename(mesh)}"
        if mesh.lower().endswith(".obj"):
            bad, total = _count_nonfinite_vertices(mesh)
            if total == 0:
                return f"mesh {os.path.basename(mesh)} has no vertices"
            if bad:
                return f"mesh {os.path.basename(mesh)} has {bad}/{total} non-finite (NaN) vertices"
    return None


def _aabb_extents(client_id: int, body_id: int) -> np.ndarray:
    """Extents (x, y, z) of the union of the AABBs of all links of a body."""
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    for link in range(-1, pybullet.getNumJoints(body_id, physicsClientId=client_id)):
        a, b = pybullet.getAABB(body_id, link, physicsClientId=client_id)
        lo = np.minimum(lo, a)
        hi = np.maximum(hi, b)
    return hi - lo


def _load_raw(client_id: int, object_id: int, scale: float) -> int:
    return pybullet.loadURDF(
        object_urdf_path(object_id),
        basePosition=(0.0, 0.0, 0.0),
        baseOrientation=(0.0, 0.0, 0.0, 1.0),
        globalScaling=float(scale),
        physicsClientId=client_id,
    )


def measure_object(object_id: int, scale: float = 1.0) -> tuple[float, float, float]:
    """AABB extents (m, sorted descending) of one object loaded at identity pose and ``scale`` in a fresh client."""
    client_id = pybullet.connect(pybullet.DIRECT)
    try:
        ext = _aabb_extents(client_id, _load_raw(client_id, object_id, scale))
    finally:
        pybullet.disconnect(physicsClientId=client_id)
    return tuple(sorted((float(x) for x in ext), reverse=True))


def _evaluate(object_id: int, rule: SplitRule) -> dict:
    """Measure one object and apply the scaling rule; returns a record with 'broken' set to a reason or None."""
    rec: dict = {"object_id": object_id, "broken": _file_problem(object_id)}
    if rec["broken"]:
        return rec
    client_id = pybullet.connect(pybullet.DIRECT)
    try:
        try:
            ext1 = _aabb_extents(client_id, _load_raw(client_id, object_id, 1.0))
            ext_p = _aabb_extents(client_id, _load_raw(client_id, object_id, _PROBE_SCALE))
        except pybullet.error as exc:
            rec["broken"] = f"pybullet could not load the URDF: {exc}"
            return rec
        if not (np.all(np.isfinite(ext1)) and np.all(np.isfinite(ext_p))):
            rec["broken"] = "non-finite AABB"
            return rec
        # AABB extent is affine in the scale: ext(s) = s * mesh + margin.
        mesh = (ext1 - ext_p) / (1.0 - _PROBE_SCALE)
        margin = ext1 - mesh
        if np.any(mesh < _DEGENERATE_EXTENT_M):
            rec["broken"] = f"degenerate collision geometry (mesh extents {np.round(mesh, 6).tolist()} m)"
            return rec
        axis = int(np.argmax(mesh))
        big, m = float(mesh[axis]), float(margin[axis])
        lo = (rule.min_largest_extent_m - m) / big
        hi = (rule.max_largest_extent_m - m) / big
        scale = float(min(max(rule.nominal_scale, lo), hi))
        ext = _aabb_extents(client_id, _load_raw(client_id, object_id, scale))
    finally:
        pybullet.disconnect(physicsClientId=client_id)
    largest = float(ext.max())
    if not (rule.min_largest_extent_m - _BOUND_SLACK_M <= largest <= rule.max_largest_extent_m + _BOUND_SLACK_M):
        raise RuntimeError(
            f"object {object_id:03d}: scaled largest extent {largest:.6f} m at scale {scale:.6f} is outside "
            f"[{rule.min_largest_extent_m}, {rule.max_largest_extent_m}] m; the AABB is not affine in the scale"
        )
    rec.update(
        scale=scale,
        extents_m=tuple(sorted((round(float(x), _EXTENT_DECIMALS) for x in ext), reverse=True)),
        stock_extents_m=tuple(sorted((float(x) for x in ext1), reverse=True)),
        aabb_margin_m=float(margin.mean()),
    )
    return rec


def compute_splits(rule: SplitRule = SplitRule(), ids: Iterable[int] | None = None) -> dict:
    """Measure objects and build the train/test splits (all ``rule.n_objects`` ids, or only ``ids``)."""
    full = ids is None
    id_list = list(range(rule.n_objects)) if full else sorted({int(i) for i in ids})
    for i in id_list:
        if not 0 <= i < rule.n_objects:
            raise ValueError(f"object id {i} is outside 0..{rule.n_objects - 1}")
    test, train, pruned, margins = [], [], [], []
    for object_id in id_list:
        rec = _evaluate(object_id, rule)
        if rec.get("aabb_margin_m") is not None:
            margins.append(rec["aabb_margin_m"])
        if rule.is_test_id(object_id):
            if rec["broken"]:
                raise RuntimeError(
                    f"test object {object_id:03d} ({object_urdf_path(object_id)}) is broken: {rec['broken']}. "
                    "The test split must be exactly the ids ending in 0; fix or reinstall pybullet_data."
                )
            test.append(ObjectEntry(object_id, "test", rec["scale"], rec["extents_m"]))
            continue
        if rec["broken"]:
            pruned.append({"object_id": object_id, "reason": f"broken: {rec['broken']}"})
            continue
        smallest = rec["extents_m"][-1]
        if smallest < rule.min_train_smallest_extent_m:
            pruned.append(
                {
                    "object_id": object_id,
                    "reason": f"too flat: scaled smallest extent {smallest:.4f} m "
                    f"< {rule.min_train_smallest_extent_m} m",
                }
            )
            continue
        if len(train) < rule.n_train:
            train.append(ObjectEntry(object_id, "train", rec["scale"], rec["extents_m"]))
    if full and (len(test) != rule.n_test or len(train) != rule.n_train):
        raise RuntimeError(
            f"expected {rule.n_test} test and {rule.n_train} train objects, got {len(test)} and {len(train)}"
        )
    last_train = train[-1].object_id if train else -1
    for p in pruned:
        p["skipped_for_train"] = p["object_id"] < last_train
    return {
        "format_version": FORMAT_VERSION,
        "rule": dataclasses.asdict(rule),
        "pybullet_version": _pybullet_version(),
        "source": "pybullet_data/random_urdfs/NNN/NNN.urdf",
        "measured_ids": "all" if full else id_list,
        "aabb_margin_m": {"min": min(margins), "max": max(margins)} if margins else None,
        "entries": [_entry_to_json(e) for e in train + test],
        "pruned": pruned,
    }


def _pybullet_version() -> str:
    try:
        return metadata.version("pybullet")
    except metadata.PackageNotFoundError:  # pragma: no cover - non-pip install
        return f"api {pybullet.getAPIVersion()}"


def _entry_to_json(e: ObjectEntry) -> dict:
    return {"object_id": e.object_id, "split": e.split, "scale": e.scale, "extents_m": list(e.extents_m)}


def write_splits(path: str | os.PathLike = DATA_FILE, rule: SplitRule = SplitRule(), data: dict | None = None) -> dict:
    """Compute the splits (unless ``data`` is given) and write them to ``path`` as JSON, atomically."""
    data = compute_splits(rule) if data is None else data
    atomic_write_json(path, data, indent=1)
    return data


_cache: dict[tuple, dict[str, list[ObjectEntry]]] = {}


def _read_data() -> dict[str, list[ObjectEntry]]:
    """Parse and validate the data file (cached per path and modification time)."""
    path = Path(DATA_FILE)
    try:
        st = path.stat()
    except FileNotFoundError:
        raise FileNotFoundError(f"object split file {path} is missing; {_regenerate_hint()}") from None
    key = (str(path), st.st_mtime_ns, st.st_size)
    if key in _cache:
        return _cache[key]
    try:
        with open(path, encoding="utf-8") as f:
            raw = json.load(f)
        splits: dict[str, list[ObjectEntry]] = {name: [] for name in SPLIT_NAMES}
        for item in raw["entries"]:
            ext = tuple(float(x) for x in item["extents_m"])
            entry = ObjectEntry(int(item["object_id"]), str(item["split"]), float(item["scale"]), ext)
            if entry.split not in splits or len(ext) != 3:
                raise ValueError(f"bad entry {item!r}")
            splits[entry.split].append(entry)
        if any(not entries for entries in splits.values()):
            raise ValueError("a split is empty")
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"object split file {path} is corrupt ({exc}); {_regenerate_hint()}") from exc
    _cache.clear()
    _cache[key] = splits
    return splits


def load_split(name: str) -> list[ObjectEntry]:
    """Entries of the named split ("train" or "test"), ascending by id, from the shipped data file."""
    if name not in SPLIT_NAMES:
        raise ValueError(f"unknown object split {name!r}; valid names: {', '.join(map(repr, SPLIT_NAMES))}")
    return list(_read_data()[name])


def get_entry(object_id: int) -> ObjectEntry:
    """The entry of one object id, searched across the train and test splits."""
    splits = _read_data()
    for entries in splits.values():
        for e in entries:
            if e.object_id == object_id:
                return e
    n = sum(len(v) for v in splits.values())
    raise ValueError(
        f"object id {object_id!r} is in no split; expected one of the {n} ids in the "
        f"{'/'.join(SPLIT_NAMES)} splits (see load_split)"
    )


def load_object(
    client_id: int,
    entry: ObjectEntry,
    position_m: Sequence[float] = (0.0, 0.0, 0.0),
    orientation_xyzw: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
) -> int:
    """Load ``entry`` into a PyBullet client with its globalScaling and return the body id."""
    body = pybullet.loadURDF(
        entry.urdf_path,
        basePosition=[float(x) for x in position_m],
        baseOrientation=[float(x) for x in orientation_xyzw],
        globalScaling=float(entry.scale),
        physicsClientId=client_id,
    )
    # Friction as in the file, set explicitly. The mass (0.1 kg) is not rescaled by globalScaling; it is only
    # reset if it ever differs, because changeDynamics(mass=...) also recomputes the inertia and would drop the
    # file's inertia_scaling.
    pybullet.changeDynamics(body, -1, lateralFriction=OBJECT_LATERAL_FRICTION, physicsClientId=client_id)
    if abs(pybullet.getDynamicsInfo(body, -1, physicsClientId=client_id)[0] - OBJECT_MASS_KG) > 1e-9:
        pybullet.changeDynamics(body, -1, mass=OBJECT_MASS_KG, physicsClientId=client_id)
    return body


_VERTEX_CACHE: dict[tuple[int, float], np.ndarray] = {}


def mesh_vertices(entry: ObjectEntry) -> np.ndarray:
    """Collision-mesh vertices (V, 3) of ``entry`` in its body frame, metres, with the entry's scaling."""
    key = (entry.object_id, float(entry.scale))
    if key not in _VERTEX_CACHE:
        with open(entry.urdf_path, encoding="utf-8") as f:
            text = f.read()
        m = re.search(r'<collision>.*?scale="([^"]+)"', text, re.S)
        mesh_scale = np.array([float(x) for x in m.group(1).split()]) if m else np.ones(3)
        verts = []
        for path in _mesh_files(entry.urdf_path):
            with open(path, encoding="utf-8", errors="replace") as fh:
                verts += [[float(x) for x in line.split()[1:4]] for line in fh if line.startswith("v ")]
        v = np.asarray(verts, dtype=float) * mesh_scale * float(entry.scale)
        if v.size == 0 or not np.all(np.isfinite(v)):
            raise ValueError(f"object {entry.object_id}: mesh {entry.urdf_path} has no finite vertices")
        _VERTEX_CACHE[key] = v
    return _VERTEX_CACHE[key]
