"""The recipes' ``--stage table`` rebuilds the committed reports from the committed records (``multifinger report``)."""

import json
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
    """A copy of results/paper-reproduction and results/multiagent-ablation without their reports."""
    for name in ("paper-reproduction", "multiagent-ablation"):
        shutil.copytree(ROOT / "results" / name, tmp_path / name, ignore=shutil.ignore_patterns("report"))
    return tmp_path


def _rows(path: Path) -> dict:
    return {r["name"]: r for r in json.loads(path.read_text())["rows"]}


def test_sac_report_from_committed_records(results, capsys):
    reproduce_paper.main(["--stage", "table", "--results", str(results / "paper-reproduction"), "--runs", str(results / "no-runs")])
    new = results / "paper-reproduction" / "report"
    assert (new / "table.json").read_text() == (ROOT / "results" / "paper-reproduction" / "report" / "table.json").read_text()
    rows = _rows(new / "table.json")
    assert rows["baseline"]["success"] == 0.33 and rows["baseline"]["ci95"] == [0.276, 0.386]
    sac = rows["sac_paper"]
    assert sac["seeds"] == [0, 1, 2] and sac["episodes"] == 1500 and sac["paired_episodes"] == 1500
    assert "-27.1 [-32.1, -22.1]" in (new / "report.md").read_text()  # SAC − baseline, paired
    assert not (results / "no-runs").exists()  # nothing was read from or written to a runs folder


def test_multiagent_report_from_committed_records(results, capsys):
    ablate_multiagent.main(["--stage", "table", "--results", str(results / "multiagent-ablation"),
                            "--sac-results", str(results / "paper-reproduction"), "--runs", str(results / "no-runs")])
    new = results / "multiagent-ablation" / "report"
    assert (new / "table.json").read_text() == (ROOT / "results" / "multiagent-ablation" / "report" / "table.json").read_text()
    rows = _rows(new / "table.json")
    assert json.loads((new / "table.json").read_text())["reference"] == "sac_paper"
    assert rows["masac_shared"]["success"] == pytest.approx(0.062, abs=5e-4)
    assert "+0.3 [-1.1, +1.7]" in (new / "report.md").read_text()  # MASAC shared − SAC
    assert not (results / "no-runs").exists()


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
        for settings, loss in (([], "torchrl"), (["loss=fused"], "fused")):  # --set reaches every variant's run
            cmd = ablate_multiagent.train_cmd(argparse.Namespace(steps=300, set=settings), variant, 1,
                                              tmp_path / variant, False)
            assert Path(cmd[cmd.index("--config") + 1]).parent == ROOT / "configs"
            cfg = build_run_config(cmd[4:])
            assert (cfg.algo, cfg.share_fingers, cfg.seed, cfg.total_steps, cfg.loss) == (algo, share, 1, 300, loss)
    assert not any(tmp_path.iterdir())  # building the configs wrote nothing


def test_a_bad_setting_of_the_ablation_is_refused_in_one_line(capsys):
    for setting, message in (("nope=1", "unknown setting 'nope'"), ("loss=jax", "loss must be 'torchrl' or 'fused'")):
        with pytest.raises(SystemExit) as e:
            ablate_multiagent.main(["--set", setting, "--stage", "table", "--results", "unused"])
        assert e.value.code == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert ": error: " in err[-1] and message in err[-1], err[-1]
