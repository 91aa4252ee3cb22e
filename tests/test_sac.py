"""SAC trainer: a short run on the real env, exact resume, clear checkpoint errors, evaluator loading."""

import dataclasses
import math

import numpy as np
import pytest
import torch

from agents.common import CheckpointError, load_checkpoint, mlp, save_checkpoint
from agents.sac import CHECKPOINT_NAME, FINAL_NAME, SACConfig, train
from multifinger.reward import RewardConfig
from multifinger.task import TaskConfig

IDS = [0, 10, 20]
CFG = SACConfig(total_steps=300, task=TaskConfig(planner="geometric"), checkpoint_every=100, progress=False)


@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("sac_full")
    summary = train(CFG, out, object_ids=IDS)
    return out, summary


def _read_csv(path):
    import csv

    with open(path) as fh:
        return list(csv.DictReader(fh))


def test_short_run_losses_finite(full_run):
    out, summary = full_run
    assert summary["steps"] == 300 and summary["episodes"] == 6
    rows = _read_csv(out / "train.csv")
    assert [int(r["step"]) for r in rows] == [50, 100, 150, 200, 250, 300]
    for r in rows[2:]:  # updates start at step 100
        for k in ("actor_loss", "qvalue_loss", "alpha_loss", "alpha", "entropy", "episode_reward"):
            assert math.isfinite(float(r[k])), (k, r)
    assert float(rows[-1]["alpha"]) < 0.1  # learned from alpha_init = 0.1
    assert any((out / "tb").iterdir())


def test_resume_is_exact_and_continues_step_count(full_run, tmp_path):
    out_full, _ = full_run
    short = dataclasses.replace(CFG, total_steps=150)
    train(short, tmp_path, object_ids=IDS)
    mid = load_checkpoint(tmp_path / CHECKPOINT_NAME)
    assert mid["step"] == 150 and mid["episode"] == 3 and mid["buffer"] is not None
    s = train(CFG, tmp_path, resume=True, object_ids=IDS)
    assert s["steps"] == 300
    a = load_checkpoint(out_full / FINAL_NAME)
    b = load_checkpoint(tmp_path / FINAL_NAME)
    assert a["step"] == b["step"] == 300
    for k in a["loss"]:  # actor, critics, target critics, log alpha
        assert torch.equal(a["loss"][k], b["loss"][k]), k
    ra, rb = _read_csv(out_full / "train.csv"), _read_csv(tmp_path / "train.csv")
    assert [r["episode_reward"] for r in ra] == [r["episode_reward"] for r in rb]


def test_resume_missing_checkpoint_raises(tmp_path):
    with pytest.raises(CheckpointError, match="does not exist"):
        train(CFG, tmp_path / "nothing", resume=True, object_ids=IDS)


def test_resume_incompatible_checkpoint_raises(full_run, tmp_path):
    out_full, _ = full_run
    other = dataclasses.replace(CFG, hidden=(32, 32), total_steps=400)
    with pytest.raises(CheckpointError, match="hidden"):
        train(other, tmp_path, resume=str(out_full / CHECKPOINT_NAME), object_ids=IDS)
    lr = dataclasses.replace(CFG, lr=1e-3, total_steps=400)
    with pytest.raises(CheckpointError, match="lr"):
        train(lr, tmp_path, resume=str(out_full / CHECKPOINT_NAME), object_ids=IDS)


def test_fresh_run_refuses_existing_checkpoint(full_run):
    out_full, _ = full_run
    with pytest.raises(CheckpointError, match="resume"):
        train(CFG, out_full, object_ids=IDS)


def test_unreadable_and_foreign_checkpoints(tmp_path):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="could not be read"):
        load_checkpoint(bad)
    save_checkpoint(tmp_path / "x.pt", {"kind": "masac", "meta": {}})
    with pytest.raises(CheckpointError, match="expected 'sac'"):
        load_checkpoint(tmp_path / "x.pt", kind="sac")


