"""Multi-agent SAC: TorchRL env specs, short MASAC/ISAC runs, exact resume, clear errors, the evaluator's policy.

PettingZoo's ``parallel_api_test`` and ``parallel_seed_test`` on ``soft_grasp_v0`` live in
``tests/test_pz_env.py`` (not repeated here).
"""

import csv
import dataclasses
import math

import numpy as np
import pytest
import torch

from agents.common import CheckpointError, load_checkpoint, save_checkpoint
from agents.masac import (CHECKPOINT_NAME, FINAL_NAME, GROUPS, MASACConfig, load_policy, make_env,
                          observation_slots, train)
from envs import soft_grasp_v0
from envs.soft_grasp_v0 import AGENTS
from multifinger.reward import RewardConfig
from multifinger.task import ObservationLayout, TaskConfig

IDS = [0, 10, 20]
# short episodes and batches so that updates start early (the defaults are the paper's / SB2's)
CFG = MASACConfig(total_steps=100, task=TaskConfig(max_steps=25, planner="geometric"), learning_starts=25,
                  batch_size=16, checkpoint_every=25, progress=False)
VARIANTS = [("masac", True), ("masac", False), ("isac", True), ("isac", False)]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """One 100-step run of each variant (4 episodes, updates from step 25)."""
    out = {}
    for algo, share in VARIANTS:
        d = tmp_path_factory.mktemp(f"{algo}_{'shared' if share else 'unshared'}")
        cfg = dataclasses.replace(CFG, algo=algo, share_fingers=share)
        out[algo, share] = d, train(cfg, d, object_ids=IDS)
    return out


