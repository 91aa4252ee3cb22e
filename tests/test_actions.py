"""Action maps (multifinger.actions) and the observation layout, against hand-computed values and the baseline."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.evaluation import episode_seed, run_episode
from agents.registry import make_policy
from multifinger.actions import EpisodeActionConfig, EpisodeMap, SynergyConfig, grasp_to_wrist_yaw
from multifinger.task import ObservationLayout, PickPlaceTask, TaskConfig


def _rec(task, policy, object_id):
    r = run_episode(task, policy, object_id, 0, episode_seed(0, 0, object_id))
    for k in ("duration_s", "agent_steps", "transition"):
        r.pop(k, None)
    return r


def test_episode_action_zero_is_the_baseline_synergy():
    """a = 0 in the per-episode map replays the synergy: the baseline's records, bit for bit."""
    base_task, ep_task = PickPlaceTask(), PickPlaceTask(TaskConfig(action_mode="episode"))
    baseline, zeros = make_policy("baseline"), make_policy("constant", action=[0.0] * 7)
    for oid in (10, 30):  # one success, one drop in the committed baseline
        assert _rec(ep_task, zeros, oid) == _rec(base_task, baseline, oid)
    # a different action changes the episode (the map is not ignored)
    other = make_policy("constant", action=[0.5, -1.0, 1.0, 1.0, 1.0, 1.0, 1.0])
    assert _rec(ep_task, other, 30) != _rec(base_task, baseline, 30)
    for t in (base_task, ep_task):
        t.scene.close()


def test_episode_map_parameters_by_hand():
    cfg = TaskConfig(action_mode="episode", synergy=SynergyConfig(close_command_rad=0.2, finger_reach_m=0.08,
                                                                 close_time_s=1.0))
    m = EpisodeMap(cfg)
    grasp = type("G", (), {"yaw_rad": 1.0})()
    task = type("T", (), {"grasps": [grasp]})()
    a = m.validate([1.0, -1.0, 1.0, -1.0, 1.0, 0.5, 3.0])  # the last value is clipped to 1
    yaw, syn, f = m.grasp_parameters(task, a)
    assert yaw == pytest.approx(grasp_to_wrist_yaw(1.0) + math.pi / 4)
    assert syn.finger_reach_m == pytest.approx(0.05) and syn.close_time_s == pytest.approx(2.0)
    np.testing.assert_allclose(f, [0.0, 0.4, 0.3, 0.4])
    _, syn, _ = m.grasp_parameters(task, m.validate([0, 1, -1, 0, 0, 0, 0]))
    assert syn.finger_reach_m == pytest.approx(0.11) and syn.close_time_s == pytest.approx(0.5)
    assert m.steps_per_episode() == 1 and m.dim == 7
    with pytest.raises(ValueError, match=r"shape \(7,\)"):
        m.validate(np.zeros(6))
    with pytest.raises(ValueError, match="finite"):
        m.validate([0, 0, 0, np.nan, 0, 0, 0])


def test_centred_episode_map_by_hand():
    """A map centred on another grasp: a = 0 is that grasp, ranges apply around it, to_action inverts parameters."""
    cfg = TaskConfig(action_mode="episode", episode_action=EpisodeActionConfig(
        centre_close_time_s=2.0, centre_commands_rad=(0.4, 0.2, 0.4, 0.2), finger_range_rad=0.1))
    m = EpisodeMap(cfg)
    yaw, reach, t, f = m.parameters(m.validate(np.zeros(7)))
    assert (yaw, reach, t) == (0.0, 0.08, 2.0)
    np.testing.assert_array_equal(f, [0.4, 0.2, 0.4, 0.2])
    _, _, t, f = m.parameters(m.validate([0, 0, -1, -1, 1, 0.5, -1]))
    assert t == pytest.approx(1.0)
    np.testing.assert_allclose(f, [0.3, 0.3, 0.4, 0.1])  # 0.4 + 0.05 = 0.45 is clipped to the command range 0.4
    # the synergy itself (F = 0.2, 1 s): a2 = -1, fingers on the axis at -2 (outside), so only with a wider range
    with pytest.raises(ValueError, match=r"finger 0 command \(rad\) = 0.2 lies outside"):
        m.to_action()
    wide = EpisodeMap(TaskConfig(action_mode="episode", episode_action=EpisodeActionConfig(
        centre_close_time_s=2.0, centre_commands_rad=(0.4, 0.2, 0.4, 0.2))))
    np.testing.assert_allclose(wide.to_action(), [0, 0, -1, -1, 0, -1, 0], atol=1e-7)
    a = np.float32([0.2, -0.4, 0.3, -0.5, 0.25, -0.1, -0.9])  # no command beyond the range (clipping is lossy)
    np.testing.assert_allclose(wide.to_action(*wide.parameters(a)), a, atol=1e-6)
    with pytest.raises(ValueError, match="needs 4 commands"):
        EpisodeActionConfig(centre_commands_rad=(0.2, 0.2))
    with pytest.raises(ValueError, match="centre_close_time_s must be > 0"):
        EpisodeActionConfig(centre_close_time_s=0.0)


