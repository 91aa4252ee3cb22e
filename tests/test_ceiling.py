"""The grasp ceiling: variants as per-episode actions, and the summary against hand-computed values."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from agents.ceiling import run_ceiling, summarise_ceiling, variant_spec
from agents.variants import GRIDS, Grid, GraspVariant
from agents.evaluation import EvalSpec, evaluate
from multifinger.task import TaskConfig


class _Task:  # what GraspVariant.action reads: the action map and the planned grasps
    def __init__(self, yaws, overrides=None):
        from multifinger.config import apply_overrides

        self.config = apply_overrides(TaskConfig(action_mode="episode"), overrides or {})
        from multifinger.actions import make_action_map

        self.action_map = make_action_map(self.config)
        self.grasps = [type("G", (), {"yaw_rad": y})() for y in yaws]


def test_variant_actions_by_hand():
    t = _Task([0.3, 0.3 + math.pi / 2 + 0.2])  # the second grasp's hand yaw is 0.2 rad beyond the first's
    np.testing.assert_allclose(GraspVariant("synergy").action(t), np.zeros(7))
    np.testing.assert_allclose(GraspVariant("x", close_command_rad=0.4, close_time_s=2.0).action(t),
                               [0, 0, 1, 1, 1, 1, 1])
    np.testing.assert_allclose(GraspVariant("x", finger_reach_m=0.05, commands=(0.4, 0.2, 0.0, 0.3)).action(t),
                               [0, -1, 0, 1, 0, -1, 0.5], atol=1e-6)
    np.testing.assert_allclose(GraspVariant("x", grasp=1).action(t)[0], 0.2 / (math.pi / 4), atol=1e-6)
    np.testing.assert_allclose(GraspVariant("x", grasp=3).action(t)[0], 0.0)  # fewer grasps: the best one's yaw
    with pytest.raises(ValueError, match="finger_reach_m = 0.2"):
        GraspVariant("x", finger_reach_m=0.2).action(t)
    with pytest.raises(ValueError, match="name"):
        GraspVariant("a b")


@pytest.mark.parametrize("name", sorted(GRIDS))
def test_every_grid_variant_is_an_action_of_its_map(name):
    """Each variant of each grid lies inside its grid's map and the map executes exactly its parameters."""
    g = GRIDS[name]
    t = _Task([0.3], g.task_overrides())
    for v in g.variants:
        a = np.asarray(v.action(t), np.float32)  # what a policy hands the env
        assert np.all(np.abs(a) <= 1), (v.name, a)
        yaw, reach, close_time, f = t.action_map.parameters(a)
        syn = t.config.synergy
        assert yaw == pytest.approx(v.yaw_offset_rad, abs=1e-6)
        assert reach == pytest.approx(syn.finger_reach_m if v.finger_reach_m is None else v.finger_reach_m, abs=1e-7)
        assert close_time == pytest.approx(syn.close_time_s if v.close_time_s is None else v.close_time_s, rel=1e-6)
        want = v.commands or (syn.close_command_rad if v.close_command_rad is None else v.close_command_rad,) * 4
        np.testing.assert_allclose(f, want, atol=1e-7)
    # the longer closes lie outside the default map: the grid's own range settings are what makes them actions
    if set(dict(g.episode_action)) - {"attempts"}:
        with pytest.raises(ValueError, match="outside the map's range"):
            for v in g.variants:
                v.action(_Task([0.3]))


def test_grid_needs_the_synergy_and_unique_names():
    with pytest.raises(ValueError, match="synergy"):
        Grid("g", (GraspVariant("F0.4", close_command_rad=0.4),))
    with pytest.raises(ValueError, match="unique"):
        Grid("g", (GraspVariant("synergy"), GraspVariant("synergy")))


def test_cli_grid_choices_are_the_grids():
    from agents.cli import build_parser

    action = next(a for a in build_parser()._subparsers._group_actions[0].choices["ceiling"]._actions
                  if a.dest == "grid")
    assert sorted(action.choices) == sorted(GRIDS)


