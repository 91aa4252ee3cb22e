"""Gymnasium facade ``multifinger/SoftGrasp-v0``: API conformance, vector envs, TorchRL specs, seeding, bad input."""

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import envs
from envs.soft_grasp import SoftGraspEnv
from multifinger.task import TaskConfig, observation_names

TC = TaskConfig(planner="geometric")  # the naive planner: same env, no CNN, fast
IDS = [0, 10]  # two training objects keep the tests short


def make(**kw) -> SoftGraspEnv:
    kw.setdefault("task_config", TC)
    kw.setdefault("object_ids", IDS)
    return SoftGraspEnv(**kw)


def rollout(env, seed: int, actions) -> tuple[list, list]:
    obs, _ = env.reset(seed=seed)
    out_obs, out_r = [obs], []
    for a in actions:
        obs, r, *_ = env.step(a)
        out_obs.append(obs)
        out_r.append(r)
    return out_obs, out_r


def test_check_env_direct():
    env = make()
    check_env(env, skip_render_check=True)
    env.close()


def test_check_env_through_gym_make():
    env = gym.make(envs.ENV_ID, task_config=TC, object_ids=IDS)
    assert env.spec.id == envs.ENV_ID
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (103,) and obs.dtype == np.float32
    env.close()


def test_ggcnn_planner_smoke():
    from multifinger.vision.planner import SHIPPED_WEIGHTS

    if not SHIPPED_WEIGHTS.exists():
        pytest.skip(f"GG-CNN weights {SHIPPED_WEIGHTS} not present (trained by multifinger.vision.train)")
    env = SoftGraspEnv(task_config=TaskConfig(planner="ggcnn"), object_ids=IDS)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    grasps = env.driver.task.grasps
    assert 1 <= info["num_grasps"] == len(grasps) <= 5  # GG-CNN sees the object and proposes at most five grasps
    rows = obs[3:23].reshape(5, 4)
    np.testing.assert_allclose(rows[: len(grasps), 3], [min(max(g.quality, 0.0), 1.0) for g in grasps], rtol=1e-6)
    assert np.all(rows[len(grasps):] == 0.0) and np.all(rows[: len(grasps), 3] > 0.0)
    obs, r, term, trunc, _ = env.step(np.zeros(6, np.float32))
    assert np.all(np.isfinite(obs)) and math.isfinite(r)
    env.close()


def test_async_vector_env_two_workers():
    venv = gym.vector.AsyncVectorEnv([lambda: gym.make(envs.ENV_ID, task_config=TC, object_ids=IDS)] * 2)
    try:
        obs, _ = venv.reset(seed=[1, 2])
        assert obs.shape == (2, 103)
        for _ in range(3):
            obs, r, term, trunc, _ = venv.step(venv.action_space.sample())
            assert obs.shape == (2, 103) and r.shape == (2,) and np.all(np.isfinite(r))
    finally:
        venv.close()


def test_torchrl_gym_wrapper_specs():
    from torchrl.envs import GymWrapper, InitTracker, TransformedEnv
    from torchrl.envs.utils import check_env_specs

    env = TransformedEnv(GymWrapper(make(), device="cpu"), InitTracker())
    env.set_seed(0)
    check_env_specs(env)
    td = env.rollout(3)
    assert td["next", "observation"].shape == (3, 103)
    env.close()


def test_reset_seed_reproducible_bit_for_bit():
    acts = list(np.random.default_rng(0).uniform(-1, 1, (8, 6)).astype(np.float32))
    a, b = make(), make()
    oa, ra = rollout(a, 7, acts)
    ob, rb = rollout(b, 7, acts)
    assert all(np.array_equal(x, y) for x, y in zip(oa, ob))
    assert ra == rb
    oc, _ = rollout(a, 7, acts)  # the same env again, after other episodes
    assert all(np.array_equal(x, y) for x, y in zip(oa, oc))
    a.close()
    b.close()


@pytest.mark.parametrize("bad", [np.full(6, np.nan), np.array([0, 0, np.inf, 0, 0, 0.0])])
def test_non_finite_action_raises(bad):
    env = make()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(bad)
    env.close()


@pytest.mark.parametrize("shape", [(5,), (7,), (2, 6), ()])
def test_wrong_shape_raises(shape):
    env = make()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(shape, np.float32))
    env.close()


def test_out_of_range_is_clipped():
    big = [np.array([2.0, -3.0, 0.5, 1.5, -1.2, 7.0], np.float32)] * 4
    clipped = [np.clip(a, -1.0, 1.0) for a in big]
    a, b = make(), make()
    oa, ra = rollout(a, 3, big)
    ob, rb = rollout(b, 3, clipped)
    assert all(np.array_equal(x, y) for x, y in zip(oa, ob)) and ra == rb
    a.close()
    b.close()


