"""The learned-grasp-parameters ablation (scripts/ablate_learned.py): every row's settings build a run config,
a row that reads a committed run instead of training it has exactly that run's settings, and the table
rebuilt from the committed records is the committed table."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import pytest

from agents.common import config_from_dict
from agents.train_cli import build_run_config

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))

import ablate_learned as ablate  # noqa: E402
from test_config import _leaves  # noqa: E402  (a nested dict as dotted key → value)

ROWS = [(recipe, name) for recipe, r in ablate.RECIPES.items() for name in r.rows]


def _config(recipe: str, settings, tmp_path: Path):
    sets = [a for s in settings for a in ("--set", s)]
    return build_run_config(["--config", recipe, "--seed", "0", *sets, "--no-progress", "--out", str(tmp_path / "r")])


@pytest.mark.parametrize("recipe, row", ROWS, ids=[f"{r}:{n}" for r, n in ROWS])
def test_every_row_builds_and_changes_the_recipe(recipe, row, tmp_path):
    base = _leaves(_config(recipe, (), tmp_path).to_dict())
    changed = _leaves(_config(recipe, ablate.RECIPES[recipe].rows[row].settings, tmp_path).to_dict())
    assert base != changed  # a row that changed nothing would be the recipe itself


# the earlier runs read the prior data from the ceiling run's own folder, whose small files are the
# committed results/grasp-ceiling/train-split
PRIOR_DATA_MOVED = {"runs/ceiling-train": "results/grasp-ceiling/train-split"}
# the rows of the two-attempt recipe at 3 rad/s: the recipe (seed 0), the five rows trained for its ablation, and the
# two rows that read other committed runs
ABLATED_JS3_ROWS = 1 + 5 + 2
# the rows of the same recipe with finger friction 1.2: the recipe (seed 0), the three rows trained for its ablation,
# and the two that read committed runs (the recipe without prior data, the recipe at friction 0.8)
ABLATED_FRICTION_ROWS = 1 + 3 + 2
COMMITTED = [(r, n) for r, n in ROWS if ablate.RECIPES[r].rows[n].committed is not None]


@pytest.mark.parametrize("recipe, row", COMMITTED, ids=[f"{r}:{n}" for r, n in COMMITTED])
def test_a_committed_row_is_the_run_its_settings_train(recipe, row, tmp_path):
    cfg = _config(recipe, ablate.RECIPES[recipe].rows[row].settings, tmp_path)
    saved = json.loads((ROOT / "results" / ablate.RECIPES[recipe].rows[row].committed / "train_seed0" / "config.json")
                       .read_text())
    built, recorded = _leaves(cfg.to_dict()), _leaves(config_from_dict(type(cfg), saved).to_dict())
    recorded["prior_data"] = PRIOR_DATA_MOVED.get(recorded["prior_data"], recorded["prior_data"])
    differ = {k: (built[k], recorded[k]) for k in built if built[k] != recorded[k] and k != "progress"}
    assert not differ


@pytest.mark.parametrize("recipe, folder, repeats, rows, line", [
    ("episode-rlpd", "ablation", 5, 5,
     "| nothing (the recipe, seed 0) | 36.0 | [30.2, 42.0] | +3.0 [-1.6, +7.6] | | 2,083 |"),
    ("episode-rlpd-centred-eq9", "ablation-centred-eq9", 5, 8,
     "| prior data (online data only, same budget) | 39.0 | [33.4, 44.6] | +6.0 [+1.0, +11.0] | -4.0 [-9.0, +1.0] | 1,428 |"),
    ("episode-rlpd-centred-eq9-retry-js3", "ablation-centred-eq9-retry-js3", 2, ABLATED_JS3_ROWS,
     "| prior data (online data only, same budget) | 60.5 | [53.0, 68.0] | +12.0 [+4.5, +19.0] | -9.5 [-16.0, -3.0] | 1,646 |"),
    ("episode-rlpd-centred-eq9-retry-js3-fric1.2", "ablation-centred-eq9-retry-js3-fric1.2", 2, ABLATED_FRICTION_ROWS,
     "| prior data (online data only, same budget) (seed 0 of episode-online-centred-eq9-retry-js3-fric1.2) | 81.5 | "
     "[75.0, 87.5] | +23.5 [+16.5, +30.5] | +6.0 [+0.5, +11.5] | 1,863 |"),
])
def test_the_committed_table_is_rebuilt_from_the_committed_records(recipe, folder, repeats, rows, line, tmp_path, capsys):
    committed = ROOT / "results" / "learned-grasp-parameters" / folder
    runs = tmp_path / folder
    shutil.copytree(committed, runs)
    (runs / "ablation.json").unlink()
    assert ablate.main(["--recipe", recipe, "--stage", "table", "--runs", str(runs), "--repeats", str(repeats)]) == 0
    new, old = (json.loads((d / "ablation.json").read_text()) for d in (runs, committed))
    key = lambda r: (r["row"], r["episodes"], round(r["success"], 6), round(r["diff_vs_synergy"]["mean"], 6))
    assert sorted(key(r) for r in new["rows"]) == sorted(key(r) for r in old["rows"])
    assert len(new["rows"]) == rows
    assert line in capsys.readouterr().out


def test_bad_rows_and_repeats_are_refused_in_one_line(capsys):
    cases = {("--rows", "no-such-row"): "['no-such-row'] are not rows of episode-rlpd-centred-eq9",
             ("--recipe", "episode-rlpd", "--rows", "success-reward"): "['success-reward'] are not rows of episode-rlpd",
             ("--repeats", "0"): "--repeats must be 1..5 (the protocol's repetitions), got 0"}
    for argv, message in cases.items():
        with pytest.raises(SystemExit) as e:
            ablate.main([*argv, "--stage", "table"])
        assert e.value.code == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert ": error: " in err[-1] and message in err[-1], err[-1]  # argparse: "PROG: error: ..."