def _write(folder, successes, seeds):
    folder.mkdir(parents=True)
    with open(folder / "episodes.jsonl", "w") as fh:
        for (oid, rep), s in successes.items():
            fh.write(json.dumps({"object_id": oid, "repeat": rep, "seed": seeds[(oid, rep)], "success": s,
                                 "reason": "success" if s else "not_lifted"}) + "\n")


def test_summary_by_hand(tmp_path):
    grid = (GraspVariant("synergy"), GraspVariant("F0.4", close_command_rad=0.4), GraspVariant("F0.3", close_command_rad=0.3))
    eps = [(0, 0), (0, 1), (10, 0), (10, 1)]
    seeds = {e: i for i, e in enumerate(eps)}
    table = {"synergy": [1, 0, 0, 0], "F0.4": [0, 1, 1, 0], "F0.3": [1, 0, 0, 0]}
    for name, s in table.items():
        _write(tmp_path / "variants" / name, dict(zip(eps, map(bool, s))), seeds)
    out = summarise_ceiling(tmp_path, Grid("g", grid))
    assert out["synergy"]["mean_success"] == 0.25
    assert out["best_fixed"]["name"] == "F0.4" and out["best_fixed"]["mean_success"] == 0.5
    assert out["ceiling"]["mean_success"] == 0.75  # episodes (0,0), (0,1), (10,0); none succeeds on (10,1)
    assert out["ceiling_minus_best_fixed"] == pytest.approx(0.25)
    assert out["variants"]["F0.4"]["minus_synergy"]["mean"] == pytest.approx(0.25)
    rows = (tmp_path / "per_object.csv").read_text().splitlines()
    assert rows[0].startswith("object_id,smallest_extent_m,synergy,best_fixed,ceiling,synergy,F0.4,F0.3")
    assert rows[1].split(",")[2:5] == ["0.5", "0.5", "1.0"] and rows[2].split(",")[2:5] == ["0.0", "0.5", "0.5"]
    assert "best fixed variant: F0.4" in (tmp_path / "summary.md").read_text()
    # held out (tie order F0.4, synergy, F0.3): object 0 rep 0 takes F0.4 (won rep 1) and fails, rep 1 takes the
    # synergy (tied with F0.3 on rep 0, earlier in the order) and fails; object 10 takes F0.4 both times: 1, 0
    h = out["held_out_choice"]
    assert h["mean_success"] == 0.25 and h["minus_best_fixed"]["mean"] == pytest.approx(-0.25)
    assert "held-out per-object choice" in (tmp_path / "summary.md").read_text()
    # a variant on other episodes is refused, never silently compared
    _write(tmp_path / "other" / "variants" / "synergy", dict(zip(eps, [True] * 4)), seeds)
    _write(tmp_path / "other" / "variants" / "F0.4", dict(zip(eps, [True] * 4)), {e: 99 for e in eps})
    with pytest.raises(ValueError, match="episodes"):
        summarise_ceiling(tmp_path / "other", Grid("g", grid[:2]))


def test_held_out_choice_finds_per_object_winners_and_not_luck():
    from agents.ceiling import held_out_choice

    # variants × objects × repeats: variant 0 always wins object 0, variant 1 always object 1 → a per-object choice
    # wins every episode, though each fixed variant wins half
    stack = np.zeros((2, 2, 3))
    stack[0, 0], stack[1, 1] = 1, 1
    assert held_out_choice(stack).tolist() == [[1, 1, 1], [1, 1, 1]]
    # pure luck: one success per object, in a different repetition for each variant → the other repetitions always
    # point at the variant that does not win this one; the ceiling would count 2 of 3 episodes
    luck = np.zeros((2, 1, 3))
    luck[0, 0, 0], luck[1, 0, 1] = 1, 1
    assert held_out_choice(luck).tolist() == [[0, 0, 0]]
    with pytest.raises(ValueError, match="2 repetitions"):
        held_out_choice(np.zeros((2, 3, 1)))