def test_checkpoint_save_is_atomic(tmp_path):
    p = tmp_path / "c.pt"
    save_checkpoint(p, {"kind": "sac", "v": 1})
    save_checkpoint(p, {"kind": "sac", "v": 2})
    assert load_checkpoint(p)["v"] == 2
    assert [q.name for q in tmp_path.iterdir()] == ["c.pt"]  # no temp files left


def test_mlp_layer_norm_layout():
    net = mlp(103, 12, (64, 64), layer_norm=True)
    kinds = [type(m).__name__ for m in net]
    assert kinds == ["Linear", "LayerNorm", "ReLU", "Linear", "LayerNorm", "ReLU", "Linear"]


def test_learned_policy_runs_in_evaluator(full_run, tmp_path):
    from agents.evaluation import EvalSpec, evaluate
    from agents.registry import make_policy, policy_names

    out_full, _ = full_run
    assert {"sac", "masac", "isac"} <= set(policy_names())
    pol = make_policy("sac", checkpoint=str(out_full / FINAL_NAME))
    a = pol.act(np.zeros(103, np.float32), np.random.default_rng(0))
    assert a.shape == (6,) and np.all(np.abs(a) <= 1)
    spec = EvalSpec(policy="sac", split="test", repeats=1, limit=1, planner="geometric",
                    policy_kwargs={"checkpoint": str(out_full / FINAL_NAME)})
    s = evaluate(spec, tmp_path / "eval", workers=1, progress=False)
    assert s["episodes"] == 1 and 0.0 <= s["mean_success"] <= 1.0
    with pytest.raises(CheckpointError, match="does not exist"):
        make_policy("sac", checkpoint=str(tmp_path / "missing.pt"))


def test_open_choice_options_round_trip(tmp_path):
    from agents.learned import checkpoint_task_overrides
    from agents.registry import make_policy

    cfg = dataclasses.replace(CFG, total_steps=150, kt_scale=0.01, reward_scale=0.1,
                              task=dataclasses.replace(CFG.task, reward=RewardConfig(w2=10.0), action_duration_s=0.2,
                                                       phi_residual_rad=0.15))
    train(cfg, tmp_path, object_ids=IDS)
    pol = make_policy("sac", checkpoint=str(tmp_path / FINAL_NAME))
    assert pol.meta["kt_scale"] == 0.01
    # the run's episode settings (φ as a residual, 0.2 s steps) travel into its evaluations; its reward does not
    assert checkpoint_task_overrides(tmp_path / FINAL_NAME) == {"action_duration_s": 0.2, "phi_residual_rad": 0.15}


def test_actor_init_starts_at_zero_mean_with_the_given_sigma():
    import math

    import torch

    from agents.common import actor_body
    from agents.sac import init_actor_output

    body = actor_body(103, 6)
    init_actor_output(body, 6, -1.5)
    loc, scale = body(torch.randn(32, 103) * 50)
    assert torch.all(loc == 0) and torch.allclose(scale, torch.full_like(scale, math.exp(-1.5)))


def test_place_mode_training_logs_every_episode_outcome(tmp_path):
    cfg = dataclasses.replace(CFG, total_steps=150, train_mode="place", checkpoint_every=50,
                              task=dataclasses.replace(CFG.task, success_bonus=2.0, action_mode="residual"))
    train(cfg, tmp_path, object_ids=IDS)
    rows = _read_csv(tmp_path / "train.csv")
    assert rows and all(r["success"] in ("True", "False") for r in rows)
    assert [int(r["episode_length"]) for r in rows] == [50, 50, 50]  # place mode: never cut short by a lift


def test_success_bonus_needs_test_mode_training():
    with pytest.raises(ValueError, match="train_mode"):
        SACConfig(task=TaskConfig(success_bonus=1.0))
    with pytest.raises(ValueError, match="train_mode"):
        SACConfig(train_mode="eval")
    assert SACConfig(train_mode="place", task=TaskConfig(success_bonus=1.0)).task_config().success_bonus == 1.0


