"""The shipped actor (``--policy pretrained``) and the critics' choice among candidate actions (``candidates``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from agents.common import CheckpointError
from agents.evaluation import EvalSpec, evaluate
from agents.learned import PRETRAINED_ACTOR, SACPolicy, checkpoint_task_overrides
from agents.registry import make_policy
from agents.sac import load_critics
from multifinger.cli import task_config_from_overrides
from multifinger.config import config_diff

ROOT = Path(__file__).resolve().parents[1]
SEED0_EVAL = ROOT / "results" / "learned-grasp-parameters" / "centred-eq9-retry-js3" / "eval_seed0" / "episodes.jsonl"


def test_pretrained_actor_ships_with_its_model_card():
    assert PRETRAINED_ACTOR.is_file() and PRETRAINED_ACTOR.stat().st_size < 1_000_000
    card = (PRETRAINED_ACTOR.parent / "MODEL_CARD.md").read_text()
    for fact in ("configs/episode-rlpd-centred-eq9-retry-js3.yaml", "seed 0", "400", "train", "3 rad/s"):
        assert fact in card
    policy = make_policy("pretrained")
    assert policy.meta["act_dim"] == 7 and policy.meta["obs_dim"] == 110  # per-episode map, full observation
    overrides = checkpoint_task_overrides(PRETRAINED_ACTOR)
    assert overrides["action_mode"] == "episode" and overrides["episode_action.attempts"] == 2
    assert overrides["scene.gripper.joint_speed_radps"] == 3.0  # the scene the card names


def test_pretrained_takes_the_committed_decisions_of_its_training_run():
    """The shipped file is the actor of the run whose full-protocol records are committed: on each recorded
    observation it takes the recorded action.  (The records themselves are bit-identical only on one kind of
    CPU: the vision pipeline's float32 arctan2 differs in its last bit between SIMD sets, which changes the
    episode from there on — docs/results/reproducibility.md.)"""
    policy = make_policy("pretrained")
    records = [json.loads(line) for line in SEED0_EVAL.read_text().splitlines()[:50]]
    decisions = [d for r in records for d in r["transitions"]]  # one or two attempts per episode
    assert len(records) == 50 and len(decisions) > 50
    for d in decisions:
        obs = np.asarray(d["observation"], np.float32)
        np.testing.assert_allclose(policy.act(obs, np.random.default_rng(0)), d["action"], atol=1e-6)


def test_pretrained_runs_its_training_runs_episode_settings_in_the_evaluator(tmp_path):
    task = task_config_from_overrides(checkpoint_task_overrides(PRETRAINED_ACTOR))
    overrides = config_diff(task, task_config_from_overrides({}))
    spec = EvalSpec(policy="pretrained", split="test", repeats=1, limit=1, task_overrides=overrides)
    evaluate(spec, tmp_path / "eval", workers=1, progress=False)
    (r,) = [json.loads(line) for line in (tmp_path / "eval" / "episodes.jsonl").read_text().splitlines()]
    assert r["agent_steps"] == len(r["transitions"]) in (1, 2)
    assert all(d["layout"] == "full" and len(d["action"]) == 7 for d in r["transitions"])


def test_critics_choice_picks_the_candidate_with_the_highest_mean_q():
    """Actor mean at 0, narrow samples; critics whose mean Q peaks at a* = 0.6 on every axis: the chosen action is
    the candidate nearest a*, which is the grid candidate placed there — not the actor's mean."""
    policy = SACPolicy.__new__(SACPolicy)
    policy.deterministic, policy.candidates = True, 8
    policy.net = lambda obs: (torch.zeros(3), torch.full((3,), 0.01))
    target = torch.full((3,), 0.6)
    policy.critics = [lambda o, a, k=k: -((a - target) ** 2).sum(-1, keepdim=True) + k for k in (0.0, 1.0)]
    policy._grid = [np.full(3, -0.5, np.float32), np.full(3, 0.55, np.float32)]
    a = policy.act(np.zeros(4, np.float32), np.random.default_rng(0))
    np.testing.assert_allclose(a, 0.55)
    policy._grid = []  # without the grid: one of the samples near the mean, never further than the noise allows
    a = policy.act(np.zeros(4, np.float32), np.random.default_rng(0))
    assert np.all(np.abs(a) < 0.05)
    policy.candidates = 0  # the actor's mean
    np.testing.assert_array_equal(policy.act(np.zeros(4, np.float32), np.random.default_rng(0)), np.zeros(3))