def test_independent_tries_counts_pairs_of_repetitions():
    from agents.ceiling import independent_tries

    # objects × repeats. Object 0 won 1 of 3: of the pairs (0,1) (0,2) (1,2) two contain the win → 2/3 (not the
    # plug-in 1 − (1 − 1/3)² = 5/9); object 1 always wins, object 2 never
    out = np.array([[1, 0, 0], [1, 1, 1], [0, 0, 0]], dtype=float)
    assert independent_tries(out, 2).tolist() == pytest.approx([2 / 3, 1.0, 0.0])
    assert independent_tries(out, 1).tolist() == pytest.approx(out.mean(axis=1).tolist())
    assert independent_tries(out, 3).tolist() == [1.0, 1.0, 0.0]
    with pytest.raises(ValueError, match="tries"):
        independent_tries(out, 4)


def test_ceiling_run_synergy_variant_is_the_baseline(tmp_path):
    grid = Grid("g", (GraspVariant("synergy"), GraspVariant("F0.4_2s", close_command_rad=0.4, close_time_s=2.0)))
    s = run_ceiling(tmp_path / "c", split="test", repeats=1, limit=2, grid=grid, progress=False)
    assert s["episodes_per_variant"] == 2
    assert s["ceiling"]["mean_success"] >= max(r["mean_success"] for r in s["variants"].values())
    evaluate(EvalSpec(policy="baseline", repeats=1, limit=2), tmp_path / "b", progress=False)

    def strip(path):
        return [{k: v for k, v in json.loads(line).items() if k not in ("agent_steps", "transition")}
                for line in path.read_text().splitlines()]

    assert strip(tmp_path / "c" / "variants" / "synergy" / "episodes.jsonl") == strip(tmp_path / "b" / "episodes.jsonl")

    # extending one variant to a second repetition runs only that variant, and leaves the summary as it was
    before = (tmp_path / "c" / "summary.json").read_text()
    ext = run_ceiling(tmp_path / "c", split="test", repeats=2, limit=2, grid=grid, progress=False, variants=["F0.4_2s"])
    assert list(ext["variants"]) == ["F0.4_2s"] and ext["variants"]["F0.4_2s"]["episodes"] == 4
    assert len((tmp_path / "c" / "variants" / "synergy" / "episodes.jsonl").read_text().splitlines()) == 2
    assert (tmp_path / "c" / "summary.json").read_text() == before
    with pytest.raises(ValueError, match=r"unknown variant\(s\) \['nope'\]"):
        run_ceiling(tmp_path / "c", split="test", repeats=1, limit=2, grid=grid, progress=False, variants=["nope"])


def test_ceiling_settings_reach_every_variant_and_the_variants_own_settings_are_refused(tmp_path):
    """A scene setting given to the ceiling runs its variants in that scene: the synergy variant's episode is the
    baseline's in the same scene, and not the one in the shipped scene."""
    fast = {"scene.gripper.joint_speed_radps": 3.0}
    grid = Grid("g", (GraspVariant("synergy"),))
    run_ceiling(tmp_path / "c", split="test", repeats=1, limit=1, grid=grid, progress=False, settings=fast)
    evaluate(EvalSpec(policy="baseline", repeats=1, limit=1, task_overrides=fast), tmp_path / "fast", progress=False)
    evaluate(EvalSpec(policy="baseline", repeats=1, limit=1), tmp_path / "shipped", progress=False)

    def record(path):
        (r,) = [json.loads(line) for line in (path / "episodes.jsonl").read_text().splitlines()]
        return {k: v for k, v in r.items() if k not in ("agent_steps", "transition")}

    assert record(tmp_path / "c" / "variants" / "synergy") == record(tmp_path / "fast")
    assert record(tmp_path / "fast") != record(tmp_path / "shipped")
    for key in ("action_mode", "observation", "episode_action.attempts", "synergy.close_time_s"):
        with pytest.raises(ValueError, match=f"--set {key}: the ceiling's variants set"):
            variant_spec(GraspVariant("synergy"), "test", 1, 1, settings={key: 1})


COMMITTED = Path(__file__).resolve().parents[1] / "results"


def _episode_keys(path) -> list[tuple]:
    """(object, repeat, seed) of every record of an evaluation's episodes.jsonl, sorted."""
    from multifinger.stats import episode_key, read_records

    return sorted(map(episode_key, read_records(path)))