def _rows(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


@pytest.mark.parametrize("observation", ["paper", "full"])
def test_observation_slots_match_the_env(observation):
    """The scene-free slots give exactly the PettingZoo env's per-agent observations, both agent views, both
    observation layouts."""
    task = TaskConfig(planner="geometric", observation=observation)
    layout = ObservationLayout.of(task)
    for full in (False, True):
        env = soft_grasp_v0.parallel_env(task_config=task, object_ids=IDS, full_observation=full)
        obs, _ = env.reset(seed=3)
        slots = observation_slots(layout, full)
        s = env.state()
        assert len(s) == layout.dim
        for a in AGENTS:
            assert np.array_equal(s[slots[a]], obs[a]), (full, a)
        env.close()


def test_wrapped_env_specs():
    from torchrl.envs.utils import check_env_specs

    env, _ = make_env(CFG, seed=0, object_ids=IDS)
    check_env_specs(env)
    assert env.group_map == GROUPS
    assert env.full_observation_spec["wrist", "observation"].shape == (1, 23)
    assert env.full_observation_spec["finger", "observation"].shape == (4, 43)
    assert env.full_observation_spec["state"].shape == (103,)
    assert env.full_action_spec["finger", "action"].shape == (4, 1)
    env.close()


@pytest.mark.parametrize("algo,share", VARIANTS)
def test_short_run_losses_finite(runs, algo, share):
    out, summary = runs[algo, share]
    assert summary["steps"] == 100 and summary["episodes"] == 4
    rows = _rows(out / "train.csv")
    assert [int(r["step"]) for r in rows] == [25, 50, 75, 100]
    for r in rows[1:]:  # updates start at step 25
        for k in ("actor_loss", "qvalue_loss", "alpha_loss", "entropy", "alpha_wrist", "alpha_finger",
                  "qvalue_loss_finger", "episode_reward"):
            assert math.isfinite(float(r[k])), (k, r)
    assert float(rows[-1]["alpha_wrist"]) < 0.1 and float(rows[-1]["alpha_finger"]) < 0.1  # learned from 0.1
    ck = load_checkpoint(out / FINAL_NAME, kind="masac")
    assert ck["meta"]["algo"] == algo and ck["meta"]["share_fingers"] == share
    w = ck["actors"]["finger"]
    first = next(v for k, v in w.items() if k.endswith("0.weight"))
    assert (first.dim() == 2) == share  # shared: one [64, 43] matrix; unshared: stacked [4, 64, 43]
    critic_in = ck["losses"]["wrist"]
    q_first = next(v for k, v in critic_in.items() if "qvalue" in k and k.endswith("0.weight") and "target" not in k)
    assert q_first.shape[-1] == (103 + 6 if algo == "masac" else 23 + 2)  # central (S, joint a) vs own (o, a)


def test_resume_is_exact_and_continues_step_count(runs, tmp_path):
    out_full, _ = runs["masac", False]
    cfg = dataclasses.replace(CFG, share_fingers=False)
    train(dataclasses.replace(cfg, total_steps=50), tmp_path, object_ids=IDS)
    mid = load_checkpoint(tmp_path / CHECKPOINT_NAME)
    assert mid["step"] == 50 and mid["episode"] == 2 and mid["buffer"] is not None
    assert mid["optim"]["finger/actor"]["state"]  # updates (and Adam moments) happened before the checkpoint
    size_50 = (tmp_path / CHECKPOINT_NAME).stat().st_size
    s = train(cfg, tmp_path, resume=True, object_ids=IDS)
    assert s["steps"] == 100
    # 50 more transitions: S, S' (103 each), wrist o, o' (23), finger o, o' (4 × 43), A (6), 5 rewards in float32,
    # done/terminated/truncated of 5 agents as bools; torch.save pads each of the 17 buffer tensors to 64 bytes
    per_transition = 4 * (2 * 103 + 2 * 23 + 2 * 4 * 43 + 6 + 5) + 15  # 2443 bytes
    grown = (tmp_path / CHECKPOINT_NAME).stat().st_size - size_50
    assert abs(grown - 50 * per_transition) < 17 * 64 + 64, grown / 50
    a, b = load_checkpoint(out_full / FINAL_NAME), load_checkpoint(tmp_path / FINAL_NAME)
    assert a["step"] == b["step"] == 100
    for g in GROUPS:
        for k in a["losses"][g]:  # actors, critics, target critics, log α of both groups
            assert torch.equal(a["losses"][g][k], b["losses"][g][k]), (g, k)
    assert [r["episode_reward"] for r in _rows(out_full / "train.csv")] == \
           [r["episode_reward"] for r in _rows(tmp_path / "train.csv")]


def test_a_fused_run_resumes_exactly_and_its_policy_acts(tmp_path):
    """``loss: fused`` (MASAC, a network per finger: central critics, per-agent actors and critics): 50 steps
    resumed to 100 end where a straight 100-step run ends, bit for bit (networks, target critics, log α,
    rewards), and the checkpoint's team acts in the evaluator's format."""
    algo = "masac"
    cfg = dataclasses.replace(CFG, algo=algo, share_fingers=False, loss="fused")
    train(dataclasses.replace(cfg, total_steps=50), tmp_path / "resumed", object_ids=IDS)
    train(cfg, tmp_path / "resumed", resume=True, object_ids=IDS)
    train(cfg, tmp_path / "straight", object_ids=IDS)
    a, b = (load_checkpoint(tmp_path / d / FINAL_NAME) for d in ("straight", "resumed"))
    for g in GROUPS:
        assert any(k.startswith("target_") for k in a["losses"][g])
        for k in a["losses"][g]:
            assert torch.equal(a["losses"][g][k], b["losses"][g][k]), (g, k)
    assert [r["episode_reward"] for r in _rows(tmp_path / "straight" / "train.csv")] == \
           [r["episode_reward"] for r in _rows(tmp_path / "resumed" / "train.csv")]
    pol = load_policy(algo, checkpoint=str(tmp_path / "straight" / FINAL_NAME))
    action = pol.act(np.zeros(ObservationLayout(10).dim, np.float32), np.random.default_rng(0))
    assert action.shape == (len(AGENTS) + 1,) and np.all(np.abs(action) <= 1)


def test_resume_errors_are_clear(runs, tmp_path):
    out_full, _ = runs["masac", True]
    ckpt = str(out_full / CHECKPOINT_NAME)
    with pytest.raises(CheckpointError, match="does not exist"):
        train(CFG, tmp_path / "nothing", resume=True, object_ids=IDS)
    longer = dataclasses.replace(CFG, total_steps=150)
    with pytest.raises(CheckpointError, match="share_fingers"):
        train(dataclasses.replace(longer, share_fingers=False), tmp_path / "a", resume=ckpt, object_ids=IDS)
    with pytest.raises(CheckpointError, match="algo"):
        train(dataclasses.replace(longer, algo="isac"), tmp_path / "b", resume=ckpt, object_ids=IDS)
    with pytest.raises(CheckpointError, match="lr"):
        train(dataclasses.replace(longer, lr=1e-3), tmp_path / "c", resume=ckpt, object_ids=IDS)
    save_checkpoint(tmp_path / "sac.pt", {"kind": "sac", "meta": {}})
    with pytest.raises(CheckpointError, match="expected 'masac'"):
        train(longer, tmp_path / "d", resume=str(tmp_path / "sac.pt"), object_ids=IDS)
    with pytest.raises(CheckpointError, match="resume"):
        train(CFG, out_full, object_ids=IDS)  # a fresh run never overwrites a checkpoint


@pytest.mark.parametrize("algo,share", [("masac", False), ("isac", True)])
def test_policy_on_flat_state_equals_per_agent_observations(runs, algo, share):
    """act(S) == each agent's network on the observation the PettingZoo env itself gives that agent."""
    out, _ = runs[algo, share]
    pol = load_policy(algo, checkpoint=str(out / FINAL_NAME))
    env = soft_grasp_v0.parallel_env(task_config=TaskConfig(planner="geometric"), object_ids=IDS)
    obs, _ = env.reset(seed=4)
    rng = np.random.default_rng(0)
    for _ in range(6):
        a = pol.act(env.state(), rng)
        truth = {}
        with torch.no_grad():
            for g, agents in GROUPS.items():
                loc, _ = pol.nets[g](torch.as_tensor(np.stack([obs[x] for x in agents])))
                truth.update(zip(agents, torch.tanh(loc).numpy()))
        assert a.shape == (6,) and np.all(np.abs(a) <= 1)
        assert np.allclose(a, np.concatenate([truth[x] for x in AGENTS]), atol=1e-6)
        obs, *_ = env.step({"wrist": a[:2], **{f"finger_{i}": a[2 + i:3 + i] for i in range(4)}})
    env.close()
    if not share:  # unshared fingers really are different networks
        x = torch.zeros(4, 43)
        loc, _ = pol.nets["finger"](x)
        assert not torch.allclose(loc[0], loc[1])


def test_policy_runs_in_evaluator_and_checks_its_algo(runs, tmp_path):
    from agents.evaluation import EvalSpec, evaluate

    out, _ = runs["isac", False]
    ck = str(out / FINAL_NAME)
    spec = EvalSpec(policy="isac", split="test", repeats=1, limit=1, planner="geometric",
                    policy_kwargs={"checkpoint": ck})
    s = evaluate(spec, tmp_path / "eval", workers=1, progress=False)
    assert s["episodes"] == 1 and 0.0 <= s["mean_success"] <= 1.0
    with pytest.raises(CheckpointError, match="not 'masac'"):
        load_policy("masac", checkpoint=ck)
    with pytest.raises(ValueError, match="checkpoint"):
        load_policy("masac")


def test_cli_settings_reach_the_config():
    from agents.masac import config_from_args
    from agents.cli import build_parser

    args = build_parser().parse_args(["train", "--algo", "isac", "--set", "share_fingers=false", "--seed", "3",
                                      "--steps", "500", "--out", "x", "--set", "task.planner=geometric"])
    cfg = config_from_args(args)
    assert (cfg.algo, cfg.share_fingers, cfg.seed, cfg.total_steps, cfg.task.planner) == \
           ("isac", False, 3, 500, "geometric")
    args = build_parser().parse_args(["train", "--algo", "masac", "--out", "x"])
    assert config_from_args(args).share_fingers is True
    args = build_parser().parse_args(["train", "--algo", "masac", "--config", "paper-masac-unshared", "--out", "x"])
    assert config_from_args(args).share_fingers is False


@pytest.mark.parametrize("field,value", [("actor_init_log_std", -1.5), ("actor_warmup_steps", 100),
                                         ("noise_correlation", 0.5)])
def test_single_agent_settings_are_refused(field, value):
    """MASAC/ISAC have no actor output init, actor warm-up or correlated noise: asking for one is an error, not a
    no-op."""
    from agents.cli import build_parser
    from agents.common import config_from_dict
    from agents.masac import config_from_args, main_from_args

    with pytest.raises(ValueError, match=field):
        config_from_dict(MASACConfig, {field: value})
    for algo in ("masac", "isac"):
        args = build_parser().parse_args(["train", "--algo", algo, "--set", f"{field}={value}", "--out", "unused"])
        with pytest.raises(ValueError, match=rf"--set: unknown setting '{field}' for MASACConfig"):
            config_from_args(args)
        with pytest.raises(ValueError, match=field):
            main_from_args(args)


def test_decomposed_rewards_need_a_distance_term():
    with pytest.raises(ValueError, match="rewards"):
        MASACConfig(rewards="own")
    with pytest.raises(ValueError, match="w1"):
        MASACConfig(rewards="decomposed", task=TaskConfig(reward=RewardConfig(w1=0.0)))


def _flat_prior(n=3):
    """Hand-made single-agent prior transitions of the per-episode map (7-D actions) and the full layout."""
    from tensordict import TensorDict

    dim = ObservationLayout(10, "full").dim
    obs = torch.arange(n * dim, dtype=torch.float32).reshape(n, dim)
    act = torch.tensor([[0.1, 0.2, 0.3, -0.4, -0.5, 0.6, 0.7]] * n) * torch.arange(1, n + 1)[:, None]
    ones = torch.ones(n, 1, dtype=torch.bool)
    tips = torch.tensor([[1.0, 2.0, 3.0, 4.0]] * n)
    reward = torch.tensor([[10.0 + 1.0 * i] for i in range(n)])  # 10 of distance terms (1+2+3+4) plus 0, 1, 2
    return TensorDict({"observation": obs, "action": act,
                       "next": {"observation": obs + 0.5, "reward": reward, "tip_proximity": tips, "done": ones,
                                "terminated": ones.clone(), "truncated": ~ones}}, batch_size=[n])


@pytest.mark.parametrize("algo", ["masac", "isac"])
def test_team_prior_splits_observations_actions_and_rewards(algo):
    from agents.masac import _keep_keys, team_prior

    flat = _flat_prior()
    slots = observation_slots(ObservationLayout(10, "full"), False)
    team = team_prior(flat, slots, algo, "team")
    dec = team_prior(flat, slots, algo, "decomposed")
    assert set(team.keys(True, True)) == set(_keep_keys(algo))
    assert torch.equal(team["wrist", "action"][:, 0], flat["action"][:, :3])
    for i in range(4):
        assert torch.equal(team["finger", "action"][:, i, 0], flat["action"][:, 3 + i])
        assert torch.equal(team["finger", "observation"][:, i], flat["observation"][:, slots[f"finger_{i}"]])
        assert torch.equal(team["next", "finger", "observation"][:, i],
                           flat["next", "observation"][:, slots[f"finger_{i}"]])
    assert torch.equal(team["wrist", "observation"][:, 0], flat["observation"][:, slots["wrist"]])
    # team: everyone gets R; decomposed: finger i gets R - (1+2+3+4) + tip_i, the wrist R
    assert team["next", "finger", "reward"][:, :, 0].tolist() == [[10.0] * 4, [11.0] * 4, [12.0] * 4]
    assert dec["next", "finger", "reward"][:, :, 0].tolist() == [[1.0, 2.0, 3.0, 4.0], [2.0, 3.0, 4.0, 5.0],
                                                                [3.0, 4.0, 5.0, 6.0]]
    assert dec["next", "wrist", "reward"][:, 0, 0].tolist() == [10.0, 11.0, 12.0]
    assert bool(dec["next", "finger", "terminated"].all()) and not bool(dec["next", "wrist", "truncated"].any())
    if algo == "masac":
        assert torch.equal(team["state"], flat["observation"]) and torch.equal(team["next", "state"],
                                                                              flat["next", "observation"])


def test_decomposed_rewards_in_the_env_are_each_fingers_distance_term():
    """The same episode under team and decomposed rewards: the wrist gets the team reward, finger i the team reward
    with the sum of Eq. 9's distance terms replaced by its own, computed here from the tips and the object."""
    task = TaskConfig(planner="geometric", max_steps=3)
    envs = {r: soft_grasp_v0.parallel_env(task_config=task, object_ids=IDS, rewards=r)
            for r in ("team", "decomposed")}
    for e in envs.values():
        e.reset(seed=5)
    actions = {"wrist": np.array([-0.5, 0.2]), **{f"finger_{i}": np.array([0.3 * i - 0.4]) for i in range(4)}}
    for _ in range(3):
        out = {r: e.step(actions) for r, e in envs.items()}
        scene = envs["decomposed"].driver.task.scene
        d = np.linalg.norm(scene.tip_positions() - scene.object_state().centre_m, axis=1)
        own = 5.0 * np.exp(-1.0 * d)  # w1 = 5, w2 = 1 per metre
        team_r, dec_r = out["team"][1], out["decomposed"][1]
        assert len(set(team_r.values())) == 1 and dec_r["wrist"] == team_r["wrist"]
        for i in range(4):
            assert dec_r[f"finger_{i}"] == pytest.approx(team_r["wrist"] - own.sum() + own[i], abs=1e-9)
        assert len({round(dec_r[f"finger_{i}"], 9) for i in range(4)}) > 1  # the fingers' shares differ
    for e in envs.values():
        e.close()


@pytest.mark.parametrize("algo", ["masac", "isac"])
def test_a_critic_ensemble_is_refused(algo):
    with pytest.raises(ValueError, match="num_critics=4"):
        MASACConfig(algo=algo, num_critics=4)


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["masac", "isac"])
def test_per_episode_team_with_prior_data_trains_and_evaluates(tmp_path, algo):
    """The learnable formulation for the team: per-episode actions around the centred grasp, the full observation,
    the committed train-split ceiling records as prior data; then the evaluator plays its policy in the run's own
    episode settings."""
    import json

    from agents.evaluation import EvalSpec, evaluate
    from agents.learned import checkpoint_task_overrides
    from multifinger.actions import EpisodeActionConfig

    task = TaskConfig(planner="geometric", action_mode="episode", observation="full", success_bonus=1.0,
                      reward=RewardConfig(w1=0.0, w3=0.0),
                      episode_action=EpisodeActionConfig(centre_close_time_s=2.0, centre_commands_rad=(0.4, 0.2, 0.4, 0.2)))
    cfg = MASACConfig(algo=algo, total_steps=3, train_mode="place", learning_starts=0, gradient_steps=2,
                      batch_size=32, checkpoint_every=50, progress=False, task=task,
                      prior_data="results/grasp-ceiling/train-split")
    summary = train(cfg, tmp_path / "run", object_ids=IDS)
    assert summary["steps"] == 3 and summary["episodes"] == 3
    rows = _rows(tmp_path / "run" / "train.csv")
    assert all(math.isfinite(float(r["qvalue_loss_finger"])) for r in rows)  # updates from the first step
    ck = load_checkpoint(tmp_path / "run" / FINAL_NAME, kind="masac")
    assert ck["meta"]["observation"] == "full" and ck["meta"]["act_dim"] == {"wrist": 3, "finger": 1}
    critics = [k for k in ck["losses"]["wrist"] if k.startswith("qvalue_network_params")]
    assert critics and all(ck["losses"]["wrist"][k].shape[0] == 2 for k in critics)  # twin critics
    overrides = checkpoint_task_overrides(tmp_path / "run" / FINAL_NAME)
    assert overrides["action_mode"] == "episode" and overrides["observation"] == "full"
    spec = EvalSpec(policy=algo, split="test", repeats=1, limit=1, planner="geometric",
                    policy_kwargs={"checkpoint": str(tmp_path / "run" / FINAL_NAME)}, task_overrides=overrides)
    s = evaluate(spec, tmp_path / "eval", workers=1, progress=False)
    assert s["episodes"] == 1
    rec = json.loads((tmp_path / "eval" / "episodes.jsonl").read_text().splitlines()[0])
    assert rec["agent_steps"] == 1 and len(rec["transition"]["action"]) == 7


def test_cli_refuses_a_single_agent_setting_in_one_line(tmp_path, capsys):
    from agents.cli import main

    out = tmp_path / "run"
    code = main(["train", "--algo", "masac", "--set", "phi_half_range_rad=0.3", "--set", "task.planner=geometric",
                 "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "'phi_half_range_rad' for MASACConfig" in err[0], err
    assert not out.exists()
