"""scripts/probe_grasp_feedback.py: the cross-validated AUC finds information, finds none in noise, and never lets
a fold see the object it predicts; bad arguments are refused."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))

import probe_grasp_feedback as probe  # noqa: E402


def test_an_informative_reading_gives_a_high_auc_and_noise_about_one_half():
    rng = np.random.default_rng(0)
    y = rng.integers(0, 2, 400)
    groups = np.arange(400) // 2
    noise = rng.normal(size=(400, 5))
    informative = noise.copy()
    informative[:, 0] += 3.0 * y
    assert probe.grouped_cv_auc(informative, y, groups) > 0.9
    assert 0.4 < probe.grouped_cv_auc(noise, y, groups) < 0.6


def test_the_folds_keep_each_objects_episodes_together():
    # the label is a property of the object and the reading only names the object: whoever has seen the object
    # predicts it perfectly, a fit that has not cannot
    rng = np.random.default_rng(1)
    groups = np.repeat(np.arange(60), 4)
    y = rng.integers(0, 2, 60)[groups]
    one_hot = np.eye(60)[groups]
    assert 0.3 < probe.grouped_cv_auc(one_hot, y, groups) < 0.7
    assert probe.grouped_cv_auc(one_hot, y, np.arange(len(y))) > 0.9  # folds that split objects: it leaks


def test_the_logistic_fit_recovers_the_direction_of_the_effect():
    rng = np.random.default_rng(2)
    x = rng.normal(size=(500, 2))
    y = (rng.random(500) < 1 / (1 + np.exp(-(2.0 * x[:, 0] - 1.0 * x[:, 1])))).astype(float)
    w = probe.ridge_logistic(x, y, l2=1e-3)
    assert w[0] == pytest.approx(2.0, abs=0.5) and w[1] == pytest.approx(-1.0, abs=0.4)


@pytest.mark.parametrize("argv, named", [(["--repeats", "0"], "--repeats"), (["--limit", "0"], "--limit"),
                                         (["--variant", "nope"], "nope"),
                                         (["--set", "scene.gripper.joint_speed_radps=-1"], "joint_speed_radps")])
def test_bad_arguments_exit_with_status_2_naming_the_value(argv, named, capsys):
    with pytest.raises(SystemExit) as exc:
        probe.main(argv)
    assert exc.value.code == 2
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert "error:" in last and named in last


def test_readings_are_written_and_analysed_again(tmp_path, capsys):
    out = tmp_path / "readings.json"
    probe.main(["--limit", "2", "--repeats", "1", "--out", str(out)])
    first = capsys.readouterr().out.strip().splitlines()[-1]
    rows = json.loads(out.read_text())["rows"]
    assert len(rows) == 2 and json.loads(first)["episodes"] == 2 and rows[0]["object_id"] != rows[1]["object_id"]
    assert len(rows[0]["closed"]) == len(rows[0]["lifted"]) == 80  # κ and τ of 4 fingers × 10 segments
    assert rows[0]["closed"] != rows[0]["lifted"]
    probe.main(["--readings", str(out)])
    assert capsys.readouterr().out.strip().splitlines()[-1] == first