def test_candidates_need_critics_and_a_valid_count():
    with pytest.raises(CheckpointError, match="no critics"):
        load_critics(PRETRAINED_ACTOR)
    with pytest.raises(ValueError, match="candidates must be an integer >= 0"):
        SACPolicy(PRETRAINED_ACTOR, candidates=-1)
    with pytest.raises(ValueError, match="deterministic=True"):
        SACPolicy(PRETRAINED_ACTOR, deterministic=False, candidates=4)


def test_an_evaluation_records_the_code_commit(tmp_path):
    import subprocess

    from agents.evaluation import code_commit

    head = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], cwd=ROOT, capture_output=True, text=True)
    if head.returncode != 0:
        pytest.skip("not a git checkout")
    assert code_commit().split("+")[0] == head.stdout.strip()
    evaluate(EvalSpec(policy="random", repeats=1, limit=1, planner="geometric"), tmp_path / "e", progress=False)
    assert json.loads((tmp_path / "e" / "meta.json").read_text())["code_commit"] == code_commit()


def test_the_quickstart_runs_the_baseline_in_the_shipped_policys_scene():
    from agents.cli import quickstart_specs

    specs = quickstart_specs(3)
    shipped = {k: v for k, v in checkpoint_task_overrides(PRETRAINED_ACTOR).items() if k.startswith("scene.")}
    assert specs["baseline"].task_overrides == shipped  # the scene only: the baseline keeps its own action map
    assert {k: v for k, v in specs["pretrained"].task_overrides.items() if k.startswith("scene.")} == shipped
    assert specs["pretrained"].task_overrides["action_mode"] == "episode"
    for s in specs.values():
        assert (s.split, s.repeats, s.limit, s.base_seed) == ("test", 1, 3, 0)  # the same episodes


def _training_checkpoint(path: Path) -> dict:
    """A stand-in for a training run's final.pt: the shipped actor's entries plus critics, optimiser state and a
    replay buffer (random tensors) that the export must leave out."""
    data = torch.load(PRETRAINED_ACTOR, map_location="cpu", weights_only=True)
    g = torch.Generator().manual_seed(0)
    full = {**data, "format": 2, "wall_s": 1.0, "loss": {"critics.0.weight": torch.randn(10, 64, 256, generator=g)},
            "optim": {"actor": {"state": {0: {"exp_avg": torch.randn(256, 110, generator=g)}}}},
            "buffer": {"transitions": {"observation": torch.randn(400, 110, generator=g)}}}
    torch.save(full, path)
    return data


def test_export_actor_writes_the_run_and_its_actor_only_and_acts_alike(tmp_path, capsys):
    from agents.cli import main

    data = _training_checkpoint(tmp_path / "final.pt")
    assert main(["export-actor", str(tmp_path / "final.pt"), "--out", str(tmp_path / "actor.pt")]) == 0
    assert "actor.pt" in capsys.readouterr().out
    got = torch.load(tmp_path / "actor.pt", map_location="cpu", weights_only=True)
    assert set(got) == {"kind", "meta", "config", "actor", "step", "episode"}
    # the same entries as the shipped file, which was cut from its run's final.pt the same way
    assert abs((tmp_path / "actor.pt").stat().st_size - PRETRAINED_ACTOR.stat().st_size) < 4096
    for k, v in data["actor"].items():
        assert torch.equal(got["actor"][k], v), k
    a = make_policy("sac", checkpoint=str(tmp_path / "actor.pt"))
    b = make_policy("pretrained")
    for obs in np.random.default_rng(1).normal(size=(5, 110)).astype(np.float32):
        np.testing.assert_array_equal(a.act(obs, np.random.default_rng(0)), b.act(obs, np.random.default_rng(0)))


def test_export_actor_keeps_a_team_checkpoints_actors(tmp_path):
    from agents.common import export_actor

    src, dst = tmp_path / "final.pt", tmp_path / "actor.pt"
    torch.save({"kind": "masac", "meta": {"groups": {}}, "config": {}, "step": 3, "episode": 1,
                "actors": {"wrist": {"w": torch.ones(2)}}, "loss": {"q": torch.zeros(2)}, "optim": {}}, src)
    export_actor(src, dst)
    got = torch.load(dst, weights_only=True)
    assert set(got) == {"kind", "meta", "config", "step", "episode", "actors"}
    assert torch.equal(got["actors"]["wrist"]["w"], torch.ones(2))