def _variant_spec(grid: str, variant: str, settings: dict | None = None):
    """The evaluation spec that ``multifinger ceiling --grid GRID [--set ...]`` writes for one variant (its protocol
    fields aside)."""
    g = GRIDS[grid]
    return variant_spec(next(v for v in g.variants if v.name == variant), "test", 5, None,
                        map_overrides=g.task_overrides(), settings=settings)


JS3 = {"scene.gripper.joint_speed_radps": 3.0}  # the scene of servo-speed.md
FRICTION = {**JS3, "scene.gripper.lateral_friction": 1.2}  # the scene of finger-friction.md


@pytest.mark.parametrize("run, grid, repeats, settings", [
    ("test-x5", "default", 5, None), ("train-x5", "default", 5, None),
    ("train-longer-closes", "longer-closes", 2, None),
    ("test-js3", "default", 5, JS3), ("test-js3-fric1.2", "default", 5, FRICTION)])
def test_committed_full_protocol_summary_is_its_records(tmp_path, run, grid, repeats, settings):
    """results/grasp-ceiling/<run>: the summary (synergy, best fixed, ceiling, held-out choice) is what the
    committed per-variant records give, and every variant ran with the run's settings."""
    src = COMMITTED / "grasp-ceiling" / run
    (tmp_path / "variants").symlink_to(src / "variants")
    again = json.loads(json.dumps(summarise_ceiling(tmp_path, GRIDS[grid])))  # tuples as lists, as in the file
    assert again == json.loads((src / "summary.json").read_text())
    assert again["repeats"] == repeats and again["objects"] == 100
    assert all(json.loads((src / "variants" / v.name / "meta.json").read_text())["spec"]["task_overrides"]
               == _variant_spec(grid, v.name, settings).task_overrides for v in GRIDS[grid].variants)
    assert again["ceiling"]["mean_success"] >= again["best_fixed"]["mean_success"] >= again["synergy"]["mean_success"]


def test_committed_test_ceiling_synergy_replays_the_baseline():
    """The test ceiling's synergy variant ran the baseline's 500 protocol episodes, with the same outcomes."""
    from multifinger.stats import read_records

    base = read_records(COMMITTED / "paper-reproduction" / "eval_baseline" / "episodes.jsonl")
    syn = read_records(COMMITTED / "grasp-ceiling" / "test-x5" / "variants" / "synergy" / "episodes.jsonl")
    key = lambda r: (r["object_id"], r["repeat"])  # noqa: E731
    assert sorted((key(r), r["seed"], r["max_lift_m"]) for r in syn) == \
        sorted((key(r), r["seed"], r["max_lift_m"]) for r in base)


@pytest.mark.parametrize("variant", ["synergy", "F0.4_reach6_2s"])
def test_committed_longer_closes_grid_replays_the_default_grid(variant):
    """The same grasp in the longer-closes grid's map (centred on 2 s, ±4 cm) runs the same episode as in the default
    map: its train records are the default grid's train records of repetitions 0 and 1, bit for bit."""
    from multifinger.stats import read_records

    def rows(run, reps):
        recs = read_records(COMMITTED / "grasp-ceiling" / run / "variants" / variant / "episodes.jsonl")
        return sorted((r["object_id"], r["repeat"], r["seed"], r["max_lift_m"], r["reason"]) for r in recs
                      if r["repeat"] < reps)

    assert rows("train-longer-closes", 2) == rows("train-x5", 2) and len(rows("train-x5", 2)) == 200


@pytest.mark.parametrize("variant", ["F0.4_4s", "F0.4-0.2_reach6_3s_axis"])
def test_committed_longer_closes_test_runs_are_the_protocol_episodes(variant):
    """results/grasp-ceiling/test-longer-closes: the second grid's variants on the test protocol's 500 episodes (the
    first grid's seeds, so the two pair), in the second grid's map."""
    src = COMMITTED / "grasp-ceiling" / "test-longer-closes" / "variants" / variant
    spec = json.loads((src / "meta.json").read_text())["spec"]
    want = _variant_spec("longer-closes", variant)
    assert spec["policy_kwargs"] == json.loads(json.dumps(want.policy_kwargs))  # tuples as lists, as in the file
    assert spec["task_overrides"] == want.task_overrides
    assert _episode_keys(src / "episodes.jsonl") == \
        _episode_keys(COMMITTED / "grasp-ceiling" / "test-x5" / "variants" / "synergy" / "episodes.jsonl")


