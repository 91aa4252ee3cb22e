"""Re-grasps: the per-episode action map with several grasp attempts per episode."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from agents.evaluation import run_episode
from agents.prior import build_prior
from agents.registry import make_policy
from envs.core import EpisodeDriver
from multifinger.actions import EpisodeActionConfig, make_action_map
from multifinger.objects import load_split
from multifinger.reward import reward_terms
from multifinger.task import ObservationLayout, PickPlaceTask, TaskConfig, record_decisions

ONE = TaskConfig(action_mode="episode", observation="full")
TWO = dataclasses.replace(ONE, episode_action=EpisodeActionConfig(attempts=2))
OPEN_HAND = [0.0, 0.0, 0.0, -1.0, -1.0, -1.0, -1.0]  # F = 0 on every finger: the hand never closes, nothing is held
TRAIN_ID = load_split("train")[0].object_id
HELD = (54, 2537264055)  # a train object and seed on which the synergy held and placed in all 5 recorded repetitions


def test_attempts_belong_to_the_episode_map():
    with pytest.raises(ValueError, match="attempts = 2 .* needs action_mode 'episode'"):
        TaskConfig(episode_action=EpisodeActionConfig(attempts=2))
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="attempts must be an integer"):
            EpisodeActionConfig(attempts=bad)
    with pytest.raises(ValueError, match="one grasp attempt"):
        make_policy("baseline").check(make_action_map(TWO))
    make_policy("baseline").check(make_action_map(ONE))  # one attempt: the paper's synergy


@pytest.fixture(scope="module")
def runs():
    """(object, seed, action) → the records of the same episode with one and with two attempts."""
    out = {}
    for cfg in (ONE, TWO):
        task = PickPlaceTask(cfg)
        for name, (oid, seed), action in (("open", (TRAIN_ID, 7), OPEN_HAND), ("held", HELD, [0.0] * 7)):
            out[name, cfg.episode_action.attempts] = run_episode(task, make_policy("constant", action=action),
                                                                 oid, 0, seed)
        task.scene.close()
    return out


def _same_first_attempt(one: dict, two: dict) -> None:
    a, b = one["transition"], record_decisions(two)[0]
    assert a == b  # bit-identical: a second attempt changes nothing before it


def test_a_failed_attempt_is_followed_by_a_second_decision(runs):
    one, two = runs["open", 1], runs["open", 2]
    assert "transitions" not in one and "transition" not in two
    _same_first_attempt(one, two)
    assert one["agent_steps"] == 1 and two["agent_steps"] == 2 and len(two["transitions"]) == 2
    assert not two["success"] and two["reason"] == "not_lifted"
    layout = ObservationLayout.of(TWO)
    phase, height = layout.index("episode_phase"), layout.index("wrist_height")
    first, second = (np.asarray(d["observation"]) for d in two["transitions"])
    assert first[phase] == 0.0 and second[phase] == 0.5  # the policy knows which attempt it decides
    # the second decision is taken where the first was: at the start pose over the new plan, at the top height
    assert second[height] == pytest.approx(first[height], abs=5e-3)
    assert two["sim_time_s"] > one["sim_time_s"] + 2.0  # let go, look again, a second descend-close-lift


def test_an_attempt_that_holds_ends_the_decisions(runs):
    one, two = runs["held", 1], runs["held", 2]
    assert one["max_lift_m"] >= TWO.freeze_lift_m, "the synergy no longer lifts this object: choose another"
    _same_first_attempt(one, two)
    assert len(two["transitions"]) == 1
    strip = lambda r: {k: v for k, v in r.items() if k not in ("transition", "transitions", "duration_s")}  # noqa: E731
    assert strip(one) == strip(two)  # the same episode: held at the first attempt, then the same place


def test_place_mode_pays_eq9_and_the_success_only_after_the_last_attempt():
    d = EpisodeDriver(object_ids=[0], mode="place", task_config=TWO)
    d.reset(np.random.default_rng(3))
    _, reward, terminated, truncated, info = d.step(np.asarray(OPEN_HAND, np.float32))
    assert not (terminated or truncated) and info["step"] == 1 and info["reason"] == ""
    assert reward == 0.0 and info["tip_proximity"] == [0.0] * 4  # a failed attempt that another follows pays nothing
    _, reward, terminated, truncated, info = d.step(np.asarray(OPEN_HAND, np.float32))
    assert terminated and not truncated and info["reason"] == "not_lifted"
    assert reward == pytest.approx(sum(info["tip_proximity"])) and reward > 10.0  # Eq. 9's distance term, paid once
    d.close()


def _records_file(folder: Path, *records: dict) -> Path:
    """An ``episodes.jsonl`` in ``folder`` holding ``records``."""
    path = folder / "episodes.jsonl"
    path.write_text("".join(json.dumps(r) + "\n" for r in records))
    return path


def test_prior_data_chain_the_attempts(runs, tmp_path):
    """Two decisions give two transitions: the first leads to the second's observation and pays no success bonus."""
    rec, held = runs["open", 2], runs["held", 2]
    path = _records_file(tmp_path, rec, held)
    recipe = dataclasses.replace(TWO, success_bonus=10.0, reward=dataclasses.replace(TWO.reward, w1=0.0, w2=0.0,
                                                                                        w3=0.0))
    td, meta = build_prior([path], recipe)
    assert meta["episodes"] == 2 and meta["transitions"] == 3 and td.batch_size == (3,)
    first, second = rec["transitions"]
    np.testing.assert_array_equal(td["observation"][0].numpy(), np.float32(first["observation"]))
    np.testing.assert_array_equal(td["next", "observation"][0].numpy(), np.float32(second["observation"]))
    np.testing.assert_array_equal(td["observation"][1].numpy(), np.float32(second["observation"]))
    assert td["next", "done"][:, 0].tolist() == [False, True, True]
    assert td["next", "reward"][:, 0].tolist() == [0.0, 0.0, 10.0 * held["success"]]
    with pytest.raises(ValueError, match="recipe makes 1"):
        build_prior([path], dataclasses.replace(recipe, episode_action=EpisodeActionConfig()))
    one = tmp_path / "one" / "episodes.jsonl"
    one.parent.mkdir()
    one.write_text(json.dumps(runs["open", 1]) + "\n")
    with pytest.raises(ValueError, match="recorded with 1 grasp attempt"):
        build_prior([one], recipe)


