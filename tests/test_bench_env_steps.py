"""scripts/bench_env_steps.py: one run in this tree counts every step of its episodes; a bad tree is refused."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))

import bench_env_steps  # noqa: E402
from multifinger.task import TaskConfig  # noqa: E402


def test_one_run_of_this_tree(capsys):
    assert bench_env_steps.main(["--episodes", "1", "--repeats", "1"]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    (tree,) = result["trees"].values()
    assert tree["steps"] == TaskConfig().max_steps  # random actions never end a paper-mode episode early
    assert tree["ratio_cpu"] == tree["ratio_wall"] == 1.0
    assert tree["median_steps_per_cpu_s"] > 0 and tree["median_steps_per_wall_s"] > 0


def test_a_folder_that_is_not_a_checkout_is_refused(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        bench_env_steps.main(["--trees", str(tmp_path)])
    assert e.value.code == 2
    assert "is not a checkout of this project (no envs/__init__.py)" in capsys.readouterr().err.strip().splitlines()[-1]
