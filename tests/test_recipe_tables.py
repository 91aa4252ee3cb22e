"""The recipes' ``--stage table`` rebuilds the committed summaries and tables from the committed records."""

import shutil
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))

import ablate_multiagent  # noqa: E402
import reproduce_paper  # noqa: E402


@pytest.fixture
def results(tmp_path):
    """A copy of results/paper-reproduction and results/multiagent-ablation (the stage rewrites summary.json and table.md in place)."""
    for name in ("paper-reproduction", "multiagent-ablation"):
        shutil.copytree(ROOT / "results" / name, tmp_path / name)
    return tmp_path


def test_sac_table_from_committed_records(results, capsys):
    (results / "paper-reproduction" / "summary.json").unlink()
    (results / "paper-reproduction" / "table.md").unlink()
    reproduce_paper.main(["--stage", "table", "--results", str(results / "paper-reproduction"), "--runs", str(results / "no-runs")])
    for name in ("summary.json", "table.md"):
        assert (results / "paper-reproduction" / name).read_text() == (ROOT / "results" / "paper-reproduction" / name).read_text(), name
    assert not (results / "no-runs").exists()  # nothing was read from or written to a runs folder


def test_multiagent_table_from_committed_records(results, capsys):
    (results / "multiagent-ablation" / "summary.json").unlink()
    (results / "multiagent-ablation" / "table.md").unlink()
    ablate_multiagent.main(["--stage", "table", "--results", str(results / "multiagent-ablation"),
                            "--sac-results", str(results / "paper-reproduction"), "--runs", str(results / "no-runs")])
    for name in ("summary.json", "table.md"):
        assert (results / "multiagent-ablation" / name).read_text() == (ROOT / "results" / "multiagent-ablation" / name).read_text(), name
    assert "-0.8 [-2.3, +0.7]" in (results / "multiagent-ablation" / "table.md").read_text()  # MASAC shared − SAC


def test_the_recipes_train_from_config_files(tmp_path):
    """Both scripts run ``multifinger train --config configs/... --seed S --steps N --out ...``, and that command
    line builds the recipe's config with the seed and budget asked for."""
    import argparse

    from agents.train_cli import build_run_config

    paper = argparse.Namespace(config=str(ROOT / "configs" / "paper-sac.yaml"), steps=500)
    cmd = reproduce_paper.train_cmd(paper, 2, tmp_path / "seed2", resume=False)
    assert cmd[1:4] == ["-m", "agents.cli", "train"] and cmd[cmd.index("--config") + 1] == paper.config
    cfg = build_run_config(cmd[4:])
    assert (cfg.algo, cfg.seed, cfg.total_steps, cfg.progress) == ("sac", 2, 500, False)
    assert "--resume" in reproduce_paper.train_cmd(paper, 2, tmp_path / "seed2", resume=True)
    for variant, (algo, share) in {"masac_unshared": ("masac", False), "isac_shared": ("isac", True)}.items():
        cmd = ablate_multiagent.train_cmd(argparse.Namespace(steps=300), variant, 1, tmp_path / variant, False)
        assert Path(cmd[cmd.index("--config") + 1]).parent == ROOT / "configs"
        cfg = build_run_config(cmd[4:])
        assert (cfg.algo, cfg.share_fingers, cfg.seed, cfg.total_steps) == (algo, share, 1, 300)
    assert not any(tmp_path.iterdir())  # building the configs wrote nothing