def test_episode_mode_is_one_agent_step():
    task = PickPlaceTask(TaskConfig(action_mode="episode", planner="geometric"))
    task.reset(10, seed=1)
    _, _, term, trunc, info = task.step(np.zeros(7))
    assert trunc and not term and info["step"] == 1 and task.should_freeze()
    task.scene.close()


def test_layout_blocks_by_name():
    lay = ObservationLayout()
    names = lay.names()
    assert len(names) == len(set(names)) == lay.dim == 103
    assert [names[i] for i in lay.finger_indices(2)] == [f"kappa_f2_s{j}" for j in range(10)] + \
        [f"tau_f2_s{j}" for j in range(10)]
    every = np.sort(np.concatenate([lay.shared_indices()] + [lay.finger_indices(i) for i in range(4)]))
    np.testing.assert_array_equal(every, np.arange(lay.dim))
    assert lay.index("grasp0_yaw") == 5 and lay.index("grasp4_q") == 22
    full = ObservationLayout(kind="full")
    assert full.dim == 110 and full.names()[-7:] == ["wrist_height"] + [f"grasp{k}_z" for k in range(5)] + ["episode_phase"]
    with pytest.raises(ValueError, match="observation"):
        ObservationLayout(kind="nope")
    with pytest.raises(ValueError, match="observation"):
        TaskConfig(observation="nope")


def test_full_observation_values():
    task = PickPlaceTask(TaskConfig(observation="full"))
    obs, _ = task.reset(30, seed=2)
    lay = task.layout
    assert obs.shape == (110,)
    pos, _ = task.scene.wrist_pose()
    assert obs[lay.index("wrist_height")] == pytest.approx(pos[2], abs=1e-6)
    assert obs[lay.index("wrist_height")] == pytest.approx(0.20, abs=0.01)  # waiting at the top of the range
    for k, g in enumerate(task.grasps):
        assert obs[lay.index(f"grasp{k}_z")] == pytest.approx(g.z_m, abs=1e-6)
        assert 0.0 < g.z_m < 0.1  # a surface on a table-top object
    assert obs[lay.index("episode_phase")] == 0.0
    paper = PickPlaceTask(TaskConfig())
    np.testing.assert_array_equal(paper.reset(30, seed=2)[0], obs[:103])  # "full" only appends
    for t in (task, paper):
        t.scene.close()


def test_episode_record_holds_the_transition_and_its_reward():
    """The record of a one-step episode is the env's transition: same observation, action and Eq. 9 reward."""
    import gymnasium as gym

    import envs  # noqa: F401
    from multifinger.reward import reward_terms

    cfg = TaskConfig(action_mode="episode", observation="full")
    action = np.array([0.2, -0.5, 1.0, 1.0, 0.5, 1.0, 0.5], np.float32)
    rec = run_episode(PickPlaceTask(cfg), make_policy("constant", action=action.tolist()), 10, 0, 77)
    tr = rec["transition"]
    env = gym.make("multifinger/SoftGrasp-v0", mode="train", object_ids=[10], task_config=cfg)
    obs, _ = env.reset(seed=0, options={"object_id": 10})
    env.unwrapped.driver.task.reset(10, seed=77)  # the evaluator's scene seed for this episode
    obs = env.unwrapped.driver.task.observation()
    _, reward, _, trunc, _ = env.step(action)
    assert trunc and tr["layout"] == "full"
    np.testing.assert_array_equal(np.float32(tr["observation"]), obs)
    np.testing.assert_array_equal(np.float32(tr["action"]), action)
    recomputed = reward_terms(np.array(tr["tip_positions_m"]), np.array(tr["object_centre_m"]), tr["lift_height_m"],
                              cfg.reward).total
    assert recomputed == pytest.approx(reward, rel=1e-12)
    env.close()


def test_phi_as_a_residual_on_the_best_grasp_by_hand():
    from multifinger.actions import AbsoluteMap

    m = AbsoluteMap(TaskConfig(phi_residual_rad=0.15))
    grasp = type("G", (), {"x_m": 0.4, "y_m": 0.0, "yaw_rad": 1.0})()
    m.start_pose(type("T", (), {"grasps": [grasp], "config": TaskConfig()})())
    base = grasp_to_wrist_yaw(1.0)
    assert m.to_command(m.validate([0, 0, 0, 0, 0, 0]))[1] == pytest.approx(base)
    assert m.to_command(m.validate([0, -1, 0, 0, 0, 0]))[1] == pytest.approx(base - 0.15)
    a = m.to_action(0.15, base + 0.1, [0.1] * 4)
    assert a[1] == pytest.approx(0.1 / 0.15) and m.to_command(m.validate(a))[1] == pytest.approx(base + 0.1)
    with pytest.raises(ValueError, match="absolute"):
        TaskConfig(phi_residual_rad=0.15, action_mode="episode")
