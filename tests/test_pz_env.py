"""PettingZoo facade: API conformance, seeding, equivalence with the Gymnasium env, bad input."""

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

from envs import soft_grasp_v0
from envs.soft_grasp import SoftGraspEnv
from multifinger.task import TaskConfig

TC = TaskConfig(planner="geometric")
IDS = [300, 450]


def make(**kw):
    return soft_grasp_v0.parallel_env(task_config=TC, object_ids=IDS, **kw)


def test_parallel_api():
    env = make()
    parallel_api_test(env, num_cycles=60)
    env.close()


def test_seed_test():
    parallel_seed_test(make, num_cycles=15)


def test_aec_conversion_takes_turns_and_steps_the_scene_once_per_round():
    aec = soft_grasp_v0.env(task_config=TC, object_ids=IDS)
    aec.reset(seed=1)
    order = []
    for _ in range(10):
        agent = aec.agent_selection
        order.append(agent)
        aec.step(aec.action_space(agent).sample())
    assert order == list(soft_grasp_v0.AGENTS) * 2  # wrist, finger_0..3, twice
    assert aec.unwrapped.driver.task.t == 2  # one physics step per full round of the five agents
    aec.close()


def test_observation_slots_and_state():
    env = make()
    obs, _ = env.reset(seed=2)
    s = env.state()
    assert s.shape == (103,)
    assert obs["wrist"].shape == (23,) and np.array_equal(obs["wrist"], s[:23])
    # finger 2 sees the shared block, then its own 10 curvatures and 10 torsions
    f2 = obs["finger_2"]
    assert f2.shape == (43,)
    assert np.array_equal(f2[23:33], s[23 + 20:23 + 30]) and np.array_equal(f2[33:], s[63 + 20:63 + 30])
    env.close()
    full = make(full_observation=True)
    obs, _ = full.reset(seed=2)
    assert all(o.shape == (103,) for o in obs.values())
    full.close()


def test_same_joint_actions_same_trajectory_as_gym():
    """The two APIs drive the same physics: equal joint actions give identical trajectories."""
    pz = make()
    gy = SoftGraspEnv(task_config=TC, object_ids=IDS)
    rng = np.random.default_rng(0)
    acts = rng.uniform(-1, 1, size=(15, 6)).astype(np.float32)
    # align the episode: the same object and the same drop pose seed
    obs_pz, _ = pz.reset(seed=5)
    obs_g, _ = gy.reset(seed=5)
    assert np.array_equal(pz.state(), obs_g)
    for a in acts:
        ja = {"wrist": a[:2], **{f"finger_{i}": a[2 + i:3 + i] for i in range(4)}}
        _, r_pz, *_ = pz.step(ja)
        o_g, r_g, *_ = gy.step(a)
        assert np.array_equal(pz.state(), o_g)
        assert r_pz["wrist"] == r_g and r_pz["finger_3"] == r_g
    pz.close()
    gy.close()


def test_bad_actions_name_the_agent():
    env = make()
    env.reset(seed=0)
    good = {a: env.action_space(a).sample() for a in env.agents}
    with pytest.raises(ValueError, match="missing action.*finger_1"):
        env.step({k: v for k, v in good.items() if k != "finger_1"})
    with pytest.raises(ValueError, match="unknown agent.*thumb"):
        env.step({**good, "thumb": np.zeros(1)})
    with pytest.raises(ValueError, match="finger_0.*shape"):
        env.step({**good, "finger_0": np.zeros(3)})
    with pytest.raises(ValueError, match="wrist.*finite"):
        env.step({**good, "wrist": np.array([np.nan, 0.0])})
    with pytest.raises(ValueError, match="finger_2.*numeric"):
        env.step({**good, "finger_2": np.array(["a"])})
    with pytest.raises(ValueError, match="unknown agent"):
        env.observation_space("thumb")
    env.close()


def test_step_after_end_raises():
    env = make()
    env.reset(seed=0)
    for _ in range(50):
        _, _, terms, truncs, _ = env.step({a: env.action_space(a).sample() for a in env.agents})
    assert all(truncs.values()) and env.agents == []
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})
    env.close()


def test_observed_phase_is_shared_by_every_agent():
    env = soft_grasp_v0.parallel_env(task_config=TaskConfig(planner="geometric", observe_phase=True), object_ids=IDS)
    try:
        obs, _ = env.reset(seed=0)
        assert env.state().shape == (104,)
        assert obs["wrist"].shape == (24,) and obs["finger_2"].shape == (44,)
        acts = {a: np.zeros(env.action_space(a).shape, np.float32) for a in env.agents}
        obs, *_ = env.step(acts)
        assert obs["wrist"][-1] == np.float32(1 / 50) and obs["finger_0"][23] == np.float32(1 / 50)
    finally:
        env.close()
