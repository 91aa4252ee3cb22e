"""scripts/failures_per_object.py on hand-made records: counts, overlaps and per-object rows."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))

import failures_per_object as fpo  # noqa: E402


def _rec(obj, ok, reason):
    return {"object_id": obj, "success": ok, "reason": "success" if ok else reason}


def test_report_counts_by_hand(tmp_path):
    recs = {"a": [_rec(0, True, ""), _rec(0, False, "not_lifted"), _rec(10, False, "dropped_before_target")],
            "b": [_rec(0, False, "not_lifted"), _rec(10, True, ""), _rec(20, False, "physics_divergence: x")]}
    text = fpo.report(recs)
    assert "- a: 1 of 3" in text and "- b: 1 of 3" in text  # objects 0, 10, 20 seen; each solves one
    assert "a and b: 0; a only: 1; b only: 1" in text
    assert "| 0 | " in text and "1/2 · not lifted" in text and "0/1 · dropped" in text
    assert "0/1 · physics divergence" in text


def test_bad_arguments_are_named(tmp_path):
    with pytest.raises(SystemExit, match="NAME=FOLDER"):
        fpo.load(["nofolder"])
    with pytest.raises(SystemExit, match="does not exist"):
        fpo.load([f"x={tmp_path / 'missing'}"])


def test_folders_of_one_name_are_pooled_and_new_divergence_reason_is_named(tmp_path):
    import json

    for name, recs in (("s0", [{"object_id": 0, "repeat": 0, "seed": 1, "success": True, "reason": "success"}]),
                       ("s1", [{"object_id": 0, "repeat": 0, "seed": 1, "success": False, "reason": "physics_error"}])):
        (tmp_path / name).mkdir()
        (tmp_path / name / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
    recs = fpo.load([f"sac={tmp_path / 's0'}", f"sac={tmp_path / 's1'}"])
    assert len(recs["sac"]) == 2  # the same episode of two seeds: both kept
    text = fpo.report(recs)
    assert "- sac: 1 of 1" in text and "1/2 · physics divergence" in text