def test_test_mode_terminates_with_success_flag():
    env = make(mode="test")
    env.reset(seed=0)
    close = env.driver.task.command_to_action(0.12, 0.0, [0.2] * 4)
    for _ in range(TC.max_steps):
        obs, r, term, trunc, info = env.step(close)
        if term or trunc:
            break
    assert term and not trunc
    assert isinstance(info["success"], bool) and info["reason"]
    with pytest.raises(RuntimeError):
        env.step(close)
    env.close()


@pytest.mark.parametrize("placed", [True, False])
def test_success_bonus_is_added_once_and_only_on_success(placed, monkeypatch):
    # one-step test-mode episodes, identical except for the bonus; the place outcome is forced
    rewards = {}
    for bonus in (0.0, 5.0):
        env = make(mode="test", task_config=TaskConfig(planner="geometric", max_steps=1, success_bonus=bonus))
        monkeypatch.setattr(env.driver.task, "place", lambda: (placed, "success" if placed else "not_lifted"))
        env.reset(seed=3)
        _, r, term, _, info = env.step(np.zeros(6, np.float32))
        assert term and info["success"] is placed
        rewards[bonus] = r
        env.close()
    assert rewards[5.0] - rewards[0.0] == pytest.approx(5.0 if placed else 0.0, abs=1e-9)


def test_place_mode_runs_fifty_steps_then_places(monkeypatch):
    env = make(mode="place", task_config=TaskConfig(planner="geometric", max_steps=3, success_bonus=1.0))
    calls = []
    monkeypatch.setattr(env.driver.task, "place", lambda: calls.append(env.driver.task.t) or (False, "not_lifted"))
    env.reset(seed=0)
    ends = [env.step(np.zeros(6, np.float32))[2:4] for _ in range(3)]
    assert ends == [(False, False), (False, False), (True, False)] and calls == [3]  # placed once, after the last step
    env.close()


def test_success_bonus_rejects_bad_values():
    with pytest.raises(ValueError, match="success_bonus"):
        TaskConfig(success_bonus=-1.0)
    with pytest.raises(ValueError, match="success_bonus"):
        TaskConfig(success_bonus=float("nan"))


def test_train_mode_truncates_after_50_steps():
    env = make()
    env.reset(seed=0)
    for t in range(TC.max_steps):
        _, _, term, trunc, _ = env.step(np.zeros(6, np.float32))
        assert not term
        assert trunc == (t == TC.max_steps - 1)
    env.close()


def test_observation_layout_names_every_slot():
    names = observation_names()
    env = make()
    assert len(names) == env.observation_space.shape[0] == 103
    assert len(set(names)) == len(names)
    assert env.observation_names == names
    assert names[:3] == ["wrist_x", "wrist_y", "wrist_yaw"]
    assert names[3:7] == ["grasp0_x", "grasp0_y", "grasp0_yaw", "grasp0_q"]
    assert names[23] == "kappa_f0_s0" and names[62] == "kappa_f3_s9"
    assert names[63] == "tau_f0_s0" and names[-1] == "tau_f3_s9"
    obs, _ = env.reset(seed=0)
    slots = dict(zip(names, obs))
    best = env.unwrapped.driver.task.grasps[0]  # the named slots hold the planner's best grasp
    assert (slots["grasp0_x"], slots["grasp0_y"], slots["grasp0_yaw"]) == pytest.approx((best.x_m, best.y_m, best.yaw_rad),
                                                                                        abs=1e-6)
    assert slots["grasp0_q"] == pytest.approx(min(max(best.quality, 0.0), 1.0), abs=1e-6)
    env.close()


def test_observed_phase_is_the_last_slot_and_counts_steps():
    from envs.soft_grasp import SoftGraspEnv
    from multifinger.task import TaskConfig

    env = SoftGraspEnv(object_ids=[300], task_config=TaskConfig(planner="geometric", observe_phase=True))
    try:
        assert env.observation_space.shape == (104,) and env.observation_names[-1] == "episode_phase"
        obs, _ = env.reset(seed=0)
        assert obs[-1] == 0.0
        for k in range(1, 4):
            obs, *_ = env.step(np.zeros(6, np.float32))
            assert obs[-1] == np.float32(k / 50)
        assert env.observation_space.contains(obs)
    finally:
        env.close()


def test_kt_scale_leaves_the_phase_slot_alone():
    from agents.common import kt_scale_vector

    v = kt_scale_vector(104, 0.01)
    assert v[:23] == [1.0] * 23 and v[23:103] == [0.01] * 80 and v[103] == 1.0
    with pytest.raises(ValueError, match="shorter"):
        kt_scale_vector(50, 0.01)


def test_render_shows_the_scene_with_its_red_target_region():
    env = SoftGraspEnv(task_config=TaskConfig(planner="geometric"), object_ids=IDS, render_mode="rgb_array")
    env.reset(seed=0)
    im = env.render()
    assert im.shape == (240, 320, 3) and im.dtype == np.uint8
    red = (im[..., 0] > 150) & (im[..., 1] < 60) & (im[..., 2] < 60)
    assert red.sum() > 100  # the target region (0.9, 0.05, 0.05) is in view
    env.close()
