"""scripts/probe_grasp_sensitivity.py: the object is moved by exactly the asked amount, the reference run is the
evaluator's episode, flips and jitter ceilings are counted right, bad arguments are refused."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pybullet as pb
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))

import probe_grasp_sensitivity as probe  # noqa: E402

from multifinger.scene import GraspScene, SceneConfig  # noqa: E402


@pytest.fixture(scope="module")
def scene():
    s = GraspScene(SceneConfig())
    yield s
    s.close()


def _pose(scene):
    pos, orn = pb.getBasePositionAndOrientation(scene.object_body, physicsClientId=scene.client)
    return np.array(pos), orn


@pytest.mark.parametrize("shift_mm", [0.0, 0.1, 1.0])
def test_a_shift_moves_the_object_that_far_along_the_table_and_becomes_the_initial_state(scene, shift_mm):
    scene.reset(10, seed=3)
    before, orn = _pose(scene)
    probe.move_object(scene, "shift_mm", shift_mm, seed=3)
    after, orn_after = _pose(scene)
    assert np.hypot(*(after - before)[:2]) == pytest.approx(1e-3 * shift_mm, abs=1e-12)
    assert after[2] == before[2] and orn_after == pytest.approx(orn, abs=1e-12)  # Bullet renormalises it
    assert np.array_equal(scene.initial_object_state.position_m, after)


def test_a_turn_rotates_the_object_about_the_vertical_by_that_angle(scene):
    scene.reset(10, seed=3)
    before, orn = _pose(scene)
    probe.move_object(scene, "yaw_deg", 0.5, seed=3)
    after, orn_after = _pose(scene)
    assert np.array_equal(after, before)
    rel = pb.getEulerFromQuaternion(pb.multiplyTransforms([0, 0, 0], orn_after, [0, 0, 0], pb.invertTransform([0, 0, 0], orn)[1])[1])
    assert rel[0] == pytest.approx(0.0, abs=1e-6) and rel[1] == pytest.approx(0.0, abs=1e-6)  # float32 inside
    assert rel[2] == pytest.approx(math.radians(0.5), abs=1e-6)


def _rec(obj, rep, ok):
    return {"object_id": obj, "repeat": rep, "seed": 100 * obj + rep, "success": ok, "reason": "success" if ok else "x"}


def test_flips_and_ceilings_are_counted_episode_by_episode():
    ref = [_rec(0, 0, True), _rec(0, 1, False), _rec(1, 0, False), _rec(1, 1, False)]
    a = [_rec(0, 0, False), _rec(0, 1, True), _rec(1, 0, False), _rec(1, 1, False)]  # two flips, same rate
    b = [_rec(0, 0, True), _rec(0, 1, False), _rec(1, 0, True), _rec(1, 1, False)]  # one flip, one more won
    s = probe.analyse({"reference": ref, "shift_mm=1": a, "yaw_deg=0.5": b})
    assert s["reference"] == 0.25 and s["episodes"] == 4 and s["objects"] == 2
    ra, rb = s["runs"]["shift_mm=1"], s["runs"]["yaw_deg=0.5"]
    assert ra["flips"] == 0.5 and ra["success"] == 0.25 and ra["minus_reference"]["mean"] == 0.0
    assert ra["reference_or_this"] == 0.5
    assert rb["flips"] == 0.25 and rb["reference_or_this"] == 0.5 and rb["minus_reference"]["mean"] == 0.25
    assert s["any_run"] == 0.75


@pytest.mark.slow
def test_the_reference_is_the_evaluators_episode_and_a_perturbation_changes_it(tmp_path, capsys):
    from agents.ceiling import variant_spec
    from agents.evaluation import episode_runner, episode_seed, run_episode
    from agents.variants import DEFAULT_GRID

    out = tmp_path / "probe"
    probe.main(["--limit", "1", "--shifts-mm", "1", "--yaws-deg", "--out", str(out)])
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["episodes"] == 1 and list(summary["runs"]) == ["shift_mm=1"]
    assert json.loads((out / "summary.json").read_text()) == summary
    ref = [json.loads(x) for x in (out / "reference" / "episodes.jsonl").read_text().splitlines()]
    moved = [json.loads(x) for x in (out / "shift_mm=1" / "episodes.jsonl").read_text().splitlines()]
    spec = variant_spec({v.name: v for v in DEFAULT_GRID}["F0.4_2s_grasp1"], "test", 1, 1)
    task, policy = episode_runner(spec)
    try:
        rec = run_episode(task, policy, ref[0]["object_id"], 0, episode_seed(spec.base_seed, 0, ref[0]["object_id"]))
    finally:
        task.scene.close()
    rec.pop("duration_s"), rec.pop("transition")
    assert ref[0] == rec
    assert moved[0]["final_object_position_m"] != rec["final_object_position_m"]
    probe.main(["--limit", "1", "--shifts-mm", "1", "--yaws-deg", "--out", str(out)])  # read again, not rerun
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1]) == summary


@pytest.mark.parametrize("argv, named", [(["--limit", "0"], "--limit"), (["--workers", "0"], "--workers"),
                                         (["--shifts-mm", "-1"], "-1"), (["--yaws-deg", "nan"], "nan"),
                                         (["--variant", "nope"], "nope")])
def test_bad_arguments_exit_with_status_2_naming_the_value(argv, named, capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        probe.main(argv + ["--out", str(tmp_path / "o")])
    assert exc.value.code == 2
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert "error:" in last and named in last


def test_an_out_folder_of_other_settings_is_refused(tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    (out / "meta.json").write_text(json.dumps({"variant": "synergy"}))
    with pytest.raises(SystemExit) as exc:
        probe.main(["--out", str(out)])
    assert exc.value.code == 2 and "other settings" in capsys.readouterr().err


COMMITTED = Path(__file__).resolve().parents[1] / "results" / "grasp-ceiling"


SETTINGS_RUNS = sorted(p.relative_to(COMMITTED).as_posix() for p in (COMMITTED / "sensitivity-settings").iterdir())


@pytest.mark.parametrize("run, grid", [("sensitivity-js3", "test-js3"), ("sensitivity-reach6", "test-x5")]
                         + [(run, "test-js3") for run in SETTINGS_RUNS])
def test_the_committed_summaries_are_their_records_on_the_grids_episodes(run, grid):
    """results/grasp-ceiling/sensitivity-*: summary.json is the analysis of the committed records (every run,
    the reference included, on repetition 0 of the grid's episodes of that variant: same objects and seeds)."""
    from multifinger.stats import read_records

    src = COMMITTED / run
    summary = json.loads((src / "summary.json").read_text())
    records = {n: read_records(src / n / "episodes.jsonl") for n in ["reference", *summary["runs"]]}
    assert summary == json.loads((src / "meta.json").read_text()) | probe.analyse(records)
    grid_keys = sorted((r["object_id"], r["seed"]) for r in read_records(
        COMMITTED / grid / "variants" / summary["variant"] / "episodes.jsonl") if r["repeat"] == 0)
    for recs in records.values():
        assert sorted((r["object_id"], r["seed"]) for r in recs) == grid_keys