def test_prior_data_pay_eq9_once_per_episode(runs, tmp_path):
    """With the paper's weights, the decision that another attempt follows pays 0 and the last one Eq. 9 at its lift
    (paid after each attempt, a failed first attempt would earn more than a success: about 35 against 23)."""
    rec, held = runs["open", 2], runs["held", 2]
    td, _ = build_prior([_records_file(tmp_path, rec, held)], TWO)
    eq9 = [reward_terms(np.asarray(d["tip_positions_m"]), np.asarray(d["object_centre_m"]), d["lift_height_m"],
                        TWO.reward) for d in rec["transitions"] + held["transitions"]]
    assert eq9[0].total > 10.0  # what the first attempt would have been paid
    expected = [0.0, eq9[1].total, eq9[2].total]
    np.testing.assert_allclose(td["next", "reward"][:, 0].numpy(), np.float32(expected), rtol=1e-6)
    np.testing.assert_allclose(td["next", "tip_proximity"].numpy(),
                               np.float32([[0.0] * 4, eq9[1].tip_proximity, eq9[2].tip_proximity]), rtol=1e-6)


FEEDBACK = dataclasses.replace(TWO, observation="feedback")


def test_the_feedback_layout_needs_re_grasps():
    for bad in (ONE, TaskConfig()):
        with pytest.raises(ValueError, match="observation 'feedback' .*episode_action.attempts >= 2"):
            dataclasses.replace(bad, observation="feedback")
    low, high = ObservationLayout.of(FEEDBACK).bounds()
    names = ObservationLayout.of(FEEDBACK).names()
    assert names[: ObservationLayout.of(TWO).dim] == ObservationLayout.of(TWO).names()  # "full", then the feedback
    assert names[-9:] == ["last_yaw", "last_reach", "last_close_time", "last_f0", "last_f1", "last_f2", "last_f3",
                          "last_lift_m", "last_tip_distance_m"]
    assert low[-9:].tolist() == [-1.0] * 8 + [0.0] and high[-9:].tolist() == [1.0] * 9


def test_the_second_decision_is_told_how_the_first_attempt_ended(runs, tmp_path):
    """The same episode in the feedback layout: the physics are the full layout's bit for bit, the first decision
    sees zeros, the second the first attempt's action, lift and tip distance (computed here by hand from the
    record), and prior data built from the full layout's records give exactly what the env observed."""
    task = PickPlaceTask(FEEDBACK)
    rec = run_episode(task, make_policy("constant", action=OPEN_HAND), TRAIN_ID, 0, 7)
    task.scene.close()
    full = runs["open", 2]
    strip = lambda r: {k: v for k, v in r.items() if k not in ("transitions", "duration_s")}  # noqa: E731
    assert strip(rec) == strip(full)
    first, second = (np.asarray(d["observation"], np.float32) for d in rec["transitions"])
    n = ObservationLayout.of(TWO).dim
    for got, want in zip(rec["transitions"], full["transitions"]):
        assert got["observation"][:n] == want["observation"]
    d0 = full["transitions"][0]
    tips = np.asarray(d0["tip_positions_m"])
    dist = np.mean([np.sqrt(np.sum((t - np.asarray(d0["object_centre_m"])) ** 2)) for t in tips])
    assert first[n:].tolist() == [0.0] * 9
    np.testing.assert_array_equal(second[n:], np.float32(OPEN_HAND + [d0["lift_height_m"], dist]))
    assert 0.0 < dist < 0.3 and abs(d0["lift_height_m"]) < 0.01  # the open hand lifted nothing
    td, _ = build_prior([_records_file(tmp_path, full)], FEEDBACK)
    np.testing.assert_array_equal(td["observation"].numpy(), np.stack([first, second]))
    np.testing.assert_array_equal(td["next", "observation"][0].numpy(), second)