@pytest.mark.parametrize("case", ["no actor", "itself", "a folder"])
def test_export_actor_refuses_what_is_no_training_run_in_one_line(case, tmp_path, capsys):
    from agents.cli import main

    src = tmp_path / "final.pt"
    if case == "no actor":
        torch.save({"kind": "sac", "meta": {}, "config": {}, "step": 1, "episode": 1}, src)
        out = tmp_path / "actor.pt"
    else:
        _training_checkpoint(src)
        out = src if case == "itself" else tmp_path
    before = src.read_bytes()
    assert main(["export-actor", str(src), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(src if case == "no actor" else out) in err[0], err
    assert src.read_bytes() == before and not (tmp_path / "actor.pt").exists()


# the committed recipes of the finger-friction scene: results folder -> (its recipe file, its runs' folder; seed 0 of
# the online recipe is the "no prior data" row of the recipe's ablation, trained and evaluated there)
FRICTION_RECIPES = {"centred-eq9-retry-js3-fric1.2": ("episode-rlpd-centred-eq9-retry-js3-fric1.2", "retry-js3-fric"),
                    "trainbest-eq9-retry-js3-fric1.2": ("episode-rlpd-trainbest-eq9-retry-js3-fric1.2", "retry-tb"),
                    "online-centred-eq9-retry-js3-fric1.2": ("episode-online-centred-eq9-retry-js3-fric1.2", "retry-online")}
ABLATION_RUN = {("online-centred-eq9-retry-js3-fric1.2", 0): "runs/ablation/fric1.2/no-prior-data"}
LEARNED = ROOT / "results" / "learned-grasp-parameters"
FRICTION_RUNS = [(name, p.name) for name in FRICTION_RECIPES for p in sorted((LEARNED / name).glob("train_seed*"))]


@pytest.mark.parametrize("name, seed_dir", FRICTION_RUNS, ids=[f"{n}:{s}" for n, s in FRICTION_RUNS])
def test_committed_friction_recipe_runs_are_the_recipe_in_its_scene_on_the_grids_episodes(name, seed_dir):
    """results/learned-grasp-parameters/*-js3-fric1.2: each seed trained its recipe's file (its scene's two
    settings, its prior data, its centre, 400 decisions) and was evaluated in that scene on the test grid's
    episodes, so every paired difference of docs/results/finger-friction.md is on identical episodes."""
    import yaml

    from multifinger.stats import episode_key, mean_success, read_records

    recipe_file, runs = FRICTION_RECIPES[name]
    folder = LEARNED / name
    seed = int(seed_dir.removeprefix("train_seed"))
    recipe = yaml.safe_load((ROOT / "configs" / f"{recipe_file}.yaml").read_text())
    config = json.loads((folder / seed_dir / "config.json").read_text())
    assert config["seed"] == seed and config["total_steps"] == recipe["total_steps"] == 400
    assert config["prior_data"] == recipe["prior_data"] in ("results/grasp-ceiling/train-retry-js3-fric1.2", None)
    assert config["task"]["scene"]["gripper"]["lateral_friction"] == 1.2
    assert config["task"]["scene"]["gripper"]["joint_speed_radps"] == 3.0
    assert config["task"]["episode_action"]["attempts"] == 2
    centre = recipe["task"]["episode_action"]["centre_commands_rad"]
    assert config["task"]["episode_action"]["centre_commands_rad"] == centre
    ev = folder / f"eval_seed{seed}"
    spec = json.loads((ev / "meta.json").read_text())["spec"]
    run = ABLATION_RUN.get((name, seed), f"runs/{runs}/seed{seed}")
    assert spec["policy_kwargs"]["checkpoint"].endswith(f"{run}/final.pt")
    assert spec["task_overrides"]["scene.gripper.lateral_friction"] == 1.2
    records = read_records(ev / "episodes.jsonl")
    grid = read_records(ROOT / "results" / "grasp-ceiling" / "test-js3-fric1.2" / "variants" / "synergy" / "episodes.jsonl")
    assert sorted(map(episode_key, records)) == sorted(map(episode_key, grid)) and len(records) == 500
    assert json.loads((ev / "summary.json").read_text())["mean_success"] == mean_success(records)
