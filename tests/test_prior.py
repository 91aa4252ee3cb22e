"""Prior data from recorded per-episode records: layouts, rewards of the recipe, train objects only."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from agents.evaluation import run_episode
from agents.prior import build_prior, load_prior, save_prior
from agents.registry import make_policy
from multifinger.actions import EpisodeActionConfig
from multifinger.objects import load_split
from multifinger.reward import RewardConfig, reward_terms
from multifinger.task import PickPlaceTask, TaskConfig

RECORDED = TaskConfig(action_mode="episode", observation="full", planner="geometric")


@pytest.fixture(scope="module")
def records(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "episodes.jsonl"
    task = PickPlaceTask(RECORDED)
    train_id = load_split("train")[0].object_id
    with open(path, "w") as fh:
        for k, a in enumerate(([0.0] * 7, [0.3, -0.5, 1.0, 1.0, 1.0, 1.0, 1.0])):
            rec = run_episode(task, make_policy("constant", action=a), train_id, k, 100 + k)
            fh.write(json.dumps(rec) + "\n")
    task.scene.close()
    return path


def test_rewards_and_layouts_of_the_recipe(records, tmp_path):
    recs = [json.loads(line) for line in records.read_text().splitlines()]
    recipe = dataclasses.replace(RECORDED, success_bonus=100.0, reward=RewardConfig(w2=100.0))
    td, meta = build_prior([records], recipe)
    assert td.batch_size == (2,) and meta["episodes"] == 2 and meta["successes"] == sum(r["success"] for r in recs)
    for i, r in enumerate(recs):
        tr = r["transition"]
        eq9 = reward_terms(np.array(tr["tip_positions_m"]), np.array(tr["object_centre_m"]), tr["lift_height_m"],
                           recipe.reward).total
        assert float(td["next", "reward"][i, 0]) == pytest.approx(eq9 + 100.0 * r["success"], rel=1e-6)
        np.testing.assert_array_equal(td["action"][i].numpy(), np.float32(tr["action"]))
    assert bool(td["next", "terminated"].all()) and not bool(td["next", "truncated"].any())
    paper, _ = build_prior([records], dataclasses.replace(RECORDED, observation="paper"))
    assert paper["observation"].shape == (2, 103)
    np.testing.assert_array_equal(paper["observation"].numpy(), td["observation"][:, :103].numpy())
    saved = save_prior(td, meta, tmp_path / "prior")
    assert (load_prior(saved) == td).all()
    with pytest.raises(ValueError, match="already holds"):
        save_prior(td, meta, saved)


def test_test_objects_and_other_action_maps_are_refused(records, tmp_path):
    rec = json.loads(records.read_text().splitlines()[0])
    bad = tmp_path / "episodes.jsonl"
    bad.write_text(json.dumps({**rec, "object_id": 30}) + "\n")  # 30 is a test object
    with pytest.raises(ValueError, match="not a train object"):
        build_prior([bad], RECORDED)
    with pytest.raises(ValueError, match="action_mode='episode'"):
        build_prior([records], TaskConfig())


def test_actions_are_re_expressed_in_the_recipes_map(records, tmp_path):
    """Records made with the synergy-centred map, read for a recipe whose map is centred on another grasp: the same
    grasp parameters, new actions (by hand: the synergy's F = 0.2 and 1 s around F = (0.4, 0.2, 0.4, 0.2), 2 s)."""
    folder = tmp_path / "variant"
    folder.mkdir()
    (folder / "episodes.jsonl").write_text(records.read_text())
    (folder / "meta.json").write_text(json.dumps({"spec": {"task_overrides": {"action_mode": "episode",
                                                                              "observation": "full"}}}))
    centred = dataclasses.replace(RECORDED, episode_action=EpisodeActionConfig(
        centre_close_time_s=2.0, centre_commands_rad=(0.4, 0.2, 0.4, 0.2)))
    td, meta = build_prior([folder / "episodes.jsonl"], centred)
    np.testing.assert_allclose(td["action"][0].numpy(), [0, 0, -1, -1, 0, -1, 0], atol=1e-6)
    # the second record: yaw 0.3, reach -0.5, 2 s, F = 0.4 on all fingers
    np.testing.assert_allclose(td["action"][1].numpy(), [0.3, -0.5, 0, 0, 1, 0, 1], atol=1e-6)
    assert meta["outside_action_range"] == 0
    narrow = dataclasses.replace(centred, episode_action=dataclasses.replace(centred.episode_action,
                                                                              close_time_log2_range=0.5))
    td, meta = build_prior([folder / "episodes.jsonl"], narrow)  # the synergy's 1 s: 2 ranges below the centre's 2 s
    assert meta["outside_action_range"] == 1 and td.batch_size == (1,)


def test_records_of_another_scene_are_refused(records, tmp_path):
    """Prior data are the recipe's own experience: episodes recorded with other physics are not."""
    folder = tmp_path / "fast"
    folder.mkdir()
    (folder / "episodes.jsonl").write_text(records.read_text())
    (folder / "meta.json").write_text(json.dumps({"spec": {"task_overrides": {
        "action_mode": "episode", "observation": "full", "scene.gripper.joint_speed_radps": 3.0}}}))
    with pytest.raises(ValueError, match=r"another scene.*'gripper.joint_speed_radps': 3.0.*'gripper.joint_speed_radps': 1.0"):
        build_prior([folder / "episodes.jsonl"], RECORDED)
    fast = dataclasses.replace(RECORDED, scene=dataclasses.replace(
        RECORDED.scene, gripper=dataclasses.replace(RECORDED.scene.gripper, joint_speed_radps=3.0)))
    td, meta = build_prior([folder / "episodes.jsonl"], fast)
    assert meta["episodes"] == 2