def test_task_settings_reach_the_training_env_and_the_evaluator(tmp_path):
    from agents.common import task_overrides_from_config
    from agents.train_cli import build_run_config

    ov = {"scene.gripper.command_min_rad": -0.2, "scene.gripper.command_max_rad": 0.2}
    sets = [x for k, v in ov.items() for x in ("--set", f"task.{k}={v}")]
    cfg = build_run_config(["--algo", "sac", *sets, "--set", "task.planner=geometric", "--out", str(tmp_path)])
    task = cfg.task_config()
    assert (task.scene.gripper.command_min_rad, task.scene.gripper.command_max_rad) == (-0.2, 0.2)
    assert task.planner == "geometric"
    assert task_overrides_from_config(cfg.to_dict()) == ov  # the evaluation's own planner is --planner
    from multifinger.task import PickPlaceTask

    t = PickPlaceTask(task)
    try:
        _, _, f = t.action_to_command(np.array([0, 0, -1, -0.5, 0.5, 1.0]))
    finally:
        t.scene.close()
    assert np.allclose(f, [-0.2, -0.1, 0.1, 0.2])  # f = −0.2 + (a + 1)/2 · 0.4, by hand
    with pytest.raises(ValueError, match="unknown setting 'no_such_field' for GripperConfig"):
        build_run_config(["--algo", "sac", "--set", "task.scene.gripper.no_such_field=1", "--out", str(tmp_path)])


def test_actor_warmup_freezes_actor_and_alpha_only(tmp_path):
    from agents.registry import make_policy

    cfg = dataclasses.replace(CFG, total_steps=200, actor_init_log_std=-1.5, actor_warmup_steps=10**6)
    train(cfg, tmp_path, object_ids=IDS)
    rows = _read_csv(tmp_path / "train.csv")
    assert float(rows[-1]["alpha"]) == pytest.approx(0.1, rel=1e-6)  # log α never stepped
    pol = make_policy("sac", checkpoint=str(tmp_path / FINAL_NAME))
    a = pol.act(np.random.default_rng(1).normal(size=103).astype(np.float32) * 10, np.random.default_rng(0))
    assert np.all(a == 0)  # the zero-initialised output layer is untouched: still μ = 0 everywhere


def test_train_cli_rejects_bad_settings_before_writing_anything(tmp_path):
    from agents.sac import main_from_args
    from agents.train_cli import build_parser

    for extra, error, message in [(["--set", "task.success_bonus=5"], ValueError, "needs train_mode"),
                                  (["--set", "task.residual.nope=1"], ValueError, "unknown setting 'nope'"),
                                  (["--set", "checkpoint_every=70"], ValueError, "multiple of task.max_steps"),
                                  (["--set", "full_observation=true"], ValueError,
                                   "unknown setting 'full_observation' for SACConfig"),
                                  (["--set", "share_fingers=false"], ValueError,
                                   "unknown setting 'share_fingers' for SACConfig"),
                                  (["--resume"], CheckpointError, "does not exist")]:
        args = build_parser().parse_args(["--algo", "sac", "--set", "task.planner=geometric", *extra,
                                          "--out", str(tmp_path / "run")])
        with pytest.raises(error, match=message):
            main_from_args(args)
    assert not any(tmp_path.iterdir())  # nothing written


def test_actor_and_alpha_learn_once_the_warmup_ends(tmp_path):
    from agents.registry import make_policy

    cfg = dataclasses.replace(CFG, total_steps=200, actor_init_log_std=-1.5, actor_warmup_steps=120)
    train(cfg, tmp_path, object_ids=IDS)
    rows = _read_csv(tmp_path / "train.csv")
    assert float(rows[-1]["alpha"]) != pytest.approx(0.1, rel=1e-6)
    pol = make_policy("sac", checkpoint=str(tmp_path / FINAL_NAME))
    a = pol.act(np.random.default_rng(1).normal(size=103).astype(np.float32) * 10, np.random.default_rng(0))
    assert np.any(a != 0)