@pytest.mark.parametrize("policy", ["synergy", "F0.4_reach6_2s"])
def test_committed_lower_minimum_height_runs_are_the_protocol_episodes(policy):
    """results/grasp-ceiling/min-height-9.5cm: the synergy and the best fixed grasp with the palm allowed down to
    9.5 cm, on the test protocol's 500 episodes (so they pair with the ceiling's runs at Eq. 8's 11 cm)."""
    src = COMMITTED / "grasp-ceiling" / "min-height-9.5cm" / policy
    spec = json.loads((src / "meta.json").read_text())["spec"]
    assert spec["policy"] == "baseline" and spec["task_overrides"] == {"scene.wrist_height_min_m": 0.095}
    assert spec["policy_kwargs"] == ({} if policy == "synergy" else
                                     {"close_command_rad": 0.4, "finger_reach_m": 0.06, "close_time_s": 2.0})
    assert _episode_keys(src / "episodes.jsonl") == \
        _episode_keys(COMMITTED / "grasp-ceiling" / "test-x5" / "variants" / policy / "episodes.jsonl")


# committed runs in another scene -> (their grid, the scene's settings, the same grid's run whose episodes they ran)
SCENE_RUNS = {"test-js3": ("default", JS3, "test-x5"), "train-js3": ("default", JS3, "train-split"),
              "test-retry-js3": ("retry", JS3, "test-retry"),
              "test-js3-fric1.2": ("default", FRICTION, "test-js3"),
              "train-retry-js3-fric1.2": ("retry", FRICTION, "train-retry-js3"),
              "train-js3-fric1.2": ("default", FRICTION, "train-js3"),
              "test-retry-js3-fric1.2": ("retry", FRICTION, "test-retry-js3")}


@pytest.mark.parametrize("run, variant", [("test-js3", v.name) for v in GRIDS["default"].variants] +
                         [("train-js3", "synergy"), ("train-js3", "F0.4-0.2_2s_axis"),
                          ("test-retry-js3", "synergy"), ("test-retry-js3", "F0.4_reach6_2s"),
                          ("test-retry-js3", "F0.4_2s_grasp1")]
                         + [("test-js3-fric1.2", v.name) for v in GRIDS["default"].variants]
                         + [("train-retry-js3-fric1.2", v.name) for v in GRIDS["retry"].variants]
                         + [("train-js3-fric1.2", v.name) for v in GRIDS["default"].variants]
                         + [("test-retry-js3-fric1.2", v) for v in ("synergy", "F0.4_reach6_2s", "F0.4")])
def test_committed_runs_in_another_scene_are_the_grid_variants_on_the_paired_runs_episodes(run, variant):
    """results/grasp-ceiling/*-js3 (finger servos at 3 rad/s) and *-js3-fric1.2 (and finger friction 1.2): grid
    variants with the spec of ``multifinger ceiling --set ...`` with the scene's settings, on the episodes (same
    objects, repetitions and seeds) of the same grid in the scene they are compared with, so that the two scenes
    are paired episode by episode."""
    src = COMMITTED / "grasp-ceiling" / run / "variants" / variant
    spec = json.loads((src / "meta.json").read_text())["spec"]
    grid, settings, paired = SCENE_RUNS[run]
    expected = _variant_spec(grid, variant, settings)
    assert spec["task_overrides"] == expected.task_overrides
    assert spec["policy_kwargs"] == json.loads(json.dumps(expected.policy_kwargs))  # as meta.json stores it
    assert _episode_keys(src / "episodes.jsonl") == \
        _episode_keys(COMMITTED / "grasp-ceiling" / paired / "variants" / "synergy" / "episodes.jsonl")
