"""scripts/physics_frontier.py: a point's synergy episode is the evaluator's episode, points resume, bad input is refused."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))

import physics_frontier  # noqa: E402
from agents.evaluation import EvalSpec, evaluate  # noqa: E402
from multifinger.stats import read_records  # noqa: E402


def test_a_point_runs_the_evaluators_episodes_and_resumes(tmp_path, capsys):
    out = tmp_path / "frontier"
    argv = ["--points", "shipped", "--objects", "1", "--lift-objects", "1", "--out", str(out)]
    assert physics_frontier.main(argv) == 0
    point = json.loads((out / "points" / "shipped.json").read_text())
    assert (point["episodes"], point["lift_n"], point["settings"]) == (1, 1, {})
    assert point["episode_real_time_factor_cpu"] > 0 and point["cpu_s_per_episode"] > 0
    # the same episode through the evaluator (object 0, repetition 0, its seed): the same record
    evaluate(EvalSpec(policy="baseline", repeats=1, limit=1), tmp_path / "eval", workers=1, progress=False)
    (record,) = read_records(tmp_path / "eval" / "episodes.jsonl")
    record.pop("transition", None)
    assert point["records"] == [record]
    assert "| shipped | shipped |" in capsys.readouterr().out
    stamp = (out / "points" / "shipped.json").stat().st_mtime_ns
    assert physics_frontier.main(argv) == 0  # a finished point is read, not run again
    assert (out / "points" / "shipped.json").stat().st_mtime_ns == stamp
    assert json.loads((out / "frontier.json").read_text())["points"]["shipped"]["lift_n"] == 1


@pytest.mark.parametrize("argv, message", [
    (["--points", "dt-1/7"], "['dt-1/7'] are not points of the grid"),
    (["--objects", "0"], "--objects must be 1..100 (the test split), got 0"),
    (["--lift-objects", "101"], "--lift-objects must be 1..100 (the test split), got 101"),
])
def test_bad_input_is_one_line_and_exit_2(argv, message, tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        physics_frontier.main([*argv, "--out", str(tmp_path / "f")])
    assert e.value.code == 2
    assert message in capsys.readouterr().err.strip().splitlines()[-1]
    assert not (tmp_path / "f").exists()
